#![allow(missing_docs)]
pub mod camera;
pub use proptest;
