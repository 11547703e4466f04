//! Outputs never land on inputs, failures are machine-readable, and a failed build leaves no
//! file behind.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::path::Path;

use common::*;

/// A small batch map of four office panoramas, and its image folder.
fn small_map(tmp: &TempDir) -> (std::path::PathBuf, std::path::PathBuf) {
    let images = tmp.path().join("images");
    let poses: Vec<_> = survey_poses().into_iter().take(4).collect();
    render_all(&office(), &poses, &images);
    let map = tmp.path().join("map.sqlite");
    topomap_json(&strs(&build_args(&images, &map, false))[1..]);
    (map, images)
}

/// Runs with `--json`; asserts exit code `code` and one JSON error object on stdout; returns it.
fn json_error(args: &[&str], code: i32) -> serde_json::Value {
    let mut all = vec!["--json", "--quiet"];
    all.extend_from_slice(args);
    let out = topomap(&all);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(code), "{all:?}: {stdout}");
    assert_eq!(stdout.trim().lines().count(), 1, "{stdout}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let e = &v["error"];
    assert!(e["kind"].is_string() && e["message"].is_string(), "{v}");
    assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));
    v
}

#[test]
fn export_refuses_to_write_onto_its_map_or_a_foreign_file() {
    let tmp = TempDir::new("outputs-export");
    let (map, images) = small_map(&tmp);
    let before = std::fs::read(&map).unwrap();
    // The map itself, under its own name and another spelling.
    let other = tmp.path().join(".").join("map.sqlite");
    for target in [map.as_path(), other.as_path()] {
        let v = json_error(
            &["export", "--map", s(&map), "--svg", s(target), "--force"],
            1,
        );
        assert_eq!(v["error"]["kind"], "invalid_parameter", "{v}");
        assert!(
            v["error"]["message"]
                .as_str()
                .unwrap()
                .contains("is the map"),
            "{v}"
        );
        assert_eq!(v["error"]["input"], s(target), "{v}");
    }
    assert_eq!(std::fs::read(&map).unwrap(), before, "the map is untouched");
    // An image (not an input of export, but not an SVG either) needs --force.
    let image = images.join("img000.png");
    let png = std::fs::read(&image).unwrap();
    topomap_fails(
        &["export", "--map", s(&map), "--svg", s(&image)],
        &[s(&image), "not an SVG", "--force"],
    );
    assert_eq!(std::fs::read(&image).unwrap(), png);
    // A new file, then the same file again (an SVG may be replaced), then --force on a text file.
    let svg = tmp.path().join("graph.svg");
    for _ in 0..2 {
        topomap_json(&["export", "--map", s(&map), "--svg", s(&svg)]);
        assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    }
    let notes = tmp.path().join("notes.txt");
    std::fs::write(&notes, "my notes").unwrap();
    topomap_fails(
        &["export", "--map", s(&map), "--svg", s(&notes)],
        &["not an SVG"],
    );
    assert_eq!(std::fs::read_to_string(&notes).unwrap(), "my notes");
    topomap_json(&["export", "--map", s(&map), "--svg", s(&notes), "--force"]);
    assert!(std::fs::read_to_string(&notes).unwrap().contains("<svg"));
    // A truth file is an input too.
    let truth = tmp.path().join("truth.json");
    write_truth(&survey_poses(), &truth);
    let v = json_error(
        &[
            "export",
            "--map",
            s(&map),
            "--truth",
            s(&truth),
            "--svg",
            s(&truth),
            "--force",
        ],
        1,
    );
    assert!(
        v["error"]["message"]
            .as_str()
            .unwrap()
            .contains("truth file"),
        "{v}"
    );
}

#[test]
fn errors_are_json_with_kind_and_input_and_usage_errors_exit_2() {
    let tmp = TempDir::new("outputs-json");
    let missing = tmp.path().join("missing.sqlite");
    let v = json_error(&["edges", "--map", s(&missing)], 1);
    assert_eq!(v["error"]["kind"], "not_found", "{v}");
    assert_eq!(v["error"]["input"], s(&missing), "{v}");
    let v = json_error(
        &[
            "build",
            "--images",
            s(tmp.path()),
            "--camera",
            "fisheye:f=3",
            "--map",
            s(&missing),
        ],
        1,
    );
    assert_eq!(v["error"]["kind"], "invalid_parameter", "{v}");
    assert_eq!(v["error"]["input"], "fisheye:f=3", "{v}");
    // Registry names are checked by the parser, like the verifier's: exit 2, kind "usage".
    for args in [
        vec![
            "plan",
            "--map",
            "m",
            "--from",
            "a",
            "--to",
            "b",
            "--planner",
            "astar",
        ],
        vec!["reduce", "--map", "m", "--reducer", "greedy2"],
        vec!["cluster", "--map", "m", "--auto", "--clusterer", "kmeans"],
        vec![
            "build",
            "--images",
            ".",
            "--camera",
            "equirect",
            "--map",
            "m",
            "--verifier",
            "x",
        ],
    ] {
        let v = json_error(&args, 2);
        assert_eq!(v["error"]["kind"], "usage", "{v}");
        let out = topomap(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("possible values"));
    }
}

