//! Capture poses for mapping runs: a regular grid over every room, like a robot driven on a
//! lawn-mower pattern through the building while it takes panoramas.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::{Error, Result};

use crate::floorplan::FloorPlan;
use crate::pose::Pose2;

/// A capture pose and the room it is in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurveyPose {
    /// Where the panorama is taken.
    pub pose: Pose2,
    /// Index of the room (ground truth).
    pub room: usize,
}

/// Grid capture poses: in every room, a grid of `spacing` metres centred in the room and at least
/// `margin` from its walls (a room too small for one point gets one at its centre when the centre
/// is `margin` from the walls), rooms in plan order, each grid row by row (south to north, west to
/// east). Headings are uniform in `[−π, π)` from `seed` (a panoramic camera sees all around, so
/// the heading only tests rotation invariance); `seed = None` faces every pose east.
///
/// Errors: [`FloorPlan::check`] fails; `spacing` not finite and positive or `margin` negative or
/// not finite ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)).
///
/// ```
/// use topomap_sim::{floorplan::FloorPlan, survey::grid_poses};
/// let poses = grid_poses(&FloorPlan::office(), 1.0, 0.4, Some(7))?;
/// assert_eq!(poses.len(), 216);
/// # Ok::<(), topomap_traits::Error>(())
/// ```
pub fn grid_poses(
    plan: &FloorPlan,
    spacing: f64,
    margin: f64,
    seed: Option<u64>,
) -> Result<Vec<SurveyPose>> {
    plan.check()?;
    if !(spacing.is_finite() && spacing > 0.0) {
        return Err(Error::invalid(format!(
            "grid spacing {spacing} must be a positive number of metres"
        )));
    }
    if !(margin.is_finite() && margin >= 0.0) {
        return Err(Error::invalid(format!(
            "grid margin {margin} must be a non-negative number of metres"
        )));
    }
    let mut rng = seed.map(ChaCha8Rng::seed_from_u64);
    let mut out = Vec::new();
    for (r, room) in plan.rooms.iter().enumerate() {
        let axis = |a: usize| -> Vec<f64> {
            let (lo, hi) = (room.min[a] + margin, room.max[a] - margin);
            if hi < lo {
                return Vec::new();
            }
            let n = ((hi - lo) / spacing + 1e-9).floor() as usize;
            let start = 0.5 * (lo + hi) - 0.5 * n as f64 * spacing;
            (0..=n).map(|i| start + i as f64 * spacing).collect()
        };
        let (xs, ys) = (axis(0), axis(1));
        for &y in &ys {
            for &x in &xs {
                let theta = match rng.as_mut() {
                    Some(g) => g.random_range(-std::f64::consts::PI..std::f64::consts::PI),
                    None => 0.0,
                };
                out.push(SurveyPose {
                    pose: Pose2::new(x, y, theta),
                    room: r,
                });
            }
        }
    }
    Ok(out)
}

/// Distances (metres) from a door's centre, along the wall's normal, at which
/// [`survey_poses`] captures a pose on either side of every door, besides the centre itself.
pub const DOOR_OFFSETS: [f64; 2] = [0.5, 1.0];

