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

fn invalid(field: &'static str, reason: impl Into<String>) -> MeshError {
    MeshError::Invalid { field, reason: reason.into() }
}

fn stl(reason: impl Into<String>) -> MeshError {
    MeshError::Stl(reason.into())
}

fn positive(field: &'static str, v: f64) -> Result<f64, MeshError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(field, format!("must be finite and > 0, got {v}")))
    }
}

fn check_segments(segments: u32) -> Result<(), MeshError> {
    if (3..=MAX_SEGMENTS).contains(&segments) {
        Ok(())
    } else {
        Err(invalid("segments", format!("must be in 3..={MAX_SEGMENTS}, got {segments}")))
    }
}

/// True when abc has (numerically) zero area; NaN corners count as degenerate.
fn is_degenerate(a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>) -> bool {
    let l2 = (b - a).norm_squared().max((c - b).norm_squared()).max((a - c).norm_squared());
    !((b - a).cross(&(c - a)).norm() > DEGENERATE_REL * l2)
}

fn bounds<'a>(points: impl IntoIterator<Item = &'a Vector3<f64>>) -> Option<(Vector3<f64>, Vector3<f64>)> {
    points.into_iter().fold(None, |acc, p| match acc {
        None => Some((*p, *p)),
        Some((lo, hi)) => Some((lo.inf(p), hi.sup(p))),
    })
}

type Soup = Vec<[Vector3<f64>; 3]>;

/// Whitespace tokens of an ASCII STL with their line numbers (for error messages).
struct Tokens<'a> {
    list: Vec<(usize, &'a str)>,
    pos: usize,
}

impl<'a> Tokens<'a> {
    fn next(&mut self) -> Option<(usize, &'a str)> {
        let t = self.list.get(self.pos).copied();
        self.pos += 1;
        t
    }
    fn peek_is(&self, kw: &str) -> bool {
        self.list.get(self.pos).is_some_and(|t| t.1.eq_ignore_ascii_case(kw))
    }
    fn expect(&mut self, kw: &str) -> Result<(), MeshError> {
        match self.next() {
            Some((_, t)) if t.eq_ignore_ascii_case(kw) => Ok(()),
            Some((line, t)) => Err(stl(format!("ASCII line {line}: expected '{kw}', found '{t}'"))),
            None => Err(stl(format!("ASCII: file ends where '{kw}' was expected"))),
        }
    }
    fn number(&mut self) -> Result<f64, MeshError> {
        match self.next() {
            Some((line, t)) => t
                .parse::<f64>()
                .map_err(|_| stl(format!("ASCII line {line}: '{t}' is not a number"))),
            None => Err(stl("ASCII: file ends inside a facet")),
        }
    }
    fn point(&mut self) -> Result<Vector3<f64>, MeshError> {
        Ok(Vector3::new(self.number()?, self.number()?, self.number()?))
    }
}

/// ASCII STL: `solid name` (facet normal n n n / outer loop / vertex x y z ×≥3 / endloop /
/// endfacet)* `endsolid name`, possibly several solids. Facet normals are ignored: the
/// vertex order defines the side, as the format specifies. Polygons are fanned.
fn parse_ascii(bytes: &[u8]) -> Result<Soup, MeshError> {
    let text = std::str::from_utf8(bytes).map_err(|e| stl(format!("ASCII: not UTF-8 ({e})")))?;
    let mut list = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        if let Some(first) = words.next() {
            list.push((i + 1, first));
            // Solid names are free text to the end of the line.
            if !first.eq_ignore_ascii_case("solid") && !first.eq_ignore_ascii_case("endsolid") {
                list.extend(words.map(|w| (i + 1, w)));
            }
        }
    }
    let mut tok = Tokens { list, pos: 0 };
    let mut soup = Vec::new();
    let mut poly = Vec::new();
    tok.expect("solid")?;
    loop {
        match tok.next() {
            None => return Err(stl("ASCII: file ends without 'endsolid'")),
            Some((_, t)) if t.eq_ignore_ascii_case("endsolid") => {
                if tok.pos >= tok.list.len() {
                    return Ok(soup);
                }
                tok.expect("solid")?;
            }
            Some((line, t)) if t.eq_ignore_ascii_case("facet") => {
                tok.expect("normal")?;
                tok.point()?;
                tok.expect("outer")?;
                tok.expect("loop")?;
                poly.clear();
                while tok.peek_is("vertex") {
                    tok.pos += 1;
                    poly.push(tok.point()?);
                }
                tok.expect("endloop")?;
                tok.expect("endfacet")?;
                if poly.len() < 3 {
                    return Err(stl(format!("ASCII line {line}: facet has {} vertices", poly.len())));
                }
                soup.extend((1..poly.len() - 1).map(|k| [poly[0], poly[k], poly[k + 1]]));
            }
            Some((line, t)) => return Err(stl(format!("ASCII line {line}: unexpected '{t}'"))),
        }
    }
}

fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

/// Binary STL: 80-byte header, u32 count n, n × (normal, 3 corners as 3 × f32 LE, u16).
fn parse_binary(bytes: &[u8]) -> Result<Soup, MeshError> {
    if bytes.len() < 84 {
        return Err(stl(format!("binary: {} bytes, shorter than the 84-byte header", bytes.len())));
    }
    let n = u64::from(le_u32(bytes, 80));
    let need = 84 + 50 * n;
    if (bytes.len() as u64) < need {
        return Err(stl(format!("binary: header says {n} triangles ({need} bytes), got {} bytes", bytes.len())));
    }
    let f = |r: &[u8], at: usize| f64::from(f32::from_bits(le_u32(r, at)));
    let corner = |r: &[u8], k: usize| Vector3::new(f(r, 12 + 12 * k), f(r, 16 + 12 * k), f(r, 20 + 12 * k));
    Ok(bytes[84..need as usize]
        .chunks_exact(50)
        .map(|r| [corner(r, 0), corner(r, 1), corner(r, 2)])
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
        positive("scale", scale)?;
        let binary_len = bytes.len() >= 84 && bytes.len() as u64 == 84 + 50 * u64::from(le_u32(bytes, 80));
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

    /// Weld a triangle soup into an indexed mesh. The grid has cells of the weld
    /// tolerance, so any partner lies in the 27 neighbouring cells; the HashMap is only
    /// looked up, never iterated, so the output order is that of the input.
    fn from_soup(soup: &[[Vector3<f64>; 3]], scale: f64) -> Result<TriMesh, MeshError> {
        let mut points = Vec::with_capacity(3 * soup.len());
        for (t, tri) in soup.iter().enumerate() {
            for p in tri {
                let q = p * scale;
                if !q.iter().all(|x| x.is_finite()) {
                    return Err(stl(format!("triangle {t}: non-finite coordinate")));
                }
                points.push(q);
            }
        }
        let (lo, hi) = bounds(&points).ok_or_else(|| stl("no triangles"))?;
        let tol = Some(WELD_REL * (hi - lo).norm()).filter(|t| t.is_finite()).unwrap_or(0.0);
        let cell = if tol > 0.0 { tol } else { 1.0 };
        let key = |p: &Vector3<f64>| ((p - lo) / cell).map(|x| x.floor() as i64);
        let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        let mut welded: Vec<Vector3<f64>> = Vec::new();
        let mut remap = Vec::with_capacity(points.len());
        for p in &points {
            let k = key(p);
            let mut found: Option<u32> = None;
            for d in 0..27i64 {
                let nb = [k.x.saturating_add(d % 3 - 1), k.y.saturating_add(d / 3 % 3 - 1), k.z.saturating_add(d / 9 - 1)];
                for &i in grid.get(&nb).map_or(&[][..], |v| v.as_slice()) {
                    if (welded[i as usize] - p).norm() <= tol && found.is_none_or(|f| i < f) {
                        found = Some(i);
                    }
                }
            }
            let id = match found {
                Some(i) => i,
                None => {
                    let i = u32::try_from(welded.len()).map_err(|_| stl("more than 2^32 vertices"))?;
                    welded.push(*p);
                    grid.entry([k.x, k.y, k.z]).or_default().push(i);
                    i
                }
            };
            remap.push(id);
        }
        let mut new_index = vec![u32::MAX; welded.len()];
        let mut mesh = TriMesh { vertices: Vec::new(), triangles: Vec::new() };
        for t in remap.chunks_exact(3) {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| welded[i as usize]);
            if is_degenerate(&a, &b, &c) {
                continue;
            }
            mesh.triangles.push([t[0], t[1], t[2]].map(|i| {
                if new_index[i as usize] == u32::MAX {
                    new_index[i as usize] = mesh.vertices.len() as u32;
                    mesh.vertices.push(welded[i as usize]);
                }
                new_index[i as usize]
            }));
        }
        if mesh.triangles.is_empty() {
            return Err(stl(format!("all {} triangles have zero area", soup.len())));
        }
        Ok(mesh)
    }

    /// Binary STL (f32 coordinates, so precision drops to ~1e-7 relative). The header does
    /// not start with "solid", so no reader mistakes it for ASCII.
    pub fn to_stl_binary(&self) -> Vec<u8> {
        let n = self.triangles.len().min(u32::MAX as usize);
        let mut out = Vec::with_capacity(84 + 50 * n);
        let mut header = [0u8; 80];
        let text = b"binary STL from rockcut-engine";
        header[..text.len()].copy_from_slice(text);
        out.extend_from_slice(&header);
        out.extend_from_slice(&(n as u32).to_le_bytes());
        for (t, tri) in self.triangles.iter().enumerate().take(n) {
            let nrm = self.normal(t);
            let corners = tri.map(|i| self.vertices.get(i as usize).copied().unwrap_or_else(Vector3::zeros));
            for v in std::iter::once(&nrm).chain(&corners) {
                for x in v.iter() {
                    out.extend_from_slice(&(*x as f32).to_le_bytes());
                }
            }
            out.extend_from_slice(&[0, 0]);
        }
        out
    }

    /// Axis-aligned box centred at the origin with half extents `half` (> 0 each).
    pub fn cuboid(half: Vector3<f64>) -> Result<TriMesh, MeshError> {
        for x in half.iter() {
            positive("half", *x)?;
        }
        // Vertex i has bit 0/1/2 set for +x/+y/+z; quads are counter-clockwise from outside.
        let vertices = (0..8)
            .map(|i| half.zip_map(&Vector3::new(i & 1, i & 2, i & 4), |h, bit| if bit != 0 { h } else { -h }))
            .collect();
        let quads = [[0, 4, 6, 2], [1, 3, 7, 5], [0, 1, 5, 4], [2, 6, 7, 3], [0, 2, 3, 1], [4, 5, 7, 6]];
        let triangles = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
        Ok(TriMesh { vertices, triangles })
    }

    /// Closed cylinder of `radius` about local z from z = 0 to z = `length`, as a prism
    /// on a regular `segments`-gon inscribed in the circle.
    pub fn cylinder(radius: f64, length: f64, segments: u32) -> Result<TriMesh, MeshError> {
        let r = positive("radius", radius)?;
        let l = positive("length", length)?;
        check_segments(segments)?;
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
        let r = positive("radius", radius)?;
        let tip = positive("tip_width", tip_width)?;
        let hub_r = positive("hub_radius", hub_radius)?;
        check_segments(segments)?;
        if !(0.0..FRAC_PI_2).contains(&flank_half_angle) {
            return Err(invalid("flank_half_angle", format!("must be in [0, π/2) rad, got {flank_half_angle}")));
        }
        if hub_r >= r {
            return Err(invalid("hub_radius", format!("must be < radius {r}, got {hub_r}")));
        }
        if tip > 2.0 * r {
            return Err(invalid("tip_width", format!("must be ≤ the diameter {}, got {tip}", 2.0 * r)));
        }
        let hub_w = tip + 2.0 * (r - hub_r) * flank_half_angle.tan();
        if !(hub_w <= 2.0 * r) {
            return Err(invalid("flank_half_angle", format!("gives hub width {hub_w} > the diameter {}", 2.0 * r)));
        }
        let (t, h) = (tip / 2.0, hub_w / 2.0);
        let profile = [(0.0, -h), (hub_r, -h), (r, -t), (r, t), (hub_r, h), (0.0, h)];
        let disc = Self::revolve(&profile, segments)?;
        // Revolved about z; a −90° turn about x takes z to y.
        Ok(disc.transformed(&UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -FRAC_PI_2), &Vector3::zeros()))
    }

    /// Cone (conical pick tip): apex at the origin, axis +z, `half_angle` in (0, π/2) rad,
    /// base disc of radius `height`·tan(half_angle) at z = `height`.
    pub fn cone(half_angle: f64, height: f64, segments: u32) -> Result<TriMesh, MeshError> {
        if !(half_angle > 0.0 && half_angle < FRAC_PI_2) {
            return Err(invalid("half_angle", format!("must be in (0, π/2) rad, got {half_angle}")));
        }
        let h = positive("height", height)?;
        check_segments(segments)?;
        let r = positive("half_angle", h * half_angle.tan())?;
        Self::revolve(&[(0.0, 0.0), (r, h), (0.0, h)], segments)
    }

    /// Surface of revolution about local z of the polyline `profile` of (r ≥ 0, z) points,
    /// sampled at `segments` angles 2πk/segments (k = 0 on +x).
    ///
    /// Points with r = 0 become a single pole vertex. The surface is closed when the
    /// profile starts and ends on the axis, or when it is a loop (last point == first);
    /// closed profiles are reoriented so normals point outwards whichever way they run.
    /// An open profile keeps its direction: normals point to the right of travel in the
    /// (r, z) plane (r to the right, z up).
    pub fn revolve(profile: &[(f64, f64)], segments: u32) -> Result<TriMesh, MeshError> {
        check_segments(segments)?;
        if profile.len() < 2 {
            return Err(invalid("profile", "needs at least 2 points"));
        }
        for (i, &(r, z)) in profile.iter().enumerate() {
            if !(r.is_finite() && z.is_finite() && r >= 0.0) {
                return Err(invalid("profile", format!("point {i} ({r}, {z}) must be finite with r ≥ 0")));
            }
        }
        let looped = profile.len() >= 4 && profile.first() == profile.last();
        let mut pts = profile[..profile.len() - usize::from(looped)].to_vec();
        let m = pts.len();
        let spans = if looped { m } else { m - 1 };
        if let Some(i) = (0..spans).find(|&i| pts[i] == pts[(i + 1) % m]) {
            return Err(invalid("profile", format!("points {i} and {} coincide", (i + 1) % m)));
        }
        let twice_area: f64 = (0..m).map(|i| pts[i].0 * pts[(i + 1) % m].1 - pts[(i + 1) % m].0 * pts[i].1).sum();
        if (looped || (pts[0].0 == 0.0 && pts[m - 1].0 == 0.0)) && twice_area < 0.0 {
            pts.reverse();
        }
        let n = segments as usize;
        let rings = pts.iter().filter(|p| p.0 > 0.0).count();
        if (m + rings * n) as u64 > u64::from(u32::MAX) || 2 * spans as u64 * n as u64 > u32::MAX as u64 {
            return Err(invalid("segments", format!("{segments} × {m} profile points is too many triangles")));
        }
        let mut vertices = Vec::with_capacity(m + rings * n);
        let mut start = Vec::with_capacity(m);
        for &(r, z) in &pts {
            start.push(vertices.len());
            if r == 0.0 {
                vertices.push(Vector3::new(0.0, 0.0, z));
            } else {
                vertices.extend((0..n).map(|k| {
                    let (s, c) = (TAU * k as f64 / n as f64).sin_cos();
                    Vector3::new(r * c, r * s, z)
                }));
            }
        }
        let idx = |i: usize, k: usize| (if pts[i].0 == 0.0 { start[i] } else { start[i] + k % n }) as u32;
        let mut triangles = Vec::with_capacity(2 * spans * n);
        for i in 0..spans {
            let j = (i + 1) % m;
            for k in 0..n {
                // Quad (i,k) (i,k+1) (j,k+1) (j,k): first side along θ, then along the profile.
                let (a, b, c, d) = (idx(i, k), idx(i, k + 1), idx(j, k + 1), idx(j, k));
                if pts[i].0 > 0.0 {
                    triangles.push([a, b, c]);
                }
                if pts[j].0 > 0.0 {
                    triangles.push([a, c, d]);
                }
            }
        }
        let mesh = TriMesh { vertices, triangles };
        mesh.validate()?;
        Ok(mesh)
    }

    /// The mesh moved rigidly: each vertex v becomes rotation·v + translation.
    pub fn transformed(&self, rotation: &UnitQuaternion<f64>, translation: &Vector3<f64>) -> TriMesh {
        TriMesh {
            vertices: self.vertices.iter().map(|v| rotation * v + translation).collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// Both meshes in one (e.g. disc plus hub); `other`'s indices are offset.
    pub fn merged(&self, other: &TriMesh) -> TriMesh {
        let off = u32::try_from(self.vertices.len()).unwrap_or(u32::MAX);
        let mut out = self.clone();
        out.vertices.extend_from_slice(&other.vertices);
        out.triangles.extend(other.triangles.iter().map(|t| t.map(|i| i.saturating_add(off))));
        out
    }

    /// Corners of triangle t, or None when t or one of its indices is out of range.
    fn corners(&self, t: usize) -> Option<[Vector3<f64>; 3]> {
        let tri = self.triangles.get(t)?;
        Some([
            *self.vertices.get(tri[0] as usize)?,
            *self.vertices.get(tri[1] as usize)?,
            *self.vertices.get(tri[2] as usize)?,
        ])
    }

    /// Enclosed volume by the divergence theorem, Σ a·(b×c)/6, positive for outward
    /// winding; taken about the first vertex so far-from-origin tools keep precision.
    pub fn volume(&self) -> f64 {
        let o = self.vertices.first().copied().unwrap_or_else(Vector3::zeros);
        (0..self.triangles.len())
            .filter_map(|t| self.corners(t))
            .map(|[a, b, c]| (a - o).dot(&(b - o).cross(&(c - o))) / 6.0)
            .sum()
    }

    /// Surface area (unit²).
    pub fn area(&self) -> f64 {
        (0..self.triangles.len())
            .filter_map(|t| self.corners(t))
            .map(|[a, b, c]| (b - a).cross(&(c - a)).norm() / 2.0)
            .sum()
    }

    /// Axis-aligned bounding box (lo, hi) of the vertices; (0, 0) for an empty mesh.
    pub fn aabb(&self) -> (Vector3<f64>, Vector3<f64>) {
        bounds(&self.vertices).unwrap_or_else(|| (Vector3::zeros(), Vector3::zeros()))
    }

    /// Unit outward normal of triangle t; zero for a zero-area or out-of-range triangle.
    pub fn normal(&self, t: usize) -> Vector3<f64> {
        self.corners(t)
            .and_then(|[a, b, c]| (b - a).cross(&(c - a)).try_normalize(0.0))
            .unwrap_or_else(Vector3::zeros)
    }

    /// Checks at least one triangle, finite vertices, indices in range and no zero-area
    /// triangle; the error names the field ("mesh.vertices" or "mesh.triangles").
    pub fn validate(&self) -> Result<(), MeshError> {
        if self.triangles.is_empty() {
            return Err(invalid("mesh.triangles", "no triangles"));
        }
        if let Some(i) = self.vertices.iter().position(|v| !v.iter().all(|x| x.is_finite())) {
            return Err(invalid("mesh.vertices", format!("vertex {i} is not finite")));
        }
        for (t, tri) in self.triangles.iter().enumerate() {
            if let Some(i) = tri.iter().find(|&&i| i as usize >= self.vertices.len()) {
                let n = self.vertices.len();
                return Err(invalid("mesh.triangles", format!("triangle {t} uses vertex {i} of {n}")));
            }
            let [a, b, c] = tri.map(|i| self.vertices[i as usize]);
            if is_degenerate(&a, &b, &c) {
                return Err(invalid("mesh.triangles", format!("triangle {t} has zero area")));
            }
        }
        Ok(())
    }

    /// True when every edge is shared by exactly two triangles (watertight), checked by
    /// sorting edges rather than hashing them.
    pub fn is_closed(&self) -> bool {
        let mut edges: Vec<(u32, u32)> = self
            .triangles
            .iter()
            .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
            .map(|(a, b)| (a.min(b), a.max(b)))
            .collect();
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
        let mut e: Vec<_> = m.triangles.iter().flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])]).collect();
        e.sort_unstable();
        assert!(e.windows(2).all(|w| w[0] != w[1]), "a directed edge repeats");
        assert!(e.iter().all(|&(a, b)| e.binary_search(&(b, a)).is_ok()), "an edge is unmatched");
        assert!(m.volume() > 0.0);
    }

    fn field(r: Result<impl std::fmt::Debug, MeshError>) -> &'static str {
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
        for (t, tri) in m.triangles.iter().enumerate() {
            let centroid = tri.iter().map(|&i| m.vertices[i as usize]).sum::<Vector3<f64>>() / 3.0;
            let n = m.normal(t);
            assert!(n.dot(&centroid) > 0.0 && (n.amax() - 1.0).abs() < 1e-15, "triangle {t}: {n:?}");
        }
        assert_eq!(m.aabb(), (Vector3::new(-1.0, -2.0, -0.5), Vector3::new(1.0, 2.0, 0.5)));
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
            assert!(rel(m.volume(), k(n) * (r * r * tip + flanks)) < 1e-12, "beta {beta}");
            let (lo, hi) = m.aabb();
            let want = Vector3::new(r, hub_w / 2.0, r);
            assert!((hi - want).amax() < 1e-12 && (lo + want).amax() < 1e-12, "{lo:?} {hi:?}");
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
        let c = tube.triangles[0].map(|i| tube.vertices[i as usize]).iter().sum::<Vector3<f64>>();
        assert!(tube.normal(0).dot(&Vector3::new(c.x, c.y, 0.0)) > 0.0, "travel up: normals face +r");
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
    }

    #[test]
    fn binary_stl_round_trip() {
        let c = box_mesh(); // f32-exact coordinates
        let bytes = c.to_stl_binary();
        assert_eq!(bytes.len(), 84 + 50 * 12);
        let m = TriMesh::from_stl(&bytes, 1.0).unwrap();
        assert_eq!((m.vertices.len(), m.triangles.len()), (8, 12));
        assert_solid(&m);
        for (tm, tc) in m.triangles.iter().zip(&c.triangles) {
            assert_eq!(tm.map(|i| m.vertices[i as usize]), tc.map(|i| c.vertices[i as usize]));
        }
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
    /// repeated 1e-9 mm off (welded: tolerance is 1e-9 × 17.3 mm).
    const TETRA: &str = "solid tetra by hand
 facet normal 0 0 -1
  outer loop
   vertex 0 0 0
   vertex 0 10 0
   vertex 10 0 0
  endloop
 endfacet
 facet normal 0 -1 0
  outer loop
   vertex 0 0 0
   vertex 10.000000001 0 0
   vertex 0 0 10
  endloop
 endfacet
 FACET NORMAL -1 0 0
  OUTER LOOP
   VERTEX 0 0 0
   VERTEX 0 0 10
   VERTEX 0 10 0
  ENDLOOP
 ENDFACET
 facet normal 0 0 0
  outer loop
   vertex 0 0 0
   vertex 5 0 0
   vertex 10 0 0
  endloop
 endfacet
 facet normal 0.577 0.577 0.577
  outer loop
   vertex 10 0 0
   vertex 0 10 0
   vertex 0 0 10
  endloop
 endfacet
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
        let mut zero_area = good[..134].to_vec();
        zero_area[80..84].copy_from_slice(&1u32.to_le_bytes());
        zero_area[84..].fill(0);
        cases.extend([huge, nan, zero_area]);
        for s in [
            TETRA[..TETRA.len() / 2].to_string(),
            TETRA.replace("vertex 0 10 0", "vertex 0 nan 0"),
            TETRA.replace("vertex 0 10 0", "vertex 0 1e400 0"),
            TETRA.replace("vertex 0 10 0", "vertex 0 10"),
            TETRA.replacen("outer loop", "outer", 1),
            TETRA.replace("endsolid tetra by hand", ""),
            "solid empty\nendsolid empty\n".to_string(),
        ] {
            cases.push(s.into_bytes());
        }
        for (i, bytes) in cases.iter().enumerate() {
            assert!(matches!(TriMesh::from_stl(bytes, 1.0), Err(MeshError::Stl(_))), "case {i}");
        }
        assert_eq!(field(TriMesh::from_stl(&good, 0.0)), "scale");
        assert_eq!(field(TriMesh::from_stl(&good, f64::NAN)), "scale");
        // Random bytes, some with a "solid" start or a count that fits: must not panic.
        let mut x = 7u64;
        for len in 0..400usize {
            let mut b: Vec<u8> = (0..len)
                .map(|_| {
                    x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    (x >> 56) as u8
                })
                .collect();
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
        let good = box_mesh();
        let with = |f: &dyn Fn(&mut TriMesh)| {
            let mut m = good.clone();
            f(&mut m);
            field(m.validate())
        };
        assert_eq!(with(&|m| m.triangles.clear()), "mesh.triangles");
        assert_eq!(with(&|m| m.vertices[3].y = f64::NAN), "mesh.vertices");
        assert_eq!(with(&|m| m.triangles[5][1] = 8), "mesh.triangles");
        assert_eq!(with(&|m| m.triangles[2] = [0, 0, 1]), "mesh.triangles");
        assert_eq!(with(&|m| m.vertices[1] = m.vertices[0]), "mesh.triangles");
        let v = |x: f64| Vector3::new(1.0, x, 1.0);
        assert_eq!(field(TriMesh::cuboid(v(-1.0))), "half");
        assert_eq!(field(TriMesh::cuboid(v(f64::NAN))), "half");
        assert_eq!(field(TriMesh::cylinder(0.0, 1.0, 8)), "radius");
        assert_eq!(field(TriMesh::cylinder(1.0, f64::INFINITY, 8)), "length");
        assert_eq!(field(TriMesh::cylinder(1.0, 1.0, 2)), "segments");
        assert_eq!(field(TriMesh::cylinder(1.0, 1.0, MAX_SEGMENTS + 1)), "segments");
        assert_eq!(field(TriMesh::disc_cutter(1.0, 0.1, 0.3, 1.0, 8)), "hub_radius");
        assert_eq!(field(TriMesh::disc_cutter(1.0, 2.5, 0.0, 0.5, 8)), "tip_width");
        assert_eq!(field(TriMesh::disc_cutter(1.0, 0.1, FRAC_PI_2, 0.5, 8)), "flank_half_angle");
        assert_eq!(field(TriMesh::disc_cutter(1.0, 0.1, 1.5, 0.1, 8)), "flank_half_angle");
        assert_eq!(field(TriMesh::disc_cutter(1.0, 0.1, -0.1, 0.5, 8)), "flank_half_angle");
        assert_eq!(field(TriMesh::cone(0.0, 1.0, 8)), "half_angle");
        assert_eq!(field(TriMesh::cone(FRAC_PI_2, 1.0, 8)), "half_angle");
        assert_eq!(field(TriMesh::cone(0.3, -1.0, 8)), "height");
        assert_eq!(field(TriMesh::revolve(&[(1.0, 0.0)], 8)), "profile");
        assert_eq!(field(TriMesh::revolve(&[(-1.0, 0.0), (1.0, 1.0)], 8)), "profile");
        assert_eq!(field(TriMesh::revolve(&[(0.0, 0.0), (1.0, 0.0), (1.0, 0.0)], 8)), "profile");
        assert!(!TriMesh { vertices: vec![], triangles: vec![] }.is_closed());
        assert!(!TriMesh::revolve(&[(0.0, 0.0), (1.0, 0.0)], 8).unwrap().is_closed());
    }

    #[test]
    fn serde_round_trip() {
        let m = box_mesh();
        let json = serde_json::to_string(&m).unwrap();
        assert_eq!(serde_json::from_str::<TriMesh>(&json).unwrap(), m);
    }
}
