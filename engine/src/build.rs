//! Building a scene from a scenario: the scenario is validated, then the
//! generic kind goes to [`crate::scene::build_generic`] and each named kind to
//! its builder in [`crate::scenes`]. A build is pure and fast: a rock given by
//! macro properties comes with its [`Calibration`] (the calibration is a phase
//! of its own, run before by the caller: see [`crate::calibrate`]).
use crate::calibration::{Calibration, CalibrationInput, POISSON_RATIO, YOUNG_MODULUS};
use crate::cancel::{never, Cancel};
use crate::error::EngineError;
use crate::packing::Packing;
use crate::scene::build_generic;
pub use crate::scene::BuiltScene;
use crate::scenes::{cutting, fracture, lab, tbm, BuildContext, ResolvedRock};
use crate::timestep::{check_interval, choose_time_step, fe_substeps};
use rockcut_proto::*;

/// The rock of a named scene (None for the generic scene, which has micro-parameters).
pub fn scene_rock(scene: &Scene) -> Option<&RockMaterial> {
    match scene {
        Scene::Generic(_) => None,
        Scene::LinearCutting(s) => Some(&s.rock),
        Scene::PickCutting(s) => Some(&s.rock),
        Scene::Tbm(s) => Some(&s.rock),
        Scene::Ucs(s) => Some(&s.rock),
        Scene::Brazilian(s) => Some(&s.rock),
        Scene::Scb(s) => Some(&s.rock),
    }
}

/// What the scenario's rock needs calibrated before it can be built (None:
/// micro-parameters given).
pub fn calibration_input(scenario: &Scenario) -> Option<CalibrationInput> {
    scene_rock(&scenario.scene).and_then(CalibrationInput::of)
}

/// Build a scenario that needs no calibration (a macro rock is refused with
/// the field `scene.rock.model`).
pub fn build(scenario: &Scenario) -> Result<BuiltScene, EngineError> {
    build_cancellable(scenario, None, &never)
}

/// Build `scenario` with the calibration of its macro rock (None for
/// micro-parameters), abandoned once `cancel` answers true.
pub fn build_cancellable(
    scenario: &Scenario,
    calibration: Option<&Calibration>,
    cancel: Cancel,
) -> Result<BuiltScene, EngineError> {
    dispatch(scenario, None, calibration, cancel)
}

/// Build with a given packing (centres m, radii m) instead of generating one:
/// for benchmarks on a peer code's exact input (generic scenes).
pub fn build_with_packing(
    scenario: &Scenario,
    given: Option<Packing>,
) -> Result<BuiltScene, EngineError> {
    dispatch(scenario, given, None, &never)
}

/// [`build_with_packing`], cancellable: generic and lab scenes of micro rocks
/// (the calibration runs its lab tests on one packing per specimen).
pub fn build_given(
    scenario: &Scenario,
    given: Option<Packing>,
    cancel: Cancel,
) -> Result<BuiltScene, EngineError> {
    dispatch(scenario, given, None, cancel)
}

fn resolved(c: &Calibration) -> ResolvedRock<'_> {
    ResolvedRock {
        bond: &c.micro_parameters.bond,
        contact: &c.micro_parameters.contact,
        young_modulus_pa: c.achieved(YOUNG_MODULUS),
        poisson_ratio: c.achieved(POISSON_RATIO),
    }
}

/// The calibration to build with, checked against what the scenario needs.
fn matching<'a>(
    scenario: &Scenario,
    calibration: Option<&'a Calibration>,
) -> Result<Option<&'a Calibration>, EngineError> {
    let Some(needed) = calibration_input(scenario) else {
        return Ok(None);
    };
    match calibration {
        Some(c) if c.input == needed => Ok(Some(c)),
        Some(_) => Err(EngineError::invalid(
            "scene.rock.model",
            "the calibration given is of another rock (density, radii or macro properties differ)",
        )),
        None => Err(EngineError::invalid(
            "scene.rock.model",
            "macro properties need a calibration first: the build does not calibrate (calibrate, then build with its result)",
        )),
    }
}

fn dispatch(
    scenario: &Scenario,
    given: Option<Packing>,
    calibration: Option<&Calibration>,
    cancel: Cancel,
) -> Result<BuiltScene, EngineError> {
    scenario.validate()?;
    if scenario.scene.dimension() == 2 {
        return Err(EngineError::invalid(
            "scene.dimension",
            "a 2D scene is built by plane::build (the server dispatches on the dimension)",
        ));
    }
    let ctx = BuildContext {
        cancel,
        calibrated: matching(scenario, calibration)?.map(resolved),
    };
    let takes_packing = matches!(
        scenario.scene,
        Scene::Generic(_) | Scene::Ucs(_) | Scene::Brazilian(_)
    );
    if given.is_some() && !takes_packing {
        return Err(EngineError::invalid(
            "scene.kind",
            "a given packing is for generic and lab scenes",
        ));
    }
    let mut built = match &scenario.scene {
        Scene::Generic(g) => build_generic(g, scenario, given, cancel),
        Scene::LinearCutting(s) => cutting::linear(s, scenario, ctx),
        Scene::PickCutting(s) => cutting::pick(s, scenario, ctx),
        Scene::Tbm(s) => tbm::build(s, scenario, ctx),
        Scene::Ucs(s) => lab::ucs(s, scenario, given, ctx),
        Scene::Brazilian(s) => lab::brazilian(s, scenario, given, ctx),
        Scene::Scb(s) => fracture::scb(s, scenario, ctx),
    }?;
    settle_time_step(&mut built)?;
    Ok(built)
}

/// The one time-step decision of a build: from every contributor's bound the
/// scene gathered, dt and the run plan (and a hybrid's FE step from dt).
fn settle_time_step(built: &mut BuiltScene) -> Result<(), EngineError> {
    let step = choose_time_step(&built.bounds, &built.run)?;
    if let Some(h) = built.sim.hybrid.as_deref_mut() {
        h.fe_substeps = fe_substeps(h.fe_substeps_asked, step.dt_s, h.fem.critical_step())?;
        let s = &mut built.sim.settings;
        s.energy_interval = check_interval(s.energy_interval, h.fe_substeps);
        let out = &mut built.sim.scene_outputs;
        out.insert("fe_substeps".into(), f64::from(h.fe_substeps));
    }
    built.sim.settings.dt = step.dt_s;
    built.info.critical_step_s = step.critical_s;
    built.info.time_step_s = step.dt_s;
    built.plan = step.plan;
    Ok(())
}
