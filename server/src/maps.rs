//! Result images of the named scenes: the accumulated wear on a tool
//! (`wear.png`, the cutter surface unrolled: angle about the axle × position
//! along it) and the damage over a TBM tunnel wall (`damage.png`, unrolled:
//! angle × depth along the tunnel). Colour: blue (none) → red (largest).
use crate::font;
use plotters::coord::Shift;
use plotters::prelude::*;
use rockcut_engine::Simulation;
use rockcut_proto::{Scenario, Scene};
use std::path::{Path, PathBuf};

const W: usize = 720;
const H: usize = 360;

/// One unrolled map: the cells and the words and ranges around them.
struct Map<'a> {
    title: &'a str,
    x_desc: &'a str,
    y_desc: &'a str,
    /// The range of the vertical axis (v = 0 → `y_range.0`, v = 1 → `.1`).
    y_range: (f64, f64),
    /// What the colour shows, with its unit (the colour bar's caption).
    value_desc: &'a str,
    /// Multiplies the value for the colour bar's tick labels (e.g. m → µm).
    value_scale: f64,
    cells: Vec<Option<f64>>,
}

/// Mean of the values binned on a `W × H` grid over (u, v) ∈ [0,1]².
fn rasterise(points: impl Iterator<Item = (f64, f64, f64)>) -> Vec<Option<f64>> {
    let (nu, nv) = (W / 8, H / 8);
    let mut sum = vec![0.0; nu * nv];
    let mut count = vec![0u32; nu * nv];
    for (u, v, value) in points {
        let (i, j) = ((u * nu as f64) as usize, (v * nv as f64) as usize);
        if i < nu && j < nv {
            sum[j * nu + i] += value;
            count[j * nu + i] += 1;
        }
    }
    sum.iter()
        .zip(&count)
        .map(|(s, &c)| (c > 0).then(|| s / c as f64))
        .collect()
}

/// Blue (0) → red (1).
fn colour(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    RGBColor(
        (255.0 * t) as u8,
        (80.0 * (1.0 - t)) as u8,
        (255.0 * (1.0 - t)) as u8,
    )
}

fn draw(path: &Path, map: &Map) -> Result<(), String> {
    font::register();
    let root = BitMapBackend::new(path, (W as u32 + 220, H as u32 + 110)).into_drawing_area();
    draw_map(&root, map, true)?;
    root.present().map_err(|e| e.to_string())
}

/// The map on `root`; `text: false` draws the same cells without any text
/// (the tests compare the two).
fn draw_map<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    map: &Map,
    text: bool,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (plot, bar) = root.split_horizontally(W as u32 + 90);
    let (nu, nv) = (W / 8, H / 8);
    let max = map.cells.iter().flatten().cloned().fold(0.0, f64::max);
    let (y0, y1) = map.y_range;
    let mut builder = ChartBuilder::on(&plot);
    builder
        .margin(10)
        .x_label_area_size(45)
        .y_label_area_size(70);
    if text {
        builder.caption(map.title, ("sans-serif", 20));
    }
    let mut chart = builder
        .build_cartesian_2d(0.0..360.0, y0.min(y1)..y0.max(y1))
        .map_err(e)?;
    let (du, dv) = (360.0 / nu as f64, (y1 - y0) / nv as f64);
    chart
        .draw_series(map.cells.iter().enumerate().filter_map(|(k, c)| {
            let (i, j) = ((k % nu) as f64, (k / nu) as f64);
            let t = if max > 0.0 { c.as_ref()? / max } else { 0.0 };
            let corner = |a: f64, b: f64| (a * du, y0 + b * dv);
            Some(Rectangle::new(
                [corner(i, j), corner(i + 1.0, j + 1.0)],
                colour(t).filled(),
            ))
        }))
        .map_err(e)?;
    let mut mesh = chart.configure_mesh();
    mesh.disable_mesh().x_labels(9);
    if text {
        mesh.x_desc(map.x_desc)
            .y_desc(map.y_desc)
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_label_formatter(&|v| font::tick(*v));
    } else {
        mesh.x_label_style(("sans-serif", 0))
            .y_label_style(("sans-serif", 0));
    }
    mesh.draw().map_err(e)?;
    draw_colour_bar(&bar, map, max, text)
}

/// The legend of a heat map: the colour scale from 0 to the largest value.
fn draw_colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    map: &Map,
    max: f64,
    text: bool,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let top = max.max(f64::MIN_POSITIVE) * map.value_scale;
    let mut builder = ChartBuilder::on(area);
    builder
        .margin_top(40)
        .margin_bottom(55)
        .margin_right(10)
        .y_label_area_size(75);
    let mut chart = builder.build_cartesian_2d(0.0..1.0, 0.0..top).map_err(e)?;
    const STEPS: usize = 64;
    chart
        .draw_series((0..STEPS).map(|k| {
            let (a, b) = (k as f64 / STEPS as f64, (k + 1) as f64 / STEPS as f64);
            Rectangle::new([(0.0, a * top), (1.0, b * top)], colour(a).filled())
        }))
        .map_err(e)?;
    let mut mesh = chart.configure_mesh();
    mesh.disable_mesh().disable_x_axis().y_labels(6);
    if text {
        mesh.y_desc(map.value_desc)
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 15))
            .y_label_formatter(&|v| font::tick(*v));
    } else {
        mesh.y_label_style(("sans-serif", 0));
    }
    mesh.draw().map_err(e)
}

