//! A rock's further materials and layers: names unique and known, properties
//! in range, a material stating bond and contact properties exactly where the
//! rock has them, layers with a non-zero common normal and disjoint ranges.
use super::{finite, in_range, positive, unit_axis, Check};
use crate::error::FieldError;
use crate::scenario::*;

/// Most further materials of one rock (indices stay small; a u16 would hold more).
pub const MAX_MATERIALS: usize = 32;
/// Most layers of one rock.
pub const MAX_LAYERS: usize = 256;

/// What of the rock a material must mirror: does the rock have bonds, contacts.
pub(super) struct RockHas {
    pub bond: bool,
    pub contact: bool,
}

pub(super) fn materials_ok(
    p: &str,
    materials: &[MaterialSpec],
    layers: &[LayerSpec],
    has: RockHas,
) -> Check {
    super::bounded_list(&format!("{p}.materials"), materials.len(), MAX_MATERIALS)?;
    let mut names = std::collections::HashSet::with_capacity(materials.len() + 1);
    names.insert(ROCK_MATERIAL);
    for (k, m) in materials.iter().enumerate() {
        let q = format!("{p}.materials[{k}]");
        if m.name.is_empty() || m.name.len() > 64 {
            return Err(FieldError::new(
                format!("{q}.name"),
                "must be 1 to 64 characters",
            ));
        }
        if !names.insert(m.name.as_str()) {
            return Err(FieldError::new(
                format!("{q}.name"),
                format!(
                    "duplicate material name {:?} (\"rock\" is material 0)",
                    m.name
                ),
            ));
        }
        material_ok(&q, m, &has)?;
    }
    layers_ok(p, layers, &names)
}

fn material_ok(q: &str, m: &MaterialSpec, has: &RockHas) -> Check {
    positive(&format!("{q}.density_kg_m3"), m.density_kg_m3)?;
    match (&m.bond, has.bond) {
        (Some(b), true) => {
            positive(&format!("{q}.bond.modulus_pa"), b.modulus_pa)?;
            non_negative(
                &format!("{q}.bond.tensile_strength_pa"),
                b.tensile_strength_pa,
            )?;
            non_negative(&format!("{q}.bond.shear_strength_pa"), b.shear_strength_pa)?;
        }
        (None, true) => return Err(missing(q, "bond", "the rock has bonds")),
        (Some(_), false) => return Err(missing(q, "bond", "the rock has no bond")),
        (None, false) => {}
    }
    match (&m.contact, has.contact) {
        (Some(c), true) => {
            positive(&format!("{q}.contact.young_modulus_pa"), c.young_modulus_pa)?;
            if let Some(nu) = c.poisson_ratio {
                in_range(&format!("{q}.contact.poisson_ratio"), nu, 0.0, 0.499)?;
            }
            in_range(&format!("{q}.contact.friction"), c.friction, 0.0, 10.0)?;
            if let Some(e) = c.restitution {
                in_range(&format!("{q}.contact.restitution"), e, 0.0, 1.0)?;
            }
        }
        (None, true) => return Err(missing(q, "contact", "the rock has contacts")),
        (Some(_), false) => return Err(missing(q, "contact", "the rock has no contact")),
        (None, false) => {}
    }
    Ok(())
}

fn non_negative(path: &str, v: f64) -> Check {
    in_range(path, v, 0.0, f64::MAX)
}

fn missing(q: &str, field: &str, why: &str) -> FieldError {
    let what = if why.contains("no ") {
        "must be absent"
    } else {
        "is required"
    };
    FieldError::new(format!("{q}.{field}"), format!("{what}: {why}"))
}

/// A layer's normal made unit.
pub fn unit_normal(n: &[f64; 3]) -> [f64; 3] {
    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    [n[0] / l, n[1] / l, n[2] / l]
}

fn layers_ok(p: &str, layers: &[LayerSpec], names: &std::collections::HashSet<&str>) -> Check {
    super::bounded_list(&format!("{p}.layers"), layers.len(), MAX_LAYERS)?;
    let mut ranges = Vec::with_capacity(layers.len());
    for (k, l) in layers.iter().enumerate() {
        let q = format!("{p}.layers[{k}]");
        if !names.contains(l.material.as_str()) {
            return Err(FieldError::new(
                format!("{q}.material"),
                format!(
                    "unknown material {:?}: name one of rock.materials, or \"rock\"",
                    l.material
                ),
            ));
        }
        unit_axis(&format!("{q}.normal"), &l.normal)?;
        let (lo, hi) = (
            l.from_m.unwrap_or(f64::NEG_INFINITY),
            l.to_m.unwrap_or(f64::INFINITY),
        );
        if let Some(v) = l.from_m {
            finite(&format!("{q}.from_m"), v)?;
        }
        if let Some(v) = l.to_m {
            finite(&format!("{q}.to_m"), v)?;
        }
        if hi <= lo {
            return Err(FieldError::new(
                format!("{q}.to_m"),
                format!("must exceed from_m = {lo}, got {hi}"),
            ));
        }
        let (n0, n) = (unit_normal(&layers[0].normal), unit_normal(&l.normal));
        let dot = n0[0] * n[0] + n0[1] * n[1] + n0[2] * n[2];
        if dot < 1.0 - 1e-12 {
            return Err(FieldError::new(
                format!("{q}.normal"),
                "must be the normal of layers[0]: layers of two directions overlap",
            ));
        }
        if let Some(j) = ranges
            .iter()
            .position(|&(a, b): &(f64, f64)| lo < b && a < hi)
        {
            return Err(FieldError::new(
                format!("{q}.from_m"),
                format!("overlaps layers[{j}]: layers must be disjoint"),
            ));
        }
        ranges.push((lo, hi));
    }
    Ok(())
}
