//! The seed's bond law ([`ElasticBrittle`]) on [`LANES`] bonds at once.
//!
//! The scalar kernel spends most of its instructions shuffling one bond's
//! x, y, z between vector registers. Here four consecutive intact bonds are
//! gathered into lanes (one array per component) and every operation runs on
//! all four, which the compiler turns into packed instructions. Each lane
//! performs exactly the scalar kernel's operations in the same order (no fused
//! multiply-add, no reassociation), so the results are bit-identical to
//! [`crate::bond_laws::BondLaw::eval`]; a group holding a broken bond, and the
//! chunk's tail, take the scalar path. The particle arrays are cut to one
//! length once per chunk, so one bounds check per bond end covers all four.
use crate::adjacency::PairSlot;
use crate::bond_laws::elastic_brittle::ElasticBrittle;
use crate::bond_laws::strength::ShearStrength;
use crate::bond_laws::BondLaw;
use crate::bonds::{eval_one, BondChunkSums, BondParams, BreakMode, Evaluation, OneBond};
use crate::particles::{Particles, Vec3};

/// Bonds per group.
pub const LANES: usize = 4;

type L = [f64; LANES];

/// One value per lane from `f(lane)`. A plain loop, not `std::array::from_fn`:
/// that one is not inlined into the AVX2 copy of the kernel.
#[inline(always)]
fn lanes(f: impl FnMut(usize) -> f64) -> L {
    each_lane(f)
}

/// `[f(0), …, f(LANES − 1)]`, always inlined.
#[inline(always)]
fn each_lane<T: Copy + Default>(mut f: impl FnMut(usize) -> T) -> [T; LANES] {
    let mut out = [T::default(); LANES];
    for (l, o) in out.iter_mut().enumerate() {
        *o = f(l);
    }
    out
}

/// Three lane arrays: a vector per lane.
#[derive(Clone, Copy)]
struct V {
    x: L,
    y: L,
    z: L,
}

impl V {
    #[inline(always)]
    fn of(mut f: impl FnMut(usize) -> Vec3) -> V {
        let v: [Vec3; LANES] = each_lane(&mut f);
        V {
            x: lanes(|l| v[l].x),
            y: lanes(|l| v[l].y),
            z: lanes(|l| v[l].z),
        }
    }
    #[inline(always)]
    fn zip(&self, o: &V, f: impl Fn(f64, f64) -> f64) -> V {
        V {
            x: lanes(|l| f(self.x[l], o.x[l])),
            y: lanes(|l| f(self.y[l], o.y[l])),
            z: lanes(|l| f(self.z[l], o.z[l])),
        }
    }
    /// Each lane's vector times that lane's `s`.
    #[inline(always)]
    fn scale(&self, s: &L) -> V {
        V {
            x: lanes(|l| self.x[l] * s[l]),
            y: lanes(|l| self.y[l] * s[l]),
            z: lanes(|l| self.z[l] * s[l]),
        }
    }
    /// nalgebra's order: (x·x' + y·y') + z·z'.
    #[inline(always)]
    fn dot(&self, o: &V) -> L {
        lanes(|l| self.x[l] * o.x[l] + self.y[l] * o.y[l] + self.z[l] * o.z[l])
    }
    /// nalgebra's cross product, term for term.
    #[inline(always)]
    fn cross(&self, o: &V) -> V {
        V {
            x: lanes(|l| self.y[l] * o.z[l] - self.z[l] * o.y[l]),
            y: lanes(|l| self.z[l] * o.x[l] - self.x[l] * o.z[l]),
            z: lanes(|l| self.x[l] * o.y[l] - self.y[l] * o.x[l]),
        }
    }
    #[inline(always)]
    fn at(&self, l: usize) -> Vec3 {
        Vec3::new(self.x[l], self.y[l], self.z[l])
    }
}

/// The particle arrays the law reads, all cut to one length once per chunk,
/// so that one bounds check per bond end covers all four of them.
#[derive(Clone, Copy)]
struct View<'a> {
    pos: &'a [Vec3],
    vel: &'a [Vec3],
    omega: &'a [Vec3],
    radius: &'a [f64],
}

