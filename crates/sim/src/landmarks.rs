//! A fast landmark-level scene generator for scale tests: 3-D points on the walls of a floor plan
//! with synthetic SIFT-like descriptors, observed from any pose through any camera model.
//!
//! Where rendering and SIFT would be too slow (10⁵ images and more), [`LandmarkScene::observe`]
//! produces the feature set a camera would see directly: every landmark in range whose
//! line of sight crosses no wall is projected with [`CameraModel::project`], perturbed by pixel and
//! descriptor noise and randomly dropped.
//!
//! **Landmarks.** Points are spread uniformly over every wall face (a wall between two rooms has
//! a face in each) at `density` per m², plus denser clusters on posters. Every room shows the
//! posters of its `poster_set`; rooms with the same set hang the *same* posters (same layout of
//! points, same descriptors) at different places — the perceptual aliasing of the floor plan.
//!
//! **Descriptors.** A base descriptor is drawn like a SIFT vector: 128 non-negative components
//! (0.5 plus an exponential variate), L2-normalized, clipped at 0.2, renormalized and scaled by 512 into bytes (Lowe
//! 2004, §6.1). Two independent base descriptors are about 375 apart (L2, byte units; the closest
//! of 20 000 pairs 280); an observation adds Gaussian noise of σ = `descriptor_sigma` per
//! component (up to twice that at oblique views), so two frontal observations of one landmark
//! with the default σ = 6 are about 95 apart: the
//! ratio test accepts the right match and rejects others, as with real SIFT.
//!
//! **Visibility.** Rooms are convex rectangles, so a landmark on a face of the camera's room is
//! always in line of sight; a landmark in another room is seen only when the segment from the
//! camera leaves each room it crosses through a door ([`FloorPlan::doors`]); this walk costs
//! O(doors crossed), not O(walls).

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::{CameraModel, Error, FeatureSet, Keypoint, Result, Sift};

use crate::floorplan::{Axis, FloorPlan, PLAN_EPS, WallSegment};
use crate::paths::{FreeSpace, clearance_to};
use crate::pose::Pose2;
use crate::robot::standard_normal;

/// How far (metres) a landmark sits off its wall, into the room of its face.
const FACE_OFFSET: f64 = 1e-4;

/// Parameters of [`LandmarkScene::generate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandmarkParams {
    /// Landmarks per m² of wall face. Default 6.
    pub density: f64,
    /// Posters per room (each poster set has this many posters). Default 3.
    pub posters_per_room: usize,
    /// Poster width and height, metres. Default `[1.0, 0.7]`.
    pub poster_size: [f64; 2],
    /// Landmarks per m² of poster. Default 60.
    pub poster_density: f64,
    /// Physical size of a landmark's patch, metres: gives the keypoint scale in pixels
    /// (`feature_size / distance / angular_resolution`). Default 0.03.
    pub feature_size: f64,
}

impl Default for LandmarkParams {
    fn default() -> Self {
        LandmarkParams {
            density: 6.0,
            posters_per_room: 3,
            poster_size: [1.0, 0.7],
            poster_density: 60.0,
            feature_size: 0.03,
        }
    }
}

impl LandmarkParams {
    /// Errors ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)): a density
    /// negative or not finite; poster size or feature size not finite and positive.
    pub fn check(&self) -> Result<()> {
        for (name, v) in [
            ("density", self.density),
            ("poster_density", self.poster_density),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(format!(
                    "landmark {name} must be finite and non-negative, got {v}"
                )));
            }
        }
        for (name, v) in [
            ("poster width", self.poster_size[0]),
            ("poster height", self.poster_size[1]),
            ("feature_size", self.feature_size),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(format!(
                    "landmark {name} must be finite and positive, got {v}"
                )));
            }
        }
        Ok(())
    }
}

/// One landmark: a point on a wall face with its base descriptor.
#[derive(Debug, Clone, PartialEq)]
pub struct Landmark {
    /// World position `[x, y, z]`, metres (just off the wall, on the face's side).
    pub position: [f64; 3],
    /// Unit normal of the face (pointing into `room`), in the floor plane.
    pub normal: [f64; 2],
    /// The room whose face carries the landmark.
    pub room: usize,
    /// Base descriptor; observations add noise to it.
    pub descriptor: Sift,
    /// Orientation of the keypoint in the image, radians (fixed per landmark).
    pub orientation: f32,
    /// Detector strength in `(0, 1]`; the strongest are kept when an observation has too many.
    pub strength: f32,
    /// `(poster_set, poster index)` for poster landmarks, `None` for plain wall landmarks.
    pub poster: Option<(u32, u32)>,
}

