//! A family of buildings from a seed: floor plans of 3–12 rooms with corridors or without, 4–30 m
//! long, doors, wall, floor and ceiling textures that include periodic ones (bricks that all look
//! alike, tiles, rows of identical windows and doors) and photographic ones, look-alike rooms that
//! hang the same posters at other places and sizes, and two capture sessions with their own
//! lighting, sensor noise and people.
//!
//! The office ([`FloorPlan::office`]) is one building; a mapping default chosen on it alone is
//! chosen on one world. [`generate`] makes as many others as a harness asks for, each a function of
//! its seed only.
//!
//! ```
//! use topomap_sim::generate::{GenParams, generate};
//! let g = generate(7, &GenParams::default())?;
//! assert!((3..=12).contains(&g.plan.rooms.len()));
//! g.plan.check()?;
//! assert_eq!(g, generate(7, &GenParams::default())?);
//! # Ok::<(), topomap_traits::Error>(())
//! ```

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::{Error, Result};

use crate::floorplan::{Door, Fixture, FloorPlan, Room, RoomKind};
use crate::texture::{FixtureKind, FloorStyle, WallStyle, mix64};
use crate::world::{Edge, Lighting, Person, Scene};

/// Parameters of [`generate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GenParams {
    /// Range of the number of rooms, corridor included. Default `[3, 12]`.
    pub rooms: [usize; 2],
    /// Range of the building's longer side, metres. Default `[4, 30]`.
    pub extent: [f64; 2],
    /// Probability that two rooms hang the same posters. Default 0.75.
    pub look_alike: f64,
    /// Probability that a room's walls are periodic (bricks all alike, or tiles). Default 0.35.
    pub periodic: f64,
    /// Probability that a room's walls are photographic (dead leaves). Default 0.2.
    pub photographic: f64,
    /// Probability that a corridor wall (or an outer wall of a room) carries a row of identical
    /// windows or closed doors. Default 0.6 (corridors), a half of it for rooms.
    pub fixtures: f64,
    /// Range of the number of people standing in the building in each session. Default `[0, 3]`.
    pub people: [usize; 2],
    /// Standard deviation of the sensor noise in both sessions (intensity units). Default 0.01.
    pub noise_sigma: f64,
}

impl Default for GenParams {
    fn default() -> Self {
        GenParams {
            rooms: [3, 12],
            extent: [4.0, 30.0],
            look_alike: 0.75,
            periodic: 0.35,
            photographic: 0.2,
            fixtures: 0.6,
            people: [0, 3],
            noise_sigma: 0.01,
        }
    }
}

impl GenParams {
    /// Checks the parameters.
    ///
    /// Errors ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)): a room range
    /// outside `3..=12` or with `min > max`; an extent range outside `[4, 30]` m or with
    /// `min > max`; a probability outside `[0, 1]`; a people range with `min > max` or above 20; a
    /// negative or non-finite noise.
    pub fn check(&self) -> Result<()> {
        let [r0, r1] = self.rooms;
        if !(3 <= r0 && r0 <= r1 && r1 <= 12) {
            return Err(Error::invalid(format!(
                "rooms {:?} must be a range within 3..=12",
                self.rooms
            )));
        }
        let [e0, e1] = self.extent;
        if !(e0.is_finite() && e1.is_finite() && 4.0 <= e0 && e0 <= e1 && e1 <= 30.0) {
            return Err(Error::invalid(format!(
                "extent {:?} must be a range within [4, 30] metres",
                self.extent
            )));
        }
        for (name, p) in [
            ("look_alike", self.look_alike),
            ("periodic", self.periodic),
            ("photographic", self.photographic),
            ("fixtures", self.fixtures),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(Error::invalid(format!(
                    "{name} must be a probability in [0, 1], got {p}"
                )));
            }
        }
        if self.periodic + self.photographic > 1.0 {
            return Err(Error::invalid(format!(
                "periodic + photographic must be at most 1, got {}",
                self.periodic + self.photographic
            )));
        }
        if !(self.people[0] <= self.people[1] && self.people[1] <= 20) {
            return Err(Error::invalid(format!(
                "people {:?} must be a range within 0..=20",
                self.people
            )));
        }
        if !(self.noise_sigma.is_finite() && self.noise_sigma >= 0.0) {
            return Err(Error::invalid(format!(
                "noise_sigma must be finite and ≥ 0, got {}",
                self.noise_sigma
            )));
        }
        Ok(())
    }
}