impl<'a> View<'a> {
    fn of(p: &'a Particles) -> View<'a> {
        let n = p.pos.len();
        View {
            pos: &p.pos,
            vel: &p.vel[..n],
            omega: &p.omega[..n],
            radius: &p.radius[..n],
        }
    }
}

/// A bond's two ends (index 0: its first particle `i`, 1: its second `j`).
#[derive(Clone, Copy)]
struct Ends {
    pos: [Vec3; 2],
    vel: [Vec3; 2],
    omega: [Vec3; 2],
    radius: [f64; 2],
}

impl Ends {
    #[inline(always)]
    fn of(b: &BondParams, v: &View) -> Ends {
        let (i, j) = (b.i as usize, b.j as usize);
        let pos = [v.pos[i], v.pos[j]];
        Ends {
            pos,
            vel: [v.vel[i], v.vel[j]],
            omega: [v.omega[i], v.omega[j]],
            radius: [v.radius[i], v.radius[j]],
        }
    }
}

/// What one group computes for each lane, before any is written.
struct Group {
    /// Normal force, N (tension positive).
    f_n: L,
    /// |F_t|² and the shear limit.
    ft2: L,
    rt: L,
    u: V,
    force: V,
    n_cross_ft: V,
}

/// Evaluate lanes `k..k + LANES` (all intact) without writing anything.
/// `AVX2`: in [`chunk_avx2`], where [`unit`] may use its instructions.
#[inline(always)]
fn group<S: ShearStrength, const AVX2: bool>(
    how: &Evaluation<'_, ElasticBrittle<S>>,
    view: &View,
    b: &[BondParams],
    ut: &[Vec3],
) -> Group {
    // Written out: a closure this large is not inlined into the AVX2 copy.
    let ends: [Ends; LANES] = [
        Ends::of(&b[0], view),
        Ends::of(&b[1], view),
        Ends::of(&b[2], view),
        Ends::of(&b[3], view),
    ];
    let d = V::of(|l| ends[l].pos[1] - ends[l].pos[0]);
    let d2 = d.dot(&d);
    let dist = lanes(|l| d2[l].sqrt());
    let n = unit::<AVX2>(&d, &dist);
    let f_n = lanes(|l| b[l].kn * (dist[l] - b[l].d0));
    // shear_after_step, lane by lane.
    let e = &ends;
    let dv = V::of(|l| e[l].vel[1] - e[l].vel[0]);
    let wr = V::of(|l| e[l].omega[0] * e[l].radius[0] + e[l].omega[1] * e[l].radius[1]);
    let vrel = dv.zip(&wr.cross(&n), |a, c| a - c);
    let vt = vrel.zip(&n.scale(&n.dot(&vrel)), |a, c| a - c);
    let ut = V::of(|l| ut[l]);
    let dt = lanes(|_| how.dt);
    let kept = ut.zip(&n.scale(&n.dot(&ut)), |a, c| a - c);
    let u = kept.zip(&vt.scale(&dt), |a, c| a + c);
    let ft = u.scale(&lanes(|l| b[l].kt));
    let rt = lanes(|l| how.law.shear.limit(b[l].rt, f_n[l]));
    let force = n.scale(&f_n).zip(&ft, |a, c| a + c);
    Group {
        f_n,
        ft2: ft.dot(&ft),
        rt,
        u,
        force,
        n_cross_ft: n.cross(&ft),
    }
}

/// [`crate::bonds::eval_chunk`] for the seed's law: groups of [`LANES`] intact bonds in
/// lanes, the rest through the scalar kernel; the same sums in the same order.
/// Where the CPU has AVX2 the same code is compiled for it ([`chunk_avx2`]).
#[allow(clippy::too_many_arguments)]
#[inline(never)]
pub(crate) fn eval_chunk_lanes<S: ShearStrength>(
    how: &Evaluation<'_, ElasticBrittle<S>>,
    params: &[BondParams],
    slots: &mut [PairSlot],
    ut: &mut [Vec3],
    intact: &mut [bool],
    broke: &mut [u8],
    state: &mut [()],
    moments: &mut [()],
) -> BondChunkSums {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { chunk_avx2(how, params, slots, ut, intact, broke, state, moments) };
    }
    chunk::<S, false>(how, params, slots, ut, intact, broke, state, moments)
}

