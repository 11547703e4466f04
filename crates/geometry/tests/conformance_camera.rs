//! `CameraModel` conformance of the camera models of topomap-geometry.

topomap_conformance::camera_conformance!(
    pinhole_without_distortion,
    topomap_geometry::camera::Pinhole::new(topomap_geometry::camera::PinholeParams::default())
        .unwrap(),
    blind = |d| d.z <= 0.0
);

topomap_conformance::camera_conformance!(
    pinhole_strong_distortion,
    "pinhole:640,480,500,500,319.5,239.5,-0.3,0.1,0,0.001,0.001"
        .parse::<topomap_geometry::camera::AnyCamera>()
        .unwrap(),
    blind = |d| d.z <= 0.0
);

topomap_conformance::camera_conformance!(
    cylindrical_1024x256,
    topomap_geometry::camera::Cylindrical::new(topomap_geometry::camera::CylindricalParams {
        azimuth_offset: 0.3,
        ..topomap_geometry::camera::CylindricalParams::new(1024, 256, 163.0)
    })
    .unwrap()
);

topomap_conformance::camera_conformance!(
    equirectangular_1024x512,
    topomap_geometry::camera::Equirectangular::new(1024, 512).unwrap()
);