/// How the rooms of a generated building are arranged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// A corridor along x with rooms on one or both sides, each with a door to the corridor and
    /// some with a door to their neighbour.
    Corridor {
        /// 1 (rooms north of the corridor) or 2.
        sides: u8,
    },
    /// A grid of rooms opening into each other (no corridor): a spanning tree of doors between
    /// neighbours plus some more.
    Hall {
        /// Rows of rooms.
        rows: u8,
        /// Columns of rooms.
        columns: u8,
    },
}

/// A generated building.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratedWorld {
    /// The floor plan (checked).
    pub plan: FloorPlan,
    /// How its rooms are arranged.
    pub layout: Layout,
    /// Pairs of different rooms `(a, b)`, `a < b`, that hang the same posters.
    pub look_alike: Vec<(usize, usize)>,
    /// The two capture sessions: lighting, sensor noise and people of each.
    pub sessions: [Scene; 2],
}

fn range(rng: &mut ChaCha8Rng, r: [f64; 2]) -> f64 {
    if r[1] > r[0] {
        rng.random_range(r[0]..r[1])
    } else {
        r[0]
    }
}

/// Splits `total` into `n` parts of at least `min` each, in random proportions.
fn split(rng: &mut ChaCha8Rng, total: f64, n: usize, min: f64) -> Vec<f64> {
    let spare = (total - min * n as f64).max(0.0);
    let weights: Vec<f64> = (0..n).map(|_| rng.random_range(0.3..1.0)).collect();
    let sum: f64 = weights.iter().sum();
    // Rounded to centimetres, the last part takes the rounding.
    let mut parts: Vec<f64> = weights
        .iter()
        .map(|w| ((min + spare * w / sum) * 100.0).round() / 100.0)
        .collect();
    let rest = total - parts.iter().take(n.saturating_sub(1)).sum::<f64>();
    if let Some(last) = parts.last_mut() {
        *last = rest;
    }
    parts
}

/// A door of width `width` centred at a random point of the shared stretch `[lo, hi]` of a wall
/// (keeping `margin` from both ends); `None` when the stretch is too short.
fn door_on(
    rng: &mut ChaCha8Rng,
    along_x: bool,
    line: f64,
    lo: f64,
    hi: f64,
    width: f64,
) -> Option<Door> {
    let margin = 0.35 + 0.5 * width;
    if hi - lo < 2.0 * margin {
        return None;
    }
    let c = (rng.random_range(lo + margin..hi - margin) * 100.0).round() / 100.0;
    Some(Door {
        at: if along_x { [c, line] } else { [line, c] },
        width,
    })
}

