//! `rockcut plot`: the force history as a PNG. x is simulated time (ms), y the
//! force (kN); per tool, fx red, fy green, fz blue (dashed for the second
//! tool and after), with a title, labelled axes and a legend.
use crate::font;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use rockcut_proto::ForceSample;
use std::path::Path;

pub fn plot_forces(samples: &[ForceSample], out: &Path, size: (u32, u32)) -> Result<(), String> {
    if samples.is_empty() {
        return Err("the job has no force samples yet".into());
    }
    font::register();
    let root = BitMapBackend::new(out, size).into_drawing_area();
    draw_forces(&root, samples, true)
        .and_then(|()| root.present().map_err(|e| e.to_string()))
        .map_err(|e| format!("plot {}: {e}", out.display()))
}

/// Draw the plot on `root`; `text: false` draws the same lines without any
/// text (the tests compare the two).
fn draw_forces<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    samples: &[ForceSample],
    text: bool,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let ms = |s: &ForceSample| s.time_s * 1e3;
    let (t0, t1) = samples
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), s| {
            (a.min(ms(s)), b.max(ms(s)))
        });
    let (lo, hi) = samples
        .iter()
        .flat_map(|s| s.force_n.map(|f| f * 1e-3))
        .filter(|v| v.is_finite())
        .fold((0.0f64, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let t1 = if t1 > t0 { t1 } else { t0 + 1.0 };
    let pad = ((hi - lo) * 0.05).max(1e-12);
    root.fill(&WHITE).map_err(e)?;
    let mut builder = ChartBuilder::on(root);
    builder.margin(15);
    if text {
        builder
            .caption("Tool forces", ("sans-serif", 22))
            .x_label_area_size(40)
            .y_label_area_size(70);
    }
    let mut chart = builder
        .build_cartesian_2d(t0..t1, (lo - pad)..(hi + pad))
        .map_err(e)?;
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(WHITE.mix(0.0));
    if text {
        mesh.x_desc("simulated time (ms)")
            .y_desc("force (kN)")
            .x_label_formatter(&|v| font::tick(*v))
            .y_label_formatter(&|v| font::tick(*v));
    } else {
        mesh.disable_x_axis().disable_y_axis();
    }
    mesh.draw().map_err(e)?;
    chart
        .draw_series(LineSeries::new([(t0, 0.0), (t1, 0.0)], BLACK.mix(0.3)))
        .map_err(e)?;
    let mut tools: Vec<&str> = samples.iter().map(|s| s.tool.as_str()).collect();
    tools.sort_unstable();
    tools.dedup();
    for (k, tool) in tools.iter().enumerate() {
        for (c, colour) in [RED, GREEN, BLUE].into_iter().enumerate() {
            let pts: Vec<(f64, f64)> = samples
                .iter()
                .filter(|s| s.tool == *tool)
                .map(|s| (ms(s), s.force_n[c] * 1e-3))
                .collect();
            let style = colour.stroke_width(2);
            let series = if k == 0 {
                chart.draw_series(LineSeries::new(pts, style))
            } else {
                chart.draw_series(DashedLineSeries::new(pts, 6, 4, style))
            }
            .map_err(e)?;
            series
                .label(format!("{tool} f{}", ["x", "y", "z"][c]))
                .legend(move |(x, y)| {
                    let line = vec![(x, y), (x + 20, y)];
                    if k == 0 {
                        PathElement::new(line, style).into_dyn()
                    } else {
                        DashedPathElement::new(line, 6, 4, style).into_dyn()
                    }
                });
        }
    }
    if text {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(e)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples() -> Vec<ForceSample> {
        (0..50)
            .map(|i| ForceSample {
                time_s: i as f64 * 1e-5,
                tool: "pick".into(),
                force_n: [i as f64, -(i as f64), 0.5 * i as f64],
                torque_nm: [0.0; 3],
            })
            .collect()
    }

    #[test]
    fn writes_a_png() {
        let dir = std::env::temp_dir().join(format!("rockcut-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("f.png");
        plot_forces(&samples(), &out, (320, 200)).unwrap();
        let bytes = std::fs::read(&out).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(plot_forces(&[], &out, (320, 200)).is_err());
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn the_plot_has_text_that_the_textless_plot_lacks() {
        font::register();
        let (w, h) = (640usize, 400usize);
        let render = |text: bool| {
            let mut buf = vec![0u8; 3 * w * h];
            {
                let root =
                    BitMapBackend::with_buffer(&mut buf, (w as u32, h as u32)).into_drawing_area();
                draw_forces(&root, &samples(), text).unwrap();
                root.present().unwrap();
            }
            buf
        };
        let (with, without) = (render(true), render(false));
        font::testing::assert_title_drawn(&with, &without, w, 15, 38);
    }
}
