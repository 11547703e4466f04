//! Landmark-level fast scenes (placeholder, being written).