/// The building of `seed`.
///
/// Rooms get their own styles; a room's walls are periodic with probability
/// [`GenParams::periodic`] (a corridor: twice as likely), photographic with
/// [`GenParams::photographic`], else one of the four classic families. With probability
/// [`GenParams::look_alike`] two rooms that do not share a wall hang the same poster set (and,
/// half of the time, the same wall style too). Each session has a lighting of its own (gain
/// 0.75–1.25, contrast 0.8–1.2, gamma 0.8–1.25), the sensor noise and people standing at random
/// places.
///
/// Errors: invalid parameters ([`GenParams::check`]). Complexity O(rooms²).
pub fn generate(seed: u64, params: &GenParams) -> Result<GeneratedWorld> {
    params.check()?;
    let mut rng = ChaCha8Rng::seed_from_u64(mix64(seed ^ 0x6E4E_7A7E));
    let n_rooms = rng.random_range(params.rooms[0]..=params.rooms[1]);
    let [e0, e1] = params.extent;
    let corridor_layout =
        n_rooms >= 4 && rng.random_bool(0.7) || n_rooms == 3 && rng.random_bool(0.5);
    let mut rooms: Vec<Room> = Vec::new();
    let mut doors: Vec<Door> = Vec::new();
    let layout;
    let door_width = |rng: &mut ChaCha8Rng| (rng.random_range(0.9..1.2f64) * 100.0).round() / 100.0;
    if corridor_layout {
        let others = n_rooms - 1;
        let sides: u8 = if others >= 2 && rng.random_bool(0.65) {
            2
        } else {
            1
        };
        let north = others.div_ceil(usize::from(sides));
        let south = others - north;
        let min_w = 2.6;
        let lo = e0.max(min_w * north as f64).min(e1);
        let hi = e1.min(7.0 * north as f64).max(lo);
        let length = (range(&mut rng, [lo, hi]) * 10.0).round() / 10.0;
        let width = (range(&mut rng, [1.6, 2.6]) * 10.0).round() / 10.0;
        layout = Layout::Corridor { sides };
        rooms.push(Room {
            kind: RoomKind::Corridor,
            ..Room::new("corridor", [0.0, 0.0], [length, width], 0, 0)
        });
        for (side, count) in [(1.0f64, north), (-1.0, south)] {
            if count == 0 {
                continue;
            }
            let widths = split(&mut rng, length, count, min_w.min(length / count as f64));
            let mut x = 0.0;
            let mut prev_depth: Option<f64> = None;
            for (k, w) in widths.into_iter().enumerate() {
                let depth = (range(&mut rng, [3.0, 6.5]) * 10.0).round() / 10.0;
                let (y0, y1) = if side > 0.0 {
                    (width, width + depth)
                } else {
                    (-depth, 0.0)
                };
                let name = format!("room {}{}", if side > 0.0 { "N" } else { "S" }, k + 1);
                let idx = rooms.len();
                let x1 = if k + 1 == count { length } else { x + w };
                rooms.push(Room::new(&name, [x, y0], [x1, y1], idx as u32, idx as u32));
                let line = if side > 0.0 { width } else { 0.0 };
                let dw = door_width(&mut rng);
                if let Some(d) = door_on(&mut rng, true, line, x, x1, dw) {
                    doors.push(d);
                }
                // Sometimes a door to the neighbour on the same side.
                if let Some(pdepth) = prev_depth
                    && rng.random_bool(0.3)
                {
                    let shared = depth.min(pdepth);
                    let (lo, hi) = if side > 0.0 {
                        (width, width + shared)
                    } else {
                        (-shared, 0.0)
                    };
                    let dw = door_width(&mut rng);
                    if let Some(d) = door_on(&mut rng, false, x, lo, hi, dw) {
                        doors.push(d);
                    }
                }
                prev_depth = Some(depth);
                x = x1;
            }
        }
    } else {
        // A grid of rows × columns rooms with the requested count (or the nearest above).
        let (rows, cols) = (1..=3usize)
            .map(|r| (r, n_rooms.div_ceil(r)))
            .filter(|&(_, c)| c <= 6)
            .min_by_key(|&(r, c)| (r * c - n_rooms, c.abs_diff(r)))
            .unwrap_or((2, n_rooms.div_ceil(2)));
        let long = cols.max(rows) as f64;
        let lo = e0.max(3.0 * long).min(e1);
        let hi = e1.min(7.0 * long).max(lo);
        let along = (range(&mut rng, [lo, hi]) * 10.0).round() / 10.0;
        let across = (along * rows as f64 / cols as f64 * rng.random_range(0.8..1.25))
            .clamp(3.0 * rows as f64, (7.0 * rows as f64).min(e1));
        let (xs, ys) = (
            split(&mut rng, along, cols, 3.0),
            split(&mut rng, across, rows, 3.0),
        );
        layout = Layout::Hall {
            rows: rows as u8,
            columns: cols as u8,
        };
        let mut y = 0.0;
        let mut edges = Vec::new();
        for (r, h) in ys.iter().enumerate() {
            let mut x = 0.0;
            for (c, w) in xs.iter().enumerate() {
                if rooms.len() == n_rooms {
                    break;
                }
                let idx = rooms.len();
                rooms.push(Room::new(
                    &format!("room {}{}", (b'A' + r as u8) as char, c + 1),
                    [x, y],
                    [x + w, y + h],
                    idx as u32,
                    idx as u32,
                ));
                if c > 0 {
                    edges.push((idx - 1, idx));
                }
                if r > 0 && idx >= cols {
                    edges.push((idx - cols, idx));
                }
                x += w;
            }
            y += h;
        }
        // A random spanning tree of the grid adjacency, then each other adjacency with p = 0.3.
        edges.shuffle(&mut rng);
        let mut parent: Vec<usize> = (0..rooms.len()).collect();
        fn find(p: &mut [usize], mut x: usize) -> usize {
            while p[x] != x {
                p[x] = p[p[x]];
                x = p[x];
            }
            x
        }
        for (a, b) in edges {
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            let tree = ra != rb;
            if tree {
                parent[ra] = rb;
            }
            if tree || rng.random_bool(0.3) {
                let (p, q) = (&rooms[a], &rooms[b]);
                let dw = door_width(&mut rng);
                let d = if (p.max[0] - q.min[0]).abs() < 1e-9 {
                    door_on(
                        &mut rng,
                        false,
                        p.max[0],
                        p.min[1].max(q.min[1]),
                        p.max[1].min(q.max[1]),
                        dw,
                    )
                } else {
                    door_on(
                        &mut rng,
                        true,
                        p.max[1],
                        p.min[0].max(q.min[0]),
                        p.max[0].min(q.max[0]),
                        dw,
                    )
                };
                if let Some(d) = d {
                    doors.push(d);
                }
            }
        }
    }

    // Surfaces.
    let style_base = (mix64(seed) % 1_000_000) as u32 * 16;
    for (i, room) in rooms.iter_mut().enumerate() {
        room.style = style_base + i as u32;
        room.poster_set = style_base + i as u32;
        room.light = (rng.random_range(0.8..1.2f64) * 100.0).round() / 100.0;
        let corridor = room.kind == RoomKind::Corridor;
        let p_periodic = if corridor {
            (2.0 * params.periodic).min(1.0 - params.photographic)
        } else {
            params.periodic
        };
        let u: f64 = rng.random();
        room.wall = if u < p_periodic {
            Some(if rng.random_bool(0.6) {
                WallStyle::PeriodicBrick
            } else {
                WallStyle::Tiles
            })
        } else if u < p_periodic + params.photographic {
            Some(WallStyle::Photo)
        } else {
            None
        };
        room.floor = match rng.random_range(0..4u32) {
            0 => FloorStyle::PeriodicTiles,
            1 => FloorStyle::Checker,
            _ => FloorStyle::Mixed,
        };
    }
    // Fixtures: rows of windows on outer walls, closed doors along corridors.
    let plan0 = FloorPlan {
        name: String::new(),
        wall_height: 2.6,
        rooms: rooms.clone(),
        doors: doors.clone(),
        seed,
    };
    for (i, room) in rooms.iter_mut().enumerate() {
        let corridor = room.kind == RoomKind::Corridor;
        let p = if corridor {
            params.fixtures
        } else {
            0.5 * params.fixtures
        };
        for edge in Edge::ALL {
            if !rng.random_bool(p) {
                continue;
            }
            let outer = is_outer(&plan0, i, edge);
            let kind = if outer {
                FixtureKind::Window
            } else if corridor {
                FixtureKind::Door
            } else {
                continue;
            };
            let (width, z, spacing) = match kind {
                FixtureKind::Window => {
                    let w = range(&mut rng, [0.8, 1.3]);
                    (w, [0.9, 2.1], w + range(&mut rng, [0.5, 1.5]))
                }
                FixtureKind::Door => (0.9, [0.0, 2.05], range(&mut rng, [1.8, 3.0])),
            };
            room.fixtures.push(Fixture {
                kind,
                side: edge,
                spacing,
                width,
                z,
            });
        }
    }
    // Look-alike rooms: two rooms that share no wall hang the same poster set.
    let mut look_alike = Vec::new();
    if rng.random_bool(params.look_alike) {
        let mut cands = Vec::new();
        for a in 0..rooms.len() {
            for b in a + 1..rooms.len() {
                let ok = rooms[a].kind == RoomKind::Room
                    && rooms[b].kind == RoomKind::Room
                    && !touch(&rooms[a], &rooms[b]);
                if ok {
                    cands.push((a, b));
                }
            }
        }
        if let Some(&(a, b)) = cands.get(rng.random_range(0..cands.len().max(1))) {
            rooms[b].poster_set = rooms[a].poster_set;
            if rng.random_bool(0.5) {
                rooms[b].style = rooms[a].style;
                rooms[b].wall = rooms[a].wall;
                rooms[b].floor = rooms[a].floor;
            }
            look_alike.push((a, b));
        }
    }
    let plan = FloorPlan {
        name: format!("generated {seed}"),
        wall_height: (rng.random_range(2.5..3.2f64) * 10.0).round() / 10.0,
        rooms,
        doors,
        seed: mix64(seed ^ 0x5EED),
    };
    plan.check()?;
    let sessions = [0u64, 1].map(|s| {
        let mut r = ChaCha8Rng::seed_from_u64(mix64(seed ^ (0x5E55 + s)));
        let lighting = if s == 0 {
            Lighting {
                noise_sigma: params.noise_sigma,
                noise_seed: mix64(seed ^ 0xA0),
                ..Lighting::default()
            }
        } else {
            Lighting {
                gain: r.random_range(0.75..1.25),
                contrast: r.random_range(0.8..1.2),
                gamma: r.random_range(0.8..1.25),
                room_lights: true,
                noise_sigma: params.noise_sigma,
                noise_seed: mix64(seed ^ 0xA1),
            }
        };
        let n = r.random_range(params.people[0]..=params.people[1]);
        let people = (0..n)
            .filter_map(|k| {
                let room = plan.rooms.get(r.random_range(0..plan.rooms.len()))?;
                let m = 0.5;
                if room.max[0] - room.min[0] < 2.0 * m || room.max[1] - room.min[1] < 2.0 * m {
                    return None;
                }
                let x = r.random_range(room.min[0] + m..room.max[0] - m);
                let y = r.random_range(room.min[1] + m..room.max[1] - m);
                Some(Person::new([x, y], mix64(seed ^ (s << 32) ^ k as u64)))
            })
            .collect();
        Scene { people, lighting }
    });
    Ok(GeneratedWorld {
        plan,
        layout,
        look_alike,
        sessions,
    })
}

