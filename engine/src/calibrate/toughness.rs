//! K_IC as an optional fifth target (`MacroProperties::fracture_toughness_pa_m05`).
//!
//! The bonded-particle model is scale free: at fixed micro-parameters (moduli
//! and strengths, Pa) and fixed specimen geometry in particle radii, stresses
//! do not depend on the absolute particle size, so a notched specimen's peak
//! load goes as σ·r̄² and its K_IC = Y' P_max √(π a) / (2 R B) as σt·√r̄.
//! With E, ν, UCS and σt met, K_IC is therefore fixed by the mean radius r̄
//! alone ("the size rule"), and a target K_IC names a radius:
//! r̄* = r̄ (K_target / K_measured)² ([`radius_for_toughness`]).
//!
//! The radii are the scenario's (they also set the scene's resolution), so the
//! search does not move them; it scales both bond strengths by
//! g = K_target / K_measured instead (K_IC is proportional to the strengths at
//! fixed stiffness, as UCS and σt are), measures K_IC again and refines g by a
//! secant in ln K against ln g (at most [`TRIES`] SCB tests; the closest is
//! kept), then measures E, ν, UCS and σt with the final strengths. UCS and σt
//! then move by g − 1 from their targets: the five are met together only at
//! r̄ = r̄*, which the result reports
//! ([`ToughnessFit`]). docs/rock-model.md, "K_IC as a target".
use super::*;

/// SCB specimen radius in mean particle radii (docs: at least ~20).
pub const SCB_RADII: f64 = 24.0;
/// Notch length, half span and thickness of the SCB specimen over its radius
/// (inside the ISRM formula's range).
const NOTCH_RATIO: f64 = 0.4;
const SPAN_RATIO: f64 = 0.8;
const THICKNESS_RATIO: f64 = 0.4;
/// Loader closing speed / √(E_bond/ρ) (as the UCS platens').
const SCB_SPEED_RATIO: f64 = 2e-5;
/// Most SCB tests of the strength-scaling search (each a few seconds).
pub(super) const TRIES: usize = 5;

/// The mean particle radius at which a rock whose K_IC is `k_measured` at mean
/// radius `r_mean` reaches `k_target` with the same micro-parameters
/// (K_IC ∝ σt √r̄ at fixed micro-parameters), m.
pub fn radius_for_toughness(r_mean: f64, k_measured: f64, k_target: f64) -> f64 {
    r_mean * (k_target / k_measured).powi(2)
}

/// Loader travel of an SCB specimen of radius `r`: 40× the elastic
/// displacement at the expected peak (stress ≈ K / √(π a)), as the Brazilian
/// test's travel, in [10⁻³, 0.2] r.
pub(super) fn scb_travel(k_expected: f64, e: f64, r: f64) -> f64 {
    let sigma = k_expected / (std::f64::consts::PI * NOTCH_RATIO * r).sqrt();
    (40.0 * sigma / e * 2.0 * r).clamp(1e-3 * r, 0.2 * r)
}

/// Most steps of the K_IC stage ([`TRIES`] SCB tests and one UCS + Brazilian
/// pair), in [`estimate_cost`]'s units: `dt` its step bound, `slow` its
/// factor for moments and slower platens, `ucs_run` and `brazilian_run` its
/// run lengths (the pair at the longest runs the lab allows).
pub(super) fn cost_steps(
    input: &CalibrationInput,
    dt: f64,
    slow: f64,
    ucs_run: &dyn Fn(f64) -> f64,
    brazilian_run: &dyn Fn(f64) -> f64,
) -> f64 {
    let Some(k) = input.target.fracture_toughness_pa_m05 else {
        return 0.0;
    };
    let r_mean = 0.5 * (input.radius_min_m + input.radius_max_m);
    let r = SCB_RADII * r_mean;
    let e = input.target.young_modulus_pa.max(f64::MIN_POSITIVE);
    let scb = 1.1 * scb_travel(k, e, r) / SCB_SPEED_RATIO / dt;
    let pair = ucs_run(0.05) + brazilian_run(0.2 * SPECIMEN_RADII * r_mean);
    slow * (TRIES as f64 * scb + pair)
}

