//! `rockcut plot`: the force history as a PNG. No text is drawn (no font is
//! needed): x is simulated time, y the force; per tool, fx red, fy green, fz blue,
//! with a zero line and a frame.
use plotters::prelude::*;
use rockcut_proto::ForceSample;
use std::path::Path;

pub fn plot_forces(samples: &[ForceSample], out: &Path, size: (u32, u32)) -> Result<(), String> {
    if samples.is_empty() {
        return Err("the job has no force samples yet".into());
    }
    let err = |e: &dyn std::fmt::Display| format!("plot {}: {e}", out.display());
    let (t0, t1) = samples
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), s| {
            (a.min(s.time_s), b.max(s.time_s))
        });
    let (lo, hi) = samples
        .iter()
        .flat_map(|s| s.force_n)
        .filter(|v| v.is_finite())
        .fold((0.0f64, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let t1 = if t1 > t0 { t1 } else { t0 + 1.0 };
    let pad = ((hi - lo) * 0.05).max(1e-12);
    let root = BitMapBackend::new(out, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .margin(20)
        .build_cartesian_2d(t0..t1, (lo - pad)..(hi + pad))
        .map_err(|e| err(&e))?;
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(t0, lo - pad), (t1, hi + pad)],
            BLACK.stroke_width(1),
        )))
        .map_err(|e| err(&e))?;
    chart
        .draw_series(LineSeries::new([(t0, 0.0), (t1, 0.0)], BLACK.mix(0.3)))
        .map_err(|e| err(&e))?;
    let mut tools: Vec<&str> = samples.iter().map(|s| s.tool.as_str()).collect();
    tools.dedup();
    tools.sort_unstable();
    tools.dedup();
    for (k, tool) in tools.iter().enumerate() {
        let alpha = 1.0 - 0.5 * (k as f64 / tools.len().max(1) as f64);
        for (c, colour) in [RED, GREEN, BLUE].into_iter().enumerate() {
            let pts = samples
                .iter()
                .filter(|s| s.tool == *tool)
                .map(|s| (s.time_s, s.force_n[c]));
            chart
                .draw_series(LineSeries::new(pts, colour.mix(alpha).stroke_width(2)))
                .map_err(|e| err(&e))?;
        }
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_png() {
        let dir = std::env::temp_dir().join(format!("rockcut-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("f.png");
        let samples: Vec<ForceSample> = (0..50)
            .map(|i| ForceSample {
                time_s: i as f64 * 1e-5,
                tool: "pick".into(),
                force_n: [i as f64, -(i as f64), 0.5 * i as f64],
                torque_nm: [0.0; 3],
            })
            .collect();
        plot_forces(&samples, &out, (320, 200)).unwrap();
        let bytes = std::fs::read(&out).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(plot_forces(&[], &out, (320, 200)).is_err());
        std::fs::remove_dir_all(dir).unwrap();
    }
}
