//! The real sets of `../shared/data` with ground truth, loaded into one shape: images with their
//! camera spec, intrinsics and camera-to-world pose, rooms where the set has them, and the pairs
//! whose relative pose is checked against the truth (topomap's verifier and OpenCV's
//! essential-matrix pipeline side by side).
//!
//! | set | camera | truth | map | pairs |
//! |---|---|---|---|---|
//! | ZInD sample tour | equirect 2048×1024 | poses, rooms | yes | panoramas of one room |
//! | TUM fr3 long office | pinhole 640×480 | mocap | yes | frames 1 and 2 apart |
//! | TUM fr1 rpy | distorted pinhole | mocap | yes | consecutive frames |
//! | Strecha fountain-P11, castle-P19 | pinhole 1536×1024 | calibrated cameras | yes | views 1 and 2 apart |
//! | ScanNet (SuperGlue's 15 pairs) | pinhole 1296×968 | poses | no | the 15 pairs |

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Quaternion, Rotation3, Unit, UnitQuaternion, Vector3};
use topomap_conformance::data::{shared_data, tum_frames};
use topomap_traits::RelativePose;

/// One image of a real set.
#[derive(Debug, Clone)]
pub struct RealImage {
    /// The file.
    pub path: PathBuf,
    /// Unique name in the set (the file name).
    pub name: String,
    /// The camera spec (see `topomap_geometry::camera_spec`).
    pub camera: String,
    /// Pinhole intrinsics `K`, for the OpenCV side (`None` for panoramas).
    pub k: Option<Matrix3<f64>>,
    /// OpenCV distortion `k1 k2 p1 p2 k3`.
    pub distortion: [f64; 5],
    /// Camera-to-world rotation (columns: the camera axes, x right, y down, z forward).
    pub rotation: Rotation3<f64>,
    /// Camera centre in the world, metres.
    pub centre: Vector3<f64>,
    /// Room index (sets with rooms).
    pub room: Option<u32>,
    /// Room name.
    pub room_name: Option<String>,
}

/// A real set.
#[derive(Debug, Clone)]
pub struct RealSet {
    /// Name for the table.
    pub name: String,
    /// Camera model name for the table.
    pub camera: String,
    /// The images.
    pub images: Vec<RealImage>,
    /// Pairs `(i, j)` whose relative pose is checked against the truth.
    pub pairs: Vec<(usize, usize)>,
    /// Whether a map of the whole set is built and evaluated.
    pub map: bool,
    /// Whether the images are upright (gravity along +y), so that ground-plane positions and
    /// headings are meaningful.
    pub upright: bool,
}

impl RealSet {
    /// The true relative pose from image `i` to image `j` (`X_j = R·X_i + t`, `|t| = 1`) and the
    /// baseline in metres; `None` for coincident centres or an index out of range.
    pub fn relative(&self, i: usize, j: usize) -> Option<(RelativePose, f64)> {
        relative(self.images.get(i)?, self.images.get(j)?)
    }
}

/// The true relative pose between two images and their baseline.
pub fn relative(a: &RealImage, b: &RealImage) -> Option<(RelativePose, f64)> {
    let rotation = b.rotation.inverse() * a.rotation;
    let t = b.rotation.inverse() * (a.centre - b.centre);
    let d = t.norm();
    (d > 1e-9).then(|| {
        (
            RelativePose {
                rotation,
                translation: Unit::new_unchecked(t / d),
            },
            d,
        )
    })
}

fn read(path: &Path) -> Result<String, String> {
    std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))
}

fn numbers(path: &Path, line: &str, k: usize) -> Result<Vec<f64>, String> {
    line.split_whitespace()
        .map(|t| {
            t.parse::<f64>()
                .map_err(|_| format!("{}:{}: bad number {t:?}", path.display(), k + 1))
        })
        .collect()
}

fn pinhole_spec(k: &Matrix3<f64>, d: &[f64; 5]) -> String {
    let mut s = format!(
        "pinhole:fx={},fy={},cx={},cy={}",
        k[(0, 0)],
        k[(1, 1)],
        k[(0, 2)],
        k[(1, 2)]
    );
    if d.iter().any(|&v| v != 0.0) {
        s.push_str(&format!(
            ",k1={},k2={},p1={},p2={},k3={}",
            d[0], d[1], d[2], d[3], d[4]
        ));
    }
    s
}

fn k_matrix(fx: f64, fy: f64, cx: f64, cy: f64) -> Matrix3<f64> {
    Matrix3::new(fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0)
}

/// Pairs `(i, i + d)` for `d` in `steps`.
fn sequence_pairs(n: usize, steps: &[usize]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for &d in steps {
        for i in 0..n.saturating_sub(d) {
            out.push((i, i + d));
        }
    }
    out.sort_unstable();
    out
}

