//! Validation of a tool: its shape, motion and contact law.

use super::*;

impl ToolSpec {
    pub(super) fn validate(&self, p: &str) -> Check {
        if self.name.is_empty() || self.name.len() > 64 {
            return Err(FieldError::new(
                format!("{p}.name"),
                "must be 1 to 64 characters",
            ));
        }
        let s = format!("{p}.shape");
        match &self.shape {
            ToolShape::Box { half_extents_m } => {
                for (k, h) in half_extents_m.iter().enumerate() {
                    positive(&format!("{s}.half_extents_m[{k}]"), *h)?;
                }
            }
            ToolShape::Cylinder {
                radius_m,
                length_m,
                segments,
            } => {
                positive(&format!("{s}.radius_m"), *radius_m)?;
                positive(&format!("{s}.length_m"), *length_m)?;
                segments_ok(&format!("{s}.segments"), *segments)?;
            }
            ToolShape::DiscCutter {
                radius_m,
                tip_width_m,
                flank_half_angle_rad,
                hub_radius_m,
                segments,
            } => {
                positive(&format!("{s}.radius_m"), *radius_m)?;
                positive(&format!("{s}.tip_width_m"), *tip_width_m)?;
                in_range(
                    &format!("{s}.flank_half_angle_rad"),
                    *flank_half_angle_rad,
                    0.0,
                    1.4,
                )?;
                positive(&format!("{s}.hub_radius_m"), *hub_radius_m)?;
                if hub_radius_m >= radius_m {
                    return Err(FieldError::new(
                        format!("{s}.hub_radius_m"),
                        "must be below radius_m",
                    ));
                }
                segments_ok(&format!("{s}.segments"), *segments)?;
            }
            ToolShape::Cone {
                half_angle_rad,
                height_m,
                segments,
            } => {
                in_range(&format!("{s}.half_angle_rad"), *half_angle_rad, 0.01, 1.55)?;
                positive(&format!("{s}.height_m"), *height_m)?;
                segments_ok(&format!("{s}.segments"), *segments)?;
            }
            ToolShape::Plane {
                normal,
                half_extent_m,
            } => {
                unit_axis(&format!("{s}.normal"), normal)?;
                positive(&format!("{s}.half_extent_m"), *half_extent_m)?;
            }
            ToolShape::Stl { data_base64, scale } => {
                if data_base64.is_empty() {
                    return Err(FieldError::new(format!("{s}.data_base64"), "empty mesh"));
                }
                positive(&format!("{s}.scale"), *scale)?;
            }
        }
        vec3(&format!("{p}.position_m"), &self.position_m)?;
        vec3(&format!("{p}.rotation_rad"), &self.rotation_rad)?;
        vec3(&format!("{p}.velocity_m_s"), &self.velocity_m_s)?;
        vec3(
            &format!("{p}.angular_velocity_rad_s"),
            &self.angular_velocity_rad_s,
        )?;
        tool_contact_ok(&format!("{p}.contact"), &self.contact)
    }
}

pub(super) fn segments_ok(path: &str, n: u32) -> Check {
    if (3..=4096).contains(&n) {
        Ok(())
    } else {
        Err(FieldError::new(
            path,
            format!("must be in [3, 4096], got {n}"),
        ))
    }
}

/// A Hertz tool contact takes its stiffness from the rock's E and ν: one material only.
pub(super) fn one_material_for_hertz(
    c: &str,
    t: &ToolContactSpec,
    materials: &[MaterialSpec],
) -> Check {
    if t.model == ContactModel::HertzMindlin && !materials.is_empty() {
        return Err(FieldError::new(
            format!("{c}.model"),
            "hertz_mindlin tool contact takes the rock's E and ν: not available with rock.materials (use linear)",
        ));
    }
    Ok(())
}

pub(super) fn tool_contact_ok(c: &str, t: &ToolContactSpec) -> Check {
    positive(&format!("{c}.stiffness_modulus_pa"), t.stiffness_modulus_pa)?;
    in_range(&format!("{c}.friction"), t.friction, 0.0, 10.0)?;
    in_range(&format!("{c}.restitution"), t.restitution, 0.0, 1.0)?;
    in_range(
        &format!("{c}.shear_stiffness_ratio"),
        t.shear_stiffness_ratio,
        0.0,
        10.0,
    )
}
