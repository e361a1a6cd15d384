//! Frictional contact laws (compressive-only normal force, Coulomb limit,
//! incremental tangential force history): linear spring–dashpot and Hertz–Mindlin.
//! The law sees only the geometry of one contact; it never builds neighbours.
use crate::particles::Vec3;
use rockcut_proto::ContactModel;
use serde::{Deserialize, Serialize};

/// Constants of one contact law, SI.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactLaw {
    pub model: ContactModel,
    /// Linear: kn = stiffness_modulus · 2R* (N/m). Hertz: the effective modulus E*.
    pub stiffness_modulus: f64,
    /// Linear: kt = shear_ratio · kn.
    pub shear_ratio: f64,
    /// Hertz–Mindlin: effective shear modulus G*, Pa.
    pub g_star: f64,
    pub friction: f64,
    /// Dimensionless damping constant calibrated to the restitution (see [`damping_for_restitution`]).
    pub damping: f64,
}

/// What the law needs to know about one contact.
#[derive(Clone, Copy, Debug)]
pub struct ContactGeometry {
    /// Unit normal from the first body towards the second.
    pub n: Vec3,
    /// Overlap, m (> 0 in contact).
    pub overlap: f64,
    /// Effective radius R*, m, and mass m*, kg.
    pub r_eff: f64,
    pub m_eff: f64,
    /// Velocity of the second body's contact point relative to the first's.
    pub vrel: Vec3,
}

/// Force on the first body and the energy bookkeeping of one step.
#[derive(Clone, Copy, Debug, Default)]
pub struct ContactOutcome {
    pub force: Vec3,
    pub ft: Vec3,
    pub strain_j: f64,
    pub friction_j: f64,
    pub damping_j: f64,
    /// Normal force of the dashpot alone (f_n − f_el), N: on the first body along −n.
    pub dashpot_n: f64,
}

impl ContactLaw {
    /// Evaluate one step. `ft` is the tangential force history on the first body.
    #[inline]
    pub fn apply(&self, g: &ContactGeometry, ft: &mut Vec3, dt: f64) -> ContactOutcome {
        let n = g.n;
        let delta = g.overlap;
        let vn = g.vrel.dot(&n); // > 0 separating
        let (f_el, k_n, k_t, e_el) = match self.model {
            ContactModel::Linear => {
                let kn = self.stiffness_modulus * 2.0 * g.r_eff;
                (
                    kn * delta,
                    kn,
                    self.shear_ratio * kn,
                    0.5 * kn * delta * delta,
                )
            }
            ContactModel::HertzMindlin => {
                let a = (g.r_eff * delta).sqrt(); // contact radius
                let kh = 4.0 / 3.0 * self.stiffness_modulus * g.r_eff.sqrt();
                let f = kh * delta * delta.sqrt();
                (f, kh, 8.0 * self.g_star * a, 0.4 * f * delta)
            }
        };
        let c = match self.model {
            ContactModel::Linear => self.damping * (g.m_eff * k_n).sqrt(),
            ContactModel::HertzMindlin => {
                self.damping * (g.m_eff * k_n).sqrt() * delta.sqrt().sqrt()
            }
        };
        let f_n = (f_el - c * vn).max(0.0);
        let damping_j = -(f_n - f_el) * vn * dt;
        // Tangential spring, kept in the current plane, capped at μ Fn.
        let vt = g.vrel - n * vn;
        // The part of the history along the new normal (the contact plane
        // turned) leaves the spring unpaid: it is released, like the history of
        // a contact that ends. A sphere whose tool contact jumps from one face to
        // the next loses it all at once (issue 18, item 6).
        let turned = n.dot(ft);
        let mut friction_j = if k_t > 0.0 {
            turned * turned / (2.0 * k_t)
        } else {
            0.0
        };
        let mut t = *ft - n * turned;
        t += vt * (k_t * dt);
        let limit = self.friction * f_n;
        let t2 = t.norm_squared();
        if t2 > limit * limit {
            let tn = t2.sqrt();
            // The spring holds `limit`; the rest of the trial stretch is slip, at force `limit`.
            friction_j += if k_t > 0.0 {
                limit * (tn - limit) / k_t
            } else {
                0.0
            };
            t *= limit / tn;
        }
        *ft = t;
        let strain_j = e_el
            + if k_t > 0.0 {
                t.norm_squared() / (2.0 * k_t)
            } else {
                0.0
            };
        ContactOutcome {
            force: t - n * f_n,
            ft: t,
            strain_j,
            friction_j,
            damping_j,
            dashpot_n: f_n - f_el,
        }
    }

    /// Strain energy held by a contact at this overlap with this tangential force, J.
    pub fn stored_energy(&self, overlap: f64, r_eff: f64, ft: &Vec3) -> f64 {
        match self.model {
            ContactModel::Linear => {
                0.5 * self.stiffness_modulus * 2.0 * r_eff * overlap * overlap
                    + self.released_tangential_energy(ft, r_eff)
            }
            ContactModel::HertzMindlin => {
                let kh = 4.0 / 3.0 * self.stiffness_modulus * r_eff.sqrt();
                let kt = 8.0 * self.g_star * (r_eff * overlap).sqrt();
                0.4 * kh * overlap.powf(2.5)
                    + if kt > 0.0 {
                        ft.norm_squared() / (2.0 * kt)
                    } else {
                        0.0
                    }
            }
        }
    }

