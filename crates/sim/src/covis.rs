//! Ground-truth covisibility: which surface patches a rendered view sees, and how many two views
//! share.
//!
//! A **patch** is a cell of `cell` metres (a cube of the world grid) on one face of the static
//! building: a wall face of a room, a poster or fixture, a door frame, a floor or a ceiling. People
//! are not patches (they move between sessions). Two views **share a surface** when some patch is
//! seen by at least `min_pixels` sampled pixels in each. A link between two views that share no
//! patch is a false link, whatever its appearance: look-alike rooms, a repeated brick pattern or
//! the same window further down a corridor are different patches.
//!
//! ```
//! use topomap_sim::{covis::PatchSet, floorplan::FloorPlan, pose::Pose2,
//!     render::{RenderParams, default_panorama}, world::{Scene, World, WorldParams}};
//! let world = World::new(&FloorPlan::office(), &WorldParams::default())?;
//! let cam = default_panorama()?;
//! let params = RenderParams { ground_truth: true, supersample: 1, ..RenderParams::default() };
//! let patches = |x, y| -> topomap_traits::Result<PatchSet> {
//!     let v = world.render(&Pose2::new(x, y, 0.0), &cam, &Scene::default(), &params)?;
//!     PatchSet::from_view(&v, 0.25, 2)
//! };
//! let (a, b, c) = (patches(2.0, 4.0)?, patches(3.0, 4.5)?, patches(15.0, -2.5)?);
//! assert!(a.shared(&b, 1) > 50);   // one room
//! assert_eq!(a.shared(&c, 1), 0);  // office N1 and office S3 (same posters) share nothing
//! # Ok::<(), topomap_traits::Error>(())
//! ```

use topomap_traits::{Error, Result};

use crate::render::{Surface, View};
use crate::texture::{hash3, mix64};

/// Default patch size, metres.
pub const DEFAULT_CELL: f64 = 0.25;

/// The surface patches one view sees, with the number of sampled pixels on each (sorted by key).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct PatchSet {
    patches: Vec<(u64, u32)>,
}

/// The identity of a static surface, `None` for people and misses.
fn surface_code(s: &Surface) -> Option<u64> {
    Some(match *s {
        Surface::Wall { room, edge } => (1 << 48) | ((room as u64) << 3) | edge.index() as u64,
        Surface::Poster { index } => (2 << 48) | index as u64,
        Surface::DoorFrame { room } => (3 << 48) | room as u64,
        Surface::Floor { room } => (4 << 48) | room as u64,
        Surface::Ceiling { room } => (5 << 48) | room as u64,
        Surface::Person { .. } | Surface::Nothing => return None,
    })
}

impl PatchSet {
    /// The patches of `view` (rendered with
    /// [`RenderParams::ground_truth`](crate::render::RenderParams::ground_truth)), sampling every
    /// `stride`-th pixel in both directions, with cells of `cell` metres.
    ///
    /// Errors ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)): a view without
    /// ground truth, `cell` not finite and positive, `stride` 0.
    /// Complexity: O(pixels / stride² · log).
    pub fn from_view(view: &View, cell: f64, stride: usize) -> Result<PatchSet> {
        let (Some(surfaces), Some(points)) = (&view.surfaces, &view.points) else {
            return Err(Error::invalid(
                "the view has no ground truth: render it with RenderParams::ground_truth",
            ));
        };
        if !(cell.is_finite() && cell > 0.0) || stride == 0 {
            return Err(Error::invalid(format!(
                "patch cell {cell} m must be positive and the stride {stride} at least 1"
            )));
        }
        let w = view.image.width() as usize;
        let h = view.image.height() as usize;
        let inv = 1.0 / cell;
        let mut keys = Vec::with_capacity((w / stride + 1) * (h / stride + 1));
        for row in (0..h).step_by(stride) {
            for col in (0..w).step_by(stride) {
                let k = row * w + col;
                let (Some(s), Some(p)) = (surfaces.get(k), points.get(k)) else {
                    continue;
                };
                let Some(code) = surface_code(s) else {
                    continue;
                };
                let q = |v: f32| (f64::from(v) * inv).floor() as i64 as u64;
                keys.push(hash3(mix64(code), q(p[0]) ^ (q(p[1]) << 32), q(p[2])));
            }
        }
        keys.sort_unstable();
        let mut patches: Vec<(u64, u32)> = Vec::new();
        for k in keys {
            match patches.last_mut() {
                Some((last, n)) if *last == k => *n += 1,
                _ => patches.push((k, 1)),
            }
        }
        Ok(PatchSet { patches })
    }

