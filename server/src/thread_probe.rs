//! How many threads a run steps on, measured at start-up on the built scene.
//!
//! Whether a second thread pays depends on the scene (its size, its stages)
//! and on how busy the machine is, so a fixed particles-per-thread rule is
//! wrong somewhere: on a quiet 2-core machine two threads already gain at
//! 1,713 particles, on a loaded one they lose at 6,875. Before the first step,
//! a copy of the built simulation steps a few short rounds on one thread and
//! on the requested count, alternately (so a change of load hits both), and the
//! run takes the faster. The copy is dropped: the run itself starts from the
//! untouched state, and its results do not depend on the thread count anyway.
use rockcut_engine::Simulation;
use std::time::Instant;

/// Steps per round and rounds per candidate: about 4 ms of work for a
/// 2,000-sphere scene, a fraction of a second for the largest.
const PROBE_STEPS: u32 = 20;
const PROBE_ROUNDS: usize = 3;

/// More threads are taken only if their median round is this much faster:
/// a tie costs the machine a core for nothing.
const MIN_GAIN: f64 = 1.05;

/// Above this many particles the requested count is taken without a probe:
/// such scenes gain from threads (1.9–2.0× at 40,000 on two cores, README
/// "Speed"), and the probe's copy would double a large scene's memory.
const PROBE_MAX_PARTICLES: usize = 100_000;

/// The threads the run steps on, at most `requested`: 1 or `requested`,
/// whichever steps `sim` faster now. A probe step that fails (the scene is
/// unstable) leaves the decision to the run: it gets `requested`.
pub fn stepping_threads(requested: usize, sim: &Simulation) -> usize {
    let requested = requested.max(1);
    if requested == 1 || sim.particles.is_empty() {
        return 1;
    }
    if sim.particles.len() > PROBE_MAX_PARTICLES {
        return requested;
    }
    let pools = [1, requested].map(|n| rayon::ThreadPoolBuilder::new().num_threads(n).build());
    let [Ok(one), Ok(many)] = pools else {
        return requested;
    };
    let mut probe = sim.clone();
    let mut rounds = [Vec::new(), Vec::new()];
    for _ in 0..PROBE_ROUNDS {
        for (k, pool) in [&one, &many].into_iter().enumerate() {
            match pool.install(|| time_round(&mut probe)) {
                Some(s) => rounds[k].push(s),
                None => return requested,
            }
        }
    }
    choose(requested, &rounds[0], &rounds[1])
}

/// Wall time of `PROBE_STEPS` steps, s; None if a step fails.
fn time_round(sim: &mut Simulation) -> Option<f64> {
    let t = Instant::now();
    for _ in 0..PROBE_STEPS {
        sim.step().ok()?;
    }
    Some(t.elapsed().as_secs_f64())
}

/// `requested` if its median round beats one thread's by [`MIN_GAIN`], else 1.
fn choose(requested: usize, one_s: &[f64], many_s: &[f64]) -> usize {
    if median(many_s) * MIN_GAIN < median(one_s) {
        requested
    } else {
        1
    }
}

fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::INFINITY)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn more_threads_only_when_their_median_is_clearly_faster() {
        // Median 1.0 s on one thread; 0.9 s on two is > 5 % faster.
        assert_eq!(choose(2, &[1.0, 1.2, 0.8], &[0.9, 0.5, 2.0]), 2);
        // 0.97 s is within the 5 % margin: one thread.
        assert_eq!(choose(2, &[1.0, 1.0, 1.0], &[0.97, 0.97, 0.97]), 1);
        // Slower on more threads (a loaded machine): one thread.
        assert_eq!(choose(8, &[1.0, 1.0, 1.0], &[1.4, 0.6, 1.3]), 1);
        // One outlier round does not decide: the median does.
        assert_eq!(choose(2, &[1.0, 9.0, 1.0], &[0.5, 0.5, 0.5]), 2);
    }

    #[test]
    fn a_built_scene_is_probed_on_both_counts_and_gets_one_of_them() {
        let s: rockcut_proto::Scenario =
            serde_json::from_str(include_str!("../../scenarios/tiny-cut.json")).unwrap();
        let sim = rockcut_engine::build(&s).unwrap().sim;
        let threads = stepping_threads(2, &sim);
        assert!(threads == 1 || threads == 2, "{threads} threads");
        // One thread asked for (or none): no probe, one thread.
        assert_eq!(stepping_threads(1, &sim), 1);
        assert_eq!(stepping_threads(0, &sim), 1);
    }
}