#[test]
fn a_failed_build_checks_its_map_path_first_and_leaves_no_file() {
    let tmp = TempDir::new("outputs-build");
    let images = tmp.path().join("one");
    render_all(&office(), &survey_poses()[..1], &images);
    let spec = panorama_spec();
    // A map in a folder that does not exist: refused before any image is read.
    let nowhere = tmp.path().join("no/such/folder/map.sqlite");
    for online in [false, true] {
        let mut args = vec![
            "build",
            "--images",
            s(&images),
            "--camera",
            &spec,
            "--map",
            s(&nowhere),
        ];
        if online {
            args.push("--online");
        }
        let v = json_error(&args, 1);
        assert_eq!(v["error"]["kind"], "not_found", "{v}");
        assert!(
            v["error"]["message"]
                .as_str()
                .unwrap()
                .contains("does not exist"),
            "{v}"
        );
    }
    // One image: a clear error and no map file.
    let map = tmp.path().join("one.sqlite");
    let v = json_error(
        &[
            "build",
            "--images",
            s(&images),
            "--camera",
            &spec,
            "--map",
            s(&map),
        ],
        1,
    );
    assert_eq!(v["error"]["kind"], "too_few_samples", "{v}");
    assert!(!Path::new(&map).exists(), "no map file is left");
    assert!(!tmp.path().join("one.sqlite-wal").exists());
}

#[test]
fn online_json_prints_a_line_per_frame_as_it_is_stored() {
    let tmp = TempDir::new("outputs-online");
    let images = tmp.path().join("frames");
    let poses: Vec<_> = survey_poses().into_iter().take(5).collect();
    render_all(&office(), &poses, &images);
    let map = tmp.path().join("online.sqlite");
    let mut args = vec!["--json".to_string()];
    args.extend(build_args(&images, &map, true));
    let out = topomap(&strs(&args));
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), poses.len() + 1, "{text}");
    for (l, (name, _)) in lines.iter().zip(&poses) {
        assert_eq!(l["frame"]["name"], name.as_str(), "{l}");
        assert!(["added", "matched"].contains(&l["frame"]["outcome"].as_str().unwrap()));
    }
    let summary = lines.last().unwrap();
    assert_eq!(summary["online"], true, "{summary}");
    assert_eq!(summary["frames"].as_array().unwrap().len(), poses.len());
}

#[test]
fn truncated_files_and_images_of_another_size_are_skipped_with_their_reason() {
    let tmp = TempDir::new("outputs-strict");
    let images = tmp.path().join("images");
    let poses: Vec<_> = survey_poses().into_iter().take(3).collect();
    render_all(&office(), &poses, &images);
    let good = images.join("img000.png");
    let png = std::fs::read(&good).unwrap();
    // A PNG without its IEND trailer, a JPEG cut to 2000 bytes, and a panorama of half the size.
    std::fs::write(images.join("cut_png.png"), &png[..png.len() - 12]).unwrap();
    let gray = image::open(&good).unwrap();
    let mut jpg = Vec::new();
    gray.write_to(
        &mut std::io::Cursor::new(&mut jpg),
        image::ImageFormat::Jpeg,
    )
    .unwrap();
    assert!(jpg.len() > 4000);
    std::fs::write(images.join("cut_jpg.jpg"), &jpg[..2000]).unwrap();
    std::fs::write(images.join("whole_jpg.jpg"), &jpg).unwrap();
    gray.resize_exact(512, 128, image::imageops::FilterType::Triangle)
        .save(images.join("small.png"))
        .unwrap();
    let map = tmp.path().join("map.sqlite");
    let v = topomap_json(&strs(&build_args(&images, &map, false))[1..]);
    let skipped: Vec<(String, String)> = v["skipped"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| {
            (
                x["name"].as_str().unwrap().to_string(),
                x["reason"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let names: Vec<&str> = skipped.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["cut_jpg.jpg", "cut_png.png", "small.png"], "{v}");
    for (name, reason) in &skipped {
        let want = if name == "small.png" {
            "512×128"
        } else {
            "truncated"
        };
        assert!(reason.contains(want), "{name}: {reason}");
    }
    // The whole JPEG and the three panoramas are the map.
    assert_eq!(v["images"], 4, "{v}");
}