/// [`chunk`] compiled for AVX2: four lanes fill one register and every
/// operation has three operands (no register copies). The same IEEE
/// operations in the same order (the compiler never fuses a multiply and an
/// add on its own), so the same bits.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx2")]
fn chunk_avx2<S: ShearStrength>(
    how: &Evaluation<'_, ElasticBrittle<S>>,
    params: &[BondParams],
    slots: &mut [PairSlot],
    ut: &mut [Vec3],
    intact: &mut [bool],
    broke: &mut [u8],
    state: &mut [()],
    moments: &mut [()],
) -> BondChunkSums {
    chunk::<S, true>(how, params, slots, ut, intact, broke, state, moments)
}

/// The body of [`eval_chunk_lanes`], inlined into each instruction set's copy
/// (`AVX2`: the copy in [`chunk_avx2`], which may use its instructions).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn chunk<S: ShearStrength, const AVX2: bool>(
    how: &Evaluation<'_, ElasticBrittle<S>>,
    params: &[BondParams],
    slots: &mut [PairSlot],
    ut: &mut [Vec3],
    intact: &mut [bool],
    broke: &mut [u8],
    state: &mut [()],
    moments: &mut [()],
) -> BondChunkSums {
    let n = params.len();
    let (slots, ut, intact, broke) = (
        &mut slots[..n],
        &mut ut[..n],
        &mut intact[..n],
        &mut broke[..n],
    );
    let (state, moments) = (&mut state[..n], &mut moments[..n]);
    let view = View::of(how.p);
    let mut sums = BondChunkSums::default();
    let mut k = 0;
    while k < n {
        if k + LANES > n || !intact[k..k + LANES].iter().all(|&x| x) {
            // The tail, or a group with a broken bond: one bond, scalar.
            let one = OneBond {
                slot: &mut slots[k],
                ut: &mut ut[k],
                intact: &mut intact[k],
                broke: &mut broke[k],
                state: &mut state[k],
                moment: &mut moments[k],
            };
            eval_one(how, &params[k], one, &mut sums);
            k += 1;
            continue;
        }
        let g = group::<S, AVX2>(how, &view, &params[k..k + LANES], &ut[k..k + LANES]);
        // Whether a lane breaks: `|` over the lanes, no branch per lane.
        let breaks = (0..LANES).fold(false, |any, l| {
            any | (g.f_n[l] > params[k + l].rn) | (g.ft2[l] > g.rt[l] * g.rt[l])
        });
        if !breaks {
            // The common case: all four lanes written at once.
            store_group::<AVX2>(&g, &mut ut[k..k + LANES], &mut slots[k..k + LANES]);
            if how.energy {
                for (b, u) in params[k..k + LANES].iter().zip(&ut[k..k + LANES]) {
                    sums.strain_j += how.law.strain_energy(b, how.p, u, &());
                }
            }
            k += LANES;
            continue;
        }
        for l in 0..LANES {
            let kl = k + l;
            // The scalar kernel's tests, in its order.
            let mode = if g.f_n[l] > params[kl].rn {
                Some(BreakMode::Tension)
            } else if g.ft2[l] > g.rt[l] * g.rt[l] {
                Some(BreakMode::Shear)
            } else {
                None
            };
            if let Some(mode) = mode {
                intact[kl] = false;
                broke[kl] = mode as u8 + 1;
                slots[kl] = PairSlot::default();
                sums.breaks += 1;
                continue;
            }
            ut[kl] = g.u.at(l);
            slots[kl] = PairSlot {
                force: g.force.at(l),
                n_cross_ft: g.n_cross_ft.at(l),
            };
            if how.energy {
                sums.strain_j += how.law.strain_energy(&params[kl], how.p, &ut[kl], &());
            }
        }
        k += LANES;
    }
    sums
}

