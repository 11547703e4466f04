//! Camera spec parsing (`AnyCamera` with sizes, `CameraSpec` without) and pixel ⇄ bearing on
//! arbitrary input: errors, never panics.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nalgebra::{Point2, Vector3};
use topomap_geometry::camera::AnyCamera;
use topomap_geometry::camera_spec::CameraSpec;
use topomap_traits::CameraModel;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let (spec, coords) = text.split_once('|').unwrap_or((text, ""));
    let v: Vec<f64> = coords.split(',').filter_map(|s| s.trim().parse().ok()).collect();
    let camera = match spec.parse::<AnyCamera>() {
        Ok(c) => Some(c),
        Err(_) => spec.parse::<CameraSpec>().ok().and_then(|s| {
            // The size comes from the coordinates when there are any.
            let w = v.first().map_or(640, |&x| x.abs().min(1e6) as u32);
            let h = v.get(1).map_or(480, |&x| x.abs().min(1e6) as u32);
            assert_eq!(s.to_string().parse::<CameraSpec>().ok(), Some(s), "spec round trip");
            s.for_size(w, h).ok()
        }),
    };
    let Some(camera) = camera else { return };
    if v.len() >= 2 {
        let _ = camera.bearing(Point2::new(v[0], v[1]));
    }
    if v.len() >= 3 {
        let _ = camera.project(&Vector3::new(v[0], v[1], v[2]));
    }
});
