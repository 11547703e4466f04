//! Shared fixtures of the CLI tests: rendered panoramas of the simulated office in a temp folder,
//! their ground truth, and running the real binary.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use topomap_features::image_io::save_gray_png;
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::pose::Pose2;
use topomap_sim::render::{RenderParams, default_panorama};
use topomap_sim::world::{Scene, World, WorldParams};

/// The camera spec of `default_panorama()` (1024×256, f = 1024/2π, column 0 forward).
pub fn panorama_spec() -> String {
    format!("cylindrical:f={}", 1024.0 / std::f64::consts::TAU)
}

/// A temp directory removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> TempDir {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let dir =
            std::env::temp_dir().join(format!("topomap-cli-{tag}-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if std::env::var_os("TOPOMAP_TEST_KEEP").is_some() {
            eprintln!("kept {}", self.0.display());
            return;
        }
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The office world with default parameters.
pub fn office() -> World {
    World::new(&FloorPlan::office(), &WorldParams::default()).unwrap()
}

/// The office with other textures (a different plan seed): a look-alike building, with coarser
/// textures than the default (`texels_per_metre`) to make it quickly.
pub fn office_variant(seed: u64, texels_per_metre: f64) -> World {
    let mut plan = FloorPlan::office();
    plan.seed = seed;
    for (k, room) in plan.rooms.iter_mut().enumerate() {
        room.style = room.style.wrapping_add(100 * seed as u32 + k as u32);
        room.poster_set = room.poster_set.wrapping_add(100 * seed as u32);
    }
    let params = WorldParams {
        texels_per_metre,
        ..WorldParams::default()
    };
    World::new(&plan, &params).unwrap()
}

/// Renders `pose` in `world` with the default panorama and saves it as PNG at `path`.
pub fn render_to(world: &World, pose: &Pose2, path: &Path) {
    let cam = default_panorama().unwrap();
    let view = world
        .render(pose, &cam, &Scene::default(), &RenderParams::default())
        .unwrap();
    save_gray_png(&view.image, path).unwrap();
}

/// The survey of the tests: a corridor stretch (x 0.8…8, y 1) and office N1 (a 3 × 2 grid), with
/// varied headings. Names sort in survey order.
pub fn survey_poses() -> Vec<(String, Pose2)> {
    let mut out = Vec::new();
    let mut k = 0;
    let mut push = |x: f64, y: f64, out: &mut Vec<(String, Pose2)>| {
        let theta = ((k as f64) * 1.7).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        out.push((format!("img{k:03}.png"), Pose2::new(x, y, theta)));
        k += 1;
    };
    for i in 0..12 {
        push(0.8 + 0.65 * i as f64, 1.0, &mut out);
    }
    push(3.0, 2.5, &mut out);
    for y in [3.6, 5.4] {
        for x in [1.5, 3.0, 4.5] {
            push(x, y, &mut out);
        }
    }
    out
}

/// The room of a test pose.
pub fn room_of(p: &Pose2) -> &'static str {
    if p.y < 2.0 { "corridor" } else { "office N1" }
}

/// Writes `poses` as a truth file at `path`.
pub fn write_truth(poses: &[(String, Pose2)], path: &Path) {
    let mut images = serde_json::Map::new();
    for (name, p) in poses {
        images.insert(
            name.clone(),
            serde_json::json!({"x": p.x, "y": p.y, "theta": p.theta, "room": room_of(p)}),
        );
    }
    std::fs::write(path, serde_json::json!({ "images": images }).to_string()).unwrap();
}

/// Renders `poses` of `world` into `dir`.
pub fn render_all(world: &World, poses: &[(String, Pose2)], dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    for (name, p) in poses {
        render_to(world, p, &dir.join(name));
    }
}

/// Runs the binary with `args`.
pub fn topomap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_topomap"))
        .args(args)
        .output()
        .unwrap()
}

/// Runs the binary with `--json --quiet` and `args`; asserts success and parses stdout.
pub fn topomap_json(args: &[&str]) -> serde_json::Value {
    let mut all = vec!["--json", "--quiet"];
    all.extend_from_slice(args);
    let out = topomap(&all);
    assert!(
        out.status.success(),
        "topomap {all:?} failed ({:?}):\nstdout: {}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.trim().lines().collect();
    // One JSON line; `build --online` prints a `{"frame": …}` line per frame before it.
    let (last, before) = lines.split_last().expect("a JSON line");
    for l in before {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert!(v.get("frame").is_some(), "one JSON line: {text}");
    }
    serde_json::from_str(last).unwrap()
}

/// Runs the binary with `args`, asserts failure with exit code 1 and a stderr that starts with
/// `topomap: error:` and contains every needle; returns stderr.
pub fn topomap_fails(args: &[&str], needles: &[&str]) -> String {
    let out = topomap(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "topomap {args:?}: {err}");
    assert!(err.starts_with("topomap: error: "), "{err}");
    for n in needles {
        assert!(
            err.contains(n),
            "topomap {args:?}: stderr lacks {n:?}: {err}"
        );
    }
    assert!(!err.contains("panicked"), "{err}");
    err
}

/// Runs the binary with `args`, asserts a usage error (exit code 2, clap's message) that contains
/// every needle; returns stderr.
pub fn topomap_usage(args: &[&str], needles: &[&str]) -> String {
    let out = topomap(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "topomap {args:?}: {err}");
    for n in needles {
        assert!(
            err.contains(n),
            "topomap {args:?}: stderr lacks {n:?}: {err}"
        );
    }
    err
}

/// What a build writes into a map: image records (name, camera, width, height, features) and
/// edge records, for record-for-record comparisons.
pub type MapRecords = (
    Vec<(String, String, u32, u32, u32)>,
    Vec<topomap_map::EdgeRecord>,
);

/// The [`MapRecords`] of the map file `map`.
pub fn map_records(map: &Path) -> MapRecords {
    use topomap_map::MapStore;
    let store = topomap_map::SqliteStore::open_read_only(map).unwrap();
    let images = store
        .images()
        .unwrap()
        .into_iter()
        .map(|i| (i.name, i.camera, i.width, i.height, i.n_features))
        .collect();
    (images, store.edges().unwrap())
}

/// The arguments of `topomap --quiet build [--online] --images IMAGES --camera <the panorama
/// spec> --map MAP`.
pub fn build_args(images: &Path, map: &Path, online: bool) -> Vec<String> {
    let mut v: Vec<String> = vec!["--quiet".into(), "build".into()];
    if online {
        v.push("--online".into());
    }
    for (flag, value) in [
        ("--images", s(images).to_string()),
        ("--camera", panorama_spec()),
        ("--map", s(map).to_string()),
    ] {
        v.push(flag.into());
        v.push(value);
    }
    v
}

/// `args` as `&str`s.
pub fn strs(args: &[String]) -> Vec<&str> {
    args.iter().map(String::as_str).collect()
}

/// Keys of a JSON object, sorted.
pub fn keys(v: &serde_json::Value) -> Vec<String> {
    let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
    k.sort();
    k
}

/// `path` as `&str`.
pub fn s(path: &Path) -> &str {
    path.to_str().unwrap()
}