/// `d / dist`, lane by lane. Left to itself the compiler divides blends of
/// the x and y lanes, five packed divisions where three do (the divider is the
/// group's slowest unit); in the AVX2 copy three are written out.
#[inline(always)]
fn unit<const AVX2: bool>(d: &V, dist: &L) -> V {
    #[cfg(target_arch = "x86_64")]
    if AVX2 {
        // SAFETY: `AVX2` is only set in `chunk_avx2`, which runs once AVX2 was detected.
        return unsafe { avx2::unit(d, dist) };
    }
    V {
        x: lanes(|l| d.x[l] / dist[l]),
        y: lanes(|l| d.y[l] / dist[l]),
        z: lanes(|l| d.z[l] / dist[l]),
    }
}

/// Write a group whose lanes all hold: `ut[l]` = u, `slots[l]` = (force,
/// n × F_t) of lane l. With `AVX2` (only in [`chunk_avx2`]) the lanes are
/// transposed in registers and stored a whole register at a time.
#[inline(always)]
fn store_group<const AVX2: bool>(g: &Group, ut: &mut [Vec3], slots: &mut [PairSlot]) {
    let (ut, slots) = (&mut ut[..LANES], &mut slots[..LANES]);
    #[cfg(target_arch = "x86_64")]
    if AVX2 {
        // SAFETY: `AVX2` is only set in `chunk_avx2`, which runs once AVX2
        // was detected; both slices hold exactly LANES entries.
        unsafe { avx2::store_group(g, ut, slots) };
        return;
    }
    for l in 0..LANES {
        ut[l] = g.u.at(l);
        slots[l] = PairSlot {
            force: g.force.at(l),
            n_cross_ft: g.n_cross_ft.at(l),
        };
    }
}

