//! The renderable world: a [`FloorPlan`] with its textures and posters, plus the scene state that
//! changes between renders (people, lighting).
//!
//! [`World::new`] checks the plan, builds one wall, floor and ceiling texture per room style
//! ([`crate::texture`]), and hangs posters on every room's walls: a few per wall, away from doors
//! and corners, at eye height. Picture `j` of poster set `s` is a function of `(plan seed, s, j)`
//! only, so rooms with the same [`Room::poster_set`](crate::floorplan::Room::poster_set) show the
//! same pictures, but each room shuffles them and places them on its own walls (seeded by the room
//! index): descriptors match between such rooms, but no consistent two-view geometry does.
//!
//! Each room edge is a wall except where a door opens it; doors are openings from the floor up to
//! [`WorldParams::door_height`], with a lintel above and dark frames around them.
//!
//! A [`Scene`] holds [`Person`]s (textured standing cylinders) and the [`Lighting`]: global gain,
//! contrast and gamma, the per-room light [`Room::light`](crate::floorplan::Room::light), and
//! optional sensor noise derived from a hash of `(seed, pixel)`.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use topomap_traits::{Error, Result};

use crate::floorplan::{FloorPlan, PLAN_EPS, Room};
use crate::texture::{
    FixtureKind, FloorStyle, POSTER_TEXELS, Texture, WallStyle, ceiling_texture, fixture_picture,
    floor_texture_of, hash3, poster_picture, wall_texture_of,
};

/// Parameters of a [`World`] (how textures and posters are laid out).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldParams {
    /// Texels per metre of the wall, floor and ceiling textures (their 256-texel tiles then cover
    /// `256 / texels_per_metre` metres). Default 128.
    pub texels_per_metre: f64,
    /// Mean length of free wall per poster, metres. Default 1.5.
    pub poster_spacing: f64,
    /// Range of poster widths, metres. Default `[0.5, 0.9]`.
    pub poster_width: [f64; 2],
    /// Range of poster aspect ratios (height / width). Default `[0.75, 1.35]`.
    pub poster_aspect: [f64; 2],
    /// Range of the height of poster centres above the floor, metres. Default `[1.15, 1.6]`.
    pub poster_centre_height: [f64; 2],
    /// Free wall kept next to corners and door frames, metres. Default 0.3.
    pub margin: f64,
    /// Height of door openings, metres (a lintel closes the wall above). Default 2.05.
    pub door_height: f64,
    /// Width of the dark door frames drawn on the wall around openings, metres. Default 0.08.
    pub door_frame_width: f64,
}

impl Default for WorldParams {
    fn default() -> Self {
        WorldParams {
            texels_per_metre: 128.0,
            poster_spacing: 1.5,
            poster_width: [0.5, 0.9],
            poster_aspect: [0.75, 1.35],
            poster_centre_height: [1.15, 1.6],
            margin: 0.3,
            door_height: 2.05,
            door_frame_width: 0.08,
        }
    }
}

impl WorldParams {
    /// Checks the parameters.
    ///
    /// Errors ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)): a value that is
    /// not finite, a non-positive density, spacing or size, a range with `min > max`, negative
    /// margins or frame width, a non-positive door height.
    pub fn check(&self) -> Result<()> {
        let pos = [
            ("texels_per_metre", self.texels_per_metre),
            ("poster_spacing", self.poster_spacing),
            ("poster_width[0]", self.poster_width[0]),
            ("poster_aspect[0]", self.poster_aspect[0]),
            ("door_height", self.door_height),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(format!(
                    "{name} must be finite and > 0, got {v}"
                )));
            }
        }
        let nonneg = [
            ("poster_centre_height[0]", self.poster_centre_height[0]),
            ("margin", self.margin),
            ("door_frame_width", self.door_frame_width),
        ];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(format!(
                    "{name} must be finite and ≥ 0, got {v}"
                )));
            }
        }
        let ranges = [
            ("poster_width", self.poster_width),
            ("poster_aspect", self.poster_aspect),
            ("poster_centre_height", self.poster_centre_height),
        ];
        for (name, r) in ranges {
            if !(r[1].is_finite() && r[1] >= r[0]) {
                return Err(Error::invalid(format!(
                    "{name} must be a range [min, max] with min ≤ max, got {r:?}"
                )));
            }
        }
        Ok(())
    }
}

