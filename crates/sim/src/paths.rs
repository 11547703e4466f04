//! Shortest collision-free paths through the doors (placeholder, being written).
