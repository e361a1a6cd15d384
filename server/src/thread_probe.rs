//! How many threads a run steps on, measured on the run's own steps as it goes.
//!
//! Whether a second thread pays depends on the scene (its size, its stages),
//! on what the scene is doing (a cutting tool in the air against one deep in
//! the rock) and on how busy the machine is, so a fixed particles-per-thread
//! rule, or one measurement at start-up, is wrong somewhere: a hybrid pick
//! gains 1.1× from two threads before the cut and 1.7× in it. So the run
//! steps in stretches: every [`RECHECK_EVERY_S`] of wall time a short stretch
//! on one thread and one on the requested count (in alternating order, so a
//! change of load hits both) are timed per step, and until the next check the
//! run steps on the count whose median over the last [`RATIOS_KEPT`] checks
//! is faster. The results do not depend on the thread count (bit for bit), so
//! switching mid-run changes nothing but the wall time.
use rockcut_engine::{EngineError, Observer, RunEnd, RunPlan, Simulation, StopClock};
use std::collections::VecDeque;
use std::time::Instant;

/// Wall time between two checks, s: a check's slower stretch costs about
/// [`PROBE_STRETCH_S`] × (its slowdown − 1), so about 1 % of the run for a
/// slowdown of 1.7×.
const RECHECK_EVERY_S: f64 = 2.0;
/// Wall time of each of a check's two stretches, s.
const PROBE_STRETCH_S: f64 = 0.03;
/// Steps of a probe stretch (or a stretch) before a step time is known.
const FIRST_PROBE_STEPS: u64 = 20;
/// Checks at the start (the run has no history yet) and checks whose ratios
/// decide (the median of the last three: one outlier does not).
const FIRST_CHECKS: usize = 3;
const RATIOS_KEPT: usize = 3;

/// More threads are taken only if their median is this much faster: a tie
/// costs the machine a core for nothing.
const MIN_GAIN: f64 = 1.05;

/// Above this many particles the requested count is taken without checks:
/// such scenes gain from threads (1.9–2.0× at 40,000 on two cores, README
/// "Speed").
const PROBE_MAX_PARTICLES: usize = 100_000;

/// How a run went on its thread counts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ThreadUse {
    /// Steps on one thread and on the requested count.
    pub steps_on_one: u64,
    pub steps_on_requested: u64,
    pub requested: usize,
}

impl ThreadUse {
    /// The count that stepped the most steps (the result's `stepping_threads`).
    pub fn mostly(&self) -> usize {
        if self.steps_on_requested > self.steps_on_one {
            self.requested
        } else {
            1
        }
    }

    fn steps_mut(&mut self, threads: usize) -> &mut u64 {
        if threads == 1 {
            &mut self.steps_on_one
        } else {
            &mut self.steps_on_requested
        }
    }
}

/// [`Simulation::run`] on the current rayon pool (`requested` threads) or on
/// one thread, whichever steps `sim` faster now, checked as the run goes.
pub fn run_adaptive(
    requested: usize,
    sim: &mut Simulation,
    plan: &RunPlan,
    obs: &mut (dyn Observer + Send),
) -> (Result<RunEnd, EngineError>, ThreadUse) {
    let requested = requested.max(1);
    let mut used = ThreadUse {
        requested,
        ..Default::default()
    };
    let checked =
        requested > 1 && !sim.particles.is_empty() && sim.particles.len() <= PROBE_MAX_PARTICLES;
    let one = checked
        .then(|| rayon::ThreadPoolBuilder::new().num_threads(1).build().ok())
        .flatten();
    let Some(one) = one else {
        let start = sim.step;
        let end = sim.run(plan, obs);
        *used.steps_mut(requested) += sim.step - start;
        return (end, used);
    };
    let end = run_checked(&one, sim, plan, obs, &mut used);
    (end, used)
}

