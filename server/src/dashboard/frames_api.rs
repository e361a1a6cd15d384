//! The 3D view's data: `GET /v1/jobs/{id}/frames` (every snapshot's index,
//! time and ParaView files) and `GET /v1/jobs/{id}/frames/{k}?fields=…` (one
//! snapshot's particles as flat arrays, and the tool surfaces in the world
//! frame), read from the job's MCAP on a blocking thread after the access check.
use crate::api::{bounded, live, ApiResult, AppError, AppState};
use crate::auth::Caller;
use crate::frames::{frame_index, read_frames, Frame};
use axum::extract::{Extension, Path, Query, State};
use axum::Json;
use serde::{Deserialize, Serialize};

/// The most particles one snapshot may send to the browser.
pub const MAX_VIEW_PARTICLES: usize = 200_000;

/// Per-particle arrays a client may ask for (`fields=`), all by default.
const FIELDS: [&str; 5] = ["position", "radius", "damage", "speed", "displacement"];

#[derive(Serialize)]
pub struct FrameList {
    pub frames: Vec<FrameEntry>,
}

#[derive(Serialize)]
pub struct FrameEntry {
    pub index: u64,
    pub time_s: f64,
    /// The snapshot's files of the ParaView series (`/v1/jobs/{id}/snapshots/NAME`).
    pub files: Vec<String>,
}

/// One snapshot; per-particle arrays are flat (`position_m` is x0 y0 z0 x1 …).
#[derive(Serialize, Default)]
pub struct FrameData {
    pub index: u64,
    pub step: u64,
    pub time_s: f64,
    pub particles: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position_m: Option<Vec<f32>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub radius_m: Option<Vec<f32>>,
    /// Fraction of a particle's initial bonds that are broken, 0…1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub damage: Option<Vec<f32>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed_m_s: Option<Vec<f32>>,
    /// |x_k − x_0| from the first snapshot; absent when particles were removed
    /// in between (the arrays no longer line up).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub displacement_m: Option<Vec<f32>>,
    pub tools: Vec<ToolSurface>,
}

#[derive(Serialize)]
pub struct ToolSurface {
    pub name: String,
    /// Flat x y z of the vertices, world frame, m.
    pub vertices_m: Vec<f64>,
    /// Flat vertex indices, three per triangle.
    pub triangles: Vec<u32>,
}

#[derive(Deserialize)]
pub struct FrameQuery {
    fields: Option<String>,
}

pub async fn list(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
) -> ApiResult<Json<FrameList>> {
    let job = live(&st, &id, &caller).await?;
    let files = st.jobs.job_dir(job.id);
    let frames = bounded(&st, "reading the snapshot index", move || {
        let Some(path) = files.mcap_for_reading() else {
            return Ok(Vec::new());
        };
        let index = frame_index(&path).map_err(|e| AppError::Internal(e.to_string()))?;
        Ok(index
            .into_iter()
            .map(|f| FrameEntry {
                index: f.index,
                time_s: f.time_s,
                files: f.file_names(),
            })
            .collect())
    })
    .await?;
    Ok(Json(FrameList { frames }))
}

pub async fn frame(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path((id, k)): Path<(String, String)>,
    Query(q): Query<FrameQuery>,
) -> ApiResult<Json<FrameData>> {
    let job = live(&st, &id, &caller).await?;
    let k: u64 = k
        .parse()
        .map_err(|_| AppError::NotFound(format!("no snapshot {k:?}: give its index, 0, 1, …")))?;
    let fields = parse_fields(q.fields.as_deref())?;
    let files = st.jobs.job_dir(job.id);
    let id = job.id;
    let wants_first = fields.contains(&"displacement") && k > 0;
    let frames = bounded(&st, "reading a snapshot", move || {
        let path = files
            .mcap_for_reading()
            .ok_or_else(|| AppError::NotFound(format!("job {id} has no snapshot yet")))?;
        read_frames(&path, |i| i == k || (wants_first && i == 0))
            .map_err(|e| AppError::Internal(e.to_string()))
    })
    .await?;
    let (first, this) = match frames.as_slice() {
        [f] if f.index == k => (f, f),
        [f0, f] if f.index == k => (f0, f),
        _ => return Err(AppError::NotFound(format!("job {id} has no snapshot {k}"))),
    };
    let n = this.particles.pos.len();
    if n > MAX_VIEW_PARTICLES {
        return Err(AppError::BadRequest(
            format!(
                "snapshot {k} holds {n} particles, more than the 3D view's limit of {MAX_VIEW_PARTICLES}; download the MCAP or the ParaView series instead"
            ),
            Some("k".into()),
        ));
    }
    Ok(Json(frame_data(first, this, &fields)))
}

/// The requested fields by name; unknown names are refused, naming them.
fn parse_fields(text: Option<&str>) -> ApiResult<Vec<&'static str>> {
    let Some(text) = text.filter(|t| !t.is_empty()) else {
        return Ok(FIELDS.to_vec());
    };
    text.split(',')
        .map(|name| {
            FIELDS
                .iter()
                .copied()
                .find(|f| *f == name.trim())
                .ok_or_else(|| {
                    AppError::BadRequest(
                        format!("fields: unknown field {name:?}; use {}", FIELDS.join(", ")),
                        Some("fields".into()),
                    )
                })
        })
        .collect()
}