    /// Energy held by a tangential spring that is let go (the contact opened), J.
    /// Booked as friction loss. Hertz–Mindlin holds none: |F_t| ≤ μ F_n → 0 as the overlap closes.
    pub fn released_tangential_energy(&self, ft: &Vec3, r_eff: f64) -> f64 {
        match self.model {
            ContactModel::Linear => {
                let kt = self.shear_ratio * self.stiffness_modulus * 2.0 * r_eff;
                if kt > 0.0 {
                    ft.norm_squared() / (2.0 * kt)
                } else {
                    0.0
                }
            }
            ContactModel::HertzMindlin => 0.0,
        }
    }

    /// Factor (< 1) by which viscous damping shrinks the stable step of an
    /// oscillator under central differences: √(1 + ζ²) − ζ, ζ = damping / 2.
    pub fn damping_step_factor(&self) -> f64 {
        let z = 0.5 * self.damping;
        (1.0 + z * z).sqrt() - z
    }

    /// Largest stiffness this law can reach for a body of radius r (secant at an
    /// overlap of 1 % of r for Hertz), N/m, for the time-step estimate.
    pub fn stiffness_bound(&self, r_eff: f64) -> f64 {
        match self.model {
            ContactModel::Linear => {
                self.stiffness_modulus * 2.0 * r_eff * self.shear_ratio.max(1.0)
            }
            ContactModel::HertzMindlin => {
                2.0 * self.stiffness_modulus * (r_eff * 0.01 * r_eff).sqrt()
            }
        }
    }
}

/// Restitution below this is raised to it: the damping constant is then ~15,
/// i.e. 7.5 × critical for the linear law.
pub const MIN_RESTITUTION: f64 = 0.005;

/// Damping constant that gives the normal restitution `e` for this model, with
/// the compressive-only clamp the law applies. Solves the dimensionless impact
/// x'' = −x^p − c x^((p−1)/2) x' (p = 1 linear, 3/2 Hertz, whose rebound ratio is
/// independent of speed and size) by bisection on c.
pub fn damping_for_restitution(model: ContactModel, e: f64) -> f64 {
    if e >= 1.0 {
        return 0.0;
    }
    // e → 0 needs unbounded damping, which no explicit step survives.
    let e = e.max(MIN_RESTITUTION);
    let p = match model {
        ContactModel::Linear => 1.0,
        ContactModel::HertzMindlin => 1.5,
    };
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    while rebound(p, hi) > e && hi < 1e4 {
        hi *= 2.0;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if rebound(p, mid) > e {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Rebound speed ratio of the dimensionless impact with damping c (RK4).
fn rebound(p: f64, c: f64) -> f64 {
    let q = 0.5 * (p - 1.0);
    let acc = |x: f64, v: f64| {
        let xp = x.max(0.0);
        -(xp.powf(p) + c * xp.powf(q) * v).max(0.0)
    };
    let h = 1e-3;
    let (mut x, mut v) = (0.0f64, 1.0f64);
    for _ in 0..2_000_000 {
        let (k1x, k1v) = (v, acc(x, v));
        let (k2x, k2v) = (v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v));
        let (k3x, k3v) = (v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v));
        let (k4x, k4v) = (v + h * k3v, acc(x + h * k3x, v + h * k3v));
        let xn = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        let vn = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        if xn <= 0.0 {
            // Interpolate the exit velocity linearly in x.
            let s = x / (x - xn);
            return -(v + s * (vn - v));
        }
        // Overdamped: the force is zero and the body creeps out at -v.
        if vn < 0.0 && acc(xn, vn) == 0.0 {
            return -vn;
        }
        x = xn;
        v = vn;
    }
    0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_damping_matches_the_closed_form_when_the_clamp_is_inactive_at_exit() {
        // Undamped: exactly elastic.
        assert!((rebound(1.0, 0.0) - 1.0).abs() < 1e-6);
        assert_eq!(damping_for_restitution(ContactModel::Linear, 1.0), 0.0);
    }

    #[test]
    fn calibrated_damping_reproduces_the_restitution() {
        for model in [ContactModel::Linear, ContactModel::HertzMindlin] {
            for e in [0.05, 0.3, 0.5, 0.8, 0.98] {
                let c = damping_for_restitution(model, e);
                let p = if model == ContactModel::Linear {
                    1.0
                } else {
                    1.5
                };
                assert!((rebound(p, c) - e).abs() < 1e-6, "{model:?} e={e}");
            }
        }
    }

    #[test]
    fn a_turned_contact_plane_books_the_history_it_drops() {
        // A sticking contact whose normal turns by 90° at rest (the jump of a
        // sphere's tool contact from one face of an edge to the other): the
        // history's part along the new normal leaves the tangential spring;
        // strain + released must equal the strain before (no work is done).
        let law = ContactLaw {
            model: ContactModel::Linear,
            stiffness_modulus: 20e9,
            shear_ratio: 0.25,
            g_star: 0.0,
            friction: 0.5,
            damping: 0.0,
        };
        let mut g = ContactGeometry {
            n: Vec3::x(),
            overlap: 1e-4,
            r_eff: 5e-4,
            m_eff: 1e-5,
            vrel: Vec3::zeros(),
        };
        let mut ft = Vec3::new(0.0, 300.0, 400.0); // below μ Fn = 1000 N at both normals
        let before = law.apply(&g, &mut ft, 1e-8);
        assert!(before.friction_j == 0.0 && ft.norm() > 499.0);
        g.n = Vec3::z();
        let after = law.apply(&g, &mut ft, 1e-8);
        let kt = 0.25 * 20e9 * 2.0 * 5e-4;
        assert!((after.friction_j - 400.0f64.powi(2) / (2.0 * kt)).abs() < 1e-12);
        assert!(
            (after.strain_j + after.friction_j - before.strain_j).abs() < 1e-12 * before.strain_j,
            "strain {:.6e} + released {:.6e} against {:.6e} before",
            after.strain_j,
            after.friction_j,
            before.strain_j
        );
    }
}
