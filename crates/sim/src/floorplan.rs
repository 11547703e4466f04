//! Floor plans as data: axis-aligned rectangular rooms, doors in the walls they share, and the wall
//! segments derived from them.
//!
//! A [`FloorPlan`] is a small serde struct, so a user can describe their own building in JSON
//! ([`FloorPlan::from_json`]); [`FloorPlan::office`] is the built-in default world (a corridor with
//! six rooms off it, like the seed papers' office).
//!
//! Walls are not listed: every room edge is a wall, split where rooms meet and cut open where a door
//! is. A wall between two rooms has a face in each; an outer wall has one. Walls have no thickness.
//! All coordinates are metres in the world frame (x east, y north, z up; see the crate docs).

use serde::{Deserialize, Serialize};
use topomap_traits::{Error, Result};

use crate::texture::{FixtureKind, FloorStyle, WallStyle};
use crate::world::Edge;

/// Tolerance (metres) for "two room edges lie on the same line" and "a door lies on a wall".
pub const PLAN_EPS: f64 = 1e-6;

/// What a room is used as; the renderer may style them differently.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RoomKind {
    /// An office or lab.
    #[default]
    Room,
    /// A corridor or hall.
    Corridor,
}

/// One axis-aligned rectangular room.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Room {
    /// A name for reports ("corridor", "office 1").
    pub name: String,
    /// Lower-left corner `[x, y]`, metres.
    pub min: [f64; 2],
    /// Upper-right corner `[x, y]`, metres.
    pub max: [f64; 2],
    /// What the room is used as.
    #[serde(default)]
    pub kind: RoomKind,
    /// Which poster set hangs in this room. Rooms with the same set show the same pictures (in a
    /// different arrangement): the perceptual aliasing a geometric check has to remove.
    pub poster_set: u32,
    /// Seed of the room's wall, floor and ceiling textures; rooms with different styles look
    /// different.
    pub style: u32,
    /// Brightness of the room's light, 1 = nominal.
    #[serde(default = "one")]
    pub light: f64,
    /// The wall family, overriding the one `style` picks (`style % 4`, see
    /// [`WallStyle::of`](crate::texture::WallStyle::of)); `None`: from `style`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall: Option<WallStyle>,
    /// The floor family.
    #[serde(default, skip_serializing_if = "is_default")]
    pub floor: FloorStyle,
    /// Rows of identical windows or closed doors on the room's walls (a wall with fixtures hangs
    /// no posters).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fixtures: Vec<Fixture>,
}

fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

/// A row of identical windows or closed doors along one wall of a room: on each free stretch of
/// the wall (between openings, away from the corners), as many as fit `spacing` metres apart
/// (centre to centre), centred on the stretch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fixture {
    /// What hangs there.
    pub kind: FixtureKind,
    /// Which wall of the room.
    pub side: Edge,
    /// Centre-to-centre distance, metres (at least `width`).
    pub spacing: f64,
    /// Width of each, metres.
    pub width: f64,
    /// Heights of the bottom and top edges, metres.
    pub z: [f64; 2],
}

impl Room {
    /// A room of kind [`RoomKind::Room`] with light 1, the wall and floor families of `style` and
    /// no fixtures.
    pub fn new(name: &str, min: [f64; 2], max: [f64; 2], poster_set: u32, style: u32) -> Room {
        Room {
            name: name.to_string(),
            min,
            max,
            kind: RoomKind::Room,
            poster_set,
            style,
            light: 1.0,
            wall: None,
            floor: FloorStyle::Mixed,
            fixtures: Vec::new(),
        }
    }
}

fn one() -> f64 {
    1.0
}

impl Room {
    /// Whether `p` lies inside the room or on its boundary.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        p[0] >= self.min[0] - PLAN_EPS
            && p[0] <= self.max[0] + PLAN_EPS
            && p[1] >= self.min[1] - PLAN_EPS
            && p[1] <= self.max[1] + PLAN_EPS
    }

    /// Whether `p` lies strictly inside the room, at least `margin` from every edge.
    pub fn contains_with_margin(&self, p: [f64; 2], margin: f64) -> bool {
        p[0] > self.min[0] + margin
            && p[0] < self.max[0] - margin
            && p[1] > self.min[1] + margin
            && p[1] < self.max[1] - margin
    }

    /// The centre of the room.
    pub fn centre(&self) -> [f64; 2] {
        [
            0.5 * (self.min[0] + self.max[0]),
            0.5 * (self.min[1] + self.max[1]),
        ]
    }

    /// Area in square metres.
    pub fn area(&self) -> f64 {
        (self.max[0] - self.min[0]) * (self.max[1] - self.min[1])
    }
}

