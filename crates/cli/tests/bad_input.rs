//! Bad input gets a clear error naming it, a non-zero exit, and loses nothing.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::*;
use topomap_sim::pose::Pose2;

fn small_folder(tmp: &TempDir) -> std::path::PathBuf {
    let dir = tmp.path().join("images");
    let poses: Vec<(String, Pose2)> = (0..4)
        .map(|i| {
            (
                format!("p{i}.png"),
                Pose2::new(2.0 + 0.7 * i as f64, 1.0, 0.5 * i as f64),
            )
        })
        .collect();
    render_all(&office(), &poses, &dir);
    dir
}

#[test]
fn bad_inputs_are_reported_and_lose_nothing() {
    let tmp = TempDir::new("bad");
    let dir = small_folder(&tmp);
    let spec = panorama_spec();
    // Garbage and empty images are skipped, listed, and the build goes on.
    std::fs::write(dir.join("garbage.png"), b"this is not a png at all").unwrap();
    std::fs::write(dir.join("empty.jpg"), b"").unwrap();
    let map = tmp.path().join("map.sqlite");
    let b = topomap_json(&[
        "build",
        "--images",
        s(&dir),
        "--camera",
        &spec,
        "--map",
        s(&map),
    ]);
    assert_eq!(b["images"], 4, "{b}");
    let skipped = b["skipped"].as_array().unwrap();
    let names: Vec<&str> = skipped
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    assert!(
        names.contains(&"garbage.png") && names.contains(&"empty.jpg"),
        "{b}"
    );
    assert!(
        skipped
            .iter()
            .all(|s| !s["reason"].as_str().unwrap().is_empty())
    );
    // Human mode lists them too.
    let map_h = tmp.path().join("human.sqlite");
    let out = topomap(&[
        "--quiet",
        "build",
        "--images",
        s(&dir),
        "--camera",
        &spec,
        "--map",
        s(&map_h),
    ]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("skipped garbage.png") && text.contains("skipped empty.jpg"),
        "{text}"
    );

    // A batch build refuses a map that holds images, naming it and suggesting --online.
    topomap_fails(
        &[
            "build",
            "--images",
            s(&dir),
            "--camera",
            &spec,
            "--map",
            s(&map),
        ],
        &[s(&map), "--online"],
    );
    // --online refuses a batch map, naming it, and leaves it as it was.
    let before = std::fs::read(&map).unwrap();
    topomap_fails(
        &[
            "build",
            "--online",
            "--images",
            s(&dir),
            "--camera",
            &spec,
            "--map",
            s(&map),
        ],
        &[s(&map), "batch"],
    );
    assert_eq!(std::fs::read(&map).unwrap(), before);
    // A bad online match threshold is named before anything is written; without --online it is
    // refused by the argument parser.
    let thr = tmp.path().join("threshold.sqlite");
    topomap_fails(
        &[
            "build",
            "--online",
            "--match-similarity",
            "-0.5",
            "--images",
            s(&dir),
            "--camera",
            &spec,
            "--map",
            s(&thr),
        ],
        &["match_similarity", "-0.5"],
    );
    assert!(!thr.exists());
    let out = topomap(&[
        "build",
        "--match-similarity",
        "0.2",
        "--images",
        s(&dir),
        "--camera",
        &spec,
        "--map",
        s(&thr),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--online"), "{err}");
    assert!(!thr.exists());
    // Bad camera specs, as strings and as files, name the spec or the file and the field.
    let fresh = tmp.path().join("fresh.sqlite");
    topomap_fails(
        &[
            "build",
            "--images",
            s(&dir),
            "--camera",
            "fisheye:f=100",
            "--map",
            s(&fresh),
        ],
        &["fisheye"],
    );
    topomap_fails(
        &[
            "build",
            "--images",
            s(&dir),
            "--camera",
            "pinhole:fx=500,fy=500,cx=320",
            "--map",
            s(&fresh),
        ],
        &["missing cy"],
    );
    let cam = tmp.path().join("cam.json");
    std::fs::write(&cam, r#"{"model": "cylindrical", "g": 163}"#).unwrap();
    topomap_fails(
        &[
            "build",
            "--images",
            s(&dir),
            "--camera",
            s(&cam),
            "--map",
            s(&fresh),
        ],
        &[s(&cam), "'g'"],
    );
    std::fs::write(&cam, r#"{"model": "cylindrical", "f": "big"}"#).unwrap();
    topomap_fails(
        &["relpose", "--camera", s(&cam), "a.png", "b.png"],
        &[s(&cam), "'f'"],
    );
    std::fs::write(&cam, "{not json").unwrap();
    topomap_fails(
        &["relpose", "--camera", s(&cam), "a.png", "b.png"],
        &[s(&cam), "JSON"],
    );
    topomap_fails(
        &[
            "relpose",
            "--camera",
            s(&tmp.path().join("nope.json")),
            "a.png",
            "b.png",
        ],
        &["nope.json"],
    );
    assert!(!fresh.exists(), "failed builds create no map file");
    // A missing folder is named.
    let missing = tmp.path().join("no-such-folder");
    topomap_fails(
        &[
            "build",
            "--images",
            s(&missing),
            "--camera",
            &spec,
            "--map",
            s(&fresh),
        ],
        &["no-such-folder"],
    );
    // A missing image is named.
    topomap_fails(
        &[
            "localize",
            "--map",
            s(&map),
            "--image",
            s(&dir.join("absent.png")),
        ],
        &["absent.png"],
    );
    topomap_fails(
        &[
            "relpose",
            "--camera",
            &spec,
            s(&dir.join("p0.png")),
            s(&dir.join("garbage.png")),
        ],
        &["garbage.png"],
    );
    // Unknown node names are named.
    topomap_fails(
        &[
            "plan",
            "--map",
            s(&map),
            "--from",
            "p0.png",
            "--to",
            "nosuch.png",
        ],
        &["nosuch.png"],
    );
    topomap_fails(
        &[
            "plan",
            "--map",
            s(&map),
            "--from",
            "ghost.png",
            "--to",
            "p1.png",
        ],
        &["ghost.png"],
    );
    // Unknown algorithm names are usage errors (exit 2, as a bad --verifier) listing the known
    // ones.
    topomap_usage(
        &["reduce", "--map", s(&map), "--reducer", "magic"],
        &["magic", "greedy"],
    );
    topomap_usage(
        &[
            "plan",
            "--map",
            s(&map),
            "--from",
            "p0.png",
            "--to",
            "p1.png",
            "--planner",
            "teleport",
        ],
        &["teleport", "dijkstra"],
    );
    // --reduced without a reduction says what to run.
    topomap_fails(
        &[
            "localize",
            "--map",
            s(&map),
            "--image",
            s(&dir.join("p0.png")),
            "--reduced",
        ],
        &["cds", "topomap reduce"],
    );
    // A missing map is named.
    topomap_fails(
        &["edges", "--map", s(&tmp.path().join("none.sqlite"))],
        &["none.sqlite"],
    );

    // A map from a newer schema is refused and left as it was.
    let newer = tmp.path().join("newer.sqlite");
    std::fs::copy(&map, &newer).unwrap();
    {
        let conn = rusqlite::Connection::open(&newer).unwrap();
        conn.pragma_update(None, "user_version", 999).unwrap();
    }
    let before = std::fs::read(&newer).unwrap();
    for args in [
        vec!["edges", "--map", s(&newer)],
        vec!["reduce", "--map", s(&newer)],
        vec![
            "build",
            "--online",
            "--images",
            s(&dir),
            "--camera",
            &spec,
            "--map",
            s(&newer),
        ],
    ] {
        topomap_fails(&args, &[s(&newer), "newer"]);
    }
    assert_eq!(
        std::fs::read(&newer).unwrap(),
        before,
        "the newer map is untouched"
    );

    // A garbage map file is reported, never rebuilt, and left byte-identical.
    let garbage = tmp.path().join("garbage.sqlite");
    let bytes: Vec<u8> = (0..5000u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    std::fs::write(&garbage, &bytes).unwrap();
    for args in [
        vec!["edges", "--map", s(&garbage)],
        vec!["reduce", "--map", s(&garbage)],
        vec!["cluster", "--map", s(&garbage), "-k", "2"],
        vec!["evaluate", "--map", s(&garbage)],
        vec![
            "localize",
            "--map",
            s(&garbage),
            "--image",
            s(&dir.join("p0.png")),
        ],
        vec![
            "export",
            "--map",
            s(&garbage),
            "--svg",
            s(&tmp.path().join("g.svg")),
        ],
        vec![
            "build",
            "--images",
            s(&dir),
            "--camera",
            &spec,
            "--map",
            s(&garbage),
        ],
        vec![
            "build",
            "--online",
            "--images",
            s(&dir),
            "--camera",
            &spec,
            "--map",
            s(&garbage),
        ],
    ] {
        topomap_fails(&args, &[s(&garbage)]);
    }
    assert_eq!(
        std::fs::read(&garbage).unwrap(),
        bytes,
        "the garbage map is untouched"
    );

    // Usage errors keep clap's exit code 2.
    let out = topomap(&["cluster", "--map", s(&map)]);
    assert_eq!(out.status.code(), Some(2));
    let out = topomap(&[
        "build",
        "--images",
        s(&dir),
        "--camera",
        &spec,
        "--map",
        s(&fresh),
        "--verifier",
        "nine-point",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let out = topomap(&["--threads", "0", "edges", "--map", s(&map)]);
    assert_eq!(out.status.code(), Some(2));
    // The good map still works after all that.
    let e = topomap_json(&["--threads", "1", "edges", "--map", s(&map)]);
    assert!(e["edges"].is_array());
}