/// Parameters of [`LandmarkScene::observe`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObserveParams {
    /// Landmarks farther than this (3-D, metres) are not seen. Default 10.
    pub max_range: f64,
    /// Standard deviation of keypoint position noise, pixels. Default 0.5.
    pub pixel_sigma: f64,
    /// Standard deviation of per-component descriptor noise (byte units) for a frontal view;
    /// multiplied by `2 − |cos incidence|` at oblique views. Default 6.
    pub descriptor_sigma: f64,
    /// Probability that a visible landmark is not detected. Default 0.1.
    pub dropout: f64,
    /// At most this many features (the strongest, by `strength × scale`). Default 1000.
    pub max_features: usize,
    /// Landmarks whose keypoint scale is below this many pixels are not detected. Default 1.
    pub min_scale: f64,
    /// Landmarks seen at an incidence angle with `cos` below this are not detected (SIFT finds
    /// nothing on walls seen almost edge-on). Default 0.17 (about 80°).
    pub min_cos_incidence: f64,
}

impl Default for ObserveParams {
    fn default() -> Self {
        ObserveParams {
            max_range: 10.0,
            pixel_sigma: 0.5,
            descriptor_sigma: 6.0,
            dropout: 0.1,
            max_features: 1000,
            min_scale: 1.0,
            min_cos_incidence: 0.17,
        }
    }
}

impl ObserveParams {
    /// Errors ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)): `max_range`
    /// not positive (infinity is allowed); a σ or `min_scale` negative or not finite; `dropout`
    /// outside `[0, 1]`.
    pub fn check(&self) -> Result<()> {
        if !(self.max_range > 0.0) {
            return Err(Error::invalid(format!(
                "max_range must be positive, got {}",
                self.max_range
            )));
        }
        for (name, v) in [
            ("pixel_sigma", self.pixel_sigma),
            ("descriptor_sigma", self.descriptor_sigma),
            ("min_scale", self.min_scale),
            ("min_cos_incidence", self.min_cos_incidence),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(format!(
                    "{name} must be finite and non-negative, got {v}"
                )));
            }
        }
        if !(0.0..=1.0).contains(&self.dropout) {
            return Err(Error::invalid(format!(
                "dropout must be in [0, 1], got {}",
                self.dropout
            )));
        }
        Ok(())
    }
}

/// What a camera saw: the features and, for each, the id (index into
/// [`LandmarkScene::landmarks`]) of the landmark it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Keypoints (pixels of the camera) and noisy descriptors.
    pub features: FeatureSet<Sift>,
    /// Landmark id of each feature, ascending.
    pub landmarks: Vec<u32>,
}

/// Landmarks on the walls of a floor plan (see the module docs).
#[derive(Debug, Clone)]
pub struct LandmarkScene {
    plan: FloorPlan,
    params: LandmarkParams,
    walls: Vec<WallSegment>,
    landmarks: Vec<Landmark>,
    by_room: Vec<Vec<u32>>,
    doors: Vec<DoorGap>,
}

/// A door opening as the line-of-sight walk needs it.
#[derive(Debug, Clone, Copy)]
struct DoorGap {
    /// Coordinate index along the door's wall (0 = x).
    along: usize,
    /// Coordinate index across it.
    across: usize,
    /// The wall's line: `p[across] = line`.
    line: f64,
    /// Centre of the opening along the wall.
    centre: f64,
    /// Half the width.
    half: f64,
    /// The two rooms.
    rooms: (usize, usize),
}

/// SplitMix64 finalizer: mixes seeds of independent streams.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn stream(seed: u64, tag: u64, a: u64, b: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(mix(mix(mix(seed ^ tag).wrapping_add(a)).wrapping_add(b)))
}

/// A SIFT-like base descriptor (see the module docs).
fn random_descriptor(rng: &mut ChaCha8Rng) -> Sift {
    let mut v = [0f64; 128];
    for x in v.iter_mut() {
        let u: f64 = 1.0 - rng.random::<f64>();
        *x = 0.5 - u.ln();
    }
    let normalize = |v: &mut [f64; 128]| {
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n > 0.0 {
            v.iter_mut().for_each(|x| *x /= n);
        }
    };
    normalize(&mut v);
    v.iter_mut().for_each(|x| *x = x.min(0.2));
    normalize(&mut v);
    let mut out = [0u8; 128];
    for (o, x) in out.iter_mut().zip(v.iter()) {
        *o = (x * 512.0).round().clamp(0.0, 255.0) as u8;
    }
    Sift(out)
}

/// SplitMix64 (Steele, Lea & Flood 2014): a tiny, fast generator for the bulk descriptor noise,
/// seeded from the observation's ChaCha stream.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix(self.0.wrapping_sub(0x9E37_79B9_7F4A_7C15))
    }
}