fn tum(
    dir: &Path,
    name: &str,
    k: Matrix3<f64>,
    d: [f64; 5],
    steps: &[usize],
) -> Result<RealSet, String> {
    let frames = tum_frames(dir)?;
    let camera = pinhole_spec(&k, &d);
    let images: Vec<RealImage> = frames
        .into_iter()
        .map(|f| RealImage {
            name: f
                .image
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
            path: f.image,
            camera: camera.clone(),
            k: Some(k),
            distortion: d,
            rotation: f.rotation.to_rotation_matrix(),
            centre: f.centre,
            room: None,
            room_name: None,
        })
        .collect();
    let pairs = sequence_pairs(images.len(), steps);
    Ok(RealSet {
        name: name.into(),
        camera: "pinhole".into(),
        images,
        pairs,
        map: true,
        upright: false,
    })
}

fn strecha(dir: &Path, name: &str) -> Result<RealSet, String> {
    let cams = dir.join("gt_dense_cameras");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&cams)
        .map_err(|e| format!("{}: {e}", cams.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "camera"))
        .collect();
    files.sort();
    let mut images = Vec::new();
    for f in files {
        let text = read(&f)?;
        let rows: Vec<Vec<f64>> = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(k, l)| numbers(&f, l, k))
            .collect::<Result<_, _>>()?;
        if rows.len() < 8 || rows[..8].iter().any(|r| r.len() < 3) {
            return Err(format!(
                "{}: expected 9 lines of a Strecha camera",
                f.display()
            ));
        }
        let k = Matrix3::from_fn(|r, c| rows[r][c]);
        let rot = Matrix3::from_fn(|r, c| rows[4 + r][c]);
        let centre = Vector3::new(rows[7][0], rows[7][1], rows[7][2]);
        let stem = f
            .file_name()
            .map(|n| n.to_string_lossy().trim_end_matches(".camera").to_string())
            .unwrap_or_default();
        let d = [0.0; 5];
        images.push(RealImage {
            path: dir.join("images").join(&stem),
            name: stem,
            camera: pinhole_spec(&k, &d),
            k: Some(k),
            distortion: d,
            rotation: Rotation3::from_matrix(&rot),
            centre,
            room: None,
            room_name: None,
        });
    }
    let pairs = sequence_pairs(images.len(), &[1, 2]);
    Ok(RealSet {
        name: name.into(),
        camera: "pinhole".into(),
        images,
        pairs,
        map: true,
        upright: false,
    })
}

fn scannet(dir: &Path) -> Result<RealSet, String> {
    let f = dir.join("scannet_sample_pairs_with_gt.txt");
    let text = read(&f)?;
    let mut images = Vec::new();
    let mut pairs = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let t: Vec<&str> = line.split_whitespace().collect();
        if t.is_empty() {
            continue;
        }
        if t.len() < 4 + 18 + 16 {
            return Err(format!("{}:{}: too few fields", f.display(), k + 1));
        }
        let v = numbers(&f, &t[4..].join(" "), k)?;
        let ka = Matrix3::from_fn(|r, c| v[r * 3 + c]);
        let kb = Matrix3::from_fn(|r, c| v[9 + r * 3 + c]);
        let tm = |r: usize, c: usize| v[18 + r * 4 + c];
        // X_1 = R X_0 + t; camera 0 is the world frame.
        let r01 = Matrix3::from_fn(tm);
        let t01 = Vector3::new(tm(0, 3), tm(1, 3), tm(2, 3));
        let rot_b = Rotation3::from_matrix(&r01).inverse(); // camera-to-world of camera 1
        let centre_b = -(rot_b * t01);
        let d = [0.0; 5];
        let i = images.len();
        for (name, k, rotation, centre) in [
            (t[0], ka, Rotation3::identity(), Vector3::zeros()),
            (t[1], kb, rot_b, centre_b),
        ] {
            images.push(RealImage {
                path: dir.join("scannet_sample_images").join(name),
                name: name.to_string(),
                camera: pinhole_spec(&k, &d),
                k: Some(k),
                distortion: d,
                rotation,
                centre,
                room: None,
                room_name: None,
            });
        }
        pairs.push((i, i + 1));
    }
    Ok(RealSet {
        name: "ScanNet pairs (hard)".into(),
        camera: "pinhole".into(),
        images,
        pairs,
        map: false,
        upright: false,
    })
}

