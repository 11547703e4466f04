//! Ray-cast rendering of a [`World`] into grey images from any pose and any
//! [`CameraModel`].
//!
//! Method: a 2-D cast through the rooms as cells with portals. A ray leaves the current rectangular
//! room through one edge (slab test); if it leaves through a door opening below the door height it
//! continues in the room behind, otherwise it hits that wall (a poster on it, a door frame, the
//! lintel above a door). The ray's height at the exit decides floor / wall / ceiling, so each ray
//! costs O(rooms crossed) with no acceleration structure. People are vertical cylinders (with a top
//! cap) tested against every ray.
//!
//! Anti-aliasing: textures are sampled trilinearly with the level of detail
//! `log2(distance · α · texels_per_metre / √|cos incidence|)` (`α` = angular size of a sample: the
//! camera's [`angular_resolution`](CameraModel::angular_resolution), divided by the supersampling
//! factor for sub-samples), the geometric mean of the footprint's two axes. Mip-mapping cannot
//! filter geometric edges, so [`World::render`] works in two passes: (1) the centre ray of every
//! pixel (its bearing table is cached per camera), which also gives the ground-truth depth and
//! surface; (2) the pixels whose centre ray hits a different [`Surface`] than one of their four
//! neighbours (poster borders, corners, door frames, the floor line, people) are re-rendered with
//! `supersample × supersample` rays and averaged ([`RenderParams::adaptive`]; all pixels when it is
//! off). Measured on the office with the default 1024×256 panorama on one core: centre rays only
//! ≈ 28 ms, adaptive 2×2 ≈ 36 ms, full 2×2 ≈ 145 ms, with the same SIFT feature counts and
//! matching results within a few percent.
//!
//! Output intensities are in `[0, 1]`. Rows are rendered in parallel with rayon; each pixel is a
//! pure function of its inputs, so the image is bit-identical for any thread count.

use std::f64::consts::TAU;
use std::sync::{Arc, Mutex};

use nalgebra::{Matrix3, Point2, Vector3};
use rayon::prelude::*;
use topomap_geometry::camera::{Cylindrical, CylindricalParams};
use topomap_traits::{CameraModel, Error, GrayImage, Result};

use crate::pose::Pose2;
use crate::texture::{Texture, fast_log2, hash3, person_texture};
use crate::world::{Edge, Person, Scene, World};

/// Default camera height above the floor, metres.
pub const DEFAULT_CAMERA_HEIGHT: f64 = 1.2;
/// The camera must be at least this far (metres) from every wall and inside no person.
pub const MIN_WALL_CLEARANCE: f64 = 1e-3;

/// Width of [`default_panorama`], pixels.
pub const PANORAMA_WIDTH: u32 = 1024;
/// Height of [`default_panorama`], pixels.
pub const PANORAMA_HEIGHT: u32 = 256;

/// The default panorama camera: a 1024×256 cylindrical panorama with square pixels at the
/// horizon (`focal_v = 1024 / 2π ≈ 163`, ±38° of elevation), horizon at the middle row.
///
/// Errors: none in practice (the parameters are valid constants); the `Result` only carries
/// [`Cylindrical::new`]'s signature.
pub fn default_panorama() -> Result<Cylindrical> {
    let p = CylindricalParams::new(
        PANORAMA_WIDTH,
        PANORAMA_HEIGHT,
        f64::from(PANORAMA_WIDTH) / TAU,
    );
    Ok(Cylindrical::new(p)?)
}

/// The camera spec (`cylindrical:f=…,cy=…,u0=…`) that describes `camera`, for building a map of
/// its renders.
pub fn cylindrical_spec(camera: &Cylindrical) -> topomap_geometry::camera_spec::CameraSpec {
    let cp = camera.params();
    topomap_geometry::camera_spec::CameraSpec::Cylindrical {
        f: cp.focal_v,
        cy: Some(cp.cy),
        u0: -cp.azimuth_offset * f64::from(cp.width) / TAU,
    }
}

/// Parameters of [`World::render`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderParams {
    /// Samples per pixel along each axis (`n × n` per pixel). Default 2.
    pub supersample: u32,
    /// Camera height above the floor, metres. Default [`DEFAULT_CAMERA_HEIGHT`].
    pub camera_height: f64,
    /// Supersample only the pixels at geometric edges: those whose centre ray hits a different
    /// [`Surface`] than one of its four neighbours' (poster borders, corners, door frames, the
    /// floor line, people); the others take their centre ray, whose texture lookup is already
    /// filtered by the mip-maps. `false` supersamples every pixel. Default true.
    pub adaptive: bool,
    /// Also return the depth and surface of each pixel's centre ray. Default false.
    pub ground_truth: bool,
}

/// Value, depth, surface and world point of one pixel's centre ray.
type CentreHit = (f32, f32, Surface, [f32; 3]);

impl Default for RenderParams {
    fn default() -> Self {
        RenderParams {
            supersample: 2,
            camera_height: DEFAULT_CAMERA_HEIGHT,
            adaptive: true,
            ground_truth: false,
        }
    }
}

