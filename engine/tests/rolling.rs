//! Rolling disc cutters (issue 18, item 1): a free disc pressed into a flat bed
//! of fixed spheres and pulled along rolls without slipping at v/R; a bearing
//! torque slows a lifted disc at T/I and, on the bed, is balanced by a rolling
//! drag T/R; the energy ledger closes with the spin's kinetic energy and the
//! bearing's work.
use rockcut_engine::particles::{Particles, Vec3};
use rockcut_engine::rolling::{axial_inertia, Roller, Rollers, SpinMode};
use rockcut_engine::scene::tool_of;
use rockcut_engine::{Settings, Simulation};
use rockcut_proto::*;

const R_DISC: f64 = 0.05;
const R_BED: f64 = 0.002;
const SPEED: f64 = 1.0;
const DT: f64 = 2e-6;

fn settings() -> Settings {
    Settings {
        dt: DT,
        gravity: Vec3::zeros(),
        local_damping: 0.0,
        skin: 0.2 * R_BED,
        energy_interval: 100,
        energy_error_limit: 10.0,
        max_speed: 1e4,
        domain: None,
    }
}

/// A free disc (axle y, travel +x) at `height` of its axle, with bearing torque `tb`.
fn disc(height: f64, inertia: f64, tb: f64) -> rockcut_engine::tools::Tool {
    let spec = ToolSpec {
        name: "disc".into(),
        shape: ToolShape::DiscCutter {
            radius_m: R_DISC,
            tip_width_m: 0.01,
            flank_half_angle_rad: 0.3,
            hub_radius_m: 0.5 * R_DISC,
            segments: 96,
        },
        position_m: [0.0, 0.0, height],
        rotation_rad: [0.0; 3],
        velocity_m_s: [SPEED, 0.0, 0.0],
        angular_velocity_rad_s: [0.0; 3],
        contact: ToolContactSpec {
            stiffness_modulus_pa: 10e9,
            friction: 0.8,
            restitution: 1.0,
            shear_stiffness_ratio: 0.25,
            model: ContactModel::Linear,
        },
    };
    let mut tool = tool_of(&spec, "tool", None).unwrap();
    let mode = SpinMode::Free {
        inertia_kg_m2: inertia,
        bearing_torque_nm: tb,
    };
    tool.rollers = Some(Rollers {
        part: vec![0; tool.mesh.triangles.len()],
        rollers: vec![Roller::new(
            Vec3::zeros(),
            Vec3::y(),
            -Vec3::z(),
            R_DISC,
            mode,
        )],
    });
    tool
}

/// Three touching rows of fixed spheres along x, top at z = 2 r.
fn bed() -> Particles {
    let mut p = Particles::default();
    for row in -1..=1 {
        for k in 0..30 {
            let x = -0.01 + 2.0 * R_BED * k as f64;
            p.push(
                Vec3::new(x, 2.0 * R_BED * row as f64, R_BED),
                R_BED,
                0,
                2700.0,
            );
        }
    }
    for i in 0..p.len() {
        p.prescribe(i, Vec3::zeros(), Vec3::zeros());
    }
    p
}

/// Mean spin (rad/s) and mean drag along the cut on the disc (N) over the second
/// half of 0.04 m of travel on the bed, and the run's worst energy error.
fn roll(tb: f64) -> (f64, f64, f64) {
    let depth = 0.2 * R_BED;
    let tool = disc(2.0 * R_BED + R_DISC - depth, 2e-4, tb);
    let mut sim = Simulation::new(bed(), None, None, vec![tool], settings());
    let steps = (0.04 / SPEED / DT) as usize;
    let (mut spin, mut drag) = (0.0, 0.0);
    for s in 0..steps {
        sim.step().unwrap();
        if s >= steps / 2 {
            let r = &sim.tools[0].rollers.as_ref().unwrap().rollers[0];
            spin += r.spin_rad_s;
            drag -= r.force.x;
        }
    }
    let n = (steps - steps / 2) as f64;
    (spin / n, drag / n, sim.energy.worst_error)
}

#[test]
fn free_disc_rolls_on_a_fixed_bed_at_v_over_r_and_bearing_drag_is_t_over_r() {
    let (spin, drag0, err0) = roll(0.0);
    let want = SPEED / R_DISC;
    // The rim touches the bed over a chord of ±√(2 R δ) (±0.13 rad), so the
    // rolling radius lies within 1 % of R: tolerance 1 %.
    assert!(
        (spin / want - 1.0).abs() < 0.01,
        "spin {spin} rad/s, v/R {want} rad/s"
    );
    assert!(err0 < 1e-3, "energy error {err0}");
    let tb = 2.0;
    let (spin_b, drag_b, err_b) = roll(tb);
    eprintln!(
        "spin {spin} / {spin_b} rad/s (v/R {want}); drag {drag0} / {drag_b} N (T/R {})",
        tb / R_DISC
    );
    // Steady rolling: the bed's drag at the rim balances the bearing, F R = T.
    let want_drag = tb / R_DISC;
    assert!(
        ((drag_b - drag0) / want_drag - 1.0).abs() < 0.05,
        "drag {drag_b} N (free: {drag0} N), T/R {want_drag} N"
    );
    assert!((spin_b / want - 1.0).abs() < 0.02, "spin {spin_b} rad/s");
    assert!(err_b < 1e-3, "energy error {err_b}");
}