fn zind(dir: &Path) -> Result<RealSet, String> {
    let poses = dir.join("poses_c2w_rh.txt");
    let text = read(&poses)?;
    let rooms_csv = dir.join("poses.csv");
    let rooms_text = read(&rooms_csv)?;
    // image file → complete room
    let mut room_of = std::collections::BTreeMap::new();
    for (k, line) in rooms_text.lines().enumerate().skip(1) {
        let t: Vec<&str> = line.split(',').collect();
        if t.len() < 4 {
            return Err(format!("{}:{}: too few fields", rooms_csv.display(), k + 1));
        }
        let file = t[0].rsplit('/').next().unwrap_or(t[0]).to_string();
        room_of.insert(file, t[3].to_string());
    }
    let mut room_names: Vec<String> = room_of.values().cloned().collect();
    room_names.sort();
    room_names.dedup();
    let mut images = Vec::new();
    for (k, line) in text.lines().enumerate() {
        if line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let t: Vec<&str> = line.split_whitespace().collect();
        if t.len() < 8 {
            return Err(format!("{}:{}: too few fields", poses.display(), k + 1));
        }
        let v = numbers(&poses, &t[1..8].join(" "), k)?;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(v[6], v[3], v[4], v[5]));
        let room_name = room_of.get(t[0]).cloned();
        images.push(RealImage {
            path: dir.join("panos").join(t[0]),
            name: t[0].to_string(),
            camera: "equirect".into(),
            k: None,
            distortion: [0.0; 5],
            rotation: q.to_rotation_matrix(),
            centre: Vector3::new(v[0], v[1], v[2]),
            room: room_name
                .as_ref()
                .and_then(|r| room_names.iter().position(|n| n == r))
                .map(|r| r as u32),
            room_name,
        });
    }
    let mut pairs = Vec::new();
    for i in 0..images.len() {
        for j in i + 1..images.len() {
            if images[i].room.is_some() && images[i].room == images[j].room {
                pairs.push((i, j));
            }
        }
    }
    Ok(RealSet {
        name: "ZInD tour (real 360°)".into(),
        camera: "equirect".into(),
        images,
        pairs,
        map: true,
        upright: true,
    })
}

/// Every real set present in `../shared/data`, each `Ok` or the error of its loader; sets whose
/// folder is absent are left out (and named in the second list).
pub fn real_sets() -> (Vec<Result<RealSet, String>>, Vec<&'static str>) {
    let mut sets = Vec::new();
    let mut missing = Vec::new();
    let mut add =
        |folder: &'static str, f: &dyn Fn(&Path) -> Result<RealSet, String>| match shared_data(
            folder,
        ) {
            Some(d) => sets.push(f(&d)),
            None => missing.push(folder),
        };
    add("zind_sample_tour_000", &zind);
    add("tum_fr3_long_office_household_sparse", &|d| {
        tum(
            d,
            "TUM fr3 long office",
            k_matrix(535.4, 539.2, 320.1, 247.6),
            [0.0; 5],
            &[1, 2],
        )
    });
    add("tum_fr1_rpy_every8th", &|d| {
        tum(
            d,
            "TUM fr1 rpy (rotation)",
            k_matrix(517.3, 516.5, 318.6, 255.3),
            [0.2624, -0.9531, -0.0054, 0.0026, 1.1633],
            &[1],
        )
    });
    add("strecha_mvs", &|d| {
        strecha(&d.join("fountain-P11"), "Strecha fountain-P11")
    });
    add("strecha_mvs", &|d| {
        strecha(&d.join("castle-P19"), "Strecha castle-P19")
    });
    add("scannet_superglue_samples", &scannet);
    (sets, missing)
}

/// A real set's run: its row and a few of its images (for the unrelated pairs).
pub struct RealRun {
    /// The table row.
    pub row: crate::row::Row,
    /// Up to eight images of the set, evenly spaced.
    pub samples: Vec<topomap_map::build::Extracted>,
}

/// The pose a verification determined: its model's pose when the outcome says the pose is
/// known ([`Outcome::Verified`](topomap_traits::Outcome::Verified)).
pub fn determined_pose(v: &topomap_traits::Verification) -> Option<RelativePose> {
    (v.outcome == topomap_traits::Outcome::Verified)
        .then(|| v.model.as_ref().and_then(|m| m.pose))
        .flatten()
}

/// Pose statistics of `estimates` (one per pair) against the truth, over the pairs with a true
/// baseline of at least [`MIN_POSE_BASELINE`](crate::collection::MIN_POSE_BASELINE).
pub fn pose_stats(
    set: &RealSet,
    pairs: &[(usize, usize)],
    estimates: &[Option<RelativePose>],
) -> crate::row::PoseStats {
    use crate::collection::{MIN_POSE_BASELINE, pose_is_wrong};
    use topomap_robust::sigma::median_in_place;
    let mut s = crate::row::PoseStats::default();
    let (mut rot, mut dir) = (Vec::new(), Vec::new());
    for (&(a, b), est) in pairs.iter().zip(estimates) {
        let Some((truth, baseline)) = set.relative(a, b) else {
            continue;
        };
        if baseline < MIN_POSE_BASELINE {
            continue;
        }
        s.pairs += 1;
        match est {
            None => s.no_pose += 1,
            Some(p) => {
                rot.push(p.rotation_error(&truth));
                dir.push(p.translation_error(&truth));
                if pose_is_wrong(p, &truth) {
                    s.wrong += 1;
                }
            }
        }
    }
    s.rotation_median = median_in_place(&mut rot);
    s.direction_median = median_in_place(&mut dir);
    s
}

