//! Gmsh `.msh` 4.1 ASCII import: nodes, linear tetrahedra (element type 4) and
//! boundary triangles (type 2) whose surface entity's first physical group
//! becomes the face tag. Other element types (points, lines, …) are skipped.
//! Faces are oriented outward from the tetrahedra, whatever Gmsh's orientation;
//! exterior faces with no tagged triangle get [`UNTAGGED`]. Errors name the line.
use super::mesh::{BoundaryFace, TetMesh};
use crate::particles::Vec3;
use std::collections::HashMap;

/// Tag of an exterior face that no physical surface covers.
pub const UNTAGGED: u32 = u32::MAX;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GmshError {
    #[error("line {line}: {reason}")]
    Syntax { line: usize, reason: String },
    #[error("{0}")]
    Content(String),
}

struct Lines<'a> {
    it: std::iter::Enumerate<std::str::Lines<'a>>,
    line: usize,
}

impl<'a> Lines<'a> {
    fn next(&mut self) -> Option<&'a str> {
        for (i, l) in self.it.by_ref() {
            let t = l.trim();
            if !t.is_empty() {
                self.line = i + 1;
                return Some(t);
            }
        }
        None
    }
    fn err<T>(&self, reason: impl Into<String>) -> Result<T, GmshError> {
        Err(GmshError::Syntax {
            line: self.line,
            reason: reason.into(),
        })
    }
    fn need(&mut self, what: &str) -> Result<&'a str, GmshError> {
        match self.next() {
            Some(l) => Ok(l),
            None => Err(GmshError::Content(format!("file ends inside {what}"))),
        }
    }
    fn numbers<T: std::str::FromStr>(&mut self, what: &str) -> Result<Vec<T>, GmshError> {
        let l = self.need(what)?;
        l.split_whitespace()
            .map(|w| w.parse::<T>())
            .collect::<Result<Vec<T>, _>>()
            .or_else(|_| self.err(format!("expected numbers in {what}, got {l:?}")))
    }
}

fn count<T: Copy + TryInto<usize>>(
    l: &Lines,
    v: &[T],
    k: usize,
    what: &str,
) -> Result<usize, GmshError> {
    match v.get(k).and_then(|x| (*x).try_into().ok()) {
        Some(n) => Ok(n),
        None => l.err(format!("missing field {k} of {what}")),
    }
}