/// One of the four edges of a rectangular room.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Edge {
    /// `y = min.y`.
    South,
    /// `y = max.y`.
    North,
    /// `x = min.x`.
    West,
    /// `x = max.x`.
    East,
}

impl Edge {
    /// The four edges in index order.
    pub const ALL: [Edge; 4] = [Edge::South, Edge::North, Edge::West, Edge::East];

    /// Index 0..4 in [`Edge::ALL`].
    pub fn index(self) -> usize {
        match self {
            Edge::South => 0,
            Edge::North => 1,
            Edge::West => 2,
            Edge::East => 3,
        }
    }

    /// Length of this edge of `room`, metres.
    pub fn length(self, room: &Room) -> f64 {
        match self {
            Edge::South | Edge::North => room.max[0] - room.min[0],
            Edge::West | Edge::East => room.max[1] - room.min[1],
        }
    }

    /// The wall coordinate of `p` on this edge of `room`: metres along the edge, increasing to the
    /// right of a viewer inside the room facing the wall (so pictures are not mirrored).
    pub fn u_of(self, room: &Room, p: [f64; 2]) -> f64 {
        match self {
            Edge::South => room.max[0] - p[0],
            Edge::North => p[0] - room.min[0],
            Edge::West => p[1] - room.min[1],
            Edge::East => room.max[1] - p[1],
        }
    }

    /// The point of this edge of `room` at wall coordinate `u` (inverse of [`u_of`](Self::u_of)).
    pub fn point_at(self, room: &Room, u: f64) -> [f64; 2] {
        match self {
            Edge::South => [room.max[0] - u, room.min[1]],
            Edge::North => [room.min[0] + u, room.max[1]],
            Edge::West => [room.min[0], room.min[1] + u],
            Edge::East => [room.max[0], room.max[1] - u],
        }
    }

    /// Unit normal of the wall pointing into the room.
    pub fn inward_normal(self) -> [f64; 2] {
        match self {
            Edge::South => [0.0, 1.0],
            Edge::North => [0.0, -1.0],
            Edge::West => [1.0, 0.0],
            Edge::East => [-1.0, 0.0],
        }
    }
}

/// A door opening on one edge of a room: wall coordinates `lo..hi` lead into room `to`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Opening {
    pub(crate) lo: f64,
    pub(crate) hi: f64,
    pub(crate) to: usize,
}

/// Render-ready geometry of one room.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RoomGeom {
    pub(crate) min: [f64; 2],
    pub(crate) max: [f64; 2],
    /// Per edge (index of [`Edge`]): openings sorted by `lo`.
    pub(crate) openings: [Vec<Opening>; 4],
    /// Per edge: indices into `World::posters`.
    pub(crate) posters: [Vec<usize>; 4],
    pub(crate) wall: usize,
    /// Per edge: where along the wall texture (metres) the edge's wall coordinate 0 falls, so that
    /// opposite walls of a room show different parts of its texture (with one offset the room
    /// would look the same turned by 180° about its centre).
    pub(crate) wall_offset: [f64; 4],
    pub(crate) floor: usize,
    pub(crate) ceiling: usize,
    pub(crate) light: f32,
}

/// A poster hanging on a wall.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacedPoster {
    /// The room whose wall it hangs on.
    pub room: usize,
    /// Which wall of the room.
    pub edge: Edge,
    /// Wall coordinates (see [`Edge::u_of`]) of its left and right edges, metres.
    pub u: [f64; 2],
    /// Heights of its bottom and top edges, metres.
    pub z: [f64; 2],
    /// Its poster set ([`FIXTURE_SET`] for a fixture).
    pub set: u32,
    /// Its picture index within the set (the kind's index for a fixture).
    pub picture: u32,
    /// The fixture it is, when it is one of a row of identical windows or doors
    /// ([`Room::fixtures`](crate::floorplan::Room::fixtures)) rather than a poster.
    pub fixture: Option<FixtureKind>,
    /// Index of its texture in the world.
    pub(crate) texture: usize,
}