/// Two approximately standard normal draws from one 64-bit word (Irwin–Hall: each the sum of
/// four 8-bit uniforms, centred and variance-matched); cheap enough for 128 components per
/// feature.
fn fast_normals(rng: &mut SplitMix) -> [f64; 2] {
    let bits = rng.next();
    let sum =
        |x: u64| ((x & 0xFF) + ((x >> 8) & 0xFF) + ((x >> 16) & 0xFF) + ((x >> 24) & 0xFF)) as f64;
    // Each byte is uniform on 0..=255: mean 127.5, variance (256² − 1)/12.
    const SCALE: f64 = 1.0 / 147.800_541_271; // 1 / sqrt(4 · (256² − 1) / 12)
    [
        (sum(bits) - 510.0) * SCALE,
        (sum(bits >> 32) - 510.0) * SCALE,
    ]
}

/// One wall face: a wall segment seen from one of its rooms.
struct Face {
    a: [f64; 2],
    b: [f64; 2],
    normal: [f64; 2],
    room: usize,
}

fn faces(walls: &[WallSegment]) -> Vec<Face> {
    let mut out = Vec::new();
    for w in walls {
        let n = w.left_normal();
        if let Some(r) = w.left {
            out.push(Face {
                a: w.a,
                b: w.b,
                normal: n,
                room: r,
            });
        }
        if let Some(r) = w.right {
            out.push(Face {
                a: w.a,
                b: w.b,
                normal: [-n[0], -n[1]],
                room: r,
            });
        }
    }
    out
}

impl LandmarkScene {
    /// Generates the landmarks of `plan` (see the module docs), seeded by `seed`.
    ///
    /// ```
    /// use topomap_geometry::camera::{Cylindrical, CylindricalParams};
    /// use topomap_sim::{floorplan::FloorPlan, landmarks::*, pose::Pose2};
    /// let plan = FloorPlan::office();
    /// let scene = LandmarkScene::generate(&plan, &LandmarkParams::default(), 7)?;
    /// let camera = Cylindrical::new(CylindricalParams::default()).expect("valid camera");
    /// let pose = Pose2::new(3.0, 4.5, 0.0); // office N1
    /// let obs = scene.observe(&pose, &camera, 1.2, &ObserveParams::default(), 1)?;
    /// assert!(obs.features.len() > 100);
    /// # Ok::<(), topomap_traits::Error>(())
    /// ```
    ///
    /// Errors: the plan fails [`FloorPlan::check`]; bad parameters ([`LandmarkParams::check`]).
    ///
    /// Complexity: O(number of landmarks); the office has about 2 700 with the defaults.
    pub fn generate(plan: &FloorPlan, params: &LandmarkParams, seed: u64) -> Result<LandmarkScene> {
        plan.check()?;
        params.check()?;
        let walls = plan.walls();
        let faces = faces(&walls);
        let h = plan.wall_height;
        let mut landmarks = Vec::new();
        let new_landmark = |rng: &mut ChaCha8Rng,
                            position: [f64; 3],
                            normal: [f64; 2],
                            room: usize,
                            descriptor: Sift,
                            poster: Option<(u32, u32)>| {
            let orientation = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
            // Log-uniform strength in [0.05, 1].
            let strength = (0.05f32).powf(rng.random::<f32>());
            Landmark {
                position,
                normal,
                room,
                descriptor,
                orientation,
                strength,
                poster,
            }
        };
        // Plain wall landmarks.
        for (k, f) in faces.iter().enumerate() {
            let mut rng = stream(seed, 1, k as u64, 0);
            let len = (f.b[0] - f.a[0]).hypot(f.b[1] - f.a[1]);
            let count = (params.density * len * h).round() as usize;
            for _ in 0..count {
                let s: f64 = rng.random();
                let z = rng.random_range(0.02 * h..0.98 * h);
                let p = [
                    f.a[0] + s * (f.b[0] - f.a[0]) + FACE_OFFSET * f.normal[0],
                    f.a[1] + s * (f.b[1] - f.a[1]) + FACE_OFFSET * f.normal[1],
                    z,
                ];
                let d = random_descriptor(&mut rng);
                landmarks.push(new_landmark(&mut rng, p, f.normal, f.room, d, None));
            }
        }
        // Posters: the layout and descriptors depend on (set, poster); the placement on the room.
        let [pw, ph] = params.poster_size;
        let per_poster = (params.poster_density * pw * ph).round() as usize;
        for (ri, room) in plan.rooms.iter().enumerate() {
            let candidates: Vec<&Face> = faces
                .iter()
                .filter(|f| f.room == ri && (f.b[0] - f.a[0]).hypot(f.b[1] - f.a[1]) >= pw + 0.2)
                .collect();
            let total: f64 = candidates
                .iter()
                .map(|f| (f.b[0] - f.a[0]).hypot(f.b[1] - f.a[1]))
                .sum();
            if candidates.is_empty() || ph > 0.96 * h {
                continue;
            }
            let mut place = stream(seed, 2, ri as u64, 0);
            for k in 0..params.posters_per_room {
                // Pick a face weighted by length, a position along it and a height.
                let mut pick = place.random::<f64>() * total;
                let mut face = candidates[0];
                for f in &candidates {
                    let l = (f.b[0] - f.a[0]).hypot(f.b[1] - f.a[1]);
                    face = f;
                    if pick < l {
                        break;
                    }
                    pick -= l;
                }
                let len = (face.b[0] - face.a[0]).hypot(face.b[1] - face.a[1]);
                let centre = place.random_range(0.1 + 0.5 * pw..=len - 0.1 - 0.5 * pw);
                let zc_lo = (0.5 * ph + 0.02 * h).max(1.2).min(h - 0.5 * ph - 0.02 * h);
                let zc_hi = (h - 0.5 * ph - 0.02 * h).min(1.7).max(zc_lo);
                let zc = place.random_range(zc_lo..=zc_hi);
                let dir = [(face.b[0] - face.a[0]) / len, (face.b[1] - face.a[1]) / len];
                let mut content = stream(seed, 3, u64::from(room.poster_set), k as u64);
                for _ in 0..per_poster {
                    let u = content.random_range(-0.5 * pw..0.5 * pw);
                    let v = content.random_range(-0.5 * ph..0.5 * ph);
                    let d = random_descriptor(&mut content);
                    let s = centre + u;
                    let p = [
                        face.a[0] + s * dir[0] + FACE_OFFSET * face.normal[0],
                        face.a[1] + s * dir[1] + FACE_OFFSET * face.normal[1],
                        zc + v,
                    ];
                    landmarks.push(new_landmark(
                        &mut content,
                        p,
                        face.normal,
                        ri,
                        d,
                        Some((room.poster_set, k as u32)),
                    ));
                }
            }
        }
        let mut by_room = vec![Vec::new(); plan.rooms.len()];
        for (i, l) in landmarks.iter().enumerate() {
            if let Some(list) = by_room.get_mut(l.room) {
                list.push(i as u32);
            }
        }
        let doors = (0..plan.doors.len())
            .filter_map(|k| {
                let d = plan.doors.get(k)?;
                let (r1, r2) = plan.door_rooms(k)?;
                // The wall of the door: along x when both rooms share a y edge.
                let axis = if (plan.rooms[r1].max[1] - d.at[1]).abs() <= PLAN_EPS
                    || (plan.rooms[r1].min[1] - d.at[1]).abs() <= PLAN_EPS
                {
                    Axis::X
                } else {
                    Axis::Y
                };
                let (along, across) = match axis {
                    Axis::X => (0, 1),
                    Axis::Y => (1, 0),
                };
                Some(DoorGap {
                    along,
                    across,
                    line: d.at[across],
                    centre: d.at[along],
                    half: 0.5 * d.width,
                    rooms: (r1, r2),
                })
            })
            .collect();
        Ok(LandmarkScene {
            plan: plan.clone(),
            params: *params,
            walls,
            landmarks,
            by_room,
            doors,
        })
    }