/// What a ray hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Surface {
    /// A plain wall of `room`, on its `edge`.
    Wall {
        /// The room the wall faces.
        room: usize,
        /// Which wall.
        edge: Edge,
    },
    /// Poster `index` of [`World::posters`].
    Poster {
        /// Index into [`World::posters`].
        index: usize,
    },
    /// A door frame or the lintel above a door, seen from `room`.
    DoorFrame {
        /// The room it is seen from.
        room: usize,
    },
    /// The floor of `room`.
    Floor {
        /// The room.
        room: usize,
    },
    /// The ceiling of `room`.
    Ceiling {
        /// The room.
        room: usize,
    },
    /// Person `index` of the scene.
    Person {
        /// Index into [`Scene::people`].
        index: usize,
    },
    /// Nothing (a ray that left the building through a gap; does not happen in checked plans).
    Nothing,
}

/// A ray's first hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance from the ray origin, metres.
    pub distance: f64,
    /// The hit point `[x, y, z]` in the world.
    pub point: [f64; 3],
    /// What was hit.
    pub surface: Surface,
}

/// A rendered view with its ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// The image (wraps horizontally when the camera does).
    pub image: GrayImage,
    /// The pose it was rendered from.
    pub pose: Pose2,
    /// The room the camera is in ([`FloorPlan::room_at`](crate::floorplan::FloorPlan::room_at)).
    pub room: Option<usize>,
    /// Distance (metres) along each pixel's centre ray to its first hit, row-major; with
    /// [`RenderParams::ground_truth`].
    pub depth: Option<Vec<f32>>,
    /// What each pixel's centre ray hits, row-major; with [`RenderParams::ground_truth`].
    pub surfaces: Option<Vec<Surface>>,
    /// Where each pixel's centre ray hits, `[x, y, z]` in the world (metres), row-major; with
    /// [`RenderParams::ground_truth`]. See [`crate::covis`] for what two views share.
    pub points: Option<Vec<[f32; 3]>>,
}

/// A person prepared for rendering.
struct PersonR {
    p: Person,
    tex: Texture,
    light: f32,
}

/// The shading of one sample.
struct Shade {
    value: f32,
    hit: Hit,
}

impl World {
    /// Renders the view from `pose` (camera `params.camera_height` above the floor, looking along
    /// `pose.theta`) through `camera`, with the people and lighting of `scene`.
    ///
    /// Errors: [`NonFinite`](topomap_traits::ErrorKind::NonFinite) for a non-finite pose;
    /// [`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter) for a pose outside the
    /// building, within [`MIN_WALL_CLEARANCE`] of a wall or inside a person, a camera height not
    /// strictly between floor and ceiling, `supersample` 0 or above 16, and whatever
    /// [`Scene::check`] or the camera reports. Complexity O(w·h·n²·(rooms crossed + people)).
    ///
    /// ```
    /// use topomap_sim::{floorplan::FloorPlan, pose::Pose2, render::{RenderParams, default_panorama},
    ///     world::{Scene, World, WorldParams}};
    /// let world = World::new(&FloorPlan::office(), &WorldParams::default())?;
    /// let view = world.render(&Pose2::new(3.0, 4.5, 0.0), &default_panorama()?, &Scene::default(),
    ///     &RenderParams::default())?;
    /// assert_eq!((view.image.width(), view.image.height()), (1024, 256));
    /// assert_eq!(view.room, Some(1));
    /// # Ok::<(), topomap_traits::Error>(())
    /// ```
    pub fn render(
        &self,
        pose: &Pose2,
        camera: &dyn CameraModel,
        scene: &Scene,
        params: &RenderParams,
    ) -> Result<View> {
        if !(1..=16).contains(&params.supersample) {
            return Err(Error::invalid(format!(
                "supersample must be in 1..=16, got {}",
                params.supersample
            )));
        }
        let h = params.camera_height;
        let start = self.start_room(pose, h, scene)?;
        let people = self.prepare_people(scene)?;
        let (w, ht) = (camera.width() as usize, camera.height() as usize);
        let n = params.supersample as usize;
        let res = camera.angular_resolution();
        if !(res.is_finite() && res > 0.0) {
            return Err(Error::invalid(format!(
                "camera angular resolution {res} is not positive"
            )));
        }
        let rays = self.centre_rays(camera)?;
        let r: Matrix3<f64> = *pose.camera_to_world().matrix();
        let o = [pose.x, pose.y, h];
        let light = scene.lighting;
        let room_lights = light.room_lights;
        // Pass 1: the centre ray of every pixel (value, depth, surface).
        let first: Vec<Vec<CentreHit>> = (0..ht)
            .into_par_iter()
            .map(|row| {
                (0..w)
                    .map(|col| {
                        let b = rays.get(row * w + col).copied().unwrap_or([0.0, 0.0, 1.0]);
                        let d = r * Vector3::from(b);
                        let s = self.cast(start, o, [d.x, d.y, d.z], &people, res, room_lights);
                        let p = s.hit.point;
                        let point = [p[0] as f32, p[1] as f32, p[2] as f32];
                        (s.value, s.hit.distance as f32, s.hit.surface, point)
                    })
                    .collect()
            })
            .collect();
        // Pass 2: supersample the pixels that need it, then tone.
        let wraps = camera.wraps_horizontally();
        let all = n > 1 && !params.adaptive;
        let alpha = res / n as f64;
        let inv = 1.0 / (n * n) as f32;
        let surface_at =
            |row: usize, col: usize| first.get(row).and_then(|r| r.get(col)).map(|p| p.2);
        let rows: Vec<Vec<f32>> = (0..ht)
            .into_par_iter()
            .map(|row| {
                let mut out = Vec::with_capacity(w);
                for col in 0..w {
                    let (v0, _, s0, _) = first
                        .get(row)
                        .and_then(|r| r.get(col))
                        .copied()
                        .unwrap_or((0.0, 0.0, Surface::Nothing, [0.0; 3]));
                    let edge = n > 1
                        && (all || {
                            let left = if col > 0 {
                                surface_at(row, col - 1)
                            } else if wraps {
                                surface_at(row, w - 1)
                            } else {
                                None
                            };
                            let right = if col + 1 < w {
                                surface_at(row, col + 1)
                            } else if wraps {
                                surface_at(row, 0)
                            } else {
                                None
                            };
                            let up = row.checked_sub(1).and_then(|r| surface_at(r, col));
                            let down = surface_at(row + 1, col);
                            [left, right, up, down]
                                .iter()
                                .any(|q| q.is_some_and(|q| q != s0))
                        });
                    let v = if edge {
                        let mut acc = 0.0f32;
                        for j in 0..n {
                            for i in 0..n {
                                let px = Point2::new(
                                    col as f64 + (i as f64 + 0.5) / n as f64 - 0.5,
                                    row as f64 + (j as f64 + 0.5) / n as f64 - 0.5,
                                );
                                let b = camera.bearing(px)?;
                                let d = r * b.into_inner();
                                acc += self
                                    .cast(start, o, [d.x, d.y, d.z], &people, alpha, room_lights)
                                    .value;
                            }
                        }
                        acc * inv
                    } else {
                        v0
                    };
                    out.push(tone(v, &light, (row * w + col) as u64));
                }
                Ok(out)
            })
            .collect::<Result<_>>()?;
        let pixels: Vec<f32> = rows.into_iter().flatten().collect();
        let image = GrayImage::new(w as u32, ht as u32, pixels)?.with_horizontal_wrap(wraps);
        let (depth, surfaces, points) = if params.ground_truth {
            let flat = first.iter().flatten();
            (
                Some(flat.clone().map(|p| p.1).collect()),
                Some(flat.clone().map(|p| p.2).collect()),
                Some(flat.map(|p| p.3).collect()),
            )
        } else {
            (None, None, None)
        };
        Ok(View {
            image,
            pose: *pose,
            room: self.plan.room_at(pose.position()),
            depth,
            surfaces,
            points,
        })
    }

