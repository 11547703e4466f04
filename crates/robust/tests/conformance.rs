//! The verifier conformance suite for topomap's own verifiers: only macro calls.
#![allow(clippy::expect_used)]

use topomap_conformance::verifier::VerifierBounds;

topomap_conformance::verifier_conformance!(
    eight_point,
    topomap_robust::eight_point(),
    VerifierBounds::eight_point()
);
topomap_conformance::verifier_conformance!(
    eight_point_essential,
    topomap_robust::eight_point_essential(),
    VerifierBounds::eight_point_essential()
);
topomap_conformance::verifier_conformance!(
    planar,
    topomap_robust::planar(),
    VerifierBounds::planar()
);
topomap_conformance::verifier_conformance!(
    homography,
    topomap_robust::homography(),
    VerifierBounds::homography()
);
topomap_conformance::verifier_conformance!(
    five_point,
    topomap_robust::five_point(),
    VerifierBounds::five_point()
);
topomap_conformance::verifier_conformance!(
    by_name,
    topomap_robust::verifier_by_name("five-point").expect("registered"),
    VerifierBounds::five_point()
);
