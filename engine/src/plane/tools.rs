//! The plane's tools: rigid polylines (a disc cutter is a circle section, a
//! box a rectangle) with prescribed translation and spin about y. A disc meets
//! a tool at the nearest point of its outline, one contact per tool (exact for
//! convex outlines); a centre inside a closed outline gets the contact through
//! the nearest edge with depth r + distance, so the potential stays continuous.
use super::discs::Discs;
use super::{flatten, lift, moment_y, spin_cross, Vec2};
use crate::contact_law::{ContactGeometry, ContactLaw};
use crate::particles::{Motion, Vec3};
use serde::{Deserialize, Serialize};

use super::contacts::PLANE_R_EFF;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PlaneTool {
    pub name: String,
    /// Outline in the tool frame, m; closed: the last vertex joins the first.
    pub outline: Vec<Vec2>,
    pub closed: bool,
    /// Tool origin (reference point for moments), m; rotation about y, rad.
    pub position: Vec2,
    pub angle_rad: f64,
    pub velocity: Vec2,
    pub angular_velocity: f64,
    /// Built with stiffness_modulus = kn (N/m) and called with R* = [`PLANE_R_EFF`].
    pub law: ContactLaw,
    /// Discs that may touch (sorted) and their tangential history (y = 0), N.
    pub candidates: Vec<u32>,
    pub ft: Vec<Vec3>,
    /// Load the discs put on the tool this step (y = 0; moment about the origin along y).
    pub force: Vec3,
    pub torque: Vec3,
    /// Archard wear of the outline's segments (None: the tool does not wear).
    #[serde(default)]
    pub wear: Option<super::wear::PlaneWear>,
}

/// Work done by one tool and the contacts' energies this step, J.
#[derive(Clone, Copy, Debug, Default)]
pub struct ToolSums {
    pub work_j: f64,
    pub strain_j: f64,
    pub friction_j: f64,
    pub damping_j: f64,
}