    /// The camera-frame bearings of every pixel centre of `camera`, row-major, cached per world
    /// (a few cameras, keyed by name, size and the exact bearings of five probe pixels; a cached
    /// table holds exactly what `camera.bearing` returns, so caching never changes an image).
    fn centre_rays(&self, camera: &dyn CameraModel) -> Result<RayTable> {
        let (w, h) = (camera.width(), camera.height());
        if w == 0 || h == 0 {
            return Err(Error::invalid(format!("camera image is empty: {w}×{h}")));
        }
        let mut probe = Vec::with_capacity(15);
        for (x, y) in [
            (0, 0),
            (w - 1, h - 1),
            (w / 2, h / 2),
            (w / 3, h / 4),
            (w - 1, 0),
        ] {
            let b = camera.bearing(Point2::new(f64::from(x), f64::from(y)))?;
            probe.extend(b.iter().map(|v| v.to_bits()));
        }
        let key = RayKey {
            name: camera.name().to_string(),
            width: w,
            height: h,
            probe,
        };
        if let Ok(cache) = self.rays.0.lock()
            && let Some((_, t)) = cache.iter().find(|(k, _)| *k == key)
        {
            return Ok(Arc::clone(t));
        }
        let (wu, hu) = (w as usize, h as usize);
        let table: Vec<[f64; 3]> = (0..hu)
            .into_par_iter()
            .map(|row| {
                (0..wu)
                    .map(|col| {
                        let b = camera.bearing(Point2::new(col as f64, row as f64))?;
                        Ok([b.x, b.y, b.z])
                    })
                    .collect::<Result<Vec<_>>>()
            })
            .collect::<Result<Vec<_>>>()?
            .into_iter()
            .flatten()
            .collect();
        let table = Arc::new(table);
        if let Ok(mut cache) = self.rays.0.lock() {
            if cache.len() >= RAY_CACHE_SIZE {
                cache.remove(0);
            }
            cache.push((key, Arc::clone(&table)));
        }
        Ok(table)
    }

    /// The first hit of the ray from `origin` (a point inside the building) along `direction`
    /// (any non-zero length), with the people of `scene`.
    ///
    /// Errors: as [`render`](Self::render) for the origin (outside, on a wall, in a person) and a
    /// zero or non-finite direction ([`NonFinite`](topomap_traits::ErrorKind::NonFinite) /
    /// [`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)).
    pub fn trace(&self, origin: [f64; 3], direction: [f64; 3], scene: &Scene) -> Result<Hit> {
        if direction.iter().any(|v| !v.is_finite()) {
            return Err(Error::non_finite(format!("ray direction {direction:?}")));
        }
        let v = Vector3::from(direction);
        let norm = v.norm();
        if !(norm > 0.0) {
            return Err(Error::invalid("zero ray direction"));
        }
        let d = v / norm;
        let pose = Pose2::new(origin[0], origin[1], 0.0);
        let start = self.start_room(&pose, origin[2], scene)?;
        let people = self.prepare_people(scene)?;
        Ok(self
            .cast(start, origin, [d.x, d.y, d.z], &people, 1e-3, true)
            .hit)
    }

