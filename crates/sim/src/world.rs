//! The renderable world: a floor plan with its textures, posters, people and lighting (placeholder, being written).
