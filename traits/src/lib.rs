//! # topomap-traits
//!
//! Value types and the traits of topomap's pipeline. Every other crate implements or consumes these.
//!
//! ```text
//! GrayImage ──FeatureExtractor──▶ FeatureSet (Keypoint + Descriptor)
//!                 CameraModel: pixel ⇄ bearing (unit vector)
//! FeatureSet × FeatureSet ──Matcher──▶ [Match]          ImageIndex: FeatureSet ──▶ [Candidate]
//! Correspondences ──Verifier (wraps a MinimalSolver)──▶ Verification { TwoViewModel, inliers, Outcome }
//! PairEvidence ──Similarity──▶ S ≥ 0 ──▶ graph ──GraphReducer / Clusterer / Planner──▶ …
//! current view (FeatureSet) ──Navigator──▶ NavStep { subgoal, heading, Motion }
//! ```
//!
//! ## Conventions
//! - **Camera frame**: x right, y down, z forward. Bearings are unit `Vector3<f64>` in this frame;
//!   panoramic cameras use the same frame, so yaw is a rotation about −y.
//! - **Pixels**: `(column, row)`; the centre of the top-left pixel is `(0, 0)`.
//! - **Relative pose** `(R, t)`: `X_B = R·X_A + t`, `|t| = 1`; the direction from A to B in A's frame is
//!   `C = −Rᵀt`.
//! - **Ground plane**: angles (heading towards the other camera, yaw of the other camera) are measured
//!   from A's forward direction, counter-clockwise seen from above (towards A's left, −x). In a robot
//!   frame with x forward and y left this is `φ = atan2(t_y, t_x)`.
//! - **Residual units**: verifiers report residuals in pixels; verifiers on bearings convert radians to
//!   pixels with [`Correspondences::angular_resolution`].
//! - **Randomness**: every random choice takes an explicit seed.
//! - **Errors**: [`Error`] with an [`ErrorKind`]; library code does not panic on input.
//!
//! Two tiers of traits: kernels ([`MinimalSolver`], [`Descriptor`]) use associated types and consts
//! and write into caller-owned buffers; pipeline traits ([`CameraModel`], [`FeatureExtractor`],
//! [`Matcher`], [`ImageIndex`], [`Verifier`], [`Similarity`], [`GraphReducer`], [`Clusterer`],
//! [`Planner`]) are object safe and `Send + Sync`; [`Navigator`] is object safe and `Send` (it holds the
//! state of one robot's run).
#![deny(missing_docs)]

pub mod camera;
pub mod error;
pub mod features;
pub mod graph;
pub mod nav;
pub mod store;
pub mod two_view;

pub use camera::CameraModel;
pub use error::{Error, ErrorKind, HasErrorKind, Result};
pub use features::{
    Candidate, DEFAULT_RATIO, Descriptor, FeatureExtractor, FeatureSet, GrayImage, ImageId,
    ImageIndex, Keypoint, Match, MatchParams, Matcher, Neighbors2, Sift,
};
pub use graph::{
    ClusterCount, Clusterer, Clustering, GraphReducer, PairEvidence, Planner, Route, Similarity,
};
pub use nav::{Motion, NavStatus, NavStep, Navigator, wrap_angle};
pub use two_view::{
    BearingPairs, Correspondences, MinimalSolver, ModelKind, Outcome, PixelPairs, RelativePose,
    Space, TwoViewModel, Verification, Verifier, angle_between,
};

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_send_sync<T: Send + Sync>() {}

    #[test]
    fn public_types_are_send_sync() {
        assert_send_sync::<Error>();
        assert_send_sync::<Correspondences>();
        assert_send_sync::<Verification>();
        assert_send_sync::<FeatureSet>();
        assert_send_sync::<GrayImage>();
        assert_send_sync::<Box<dyn Verifier>>();
        assert_send_sync::<Box<dyn CameraModel>>();
        assert_send_sync::<Box<dyn Matcher>>();
        assert_send_sync::<Box<dyn ImageIndex>>();
        assert_send_sync::<Box<dyn FeatureExtractor>>();
        assert_send_sync::<Box<dyn Similarity>>();
        assert_send_sync::<NavStep>();
        fn assert_send<T: Send>() {}
        assert_send::<Box<dyn Navigator>>();
    }

    #[test]
    fn graph_traits_are_object_safe() {
        type G<'a> = &'a petgraph::graph::UnGraph<(), f64>;
        fn takes(_: &dyn GraphReducer<G<'_>>, _: &dyn Clusterer<G<'_>>, _: &dyn Planner<G<'_>>) {}
        let _ = takes;
    }
}
