//! The materials of a rock and how two of them meet.
//!
//! Material 0 is the rock spec itself; material k is `rock.materials[k − 1]`.
//! Each particle carries its index (`Particles::material`): listed particles
//! give it, packed ones take it from the layer their centre lies in.
//!
//! Mixing rules (docs/materials.md), applied once at build time:
//! - contact moduli (the linear law's `stiffness_modulus` E, Hertz's E*/2 and
//!   G*/2 per material) are the **harmonic means** of the two materials':
//!   for Hertz this is the exact rule 1/E* = (1 − ν₁²)/E₁ + (1 − ν₂²)/E₂ (and
//!   its G* twin); for the linear law kn = 2 E₁₂ R* is then, for equal radii,
//!   the two particles' springs kᵢ = 2 Eᵢ rᵢ in series (PFC, LAMMPS);
//! - friction and restitution: the **smaller** (the weaker surface slides
//!   first, as PFC's linear model takes min μ; the more dissipative material
//!   sets the rebound);
//! - a bond's normal stiffness: its two halves in **series**,
//!   kn = A / (rᵢ/Eᵢ + rⱼ/Eⱼ); its tensile and shear strengths the **smaller**
//!   (the bond fails in the weaker cement).
//!
//! A pair of one material gets that material's own constants unchanged, so a
//! scene of one material is bit-identical to one without `materials`.
use crate::contact_law::ContactLaw;
use crate::particles::Vec3;
use crate::scene::rock_contact_law;
use rockcut_proto::validate::unit_normal;
use rockcut_proto::{ContactSpec, RockSpec, ROCK_MATERIAL};

/// Number of materials of a rock (the rock itself and its further ones).
pub fn count(rock: &RockSpec) -> usize {
    1 + rock.materials.len()
}

/// Density of every material, kg/m³, by index.
pub fn densities(rock: &RockSpec) -> Vec<f64> {
    std::iter::once(rock.density_kg_m3)
        .chain(rock.materials.iter().map(|m| m.density_kg_m3))
        .collect()
}

/// Index of a material name (validated before: unknown names do not reach here).
fn index_of(rock: &RockSpec, name: &str) -> u16 {
    if name == ROCK_MATERIAL {
        return 0;
    }
    let k = rock.materials.iter().position(|m| m.name == name);
    k.map_or(0, |k| k as u16 + 1)
}

/// The layers of a rock as slabs lo ≤ n·x < hi of one unit normal.
pub struct Layers {
    normal: Vec3,
    slabs: Vec<(f64, f64, u16)>,
}

impl Layers {
    pub fn of(rock: &RockSpec) -> Option<Layers> {
        let first = rock.layers.first()?;
        let n = unit_normal(&first.normal);
        Some(Layers {
            normal: Vec3::new(n[0], n[1], n[2]),
            slabs: rock
                .layers
                .iter()
                .map(|l| {
                    (
                        l.from_m.unwrap_or(f64::NEG_INFINITY),
                        l.to_m.unwrap_or(f64::INFINITY),
                        index_of(rock, &l.material),
                    )
                })
                .collect(),
        })
    }

    /// Material of a particle centred at `x`: its layer's, or the rock's (0).
    pub fn material_at(&self, x: &Vec3) -> u16 {
        let s = self.normal.dot(x);
        self.slabs
            .iter()
            .find(|&&(lo, hi, _)| lo <= s && s < hi)
            .map_or(0, |&(_, _, m)| m)
    }
}

/// Bond constants of one material (the meaning of `BondSpec`'s fields).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BondMaterial {
    pub modulus_pa: f64,
    pub tensile_strength_pa: f64,
    pub shear_strength_pa: f64,
}

/// Bond constants of every material, by index (None: the rock has no bond).
pub fn bond_materials(rock: &RockSpec) -> Option<Vec<BondMaterial>> {
    let b = rock.bond.as_ref()?;
    let own = BondMaterial {
        modulus_pa: b.modulus_pa,
        tensile_strength_pa: b.tensile_strength_pa,
        shear_strength_pa: b.shear_strength_pa,
    };
    let further = rock.materials.iter().map(|m| {
        // Validation requires a bond on every material of a bonded rock.
        m.bond.as_ref().map_or(own, |mb| BondMaterial {
            modulus_pa: mb.modulus_pa,
            tensile_strength_pa: mb.tensile_strength_pa,
            shear_strength_pa: mb.shear_strength_pa,
        })
    });
    Some(std::iter::once(own).chain(further).collect())
}

/// A bond's (kn N/m, Rn N, Rt N) between particles of radii ri, rj of
/// materials a, b, with cross-section `area` m².
pub fn bond_constants(
    a: &BondMaterial,
    b: &BondMaterial,
    ri: f64,
    rj: f64,
    area: f64,
) -> (f64, f64, f64) {
    if a == b {
        // The one-material formula, unchanged (bit-identical scenes).
        return (
            a.modulus_pa * area / (ri + rj),
            a.tensile_strength_pa * area,
            a.shear_strength_pa * area,
        );
    }
    let kn = area / (ri / a.modulus_pa + rj / b.modulus_pa);
    let rn = a.tensile_strength_pa.min(b.tensile_strength_pa) * area;
    let rt = a.shear_strength_pa.min(b.shear_strength_pa) * area;
    (kn, rn, rt)
}