    fn prepare_people(&self, scene: &Scene) -> Result<Vec<PersonR>> {
        scene.check()?;
        scene
            .people
            .iter()
            .map(|p| {
                let light = self
                    .plan
                    .room_at(p.position)
                    .and_then(|r| self.rooms.get(r))
                    .map_or(1.0, |g| g.light);
                Ok(PersonR {
                    p: *p,
                    tex: person_texture(p.seed)?,
                    light,
                })
            })
            .collect()
    }

    /// The room to start casting from: the room containing the camera with the largest clearance.
    fn start_room(&self, pose: &Pose2, h: f64, scene: &Scene) -> Result<usize> {
        if !pose.is_finite() || !h.is_finite() {
            return Err(Error::non_finite(format!(
                "pose {pose:?} or camera height {h} is not finite"
            )));
        }
        let hw = self.plan.wall_height;
        if !(h > 0.0 && h < hw) {
            return Err(Error::invalid(format!(
                "camera height {h} must be strictly between the floor and the ceiling ({hw} m)"
            )));
        }
        let p = [pose.x, pose.y];
        let mut best: Option<(usize, f64)> = None;
        for (i, g) in self.rooms.iter().enumerate() {
            let c = (p[0] - g.min[0])
                .min(g.max[0] - p[0])
                .min(p[1] - g.min[1])
                .min(g.max[1] - p[1]);
            if c >= -MIN_WALL_CLEARANCE && best.is_none_or(|(_, b)| c > b) {
                best = Some((i, c));
            }
        }
        let Some((room, clearance)) = best else {
            return Err(Error::invalid(format!(
                "pose ({}, {}) is outside the building",
                pose.x, pose.y
            )));
        };
        if clearance < MIN_WALL_CLEARANCE {
            // Only allowed in a door opening.
            let g = &self.rooms[room];
            let r = &self.plan.rooms[room];
            for e in Edge::ALL {
                let dist = match e {
                    Edge::South => p[1] - g.min[1],
                    Edge::North => g.max[1] - p[1],
                    Edge::West => p[0] - g.min[0],
                    Edge::East => g.max[0] - p[0],
                };
                if dist < MIN_WALL_CLEARANCE {
                    let u = e.u_of(r, p);
                    let ok = g.openings[e.index()]
                        .iter()
                        .any(|o| u > o.lo + MIN_WALL_CLEARANCE && u < o.hi - MIN_WALL_CLEARANCE);
                    if !ok || h >= self.params.door_height {
                        return Err(Error::invalid(format!(
                            "pose ({}, {}) is on a wall of room {room} ({})",
                            pose.x, pose.y, r.name
                        )));
                    }
                }
            }
        }
        for (i, q) in scene.people.iter().enumerate() {
            if (p[0] - q.position[0]).hypot(p[1] - q.position[1]) <= q.radius + MIN_WALL_CLEARANCE {
                return Err(Error::invalid(format!(
                    "pose ({}, {}) is inside person {i}",
                    pose.x, pose.y
                )));
            }
        }
        Ok(room)
    }