    /// The landmarks; an [`Observation`]'s ids index this slice.
    pub fn landmarks(&self) -> &[Landmark] {
        &self.landmarks
    }

    /// Number of landmarks.
    pub fn len(&self) -> usize {
        self.landmarks.len()
    }

    /// Whether there are no landmarks.
    pub fn is_empty(&self) -> bool {
        self.landmarks.is_empty()
    }

    /// The parameters the scene was generated with.
    pub fn params(&self) -> &LandmarkParams {
        &self.params
    }

    /// The floor plan.
    pub fn plan(&self) -> &FloorPlan {
        &self.plan
    }

    /// Whether the segment from `c` (in room `room`) to landmark position `q` (in room `target`)
    /// crosses no wall: walks from room to room through doors.
    fn line_of_sight(&self, mut room: usize, mut c: [f64; 2], q: [f64; 2], target: usize) -> bool {
        let d = [q[0] - c[0], q[1] - c[1]];
        for _ in 0..=self.plan.rooms.len() {
            if room == target {
                return true;
            }
            let Some(r) = self.plan.rooms.get(room) else {
                return false;
            };
            // Where the segment leaves the rectangle of `room`.
            let mut t_exit = f64::INFINITY;
            let mut exit_axis = 0;
            for a in 0..2 {
                let t = if d[a] > 0.0 {
                    (r.max[a] - c[a]) / d[a]
                } else if d[a] < 0.0 {
                    (r.min[a] - c[a]) / d[a]
                } else {
                    f64::INFINITY
                };
                if t < t_exit {
                    t_exit = t;
                    exit_axis = a;
                }
            }
            if !(t_exit < 1.0) {
                // The landmark is inside this room's rectangle but belongs to another room:
                // cannot happen for a valid plan; be conservative.
                return false;
            }
            let t = t_exit.max(0.0);
            let e = [c[0] + t * d[0], c[1] + t * d[1]];
            let line = if d[exit_axis] > 0.0 {
                r.max[exit_axis]
            } else {
                r.min[exit_axis]
            };
            let next = self.doors.iter().find_map(|g| {
                let (r1, r2) = g.rooms;
                (g.across == exit_axis
                    && (g.line - line).abs() <= PLAN_EPS
                    && e.get(g.along)
                        .is_some_and(|&x| (x - g.centre).abs() < g.half)
                    && (r1 == room || r2 == room))
                    .then_some(if r1 == room { r2 } else { r1 })
            });
            match next {
                Some(n) => {
                    room = n;
                    c = e;
                }
                None => return false,
            }
        }
        false
    }