/// The [`PlacedPoster::set`] of fixtures (no room's poster set).
pub const FIXTURE_SET: u32 = u32::MAX;

impl PlacedPoster {
    /// The world position `[x, y, z]` of its centre.
    pub fn centre(&self, plan: &FloorPlan) -> Option<[f64; 3]> {
        let room = plan.rooms.get(self.room)?;
        let p = self.edge.point_at(room, 0.5 * (self.u[0] + self.u[1]));
        Some([p[0], p[1], 0.5 * (self.z[0] + self.z[1])])
    }

    /// Width in metres.
    pub fn width(&self) -> f64 {
        self.u[1] - self.u[0]
    }
}

/// A person standing in the building: a textured vertical cylinder from the floor up to `height`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Person {
    /// Position `[x, y]` of the axis, metres.
    pub position: [f64; 2],
    /// Radius, metres (about 0.2–0.3).
    pub radius: f64,
    /// Height, metres (about 1.6–1.9).
    pub height: f64,
    /// Seed of the clothing texture.
    pub seed: u64,
}

impl Person {
    /// A person of typical size (radius 0.25 m, height 1.75 m) at `position`.
    pub fn new(position: [f64; 2], seed: u64) -> Person {
        Person {
            position,
            radius: 0.25,
            height: 1.75,
            seed,
        }
    }

    /// Checks the values: finite, positive radius and height.
    ///
    /// Errors: [`NonFinite`](topomap_traits::ErrorKind::NonFinite) or
    /// [`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter).
    pub fn check(&self) -> Result<()> {
        let v = [self.position[0], self.position[1], self.radius, self.height];
        if v.iter().any(|x| !x.is_finite()) {
            return Err(Error::non_finite(format!(
                "person {self:?} has a non-finite value"
            )));
        }
        if !(self.radius > 0.0 && self.height > 0.0) {
            return Err(Error::invalid(format!(
                "person radius {} and height {} must be > 0",
                self.radius, self.height
            )));
        }
        Ok(())
    }
}

/// Lighting and sensor model, applied per pixel after the scene's surface intensities.
///
/// `v = albedo · gain · light(room)`, then `v ← 0.5 + contrast · (v − 0.5)`, clamped to `[0, 1]`,
/// `v ← v^gamma`, plus noise of standard deviation `noise_sigma` (a sum of four hashed uniforms
/// of `(noise_seed, pixel)`), clamped again.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Global gain. Default 1.
    pub gain: f64,
    /// Contrast around mid-grey. Default 1.
    pub contrast: f64,
    /// Gamma applied after the contrast. Default 1.
    pub gamma: f64,
    /// Whether each room's [`Room::light`](crate::floorplan::Room::light) scales its surfaces.
    /// Default true.
    pub room_lights: bool,
    /// Standard deviation of the sensor noise (intensity units). Default 0.
    pub noise_sigma: f64,
    /// Seed of the sensor noise. Default 0.
    pub noise_seed: u64,
}

impl Default for Lighting {
    fn default() -> Self {
        Lighting {
            gain: 1.0,
            contrast: 1.0,
            gamma: 1.0,
            room_lights: true,
            noise_sigma: 0.0,
            noise_seed: 0,
        }
    }
}

impl Lighting {
    /// Checks the values.
    ///
    /// Errors: [`NonFinite`](topomap_traits::ErrorKind::NonFinite) for a non-finite value,
    /// [`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter) for a negative gain,
    /// contrast or noise, or a non-positive gamma.
    pub fn check(&self) -> Result<()> {
        let v = [self.gain, self.contrast, self.gamma, self.noise_sigma];
        if v.iter().any(|x| !x.is_finite()) {
            return Err(Error::non_finite(format!(
                "lighting {self:?} has a non-finite value"
            )));
        }
        if self.gain < 0.0 || self.contrast < 0.0 || self.noise_sigma < 0.0 || self.gamma <= 0.0 {
            return Err(Error::invalid(format!(
                "lighting needs gain, contrast, noise ≥ 0 and gamma > 0, got {self:?}"
            )));
        }
        Ok(())
    }
}