/// The nearest point of segment a–b to p.
fn nearest_on_segment(p: Vec2, a: Vec2, b: Vec2) -> Vec2 {
    let ab = b - a;
    let l2 = ab.norm_squared();
    let s = if l2 > 0.0 {
        ((p - a).dot(&ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    a + ab * s
}

impl PlaneTool {
    /// A world point of the tool-frame point q.
    fn to_world(&self, q: Vec2) -> Vec2 {
        let (s, c) = self.angle_rad.sin_cos();
        // Rotation about y: (x, z) → (c x + s z, −s x + c z).
        self.position + Vec2::new(c * q.x + s * q.y, -s * q.x + c * q.y)
    }

    pub fn world_outline(&self) -> Vec<Vec2> {
        self.outline.iter().map(|&q| self.to_world(q)).collect()
    }

    /// Largest distance of the outline from the origin, m.
    fn reach(&self) -> f64 {
        self.outline.iter().map(|q| q.norm()).fold(0.0, f64::max)
    }

    /// Nearest outline point to p, whether p is inside the closed outline,
    /// and the segment of the nearest point.
    fn nearest(&self, world: &[Vec2], p: Vec2) -> (Vec2, bool, usize) {
        let m = world.len();
        let segments = if self.closed { m } else { m - 1 };
        let (mut best, mut best_d2, mut best_k) = (world[0], f64::INFINITY, 0);
        let mut crossings = 0;
        for k in 0..segments {
            let (a, b) = (world[k], world[(k + 1) % m]);
            let c = nearest_on_segment(p, a, b);
            let d2 = (p - c).norm_squared();
            if d2 < best_d2 {
                best = c;
                best_d2 = d2;
                best_k = k;
            }
            if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y) {
                crossings += 1;
            }
        }
        (best, self.closed && crossings % 2 == 1, best_k)
    }

    /// Candidates: discs whose surface is within `skin` of the outline (or
    /// whose centre is inside it); the bounding circle is the cheap first test.
    pub fn rebuild(&mut self, d: &Discs, skin: f64) {
        let reach = self.reach();
        let world = self.world_outline();
        let mut ft = Vec::new();
        let mut candidates = Vec::new();
        let mut k = 0;
        for i in 0..d.len() {
            if d.motion[i] == Motion::Removed {
                continue;
            }
            let r = reach + d.radius[i] + skin;
            if (d.pos[i] - self.position).norm_squared() >= r * r {
                continue;
            }
            let (c, inside, _) = self.nearest(&world, d.pos[i]);
            if !inside && (c - d.pos[i]).norm() >= d.radius[i] + skin {
                continue;
            }
            while k < self.candidates.len() && (self.candidates[k] as usize) < i {
                k += 1;
            }
            let kept = k < self.candidates.len() && self.candidates[k] as usize == i;
            candidates.push(i as u32);
            ft.push(if kept { self.ft[k] } else { Vec3::zeros() });
        }
        self.candidates = candidates;
        self.ft = ft;
    }

    /// Each candidate's contact through the law: loads to the disc, the
    /// reaction to the tool's resultant (fixed candidate order).
    pub fn compute(&mut self, d: &mut Discs, dt: f64) -> ToolSums {
        let mut s = ToolSums::default();
        let world = self.world_outline();
        let (mut force, mut torque) = (Vec2::zeros(), 0.0);
        for k in 0..self.candidates.len() {
            let i = self.candidates[k] as usize;
            let x = d.pos[i];
            let r = d.radius[i];
            let (c, inside, segment) = self.nearest(&world, x);
            let dist = (c - x).norm();
            let overlap = if inside { r + dist } else { r - dist };
            if overlap <= 0.0 || dist == 0.0 || d.motion[i] == Motion::Removed {
                if self.ft[k] != Vec3::zeros() {
                    s.friction_j += self
                        .law
                        .released_tangential_energy(&self.ft[k], PLANE_R_EFF);
                    self.ft[k] = Vec3::zeros();
                }
                continue;
            }
            // From the disc towards the tool.
            let n = if inside {
                (x - c) / dist
            } else {
                (c - x) / dist
            };
            let v_tool = self.velocity + spin_cross(self.angular_velocity, c - self.position);
            let v_disc = d.vel[i] + spin_cross(d.omega[i], n * r);
            let g = ContactGeometry {
                n: lift(n),
                overlap,
                r_eff: PLANE_R_EFF,
                m_eff: d.mass[i],
                vrel: lift(v_tool - v_disc),
            };
            let out = self.law.apply(&g, &mut self.ft[k], dt);
            let f = flatten(&out.force);
            if let Some(w) = &mut self.wear {
                // Archard: the normal load times the slip speed of this contact.
                let vrel = v_tool - v_disc;
                let slip = (vrel - n * n.dot(&vrel)).norm();
                w.add(segment, (-f.dot(&n)).max(0.0), slip, dt);
            }
            d.force[i] += f;
            d.torque[i] += moment_y(n * r, f);
            force -= f;
            torque += moment_y(c - self.position, -f);
            s.work_j += f.dot(&v_tool) * dt;
            s.strain_j += out.strain_j;
            s.friction_j += out.friction_j;
            s.damping_j += out.damping_j;
        }
        self.force = lift(force);
        self.torque = Vec3::new(0.0, torque, 0.0);
        s
    }

    /// Strain energy held by the tool's contacts, J (as `compute` sees them).
    pub fn stored_energy(&self, d: &Discs) -> f64 {
        let world = self.world_outline();
        let mut total = 0.0;
        for (k, &i) in self.candidates.iter().enumerate() {
            let i = i as usize;
            if d.motion[i] == Motion::Removed {
                continue;
            }
            let (c, inside, _) = self.nearest(&world, d.pos[i]);
            let dist = (c - d.pos[i]).norm();
            let overlap = if inside {
                d.radius[i] + dist
            } else {
                d.radius[i] - dist
            };
            if overlap > 0.0 && dist > 0.0 {
                total += self.law.stored_energy(overlap, PLANE_R_EFF, &self.ft[k]);
            }
        }
        total
    }

    /// Let the outline recede by the wear booked so far; returns the contact
    /// strain energy that lets go of, J (booked as worn, as in 3D).
    pub fn apply_wear(&mut self, d: &Discs) -> f64 {
        if self.wear.is_none() {
            return 0.0;
        }
        let before = self.stored_energy(d);
        if let Some(w) = &mut self.wear {
            w.recede(&mut self.outline);
        }
        before - self.stored_energy(d)
    }

    /// Largest distance any outline point moves in dt, m.
    pub fn max_step_motion(&self, dt: f64) -> f64 {
        (self.velocity.norm() + self.angular_velocity.abs() * self.reach()) * dt
    }

    pub fn advance(&mut self, dt: f64) {
        self.position += self.velocity * dt;
        self.angle_rad += self.angular_velocity * dt;
    }
}

/// A rectangle of half extents (x, z) about the origin.
pub fn rectangle(hx: f64, hz: f64) -> Vec<Vec2> {
    vec![
        Vec2::new(-hx, -hz),
        Vec2::new(hx, -hz),
        Vec2::new(hx, hz),
        Vec2::new(-hx, hz),
    ]
}

/// A circle of radius r as a regular polygon of `segments` edges whose edges
/// touch the circle at their midpoints' outer radius r (vertices at r / cos(π/n)),
/// so the outline never lies inside the circle.
pub fn circle(r: f64, segments: u32) -> Vec<Vec2> {
    let n = segments.max(8);
    let rv = r / (std::f64::consts::PI / n as f64).cos();
    (0..n)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            Vec2::new(rv * a.cos(), rv * a.sin())
        })
        .collect()
}

/// A cone's axial section (tip at the origin, axis +z, the 3D cone's frame):
/// the triangle of the tip and the base's two ends at ±height·tan(half angle).
pub fn cone_section(half_angle_rad: f64, height: f64) -> Vec<Vec2> {
    let r = height * half_angle_rad.tan();
    vec![Vec2::zeros(), Vec2::new(r, height), Vec2::new(-r, height)]
}

/// A disc cutter's edge as a plane through its axle cuts it: the flat tip of
/// `tip_width` at z = 0 (the rim), the flanks widening at the half-angle up to
/// `height` (a rectangle when the half-angle is 0).
pub fn v_profile(tip_width: f64, flank_half_angle_rad: f64, height: f64) -> Vec<Vec2> {
    let (w, top) = (
        0.5 * tip_width,
        0.5 * tip_width + height * flank_half_angle_rad.tan(),
    );
    vec![
        Vec2::new(-w, 0.0),
        Vec2::new(w, 0.0),
        Vec2::new(top, height),
        Vec2::new(-top, height),
    ]
}