fn frame_data(first: &Frame, this: &Frame, fields: &[&str]) -> FrameData {
    let p = &this.particles;
    let want = |f: &str| fields.contains(&f);
    let norm = |v: &[f32; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let displacement = (first.particles.pos.len() == p.pos.len()).then(|| {
        p.pos
            .iter()
            .zip(&first.particles.pos)
            .map(|(a, b)| norm(&[a[0] - b[0], a[1] - b[1], a[2] - b[2]]))
            .collect()
    });
    FrameData {
        index: this.index,
        step: this.step,
        time_s: this.time_s,
        particles: p.pos.len(),
        position_m: want("position").then(|| p.pos.iter().flatten().copied().collect()),
        radius_m: want("radius").then(|| p.radius.clone()),
        damage: want("damage").then(|| p.damage.clone()),
        speed_m_s: want("speed").then(|| p.vel.iter().map(norm).collect()),
        displacement_m: displacement.filter(|_| want("displacement")),
        tools: this
            .tools
            .iter()
            .map(|t| ToolSurface {
                name: t.name.clone(),
                vertices_m: t.vertices_m.iter().flatten().copied().collect(),
                triangles: t.triangles.iter().flatten().copied().collect(),
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_checked_by_name() {
        assert_eq!(parse_fields(None).unwrap().len(), FIELDS.len());
        assert_eq!(
            parse_fields(Some("damage, position")).unwrap(),
            ["damage", "position"]
        );
        match parse_fields(Some("damage,colour")) {
            Err(AppError::BadRequest(m, Some(f))) => {
                assert_eq!(f, "fields");
                assert!(m.contains("\"colour\""), "{m}");
            }
            other => panic!("{:?}", other.map(|_| ())),
        }
    }

    /// The 3D view's data of a 2D run: every disc, in the plane y = 0, with
    /// the radius the 2D build gives it, and its displacement in the plane.
    #[test]
    fn the_view_of_a_2d_snapshot_has_the_discs_in_the_plane_with_their_radii() {
        use crate::execute::{execute, ExecConfig, Hooks, Outcome};
        struct Quiet;
        impl Hooks for Quiet {}
        let mut s: rockcut_proto::Scenario =
            serde_json::from_str(include_str!("../../../scenarios/linear-cutting-2d.json"))
                .unwrap();
        if let rockcut_proto::Scene::LinearCutting(c) = &mut s.scene {
            c.cutting_length_m = 0.002;
        }
        s.run.snapshot_interval_s = 0.0;
        let dir = std::env::temp_dir().join(format!("rockcut-view-2d-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let files = crate::snapshots::RunFiles::new(&dir);
        let cfg = ExecConfig {
            threads: 1,
            checkpoint_every_s: None,
            checkpoint_every_intervals: None,
            limits: None,
            calibrations: None,
        };
        let Outcome::Succeeded(summary) = execute(&s, &files, &cfg, false, &mut Quiet) else {
            panic!("the 2D run did not succeed");
        };
        let frames = read_frames(&files.mcap(), |_| true).unwrap();
        assert!(frames.len() >= 2, "first and last snapshot");
        let last = frames.last().unwrap();
        let d = frame_data(&frames[0], last, &FIELDS);
        assert_eq!(d.particles, summary.particles);
        let pos = d.position_m.unwrap();
        assert!(
            pos.chunks(3).all(|p| p[1] == 0.0),
            "discs in the plane y = 0"
        );
        let built = rockcut_engine::plane::build(&s, &rockcut_engine::never).unwrap();
        let radii: Vec<f32> = built.sim.discs.radius.iter().map(|&r| r as f32).collect();
        assert_eq!(d.radius_m.unwrap(), radii, "each disc its radius");
        let moved = d.displacement_m.unwrap();
        assert!(moved.iter().any(|&m| m > 0.0), "the cut moved discs");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn displacement_is_measured_from_the_first_snapshot() {
        let mut f0 = Frame::default();
        f0.particles.pos = vec![[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]];
        let mut f1 = f0.clone();
        f1.index = 1;
        f1.particles.pos = vec![[3.0, 4.0, 0.0], [1.0, 1.0, 1.0]];
        f1.particles.vel = vec![[0.0, 0.0, 2.0], [0.0, 0.0, 0.0]];
        let d = frame_data(&f0, &f1, &FIELDS);
        assert_eq!(d.displacement_m.unwrap(), [5.0, 0.0]);
        assert_eq!(d.speed_m_s.unwrap(), [2.0, 0.0]);
        assert_eq!(d.position_m.unwrap().len(), 6);
        f1.particles.pos.pop();
        let d = frame_data(&f0, &f1, &FIELDS);
        assert!(d.displacement_m.is_none(), "arrays no longer line up");
    }
}
