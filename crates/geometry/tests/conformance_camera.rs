//! `CameraModel` conformance of the camera models of topomap-geometry. Each camera is also checked
//! against the conformance crate's own rendering of its documented formula (`Reference`), which
//! catches a wrong principal point, focal length or azimuth offset.

use topomap_conformance::camera::Reference;

topomap_conformance::camera_conformance!(
    pinhole_without_distortion,
    topomap_geometry::camera::Pinhole::new(topomap_geometry::camera::PinholeParams::default())
        .unwrap(),
    blind = |d| d.z <= 0.0,
    reference = Reference::pinhole((640, 480), (500.0, 500.0), (319.5, 239.5), [0.0; 5])
);

topomap_conformance::camera_conformance!(
    pinhole_strong_distortion,
    "pinhole:640,480,500,500,319.5,239.5,-0.3,0.1,0,0.001,0.001"
        .parse::<topomap_geometry::camera::AnyCamera>()
        .unwrap(),
    blind = |d| d.z <= 0.0,
    reference = Reference::pinhole(
        (640, 480),
        (500.0, 500.0),
        (319.5, 239.5),
        [-0.3, 0.1, 0.0, 0.001, 0.001]
    )
);

topomap_conformance::camera_conformance!(
    cylindrical_1024x256,
    topomap_geometry::camera::Cylindrical::new(topomap_geometry::camera::CylindricalParams {
        azimuth_offset: 0.3,
        ..topomap_geometry::camera::CylindricalParams::new(1024, 256, 163.0)
    })
    .unwrap(),
    reference = Reference::cylindrical((1024, 256), 163.0, 127.5, 0.3)
);

topomap_conformance::camera_conformance!(
    equirectangular_1024x512,
    topomap_geometry::camera::Equirectangular::new(1024, 512).unwrap(),
    reference = Reference::equirectangular((1024, 512))
);
