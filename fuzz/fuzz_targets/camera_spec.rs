//! Camera spec parsing and pixel ⇄ bearing on arbitrary input: errors, never panics.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nalgebra::{Point2, Vector3};
use topomap_geometry::camera::AnyCamera;
use topomap_traits::CameraModel;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let (spec, coords) = text.split_once('|').unwrap_or((text, ""));
    let Ok(camera) = spec.parse::<AnyCamera>() else { return };
    let v: Vec<f64> = coords.split(',').filter_map(|s| s.trim().parse().ok()).collect();
    if v.len() >= 2 {
        let _ = camera.bearing(Point2::new(v[0], v[1]));
    }
    if v.len() >= 3 {
        let _ = camera.project(&Vector3::new(v[0], v[1], v[2]));
    }
});
