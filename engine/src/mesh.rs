//! Rigid tool surfaces as indexed triangle meshes: STL import/export, parametric builders
//! (cuboid, cylinder, disc cutter, cone, surface of revolution) and integral properties.
//!
//! Lengths are in whatever unit the caller uses (the engine uses metres; `from_stl` scales
//! files in other units); angles are in radians. Closed meshes are wound counter-clockwise
//! seen from outside, so normals point out of the tool and volumes come out positive.

use nalgebra::{UnitQuaternion, Vector3};
use std::collections::HashMap;
use std::f64::consts::{FRAC_PI_2, TAU};

/// Most segments a builder accepts: beyond this the polygon error (~(2π/n)²) is far below
/// f64 noise on the contact, and memory use only grows.
pub const MAX_SEGMENTS: u32 = 100_000;
/// Weld tolerance relative to the bounding-box diagonal: STL repeats each corner per
/// triangle in f32, so shared corners can differ by rounding.
const WELD_REL: f64 = 1e-9;
/// A triangle is zero-area when twice its area is at most this times its longest edge²
/// (its height is < 1e-12 of its length): no stable normal exists for contact.
const DEGENERATE_REL: f64 = 1e-12;

/// Indexed triangle mesh; `triangles` index `vertices` and are wound counter-clockwise
/// seen from outside.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TriMesh {
    pub vertices: Vec<Vector3<f64>>,
    pub triangles: Vec<[u32; 3]>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MeshError {
    /// A parameter or mesh field is out of range; `field` names it.
    #[error("{field}: {reason}")]
    Invalid { field: &'static str, reason: String },
    /// The STL bytes could not be read.
    #[error("stl: {0}")]
    Stl(String),
}

fn invalid(field: &'static str, reason: String) -> MeshError {
    MeshError::Invalid { field, reason }
}

fn stl(reason: impl Into<String>) -> MeshError {
    MeshError::Stl(reason.into())
}

/// A parameter check: (passes, field, value, what is required).
type Check = (bool, &'static str, f64, &'static str);
const POSITIVE: &str = "must be finite and > 0";
const SEGMENTS: &str = "must be an integer in 3..=100000";

/// The first failing check as `Invalid`, naming the parameter and its value.
fn check(checks: &[Check]) -> Result<(), MeshError> {
    match checks.iter().find(|c| !c.0) {
        Some(&(_, field, v, why)) => Err(invalid(field, format!("{why}, got {v}"))),
        None => Ok(()),
    }
}

fn pos(field: &'static str, v: f64) -> Check {
    (v.is_finite() && v > 0.0, field, v, POSITIVE)
}

fn seg(n: u32) -> Check {
    let ok = (3..=MAX_SEGMENTS).contains(&n);
    (ok, "segments", n.into(), SEGMENTS)
}

/// True when abc has (numerically) zero area; NaN corners count as degenerate.
fn is_degenerate(a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>) -> bool {
    let l2 = [b - a, c - b, a - c]
        .iter()
        .map(|e| e.norm_squared())
        .fold(0.0, f64::max);
    let twice_area = (b - a).cross(&(c - a)).norm();
    twice_area.is_nan() || twice_area <= DEGENERATE_REL * l2
}

type Aabb = (Vector3<f64>, Vector3<f64>);

fn bounds<'a>(points: impl IntoIterator<Item = &'a Vector3<f64>>) -> Option<Aabb> {
    let mut it = points.into_iter();
    let first = *it.next()?;
    Some(it.fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))))
}

type Soup = Vec<[Vector3<f64>; 3]>;

fn word<'a>(words: &mut impl Iterator<Item = &'a str>) -> Result<&'a str, MeshError> {
    words
        .next()
        .ok_or_else(|| stl("ASCII: file ends early (no 'endsolid'?)"))
}

fn expect<'a>(words: &mut impl Iterator<Item = &'a str>, kw: &str) -> Result<(), MeshError> {
    match word(words)? {
        w if w.eq_ignore_ascii_case(kw) => Ok(()),
        w => Err(stl(format!("ASCII: expected '{kw}', found '{w}'"))),
    }
}

fn point<'a>(words: &mut impl Iterator<Item = &'a str>) -> Result<Vector3<f64>, MeshError> {
    let mut p = Vector3::zeros();
    for x in p.iter_mut() {
        let w = word(words)?;
        *x = w
            .parse()
            .map_err(|_| stl(format!("ASCII: '{w}' is not a number")))?;
    }
    Ok(p)
}