/// What changes between renders of the same world: people and lighting.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scene {
    /// People standing in the building.
    pub people: Vec<Person>,
    /// Lighting and sensor noise.
    pub lighting: Lighting,
}

impl Scene {
    /// Checks every person and the lighting.
    ///
    /// Errors: as [`Person::check`] (naming the person's index) and [`Lighting::check`].
    pub fn check(&self) -> Result<()> {
        for (i, p) in self.people.iter().enumerate() {
            p.check().map_err(|e| {
                Error::new(
                    topomap_traits::HasErrorKind::kind(&e),
                    format!("person {i}: {e}"),
                )
            })?;
        }
        self.lighting.check()
    }
}

/// A floor plan made renderable: textures, posters and per-room geometry.
#[derive(Debug, Clone)]
pub struct World {
    pub(crate) plan: FloorPlan,
    pub(crate) params: WorldParams,
    pub(crate) rooms: Vec<RoomGeom>,
    pub(crate) textures: Vec<Texture>,
    pub(crate) posters: Vec<PlacedPoster>,
    pub(crate) rays: crate::render::RayCache,
}

impl World {
    /// Builds the world of `plan`.
    ///
    /// Textures: one wall, floor and ceiling texture per distinct [`Room::style`]; one picture per
    /// distinct `(poster set, index)` hung anywhere. Posters: on each free stretch of wall (the room
    /// edge minus door openings, minus [`WorldParams::margin`] at both ends),
    /// `round(length / poster_spacing · U(0.7, 1.3))` posters in equal slots with seeded widths,
    /// heights and offsets; each room then assigns the pictures `0..n` of its set in a
    /// room-seeded random order.
    ///
    /// Errors: whatever [`FloorPlan::check`] and [`WorldParams::check`] report. Complexity:
    /// O(textures · 256²) (parallel over textures; about a second for the office on one core).
    ///
    /// ```
    /// use topomap_sim::{floorplan::FloorPlan, world::{World, WorldParams}};
    /// let world = World::new(&FloorPlan::office(), &WorldParams::default())?;
    /// assert!(world.posters().len() > 40);
    /// # Ok::<(), topomap_traits::Error>(())
    /// ```
    pub fn new(plan: &FloorPlan, params: &WorldParams) -> Result<World> {
        plan.check()?;
        params.check()?;
        // Openings per room edge from the doors.
        let mut openings: Vec<[Vec<Opening>; 4]> =
            plan.rooms.iter().map(|_| Default::default()).collect();
        for k in 0..plan.doors.len() {
            let Some((a, b)) = plan.door_rooms(k) else {
                return Err(Error::invalid(format!("door {k} does not join two rooms")));
            };
            let door = &plan.doors[k];
            for (r, other) in [(a, b), (b, a)] {
                let room = &plan.rooms[r];
                let Some(edge) = edge_of(room, door.at) else {
                    return Err(Error::invalid(format!(
                        "door {k} does not lie on an edge of room {r} ({})",
                        room.name
                    )));
                };
                let u = edge.u_of(room, door.at);
                openings[r][edge.index()].push(Opening {
                    lo: u - 0.5 * door.width,
                    hi: u + 0.5 * door.width,
                    to: other,
                });
            }
        }
        for o in &mut openings {
            for e in o.iter_mut() {
                e.sort_by(|a, b| a.lo.total_cmp(&b.lo));
            }
        }

        // Texture jobs: walls, floors and ceilings per style (and family), then pictures.
        let wall_key = |r: &Room| (r.style, r.wall.unwrap_or(WallStyle::of(r.style)));
        let floor_key = |r: &Room| (r.style, r.floor);
        let mut wall_keys: Vec<(u32, WallStyle)> = plan.rooms.iter().map(wall_key).collect();
        dedup_keys(&mut wall_keys);
        let mut floor_keys: Vec<(u32, FloorStyle)> = plan.rooms.iter().map(floor_key).collect();
        dedup_keys(&mut floor_keys);
        let mut styles: Vec<u32> = plan.rooms.iter().map(|r| r.style).collect();
        dedup_keys(&mut styles);

        // Poster placement.
        let mut posters: Vec<PlacedPoster> = Vec::new();
        let mut room_posters: Vec<[Vec<usize>; 4]> =
            plan.rooms.iter().map(|_| Default::default()).collect();
        let mut pictures: Vec<Picture> = Vec::new();
        let n_surface = wall_keys.len() + floor_keys.len() + styles.len();
        let mut picture_texture = |key: Picture| {
            let idx = match pictures.iter().position(|&q| q == key) {
                Some(i) => i,
                None => {
                    pictures.push(key);
                    pictures.len() - 1
                }
            };
            n_surface + idx
        };
        for (r, room) in plan.rooms.iter().enumerate() {
            let first = posters.len();
            for edge in Edge::ALL {
                if room.fixtures.iter().any(|f| f.side == edge) {
                    continue; // a wall with fixtures hangs no posters
                }
                let mut rng = ChaCha8Rng::seed_from_u64(hash3(
                    plan.seed,
                    0x905_7E7 + r as u64,
                    edge.index() as u64,
                ));
                for (a, b) in free_stretches(edge.length(room), &openings[r][edge.index()]) {
                    let (a, b) = (a + params.margin, b - params.margin);
                    let l = b - a;
                    if l < params.poster_width[0] {
                        continue;
                    }
                    let k = (l / params.poster_spacing * rng.random_range(0.7..1.3))
                        .round()
                        .max(1.0) as usize;
                    let slot = l / k as f64;
                    for i in 0..k {
                        let wmax = params.poster_width[1].min(slot - 0.1);
                        if wmax < params.poster_width[0] {
                            continue;
                        }
                        let w = lerp(params.poster_width[0], wmax, rng.random());
                        let aspect = lerp(
                            params.poster_aspect[0],
                            params.poster_aspect[1],
                            rng.random(),
                        );
                        let h = w * aspect;
                        let zc = lerp(
                            params.poster_centre_height[0],
                            params.poster_centre_height[1],
                            rng.random(),
                        );
                        let z0 = (zc - 0.5 * h).max(0.05);
                        let z1 = (z0 + h).min(plan.wall_height - 0.05);
                        if z1 - z0 < 0.1 {
                            continue;
                        }
                        let u0 = a + i as f64 * slot + (slot - w) * rng.random::<f64>();
                        posters.push(PlacedPoster {
                            room: r,
                            edge,
                            u: [u0, u0 + w],
                            z: [z0, z1],
                            set: room.poster_set,
                            picture: 0,
                            fixture: None,
                            texture: 0,
                        });
                        room_posters[r][edge.index()].push(posters.len() - 1);
                    }
                }
            }
            // Pictures 0..n of the set, in a room-seeded order.
            let n = posters.len() - first;
            let mut order: Vec<u32> = (0..n as u32).collect();
            order.shuffle(&mut ChaCha8Rng::seed_from_u64(hash3(
                plan.seed, 0x5_4FF1E, r as u64,
            )));
            for (p, pic) in posters[first..].iter_mut().zip(order) {
                p.picture = pic;
                p.texture = picture_texture(Picture::Poster(p.set, pic));
            }
            // Fixtures: evenly spaced rows on their walls' free stretches.
            for (k, f) in room.fixtures.iter().enumerate() {
                check_fixture(f).map_err(|m| {
                    Error::invalid(format!("room {r} ({}), fixture {k}: {m}", room.name))
                })?;
                let edge = f.side;
                let texture = picture_texture(Picture::Fixture(f.kind));
                let z = [f.z[0].max(0.0), f.z[1].min(plan.wall_height)];
                for (a, b) in free_stretches(edge.length(room), &openings[r][edge.index()]) {
                    let (a, b) = (a + params.margin, b - params.margin);
                    if b - a < f.width {
                        continue;
                    }
                    let count = ((b - a - f.width) / f.spacing + 1e-9).floor() as usize + 1;
                    let total = (count - 1) as f64 * f.spacing + f.width;
                    let start = a + 0.5 * (b - a - total);
                    for i in 0..count {
                        let u0 = start + i as f64 * f.spacing;
                        posters.push(PlacedPoster {
                            room: r,
                            edge,
                            u: [u0, u0 + f.width],
                            z,
                            set: FIXTURE_SET,
                            picture: f.kind as u32,
                            fixture: Some(f.kind),
                            texture,
                        });
                        room_posters[r][edge.index()].push(posters.len() - 1);
                    }
                }
            }
        }

        enum Job {
            Wall(u32, WallStyle),
            Floor(u32, FloorStyle),
            Ceiling(u32),
            Picture(Picture),
        }
        let jobs: Vec<Job> = wall_keys
            .iter()
            .map(|&(s, f)| Job::Wall(s, f))
            .chain(floor_keys.iter().map(|&(s, f)| Job::Floor(s, f)))
            .chain(styles.iter().map(|&s| Job::Ceiling(s)))
            .chain(pictures.iter().map(|&p| Job::Picture(p)))
            .collect();
        let textures: Vec<Texture> = jobs
            .par_iter()
            .map(|j| match *j {
                Job::Wall(s, f) => wall_texture_of(plan.seed, s, f),
                Job::Floor(s, f) => floor_texture_of(plan.seed, s, f),
                Job::Ceiling(s) => ceiling_texture(plan.seed, s),
                Job::Picture(Picture::Poster(s, p)) => poster_picture(plan.seed, s, p),
                Job::Picture(Picture::Fixture(k)) => fixture_picture(plan.seed, k),
            })
            .collect::<Result<_>>()?;

        let (nw, nf) = (wall_keys.len(), floor_keys.len());
        let rooms = plan
            .rooms
            .iter()
            .zip(openings)
            .zip(room_posters)
            .enumerate()
            .map(|(ri, ((room, openings), posters))| {
                let span = crate::texture::WALL_TEXELS.0 as f64 / params.texels_per_metre;
                let wall_offset = [0u64, 1, 2, 3].map(|e| {
                    f64::from(crate::texture::unit_hash(hash3(
                        plan.seed ^ 0x0FF5,
                        ri as u64,
                        e,
                    ))) * span
                });
                RoomGeom {
                    min: room.min,
                    max: room.max,
                    openings,
                    posters,
                    wall: index_of(&wall_keys, wall_key(room)),
                    wall_offset,
                    floor: nw + index_of(&floor_keys, floor_key(room)),
                    ceiling: nw + nf + index_of(&styles, room.style),
                    light: room.light as f32,
                }
            })
            .collect();
        Ok(World {
            plan: plan.clone(),
            params: *params,
            rooms,
            textures,
            posters,
            rays: Default::default(),
        })
    }