#[test]
fn bearing_torque_slows_a_lifted_disc_at_t_over_i_and_stops_it() {
    let (inertia, tb, w0) = (0.01, 0.5, 50.0);
    let mut tool = disc(1.0, inertia, tb);
    tool.velocity = Vec3::zeros();
    tool.rollers.as_mut().unwrap().rollers[0].spin_rad_s = w0;
    let mut far = Particles::default();
    far.push(Vec3::new(0.0, 0.0, -1.0), R_BED, 0, 2700.0);
    let mut s = settings();
    s.dt = 1e-4;
    let mut sim = Simulation::new(far, None, None, vec![tool], s);
    let spin = |sim: &Simulation| sim.tools[0].rollers.as_ref().unwrap().rollers[0].spin_rad_s;
    // The first step has no increment (dt_slip = 0, as for every contact).
    let n = 5000;
    for _ in 0..n {
        sim.step().unwrap();
    }
    let want = w0 - (n - 1) as f64 * 1e-4 * tb / inertia;
    assert!(
        (spin(&sim) - want).abs() < 1e-9 * w0,
        "{} vs {want}",
        spin(&sim)
    );
    // Past the stop (at 1 s) it stays at rest: the bearing never reverses it.
    for _ in 0..6000 {
        sim.step().unwrap();
    }
    assert_eq!(spin(&sim), 0.0);
    let ke0 = 0.5 * inertia * w0 * w0;
    assert!(
        (sim.energy.friction_j / ke0 - 1.0).abs() < 1e-9,
        "bearing work {} J, initial spin energy {ke0} J",
        sim.energy.friction_j
    );
    assert!(sim.energy.worst_error < 1e-9, "{}", sim.energy.worst_error);
}

#[test]
fn disc_inertia_from_its_mesh_matches_the_revolved_profile() {
    // A flat disc (no flank): a prism of width w on the 96-gon of radius R.
    let m = rockcut_engine::mesh::TriMesh::disc_cutter(0.2, 0.02, 0.0, 0.1, 96).unwrap();
    let i = axial_inertia(&m, &Vec3::zeros(), &Vec3::y(), 7850.0);
    let k = 2.0 * std::f64::consts::PI / 96.0;
    // Exact for the prism on the regular 96-gon: ∫ρ² dA = n R⁴ sin k (2 + cos k)/12.
    let n = 96.0;
    let area_r2 = n / 12.0 * 0.2f64.powi(4) * k.sin() * (2.0 + k.cos());
    let want = 7850.0 * 0.02 * area_r2;
    assert!((i / want - 1.0).abs() < 1e-9, "{i} vs {want}");
}

/// `tbm-small` with free rolling cutters: a run restored from a checkpoint
/// (through JSON) continues bit-identically, spins included, and the cutters
/// start at their rolling spin ω = −Ω r_k / R.
#[test]
fn tbm_rolling_cutters_restart_bit_identically_from_a_checkpoint() {
    let text = include_str!("../../scenarios/tbm-small.json");
    let mut s: Scenario = serde_json::from_str(text).unwrap();
    let Scene::Tbm(t) = &mut s.scene else {
        panic!("tbm-small is a tbm scene")
    };
    t.cutter.rolling = Some(RollingSpec {
        mode: RollingMode::Free,
        bearing_torque_nm: 10.0,
        moment_of_inertia_kg_m2: None,
        density_kg_m3: 7850.0,
    });
    let (omega, radii, rc) = (
        t.rotation_rpm * t.time_scaling * std::f64::consts::PI / 30.0,
        t.cutter_positions_m.clone(),
        t.cutter.radius_m,
    );
    s.validate().unwrap();
    let fresh = || rockcut_engine::build(&s).unwrap().sim;
    let spins = |sim: &Simulation| -> Vec<f64> {
        let r = sim.tools[0].rollers.as_ref().unwrap();
        r.rollers.iter().map(|r| r.spin_rad_s).collect()
    };
    let mut whole = fresh();
    for (w, r) in spins(&whole).iter().zip(&radii) {
        assert!(
            (w + omega * r / rc).abs() < 1e-9 * omega,
            "{w} vs {}",
            -omega * r / rc
        );
    }
    for _ in 0..40 {
        whole.step().unwrap();
    }
    let bytes = serde_json::to_vec(&whole.checkpoint()).unwrap();
    for _ in 0..40 {
        whole.step().unwrap();
    }
    let mut resumed = fresh();
    resumed
        .restore(serde_json::from_slice(&bytes).unwrap())
        .unwrap();
    for _ in 0..40 {
        resumed.step().unwrap();
    }
    assert_eq!(spins(&resumed), spins(&whole));
    assert_eq!(resumed.particles.pos, whole.particles.pos);
    assert_eq!(resumed.tools[0].force, whole.tools[0].force);
}