/// Write the images the scene calls for into `dir`; returns the files written.
pub fn write(sim: &Simulation, scenario: &Scenario, dir: &Path) -> Result<Vec<PathBuf>, String> {
    let mut written = Vec::new();
    if let Some(tool) = sim.tools.iter().find(|t| t.wear.is_some()) {
        let wear = tool.wear.as_ref().expect("checked");
        let depth = wear.triangle_depth(&tool.mesh);
        let m = &tool.mesh;
        let (lo, hi) = m.aabb();
        // Sample every triangle on a barycentric grid so it covers its cells.
        const K: usize = 6;
        let cells = rasterise(m.triangles.iter().zip(&depth).flat_map(|(t, d)| {
            let [a, b, c] = t.map(|v| m.vertices[v as usize]);
            (0..=K)
                .flat_map(move |i| (0..=K - i).map(move |j| (i, j)))
                .map(move |(i, j)| {
                    let (s, r) = (i as f64 / K as f64, j as f64 / K as f64);
                    let x = a + (b - a) * s + (c - a) * r;
                    // Disc cutters turn about their tool-frame y axis.
                    let u = (x.z.atan2(x.x) + std::f64::consts::PI) / (2.0 * std::f64::consts::PI);
                    let v = (x.y - lo.y) / (hi.y - lo.y).max(f64::MIN_POSITIVE);
                    (u, v, *d)
                })
        }));
        let path = dir.join("wear.png");
        let map = Map {
            title: &format!(
                "Wear of tool {} (surface unrolled about its axle)",
                tool.name
            ),
            x_desc: "angle about the axle (°)",
            y_desc: "position along the axle (mm)",
            y_range: (lo.y * 1e3, hi.y * 1e3),
            value_desc: "wear depth (µm)",
            value_scale: 1e6,
            cells,
        };
        draw(&path, &map)?;
        written.push(path);
    }
    if let (Scene::Tbm(t), Some(bonds)) = (&scenario.scene, &sim.bonds) {
        let damage = bonds.damage(sim.particles.len());
        let band = 2.0 * t.rock.radius_max_m;
        let p = &sim.particles;
        let cells = rasterise((0..p.len()).filter_map(|i| {
            let x = p.pos[i];
            let r = (x.x * x.x + x.y * x.y).sqrt();
            ((r - t.tbm_radius_m).abs() < band).then(|| {
                let u = (x.y.atan2(x.x) + std::f64::consts::PI) / (2.0 * std::f64::consts::PI);
                let v = 1.0 + x.z / t.rock_length_m; // 1 at the original face, 0 at the far end
                (u, v, damage[i])
            })
        }));
        let path = dir.join("damage.png");
        let map = Map {
            title: "Damage of the tunnel wall (unrolled)",
            x_desc: "angle about the tunnel axis (°)",
            y_desc: "depth from the original face (m)",
            y_range: (t.rock_length_m, 0.0),
            value_desc: "broken fraction of each particle's bonds (–)",
            value_scale: 1.0,
            cells,
        };
        draw(&path, &map)?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map() -> Map<'static> {
        let cells = rasterise((0..20_000).map(|k| {
            let (u, v) = ((k % 200) as f64 / 200.0, (k / 200) as f64 / 100.0);
            (u, v, u * v * 2e-6)
        }));
        Map {
            title: "Wear of tool disc",
            x_desc: "angle about the axle (°)",
            y_desc: "position along the axle (mm)",
            y_range: (-10.0, 10.0),
            value_desc: "wear depth (µm)",
            value_scale: 1e6,
            cells,
        }
    }

    #[test]
    fn a_map_has_text_that_the_textless_map_lacks() {
        font::register();
        let (w, h) = (W + 220, H + 110);
        let render = |text: bool| {
            let mut buf = vec![0u8; 3 * w * h];
            {
                let root =
                    BitMapBackend::with_buffer(&mut buf, (w as u32, h as u32)).into_drawing_area();
                draw_map(&root, &map(), text).unwrap();
                root.present().unwrap();
            }
            buf
        };
        let (with, without) = (render(true), render(false));
        font::testing::assert_title_drawn(&with, &without, w, 8, 30);
        if let Ok(dir) = std::env::var("ROCKCUT_PLOT_SAMPLES") {
            draw(&Path::new(&dir).join("wear-sample.png"), &map()).unwrap();
        }
    }
}