/// The contact spec of material k (0: the rock's own).
fn contact_spec(rock_contact: &ContactSpec, rock: &RockSpec, k: usize) -> ContactSpec {
    let Some(m) = k
        .checked_sub(1)
        .and_then(|k| rock.materials[k].contact.as_ref())
    else {
        return rock_contact.clone();
    };
    ContactSpec {
        young_modulus_pa: m.young_modulus_pa,
        poisson_ratio: m.poisson_ratio.unwrap_or(rock_contact.poisson_ratio),
        friction: m.friction,
        restitution: m.restitution.unwrap_or(rock_contact.restitution),
        ..rock_contact.clone()
    }
}

/// The law between two materials by the mixing rules (a's own when a == b).
pub fn mixed_law(a: &ContactLaw, b: &ContactLaw) -> ContactLaw {
    if a == b {
        return *a;
    }
    let harmonic = |x: f64, y: f64| {
        if x + y > 0.0 {
            2.0 * x * y / (x + y)
        } else {
            0.0
        }
    };
    ContactLaw {
        model: a.model,
        stiffness_modulus: harmonic(a.stiffness_modulus, b.stiffness_modulus),
        shear_ratio: a.shear_ratio,
        g_star: harmonic(a.g_star, b.g_star),
        friction: a.friction.min(b.friction),
        // Damping grows as restitution falls: the larger is the smaller restitution's.
        damping: a.damping.max(b.damping),
    }
}

/// Contact laws of every pair of materials, looked up by the particles' indices.
#[derive(Clone, Debug)]
pub struct PairLaws {
    count: usize,
    laws: Vec<ContactLaw>,
}

impl PairLaws {
    /// The table of a rock with contacts and several materials; None for one material
    /// (the contact list then uses its single law and never looks up).
    pub fn of(rock: &RockSpec) -> Option<PairLaws> {
        let c = rock.contact.as_ref()?;
        if rock.materials.is_empty() {
            return None;
        }
        let n = count(rock);
        let own: Vec<ContactLaw> = (0..n)
            .map(|k| rock_contact_law(&contact_spec(c, rock, k)))
            .collect();
        let laws = (0..n * n)
            .map(|ab| mixed_law(&own[ab / n], &own[ab % n]))
            .collect();
        Some(PairLaws { count: n, laws })
    }

    /// The law between materials a and b.
    #[inline]
    pub fn between(&self, a: u16, b: u16) -> &ContactLaw {
        &self.laws[a as usize * self.count + b as usize]
    }

    /// A law at least as stiff and as damped as every pair's, for the time step.
    pub fn envelope(&self) -> ContactLaw {
        let mut e = self.laws[0];
        for l in &self.laws {
            e.stiffness_modulus = e.stiffness_modulus.max(l.stiffness_modulus);
            e.g_star = e.g_star.max(l.g_star);
            e.damping = e.damping.max(l.damping);
        }
        e
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact_law::damping_for_restitution;
    use rockcut_proto::ContactModel;

    fn spec(model: ContactModel, e: f64, nu: f64, mu: f64, rest: f64) -> ContactSpec {
        ContactSpec {
            model,
            young_modulus_pa: e,
            poisson_ratio: nu,
            friction: mu,
            restitution: rest,
            shear_stiffness_ratio: 0.25,
        }
    }

    #[test]
    fn hertz_mixing_is_the_one_over_e_star_rule() {
        let (e1, nu1, e2, nu2) = (70e9, 0.3, 200e9, 0.2);
        let a = rock_contact_law(&spec(ContactModel::HertzMindlin, e1, nu1, 0.5, 0.9));
        let b = rock_contact_law(&spec(ContactModel::HertzMindlin, e2, nu2, 0.2, 0.4));
        let m = mixed_law(&a, &b);
        let e_star = 1.0 / ((1.0 - nu1 * nu1) / e1 + (1.0 - nu2 * nu2) / e2);
        let g = |e: f64, nu: f64| e / (2.0 * (1.0 + nu));
        let g_star = 1.0 / ((2.0 - nu1) / g(e1, nu1) + (2.0 - nu2) / g(e2, nu2));
        assert!((m.stiffness_modulus / e_star - 1.0).abs() < 1e-12);
        assert!((m.g_star / g_star - 1.0).abs() < 1e-12);
        assert_eq!(m.friction, 0.2);
        assert_eq!(
            m.damping,
            damping_for_restitution(ContactModel::HertzMindlin, 0.4)
        );
        assert_eq!(mixed_law(&a, &a), a);
    }
}
