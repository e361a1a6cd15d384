//! exploration (temporary)
use rockcut_engine::build;
use rockcut_engine::scenes::lab::run_lab;
use rockcut_proto::*;

fn rock(e: f64, alpha: f64, s: f64) -> RockMaterial {
    RockMaterial {
        density_kg_m3: 2630.0,
        radius_min_m: 1e-3,
        radius_max_m: 1.5e-3,
        model: RockModel::Micro {
            bond: BondSpec {
                modulus_pa: e,
                shear_stiffness_ratio: alpha,
                tensile_strength_pa: s,
                shear_strength_pa: s,
                radius_factor: 1.0,
                gap_tolerance: 0.1,
            },
            contact: ContactSpec {
                model: ContactModel::Linear,
                young_modulus_pa: e,
                poisson_ratio: 0.25,
                friction: 0.5,
                restitution: 0.5,
                shear_stiffness_ratio: alpha,
            },
        },
    }
}

#[test]
fn explore() {
    let k: f64 = std::env::var("K")
        .map(|v| v.parse().unwrap())
        .unwrap_or(12.0);
    let lam: f64 = std::env::var("LAM")
        .map(|v| v.parse().unwrap())
        .unwrap_or(1e-4);
    let alpha: f64 = std::env::var("ALPHA")
        .map(|v| v.parse().unwrap())
        .unwrap_or(0.25);
    let s: f64 = std::env::var("S")
        .map(|v| v.parse().unwrap())
        .unwrap_or(50e6);
    let r = k * 1.25e-3;
    let h = 2.0 * r;
    let e = 50e9;
    let c = (e / 2630.0f64).sqrt();
    let rate = lam * c * 2.0 / h;
    let sc = Scenario {
        version: SCENARIO_VERSION,
        name: "x".into(),
        seed: 1,
        scene: Scene::Ucs(UcsScene {
            rock: rock(e, alpha, s),
            specimen_radius_m: r,
            specimen_height_m: h,
            strain_rate_per_s: rate,
            max_strain: 0.02,
            damping: DampingSpec { local: 0.7 },
        }),
        run: RunSpec {
            duration_s: 0.02 / rate,
            time_step: TimeStepSpec::default(),
            force_interval_s: 0.02 / rate / 2000.0,
            snapshot_interval_s: 0.0,
            energy_interval_steps: 100,
            energy_error_limit: 0.5,
        },
    };
    let mut sc = sc;
    if std::env::var("BRAZ").is_ok() {
        sc.scene = Scene::Brazilian(BrazilianScene {
            rock: rock(e, alpha, s),
            disc_radius_m: r,
            thickness_m: r,
            platen_speed_m_s: lam * c,
            max_displacement_m: 0.05 * r,
            damping: DampingSpec { local: 0.7 },
        });
        sc.run.duration_s = 0.05 * r / (lam * c);
        sc.run.force_interval_s = sc.run.duration_s / 2000.0;
    }
    let t = std::time::Instant::now();
    let mut b = build(&sc).unwrap();
    println!(
        "build {:.2}s particles {} bonds {} dt {:e} steps {} every {}",
        t.elapsed().as_secs_f64(),
        b.info.particles,
        b.info.bonds,
        b.info.time_step_s,
        b.plan.total_steps,
        b.plan.force_every
    );
    let t = std::time::Instant::now();
    let res = run_lab(&mut b).unwrap();
    println!(
        "run {:.2}s steps {} broken {}",
        t.elapsed().as_secs_f64(),
        b.sim.step,
        b.sim.bonds_broken()
    );
    println!(
        "E {:?} nu {:?} ucs {:e} ratio {:e}",
        res.young_modulus_pa, res.poisson_ratio, res.strength_pa, res.loading_speed_ratio
    );
    let n = res.curve.len();
    for k in (0..n).step_by((n / 25).max(1)) {
        println!("{:.5e} {:.4e}", res.curve[k][0], res.curve[k][1]);
    }
}
