//! # topomap-nav
//!
//! Navigation controllers on an appearance graph (placeholder, being written).
#![deny(missing_docs)]