/// Extracts, maps (when the set asks for it) and measures `set` with `config`; the ground-truth
/// pairs go through the config's matcher and verifier, and through OpenCV when the anchors
/// virtualenv is there (the note says when it is not).
///
/// Errors: an image that cannot be read, and the errors of the map build and evaluations.
pub fn run_real(
    set: &RealSet,
    config: &topomap_map::BuildConfig,
) -> topomap_traits::Result<(RealRun, Option<String>)> {
    use topomap_graph::build::{ImageInput, evaluate_pair, pair_seed};
    use topomap_map::build::extract_images;
    use topomap_map::evaluate::TruthPose;
    use topomap_map::map::camera_for;
    use topomap_map::progress::Progress;
    use topomap_traits::{Error, ErrorKind};

    // The set's camera decides an "auto" verifier (and is the map's default camera).
    let config = &topomap_map::BuildConfig {
        camera: set
            .images
            .first()
            .map_or_else(|| config.camera.clone(), |im| im.camera.clone()),
        ..config.clone()
    };
    let pipeline = topomap_map::Pipeline::new(config)?;
    let quiet = Progress::new(true);
    let mut extracted = Vec::with_capacity(set.images.len());
    for im in &set.images {
        let (mut e, skipped) = extract_images(
            std::slice::from_ref(&im.path),
            &im.camera,
            &pipeline,
            &quiet,
        );
        match (e.pop(), skipped.first()) {
            (Some(x), _) => extracted.push(x),
            (None, s) => {
                return Err(Error::new(
                    ErrorKind::Io,
                    format!(
                        "{}: {}: {}",
                        set.name,
                        im.path.display(),
                        s.map_or("not extracted", |s| s.reason.as_str())
                    ),
                ));
            }
        }
    }
    let cameras = extracted
        .iter()
        .map(|e| camera_for(&e.camera, e.width, e.height))
        .collect::<topomap_traits::Result<Vec<_>>>()?;
    let inputs: Vec<ImageInput<'_>> = extracted
        .iter()
        .zip(&cameras)
        .map(|(e, c)| ImageInput::with_camera(&e.features, c.as_dyn()))
        .collect();
    use rayon::prelude::*;
    let matching = config.match_params();
    let estimates: Vec<Option<RelativePose>> = set
        .pairs
        .par_iter()
        .map(|&(a, b)| {
            let r = evaluate_pair(
                (a, &inputs[a]),
                (b, &inputs[b]),
                &*pipeline.matcher,
                &*pipeline.verifier,
                &matching,
                None,
                pair_seed(config.seed, a, b),
            )?;
            Ok(r.verification.as_ref().and_then(determined_pose))
        })
        .collect::<topomap_traits::Result<_>>()?;
    let gt = pose_stats(set, &set.pairs, &estimates);
    let mut note = None;
    let pinhole = set.images.iter().all(|i| i.k.is_some());
    let opencv = if pinhole {
        match crate::anchor::opencv_relpose(&set.images, &set.pairs) {
            Ok(p) => Some(pose_stats(set, &set.pairs, &p)),
            Err(e) => {
                note = Some(format!("{}: OpenCV column skipped: {e}", set.name));
                None
            }
        }
    } else {
        None
    };
    let samples = extracted
        .iter()
        .step_by(extracted.len().div_ceil(8).max(1))
        .cloned()
        .collect();
    let mut row = if set.map {
        let truth = crate::collection::CollectionTruth {
            poses: set
                .images
                .iter()
                .map(|im| {
                    set.upright.then(|| {
                        let f = im.rotation * Vector3::z();
                        TruthPose {
                            x: im.centre.x,
                            y: im.centre.y,
                            theta: f.y.atan2(f.x),
                            room: im.room_name.clone(),
                        }
                    })
                })
                .collect(),
            rooms: set.images.iter().map(|im| im.room).collect(),
            look_alike: Vec::new(),
            covisible: None,
            relative: Box::new(|a, b| set.relative(a, b)),
        };
        let mut c = config.clone();
        c.camera = set
            .images
            .first()
            .map_or(c.camera.clone(), |i| i.camera.clone());
        crate::collection::run_collection(extracted, &c, &truth)?.row
    } else {
        crate::row::Row {
            images: set.images.len(),
            ..crate::row::Row::default()
        }
    };
    row.name = set.name.clone();
    row.camera = set.camera.clone();
    row.gt_poses = Some(gt);
    row.opencv_poses = opencv;
    Ok((RealRun { row, samples }, note))
}