/// A door: an opening of `width` metres centred at `at`, in the wall two rooms share.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Door {
    /// Centre of the opening `[x, y]`, on a wall between two rooms.
    pub at: [f64; 2],
    /// Width of the opening, metres.
    pub width: f64,
}

/// A building: rooms, doors and the height of its walls.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FloorPlan {
    /// A name for reports.
    pub name: String,
    /// Height of every wall (floor to ceiling), metres.
    pub wall_height: f64,
    /// The rooms; they must not overlap.
    pub rooms: Vec<Room>,
    /// The doors; each must lie on a wall between two rooms.
    pub doors: Vec<Door>,
    /// Seed of everything procedural about the building (textures, posters).
    pub seed: u64,
}

/// Which way a wall runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    /// Along x (the wall is the line `y = const`).
    X,
    /// Along y (the wall is the line `x = const`).
    Y,
}

/// A straight piece of wall, from `a` to `b` (`a` has the smaller coordinate along the wall).
///
/// `left` and `right` are the rooms on either side seen walking from `a` to `b`: for a wall along x
/// (`a → b` points east) left is north; for a wall along y (`a → b` points north) left is west.
/// `None` is the outside of the building.
#[derive(Debug, Clone, PartialEq)]
pub struct WallSegment {
    /// Start point `[x, y]`.
    pub a: [f64; 2],
    /// End point `[x, y]`.
    pub b: [f64; 2],
    /// Direction of the wall.
    pub axis: Axis,
    /// Room index on the left of `a → b`.
    pub left: Option<usize>,
    /// Room index on the right of `a → b`.
    pub right: Option<usize>,
}

impl WallSegment {
    /// Length in metres.
    pub fn length(&self) -> f64 {
        (self.b[0] - self.a[0]).hypot(self.b[1] - self.a[1])
    }

    /// The unit normal pointing into the left room.
    pub fn left_normal(&self) -> [f64; 2] {
        match self.axis {
            Axis::X => [0.0, 1.0],
            Axis::Y => [-1.0, 0.0],
        }
    }
}

impl FloorPlan {
    /// The built-in office: an 18 m × 2 m corridor running east, three 6 m × 5 m rooms north of it
    /// and three south, each with a 1 m door in the middle of its corridor wall.
    ///
    /// Rooms "office N1" and "office S3" (north-west and south-east) share a poster set, so their
    /// posters look alike; every other room has its own posters and all rooms have their own wall
    /// styles. About 210 m² of floor.
    pub fn office() -> FloorPlan {
        let room = Room::new;
        let mut rooms = vec![Room {
            kind: RoomKind::Corridor,
            ..Room::new("corridor", [0.0, 0.0], [18.0, 2.0], 0, 0)
        }];
        rooms.push(room("office N1", [0.0, 2.0], [6.0, 7.0], 1, 1));
        rooms.push(room("office N2", [6.0, 2.0], [12.0, 7.0], 2, 2));
        rooms.push(room("office N3", [12.0, 2.0], [18.0, 7.0], 3, 3));
        rooms.push(room("office S1", [0.0, -5.0], [6.0, 0.0], 4, 4));
        rooms.push(room("office S2", [6.0, -5.0], [12.0, 0.0], 5, 5));
        // S3 shares N1's poster set: perceptual aliasing.
        rooms.push(room("office S3", [12.0, -5.0], [18.0, 0.0], 1, 6));
        let doors = [3.0, 9.0, 15.0]
            .iter()
            .flat_map(|&x| {
                [
                    Door {
                        at: [x, 2.0],
                        width: 1.0,
                    },
                    Door {
                        at: [x, 0.0],
                        width: 1.0,
                    },
                ]
            })
            .collect();
        FloorPlan {
            name: "office".to_string(),
            wall_height: 2.6,
            rooms,
            doors,
            seed: 2007,
        }
    }

