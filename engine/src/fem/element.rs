//! The linear tetrahedron: constant shape-function gradients, volume, and the
//! internal nodal forces of small-strain linear elasticity computed element by
//! element from the displacements (`FemModel` assembles K from them for small
//! strain). The co-rotational option removes the element's rigid rotation (polar decomposition of the
//! deformation gradient) before the strain is taken, for large rotations.
use crate::particles::Vec3;
use nalgebra::Matrix3;

/// Isotropic linear elastic material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Elastic {
    pub young_modulus_pa: f64,
    pub poisson_ratio: f64,
    pub density_kg_m3: f64,
}

impl Elastic {
    /// Lamé's λ, Pa.
    pub fn lambda(&self) -> f64 {
        let (e, nu) = (self.young_modulus_pa, self.poisson_ratio);
        e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    }
    /// Shear modulus μ, Pa.
    pub fn mu(&self) -> f64 {
        self.young_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))
    }
    /// Dilatational (P) wave speed c_d = √((λ + 2μ)/ρ), m/s.
    pub fn p_wave_speed(&self) -> f64 {
        ((self.lambda() + 2.0 * self.mu()) / self.density_kg_m3).sqrt()
    }
    /// Shear wave speed c_s = √(μ/ρ), m/s.
    pub fn s_wave_speed(&self) -> f64 {
        (self.mu() / self.density_kg_m3).sqrt()
    }
    /// Cauchy stress of a small strain, Pa.
    pub fn stress(&self, eps: &Matrix3<f64>) -> Matrix3<f64> {
        Matrix3::identity() * (self.lambda() * eps.trace()) + eps * (2.0 * self.mu())
    }
}

/// Precomputed constants of one tetrahedron in its reference configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tet {
    pub nodes: [u32; 4],
    /// ∇N_a, 1/m.
    pub grad: [Vec3; 4],
    /// Volume, m³.
    pub volume: f64,
}

impl Tet {
    pub fn new(nodes: [u32; 4], x: &[Vec3; 4]) -> Option<Tet> {
        let d = Matrix3::from_columns(&[x[1] - x[0], x[2] - x[0], x[3] - x[0]]);
        let volume = d.determinant() / 6.0;
        let inv = d.try_inverse()?;
        if volume <= 0.0 {
            return None;
        }
        // Rows of D⁻¹ are ∇N_1..∇N_3.
        let g1 = inv.row(0).transpose();
        let g2 = inv.row(1).transpose();
        let g3 = inv.row(2).transpose();
        Some(Tet {
            nodes,
            grad: [-(g1 + g2 + g3), g1, g2, g3],
            volume,
        })
    }

    /// Displacement gradient H = Σ u_a ⊗ ∇N_a.
    pub fn displacement_gradient(&self, u: &[Vec3; 4]) -> Matrix3<f64> {
        let mut h = Matrix3::zeros();
        for (ua, g) in u.iter().zip(&self.grad) {
            h += ua * g.transpose();
        }
        h
    }

    /// Small strain ε = sym(H).
    pub fn strain(&self, u: &[Vec3; 4]) -> Matrix3<f64> {
        let h = self.displacement_gradient(u);
        (h + h.transpose()) * 0.5
    }

    /// Internal nodal forces f_a = −V σ ∇N_a (small strain) or −V R σ(ε̂) ∇N_a
    /// with ε̂ = sym(Rᵀ F − I) (co-rotational), and the strain energy ½ V σ:ε, J.
    #[inline]
    pub fn internal_forces(
        &self,
        m: &Elastic,
        u: &[Vec3; 4],
        corotational: bool,
    ) -> ([Vec3; 4], f64) {
        self.forces_lame(m.lambda(), m.mu(), self.volume, u, corotational, true)
    }

    /// [`internal_forces`](Self::internal_forces) with Lamé constants (Pa) and the
    /// (weighted) volume given, for the step loop; the energy only when asked.
    #[inline(always)]
    pub fn forces_lame(
        &self,
        lambda: f64,
        mu: f64,
        volume: f64,
        u: &[Vec3; 4],
        corotational: bool,
        energy: bool,
    ) -> ([Vec3; 4], f64) {
        let h = self.displacement_gradient(u);
        let (rot, hl) = if corotational {
            let f = Matrix3::identity() + h;
            let r = polar_rotation(&f);
            (Some(r), r.transpose() * f - Matrix3::identity())
        } else {
            (None, h)
        };
        let eps = (hl + hl.transpose()) * 0.5;
        let sigma = Matrix3::identity() * (lambda * eps.trace()) + eps * (2.0 * mu);
        let energy = if energy {
            0.5 * volume * sigma.component_mul(&eps).sum()
        } else {
            0.0
        };
        let mut f = [Vec3::zeros(); 4];
        let sv = sigma * (-volume);
        for (fa, g) in f.iter_mut().zip(&self.grad) {
            let t = sv * g;
            *fa = match rot {
                Some(r) => r * t,
                None => t,
            };
        }
        (f, energy)
    }

    /// Largest eigenvalue of M⁻¹K for the element alone with lumped mass ρV/4 per
    /// node (an upper bound of the mesh's by the element eigenvalue inequality), 1/s².
    pub fn max_eigenvalue(&self, m: &Elastic) -> f64 {
        let k = self.stiffness(m);
        let mass = m.density_kg_m3 * self.volume / 4.0;
        let eig = nalgebra::SymmetricEigen::new(k);
        eig.eigenvalues.iter().cloned().fold(0.0, f64::max) / mass
    }

    /// Element stiffness K (12 × 12), N/m: the time-step bound and the assembled K.
    pub fn stiffness(&self, m: &Elastic) -> nalgebra::SMatrix<f64, 12, 12> {
        let mut k = nalgebra::SMatrix::<f64, 12, 12>::zeros();
        for b in 0..4 {
            for d in 0..3 {
                let mut u = [Vec3::zeros(); 4];
                u[b][d] = 1.0;
                let (f, _) = self.internal_forces(m, &u, false);
                for a in 0..4 {
                    for c in 0..3 {
                        k[(3 * a + c, 3 * b + d)] = -f[a][c];
                    }
                }
            }
        }
        k
    }
}

/// Rotation of the polar decomposition F = R U (Higham's iteration
/// R ← ½ (R + R⁻ᵀ), quadratically convergent; F is near a rotation).
pub fn polar_rotation(f: &Matrix3<f64>) -> Matrix3<f64> {
    let mut r = *f;
    for _ in 0..20 {
        let Some(inv) = r.try_inverse() else {
            return Matrix3::identity();
        };
        let next = (r + inv.transpose()) * 0.5;
        let change = (next - r).abs().max();
        r = next;
        if change < 1e-14 {
            break;
        }
    }
    r
}
