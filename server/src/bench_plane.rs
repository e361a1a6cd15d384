//! `bench --dimension 2`: a bonded block of discs (the 3D bonded block's
//! material, in the plane), packed and stepped; prints the packing time and
//! particle-steps/s. The plane's stages are serial (deterministic for any
//! thread count), so `--threads` only sets the pool they run in.
use rockcut_engine::never;
use serde_json::json;
use std::time::Instant;

/// A 2D generic scenario of about `n` discs (r in [1, 1.5] mm, 2:1 rectangle),
/// bonded, with contacts and a small random velocity field.
pub fn bonded_block_2d(n: usize) -> Result<rockcut_proto::Scenario, String> {
    let (r_min, r_max) = (0.001, 0.0015);
    let r2 = (r_min * r_min + r_min * r_max + r_max * r_max) / 3.0;
    let area = n as f64 * std::f64::consts::PI * r2 / rockcut_engine::plane::packing::DRAW_FRACTION;
    let h = (area / 2.0).sqrt();
    let s = json!({
        "version": 1, "name": format!("bonded block, {n} discs (2D)"), "seed": 1,
        "scene": {"kind": "generic", "dimension": 2,
            "rock": {"region": {"shape": "box", "min_m": [0.0, 0.0, 0.0], "max_m": [2.0 * h, 0.01, h]},
                "radius_min_m": r_min, "radius_max_m": r_max, "density_kg_m3": 2700.0,
                "bond": {"modulus_pa": 50e9, "shear_stiffness_ratio": 2.0 / 7.0,
                         "tensile_strength_pa": 1e30, "shear_strength_pa": 1e30},
                "contact": {"young_modulus_pa": 50e9, "friction": 0.5, "shear_stiffness_ratio": 2.0 / 7.0}},
            "initial_velocity_m_s": 0.01},
        "run": {"duration_s": 1.0, "force_interval_s": 1.0}
    });
    serde_json::from_value(s).map_err(|e| e.to_string())
}

/// Pack, build and time `steps` steps on a pool of `threads` threads.
pub fn run(particles: usize, steps: u64, threads: usize) -> Result<serde_json::Value, String> {
    let scenario = bonded_block_2d(particles)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| e.to_string())?;
    pool.install(|| {
        let t = Instant::now();
        let mut built =
            rockcut_engine::plane::build(&scenario, &never).map_err(|e| e.to_string())?;
        let build_s = t.elapsed().as_secs_f64();
        let sim = &mut built.sim;
        sim.step().map_err(|e| e.to_string())?;
        let t = Instant::now();
        for _ in 0..steps {
            sim.step().map_err(|e| e.to_string())?;
        }
        let wall = t.elapsed().as_secs_f64();
        let n = sim.len();
        Ok(json!({
            "dimension": 2,
            "discs": n,
            "bonds": built.info.bonds,
            "area_fraction": built.info.solid_fraction,
            "build_s_packing_included": build_s,
            "build_phases_s": built.phases,
            "threads": threads,
            "steps": steps,
            "wall_s": wall,
            "particle_steps_per_s": n as f64 * steps as f64 / wall,
            "stage_s": {
                "neighbours": sim.timers.neighbours_s, "bonds": sim.timers.bonds_s,
                "contacts": sim.timers.contacts_s, "integrate": sim.timers.integrate_s,
                "monitors": sim.timers.monitors_s,
            },
        }))
    })
}
