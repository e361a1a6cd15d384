//! The 2D pick and the TBM face section (`dimension: 2` in `pick_cutting` and
//! `tbm`): the scenes' planes, their tools as polygons, built on the generic
//! 2D scene ([`super::build::generic`]).
//!
//! - Pick: the cut in plane strain; the pick is the axial section of the 3D
//!   pick's cone (tip angle θ, length, tilted back by the attack angle about y
//!   exactly as the 3D pick is), a triangle.
//! - TBM: the plane through the tunnel axis (x radial, z along the axis, the
//!   face at z = 0). Every cutter track of radius r crosses it twice, at
//!   x = ±r; there the plane cuts the disc through its axle, so each cutter is
//!   its edge profile (flat tip, V flanks), not a circle. Each pass of a cutter
//!   deepens its groove by the penetration per revolution p, so the section
//!   presses all the profiles into the flat face together to depth p (the
//!   multi-indenter of 2D cutter-spacing studies).
use super::build::{box_rock, generic, plane_scene, record_calibration, PlaneScene};
use super::tools::v_profile;
use crate::calibration::Calibration;
use crate::cancel::Cancel;
use crate::error::EngineError;
use rockcut_proto::*;

/// The pick's cut in the x–z plane: the block [x, z] = [block_m[0],
/// block_m[2]], the triangle's tip at the depth of cut, cutting along x.
pub fn pick(
    s: &PickCuttingScene,
    scenario: &Scenario,
    thickness: f64,
    calibration: Option<&Calibration>,
    cancel: Cancel,
) -> Result<PlaneScene, EngineError> {
    let b = s.block_m;
    let rock = box_rock(&s.rock, [0.0; 3], b, calibration)?;
    let (a, half, d) = (s.attack_angle_rad, 0.5 * s.tip_angle_rad, s.depth_of_cut_m);
    // As in 3D: the front flank leans forward when the attack angle is below half the tip angle.
    let lead = d * (half - a).max(0.0).tan();
    let x0 = -lead - rock.radius_max_m;
    let tool = ToolSpec {
        name: "pick".into(),
        shape: ToolShape::Cone {
            half_angle_rad: half,
            height_m: s.tip_length_m,
            segments: 48,
        },
        position_m: [x0, 0.0, b[2] - d],
        rotation_rad: [0.0, -a, 0.0],
        velocity_m_s: [s.speed_m_s, 0.0, 0.0],
        angular_velocity_rad_s: [0.0; 3],
        contact: s.contact.clone(),
    };
    let fixed = vec![Face::ZMin, Face::XMax];
    let g = plane_scene(rock, vec![tool], fixed, &s.damping, thickness);
    let mut sc = scenario.clone();
    sc.run.duration_s = (s.cutting_length_m + x0.abs()) / s.speed_m_s;
    let mut scene = generic(&g, &sc, thickness, None, cancel)?;
    record_calibration(&mut scene, &s.rock, calibration);
    let out = &mut scene.sim.scene_outputs;
    out.insert("depth_of_cut_m".into(), d);
    out.insert("tip_angle_rad".into(), s.tip_angle_rad);
    if let RockModel::Macro(m) = &s.rock.model {
        let f = evans_wedge_force_per_width(s.tip_angle_rad, d, m.tensile_strength_pa);
        out.insert("evans_wedge_force_n".into(), f * thickness);
    }
    scene.info.kind = "pick_cutting".into();
    Ok(scene)
}

/// Evans' (1962) plane cutting force of a symmetric wedge of angle θ at depth
/// d, per unit width, N/m: 2 σt d sin(θ/2) / (1 − sin(θ/2)).
pub fn evans_wedge_force_per_width(tip_angle: f64, depth: f64, tensile: f64) -> f64 {
    let s = (0.5 * tip_angle).sin();
    2.0 * tensile * depth * s / (1.0 - s)
}

/// The penetration per revolution, m: advance rate over rotation speed.
pub fn penetration_per_revolution(s: &TbmScene) -> f64 {
    s.advance_rate_m_h / 60.0 / s.rotation_rpm
}

/// The speed the section's cutters are pressed in, m/s: `indentation_speed_m_s`,
/// or the speed at which a 3D cutter's edge sinks through the section,
/// p v_t / √(2 R p − p²), at the cutters' mean radius (time-scaled rim speed).
pub fn indentation_speed(s: &TbmScene) -> f64 {
    if let Some(v) = s.indentation_speed_m_s {
        return v;
    }
    let p = penetration_per_revolution(s);
    let omega = s.rotation_rpm * std::f64::consts::TAU / 60.0 * s.time_scaling;
    let positions = &s.cutter_positions_m;
    let r_mean = positions.iter().sum::<f64>() / positions.len().max(1) as f64;
    let rc = s.cutter.radius_m;
    p * omega * r_mean / (2.0 * rc * p - p * p).sqrt()
}

/// The TBM face section: rock x ∈ [−R_rock, R_rock], z ∈ [−L, 0], its outer
/// shell (x = ±R_rock) and far end fixed as in 3D; each cutter k a V profile
/// at x = +r_k (`cutter{k}`) and x = −r_k (`cutter{k}_opposite`), its rim at
/// the face, pressed along −z to the penetration per revolution.
pub fn tbm(
    s: &TbmScene,
    scenario: &Scenario,
    thickness: f64,
    calibration: Option<&Calibration>,
    cancel: Cancel,
) -> Result<PlaneScene, EngineError> {
    let (rr, l) = (s.rock_radius_m, s.rock_length_m);
    let rock = box_rock(&s.rock, [-rr, 0.0, -l], [rr, 0.0, 0.0], calibration)?;
    let (p, v) = (penetration_per_revolution(s), indentation_speed(s));
    let mut tools = Vec::new();
    for (k, &r) in s.cutter_positions_m.iter().enumerate() {
        for (x, name) in [
            (r, format!("cutter{k}")),
            (-r, format!("cutter{k}_opposite")),
        ] {
            tools.push(ToolSpec {
                name,
                // A placeholder: the outline is the V profile, set below.
                shape: ToolShape::Box {
                    half_extents_m: [0.0; 3],
                },
                position_m: [x, 0.0, 0.0],
                rotation_rad: [0.0; 3],
                velocity_m_s: [0.0, 0.0, -v],
                angular_velocity_rad_s: [0.0; 3],
                contact: s.contact.clone(),
            });
        }
    }
    let fixed = vec![Face::XMin, Face::XMax, Face::ZMin];
    let g = plane_scene(rock, tools, fixed, &s.damping, thickness);
    let mut sc = scenario.clone();
    sc.run.duration_s = p / v;
    let mut scene = generic(&g, &sc, thickness, None, cancel)?;
    let c = &s.cutter;
    let profile = v_profile(c.tip_width_m, c.flank_half_angle_rad, s.cutter_protrusion_m);
    for t in &mut scene.sim.tools {
        t.outline = profile.clone();
    }
    record_calibration(&mut scene, &s.rock, calibration);
    let out = &mut scene.sim.scene_outputs;
    out.insert("penetration_per_revolution_m".into(), p);
    out.insert("indentation_speed_m_s".into(), v);
    out.insert("time_scaling".into(), s.time_scaling);
    scene.info.kind = "tbm".into();
    Ok(scene)
}