    /// Reads a floor plan from JSON (the serde form of this struct) and [checks](Self::check) it.
    ///
    /// Errors: [`CorruptData`](topomap_traits::ErrorKind::CorruptData) for JSON that does not parse,
    /// and whatever [`check`](Self::check) reports.
    pub fn from_json(text: &str) -> Result<FloorPlan> {
        let plan: FloorPlan = serde_json::from_str(text).map_err(|e| {
            Error::new(
                topomap_traits::ErrorKind::CorruptData,
                format!("floor plan JSON: {e}"),
            )
        })?;
        plan.check()?;
        Ok(plan)
    }

    /// The plan as pretty-printed JSON (reads back with [`from_json`](Self::from_json)).
    pub fn to_json(&self) -> String {
        // Serializing plain numbers and strings cannot fail; fall back to an empty object anyway.
        serde_json::to_string_pretty(self).unwrap_or_else(|_| "{}".to_string())
    }

    /// Checks the plan: at least one room; finite coordinates; every room with positive extent;
    /// no two rooms overlapping; a positive wall height; every door of positive width lying on a
    /// wall with rooms on both sides over its whole width; rooms connected through doors.
    ///
    /// Errors: [`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter) or
    /// [`NonFinite`](topomap_traits::ErrorKind::NonFinite), naming the room or door.
    pub fn check(&self) -> Result<()> {
        if self.rooms.is_empty() {
            return Err(Error::invalid("floor plan has no rooms"));
        }
        if !(self.wall_height.is_finite() && self.wall_height > 0.0) {
            return Err(Error::invalid(format!(
                "wall height {} is not a positive number",
                self.wall_height
            )));
        }
        for (i, r) in self.rooms.iter().enumerate() {
            let c = [r.min[0], r.min[1], r.max[0], r.max[1], r.light];
            if c.iter().any(|v| !v.is_finite()) {
                return Err(Error::non_finite(format!(
                    "room {i} ({}) has a non-finite coordinate or light",
                    r.name
                )));
            }
            if !(r.max[0] - r.min[0] > PLAN_EPS && r.max[1] - r.min[1] > PLAN_EPS) {
                return Err(Error::invalid(format!(
                    "room {i} ({}) has no area: min {:?}, max {:?}",
                    r.name, r.min, r.max
                )));
            }
            if r.light < 0.0 {
                return Err(Error::invalid(format!(
                    "room {i} ({}) has negative light {}",
                    r.name, r.light
                )));
            }
            for (j, s) in self.rooms.iter().enumerate().take(i) {
                let ox = r.min[0].max(s.min[0]) < r.max[0].min(s.max[0]) - PLAN_EPS;
                let oy = r.min[1].max(s.min[1]) < r.max[1].min(s.max[1]) - PLAN_EPS;
                if ox && oy {
                    return Err(Error::invalid(format!(
                        "rooms {j} ({}) and {i} ({}) overlap",
                        s.name, r.name
                    )));
                }
            }
        }
        for (k, d) in self.doors.iter().enumerate() {
            if !(d.at[0].is_finite() && d.at[1].is_finite() && d.width.is_finite()) {
                return Err(Error::non_finite(format!(
                    "door {k} has a non-finite value"
                )));
            }
            if d.width <= PLAN_EPS {
                return Err(Error::invalid(format!(
                    "door {k} at {:?} has width {}",
                    d.at, d.width
                )));
            }
            if self.door_rooms(k).is_none() {
                return Err(Error::invalid(format!(
                    "door {k} at {:?} (width {}) does not lie on a wall between two rooms",
                    d.at, d.width
                )));
            }
        }
        // Connectivity through doors (union-find over rooms).
        let mut parent: Vec<usize> = (0..self.rooms.len()).collect();
        fn find(p: &mut [usize], mut x: usize) -> usize {
            while p[x] != x {
                p[x] = p[p[x]];
                x = p[x];
            }
            x
        }
        for k in 0..self.doors.len() {
            if let Some((a, b)) = self.door_rooms(k) {
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                parent[ra] = rb;
            }
        }
        let root = find(&mut parent, 0);
        for i in 1..self.rooms.len() {
            if find(&mut parent, i) != root {
                return Err(Error::invalid(format!(
                    "room {i} ({}) cannot be reached from room 0 ({}) through a door",
                    self.rooms[i].name, self.rooms[0].name
                )));
            }
        }
        Ok(())
    }