/// The run in stretches, on one thread (`one`) or the current pool, as the
/// checks choose; `used` counts the steps on each.
fn run_checked(
    one: &rayon::ThreadPool,
    sim: &mut Simulation,
    plan: &RunPlan,
    obs: &mut (dyn Observer + Send),
    used: &mut ThreadUse,
) -> Result<RunEnd, EngineError> {
    let mut pace = Pace::new(used.requested);
    let mut clock = StopClock::new(rockcut_engine::STOP_CHECK_WALL_S);
    // Steps at most `steps` on `threads`: how the run ended (None: it goes
    // on) and the wall time and steps of the stretch.
    let mut stretch = |threads: usize, steps: u64, sim: &mut Simulation| {
        let (start, t) = (sim.step, Instant::now());
        let end = if threads == 1 {
            one.install(|| sim.run_for(plan, obs, steps, &mut clock))
        } else {
            sim.run_for(plan, obs, steps, &mut clock)
        };
        let stepped = sim.step - start;
        *used.steps_mut(threads) += stepped;
        end.map(|end| (end, t.elapsed().as_secs_f64(), stepped))
    };
    loop {
        for threads in pace.check_order() {
            let (end, wall_s, stepped) = stretch(threads, pace.probe_steps(), sim)?;
            if let Some(end) = end {
                return Ok(end);
            }
            pace.timed(threads, wall_s, stepped);
        }
        if let Some(threads) = pace.decide() {
            if let (Some(end), ..) = stretch(threads, pace.stretch_steps(), sim)? {
                return Ok(end);
            }
        }
    }
}

/// The checks' measurements and the choice they make.
struct Pace {
    requested: usize,
    /// Wall time per step on the requested count over one thread's, per check.
    ratios: VecDeque<f64>,
    /// This check's seconds per step on one thread and on the requested count.
    step_s: [Option<f64>; 2],
    checks: usize,
    chosen: usize,
}

impl Pace {
    fn new(requested: usize) -> Pace {
        Pace {
            requested,
            ratios: VecDeque::new(),
            step_s: [None, None],
            checks: 0,
            chosen: requested,
        }
    }

    /// The two counts of the next check, which one first alternating.
    fn check_order(&self) -> [usize; 2] {
        if self.checks.is_multiple_of(2) {
            [1, self.requested]
        } else {
            [self.requested, 1]
        }
    }

    /// Seconds per step of the step time known best (the chosen count's).
    fn known_step_s(&self) -> Option<f64> {
        let [one, many] = self.step_s;
        if self.chosen == 1 {
            one.or(many)
        } else {
            many.or(one)
        }
    }

    fn probe_steps(&self) -> u64 {
        self.known_step_s()
            .map_or(FIRST_PROBE_STEPS, |s| steps_for(PROBE_STRETCH_S, s))
    }

    fn stretch_steps(&self) -> u64 {
        self.known_step_s()
            .map_or(FIRST_PROBE_STEPS, |s| steps_for(RECHECK_EVERY_S, s))
    }

    fn timed(&mut self, threads: usize, wall_s: f64, steps: u64) {
        if steps > 0 {
            self.step_s[usize::from(threads != 1)] = Some(wall_s / steps as f64);
        }
    }

    /// Close a check: its ratio joins the last ones, and the count for the
    /// stretch until the next check is chosen (None: take another check first,
    /// as the run's first ones do).
    fn decide(&mut self) -> Option<usize> {
        if let [Some(one), Some(many)] = self.step_s {
            self.ratios.push_back(many / one);
            if self.ratios.len() > RATIOS_KEPT {
                self.ratios.pop_front();
            }
        }
        self.checks += 1;
        let ratios: Vec<f64> = self.ratios.iter().copied().collect();
        self.chosen = choose(self.requested, &ratios);
        (self.checks >= FIRST_CHECKS).then_some(self.chosen)
    }
}

/// Steps that take about `wall_s` at `step_s` a step (at least 1).
fn steps_for(wall_s: f64, step_s: f64) -> u64 {
    let n = (wall_s / step_s.max(1e-9)).round();
    (n.min(1e9) as u64).max(1)
}

/// `requested` if the median ratio (its wall per step over one thread's)
/// shows it [`MIN_GAIN`] faster, else 1 (also with no ratio yet).
fn choose(requested: usize, ratios: &[f64]) -> usize {
    if median(ratios) * MIN_GAIN < 1.0 {
        requested
    } else {
        1
    }
}