    /// Number of distinct patches.
    pub fn len(&self) -> usize {
        self.patches.len()
    }

    /// Whether the view sees no static surface.
    pub fn is_empty(&self) -> bool {
        self.patches.is_empty()
    }

    /// Number of patches seen by at least `min_pixels` sampled pixels in both sets.
    /// Complexity O(|self| + |other|).
    pub fn shared(&self, other: &PatchSet, min_pixels: u32) -> usize {
        let (a, b) = (&self.patches, &other.patches);
        let (mut i, mut j, mut n) = (0, 0, 0);
        while let (Some(&(ka, na)), Some(&(kb, nb))) = (a.get(i), b.get(j)) {
            match ka.cmp(&kb) {
                std::cmp::Ordering::Less => i += 1,
                std::cmp::Ordering::Greater => j += 1,
                std::cmp::Ordering::Equal => {
                    if na >= min_pixels && nb >= min_pixels {
                        n += 1;
                    }
                    i += 1;
                    j += 1;
                }
            }
        }
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::floorplan::FloorPlan;
    use crate::pose::Pose2;
    use crate::render::{RenderParams, default_panorama};
    use crate::world::{Scene, World, WorldParams};

    fn view(world: &World, pose: Pose2, truth: bool) -> View {
        let params = RenderParams {
            ground_truth: truth,
            supersample: 1,
            ..RenderParams::default()
        };
        world
            .render(
                &pose,
                &default_panorama().unwrap(),
                &Scene::default(),
                &params,
            )
            .unwrap()
    }

    #[test]
    fn views_through_a_door_share_patches_and_views_behind_walls_share_none() {
        let world = World::new(&FloorPlan::office(), &WorldParams::default()).unwrap();
        let p = |x, y| PatchSet::from_view(&view(&world, Pose2::new(x, y, 0.3), true), 0.25, 2);
        let n1 = p(3.0, 4.5).unwrap();
        let corridor_at_door = p(3.0, 1.0).unwrap();
        let n2 = p(9.0, 4.5).unwrap();
        assert!(n1.len() > 100, "{}", n1.len());
        assert!(n1.shared(&corridor_at_door, 1) > 10);
        assert_eq!(n1.shared(&n2, 1), 0);
        // Symmetric, and a set shares all its patches with itself.
        assert_eq!(
            n1.shared(&corridor_at_door, 1),
            corridor_at_door.shared(&n1, 1)
        );
        assert_eq!(n1.shared(&n1, 1), n1.len());
        // More pixels per patch can only remove shared patches.
        assert!(n1.shared(&corridor_at_door, 8) <= n1.shared(&corridor_at_door, 1));
    }

    #[test]
    fn bad_input_is_an_error() {
        let world = World::new(&FloorPlan::office(), &WorldParams::default()).unwrap();
        let v = view(&world, Pose2::new(3.0, 4.5, 0.0), false);
        assert!(PatchSet::from_view(&v, 0.25, 2).is_err());
        let v = view(&world, Pose2::new(3.0, 4.5, 0.0), true);
        assert!(PatchSet::from_view(&v, 0.0, 2).is_err());
        assert!(PatchSet::from_view(&v, f64::NAN, 2).is_err());
        assert!(PatchSet::from_view(&v, 0.25, 0).is_err());
    }
}