    /// The two rooms door `k` connects, `None` when it does not lie on a two-sided wall over its
    /// whole width (or `k` is out of range).
    pub fn door_rooms(&self, k: usize) -> Option<(usize, usize)> {
        let d = self.doors.get(k)?;
        let h = 0.5 * d.width;
        // A door lies on a line y = at.y (wall along x) or x = at.x (wall along y).
        for axis in [Axis::X, Axis::Y] {
            let (along, across) = match axis {
                Axis::X => (0, 1),
                Axis::Y => (1, 0),
            };
            let (lo, hi) = (d.at[along] - h, d.at[along] + h);
            let mut below = None;
            let mut above = None;
            for (i, r) in self.rooms.iter().enumerate() {
                let covers = r.min[along] <= lo + PLAN_EPS && r.max[along] >= hi - PLAN_EPS;
                if !covers {
                    continue;
                }
                if (r.max[across] - d.at[across]).abs() <= PLAN_EPS {
                    below = Some(i);
                }
                if (r.min[across] - d.at[across]).abs() <= PLAN_EPS {
                    above = Some(i);
                }
            }
            if let (Some(a), Some(b)) = (below, above) {
                return Some((a, b));
            }
        }
        None
    }

    /// The index of the room containing `p` (the lowest index when `p` is on a shared wall), or
    /// `None` outside the building.
    pub fn room_at(&self, p: [f64; 2]) -> Option<usize> {
        self.rooms.iter().position(|r| r.contains(p))
    }

