//! The paper's scenes and the virtual laboratory tests. Each translates its
//! scenario into the generic parts of [`crate::scene`] (a packed bonded block,
//! tools, fixed faces) and adds what only it needs: natural frames, wear,
//! removal, absorbing sides, a lab probe. They depend on the generic parts,
//! never the reverse; the dispatch of named kinds is [`crate::build`].
pub mod cutting;
pub mod fracture;
pub mod hybrid;
pub mod lab;
pub mod tbm;

use crate::cancel::Cancel;
use crate::error::EngineError;
use rockcut_proto::*;

/// A macro rock resolved by its calibration: the micro-parameters to build
/// with and the E and ν the calibration measured (a hybrid's continuum).
#[derive(Clone, Copy, Debug)]
pub struct ResolvedRock<'a> {
    pub bond: &'a BondSpec,
    pub contact: &'a ContactSpec,
    pub young_modulus_pa: f64,
    pub poisson_ratio: f64,
}

/// What a named scene's build gets besides its scenario.
#[derive(Clone, Copy)]
pub struct BuildContext<'a> {
    /// Asked now and then (every packing iteration).
    pub cancel: Cancel<'a>,
    /// The calibration of the scene's macro rock (None for micro-parameters).
    pub calibrated: Option<ResolvedRock<'a>>,
}

impl<'a> BuildContext<'a> {
    /// A context without calibration.
    pub fn plain(cancel: Cancel<'a>) -> Self {
        BuildContext {
            cancel,
            calibrated: None,
        }
    }

    /// The calibration of a macro rock, or a clear error when none was given.
    fn calibration_of(&self, rock: &RockMaterial) -> Result<ResolvedRock<'a>, EngineError> {
        match (&rock.model, self.calibrated) {
            (RockModel::Macro(_), Some(c)) => Ok(c),
            _ => Err(EngineError::invalid(
                "scene.rock.model",
                "macro properties need a calibration first: the build does not calibrate (calibrate, then build with its result)",
            )),
        }
    }
}

/// The rock spec of a region from a named scene's material: micro-parameters
/// as given, or those of its calibration.
pub fn rock_spec(
    rock: &RockMaterial,
    region: RegionSpec,
    ctx: BuildContext,
) -> Result<RockSpec, EngineError> {
    let (bond, contact) = match &rock.model {
        RockModel::Micro { bond, contact } => (bond.clone(), contact.clone()),
        RockModel::Macro(_) => {
            let c = ctx.calibration_of(rock)?;
            (c.bond.clone(), c.contact.clone())
        }
    };
    Ok(RockSpec {
        region,
        radius_min_m: rock.radius_min_m,
        radius_max_m: rock.radius_max_m,
        density_kg_m3: rock.density_kg_m3,
        bond: Some(bond),
        contact: Some(contact),
        joints: rock.joints.clone(),
        materials: rock.materials.clone(),
        layers: rock.layers.clone(),
    })
}

/// E and ν of the bonded rock as a continuum: the calibration's measured values
/// (macro rock), or the contact spec's (micro rock, an approximation).
pub fn continuum(
    rock: &RockMaterial,
    spec: &RockSpec,
    ctx: BuildContext,
) -> Result<(f64, f64), EngineError> {
    Ok(match &rock.model {
        RockModel::Macro(_) => {
            let c = ctx.calibration_of(rock)?;
            (c.young_modulus_pa, c.poisson_ratio)
        }
        RockModel::Micro { .. } => {
            let c = spec
                .contact
                .as_ref()
                .expect("named scenes have a contact law");
            (c.young_modulus_pa, c.poisson_ratio)
        }
    })
}
