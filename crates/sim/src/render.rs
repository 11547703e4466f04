//! Ray-cast rendering of panoramas and pinhole views (placeholder, being written).
