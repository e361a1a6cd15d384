//! Reading a submitted scenario: JSON syntax and shape (with the JSON path of the
//! offending value), then [`Scenario::validate`], then the cheap parts of the
//! build that can still refuse an input (the tool meshes of a generic scene:
//! an STL that decodes to no triangle is refused here, not on the worker).
//! Building the rest of the scene (which can take a while) happens later, on
//! the worker.
use rockcut_proto::{FieldError, Scenario, Scene};

/// Parse and validate. The error names the JSON path (`.` for the whole document).
pub fn parse_scenario(bytes: &[u8]) -> Result<Scenario, FieldError> {
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    let scenario: Scenario = serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let msg = inner.to_string();
        FieldError::new(field_of(&path, &msg), msg)
    })?;
    scenario.validate()?;
    check_tools(&scenario)?;
    Ok(scenario)
}

/// Build each tool of a generic scene (meshes are small); named scenes make
/// their tools from already validated numbers.
fn check_tools(s: &Scenario) -> Result<(), FieldError> {
    let Scene::Generic(g) = &s.scene else {
        return Ok(());
    };
    for (k, t) in g.tools.iter().enumerate() {
        rockcut_engine::scene::tool_of(t, &format!("scene.tools[{k}]"), g.rock.contact.as_ref())
            .map_err(|e| match e {
                rockcut_engine::EngineError::Invalid { field, reason } => {
                    FieldError::new(field, reason)
                }
                e => FieldError::new(format!("scene.tools[{k}]"), e.to_string()),
            })?;
    }
    Ok(())
}

/// The path of the value to blame: for a missing field, the field itself. A key
/// that is the empty string (found by fuzzing: it gave an empty path) shows as `""`.
fn field_of(path: &str, msg: &str) -> String {
    let path = match path {
        "" => ".".to_string(),
        p if p.ends_with('.') => format!("{p}\"\""),
        p => p.to_string(),
    };
    let path = path.as_str();
    let missing = msg
        .strip_prefix("missing field `")
        .and_then(|r| r.split('`').next());
    match (path, missing) {
        ("?", _) => ".".to_string(),
        (".", Some(f)) => f.to_string(),
        (p, Some(f)) => format!("{p}.{f}"),
        (p, None) => p.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example() -> serde_json::Value {
        serde_json::from_str(include_str!("../../scenarios/small-cut.json")).unwrap()
    }

    fn field(v: &serde_json::Value) -> String {
        parse_scenario(v.to_string().as_bytes()).unwrap_err().field
    }

    #[test]
    fn example_parses() {
        parse_scenario(example().to_string().as_bytes()).unwrap();
    }

    #[test]
    fn errors_name_their_field() {
        let mut v = example();
        v["scene"]["rock"]["radius_min_m"] = serde_json::json!(-1.0);
        assert_eq!(field(&v), "scene.rock.radius_min_m");

        let mut v = example();
        v["run"]["duration_s"] = serde_json::json!("long");
        assert_eq!(field(&v), "run.duration_s");

        let mut v = example();
        v["run"].as_object_mut().unwrap().remove("force_interval_s");
        assert_eq!(field(&v), "run.force_interval_s");

        let mut v = example();
        v["scene"]["tools"][0]["contact"]["friction"] = serde_json::json!(-3);
        assert_eq!(field(&v), "scene.tools[0].contact.friction");

        let mut v = example();
        v["version"] = serde_json::json!(99);
        assert_eq!(field(&v), "version");

        let mut v = example();
        v["run"]["typo_s"] = serde_json::json!(1);
        assert_eq!(field(&v), "run.typo_s");

        let mut v = example();
        v["scene"]["rock"]["density_kg_m3"] = serde_json::json!("heavy");
        assert!(field(&v).starts_with("scene"), "{}", field(&v));

        let e = parse_scenario(b"{ not json").unwrap_err();
        assert_eq!(e.field, ".");

        // Found by fuzzing: an unknown key "" gave an empty field.
        assert_eq!(parse_scenario(br#"{"": null}"#).unwrap_err().field, ".");
        let mut v = example();
        v["run"][""] = serde_json::json!(1);
        assert_eq!(field(&v), "run.\"\"");
    }
}