    /// Bounding box of all rooms: `(min, max)`.
    pub fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for r in &self.rooms {
            for a in 0..2 {
                lo[a] = lo[a].min(r.min[a]);
                hi[a] = hi[a].max(r.max[a]);
            }
        }
        (lo, hi)
    }

    /// The wall segments: every room edge, split where the room on either side changes, with door
    /// openings removed. Segments are sorted (walls along x first, by line then start).
    ///
    /// Complexity: O(R² log R + D·R) for R rooms and D doors.
    pub fn walls(&self) -> Vec<WallSegment> {
        let mut out = Vec::new();
        for axis in [Axis::X, Axis::Y] {
            let (along, across) = match axis {
                Axis::X => (0, 1),
                Axis::Y => (1, 0),
            };
            // Distinct lines.
            let mut lines: Vec<f64> = self
                .rooms
                .iter()
                .flat_map(|r| [r.min[across], r.max[across]])
                .collect();
            lines.sort_by(f64::total_cmp);
            lines.dedup_by(|a, b| (*a - *b).abs() <= PLAN_EPS);
            for &c in &lines {
                // Breakpoints along the line: room edge ends and door edges.
                let mut cuts: Vec<f64> = Vec::new();
                for r in &self.rooms {
                    if (r.min[across] - c).abs() <= PLAN_EPS
                        || (r.max[across] - c).abs() <= PLAN_EPS
                    {
                        cuts.push(r.min[along]);
                        cuts.push(r.max[along]);
                    }
                }
                let doors: Vec<(f64, f64)> = self
                    .doors
                    .iter()
                    .filter(|d| (d.at[across] - c).abs() <= PLAN_EPS)
                    .map(|d| (d.at[along] - 0.5 * d.width, d.at[along] + 0.5 * d.width))
                    .collect();
                for &(lo, hi) in &doors {
                    cuts.push(lo);
                    cuts.push(hi);
                }
                cuts.sort_by(f64::total_cmp);
                cuts.dedup_by(|a, b| (*a - *b).abs() <= PLAN_EPS);
                let mut pieces: Vec<WallSegment> = Vec::new();
                for w in cuts.windows(2) {
                    let (s0, s1) = (w[0], w[1]);
                    let mid = 0.5 * (s0 + s1);
                    if doors.iter().any(|&(lo, hi)| mid > lo && mid < hi) {
                        continue;
                    }
                    let side = |upper: bool| {
                        self.rooms.iter().position(|r| {
                            let edge = if upper { r.min[across] } else { r.max[across] };
                            (edge - c).abs() <= PLAN_EPS && r.min[along] < mid && r.max[along] > mid
                        })
                    };
                    // Above the line (larger `across`) is a room whose min edge is on it.
                    let (above, below) = (side(true), side(false));
                    if above.is_none() && below.is_none() {
                        continue;
                    }
                    let (a, b) = match axis {
                        Axis::X => ([s0, c], [s1, c]),
                        Axis::Y => ([c, s0], [c, s1]),
                    };
                    // Walking a → b: along x, left is north (above); along y, left is west (below).
                    let (left, right) = match axis {
                        Axis::X => (above, below),
                        Axis::Y => (below, above),
                    };
                    // Merge with the previous piece when it continues it with the same rooms.
                    if let Some(last) = pieces.last_mut() {
                        let end = match axis {
                            Axis::X => last.b[0],
                            Axis::Y => last.b[1],
                        };
                        if (end - s0).abs() <= PLAN_EPS && last.left == left && last.right == right
                        {
                            last.b = b;
                            continue;
                        }
                    }
                    pieces.push(WallSegment {
                        a,
                        b,
                        axis,
                        left,
                        right,
                    });
                }
                out.extend(pieces);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use topomap_traits::HasErrorKind;

    #[test]
    fn office_is_valid_and_round_trips_through_json() {
        let plan = FloorPlan::office();
        plan.check().unwrap();
        let back = FloorPlan::from_json(&plan.to_json()).unwrap();
        assert_eq!(plan, back);
        assert_eq!(plan.rooms.len(), 7);
        let area: f64 = plan.rooms.iter().map(Room::area).sum();
        assert!((area - 216.0).abs() < 1e-9);
    }

    #[test]
    fn walls_are_cut_open_at_doors_and_split_between_rooms() {
        let plan = FloorPlan::office();
        let walls = plan.walls();
        // The corridor's north wall y = 2 from x 0..18 has three door gaps and three rooms above.
        let north: Vec<&WallSegment> = walls
            .iter()
            .filter(|w| w.axis == Axis::X && (w.a[1] - 2.0).abs() < 1e-9)
            .collect();
        let length: f64 = north.iter().map(|w| w.length()).sum();
        assert!((length - 15.0).abs() < 1e-9, "{length}");
        for w in &north {
            assert_eq!(w.right, Some(0), "corridor is south of y = 2");
            assert!(w.left.is_some_and(|r| (1..=3).contains(&r)));
            let mid = 0.5 * (w.a[0] + w.b[0]);
            assert!(plan.doors.iter().all(|d| (d.at[0] - mid).abs() > 0.5));
        }
        // Outer walls are one-sided.
        assert!(walls.iter().any(|w| w.left.is_none() || w.right.is_none()));
        // Total wall length: outer perimeter 2·(18 + 12) = 60, inner walls: two corridor walls minus
        // doors 2·15 = 30, four room dividers 4·5 = 20.
        let total: f64 = walls.iter().map(|w| w.length()).sum();
        assert!((total - 110.0).abs() < 1e-9, "{total}");
    }

    #[test]
    fn bad_plans_are_errors_naming_the_part() {
        let mut p = FloorPlan::office();
        p.rooms[2].min = [5.0, 2.0];
        let e = p.check().unwrap_err();
        assert!(e.to_string().contains("overlap"), "{e}");

        let mut p = FloorPlan::office();
        p.doors[0].at = [3.0, 2.5];
        let e = p.check().unwrap_err();
        assert!(e.to_string().contains("door 0"), "{e}");

        let mut p = FloorPlan::office();
        p.doors.remove(0);
        let e = p.check().unwrap_err();
        assert!(e.to_string().contains("cannot be reached"), "{e}");

        let mut p = FloorPlan::office();
        p.rooms[1].max[0] = f64::NAN;
        assert_eq!(
            p.check().unwrap_err().kind(),
            topomap_traits::ErrorKind::NonFinite
        );

        assert_eq!(
            FloorPlan::from_json("{ not json").unwrap_err().kind(),
            topomap_traits::ErrorKind::CorruptData
        );
    }

    #[test]
    fn room_at_finds_the_room() {
        let p = FloorPlan::office();
        assert_eq!(p.room_at([9.0, 1.0]), Some(0));
        assert_eq!(p.room_at([9.0, 4.0]), Some(2));
        assert_eq!(p.room_at([15.0, -3.0]), Some(6));
        assert_eq!(p.room_at([30.0, 0.0]), None);
    }
}