    /// Casts one ray (unit direction `d`) from `o` in room `start`; returns its shaded value and hit.
    fn cast(
        &self,
        start: usize,
        o: [f64; 3],
        d: [f64; 3],
        people: &[PersonR],
        alpha: f64,
        room_lights: bool,
    ) -> Shade {
        let hw = self.plan.wall_height;
        let tpm = self.params.texels_per_metre;
        let hl = (d[0] * d[0] + d[1] * d[1]).sqrt();
        let lod = |dist: f64, density: f64, cos: f64| -> f32 {
            fast_log2((dist * alpha * density / cos.abs().max(0.05).sqrt()).max(1e-9) as f32)
        };
        let light_of = |room: usize| -> f32 {
            if room_lights {
                self.rooms.get(room).map_or(1.0, |g| g.light)
            } else {
                1.0
            }
        };
        let floor_or_ceiling = |room: usize, t: f64, floor: bool| -> Shade {
            let (x, y) = if hl > 0.0 {
                (o[0] + d[0] * t / hl, o[1] + d[1] * t / hl)
            } else {
                (o[0], o[1])
            };
            let z = if floor { 0.0 } else { hw };
            let dist = ((x - o[0]).powi(2) + (y - o[1]).powi(2) + (z - o[2]).powi(2)).sqrt();
            let Some(g) = self.rooms.get(room) else {
                return nothing(o);
            };
            let tex_i = if floor { g.floor } else { g.ceiling };
            let value = self.textures.get(tex_i).map_or(0.5, |tex| {
                tex.sample((x * tpm) as f32, (-y * tpm) as f32, lod(dist, tpm, d[2]))
            }) * if floor { 0.85 } else { 1.0 }
                * light_of(room);
            let surface = if floor {
                Surface::Floor { room }
            } else {
                Surface::Ceiling { room }
            };
            Shade {
                value,
                hit: Hit {
                    distance: dist,
                    point: [x, y, z],
                    surface,
                },
            }
        };
        if !(hl > 1e-12) {
            return floor_or_ceiling(start, 0.0, d[2] < 0.0);
        }
        let (ux, uy, slope) = (d[0] / hl, d[1] / hl, d[2] / hl);
        // People: nearest hit along the horizontal parameter t.
        let mut person: Option<(f64, usize, bool)> = None;
        for (k, pr) in people.iter().enumerate() {
            let (cx, cy) = (o[0] - pr.p.position[0], o[1] - pr.p.position[1]);
            let b = cx * ux + cy * uy;
            let c = cx * cx + cy * cy - pr.p.radius * pr.p.radius;
            let disc = b * b - c;
            if disc < 0.0 {
                continue;
            }
            let t = -b - disc.sqrt();
            if t <= 0.0 {
                continue;
            }
            let z = o[2] + slope * t;
            let hit = if (0.0..=pr.p.height).contains(&z) {
                Some((t, false))
            } else if z > pr.p.height && slope < 0.0 {
                // The top cap.
                let tc = (pr.p.height - o[2]) / slope;
                let (qx, qy) = (cx + ux * tc, cy + uy * tc);
                (tc > t && qx * qx + qy * qy <= pr.p.radius * pr.p.radius).then_some((tc, true))
            } else {
                None
            };
            if let Some((t, cap)) = hit
                && person.is_none_or(|(b, _, _)| t < b)
            {
                person = Some((t, k, cap));
            }
        }
        let wall = self.cast_rooms(start, o, ux, uy, slope);
        let t_surface = match wall {
            RoomHit::Floor(_, t) | RoomHit::Ceiling(_, t) => t,
            RoomHit::Wall { t, .. } => t,
            RoomHit::Nothing => f64::INFINITY,
        };
        let sec = (1.0 + slope * slope).sqrt();
        if let Some((t, k, cap)) = person
            && t < t_surface
            && let Some(pr) = people.get(k)
        {
            let (x, y, z) = (o[0] + ux * t, o[1] + uy * t, o[2] + slope * t);
            let dist = t * sec;
            let (nx, ny) = (
                (x - pr.p.position[0]) / pr.p.radius,
                (y - pr.p.position[1]) / pr.p.radius,
            );
            let (u, v, cos) = if cap {
                (0.0, 1.0, d[2])
            } else {
                let phi = ny.atan2(nx);
                let u = (phi / TAU) * pr.tex.width() as f64;
                let v = (pr.p.height - z) / pr.p.height * pr.tex.height() as f64;
                (u, v, hl * (ux * nx + uy * ny))
            };
            let density = (pr.tex.height() as f64 / pr.p.height)
                .max(pr.tex.width() as f64 / (TAU * pr.p.radius));
            let value = pr.tex.sample(u as f32, v as f32, lod(dist, density, cos))
                * if room_lights { pr.light } else { 1.0 };
            return Shade {
                value,
                hit: Hit {
                    distance: dist,
                    point: [x, y, z],
                    surface: Surface::Person { index: k },
                },
            };
        }
        match wall {
            RoomHit::Floor(room, t) => floor_or_ceiling(room, t, true),
            RoomHit::Ceiling(room, t) => floor_or_ceiling(room, t, false),
            RoomHit::Nothing => nothing(o),
            RoomHit::Wall { room, edge, t, u } => {
                let z = o[2] + slope * t;
                let (x, y) = (o[0] + ux * t, o[1] + uy * t);
                let dist = t * sec;
                let n = edge.inward_normal();
                let cos = hl * (ux * n[0] + uy * n[1]);
                let point = [x, y, z];
                let Some(g) = self.rooms.get(room) else {
                    return nothing(o);
                };
                let face = match edge {
                    Edge::South | Edge::North => 1.0,
                    Edge::West | Edge::East => 0.85,
                } * light_of(room);
                // Door frames (jambs and the band above the opening) and lintels.
                let fw = self.params.door_frame_width;
                let dh = self.params.door_height;
                let frame = g.openings[edge.index()].iter().any(|op| {
                    let inside = u > op.lo && u < op.hi;
                    let jamb = z < dh + fw
                        && ((u >= op.lo - fw && u <= op.lo) || (u >= op.hi && u <= op.hi + fw));
                    let top = z >= dh && z < dh + fw && u >= op.lo - fw && u <= op.hi + fw;
                    inside || jamb || top
                });
                if frame {
                    return Shade {
                        value: 0.2 * face,
                        hit: Hit {
                            distance: dist,
                            point,
                            surface: Surface::DoorFrame { room },
                        },
                    };
                }
                for &pi in &g.posters[edge.index()] {
                    let Some(p) = self.posters.get(pi) else {
                        continue;
                    };
                    if u >= p.u[0] && u <= p.u[1] && z >= p.z[0] && z <= p.z[1] {
                        let Some(tex) = self.textures.get(p.texture) else {
                            continue;
                        };
                        let (du, dv) = self.poster_density(p);
                        let tu = (u - p.u[0]) * du;
                        let tv = (p.z[1] - z) * dv;
                        let value =
                            tex.sample(tu as f32, tv as f32, lod(dist, du.max(dv), cos)) * face;
                        return Shade {
                            value,
                            hit: Hit {
                                distance: dist,
                                point,
                                surface: Surface::Poster { index: pi },
                            },
                        };
                    }
                }
                let shift = g.wall_offset.get(edge.index()).copied().unwrap_or(0.0);
                let value = self.textures.get(g.wall).map_or(0.5, |tex| {
                    tex.sample(
                        ((u + shift) * tpm) as f32,
                        ((hw - z) * tpm) as f32,
                        lod(dist, tpm, cos),
                    )
                }) * face;
                Shade {
                    value,
                    hit: Hit {
                        distance: dist,
                        point,
                        surface: Surface::Wall { room, edge },
                    },
                }
            }
        }
    }

