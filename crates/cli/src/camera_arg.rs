//! The `--camera SPEC` argument: a [`CameraSpec`] string (`cylindrical:f=163`, `pinhole:fx=…`,
//! `equirect`) or the path of a JSON file `{"model": "pinhole", "fx": 500, …}` with the same
//! fields.

use std::path::Path;

use topomap_geometry::GeometryError;
use topomap_geometry::camera_spec::CameraSpec;
use topomap_traits::{Error, ErrorKind, HasErrorKind, Result};

/// A geometry error as a pipeline error, without the kind repeated in the message.
pub fn geometry_error(e: GeometryError) -> Error {
    let kind = e.kind();
    let message = match e {
        GeometryError::InvalidParameter(m)
        | GeometryError::NonFinite(m)
        | GeometryError::Degenerate(m)
        | GeometryError::TooFew(m) => m,
        other => other.to_string(),
    };
    Error::new(kind, message)
}

/// Parses `arg`: a path to an existing file (or any argument ending in `.json`) is read as a JSON
/// object with a `"model"` string and numeric fields ([`CameraSpec::from_fields`]); anything else
/// is parsed as a spec string. Errors (`InvalidParameter`, `Io`, `CorruptData`) name the spec or
/// the file and the bad field.
pub fn parse_camera(arg: &str) -> Result<CameraSpec> {
    let path = Path::new(arg);
    if path.is_file() || arg.ends_with(".json") {
        return parse_camera_file(path).map_err(|e| e.with_input(arg));
    }
    arg.parse::<CameraSpec>()
        .map_err(|e| geometry_error(e).with_input(arg))
}

fn parse_camera_file(path: &Path) -> Result<CameraSpec> {
    let name = path.display();
    let text = std::fs::read_to_string(path).map_err(|e| {
        Error::new(
            ErrorKind::Io,
            format!("cannot read camera file {name}: {e}"),
        )
    })?;
    let bad = |msg: String| {
        Error::new(
            ErrorKind::InvalidParameter,
            format!("camera file {name}: {msg}"),
        )
    };
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
        Error::new(
            ErrorKind::CorruptData,
            format!("camera file {name} is not valid JSON: {e}"),
        )
    })?;
    let Some(object) = value.as_object() else {
        return Err(bad(
            "expected a JSON object like {\"model\": \"cylindrical\", \"f\": 163}".into(),
        ));
    };
    let model = match object.get("model") {
        Some(serde_json::Value::String(m)) => m.as_str(),
        Some(_) => return Err(bad("field 'model' must be a string".into())),
        None => return Err(bad("missing field 'model'".into())),
    };
    let mut fields = Vec::new();
    for (key, v) in object {
        if key == "model" {
            continue;
        }
        let Some(x) = v.as_f64() else {
            return Err(bad(format!("field '{key}' must be a number, got {v}")));
        };
        fields.push((key.as_str(), x));
    }
    CameraSpec::from_fields(model, &fields)
        .map_err(|e| bad(geometry_error(e).message().to_string()))
}
