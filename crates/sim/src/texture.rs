//! Procedural textures and poster pictures (placeholder, being written).
