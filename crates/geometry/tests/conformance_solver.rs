//! The minimal-solver conformance suite for topomap's kernels: only macro calls.

use topomap_conformance::scene::SceneKind;

topomap_conformance::solver_conformance!(
    five_point,
    topomap_geometry::five_point::FivePoint,
    SceneKind::General
);
topomap_conformance::solver_conformance!(
    five_point_panoramic,
    topomap_geometry::five_point::FivePoint,
    SceneKind::PanoramicGeneral
);
topomap_conformance::solver_conformance!(
    eight_point_f,
    topomap_geometry::eight_point::EightPointF,
    SceneKind::General
);
topomap_conformance::solver_conformance!(
    eight_point_e,
    topomap_geometry::eight_point::EightPointE,
    SceneKind::General
);
topomap_conformance::solver_conformance!(
    homography,
    topomap_geometry::homography::Homography4,
    SceneKind::Planar
);
topomap_conformance::solver_conformance!(
    planar,
    topomap_geometry::planar::PlanarFourPoint,
    SceneKind::PanoramicPlanarMotion
);
