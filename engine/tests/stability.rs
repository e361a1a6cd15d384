//! The time step is checked up front, and numerical trouble stops the run with the
//! step, the particle and the cause — never a silent blow-up.
mod common;
use rockcut_engine::EngineError;

#[test]
fn a_time_step_above_the_critical_one_is_refused_with_the_field() {
    let s = common::bonded_block(300, 1e30, 0.05);
    let crit = rockcut_engine::build(&s).unwrap().info.critical_step_s;
    let mut s2 = s.clone();
    s2.run.time_step.fixed_s = Some(10.0 * crit);
    match rockcut_engine::build(&s2) {
        Err(EngineError::Invalid { field, reason }) => {
            assert_eq!(field, "run.time_step.fixed_s");
            assert!(
                reason.contains("critical") && reason.contains("force"),
                "{reason}"
            );
        }
        Err(e) => panic!("wrong error {e}"),
        Ok(_) => panic!("a step 10x the critical one was accepted"),
    }
    let mut s3 = s.clone();
    s3.run.time_step.fixed_s = Some(0.9 * crit);
    assert!(rockcut_engine::build(&s3).is_ok());
}

#[test]
fn a_forced_step_ten_times_critical_stops_as_unstable_naming_step_and_particle() {
    let mut s = common::bonded_block(300, 1e30, 0.05);
    let crit = rockcut_engine::build(&s).unwrap().info.critical_step_s;
    s.run.time_step.fixed_s = Some(10.0 * crit);
    s.run.time_step.force = true;
    let mut sim = rockcut_engine::build(&s).unwrap().sim;
    let n = sim.particles.len();
    let err = (0..100_000)
        .find_map(|_| sim.step().err())
        .expect("must not run on silently");
    match err {
        EngineError::Unstable {
            step,
            particle,
            cause,
            ..
        } => {
            assert!(step > 0 && step < 100_000);
            assert!(particle < n);
            assert!(!cause.is_empty());
            let msg = format!(
                "{}",
                EngineError::Unstable {
                    step,
                    time_s: 0.0,
                    particle,
                    cause
                }
            );
            assert!(
                msg.contains(&format!("step {step}"))
                    && msg.contains(&format!("particle {particle}")),
                "{msg}"
            );
        }
        e => panic!("wrong error {e}"),
    }
}

#[test]
fn the_stable_step_at_0_9_of_critical_keeps_the_energy_balance() {
    let mut s = common::bonded_block(300, 1e30, 0.05);
    let crit = rockcut_engine::build(&s).unwrap().info.critical_step_s;
    s.run.time_step.fixed_s = Some(0.9 * crit);
    let mut sim = rockcut_engine::build(&s).unwrap().sim;
    for _ in 0..20_000 {
        sim.step().unwrap();
    }
    assert!(
        sim.energy.worst_error < 1e-2,
        "energy balance error {:e}",
        sim.energy.worst_error
    );
}

#[test]
fn a_nan_velocity_is_caught_in_the_step_it_appears_and_names_the_particle() {
    let s = common::bonded_block(300, 1e30, 0.05);
    let mut sim = rockcut_engine::build(&s).unwrap().sim;
    for _ in 0..10 {
        sim.step().unwrap();
    }
    sim.particles.vel[17].y = f64::NAN;
    let b = sim.bonds.as_ref().unwrap();
    let mut suspects: Vec<usize> = b
        .adjacency
        .row(17)
        .iter()
        .map(|&e| {
            let p = &b.params[(e >> 1) as usize];
            (if e & 1 == 0 { p.j } else { p.i }) as usize
        })
        .collect();
    suspects.push(17);
    match sim.step() {
        Err(EngineError::Unstable {
            step,
            particle,
            cause,
            ..
        }) => {
            assert_eq!(step, 10);
            assert!(cause.contains("non-finite"), "{cause}");
            // The NaN spreads through bonds within the step; the first bad particle is named.
            assert!(
                suspects.contains(&particle),
                "particle {particle} is not 17 or a bonded neighbour"
            );
        }
        other => panic!("expected Unstable, got {other:?}"),
    }
}