    /// What a camera `height` metres above the floor at `pose` sees (see the module docs),
    /// with the noise seeded by `seed`.
    ///
    /// Each visible landmark (in range, line of sight free, in front of its face, projecting
    /// inside the image with a keypoint scale of at least `min_scale` pixels) is detected with
    /// probability `1 − dropout`; its keypoint is `camera.project` of the landmark in the camera
    /// frame plus N(0, `pixel_sigma`²) per coordinate (columns wrap on panoramas; keypoints pushed
    /// outside a non-wrapping image are dropped); its descriptor is the base plus per-component
    /// noise. At most `max_features` are kept (highest `strength × scale`, ties by id); features
    /// are in ascending landmark id.
    ///
    /// Errors: non-finite pose or height ([`NonFinite`](topomap_traits::ErrorKind::NonFinite));
    /// the position outside the building or within 1 mm of a wall, the height outside
    /// `(0, wall_height)`, or bad `params` ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)).
    ///
    /// Complexity: O(landmarks of the rooms within range + 128 · features).
    pub fn observe(
        &self,
        pose: &Pose2,
        camera: &dyn CameraModel,
        height: f64,
        params: &ObserveParams,
        seed: u64,
    ) -> Result<Observation> {
        params.check()?;
        if !(pose.is_finite() && height.is_finite()) {
            return Err(Error::non_finite(format!(
                "pose {pose:?} or height {height} is not finite"
            )));
        }
        if !(height > 0.0 && height < self.plan.wall_height) {
            return Err(Error::invalid(format!(
                "camera height {height} is not between the floor and the ceiling ({})",
                self.plan.wall_height
            )));
        }
        let c2 = pose.position();
        let Some(room) = self.plan.room_at(c2) else {
            return Err(Error::invalid(format!(
                "camera position {c2:?} is outside the building"
            )));
        };
        if clearance_to(&self.walls, c2) < 1e-3 {
            return Err(Error::invalid(format!(
                "camera position {c2:?} is on a wall"
            )));
        }
        let world_to_cam = pose.camera_to_world().inverse();
        let centre = Point3::new(pose.x, pose.y, height);
        let res = camera.angular_resolution();
        let wraps = camera.wraps_horizontally();
        let width = f64::from(camera.width());
        let range2 = params.max_range * params.max_range;

        // Visible candidates: (id, pixel, scale, cos incidence).
        let mut seen: Vec<(u32, f64, f64, f64, f64)> = Vec::new();
        for (ri, r) in self.plan.rooms.iter().enumerate() {
            // Skip rooms entirely out of range.
            let dx = (r.min[0] - c2[0]).max(c2[0] - r.max[0]).max(0.0);
            let dy = (r.min[1] - c2[1]).max(c2[1] - r.max[1]).max(0.0);
            if dx * dx + dy * dy > range2 {
                continue;
            }
            let Some(list) = self.by_room.get(ri) else {
                continue;
            };
            for &id in list {
                let Some(l) = self.landmarks.get(id as usize) else {
                    continue;
                };
                let v = Vector3::new(
                    l.position[0] - centre.x,
                    l.position[1] - centre.y,
                    l.position[2] - centre.z,
                );
                let dist2 = v.norm_squared();
                if dist2 > range2 || !(dist2 > 0.0) {
                    continue;
                }
                // In front of the face.
                let facing = -(v.x * l.normal[0] + v.y * l.normal[1]);
                if facing <= 0.0 {
                    continue;
                }
                let dist = dist2.sqrt();
                let cos_inc = facing / dist;
                if cos_inc < params.min_cos_incidence {
                    continue;
                }
                let scale = self.feature_size_px(dist, res);
                if scale < params.min_scale {
                    continue;
                }
                let dir = world_to_cam * v;
                let Some(px) = camera.project(&dir) else {
                    continue;
                };
                if !camera.contains(px) {
                    continue;
                }
                if ri != room && !self.line_of_sight(room, c2, [l.position[0], l.position[1]], ri) {
                    continue;
                }
                seen.push((id, px.x, px.y, scale, cos_inc));
            }
        }
        seen.sort_by_key(|s| s.0);

        let mut rng = ChaCha8Rng::seed_from_u64(mix(seed ^ 0x6F62_7365_7276_6521));
        // Dropout and pixel noise, in id order.
        let mut kept: Vec<(u32, Keypoint, f64)> = Vec::with_capacity(seen.len());
        for &(id, x, y, scale, cos_inc) in &seen {
            let drop = rng.random::<f64>() < params.dropout;
            let nx = standard_normal(&mut rng) * params.pixel_sigma;
            let ny = standard_normal(&mut rng) * params.pixel_sigma;
            if drop {
                continue;
            }
            let mut px = x + nx;
            let py = y + ny;
            if wraps {
                px = (px + 0.5).rem_euclid(width) - 0.5;
            }
            if !camera.contains(nalgebra::Point2::new(px, py)) {
                continue;
            }
            let Some(l) = self.landmarks.get(id as usize) else {
                continue;
            };
            let kp = Keypoint {
                x: px as f32,
                y: py as f32,
                scale: scale as f32,
                orientation: l.orientation,
                response: l.strength * (scale as f32).min(8.0) / 8.0,
                octave: (scale.log2().floor() as i32).max(-1),
            };
            kept.push((id, kp, cos_inc));
        }
        if kept.len() > params.max_features {
            let mut order: Vec<usize> = (0..kept.len()).collect();
            order.sort_by(|&a, &b| {
                kept[b]
                    .1
                    .response
                    .total_cmp(&kept[a].1.response)
                    .then(kept[a].0.cmp(&kept[b].0))
            });
            order.truncate(params.max_features);
            order.sort_unstable();
            kept = order
                .into_iter()
                .filter_map(|i| kept.get(i).copied())
                .collect();
        }
        // Descriptor noise, in id order of the kept features.
        let mut keypoints = Vec::with_capacity(kept.len());
        let mut descriptors = Vec::with_capacity(kept.len());
        let mut ids = Vec::with_capacity(kept.len());
        for (id, kp, cos_inc) in kept {
            let Some(l) = self.landmarks.get(id as usize) else {
                continue;
            };
            let sigma = params.descriptor_sigma * (2.0 - cos_inc);
            let mut d = l.descriptor.0;
            if sigma > 0.0 {
                let mut fast = SplitMix(rng.random());
                for pair in d.chunks_mut(2) {
                    let n = fast_normals(&mut fast);
                    for (x, z) in pair.iter_mut().zip(n) {
                        // `as u8` saturates: negative → 0, above 255 → 255.
                        *x = (f64::from(*x) + sigma * z + 0.5) as u8;
                    }
                }
            }
            keypoints.push(kp);
            descriptors.push(Sift(d));
            ids.push(id);
        }
        Ok(Observation {
            features: FeatureSet::new(keypoints, descriptors)?,
            landmarks: ids,
        })
    }