/// A small linear cut with a rolling disc (kinematic or free): its per-cutter
/// interval samples, sent to the observer after each interval's forces.
fn rolling_cut(mode: &str) -> Scenario {
    let text = include_str!("../../scenarios/tiny-rolling-cut.json");
    let mut v: serde_json::Value = serde_json::from_str(text).unwrap();
    v["scene"]["cutter"]["rolling"]["mode"] = mode.into();
    serde_json::from_value(v).unwrap()
}

#[derive(Default)]
struct Cutters {
    forces: Vec<rockcut_proto::ForceSample>,
    cutters: Vec<Vec<rockcut_proto::CutterSample>>,
}

impl rockcut_engine::Observer for Cutters {
    fn forces(&mut self, s: &[rockcut_proto::ForceSample]) {
        self.forces.extend_from_slice(s);
    }
    fn cutters(&mut self, s: &[rockcut_proto::CutterSample]) {
        assert_eq!(
            self.forces.last().map(|f| f.time_s),
            Some(s[0].time_s),
            "after the forces of its interval"
        );
        self.cutters.push(s.to_vec());
    }
}

/// The interval samples are interval means: weighted by their steps they give
/// the run means of `scene_outputs` (to rounding, 1e-9 of the peak), and a
/// kinematic disc's spin is −v/R in every interval (1e-12).
#[test]
fn per_cutter_interval_samples_add_up_to_the_run_means() {
    for mode in ["kinematic", "free"] {
        let s = rolling_cut(mode);
        let built = rockcut_engine::build(&s).unwrap();
        let (plan, mut sim) = (built.plan, built.sim);
        let mut obs = Cutters::default();
        sim.run(&plan, &mut obs).unwrap();
        assert_eq!(
            obs.cutters.len(),
            obs.forces.len(),
            "{mode}: one per interval"
        );
        assert!(
            obs.cutters.len() > 5,
            "{mode}: {} intervals",
            obs.cutters.len()
        );
        let summary = sim.summary(s.scene.kind(), 0.0);
        let out = |k: &str| summary.scene_outputs[&format!("cutter_cutter0_{k}")];
        // Every interval is `force_every` steps but the last, which may be shorter.
        let every = plan.force_every as f64;
        let total = sim.step as f64;
        let steps = |i: usize| match i + 1 == obs.cutters.len() {
            true => total - every * i as f64,
            false => every,
        };
        let weighted = |f: &dyn Fn(&rockcut_proto::CutterSample) -> f64| {
            obs.cutters
                .iter()
                .enumerate()
                .map(|(i, c)| f(&c[0]) * steps(i))
                .sum::<f64>()
                / total
        };
        for (axis, f) in [
            (
                "normal",
                &(|c: &rockcut_proto::CutterSample| c.normal_n) as &dyn Fn(&_) -> f64,
            ),
            ("rolling", &|c: &rockcut_proto::CutterSample| c.rolling_n),
            ("side", &|c: &rockcut_proto::CutterSample| c.side_n),
        ] {
            let (mean, peak) = (
                out(&format!("mean_{axis}_n")),
                out(&format!("peak_{axis}_n")),
            );
            let got = weighted(f);
            assert!(
                (got - mean).abs() <= 1e-9 * peak.abs().max(1.0),
                "{mode} {axis}: {got} vs {mean}"
            );
        }
        assert!(
            out("mean_normal_n") > 0.0,
            "{mode}: the rock pushes the disc up"
        );
        let spin = weighted(&|c| c.spin_rad_s);
        assert!((spin - out("mean_spin_rad_s")).abs() <= 1e-9 * spin.abs().max(1.0));
        if mode == "kinematic" {
            let (v, r) = (10.0, 0.04);
            for c in &obs.cutters {
                assert!(
                    (c[0].spin_rad_s.abs() - v / r).abs() < 1e-12 * v / r,
                    "rolls at v/R: {}",
                    c[0].spin_rad_s
                );
            }
        }
    }
}