/// Capture poses of a survey that drives through every door: the [`grid_poses`], then for every
/// door a pose at its centre and at each of [`DOOR_OFFSETS`] on both sides (when they are at
/// least `margin` from every wall and not already taken by a facing door). Door poses belong to the room they stand in (the centre to
/// the lower-indexed room, as [`FloorPlan::room_at`]). A grid alone may straddle a door with
/// images at its jambs, and a robot steering at them grazes the frame.
///
/// Errors: as [`grid_poses`].
///
/// ```
/// use topomap_sim::{floorplan::FloorPlan, survey::survey_poses};
/// let poses = survey_poses(&FloorPlan::office(), 1.0, 0.4, Some(7))?;
/// assert_eq!(poses.len(), 216 + 6 * 5 - 3); // facing doors share the pose between them
/// # Ok::<(), topomap_traits::Error>(())
/// ```
pub fn survey_poses(
    plan: &FloorPlan,
    spacing: f64,
    margin: f64,
    seed: Option<u64>,
) -> Result<Vec<SurveyPose>> {
    let mut out = grid_poses(plan, spacing, margin, seed)?;
    let walls = plan.walls();
    let mut rng = seed.map(|s| ChaCha8Rng::seed_from_u64(s ^ 0xD00D));
    for (k, door) in plan.doors.iter().enumerate() {
        let Some((a, b)) = plan.door_rooms(k) else {
            continue;
        };
        // The wall's normal: the door lies on a line shared by rooms a and b.
        let (ra, rb) = (&plan.rooms[a], &plan.rooms[b]);
        let normal = if (ra.max[1] - rb.min[1]).abs() <= crate::floorplan::PLAN_EPS
            || (ra.min[1] - rb.max[1]).abs() <= crate::floorplan::PLAN_EPS
        {
            [0.0, 1.0]
        } else {
            [1.0, 0.0]
        };
        let mut offsets = vec![0.0];
        for &d in &DOOR_OFFSETS {
            offsets.push(-d);
            offsets.push(d);
        }
        offsets.sort_by(f64::total_cmp);
        for d in offsets {
            let p = [door.at[0] + d * normal[0], door.at[1] + d * normal[1]];
            let Some(room) = plan.room_at(p) else {
                continue;
            };
            if d != 0.0 && crate::paths::clearance_to(&walls, p) < margin {
                continue;
            }
            // Doors facing each other share the poses between them.
            if out
                .iter()
                .any(|q| (q.pose.x - p[0]).hypot(q.pose.y - p[1]) < 1e-6)
            {
                continue;
            }
            let theta = match rng.as_mut() {
                Some(g) => g.random_range(-std::f64::consts::PI..std::f64::consts::PI),
                None => 0.0,
            };
            out.push(SurveyPose {
                pose: Pose2::new(p[0], p[1], theta),
                room,
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paths::clearance;

    #[test]
    fn grid_covers_every_room_and_keeps_the_margin() {
        let plan = FloorPlan::office();
        let poses = grid_poses(&plan, 1.0, 0.4, Some(3)).unwrap();
        for r in 0..plan.rooms.len() {
            assert!(poses.iter().any(|p| p.room == r), "room {r} has no pose");
        }
        for p in &poses {
            assert!(clearance(&plan, p.pose.position()) >= 0.4 - 1e-9, "{p:?}");
            assert_eq!(plan.room_at(p.pose.position()), Some(p.room));
        }
        // Neighbours in a row are `spacing` apart.
        let d = poses[0].pose.distance(&poses[1].pose);
        assert!((d - 1.0).abs() < 1e-9);
        assert_eq!(poses, grid_poses(&plan, 1.0, 0.4, Some(3)).unwrap());
        assert_ne!(poses, grid_poses(&plan, 1.0, 0.4, Some(4)).unwrap());
    }

    #[test]
    fn survey_drives_through_every_door() {
        let plan = FloorPlan::office();
        let poses = survey_poses(&plan, 1.0, 0.4, None).unwrap();
        for d in &plan.doors {
            assert!(
                poses
                    .iter()
                    .any(|p| p.pose.distance(&Pose2::new(d.at[0], d.at[1], 0.0)) < 1e-9),
                "no pose at door {d:?}"
            );
        }
        for p in &poses {
            assert_eq!(plan.room_at(p.pose.position()), Some(p.room));
        }
    }

    #[test]
    fn bad_spacing_is_an_error() {
        let plan = FloorPlan::office();
        assert!(grid_poses(&plan, 0.0, 0.4, None).is_err());
        assert!(grid_poses(&plan, f64::NAN, 0.4, None).is_err());
        assert!(grid_poses(&plan, 1.0, -1.0, None).is_err());
    }
}