    /// The room-to-room walk of a ray with horizontal direction `(ux, uy)` (unit) and height slope
    /// `slope` (metres up per horizontal metre).
    fn cast_rooms(&self, start: usize, o: [f64; 3], ux: f64, uy: f64, slope: f64) -> RoomHit {
        let hw = self.plan.wall_height;
        let dh = self.params.door_height;
        let mut room = start;
        for _ in 0..(4 * self.rooms.len() + 4) {
            let Some(g) = self.rooms.get(room) else {
                return RoomHit::Nothing;
            };
            let (tx, ex) = if ux > 1e-15 {
                ((g.max[0] - o[0]) / ux, Edge::East)
            } else if ux < -1e-15 {
                ((g.min[0] - o[0]) / ux, Edge::West)
            } else {
                (f64::INFINITY, Edge::East)
            };
            let (ty, ey) = if uy > 1e-15 {
                ((g.max[1] - o[1]) / uy, Edge::North)
            } else if uy < -1e-15 {
                ((g.min[1] - o[1]) / uy, Edge::South)
            } else {
                (f64::INFINITY, Edge::North)
            };
            let (t, edge) = if tx <= ty { (tx, ex) } else { (ty, ey) };
            if !t.is_finite() {
                return RoomHit::Nothing;
            }
            let z = o[2] + slope * t;
            if z <= 0.0 {
                return RoomHit::Floor(room, -o[2] / slope);
            }
            if z >= hw {
                return RoomHit::Ceiling(room, (hw - o[2]) / slope);
            }
            let Some(r) = self.plan.rooms.get(room) else {
                return RoomHit::Nothing;
            };
            let u = edge.u_of(r, [o[0] + ux * t, o[1] + uy * t]);
            match g.openings[edge.index()]
                .iter()
                .find(|op| u > op.lo && u < op.hi)
            {
                Some(op) if z < dh => room = op.to,
                _ => return RoomHit::Wall { room, edge, t, u },
            }
        }
        RoomHit::Nothing
    }
}

/// How many cameras' bearing tables a world keeps.
const RAY_CACHE_SIZE: usize = 4;

#[derive(Debug, Clone, PartialEq)]
struct RayKey {
    name: String,
    width: u32,
    height: u32,
    probe: Vec<u64>,
}

/// Per-world cache of pixel-centre bearing tables (cloning a world starts an empty cache).
#[derive(Debug, Default)]
pub(crate) struct RayCache(Mutex<Vec<(RayKey, RayTable)>>);

/// Camera-frame bearings of every pixel centre, row-major.
type RayTable = Arc<Vec<[f64; 3]>>;

impl Clone for RayCache {
    fn clone(&self) -> Self {
        RayCache::default()
    }
}

/// Result of the room walk.
enum RoomHit {
    Floor(usize, f64),
    Ceiling(usize, f64),
    Wall {
        room: usize,
        edge: Edge,
        t: f64,
        u: f64,
    },
    Nothing,
}

fn nothing(o: [f64; 3]) -> Shade {
    Shade {
        value: 0.0,
        hit: Hit {
            distance: f64::INFINITY,
            point: o,
            surface: Surface::Nothing,
        },
    }
}