/// The SCB scene of the calibration for bond `b` at `lab`'s rock.
fn scb_scene(lab: &Lab, b: &BondSpec, k_expected: f64, e: f64) -> ScbScene {
    let r_mean = 0.5 * (lab.rock.radius_min_m + lab.rock.radius_max_m);
    let r = SCB_RADII * r_mean;
    ScbScene {
        rock: lab.material(b),
        radius_m: r,
        thickness_m: THICKNESS_RATIO * r,
        notch_length_m: NOTCH_RATIO * r,
        half_span_m: SPAN_RATIO * r,
        loader_speed_m_s: SCB_SPEED_RATIO * lab.wave_speed(b),
        max_displacement_m: scb_travel(k_expected, e, r),
        damping: DampingSpec { local: DAMPING },
    }
}

/// One SCB test; returns K_IC, Pa·√m.
fn scb_test(lab: &mut Lab, b: &BondSpec, k_expected: f64, e: f64) -> Result<f64, EngineError> {
    let t0 = Instant::now();
    let s = scb_scene(lab, b, k_expected, e);
    let mut sc = scenario(Scene::Scb(s.clone()));
    sc.run.duration_s = 1.1 * s.max_displacement_m / s.loader_speed_m_s;
    let mut built = build_given(&sc, None, lab.cancel)?;
    let run = run_lab_sampled(&mut built, LAB_SAMPLES, DROP, lab.cancel)?;
    let res = lab.record("scb", b, run, t0);
    measured(res.fracture_toughness_pa_m05, "fracture toughness (SCB)")
}

/// The properties a calibration of `t` must meet: E, ν, UCS and σt for the
/// parallel law, E and the matched strength for the seed's; K_IC for both.
fn required(t: &MacroProperties) -> Vec<&'static str> {
    let mut names = match (t.law, t.match_strength) {
        (Some(BondLaw::Parallel), _) => vec![YOUNG_MODULUS, POISSON_RATIO, UCS, TENSILE_STRENGTH],
        (_, StrengthTarget::Ucs) => vec![YOUNG_MODULUS, UCS],
        _ => vec![YOUNG_MODULUS, TENSILE_STRENGTH],
    };
    names.push(FRACTURE_TOUGHNESS);
    names
}

/// Whether `c`'s fit of `name` is within the requirement (5 %; ν: 0.03).
fn met(c: &Calibration, name: &str) -> bool {
    c.fit(name).is_some_and(|f| {
        if name == POISSON_RATIO {
            (f.achieved - f.target).abs() <= 0.03
        } else {
            f.rel_error.abs() <= 0.05
        }
    })
}

/// The strength scale g and its K_IC: from K_IC `k0` at g = 1, `measure(g)`
/// (an SCB test) until K_IC is within [`TOLERANCE`] or [`TRIES`] tests ran;
/// the tried scale nearest the target.
fn search_scale(
    k0: f64,
    k_target: f64,
    mut measure: impl FnMut(f64) -> Result<f64, EngineError>,
) -> Result<(f64, f64), EngineError> {
    let mut tried = vec![(1.0, k0)];
    while tried.len() < TRIES && !within(closest(&tried, k_target).1, k_target) {
        let g = next_scale(&tried, k_target);
        tried.push((g, measure(g)?));
    }
    Ok(closest(&tried, k_target))
}

fn within(k: f64, k_target: f64) -> bool {
    (k / k_target - 1.0).abs() <= TOLERANCE
}

/// The tried (strength scale, K_IC) nearest the target in ln K.
fn closest(tried: &[(f64, f64)], k_target: f64) -> (f64, f64) {
    let miss = |&(_, k): &(f64, f64)| (k / k_target).ln().abs();
    *tried
        .iter()
        .min_by(|a, b| miss(a).total_cmp(&miss(b)))
        .expect("one SCB test")
}