    fn feature_size_px(&self, dist: f64, res: f64) -> f64 {
        self.params.feature_size / dist / res
    }
}

/// `n` random poses covering the building: a room chosen with probability proportional to its
/// area (only rooms wider than `2·clearance` both ways), a position uniform in the room at least
/// `clearance` from its edges (hence from every wall), a heading uniform in `[−π, π)`.
/// Poses are small (24 bytes); a scale test keeps them and streams the observations.
///
/// Errors: the plan fails [`FloorPlan::check`]; `clearance` negative or not finite; no room
/// fits the clearance ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)).
pub fn sample_poses(plan: &FloorPlan, n: usize, clearance: f64, seed: u64) -> Result<Vec<Pose2>> {
    plan.check()?;
    if !(clearance.is_finite() && clearance >= 0.0) {
        return Err(Error::invalid(format!(
            "clearance must be finite and non-negative, got {clearance}"
        )));
    }
    let rooms: Vec<(usize, f64)> = plan
        .rooms
        .iter()
        .enumerate()
        .filter(|(_, r)| {
            r.max[0] - r.min[0] > 2.0 * clearance && r.max[1] - r.min[1] > 2.0 * clearance
        })
        .map(|(i, r)| {
            (
                i,
                (r.max[0] - r.min[0] - 2.0 * clearance) * (r.max[1] - r.min[1] - 2.0 * clearance),
            )
        })
        .collect();
    let total: f64 = rooms.iter().map(|r| r.1).sum();
    if rooms.is_empty() || !(total > 0.0) {
        return Err(Error::invalid(format!(
            "no room is wider than twice the clearance {clearance}"
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(mix(seed ^ 0x706F_7365_7321));
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let mut pick = rng.random::<f64>() * total;
        let mut chosen = rooms[0].0;
        for &(i, a) in &rooms {
            chosen = i;
            if pick < a {
                break;
            }
            pick -= a;
        }
        let r = &plan.rooms[chosen];
        let x =
            r.min[0] + clearance + rng.random::<f64>() * (r.max[0] - r.min[0] - 2.0 * clearance);
        let y =
            r.min[1] + clearance + rng.random::<f64>() * (r.max[1] - r.min[1] - 2.0 * clearance);
        let theta = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        out.push(Pose2::new(x, y, theta));
    }
    Ok(out)
}

/// `n` poses along a robot tour of the building, `spacing` metres apart: random waypoints
/// ([`sample_poses`] with `clearance`, seeded by `seed`) joined by the shortest collision-free
/// paths of a disk of radius `clearance` ([`FreeSpace::shortest_path`]), walked at constant
/// speed, heading along the path. Unlike independent samples, a tour passes through the doors,
/// so consecutive poses always overlap in view — what a scale test of a mapping pipeline needs
/// for a graph connected across rooms.
///
/// ```
/// use topomap_sim::{floorplan::FloorPlan, landmarks::tour_poses};
/// let poses = tour_poses(&FloorPlan::office(), 500, 0.1, 0.25, 1)?;
/// assert_eq!(poses.len(), 500);
/// assert!(poses.windows(2).all(|w| w[0].distance(&w[1]) <= 0.1 + 1e-9));
/// # Ok::<(), topomap_traits::Error>(())
/// ```
///
/// Errors: `spacing` not finite and positive; those of [`sample_poses`] and [`FreeSpace::new`]
/// ([`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter)); a waypoint not reachable
/// from the previous one (a door narrower than `2·clearance`) is skipped, and if none of 1000
/// tries is reachable the call fails with [`Degenerate`](topomap_traits::ErrorKind::Degenerate).
///
/// Complexity: O(n) poses plus one shortest-path query per waypoint (about one per 5 m of tour).
pub fn tour_poses(
    plan: &FloorPlan,
    n: usize,
    spacing: f64,
    clearance: f64,
    seed: u64,
) -> Result<Vec<Pose2>> {
    if !(spacing.is_finite() && spacing > 0.0) {
        return Err(Error::invalid(format!(
            "spacing must be finite and positive, got {spacing}"
        )));
    }
    // The waypoints keep `clearance` from the walls; the paths a little less, so the
    // waypoints are strictly inside the free space of the path search.
    let space = FreeSpace::new(plan, (0.9 * clearance).max(1e-3))?;
    let mut out = Vec::with_capacity(n);
    let mut wp_seed = mix(seed ^ 0x746F_7572);
    let mut waypoints = sample_poses(plan, 64, clearance, wp_seed)?.into_iter();
    let mut next_waypoint = move || -> Result<Pose2> {
        loop {
            if let Some(p) = waypoints.next() {
                return Ok(p);
            }
            wp_seed = mix(wp_seed);
            waypoints = sample_poses(plan, 64, clearance, wp_seed)?.into_iter();
        }
    };
    let mut at = next_waypoint()?.position();
    // Distance still to walk before the next pose is emitted.
    let mut carry = 0.0;
    let mut failures = 0;
    while out.len() < n {
        let goal = next_waypoint()?.position();
        let Some(path) = space.shortest_path(at, goal)? else {
            failures += 1;
            if failures > 1000 {
                return Err(Error::new(
                    topomap_traits::ErrorKind::Degenerate,
                    "tour_poses: no waypoint is reachable",
                ));
            }
            continue;
        };
        failures = 0;
        for w in path.points.windows(2) {
            let (a, b) = (w[0], w[1]);
            let len = (b[0] - a[0]).hypot(b[1] - a[1]);
            if len <= 0.0 {
                continue;
            }
            let theta = (b[1] - a[1]).atan2(b[0] - a[0]);
            let mut s = carry;
            while s < len && out.len() < n {
                let f = s / len;
                out.push(Pose2::new(
                    a[0] + f * (b[0] - a[0]),
                    a[1] + f * (b[1] - a[1]),
                    theta,
                ));
                s += spacing;
            }
            carry = s - len;
        }
        at = goal;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descriptor_distances_separate_same_and_different_landmarks() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let base: Vec<Sift> = (0..200).map(|_| random_descriptor(&mut rng)).collect();
        let mut diff = Vec::new();
        for i in 0..base.len() {
            for j in (i + 1)..base.len() {
                diff.push(topomap_traits::Descriptor::distance_sq(&base[i], &base[j]).sqrt());
            }
        }
        diff.sort_by(f32::total_cmp);
        let noisy = |d: &Sift, rng: &mut ChaCha8Rng| {
            let mut o = d.0;
            let mut fast = SplitMix(rng.random());
            for pair in o.chunks_mut(2) {
                let n = fast_normals(&mut fast);
                for (x, z) in pair.iter_mut().zip(n) {
                    *x = (f64::from(*x) + 6.0 * z + 0.5) as u8;
                }
            }
            Sift(o)
        };
        let mut same: Vec<f32> = base
            .iter()
            .map(|d| {
                let a = noisy(d, &mut rng);
                let b = noisy(d, &mut rng);
                topomap_traits::Descriptor::distance_sq(&a, &b).sqrt()
            })
            .collect();
        same.sort_by(f32::total_cmp);
        let (d_min, d_med) = (diff[0], diff[diff.len() / 2]);
        let (s_med, s_max) = (same[same.len() / 2], same[same.len() - 1]);
        println!(
            "different: min {d_min:.0} median {d_med:.0}; same: median {s_med:.0} max {s_max:.0}"
        );
        assert!(s_max < 0.5 * d_min, "{s_max} vs {d_min}");
        assert!(d_med > 330.0 && d_med < 480.0, "{d_med}");
        // Norm about 512 like real SIFT.
        let n = base[0]
            .0
            .iter()
            .map(|&x| f32::from(x).powi(2))
            .sum::<f32>()
            .sqrt();
        assert!((n - 512.0).abs() < 10.0, "{n}");
    }

    #[test]
    fn fast_normals_have_unit_variance() {
        let mut rng = SplitMix(2);
        let n = 20000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            for z in fast_normals(&mut rng) {
                s += z;
                s2 += z * z;
            }
        }
        let m = s / (2 * n) as f64;
        let v = s2 / (2 * n) as f64 - m * m;
        assert!(m.abs() < 0.02 && (v - 1.0).abs() < 0.03, "{m} {v}");
    }

    #[test]
    fn sample_poses_are_free_and_cover_every_room() {
        let plan = FloorPlan::office();
        let walls = plan.walls();
        let poses = sample_poses(&plan, 2000, 0.3, 4).unwrap();
        let mut per_room = vec![0; plan.rooms.len()];
        for p in &poses {
            assert!(clearance_to(&walls, p.position()) >= 0.3 - 1e-12);
            per_room[plan.room_at(p.position()).unwrap()] += 1;
        }
        assert!(per_room.iter().all(|&c| c > 50), "{per_room:?}");
        assert_eq!(poses, sample_poses(&plan, 2000, 0.3, 4).unwrap());
        assert!(sample_poses(&plan, 1, 10.0, 4).is_err());
        assert!(sample_poses(&plan, 1, f64::NAN, 4).is_err());
    }

    #[test]
    fn tour_poses_are_evenly_spaced_in_free_space_and_pass_every_door() {
        let plan = FloorPlan::office();
        let walls = plan.walls();
        let poses = tour_poses(&plan, 3000, 0.1, 0.25, 8).unwrap();
        assert_eq!(poses.len(), 3000);
        let mut per_room = vec![0; plan.rooms.len()];
        for p in &poses {
            assert!(p.is_finite());
            // The paths keep 0.9 × clearance from the walls (corner arcs slightly more).
            assert!(clearance_to(&walls, p.position()) >= 0.9 * 0.25 - 1e-9);
            per_room[plan.room_at(p.position()).unwrap()] += 1;
        }
        assert!(per_room.iter().all(|&c| c > 20), "{per_room:?}");
        // Consecutive poses are at most `spacing` apart (less across a path vertex), and the
        // tour moves on.
        let mut total = 0.0;
        for w in poses.windows(2) {
            let d = w[0].distance(&w[1]);
            assert!(d <= 0.1 + 1e-9, "step {d}");
            total += d;
        }
        assert!(total > 0.9 * 0.1 * 2999.0, "tour length {total}");
        // Every office is entered through its door: some pose lies within 0.3 m of each door.
        for d in &plan.doors {
            assert!(
                poses
                    .iter()
                    .any(|p| (p.x - d.at[0]).hypot(p.y - d.at[1]) < 0.3),
                "door at {:?} never passed",
                d.at
            );
        }
        assert_eq!(poses, tour_poses(&plan, 3000, 0.1, 0.25, 8).unwrap());
        assert!(tour_poses(&plan, 10, 0.0, 0.25, 8).is_err());
        assert!(tour_poses(&plan, 10, f64::NAN, 0.25, 8).is_err());
        assert!(tour_poses(&plan, 10, 0.1, 10.0, 8).is_err());
    }
}