/// Gain, contrast, gamma and sensor noise for one pixel.
fn tone(v: f32, l: &crate::world::Lighting, pixel: u64) -> f32 {
    let mut v = f64::from(v) * l.gain;
    v = 0.5 + l.contrast * (v - 0.5);
    v = v.clamp(0.0, 1.0);
    if l.gamma != 1.0 {
        v = v.powf(l.gamma);
    }
    if l.noise_sigma > 0.0 {
        let h = hash3(l.noise_seed, pixel, 0x5E_4503);
        let u: f64 = (0..4)
            .map(|k| ((h >> (16 * k)) & 0xFFFF) as f64 / 65535.0)
            .sum::<f64>()
            - 2.0;
        // A sum of four uniforms has variance 1/3.
        v += l.noise_sigma * u * 3f64.sqrt();
    }
    v.clamp(0.0, 1.0) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::floorplan::FloorPlan;
    use crate::world::{Lighting, WorldParams};
    use topomap_geometry::camera::{Equirectangular, Pinhole, PinholeParams};

    fn world() -> World {
        World::new(&FloorPlan::office(), &WorldParams::default()).unwrap()
    }

    #[test]
    fn adaptive_supersampling_is_close_to_full_supersampling_and_differs_only_at_edges() {
        let w = world();
        let cam = default_panorama().unwrap();
        let pose = Pose2::new(9.0, 4.0, 0.3);
        let s = Scene::default();
        let p = RenderParams {
            ground_truth: true,
            ..RenderParams::default()
        };
        let adaptive = w.render(&pose, &cam, &s, &p).unwrap();
        let full = w
            .render(
                &pose,
                &cam,
                &s,
                &RenderParams {
                    adaptive: false,
                    ..p
                },
            )
            .unwrap();
        let centre = w
            .render(
                &pose,
                &cam,
                &s,
                &RenderParams {
                    supersample: 1,
                    ..p
                },
            )
            .unwrap();
        let diff = |a: &View, b: &View| {
            a.image
                .pixels()
                .iter()
                .zip(b.image.pixels())
                .map(|(x, y)| f64::from((x - y).abs()))
                .sum::<f64>()
                / a.image.pixels().len() as f64
        };
        let (af, cf) = (diff(&adaptive, &full), diff(&centre, &full));
        assert!(af < 0.02, "{af}");
        assert!(af < cf, "adaptive {af} vs centre-only {cf}");
        // Ground truth comes from the centre rays, identical in all three.
        assert_eq!(adaptive.depth, full.depth);
        assert_eq!(adaptive.surfaces, centre.surfaces);
        // Pixels away from surface changes are the centre ray's value.
        let surf = adaptive.surfaces.as_ref().unwrap();
        let (wd, ht) = (1024usize, 256usize);
        let mut same = 0;
        for row in 1..ht - 1 {
            for col in 1..wd - 1 {
                let k = row * wd + col;
                let flat = [k - 1, k + 1, k - wd, k + wd]
                    .iter()
                    .all(|&q| surf[q] == surf[k]);
                if flat {
                    assert_eq!(adaptive.image.pixels()[k], centre.image.pixels()[k]);
                    same += 1;
                }
            }
        }
        assert!(same > wd * ht * 3 / 4, "{same}");
    }

    #[test]
    fn pinhole_and_equirectangular_views_render_with_their_own_wrap() {
        let w = world();
        let pin = Pinhole::new(PinholeParams {
            width: 320,
            height: 240,
            fx: 250.0,
            fy: 250.0,
            cx: 159.5,
            cy: 119.5,
            ..PinholeParams::default()
        })
        .unwrap();
        let s = Scene::default();
        let p = RenderParams {
            ground_truth: true,
            ..RenderParams::default()
        };
        let v = w.render(&Pose2::new(3.0, 4.5, 0.0), &pin, &s, &p).unwrap();
        assert!(!v.image.wraps_horizontally());
        // The optical axis looks east at the wall x = 6, 3 m away (pixel centre (159.5, 119.5) is
        // between four pixels: all about 3 m).
        let d = v.depth.as_ref().unwrap()[119 * 320 + 159];
        assert!((f64::from(d) - 3.0).abs() < 0.01, "{d}");
        let eq = Equirectangular::new(512, 256).unwrap();
        let v = w.render(&Pose2::new(3.0, 4.5, 0.0), &eq, &s, &p).unwrap();
        assert!(v.image.wraps_horizontally());
        let surf = v.surfaces.as_ref().unwrap();
        assert!(matches!(surf[0], Surface::Ceiling { room: 1 }));
        assert!(matches!(surf[255 * 512], Surface::Floor { room: 1 }));
    }

    #[test]
    fn lighting_gain_darkens_and_noise_is_a_function_of_seed_and_pixel() {
        let l = Lighting::default();
        assert_eq!(tone(0.4, &l, 3), 0.4);
        let dark = Lighting { gain: 0.5, ..l };
        assert!((tone(0.4, &dark, 3) - 0.2).abs() < 1e-6);
        let noisy = Lighting {
            noise_sigma: 0.05,
            noise_seed: 1,
            ..l
        };
        assert_eq!(tone(0.4, &noisy, 3), tone(0.4, &noisy, 3));
        assert_ne!(tone(0.4, &noisy, 3), tone(0.4, &noisy, 4));
        let vals: Vec<f64> = (0..10_000)
            .map(|k| f64::from(tone(0.5, &noisy, k)) - 0.5)
            .collect();
        let mean = vals.iter().sum::<f64>() / vals.len() as f64;
        let sd = (vals.iter().map(|v| v * v).sum::<f64>() / vals.len() as f64).sqrt();
        assert!(
            mean.abs() < 0.003 && (sd - 0.05).abs() < 0.005,
            "{mean} {sd}"
        );
    }

    #[test]
    fn room_lights_scale_their_rooms() {
        let mut plan = FloorPlan::office();
        plan.rooms[1].light = 0.5;
        let w = World::new(&plan, &WorldParams::default()).unwrap();
        let bright = world();
        let cam = default_panorama().unwrap();
        let pose = Pose2::new(3.0, 4.5, 0.0);
        let p = RenderParams::default();
        let s = Scene::default();
        let a = w.render(&pose, &cam, &s, &p).unwrap();
        let b = bright.render(&pose, &cam, &s, &p).unwrap();
        let mean = |v: &View| v.image.pixels().iter().map(|&x| f64::from(x)).sum::<f64>();
        let ratio = mean(&a) / mean(&b);
        assert!(ratio > 0.5 && ratio < 0.6, "{ratio}"); // a door shows the other rooms
        let off = Scene {
            lighting: Lighting {
                room_lights: false,
                ..Lighting::default()
            },
            ..Scene::default()
        };
        assert_eq!(w.render(&pose, &cam, &off, &p).unwrap().image, b.image);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
        #[test]
        fn any_pose_renders_finite_pixels_or_is_an_error(
            x in -2.0f64..20.0,
            y in -7.0f64..9.0,
            theta in -10.0f64..10.0,
            px in -1.0f64..19.0,
            py in -6.0f64..8.0,
        ) {
            static W: std::sync::OnceLock<World> = std::sync::OnceLock::new();
            let w = W.get_or_init(world);
            let cam = Cylindrical::new(CylindricalParams::new(64, 16, 10.0)).unwrap();
            let scene = Scene {
                people: vec![Person::new([px, py], 1)],
                ..Scene::default()
            };
            match w.render(&Pose2::new(x, y, theta), &cam, &scene, &RenderParams::default()) {
                Ok(v) => {
                    proptest::prop_assert!(v.room.is_some());
                    proptest::prop_assert!(
                        v.image.pixels().iter().all(|p| (0.0..=1.0).contains(p))
                    );
                }
                Err(e) => proptest::prop_assert!(!e.to_string().is_empty()),
            }
        }
    }

    #[test]
    fn a_poster_seen_head_on_shows_its_picture_the_right_way_round() {
        let w = world();
        let plan = w.plan().clone();
        let (pi, p) = w
            .posters()
            .iter()
            .enumerate()
            .find(|(_, p)| p.room == 1 && p.width() > 0.6)
            .unwrap();
        let c = p.centre(&plan).unwrap();
        let n = p.edge.inward_normal();
        let dist = 1.5;
        let pose = Pose2::new(c[0] + dist * n[0], c[1] + dist * n[1], (-n[1]).atan2(-n[0]));
        let f = 200.0;
        let cam = Pinhole::new(PinholeParams {
            width: 200,
            height: 200,
            fx: f,
            fy: f,
            cx: 99.5,
            cy: 99.5,
            ..PinholeParams::default()
        })
        .unwrap();
        let params = RenderParams {
            camera_height: c[2],
            ground_truth: true,
            ..RenderParams::default()
        };
        let v = w.render(&pose, &cam, &Scene::default(), &params).unwrap();
        let tex = &w.textures[p.texture];
        let (du, dv) = w.poster_density(p);
        let um = 0.5 * (p.u[0] + p.u[1]);
        let (mut a, mut b, mut m) = (Vec::new(), Vec::new(), Vec::new());
        for row in 0..200 {
            for col in 0..200 {
                let k = row * 200 + col;
                if v.surfaces.as_ref().unwrap()[k] != (Surface::Poster { index: pi }) {
                    continue;
                }
                let right = dist * (col as f64 - 99.5) / f;
                let down = dist * (row as f64 - 99.5) / f;
                let z = c[2] - down;
                let expect = |u: f64| {
                    f64::from(tex.sample(
                        ((u - p.u[0]) * du) as f32,
                        ((p.z[1] - z) * dv) as f32,
                        1.0,
                    ))
                };
                a.push(f64::from(v.image.pixels()[k]));
                b.push(expect(um + right));
                m.push(expect(um - right));
            }
        }
        let corr = |x: &[f64], y: &[f64]| {
            let n = x.len() as f64;
            let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
            let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
            let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
            let syy: f64 = y.iter().map(|b| (b - my).powi(2)).sum();
            sxy / (sxx * syy).sqrt()
        };
        assert!(a.len() > 5000, "{}", a.len());
        let (straight, mirrored) = (corr(&a, &b), corr(&a, &m));
        println!("poster {pi}: correlation {straight:.3}, mirrored {mirrored:.3}");
        assert!(straight > 0.95, "{straight}");
        assert!(mirrored < straight - 0.2, "{mirrored} vs {straight}");
    }

    #[test]
    fn trace_reports_the_wall_through_a_door_and_the_floor_below() {
        let w = world();
        let s = Scene::default();
        // From N1 straight south through both doors at x = 3 to S1's south wall.
        let h = w.trace([3.0, 4.5, 1.2], [0.0, -1.0, 0.0], &s).unwrap();
        assert_eq!(
            h.surface,
            Surface::Wall {
                room: 4,
                edge: Edge::South
            }
        );
        assert!((h.distance - 9.5).abs() < 1e-9);
        // Above the door height the ray hits the lintel.
        let up = w.trace([3.0, 4.5, 2.3], [0.0, -1.0, 0.0], &s).unwrap();
        assert_eq!(up.surface, Surface::DoorFrame { room: 1 });
        let down = w.trace([3.0, 4.5, 1.2], [0.0, 0.0, -1.0], &s).unwrap();
        assert_eq!(down.surface, Surface::Floor { room: 1 });
        assert!((down.distance - 1.2).abs() < 1e-12);
    }
}