    /// The floor plan.
    pub fn plan(&self) -> &FloorPlan {
        &self.plan
    }

    /// The parameters the world was built with.
    pub fn params(&self) -> &WorldParams {
        &self.params
    }

    /// Every poster, room by room.
    pub fn posters(&self) -> &[PlacedPoster] {
        &self.posters
    }

    /// Texels per metre of poster `index` (horizontal, vertical).
    pub(crate) fn poster_density(&self, p: &PlacedPoster) -> (f64, f64) {
        let t = POSTER_TEXELS as f64;
        (
            t / (p.u[1] - p.u[0]).max(1e-9),
            t / (p.z[1] - p.z[0]).max(1e-9),
        )
    }
}

/// A picture hung on walls: picture `j` of poster set `s`, or the one picture of a fixture kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Picture {
    Poster(u32, u32),
    Fixture(FixtureKind),
}

/// The position of `key` in `keys` (0 when absent, which the callers rule out).
fn index_of<T: PartialEq>(keys: &[T], key: T) -> usize {
    keys.iter().position(|q| *q == key).unwrap_or(0)
}

/// Sorts and deduplicates texture keys.
fn dedup_keys<T: Ord>(keys: &mut Vec<T>) {
    keys.sort_unstable();
    keys.dedup();
}

/// The stretches `(start, end)` of a wall of length `len` between its `openings` (sorted by `lo`).
fn free_stretches(len: f64, openings: &[Opening]) -> Vec<(f64, f64)> {
    let mut free = Vec::with_capacity(openings.len() + 1);
    let mut start = 0.0;
    for o in openings {
        free.push((start, o.lo));
        start = o.hi;
    }
    free.push((start, len));
    free
}