/// The next strength scale: first proportional (K_IC ∝ strengths), then a
/// secant in ln K against ln g through the two tried scales nearest the
/// target, kept inside the tightest bracket of the target when there is one
/// (few bonds break in a small SCB, so K(g) is rough and can be steeper than
/// proportional: a proportional step alone overshot by 22 % on pick-small's
/// granite).
fn next_scale(tried: &[(f64, f64)], k_target: f64) -> f64 {
    let (g1, k1) = closest(tried, k_target);
    let ln_t = k_target.ln();
    let others: Vec<_> = tried.iter().copied().filter(|&(g, _)| g != g1).collect();
    let mut ln_g = g1.ln() + ln_t - k1.ln();
    if !others.is_empty() {
        let (g2, k2) = closest(&others, k_target);
        let slope = (k2.ln() - k1.ln()) / (g2.ln() - g1.ln());
        if slope.is_finite() && slope > 0.0 {
            ln_g = g1.ln() + (ln_t - k1.ln()) / slope;
        }
    }
    let below = tried.iter().filter(|p| p.1 < k_target).map(|p| p.0.ln());
    let above = tried.iter().filter(|p| p.1 > k_target).map(|p| p.0.ln());
    let (lo, hi) = (
        below.fold(f64::MIN, f64::max),
        above.fold(f64::MAX, f64::min),
    );
    if lo < hi && !(lo < ln_g && ln_g < hi) {
        ln_g = 0.5 * (lo + hi);
    }
    ln_g.exp()
}

/// Both bond strengths × `g`.
fn scaled(b: &BondSpec, g: f64) -> BondSpec {
    BondSpec {
        tensile_strength_pa: g * b.tensile_strength_pa,
        shear_strength_pa: g * b.shear_strength_pa,
        ..b.clone()
    }
}

/// Meet K_IC `k_target` on top of calibration `c` (module doc): returns `c`
/// with scaled strengths, every property re-measured, K_IC's fit added and
/// [`ToughnessFit`] set; `converged` only if all five are within 5 % (ν 0.03).
pub(super) fn fit_toughness(
    mut c: Calibration,
    k_target: f64,
    cancel: Cancel,
    progress: &mut dyn FnMut(&CalibrationStep),
) -> Result<Calibration, EngineError> {
    let t0 = Instant::now();
    let input = c.input.clone();
    let rock = &input.rock();
    let t = &input.target;
    let mut lab = new_lab(rock, t, cancel, progress)?;
    let base = c.micro_parameters.bond.clone();
    let e = c.achieved(YOUNG_MODULUS);
    if t.law == Some(BondLaw::Parallel) {
        lab.speed_scale = parallel::speed_scale(e / base.modulus_pa);
    }
    let k0 = scb_test(&mut lab, &base, k_target, e)?;
    let (g, k) = search_scale(k0, k_target, |g| {
        scb_test(&mut lab, &scaled(&base, g), k_target, e)
    })?;
    let bond = scaled(&base, g);
    if g != 1.0 {
        remeasure(&mut c, &mut lab, &bond, g)?;
    }
    let r_mean = 0.5 * (rock.radius_min_m + rock.radius_max_m);
    c.properties.insert(
        FRACTURE_TOUGHNESS.to_string(),
        PropertyFit::new(k_target, k),
    );
    c.converged = c.converged && required(t).iter().all(|name| met(&c, name));
    c.micro_parameters.contact = contact(&bond, t);
    c.micro_parameters.bond = bond;
    c.toughness = Some(ToughnessFit {
        unscaled_pa_m05: k0,
        strength_scale: g,
        radius_for_all_five_m: radius_for_toughness(r_mean, k0, k_target),
        scb_radius_m: SCB_RADII * r_mean,
    });
    c.iterations.append(&mut lab.log);
    c.wall_time_s += t0.elapsed().as_secs_f64();
    Ok(c)
}