/// Whether rooms `a` and `b` share a stretch of wall.
fn touch(a: &Room, b: &Room) -> bool {
    let eps = 1e-6;
    let ox = a.min[0].max(b.min[0]) < a.max[0].min(b.max[0]) - eps;
    let oy = a.min[1].max(b.min[1]) < a.max[1].min(b.max[1]) - eps;
    let tx = (a.max[0] - b.min[0]).abs() < eps || (b.max[0] - a.min[0]).abs() < eps;
    let ty = (a.max[1] - b.min[1]).abs() < eps || (b.max[1] - a.min[1]).abs() < eps;
    (tx && oy) || (ty && ox)
}

/// Whether edge `edge` of room `i` is an outer wall of the building over its whole length.
fn is_outer(plan: &FloorPlan, i: usize, edge: Edge) -> bool {
    let r = &plan.rooms[i];
    let eps = 1e-6;
    plan.rooms.iter().enumerate().all(|(j, s)| {
        if j == i {
            return true;
        }
        let (line_r, line_s, lo_r, hi_r, lo_s, hi_s) = match edge {
            Edge::South => (r.min[1], s.max[1], r.min[0], r.max[0], s.min[0], s.max[0]),
            Edge::North => (r.max[1], s.min[1], r.min[0], r.max[0], s.min[0], s.max[0]),
            Edge::West => (r.min[0], s.max[0], r.min[1], r.max[1], s.min[1], s.max[1]),
            Edge::East => (r.max[0], s.min[0], r.min[1], r.max[1], s.min[1], s.max[1]),
        };
        !((line_r - line_s).abs() < eps && lo_r.max(lo_s) < hi_r.min(hi_s) - eps)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{World, WorldParams};

    #[test]
    fn many_seeds_give_valid_buildings_of_every_kind() {
        let params = GenParams::default();
        let (mut corridors, mut halls, mut alike, mut periodic, mut photo, mut fixtures) =
            (0, 0, 0, 0, 0, 0);
        for seed in 0..200 {
            let g = generate(seed, &params).unwrap();
            g.plan.check().unwrap();
            let n = g.plan.rooms.len();
            assert!((3..=12).contains(&n), "seed {seed}: {n} rooms");
            let (lo, hi) = g.plan.bounds();
            let long = (hi[0] - lo[0]).max(hi[1] - lo[1]);
            assert!(
                (4.0 - 1e-9..=30.0 + 1e-9).contains(&long),
                "seed {seed}: {long} m"
            );
            match g.layout {
                Layout::Corridor { .. } => corridors += 1,
                Layout::Hall { .. } => halls += 1,
            }
            for &(a, b) in &g.look_alike {
                assert!(a < b);
                assert_eq!(g.plan.rooms[a].poster_set, g.plan.rooms[b].poster_set);
                assert!(!touch(&g.plan.rooms[a], &g.plan.rooms[b]));
                alike += 1;
            }
            for r in &g.plan.rooms {
                match r.wall {
                    Some(WallStyle::PeriodicBrick | WallStyle::Tiles) => periodic += 1,
                    Some(WallStyle::Photo) => photo += 1,
                    _ => {}
                }
                fixtures += r.fixtures.len();
            }
            assert_ne!(g.sessions[0].lighting, g.sessions[1].lighting);
        }
        assert!(
            corridors > 50 && halls > 30,
            "{corridors} corridors, {halls} halls"
        );
        assert!(alike > 100, "{alike} look-alike pairs");
        assert!(periodic > 100 && photo > 50 && fixtures > 100);
    }

    #[test]
    fn the_same_seed_gives_the_same_building_and_another_seed_another() {
        let p = GenParams::default();
        assert_eq!(generate(3, &p).unwrap(), generate(3, &p).unwrap());
        assert_ne!(generate(3, &p).unwrap().plan, generate(4, &p).unwrap().plan);
    }

    #[test]
    fn generated_buildings_render() {
        let g = generate(11, &GenParams::default()).unwrap();
        let w = World::new(&g.plan, &WorldParams::default()).unwrap();
        let fixtures = w.posters().iter().filter(|p| p.fixture.is_some()).count();
        let want: usize = g.plan.rooms.iter().map(|r| r.fixtures.len()).sum();
        assert!(
            want == 0 || fixtures > 0,
            "{want} rows of fixtures placed none"
        );
    }

    #[test]
    fn bad_parameters_are_errors() {
        let bad = [
            GenParams {
                rooms: [2, 5],
                ..GenParams::default()
            },
            GenParams {
                rooms: [5, 4],
                ..GenParams::default()
            },
            GenParams {
                extent: [3.0, 10.0],
                ..GenParams::default()
            },
            GenParams {
                extent: [4.0, f64::NAN],
                ..GenParams::default()
            },
            GenParams {
                look_alike: 1.5,
                ..GenParams::default()
            },
            GenParams {
                periodic: 0.7,
                photographic: 0.5,
                ..GenParams::default()
            },
            GenParams {
                people: [3, 1],
                ..GenParams::default()
            },
            GenParams {
                noise_sigma: -1.0,
                ..GenParams::default()
            },
        ];
        for p in bad {
            assert!(generate(1, &p).is_err(), "{p:?}");
        }
    }
}