/// Why a fixture cannot be placed, if it cannot.
fn check_fixture(f: &crate::floorplan::Fixture) -> std::result::Result<(), String> {
    let ok = |v: f64| v.is_finite() && v > 0.0;
    if !(ok(f.width) && ok(f.spacing) && f.spacing >= f.width) {
        return Err(format!(
            "width {} and spacing {} must be positive with spacing ≥ width",
            f.width, f.spacing
        ));
    }
    if !(f.z[0].is_finite() && f.z[1].is_finite() && f.z[1] - f.z[0] > 0.05) {
        return Err(format!(
            "heights {:?} must be a range of at least 5 cm",
            f.z
        ));
    }
    Ok(())
}

fn lerp(a: f64, b: f64, t: f64) -> f64 {
    a + (b - a) * t
}

/// The edge of `room` on which `p` lies.
fn edge_of(room: &Room, p: [f64; 2]) -> Option<Edge> {
    let eps = 10.0 * PLAN_EPS;
    if (p[1] - room.min[1]).abs() <= eps {
        Some(Edge::South)
    } else if (p[1] - room.max[1]).abs() <= eps {
        Some(Edge::North)
    } else if (p[0] - room.min[0]).abs() <= eps {
        Some(Edge::West)
    } else if (p[0] - room.max[0]).abs() <= eps {
        Some(Edge::East)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn posters_avoid_doors_and_corners_and_shared_sets_share_pictures() {
        let plan = FloorPlan::office();
        let w = World::new(&plan, &WorldParams::default()).unwrap();
        for p in w.posters() {
            let len = p.edge.length(&plan.rooms[p.room]);
            assert!(p.u[0] >= 0.3 - 1e-9 && p.u[1] <= len - 0.3 + 1e-9, "{p:?}");
            for o in &w.rooms[p.room].openings[p.edge.index()] {
                assert!(
                    p.u[1] <= o.lo - 0.3 + 1e-9 || p.u[0] >= o.hi + 0.3 - 1e-9,
                    "{p:?}"
                );
            }
            assert!(p.z[0] > 0.0 && p.z[1] < plan.wall_height);
        }
        let pics = |r: usize| {
            let mut v: Vec<(u32, u32)> = w
                .posters()
                .iter()
                .filter(|p| p.room == r)
                .map(|p| (p.set, p.picture))
                .collect();
            v.sort_unstable();
            v
        };
        let (n1, s3, n2) = (pics(1), pics(6), pics(2));
        assert!(n1.len() >= 6, "{}", n1.len());
        let shared = n1.iter().filter(|x| s3.contains(x)).count();
        assert!(shared >= n1.len().min(s3.len()) - 1, "{shared}");
        assert!(n2.iter().all(|x| !n1.contains(x)));
        // Positions differ between the two rooms (in room coordinates).
        let pos = |r: usize| -> Vec<(usize, i64)> {
            w.posters()
                .iter()
                .filter(|p| p.room == r)
                .map(|p| (p.edge.index(), (p.u[0] * 100.0) as i64))
                .collect()
        };
        assert_ne!(pos(1), pos(6));
    }

    #[test]
    fn bad_parameters_are_errors() {
        let plan = FloorPlan::office();
        let p = WorldParams {
            poster_width: [0.9, 0.5],
            ..WorldParams::default()
        };
        assert!(World::new(&plan, &p).is_err());
        let p = WorldParams {
            texels_per_metre: f64::NAN,
            ..WorldParams::default()
        };
        assert!(World::new(&plan, &p).is_err());
        let mut bad = plan.clone();
        bad.rooms.clear();
        assert!(World::new(&bad, &WorldParams::default()).is_err());
        let s = Scene {
            people: vec![Person::new([f64::NAN, 0.0], 1)],
            ..Scene::default()
        };
        assert!(s.check().unwrap_err().to_string().contains("person 0"));
    }
}