/// E, ν, UCS and σt of `bond` (strengths × `g` of `c`'s), into `c`.
fn remeasure(
    c: &mut Calibration,
    lab: &mut Lab,
    bond: &BondSpec,
    g: f64,
) -> Result<(), EngineError> {
    let t = lab.target;
    let (ucs0, st0) = (c.achieved(UCS), c.achieved(TENSILE_STRENGTH));
    let e_t = t.young_modulus_pa;
    let u = lab.ucs("ucs", bond, parallel::ucs_strain(2.0 * g * ucs0, e_t))?;
    let e = measured(u.young_modulus_pa, "Young's modulus")?;
    let ucs = measured(Some(u.strength_pa), "UCS")?;
    let travel = parallel::brazilian_travel(g * st0, e_t, lab.r);
    let st = measured(
        Some(lab.brazilian(bond, travel)?.strength_pa),
        "Brazilian tensile strength",
    )?;
    let fits = [
        (YOUNG_MODULUS, PropertyFit::new(e_t, e)),
        (
            POISSON_RATIO,
            PropertyFit::new(t.poisson_ratio, u.poisson_ratio.unwrap_or(0.0)),
        ),
        (UCS, PropertyFit::new(t.ucs_pa, ucs)),
        (
            TENSILE_STRENGTH,
            PropertyFit::new(t.tensile_strength_pa, st),
        ),
    ];
    for (name, f) in fits {
        c.properties.insert(name.to_string(), f);
    }
    c.ucs_tensile_ratio = ucs / st;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The size rule inverts K_IC ∝ √r̄: at the radius it returns, the
    /// measured K_IC carried over by √(r̄*/r̄) is the target, for a rock too
    /// tough (r̄* < r̄) and too brittle (r̄* > r̄) alike.
    #[test]
    fn the_radius_for_toughness_carries_k_ic_to_the_target_by_the_square_root_law() {
        let r = 1.25e-3;
        for (k, k_t) in [(2.4e6, 1.5e6), (0.8e6, 1.5e6), (1.5e6, 1.5e6)] {
            let r_star = radius_for_toughness(r, k, k_t);
            let carried = k * (r_star / r).sqrt();
            assert!((carried / k_t - 1.0).abs() < 1e-12, "{carried} vs {k_t}");
            assert_eq!(r_star < r, k > k_t);
        }
        // Halving K_IC asks for a quarter of the radius.
        assert!((radius_for_toughness(r, 2.0, 1.0) - 0.25 * r).abs() < 1e-18);
    }

    /// K(g) steeper than proportional, as pick-small's granite measured it
    /// (K 11.94 MPa·√m at g = 1; 1.343 at g = 0.125 and 1.83 at g = 0.140,
    /// a local ln K / ln g slope of 2.8): the search ends within the tolerance
    /// and keeps the test nearest the target. The proportional refinement it
    /// replaces ended at +22 % on that rock after its three tests.
    #[test]
    fn the_strength_scale_search_meets_a_k_ic_steeper_than_proportional() {
        let target = 1.5e6;
        // Log-linear between the three measured points, extended at the ends.
        let points: [(f64, f64); 3] = [(0.125, 1.343e6), (0.140, 1.83e6), (1.0, 11.94e6)];
        let k_of = |g: f64| {
            let i = if g < 0.140 { 0 } else { 1 };
            let ((g1, k1), (g2, k2)) = (points[i], points[i + 1]);
            let slope = (k2 / k1).ln() / (g2 / g1).ln();
            k1 * (g / g1).powf(slope)
        };
        let mut tests = 0;
        let (g, k) = search_scale(k_of(1.0), target, |g| {
            tests += 1;
            Ok(k_of(g))
        })
        .unwrap();
        assert!(within(k, target), "K {k} after {tests} tests");
        assert!(tests < TRIES, "{tests} tests");
        assert_eq!(k, k_of(g));
        assert!((0.125..0.14).contains(&g), "g {g}");
    }

    /// A rough K(g) (±15 % noise on a proportional law, deterministic): the
    /// result is the tried point nearest the target, never a later, worse one,
    /// and the next scale stays inside the bracket the tests have found.
    #[test]
    fn the_strength_scale_search_keeps_the_nearest_test_and_its_bracket() {
        let target = 1.0e6;
        let noise = [1.0, 1.15, 0.85, 1.12, 0.88, 1.1];
        let mut n = 0;
        let mut seen = Vec::new();
        let (g, k) = search_scale(4.0e6, target, |g| {
            n += 1;
            let k = 4.0e6 * g * noise[n];
            seen.push((g, k));
            Ok(k)
        })
        .unwrap();
        let miss = |k: f64| (k / target).ln().abs();
        assert!(seen.iter().all(|&(_, kk)| miss(k) <= miss(kk)));
        assert!(miss(k) <= miss(4.0e6));
        assert!(seen.iter().any(|&(gg, _)| gg == g) || g == 1.0);
        let tried = [(0.2, 0.8e6), (0.3, 1.3e6)];
        let next = next_scale(&tried, target);
        assert!(0.2 < next && next < 0.3, "{next}");
    }
}
