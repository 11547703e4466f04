//! # topomap-features
//!
//! SIFT extraction ([`sift`]), image loading ([`image_io`]), the self-similar descriptor filter
//! ([`self_similar`]) and the versioned, checksummed binary layout of feature sets ([`serialize`]).
//!
//! Conventions: pixels are `(column, row)` with the centre of the top-left pixel at `(0, 0)`;
//! intensities are `f32` in `[0, 1]`; keypoint scales are Gaussian σ in pixels of the input image;
//! orientations are radians, counter-clockwise in the image (x right, y down).
#![deny(missing_docs)]

pub mod image_io;
pub mod self_similar;
pub mod serialize;
pub mod sift;
