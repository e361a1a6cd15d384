//! Point–triangle and point–box distance queries: the inner loop of sphere–tool contact.
//!
//! Everything here is allocation-free and `#[inline]`; the only branches are the Voronoi
//! region tests (plus a cold fallback for zero-area triangles, which STL files do contain).

use nalgebra::Vector3;

/// Which part of a triangle (a, b, c) is closest: its interior, an edge (0 = ab, 1 = bc,
/// 2 = ca) or a vertex (0 = a, 1 = b, 2 = c). Contact uses it to pick the contact normal
/// (face normal vs. direction to the point) and to avoid double-counting shared edges.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Feature {
    Face,
    Edge(u8),
    Vertex(u8),
}

/// sin² of the angle at `a` below which a triangle is treated as a segment (angle < 1e-6 rad).
/// Such slivers are segments to within 1e-6 of their size, and their plane normal is
/// dominated by rounding, so projecting onto that plane would be noise.
const SLIVER_SIN2: f64 = 1e-12;

/// Edge parameter `n / d` clamped to [0, 1]; 0 when `d` is not positive (zero-length edge),
/// so a degenerate edge yields its start point instead of NaN.
#[inline(always)]
fn ratio(n: f64, d: f64) -> f64 {
    if d > 0.0 {
        (n / d).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Closest point of triangle abc to `p` and the feature it lies on.
///
/// Region tests after Ericson, *Real-Time Collision Detection* §5.1.5: vertex regions,
/// then edge regions, via dot products of the edges with the vectors to `p`; only the
/// face region needs the normal. Any length unit; the result is in the same unit.
///
/// Zero-area triangles (coincident or collinear corners) give the closest point of
/// their boundary segments, never NaN. For that, each edge test also asks its edge to
/// have non-zero length (`d1 > d3` is |ab|² > 0), so a collapsed edge never claims a
/// point that belongs to another edge.
#[inline]
pub fn closest_point_on_triangle(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    c: &Vector3<f64>,
) -> (Vector3<f64>, Feature) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (*a, Feature::Vertex(0));
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (*b, Feature::Vertex(1));
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 && d1 > d3 {
        return (a + ab * ratio(d1, d1 - d3), Feature::Edge(0));
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (*c, Feature::Vertex(2));
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 && d2 > d6 {
        return (a + ac * ratio(d2, d2 - d6), Feature::Edge(2));
    }
    let va = d3 * d6 - d5 * d4;
    let (e43, e56) = (d4 - d3, d5 - d6);
    if va <= 0.0 && e43 >= 0.0 && e56 >= 0.0 && e43 + e56 > 0.0 {
        return (b + (c - b) * ratio(e43, e43 + e56), Feature::Edge(1));
    }
    // Face region: project onto the plane. The normal is taken from the cross product
    // (accurate to rounding of the edges) rather than from va + vb + vc, whose rounding
    // grows with |p - a|², so the sliver test below does not depend on where p is.
    let n = ab.cross(&ac);
    let n2 = n.norm_squared();
    if n2 > SLIVER_SIN2 * ab.norm_squared() * ac.norm_squared() {
        return (p - n * (n.dot(&ap) / n2), Feature::Face);
    }
    closest_on_boundary(p, a, b, c)
}

/// Closest point on segment s→e as (point, parameter in [0, 1]); parameter 0 for s == e.
#[inline(always)]
fn closest_on_segment(p: &Vector3<f64>, s: &Vector3<f64>, e: &Vector3<f64>) -> (Vector3<f64>, f64) {
    let d = e - s;
    let t = ratio(d.dot(&(p - s)), d.norm_squared());
    (s + d * t, t)
}

/// Zero-area triangle: it is the union of its edges, so take the best edge.
#[cold]
#[inline(never)]
fn closest_on_boundary(
    p: &Vector3<f64>,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    c: &Vector3<f64>,
) -> (Vector3<f64>, Feature) {
    let corners = [a, b, c];
    let mut best = (*a, Feature::Vertex(0));
    let mut best_d2 = f64::INFINITY;
    for k in 0..3u8 {
        let (s, e) = (corners[k as usize], corners[(k as usize + 1) % 3]);
        let (q, t) = closest_on_segment(p, s, e);
        let d2 = (p - q).norm_squared();
        if d2 < best_d2 {
            let feature = if t <= 0.0 {
                Feature::Vertex(k)
            } else if t >= 1.0 {
                Feature::Vertex((k + 1) % 3)
            } else {
                Feature::Edge(k)
            };
            best = (q, feature);
            best_d2 = d2;
        }
    }
    best
}

/// Squared distance from `p` to the axis-aligned box [lo, hi] (lo ≤ hi per axis); 0 inside.
/// Squared, so broad-phase culling against r² needs no square root.
#[inline]
pub fn point_aabb_dist2(p: &Vector3<f64>, lo: &Vector3<f64>, hi: &Vector3<f64>) -> f64 {
    let mut d2 = 0.0;
    for i in 0..3 {
        let d = (lo[i] - p[i]).max(p[i] - hi[i]).max(0.0);
        d2 += d * d;
    }
    d2
}

/// Slack of [`TriangleBounds::misses`], relative to the triangle's size plus r:
/// far above the rounding of its few products, so a triangle it rejects could
/// never have passed the exact test `|p − closest point|² < r²` (the contact
/// selection stays bit-identical).
const CULL_SLACK: f64 = 1e-9;

/// sin² of the angle at `a` above which the plane test is used: the normal's
/// direction is then good to ~1e-14 rad, its error over the triangle far below
/// the slack.
const PLANE_SIN2: f64 = 1e-4;

/// Cheap bounds of a triangle for rejecting far spheres before the closest-point
/// test: its bounding sphere and, unless it is a sliver, its plane.
#[derive(Clone, Copy, Debug)]
pub struct TriangleBounds {
    centre: Vector3<f64>,
    radius: f64,
    /// Unit normal; zero turns the plane test off.
    normal: Vector3<f64>,
}

impl TriangleBounds {
    pub fn new(a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>) -> TriangleBounds {
        let centre = (a + b + c) / 3.0;
        let radius = [a, b, c]
            .iter()
            .map(|v| (*v - centre).norm())
            .fold(0.0, f64::max);
        let (ab, ac) = (b - a, c - a);
        let n = ab.cross(&ac);
        // A near-sliver's normal is too rough for the plane test.
        let flat = n.norm_squared() > PLANE_SIN2 * ab.norm_squared() * ac.norm_squared();
        let normal = if flat {
            n.normalize()
        } else {
            Vector3::zeros()
        };
        TriangleBounds {
            centre,
            radius,
            normal,
        }
    }

    /// A lower bound of the distance from `p` to the triangle (its bounding sphere's).
    #[inline]
    pub fn distance_at_least(&self, p: &Vector3<f64>) -> f64 {
        (p - self.centre).norm() - self.radius
    }

    /// True when a sphere at `p` of radius r surely does not reach the triangle:
    /// its centre is beyond r of the bounding sphere or of the plane. Every
    /// point of the triangle lies in both, so the closest point is at least that far.
    #[inline]
    pub fn misses(&self, p: &Vector3<f64>, r: f64) -> bool {
        let slack = CULL_SLACK * (self.radius + r);
        let reach = self.radius + r + slack;
        let d = p - self.centre;
        d.norm_squared() > reach * reach || self.normal.dot(&d).abs() > r + slack
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    /// Deterministic LCG (Knuth MMIX constants) → uniform in [lo, hi).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self, lo: f64, hi: f64) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
        }
        fn vec(&mut self, s: f64) -> Vector3<f64> {
            v(self.next(-s, s), self.next(-s, s), self.next(-s, s))
        }
    }

    /// Minimum distance from p to the barycentric grid a + (i/n) ab + (j/n) ac, i + j ≤ n.
    fn grid_dist(
        p: &Vector3<f64>,
        a: &Vector3<f64>,
        b: &Vector3<f64>,
        c: &Vector3<f64>,
        n: u32,
    ) -> f64 {
        let mut best = f64::INFINITY;
        for i in 0..=n {
            for j in 0..=(n - i) {
                let q = a + (b - a) * (i as f64 / n as f64) + (c - a) * (j as f64 / n as f64);
                best = best.min((p - q).norm());
            }
        }
        best
    }

    fn seg_dist(p: &Vector3<f64>, s: &Vector3<f64>, e: &Vector3<f64>) -> f64 {
        (p - closest_on_segment(p, s, e).0).norm()
    }

    const TRI: [[f64; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

    fn unit_tri(p: Vector3<f64>) -> (Vector3<f64>, Feature) {
        let [a, b, c] = TRI.map(Vector3::from);
        closest_point_on_triangle(&p, &a, &b, &c)
    }

    #[test]
    fn regions_of_unit_triangle() {
        let cases = [
            (v(0.25, 0.25, 2.0), v(0.25, 0.25, 0.0), Feature::Face),
            (v(0.2, 0.3, -0.7), v(0.2, 0.3, 0.0), Feature::Face),
            (v(0.5, -1.0, 0.3), v(0.5, 0.0, 0.0), Feature::Edge(0)),
            (v(1.0, 1.0, -0.5), v(0.5, 0.5, 0.0), Feature::Edge(1)),
            (v(-1.0, 0.5, 0.2), v(0.0, 0.5, 0.0), Feature::Edge(2)),
            (v(-1.0, -1.0, 0.5), v(0.0, 0.0, 0.0), Feature::Vertex(0)),
            (v(2.0, -0.5, 0.0), v(1.0, 0.0, 0.0), Feature::Vertex(1)),
            (v(-0.5, 2.0, 1.0), v(0.0, 1.0, 0.0), Feature::Vertex(2)),
            // On the triangle: the point itself.
            (v(0.2, 0.3, 0.0), v(0.2, 0.3, 0.0), Feature::Face),
            (v(0.5, 0.0, 0.0), v(0.5, 0.0, 0.0), Feature::Edge(0)),
            (v(1.0, 0.0, 0.0), v(1.0, 0.0, 0.0), Feature::Vertex(1)),
        ];
        for (p, want, feature) in cases {
            let (q, f) = unit_tri(p);
            assert!(
                (q - want).norm() < 1e-15,
                "p={p:?}: got {q:?}, want {want:?}"
            );
            assert_eq!(f, feature, "p={p:?}");
        }
    }

    #[test]
    fn bounds_reject_only_spheres_that_miss() {
        let mut rng = Lcg(777);
        let (mut rejected, mut touching) = (0, 0);
        for case in 0..20_000 {
            let (a, b, c) = (rng.vec(1.0), rng.vec(1.0), rng.vec(1.0));
            let p = rng.vec(2.0);
            let r = rng.next(0.01, 1.0);
            let (q, _) = closest_point_on_triangle(&p, &a, &b, &c);
            let hit = (p - q).norm_squared() < r * r;
            if TriangleBounds::new(&a, &b, &c).misses(&p, r) {
                rejected += 1;
                assert!(!hit, "case {case}: rejected a sphere that touches");
            }
            touching += usize::from(hit);
        }
        // The bounds must also do their job: most misses are caught (93 % here).
        let misses = 20_000 - touching;
        assert!(
            rejected * 100 > misses * 85,
            "{rejected} of {misses} misses"
        );
    }

    #[test]
    fn bounds_at_the_edge_of_reach() {
        let [a, b, c] = TRI.map(Vector3::from);
        let bounds = TriangleBounds::new(&a, &b, &c);
        // Above the face: the plane decides, exactly at r the sphere just touches.
        let p = v(0.25, 0.25, 0.5);
        assert!(!bounds.misses(&p, 0.5));
        assert!(!bounds.misses(&p, 0.5 * (1.0 - 1e-12)));
        assert!(bounds.misses(&p, 0.4999));
        // A sliver has no plane test: only its bounding sphere rejects.
        let sliver = TriangleBounds::new(&a, &b, &v(2.0, 1e-9, 0.0));
        assert!(!sliver.misses(&v(1.0, 0.0, 0.6), 0.5));
        assert!(sliver.misses(&v(1.0, 0.0, 3.0), 0.5));
    }

    #[test]
    fn random_against_barycentric_grid() {
        let mut rng = Lcg(12345);
        let n = 200;
        for case in 0..300 {
            let (a, b, c) = (rng.vec(1.0), rng.vec(1.0), rng.vec(1.0));
            let p = rng.vec(2.0);
            let (q, f) = closest_point_on_triangle(&p, &a, &b, &c);
            let d = (p - q).norm();
            let g = grid_dist(&p, &a, &b, &c, n);
            // Every triangle point is within (longest edge)/n of a grid point.
            let h = (b - a).norm().max((c - b).norm()).max((a - c).norm()) / n as f64;
            assert!(d <= g + 1e-12, "case {case}: exact {d} worse than grid {g}");
            assert!(
                g - d <= h,
                "case {case}: exact {d}, grid {g}, grid tolerance {h}"
            );
            // The point lies on the reported feature.
            let on = match f {
                Feature::Vertex(k) => (q - [a, b, c][k as usize]).norm(),
                Feature::Edge(k) => {
                    let (s, e) = [(a, b), (b, c), (c, a)][k as usize];
                    seg_dist(&q, &s, &e)
                }
                Feature::Face => {
                    let nrm = (b - a).cross(&(c - a)).normalize();
                    (p - q).cross(&nrm).norm() // p - q is along the normal
                }
            };
            assert!(
                on < 1e-12,
                "case {case}: {q:?} off its feature {f:?} by {on}"
            );
        }
    }

    #[test]
    fn degenerate_triangles_are_segments_or_points() {
        let mut rng = Lcg(99);
        let dir = v(0.3, 0.7, 0.1);
        let o = v(0.1, -0.2, 0.3);
        // Collinear (c beyond b), two corners coincident, all three coincident.
        let tris = [
            (o, o + dir, o + dir * 2.0, (o, o + dir * 2.0)),
            (o, o, o + dir, (o, o + dir)),
            (o + dir, o, o + dir, (o, o + dir)),
            (o, o + dir, o + dir, (o, o + dir)),
            (o, o, o, (o, o)),
        ];
        for (i, (a, b, c, (s, e))) in tris.into_iter().enumerate() {
            for _ in 0..200 {
                let p = rng.vec(2.0);
                let (q, _) = closest_point_on_triangle(&p, &a, &b, &c);
                assert!(q.iter().all(|x| x.is_finite()), "tri {i}: {q:?}");
                let want = seg_dist(&p, &s, &e);
                assert!(((p - q).norm() - want).abs() < 1e-12, "tri {i}: p={p:?}");
            }
        }
    }

    #[test]
    fn aabb_distance() {
        let (lo, hi) = (v(-1.0, -2.0, 0.0), v(1.0, 2.0, 3.0));
        assert_eq!(point_aabb_dist2(&v(0.5, -1.0, 2.0), &lo, &hi), 0.0);
        assert_eq!(point_aabb_dist2(&v(1.0, 2.0, 3.0), &lo, &hi), 0.0);
        assert_eq!(point_aabb_dist2(&v(0.0, 0.0, -2.0), &lo, &hi), 4.0);
        assert_eq!(
            point_aabb_dist2(&v(3.0, -5.0, 4.0), &lo, &hi),
            4.0 + 9.0 + 1.0
        );
    }
}
