//! One snapshot as a VTK XML UnstructuredGrid (`.vtu`): every particle a vertex
//! cell, with `radius`, `velocity` and `damage` as point data (ASCII).
use crate::snapshots::PointSet;
use std::fmt::Write;

pub fn to_vtu(p: &PointSet) -> String {
    let n = p.pos.len();
    let mut s = String::with_capacity(n * 96 + 1024);
    let _ = writeln!(s, "<?xml version=\"1.0\"?>");
    let _ = writeln!(
        s,
        "<!-- rockcut snapshot, simulated time {} s -->",
        p.time_s
    );
    let _ = writeln!(s, "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">");
    let _ = writeln!(s, "<UnstructuredGrid>");
    let _ = writeln!(s, "<Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">");
    let _ = writeln!(s, "<PointData Scalars=\"radius\" Vectors=\"velocity\">");
    array(
        &mut s,
        "Float32",
        "radius",
        1,
        p.radius.iter().map(|v| *v as f64),
    );
    array(
        &mut s,
        "Float32",
        "velocity",
        3,
        p.vel.iter().flat_map(|v| v.iter().map(|x| *x as f64)),
    );
    array(
        &mut s,
        "Float32",
        "damage",
        1,
        p.damage.iter().map(|v| *v as f64),
    );
    let _ = writeln!(s, "</PointData>");
    let _ = writeln!(s, "<Points>");
    array(
        &mut s,
        "Float32",
        "points",
        3,
        p.pos.iter().flat_map(|v| v.iter().map(|x| *x as f64)),
    );
    let _ = writeln!(s, "</Points>");
    let _ = writeln!(s, "<Cells>");
    array(&mut s, "Int64", "connectivity", 1, (0..n).map(|i| i as f64));
    array(&mut s, "Int64", "offsets", 1, (1..=n).map(|i| i as f64));
    array(&mut s, "UInt8", "types", 1, (0..n).map(|_| 1.0));
    let _ = writeln!(s, "</Cells>");
    let _ = writeln!(s, "</Piece>");
    let _ = writeln!(s, "</UnstructuredGrid>");
    let _ = writeln!(s, "</VTKFile>");
    s
}

fn array(s: &mut String, ty: &str, name: &str, comps: usize, values: impl Iterator<Item = f64>) {
    let _ = write!(
        s,
        "<DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"ascii\">"
    );
    for (k, v) in values.enumerate() {
        if k % (comps * 8) == 0 {
            s.push('\n');
        } else {
            s.push(' ');
        }
        let _ = write!(s, "{v}");
    }
    let _ = writeln!(s, "\n</DataArray>");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vertex_cells_and_point_data() {
        let p = PointSet {
            time_s: 1e-3,
            pos: vec![[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]],
            radius: vec![0.5, 0.25],
            vel: vec![[1.0, 0.0, 0.0], [0.0, -1.0, 0.0]],
            damage: vec![0.0, 0.5],
        };
        let v = to_vtu(&p);
        assert!(v.contains("NumberOfPoints=\"2\" NumberOfCells=\"2\""));
        assert!(v.contains("Name=\"types\" NumberOfComponents=\"1\" format=\"ascii\">\n1 1\n"));
        assert!(v.contains("Name=\"offsets\" NumberOfComponents=\"1\" format=\"ascii\">\n1 2\n"));
        assert!(v.contains(
            "Name=\"velocity\" NumberOfComponents=\"3\" format=\"ascii\">\n1 0 0 0 -1 0\n"
        ));
        assert!(v.contains("Name=\"damage\""));
        assert!(v.trim_end().ends_with("</VTKFile>"));
    }
}