/// Parse a Gmsh 4.1 ASCII mesh. Lengths are taken as metres times `scale`.
pub fn read_msh(text: &str, scale: f64) -> Result<TetMesh, GmshError> {
    let mut l = Lines {
        it: text.lines().enumerate(),
        line: 0,
    };
    let mut version_ok = false;
    let mut surface_phys: HashMap<i64, u32> = HashMap::new();
    let mut node_index: HashMap<u64, u32> = HashMap::new();
    let mut nodes: Vec<Vec3> = Vec::new();
    let mut tets: Vec<[u32; 4]> = Vec::new();
    let mut tris: Vec<([u64; 3], u32)> = Vec::new();
    while let Some(section) = l.next() {
        match section {
            "$MeshFormat" => {
                let v = l.need("$MeshFormat")?;
                let w: Vec<&str> = v.split_whitespace().collect();
                if w.first() != Some(&"4.1") {
                    return l.err(format!(
                        "unsupported format version {:?} (need 4.1)",
                        w.first().unwrap_or(&"")
                    ));
                }
                if w.get(1) != Some(&"0") {
                    return l.err("binary .msh files are not supported (need ASCII)");
                }
                version_ok = true;
            }
            "$Entities" => {
                let n: Vec<usize> = l.numbers("$Entities header")?;
                if n.len() < 4 {
                    return l.err("$Entities header needs 4 counts");
                }
                // Points: tag x y z nphys phys…
                for _ in 0..n[0] {
                    l.need("$Entities")?;
                }
                for _ in 0..n[1] {
                    l.need("$Entities")?;
                }
                for _ in 0..n[2] {
                    let v: Vec<f64> = l.numbers("a surface entity")?;
                    let np = count(
                        &l,
                        &v.iter().map(|x| *x as i64).collect::<Vec<_>>(),
                        7,
                        "a surface entity",
                    )?;
                    if np > 0 {
                        let phys = *v
                            .get(8)
                            .ok_or(())
                            .or_else(|_| l.err("missing physical tag"))?;
                        surface_phys.insert(v[0] as i64, phys.abs() as u32);
                    }
                }
                for _ in 0..n[3] {
                    l.need("$Entities")?;
                }
            }
            "$Nodes" => {
                let h: Vec<u64> = l.numbers("$Nodes header")?;
                let blocks = count(&l, &h, 0, "$Nodes header")?;
                let total = count(&l, &h, 1, "$Nodes header")?;
                nodes.reserve(total);
                for _ in 0..blocks {
                    let b: Vec<i64> = l.numbers("a node block header")?;
                    let parametric = count(&l, &b, 2, "a node block header")?;
                    let nb = count(&l, &b, 3, "a node block header")?;
                    if parametric != 0 {
                        return l.err("parametric nodes are not supported");
                    }
                    let mut tags = Vec::with_capacity(nb);
                    for _ in 0..nb {
                        let t: Vec<u64> = l.numbers("node tags")?;
                        tags.push(count(&l, &t, 0, "a node tag")? as u64);
                    }
                    for tag in tags {
                        let x: Vec<f64> = l.numbers("node coordinates")?;
                        if x.len() < 3 || x.iter().any(|v| !v.is_finite()) {
                            return l.err("a node needs three finite coordinates");
                        }
                        if node_index.insert(tag, nodes.len() as u32).is_some() {
                            return l.err(format!("node {tag} defined twice"));
                        }
                        nodes.push(Vec3::new(x[0], x[1], x[2]) * scale);
                    }
                }
            }
            "$Elements" => {
                let h: Vec<u64> = l.numbers("$Elements header")?;
                let blocks = count(&l, &h, 0, "$Elements header")?;
                for _ in 0..blocks {
                    let b: Vec<i64> = l.numbers("an element block header")?;
                    let (dim, entity) = (
                        b.first().copied().unwrap_or(-1),
                        b.get(1).copied().unwrap_or(0),
                    );
                    let ty = count(&l, &b, 2, "an element block header")?;
                    let ne = count(&l, &b, 3, "an element block header")?;
                    for _ in 0..ne {
                        let e: Vec<u64> = l.numbers("an element")?;
                        match ty {
                            4 => {
                                if e.len() < 5 {
                                    return l.err("a tetrahedron needs 4 nodes");
                                }
                                let mut t = [0u32; 4];
                                for k in 0..4 {
                                    t[k] = match node_index.get(&e[k + 1]) {
                                        Some(&i) => i,
                                        None => return l.err(format!("element {} refers to unknown node {}", e[0], e[k + 1])),
                                    };
                                }
                                tets.push(t);
                            }
                            2 if dim == 2 => {
                                if e.len() < 4 {
                                    return l.err("a triangle needs 3 nodes");
                                }
                                let tag = surface_phys.get(&entity).copied().unwrap_or(UNTAGGED);
                                tris.push(([e[1], e[2], e[3]], tag));
                            }
                            11 => return l.err("quadratic tetrahedra (type 11) are not supported; export linear elements"),
                            _ => {}
                        }
                    }
                }
            }
            s if s.starts_with("$End") => {}
            s if s.starts_with('$') => {
                // Skip an unknown section.
                let end = format!("$End{}", &s[1..]);
                loop {
                    if l.need(s)? == end {
                        break;
                    }
                }
            }
            other => return l.err(format!("unexpected line {other:?}")),
        }
    }
    if !version_ok {
        return Err(GmshError::Content(
            "no $MeshFormat section: not a Gmsh file".into(),
        ));
    }
    if tets.is_empty() {
        return Err(GmshError::Content(
            "no linear tetrahedra (element type 4) in the file".into(),
        ));
    }
    let mut mesh = TetMesh {
        nodes,
        tets,
        faces: Vec::new(),
    };
    mesh.orient();
    let mut tag_of: HashMap<[u32; 3], u32> = HashMap::new();
    for (t, tag) in &tris {
        let mut k = [0u32; 3];
        for i in 0..3 {
            k[i] = *node_index.get(&t[i]).ok_or_else(|| {
                GmshError::Content(format!("a triangle refers to unknown node {}", t[i]))
            })?;
        }
        k.sort_unstable();
        tag_of.insert(k, *tag);
    }
    mesh.faces = mesh
        .exterior_faces()
        .into_iter()
        .map(|f| {
            let mut k = f;
            k.sort_unstable();
            BoundaryFace {
                nodes: f,
                tag: tag_of.get(&k).copied().unwrap_or(UNTAGGED),
            }
        })
        .collect();
    mesh.compact();
    Ok(mesh)
}