/// The median (the upper one of an even count: the cautious side here).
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
        // Ratios (many / one) with median 0.9: > 5 % faster.
        assert_eq!(choose(2, &[0.9, 0.5, 2.0]), 2);
        // 0.97 is within the 5 % margin: one thread.
        assert_eq!(choose(2, &[0.97, 0.97, 0.97]), 1);
        // Slower on more threads (a loaded machine): one thread.
        assert_eq!(choose(8, &[1.4, 0.6, 1.3]), 1);
        // One outlier check does not decide: the median does.
        assert_eq!(choose(2, &[0.5, 9.0, 0.5]), 2);
        // No check yet, or two that disagree: the cautious one thread.
        assert_eq!(choose(2, &[]), 1);
        assert_eq!(choose(2, &[0.5, 1.2]), 1);
    }

    #[test]
    fn a_check_switches_the_run_when_the_other_count_becomes_faster() {
        let mut pace = Pace::new(2);
        // Before the cut: two threads no faster (three checks, then a choice).
        for _ in 0..FIRST_CHECKS - 1 {
            pace.timed(1, 1.0, 100);
            pace.timed(2, 1.0, 100);
            assert_eq!(pace.decide(), None);
        }
        pace.timed(1, 1.0, 100);
        pace.timed(2, 1.0, 100);
        assert_eq!(pace.decide(), Some(1));
        // Stretches are sized from the chosen count's step time (0.01 s).
        let steps_at = |step_s: f64, wall_s: f64| (wall_s / step_s).round() as u64;
        assert_eq!(pace.stretch_steps(), steps_at(0.01, RECHECK_EVERY_S));
        assert_eq!(pace.probe_steps(), steps_at(0.01, PROBE_STRETCH_S));
        // In the cut two threads gain 1.7×: one check is not enough to move
        // the median, two are.
        pace.timed(1, 1.7, 100);
        pace.timed(2, 1.0, 100);
        assert_eq!(pace.decide(), Some(1));
        pace.timed(2, 1.0, 100);
        pace.timed(1, 1.7, 100);
        assert_eq!(pace.decide(), Some(2));
        // Now two threads' 0.01 s a step sizes them, not one thread's 0.017 s.
        assert_eq!(pace.stretch_steps(), steps_at(0.01, RECHECK_EVERY_S));
        // The order of a check's two stretches alternates.
        assert_ne!(pace.check_order(), Pace::new(2).check_order());
    }

    #[test]
    fn the_run_ends_as_a_plain_run_does_and_counts_its_steps() {
        let s: rockcut_proto::Scenario =
            serde_json::from_str(include_str!("../../scenarios/tiny-cut.json")).unwrap();
        let built = rockcut_engine::build(&s).unwrap();
        let plan = built.plan.clone();
        let mut plain = built.sim.clone();
        let mut adaptive = built.sim;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let end_plain = plain.run(&plan, &mut rockcut_engine::NullObserver);
        let (end, used) = pool
            .install(|| run_adaptive(2, &mut adaptive, &plan, &mut rockcut_engine::NullObserver));
        assert_eq!(end.unwrap(), end_plain.unwrap());
        assert_eq!(adaptive.step, plain.step);
        assert_eq!(used.steps_on_one + used.steps_on_requested, plain.step);
        assert_eq!(
            crate::bench::state_checksum(&adaptive.particles),
            crate::bench::state_checksum(&plain.particles)
        );
        // The run's first check stepped on both counts, so the bits above
        // held across a switch of thread pool mid-run.
        assert!(used.steps_on_one >= FIRST_PROBE_STEPS, "{used:?}");
        assert!(used.steps_on_requested >= FIRST_PROBE_STEPS, "{used:?}");
        assert!(used.mostly() == 1 || used.mostly() == 2);
        // One thread asked for: no checks, every step on it.
        let mut fresh = rockcut_engine::build(&s).unwrap().sim;
        let (_, used) = run_adaptive(1, &mut fresh, &plan, &mut rockcut_engine::NullObserver);
        assert_eq!(used.steps_on_one, plain.step);
        assert_eq!(used.mostly(), 1);
    }
}