/// ASCII STL: `solid name` (facet normal n n n / outer loop / vertex x y z ×≥3 / endloop /
/// endfacet)* `endsolid name`, possibly several solids. Facet normals are ignored: the
/// vertex order defines the side, as the format specifies. Polygons are fanned.
fn parse_ascii(bytes: &[u8]) -> Result<Soup, MeshError> {
    let text = std::str::from_utf8(bytes).map_err(|e| stl(format!("ASCII: not UTF-8 ({e})")))?;
    let is = |w: &str, kw: &str| w.eq_ignore_ascii_case(kw);
    // Solid names are free text to the end of their line: keep only the keyword.
    let named = |w: &str| is(w, "solid") || is(w, "endsolid");
    let mut words = text
        .lines()
        .flat_map(|line| {
            let keep = match line.split_whitespace().next() {
                Some(w) if named(w) => 1,
                _ => usize::MAX,
            };
            line.split_whitespace().take(keep)
        })
        .peekable();
    let (mut soup, mut poly) = (Vec::new(), Vec::new());
    expect(&mut words, "solid")?;
    loop {
        match word(&mut words)? {
            w if is(w, "endsolid") && words.peek().is_none() => return Ok(soup),
            w if is(w, "endsolid") => expect(&mut words, "solid")?,
            w if is(w, "facet") => {
                expect(&mut words, "normal")?;
                point(&mut words)?;
                expect(&mut words, "outer")?;
                expect(&mut words, "loop")?;
                poly.clear();
                while words.next_if(|w| is(w, "vertex")).is_some() {
                    poly.push(point(&mut words)?);
                }
                expect(&mut words, "endloop")?;
                expect(&mut words, "endfacet")?;
                if poly.len() < 3 {
                    return Err(stl(format!("ASCII: facet with {} vertices", poly.len())));
                }
                soup.extend((1..poly.len() - 1).map(|k| [poly[0], poly[k], poly[k + 1]]));
            }
            w => return Err(stl(format!("ASCII: unexpected '{w}'"))),
        }
    }
}

fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

/// Binary STL: 80-byte header, u32 count n, n × (normal, 3 corners as 3 × f32 LE, u16).
fn parse_binary(bytes: &[u8]) -> Result<Soup, MeshError> {
    let len = bytes.len();
    if len < 84 {
        return Err(stl(format!("binary: {len} bytes, the header alone is 84")));
    }
    let n = u64::from(le_u32(bytes, 80));
    let need = 84 + 50 * n;
    if (len as u64) < need {
        let why = format!("binary: header says {n} triangles ({need} bytes), got {len} bytes");
        return Err(stl(why));
    }
    let f = |r: &[u8], at: usize| f64::from(f32::from_bits(le_u32(r, at)));
    let corner = |r: &[u8], k: usize| Vector3::new(f(r, k), f(r, k + 4), f(r, k + 8));
    let records = bytes[84..need as usize].chunks_exact(50);
    Ok(records
        .map(|r| [corner(r, 12), corner(r, 24), corner(r, 36)])
        .collect())
}

impl TriMesh {
    /// Parse STL, binary or ASCII, scaling coordinates by `scale` (1e-3 for a file in mm).
    ///
    /// ASCII when the bytes start with "solid" and parse as ASCII; otherwise binary (many
    /// binary exporters also write "solid" in the header, so such a file is read as binary
    /// when its length is exactly 84 + 50 n for the header's n). Corners within 1e-9 of the
    /// bounding-box diagonal are welded, in order of first appearance (deterministic);
    /// zero-area triangles and the vertices only they used are dropped.
    pub fn from_stl(bytes: &[u8], scale: f64) -> Result<TriMesh, MeshError> {
        check(&[pos("scale", scale)])?;
        let count = |b: &[u8]| u64::from(le_u32(b, 80));
        let binary_len = bytes.len() >= 84 && bytes.len() as u64 == 84 + 50 * count(bytes);
        let soup = if bytes.trim_ascii_start().starts_with(b"solid") {
            match parse_ascii(bytes) {
                Ok(soup) => soup,
                Err(_) if binary_len => parse_binary(bytes)?,
                Err(e) => return Err(e),
            }
        } else {
            parse_binary(bytes)?
        };
        Self::from_soup(&soup, scale)
    }

