//! Result images of the named scenes: the accumulated wear on a tool
//! (`wear.png`, the cutter surface unrolled: angle about the axle × position
//! along it) and the damage over a TBM tunnel wall (`damage.png`, unrolled:
//! angle × depth along the tunnel). Colour: blue (none) → red (largest).
use plotters::prelude::*;
use rockcut_engine::Simulation;
use rockcut_proto::{Scenario, Scene};
use std::path::{Path, PathBuf};

const W: usize = 720;
const H: usize = 360;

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

fn draw(path: &Path, cells: &[Option<f64>]) -> Result<(), String> {
    let (nu, nv) = (W / 8, H / 8);
    let max = cells.iter().flatten().cloned().fold(0.0, f64::max);
    let root = BitMapBackend::new(path, (W as u32, H as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    for j in 0..nv {
        for i in 0..nu {
            let Some(v) = cells[j * nu + i] else { continue };
            let t = if max > 0.0 { v / max } else { 0.0 };
            let colour = RGBColor(
                (255.0 * t) as u8,
                (80.0 * (1.0 - t)) as u8,
                (255.0 * (1.0 - t)) as u8,
            );
            let (x, y) = ((i * 8) as i32, ((nv - 1 - j) * 8) as i32);
            root.draw(&Rectangle::new([(x, y), (x + 8, y + 8)], colour.filled()))
                .map_err(|e| e.to_string())?;
        }
    }
    root.present().map_err(|e| e.to_string())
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
        draw(&path, &cells)?;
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
        draw(&path, &cells)?;
        written.push(path);
    }
    Ok(written)
}
