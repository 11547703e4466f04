//! The robot simulator (placeholder, being written).