    /// Weld a triangle soup into an indexed mesh. Grid cells are one weld tolerance wide,
    /// so any partner lies in the 27 cells around a point; the HashMap is only looked up,
    /// never iterated, and ties go to the lowest index, so the output is deterministic.
    fn from_soup(soup: &[[Vector3<f64>; 3]], scale: f64) -> Result<TriMesh, MeshError> {
        let points: Vec<Vector3<f64>> = soup.iter().flatten().map(|p| p * scale).collect();
        if let Some(i) = points.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
            return Err(stl(format!("triangle {}: non-finite coordinate", i / 3)));
        }
        let (lo, hi) = bounds(&points).ok_or_else(|| stl("no triangles"))?;
        let tol = Some(WELD_REL * (hi - lo).norm())
            .filter(|t| t.is_finite())
            .unwrap_or(0.0);
        let cell = if tol > 0.0 { tol } else { 1.0 };
        let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        let mut welded: Vec<Vector3<f64>> = Vec::new();
        let mut remap = Vec::with_capacity(points.len());
        for p in &points {
            let k = ((p - lo) / cell).map(|x| x.floor() as i64);
            let mut found: Option<u32> = None;
            for d in 0..27i64 {
                let off = [d % 3 - 1, d / 3 % 3 - 1, d / 9 - 1];
                let nb = [0, 1, 2].map(|a| k[a].saturating_add(off[a]));
                for &i in grid.get(&nb).into_iter().flatten() {
                    if (welded[i as usize] - p).norm() <= tol && found.is_none_or(|f| i < f) {
                        found = Some(i);
                    }
                }
            }
            let id = match found {
                Some(i) => i,
                None => {
                    let i = u32::try_from(welded.len()).map_err(|_| stl("over 2^32 vertices"))?;
                    welded.push(*p);
                    grid.entry([k.x, k.y, k.z]).or_default().push(i);
                    i
                }
            };
            remap.push(id);
        }
        // Keep non-degenerate triangles, renumbering vertices in order of first use.
        let mut new_index = vec![u32::MAX; welded.len()];
        let (mut vertices, mut triangles) = (Vec::new(), Vec::new());
        for t in remap.chunks_exact(3) {
            let t = [t[0], t[1], t[2]].map(|i| i as usize);
            if is_degenerate(&welded[t[0]], &welded[t[1]], &welded[t[2]]) {
                continue;
            }
            triangles.push(t.map(|i| {
                if new_index[i] == u32::MAX {
                    new_index[i] = vertices.len() as u32;
                    vertices.push(welded[i]);
                }
                new_index[i]
            }));
        }
        if triangles.is_empty() {
            return Err(stl(format!("all {} triangles have zero area", soup.len())));
        }
        Ok(TriMesh {
            vertices,
            triangles,
        })
    }

    /// Binary STL (f32 coordinates, so precision drops to ~1e-7 relative). The header does
    /// not start with "solid", so no reader mistakes it for ASCII.
    pub fn to_stl_binary(&self) -> Vec<u8> {
        let n = self.triangles.len().min(u32::MAX as usize);
        let mut out = Vec::with_capacity(84 + 50 * n);
        let text = b"binary STL from rockcut-engine";
        out.extend_from_slice(text);
        out.resize(80, 0);
        out.extend_from_slice(&(n as u32).to_le_bytes());
        for t in 0..n {
            let corners = self.corners(t).unwrap_or([Vector3::zeros(); 3]);
            for v in std::iter::once(&self.normal(t)).chain(&corners) {
                v.iter()
                    .for_each(|x| out.extend_from_slice(&(*x as f32).to_le_bytes()));
            }
            out.extend_from_slice(&[0, 0]);
        }
        out
    }

    /// Axis-aligned box centred at the origin with half extents `half` (> 0 each).
    pub fn cuboid(half: Vector3<f64>) -> Result<TriMesh, MeshError> {
        check(&[half.x, half.y, half.z].map(|h| pos("half", h)))?;
        // Vertex i has bit 0/1/2 set for +x/+y/+z; quads are counter-clockwise from outside.
        let sign = |i: u32, bit: u32| if i & bit != 0 { 1.0 } else { -1.0 };
        let vertices = (0..8)
            .map(|i| half.component_mul(&Vector3::new(sign(i, 1), sign(i, 2), sign(i, 4))))
            .collect();
        #[rustfmt::skip]
        let quads = [[0, 4, 6, 2], [1, 3, 7, 5], [0, 1, 5, 4],
                     [2, 6, 7, 3], [0, 2, 3, 1], [4, 5, 7, 6]];
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]);
        Ok(TriMesh {
            vertices,
            triangles: triangles.collect(),
        })
    }

    /// Flat square wall of side 2 `half` through the origin, perpendicular to
    /// `normal` (non-zero; its triangles face that way): two triangles, open.
    pub fn square(normal: Vector3<f64>, half: f64) -> Result<TriMesh, MeshError> {
        check(&[pos("half", half)])?;
        let Some(n) = normal.try_normalize(1e-300) else {
            return Err(invalid("normal", "must be a non-zero direction".into()));
        };
        // Any unit vector not along n gives the square's in-plane axes.
        let helper = if n.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let u = n.cross(&helper).normalize() * half;
        let v = n.cross(&u);
        Ok(TriMesh {
            vertices: vec![-u - v, u - v, u + v, -u + v],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        })
    }

    /// Closed cylinder of `radius` about local z from z = 0 to z = `length`, as a prism
    /// on a regular `segments`-gon inscribed in the circle.
    pub fn cylinder(radius: f64, length: f64, segments: u32) -> Result<TriMesh, MeshError> {
        check(&[pos("radius", radius), pos("length", length), seg(segments)])?;
        let (r, l) = (radius, length);
        Self::revolve(&[(0.0, 0.0), (r, 0.0), (r, l), (0.0, l)], segments)
    }

    /// Disc cutter (TBM / linear cutting disc): axle along local y, mid-plane y = 0.
    ///
    /// Cross-section (r, y): a flat rim (tip) of width `tip_width` at r = `radius`; two
    /// flanks that open towards the axle, each at `flank_half_angle` from the mid-plane
    /// normal (the half-angle of the V between them; 0 = constant width) down to
    /// `hub_radius`; inside that a hub of full width
    /// hub_width = tip_width + 2 (radius − hub_radius) tan(flank_half_angle), solid to the
    /// axis. The hub width may not exceed the diameter (that is a drum, not a disc).
    pub fn disc_cutter(
        radius: f64,
        tip_width: f64,
        flank_half_angle: f64,
        hub_radius: f64,
        segments: u32,
    ) -> Result<TriMesh, MeshError> {
        let (r, tip, beta, hub_r) = (radius, tip_width, flank_half_angle, hub_radius);
        let hub_w = tip + 2.0 * (r - hub_r) * beta.tan();
        let (beta_ok, narrow) = ((0.0..FRAC_PI_2).contains(&beta), hub_w <= 2.0 * r);
        check(&[
            pos("radius", r),
            pos("tip_width", tip),
            pos("hub_radius", hub_r),
            seg(segments),
            (beta_ok, "flank_half_angle", beta, "must be in [0, π/2)"),
            (hub_r < r, "hub_radius", hub_r, "must be < radius"),
            (tip <= 2.0 * r, "tip_width", tip, "must be ≤ 2·radius"),
            (narrow, "flank_half_angle", beta, "hub wider than 2·radius"),
        ])?;
        let (t, h) = (tip / 2.0, hub_w / 2.0);
        #[rustfmt::skip]
        let profile = [(0.0, -h), (hub_r, -h), (r, -t), (r, t), (hub_r, h), (0.0, h)];
        // Revolved about z; a −90° turn about x takes z to y.
        let turn = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -FRAC_PI_2);
        Ok(Self::revolve(&profile, segments)?.transformed(&turn, &Vector3::zeros()))
    }

    /// Cone (conical pick tip): apex at the origin, axis +z, `half_angle` in (0, π/2) rad,
    /// base disc of radius `height`·tan(half_angle) at z = `height`.
    pub fn cone(half_angle: f64, height: f64, segments: u32) -> Result<TriMesh, MeshError> {
        let (a, r) = (half_angle, height * half_angle.tan());
        let (a_ok, r_ok) = (a > 0.0 && a < FRAC_PI_2, r.is_finite() && r > 0.0);
        check(&[
            (a_ok, "half_angle", a, "must be in (0, π/2)"),
            pos("height", height),
            seg(segments),
            (r_ok, "half_angle", a, "gives no finite base radius"),
        ])?;
        Self::revolve(&[(0.0, 0.0), (r, height), (0.0, height)], segments)
    }

    /// Surface of revolution about local z of the polyline `profile` of (r ≥ 0, z) points,
    /// sampled at `segments` angles 2πk/segments (k = 0 on +x).
    ///
    /// Points with r = 0 become a single pole vertex. The surface is closed when the
    /// profile starts and ends on the axis, or when it is a loop (last point == first);
    /// closed profiles are reoriented so normals point outwards whichever way they run.
    /// An open profile keeps its direction: normals point to the right of travel in the
    /// (r, z) plane (r to the right, z up). Self-intersecting profiles are not detected.
    pub fn revolve(profile: &[(f64, f64)], segments: u32) -> Result<TriMesh, MeshError> {
        check(&[seg(segments)])?;
        let bad = |why: String| Err(invalid("profile", why));
        if profile.len() < 2 {
            return bad("needs at least 2 points".into());
        }
        let ok = |&(r, z): &(f64, f64)| r.is_finite() && z.is_finite() && r >= 0.0;
        if let Some(i) = profile.iter().position(|p| !ok(p)) {
            return bad(format!("point {i} must be finite with r ≥ 0"));
        }
        let looped = profile.len() >= 4 && profile.first() == profile.last();
        let mut pts = profile[..profile.len() - usize::from(looped)].to_vec();
        let m = pts.len();
        let spans = if looped { m } else { m - 1 };
        if let Some(i) = (0..spans).find(|&i| pts[i] == pts[(i + 1) % m]) {
            return bad(format!("points {i} and {} coincide", (i + 1) % m));
        }
        let next = |i: usize| pts[(i + 1) % m];
        let twice_area: f64 = (0..m)
            .map(|i| pts[i].0 * next(i).1 - next(i).0 * pts[i].1)
            .sum();
        if (looped || (pts[0].0 == 0.0 && pts[m - 1].0 == 0.0)) && twice_area < 0.0 {
            pts.reverse();
        }
        let n = segments as usize;
        let rings = pts.iter().filter(|p| p.0 > 0.0).count();
        if (m + rings * n) as u64 > u32::MAX.into() || (2 * spans * n) as u64 > u32::MAX.into() {
            let why = format!("{segments} × {m} points is too many");
            return Err(invalid("segments", why));
        }
        let (mut vertices, mut start) = (Vec::with_capacity(m + rings * n), Vec::new());
        for &(r, z) in &pts {
            start.push(vertices.len());
            let ring = (0..if r == 0.0 { 1 } else { n }).map(|k| {
                let (s, c) = (TAU * k as f64 / n as f64).sin_cos();
                Vector3::new(r * c, r * s, z)
            });
            vertices.extend(ring);
        }
        let idx = |i: usize, k: usize| (start[i] + if pts[i].0 == 0.0 { 0 } else { k % n }) as u32;
        let mut triangles = Vec::with_capacity(2 * spans * n);
        for (i, j, k) in (0..spans).flat_map(|i| (0..n).map(move |k| (i, (i + 1) % m, k))) {
            // Quad (i,k) (i,k+1) (j,k+1) (j,k): first side along θ, then along the profile;
            // at a pole one of its two triangles collapses and is left out.
            let (a, b, c, d) = (idx(i, k), idx(i, k + 1), idx(j, k + 1), idx(j, k));
            if pts[i].0 > 0.0 {
                triangles.push([a, b, c]);
            }
            if pts[j].0 > 0.0 {
                triangles.push([a, c, d]);
            }
        }
        let mesh = TriMesh {
            vertices,
            triangles,
        };
        // Only a profile with sub-1e-300 features gets here (underflowing cross products).
        mesh.validate()
            .map_err(|e| invalid("profile", e.to_string()))?;
        Ok(mesh)
    }

    /// The mesh moved rigidly: each vertex v becomes rotation·v + translation.
    pub fn transformed(
        &self,
        rotation: &UnitQuaternion<f64>,
        translation: &Vector3<f64>,
    ) -> TriMesh {
        let vertices = self.vertices.iter().map(|v| rotation * v + translation);
        TriMesh {
            vertices: vertices.collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// Both meshes in one (e.g. disc plus hub); `other`'s indices are offset.
    pub fn merged(&self, other: &TriMesh) -> TriMesh {
        let mut out = self.clone();
        out.append(other);
        out
    }

    /// Add `other` to this mesh in place (its indices offset). Appending n
    /// meshes one by one copies each once (amortised), where `a = a.merged(b)`
    /// in a loop copies everything merged so far every time.
    pub fn append(&mut self, other: &TriMesh) {
        let off = u32::try_from(self.vertices.len()).unwrap_or(u32::MAX);
        self.vertices.extend_from_slice(&other.vertices);
        let shifted = other
            .triangles
            .iter()
            .map(|t| t.map(|i| i.saturating_add(off)));
        self.triangles.extend(shifted);
    }

    /// Corners of triangle t, or None when t or one of its indices is out of range.
    fn corners(&self, t: usize) -> Option<[Vector3<f64>; 3]> {
        let [a, b, c] = self
            .triangles
            .get(t)?
            .map(|i| self.vertices.get(i as usize));
        Some([*a?, *b?, *c?])
    }

    fn all_corners(&self) -> impl Iterator<Item = [Vector3<f64>; 3]> + '_ {
        (0..self.triangles.len()).filter_map(|t| self.corners(t))
    }

    /// Enclosed volume by the divergence theorem, Σ a·(b×c)/6, positive for outward
    /// winding; taken about the first vertex so far-from-origin tools keep precision.
    pub fn volume(&self) -> f64 {
        let o = self.vertices.first().copied().unwrap_or_default();
        let tet = |[a, b, c]: [Vector3<f64>; 3]| (a - o).dot(&(b - o).cross(&(c - o))) / 6.0;
        self.all_corners().map(tet).sum()
    }

    /// Surface area (unit²).
    pub fn area(&self) -> f64 {
        self.all_corners()
            .map(|[a, b, c]| (b - a).cross(&(c - a)).norm() / 2.0)
            .sum()
    }

    /// Axis-aligned bounding box (lo, hi) of the vertices; (0, 0) for an empty mesh.
    pub fn aabb(&self) -> (Vector3<f64>, Vector3<f64>) {
        bounds(&self.vertices).unwrap_or_default()
    }

    /// Unit outward normal of triangle t; zero for a zero-area or out-of-range triangle.
    pub fn normal(&self, t: usize) -> Vector3<f64> {
        let n = self.corners(t).map(|[a, b, c]| (b - a).cross(&(c - a)));
        n.and_then(|n| n.try_normalize(0.0)).unwrap_or_default()
    }

    /// Checks at least one triangle, finite vertices, indices in range and no zero-area
    /// triangle; the error names the field ("mesh.vertices" or "mesh.triangles").
    pub fn validate(&self) -> Result<(), MeshError> {
        let tris = |why: String| Err(invalid("mesh.triangles", why));
        if self.triangles.is_empty() {
            return tris("no triangles".into());
        }
        let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        if let Some(i) = self.vertices.iter().position(|v| !finite(v)) {
            let why = format!("vertex {i} is not finite");
            return Err(invalid("mesh.vertices", why));
        }
        for t in 0..self.triangles.len() {
            match self.corners(t) {
                None => return tris(format!("triangle {t} indexes past the vertices")),
                Some([a, b, c]) if is_degenerate(&a, &b, &c) => {
                    return tris(format!("triangle {t} has zero area"))
                }
                Some(_) => {}
            }
        }
        Ok(())
    }

    /// True when every edge is shared by exactly two triangles (watertight), checked by
    /// sorting edges rather than hashing them.
    pub fn is_closed(&self) -> bool {
        let edges = self
            .triangles
            .iter()
            .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])]);
        let mut edges: Vec<(u32, u32)> = edges.map(|(a, b)| (a.min(b), a.max(b))).collect();
        edges.sort_unstable();
        !edges.is_empty() && edges.chunk_by(|x, y| x == y).all(|run| run.len() == 2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    /// Area of the regular n-gon inscribed in the unit circle: the polygon's "π".
    fn k(n: u32) -> f64 {
        n as f64 / 2.0 * (TAU / n as f64).sin()
    }

    /// Valid, closed and consistently wound (each directed edge once, its reverse once),
    /// with positive volume, i.e. normals outwards.
    fn assert_solid(m: &TriMesh) {
        m.validate().unwrap();
        assert!(m.is_closed());
        let e = m
            .triangles
            .iter()
            .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])]);
        let mut e: Vec<_> = e.collect();
        e.sort_unstable();
        assert!(e.windows(2).all(|w| w[0] != w[1]), "edge repeats");
        assert!(e.iter().all(|&(a, b)| e.binary_search(&(b, a)).is_ok()));
        assert!(m.volume() > 0.0);
    }

    fn field<T: std::fmt::Debug>(r: Result<T, MeshError>) -> &'static str {
        match r {
            Err(MeshError::Invalid { field, .. }) => field,
            other => panic!("expected Invalid, got {other:?}"),
        }
    }

    fn box_mesh() -> TriMesh {
        TriMesh::cuboid(Vector3::new(1.0, 2.0, 0.5)).unwrap()
    }

    #[test]
    fn cuboid_is_exact_and_outward() {
        let m = box_mesh();
        assert_solid(&m);
        assert!(rel(m.volume(), 8.0) < 1e-12 && rel(m.area(), 28.0) < 1e-12);
        for (t, c) in m.all_corners().enumerate() {
            let n = m.normal(t);
            let centroid = (c[0] + c[1] + c[2]) / 3.0;
            assert!(n.dot(&centroid) > 0.0, "{t}: {n:?}");
            assert!((n.amax() - 1.0).abs() < 1e-15, "{t}: {n:?}");
        }
        let h = Vector3::new(1.0, 2.0, 0.5);
        assert_eq!(m.aabb(), (-h, h));
    }

    #[test]
    fn cylinder_is_the_polygon_prism() {
        let (r, l, n) = (0.3, 1.7, 37);
        let m = TriMesh::cylinder(r, l, n).unwrap();
        assert_solid(&m);
        assert_eq!((m.vertices.len(), m.triangles.len()), (2 + 2 * 37, 4 * 37));
        assert!(rel(m.volume(), k(n) * r * r * l) < 1e-12);
        // Inscribed polygon: 1 − sin(x)/x ≤ x²/6 with x = 2π/n.
        assert!(rel(m.volume(), PI * r * r * l) < (TAU / n as f64).powi(2) / 6.0);
        let side = 2.0 * r * (PI / n as f64).sin();
        assert!(rel(m.area(), n as f64 * side * l + 2.0 * k(n) * r * r) < 1e-12);
    }

    #[test]
    fn disc_cutter_is_the_revolved_profile() {
        let (r, tip, hub_r) = (0.2159, 0.019, 0.1);
        for (beta, n) in [(0.35, 64), (0.0, 48)] {
            let m = TriMesh::disc_cutter(r, tip, beta, hub_r, n).unwrap();
            assert_solid(&m);
            let hub_w = tip + 2.0 * (r - hub_r) * f64::tan(beta);
            // Slices y = const are regular n-gons: circumradius r on the rim |y| ≤ tip/2,
            // falling linearly to hub_r over each flank (∫ρ² = Δy (r² + r·hub_r + hub_r²)/3).
            let flanks = (hub_w - tip) * (r * r + r * hub_r + hub_r * hub_r) / 3.0;
            let want = k(n) * (r * r * tip + flanks);
            assert!(rel(m.volume(), want) < 1e-12, "beta {beta}");
            let ((lo, hi), want) = (m.aabb(), Vector3::new(r, hub_w / 2.0, r));
            assert!((hi - want).amax() < 1e-12, "{hi}");
            assert!((lo + want).amax() < 1e-12, "{lo}");
        }
    }

    #[test]
    fn cone_volume_and_apex() {
        let (a, h, n) = (0.4, 2.0, 48);
        let m = TriMesh::cone(a, h, n).unwrap();
        assert_solid(&m);
        let r = h * a.tan();
        assert!(rel(m.volume(), k(n) * r * r * h / 3.0) < 1e-12);
        assert!(rel(m.volume(), PI * r * r * h / 3.0) < (TAU / n as f64).powi(2) / 6.0);
        assert!(m.vertices.contains(&Vector3::zeros()));
        assert_eq!((m.aabb().0.z, m.aabb().1.z), (0.0, h));
    }

    #[test]
    fn revolve_loops_either_way_and_open_profiles() {
        let square = [(1.0, 0.0), (2.0, 0.0), (2.0, 1.0), (1.0, 1.0), (1.0, 0.0)];
        let mut reversed = square;
        reversed.reverse();
        for p in [square, reversed] {
            let m = TriMesh::revolve(&p, 40).unwrap();
            assert_solid(&m);
            assert!(rel(m.volume(), k(40) * (4.0 - 1.0)) < 1e-12);
        }
        let tube = TriMesh::revolve(&[(1.0, 0.0), (1.0, 1.0)], 8).unwrap();
        assert!(!tube.is_closed() && tube.triangles.len() == 16);
        let c = tube.corners(0).unwrap().iter().sum::<Vector3<f64>>();
        // Travelling up, the right-hand side is +r: normals face away from the axis.
        assert!(tube.normal(0).dot(&Vector3::new(c.x, c.y, 0.0)) > 0.0);
    }

    #[test]
    fn transform_and_merge() {
        let c = box_mesh();
        let t = Vector3::new(10.0, -5.0, 3.0);
        let m = c.transformed(&UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1), &t);
        assert_solid(&m);
        assert!(rel(m.volume(), 8.0) < 1e-12 && rel(m.area(), 28.0) < 1e-12);
        assert!(((m.aabb().0 + m.aabb().1) / 2.0 - t).amax() < 1e-12);
        let both = c.merged(&m);
        assert_solid(&both);
        assert_eq!(both.triangles.len(), 24);
        assert!(rel(both.volume(), 16.0) < 1e-12);
        let mut appended = c.clone();
        appended.append(&m);
        assert_eq!(appended, both, "append is merged in place");
    }

    #[test]
    fn binary_stl_round_trip() {
        let c = box_mesh(); // f32-exact coordinates
        let bytes = c.to_stl_binary();
        assert_eq!(bytes.len(), 84 + 50 * 12);
        let m = TriMesh::from_stl(&bytes, 1.0).unwrap();
        assert_eq!((m.vertices.len(), m.triangles.len()), (8, 12));
        assert_solid(&m);
        assert!(m.all_corners().eq(c.all_corners()), "same corners");
        assert!(rel(TriMesh::from_stl(&bytes, 1e-3).unwrap().volume(), 8e-9) < 1e-12);
        // Binary with a "solid" header: not ASCII, length fits the count → read as binary.
        let mut solid = bytes.clone();
        solid[..11].copy_from_slice(b"solid cube ");
        assert_eq!(TriMesh::from_stl(&solid, 1.0), Ok(m));
        // f32 rounding of a cylinder still welds to 2 poles + 2 rings.
        let cyl = TriMesh::cylinder(0.3, 1.7, 37).unwrap();
        let back = TriMesh::from_stl(&cyl.to_stl_binary(), 1.0).unwrap();
        assert_solid(&back);
        assert_eq!(back.vertices.len(), cyl.vertices.len());
        assert!(rel(back.volume(), cyl.volume()) < 1e-6);
    }

    /// Tetrahedron in mm, wound outwards; plus a collinear facet (dropped) and a corner
    /// repeated 1e-9 mm off (welded: the tolerance is 1e-9 × 17.3 mm).
    const TETRA: &str = "solid tetra by hand
 facet normal 0 0 -1
  outer loop
   vertex 0 0 0
   vertex 0 10 0
   vertex 10 0 0
  endloop
 endfacet
 facet normal 0 -1 0 outer loop vertex 0 0 0 vertex 10.000000001 0 0 vertex 0 0 10 endloop endfacet
 FACET NORMAL -1 0 0 OUTER LOOP VERTEX 0 0 0 VERTEX 0 0 10 VERTEX 0 10 0 ENDLOOP ENDFACET
 facet normal 0 0 0 outer loop vertex 0 0 0 vertex 5 0 0 vertex 10 0 0 endloop endfacet
 facet normal 0.577 0.577 0.577 outer loop vertex 10 0 0 vertex 0 10 0 vertex 0 0 10 endloop endfacet