/// The lanes-to-records transposes of [`store_group`] in AVX2 registers.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{Group, PairSlot, Vec3, L, LANES, V};
    use std::arch::x86_64::*;

    // The records are plain f64s: a Vec3 three, a slot six.
    const _: () = assert!(std::mem::size_of::<Vec3>() == 24 && LANES == 4);
    const _: () = assert!(std::mem::size_of::<PairSlot>() == 48);

    /// `[a, b, c]` lane vectors (a_l, b_l, c_l of lane l) to the 12 doubles
    /// a0 b0 c0 a1 | b1 c1 a2 b2 | c2 a3 b3 c3 at `out`.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn store_three(a: __m256d, b: __m256d, c: __m256d, out: *mut f64) {
        // Each output register takes its three sources' lanes by a
        // permute apiece, then two blends.
        let pick = |x: __m256d, y: __m256d, z: __m256d| {
            _mm256_blend_pd::<0b0100>(_mm256_blend_pd::<0b0010>(x, y), z)
        };
        let r0 = pick(
            _mm256_permute4x64_pd::<0x40>(a),
            _mm256_permute4x64_pd::<0x00>(b),
            _mm256_permute4x64_pd::<0x00>(c),
        );
        let r1 = pick(
            _mm256_permute4x64_pd::<0x81>(b),
            _mm256_permute4x64_pd::<0x04>(c),
            _mm256_permute4x64_pd::<0x20>(a),
        );
        let r2 = pick(
            _mm256_permute4x64_pd::<0xC2>(c),
            _mm256_permute4x64_pd::<0x0C>(a),
            _mm256_permute4x64_pd::<0x30>(b),
        );
        _mm256_storeu_pd(out, r0);
        _mm256_storeu_pd(out.add(4), r1);
        _mm256_storeu_pd(out.add(8), r2);
    }

    /// [`super::unit`]: one packed division per component.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) unsafe fn unit(d: &V, dist: &L) -> V {
        let r = _mm256_loadu_pd(dist.as_ptr());
        let div = |x: &L| {
            let mut out = [0.0; LANES];
            _mm256_storeu_pd(
                out.as_mut_ptr(),
                _mm256_div_pd(_mm256_loadu_pd(x.as_ptr()), r),
            );
            out
        };
        V {
            x: div(&d.x),
            y: div(&d.y),
            z: div(&d.z),
        }
    }

    /// [`super::store_group`]: `ut` and `slots` hold [`LANES`] entries each.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) unsafe fn store_group(g: &Group, ut: &mut [Vec3], slots: &mut [PairSlot]) {
        debug_assert!(ut.len() == LANES && slots.len() == LANES);
        let ld = |x: &[f64; LANES]| _mm256_loadu_pd(x.as_ptr());
        store_three(ld(&g.u.x), ld(&g.u.y), ld(&g.u.z), ut.as_mut_ptr().cast());
        // Slots: a 4 × 4 transpose of (Fx, Fy, Fz, Cx) gives each lane's
        // first four doubles, an unpack of (Cy, Cz) its last two.
        let (fx, fy, fz) = (ld(&g.force.x), ld(&g.force.y), ld(&g.force.z));
        let (cx, cy, cz) = (
            ld(&g.n_cross_ft.x),
            ld(&g.n_cross_ft.y),
            ld(&g.n_cross_ft.z),
        );
        let t0 = _mm256_unpacklo_pd(fx, fy); // fx0 fy0 fx2 fy2
        let t1 = _mm256_unpackhi_pd(fx, fy); // fx1 fy1 fx3 fy3
        let t2 = _mm256_unpacklo_pd(fz, cx); // fz0 cx0 fz2 cx2
        let t3 = _mm256_unpackhi_pd(fz, cx); // fz1 cx1 fz3 cx3
        let u0 = _mm256_unpacklo_pd(cy, cz); // cy0 cz0 cy2 cz2
        let u1 = _mm256_unpackhi_pd(cy, cz); // cy1 cz1 cy3 cz3
        let out: *mut f64 = slots.as_mut_ptr().cast();
        _mm256_storeu_pd(out, _mm256_permute2f128_pd::<0x20>(t0, t2));
        _mm_storeu_pd(out.add(4), _mm256_castpd256_pd128(u0));
        _mm256_storeu_pd(out.add(6), _mm256_permute2f128_pd::<0x20>(t1, t3));
        _mm_storeu_pd(out.add(10), _mm256_castpd256_pd128(u1));
        _mm256_storeu_pd(out.add(12), _mm256_permute2f128_pd::<0x31>(t0, t2));
        _mm_storeu_pd(out.add(16), _mm256_extractf128_pd::<1>(u0));
        _mm256_storeu_pd(out.add(18), _mm256_permute2f128_pd::<0x31>(t1, t3));
        _mm_storeu_pd(out.add(22), _mm256_extractf128_pd::<1>(u1));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bond_laws::strength::{Constant, MohrCoulomb};
    use crate::bonds::eval_chunk;
    use crate::particles::Particles;
    use rand::{Rng, SeedableRng};

    /// A jittered row of spheres, each bonded to its next two, moving and
    /// spinning at random; strengths drawn so that about one bond in five
    /// breaks, in tension or in shear, and some groups start with a broken bond.
    fn scene(seed: u64) -> (Particles, Vec<BondParams>, Vec<Vec3>, Vec<bool>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut p = Particles::default();
        let n = 203;
        for k in 0..n {
            let jitter = Vec3::new(rng.random(), rng.random(), rng.random()) * 1e-4;
            p.push(
                Vec3::new(k as f64 * 1e-3, 0.0, 0.0) + jitter,
                5e-4,
                0,
                2700.0,
            );
            p.vel[k] = Vec3::new(rng.random(), rng.random(), rng.random()) - Vec3::repeat(0.5);
            p.omega[k] =
                (Vec3::new(rng.random(), rng.random(), rng.random()) - Vec3::repeat(0.5)) * 300.0;
        }
        let mut bonds = Vec::new();
        for i in 0..n - 2 {
            for j in [i + 1, i + 2] {
                let d0 = (p.pos[j] - p.pos[i]).norm() * (1.0 + 0.1 * (rng.random::<f64>() - 0.5));
                bonds.push(BondParams {
                    i: i as u32,
                    j: j as u32,
                    kn: 1e7,
                    kt: 3e6,
                    rn: 1e7 * 5e-5 * rng.random::<f64>() * 2.0,
                    rt: 3e6 * 1e-4 * rng.random::<f64>() * 2.0,
                    d0,
                });
            }
        }
        let m = bonds.len();
        let ut = (0..m)
            .map(|_| {
                (Vec3::new(rng.random(), rng.random(), rng.random()) - Vec3::repeat(0.5)) * 1e-4
            })
            .collect();
        let intact = (0..m).map(|_| rng.random::<f64>() > 0.05).collect();
        (p, bonds, ut, intact)
    }

    /// Both kernels on the same input; every output compared bit for bit.
    fn same_bits<S: ShearStrength>(law: ElasticBrittle<S>, seed: u64) -> Vec<u8> {
        let (p, params, ut0, intact0) = scene(seed);
        let m = params.len();
        let run = |f: Kernel<S>| {
            let how = Evaluation {
                law: &law,
                p: &p,
                dt: 1e-6,
                energy: true,
            };
            let (mut slots, mut ut, mut intact) =
                (vec![PairSlot::default(); m], ut0.clone(), intact0.clone());
            let mut broke = vec![0u8; m];
            let (mut st, mut mo) = (vec![(); m], vec![(); m]);
            let sums = f(
                &how,
                &params,
                &mut slots,
                &mut ut,
                &mut intact,
                &mut broke,
                &mut st,
                &mut mo,
            );
            let bits: Vec<u64> = slots
                .iter()
                .flat_map(|s| {
                    s.force
                        .iter()
                        .chain(s.n_cross_ft.iter())
                        .copied()
                        .collect::<Vec<_>>()
                })
                .chain(
                    ut.iter()
                        .flat_map(|u| u.iter().copied().collect::<Vec<_>>()),
                )
                .chain([sums.strain_j])
                .map(f64::to_bits)
                .collect();
            (bits, intact, broke, sums.breaks)
        };
        let scalar = run(eval_chunk::<ElasticBrittle<S>>);
        // The portable copy, and the AVX2 copy where this CPU has AVX2.
        let mut kernels: Vec<(&str, Kernel<S>)> = vec![("portable", chunk::<S, false>)];
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            kernels.push(("avx2", avx2::<S>));
        }
        for (name, kernel) in kernels {
            let lanes = run(kernel);
            assert_eq!(
                scalar.0, lanes.0,
                "{name}: forces, moments, shear displacements or strain differ"
            );
            assert_eq!(scalar.1, lanes.1, "{name}: intact flags differ");
            assert_eq!(scalar.2, lanes.2, "{name}: break modes differ");
            assert_eq!(scalar.3, lanes.3, "{name}: break counts differ");
        }
        scalar.2
    }

    type Kernel<S> = fn(
        &Evaluation<'_, ElasticBrittle<S>>,
        &[BondParams],
        &mut [PairSlot],
        &mut [Vec3],
        &mut [bool],
        &mut [u8],
        &mut [()],
        &mut [()],
    ) -> BondChunkSums;

    /// [`chunk_avx2`] as a plain function; only called once AVX2 was detected.
    #[cfg(target_arch = "x86_64")]
    #[allow(clippy::too_many_arguments)]
    fn avx2<S: ShearStrength>(
        how: &Evaluation<'_, ElasticBrittle<S>>,
        params: &[BondParams],
        slots: &mut [PairSlot],
        ut: &mut [Vec3],
        intact: &mut [bool],
        broke: &mut [u8],
        state: &mut [()],
        moments: &mut [()],
    ) -> BondChunkSums {
        assert!(std::arch::is_x86_feature_detected!("avx2"));
        // SAFETY: the CPU has AVX2 (asserted just above).
        unsafe { chunk_avx2(how, params, slots, ut, intact, broke, state, moments) }
    }

    #[test]
    fn lanes_give_the_scalar_kernels_bits_with_breaks_in_both_modes() {
        for seed in 0..4 {
            let broke = same_bits(ElasticBrittle { shear: Constant }, seed);
            let count = |mode: u8| broke.iter().filter(|&&b| b == mode).count();
            // Tension (1) and shear (2) breaks both occur, so both paths are compared.
            assert!(
                count(1) > 5 && count(2) > 5,
                "seed {seed}: {} / {}",
                count(1),
                count(2)
            );
            same_bits(
                ElasticBrittle {
                    shear: MohrCoulomb::from_degrees(30.0),
                },
                seed,
            );
        }
    }
}