endsolid tetra by hand
";

    #[test]
    fn ascii_stl_welds_and_drops_degenerate() {
        let m = TriMesh::from_stl(TETRA.as_bytes(), 1e-3).unwrap();
        assert_eq!((m.vertices.len(), m.triangles.len()), (4, 4));
        assert_solid(&m);
        assert!(rel(m.volume(), 1e-6 / 6.0) < 1e-12);
        assert_eq!(TriMesh::from_stl(TETRA.as_bytes(), 1e-3), Ok(m)); // deterministic
    }

    #[test]
    fn bad_stl_is_an_error_not_a_panic() {
        let good = box_mesh().to_stl_binary();
        let mut cases: Vec<Vec<u8>> = vec![vec![], b"solid".to_vec(), vec![0; 83], vec![0; 84]];
        cases.extend([&good[..good.len() - 1], &good[..200], &good[..90]].map(|b| b.to_vec()));
        let mut huge = good[..84].to_vec();
        huge[80..].copy_from_slice(&u32::MAX.to_le_bytes());
        let mut nan = good.clone();
        nan[96..100].copy_from_slice(&f32::NAN.to_le_bytes());
        let mut zero_area = vec![0; 134];
        zero_area[80] = 1;
        cases.extend([huge, nan, zero_area]);
        let ascii = [
            &TETRA[..TETRA.len() / 2],
            &TETRA.replace("vertex 0 10 0", "vertex 0 nan 0"),
            &TETRA.replace("vertex 0 10 0", "vertex 0 1e400 0"),
            &TETRA.replace("vertex 0 10 0", "vertex 0 10"),
            &TETRA.replacen("outer loop", "outer", 1),
            &TETRA.replace("endsolid tetra by hand", ""),
            "solid empty\nendsolid empty\n",
        ];
        cases.extend(ascii.map(|s| s.as_bytes().to_vec()));
        for (i, bytes) in cases.iter().enumerate() {
            let r = TriMesh::from_stl(bytes, 1.0);
            assert!(matches!(r, Err(MeshError::Stl(_))), "case {i}: {r:?}");
        }
        assert_eq!(field(TriMesh::from_stl(&good, 0.0)), "scale");
        assert_eq!(field(TriMesh::from_stl(&good, f64::NAN)), "scale");
        // Random bytes, some with a "solid" start or a count that fits: must not panic.
        let mut x = 7u64;
        for len in 0..400usize {
            let mut next = || {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (x >> 56) as u8
            };
            let mut b: Vec<u8> = (0..len).map(|_| next()).collect();
            if len % 3 == 0 && len >= 5 {
                b[..5].copy_from_slice(b"solid");
            }
            if len >= 84 && (len - 84) % 50 == 0 {
                b[80..84].copy_from_slice(&(((len - 84) / 50) as u32).to_le_bytes());
            }
            let _ = TriMesh::from_stl(&b, 1.0);
        }
    }

    #[test]
    fn validation_names_the_field() {
        let with = |f: &dyn Fn(&mut TriMesh)| {
            let mut m = box_mesh();
            f(&mut m);
            field(m.validate())
        };
        assert_eq!(with(&|m| m.triangles.clear()), "mesh.triangles");
        assert_eq!(with(&|m| m.vertices[3].y = f64::NAN), "mesh.vertices");
        assert_eq!(with(&|m| m.triangles[5][1] = 8), "mesh.triangles");
        assert_eq!(with(&|m| m.triangles[2] = [0, 0, 1]), "mesh.triangles");
        assert_eq!(with(&|m| m.vertices[1] = m.vertices[0]), "mesh.triangles");
        let v = |y: f64| Vector3::new(1.0, y, 1.0);
        let is = |r: Result<TriMesh, MeshError>, want| assert_eq!(field(r), want);
        type M = TriMesh;
        is(M::cuboid(v(-1.0)), "half");
        is(M::cuboid(v(f64::NAN)), "half");
        is(M::cylinder(0.0, 1.0, 8), "radius");
        is(M::cylinder(1.0, f64::INFINITY, 8), "length");
        is(M::cylinder(1.0, 1.0, 2), "segments");
        is(M::cylinder(1.0, 1.0, MAX_SEGMENTS + 1), "segments");
        is(M::disc_cutter(1.0, 0.1, 0.3, 1.0, 8), "hub_radius");
        is(M::disc_cutter(1.0, 2.5, 0.0, 0.5, 8), "tip_width");
        is(
            M::disc_cutter(1.0, 0.1, FRAC_PI_2, 0.5, 8),
            "flank_half_angle",
        );
        is(M::disc_cutter(1.0, 0.1, 1.5, 0.1, 8), "flank_half_angle");
        is(M::disc_cutter(1.0, 0.1, -0.1, 0.5, 8), "flank_half_angle");
        is(M::cone(0.0, 1.0, 8), "half_angle");
        is(M::cone(FRAC_PI_2, 1.0, 8), "half_angle");
        is(M::cone(0.3, -1.0, 8), "height");
        is(M::revolve(&[(1.0, 0.0)], 8), "profile");
        is(M::revolve(&[(-1.0, 0.0), (1.0, 1.0)], 8), "profile");
        is(
            M::revolve(&[(0.0, 0.0), (1.0, 0.0), (1.0, 0.0)], 8),
            "profile",
        );
        let empty = M {
            vertices: vec![],
            triangles: vec![],
        };
        let open = M::revolve(&[(0.0, 0.0), (1.0, 0.0)], 8).unwrap();
        assert!(!empty.is_closed() && !open.is_closed());
    }

    #[test]
    fn serde_round_trip() {
        let m = box_mesh();
        let json = serde_json::to_string(&m).unwrap();
        assert_eq!(serde_json::from_str::<TriMesh>(&json).unwrap(), m);
    }
}
