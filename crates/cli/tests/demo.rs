//! The main job end to end: `topomap demo` on the simulated office, through the real binary.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::*;
use topomap_map::{Map, MapStore, SqliteStore};

#[test]
fn demo_writes_its_report_map_and_pictures_and_reproduces_the_papers() {
    let tmp = TempDir::new("demo");
    let out = tmp.path().join("out");
    let r = topomap_json(&["demo", "--out", s(&out), "--seed", "0", "--quiet"]);
    // The files it promises.
    for f in [
        "report.md",
        "report.json",
        "map.sqlite",
        "truth.json",
        "graph.svg",
        "cds.svg",
        "clusters.svg",
        "route.svg",
    ] {
        let p = out.join(f);
        assert!(p.is_file(), "demo did not write {f}");
        if f.ends_with(".svg") {
            let text = std::fs::read_to_string(&p).unwrap();
            assert!(text.starts_with("<svg") && text.contains("</svg>"), "{f}");
        }
    }
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(written, r, "report.json is what --json printed");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("| leave-one-out cluster vote |"), "{md}");

    // The map in the file is the one the report describes.
    let store = SqliteStore::open_read_only(&out.join("map.sqlite")).unwrap();
    let map = Map::load(&store).unwrap();
    let n = r["images"].as_u64().unwrap() as usize;
    assert!((200..=300).contains(&n), "about 230 panoramas: {n}");
    assert_eq!(map.len(), n);
    assert_eq!(
        map.edges.len(),
        r["edges_geometric"].as_u64().unwrap() as usize
    );
    let kept = store.reduction("cds").unwrap().expect("the CDS is stored");
    assert_eq!(kept.len(), r["cds_size"].as_u64().unwrap() as usize);
    assert!(store.places("clusters").unwrap().is_some());

    // The papers' findings, on this world.
    let geo = r["edges_geometric"].as_u64().unwrap();
    let app = r["edges_appearance_only"].as_u64().unwrap();
    assert!(
        geo < app,
        "the geometric constraint drops edges: {app} → {geo}"
    );
    assert!(
        r["cross_room_edges_geometric"].as_u64().unwrap()
            < r["cross_room_edges_appearance_only"].as_u64().unwrap()
    );
    assert_eq!(
        r["shared_poster_edges_geometric"], 0,
        "no map edge between look-alike rooms"
    );
    let l = &r["look_alike"];
    assert!(l["pairs"].as_u64().unwrap() > 500, "{l}");
    assert!(
        l["appearance_edges"].as_u64().unwrap() * 2 > l["pairs"].as_u64().unwrap(),
        "appearance alone links most look-alike pairs: {l}"
    );
    assert_eq!(
        l["geometric_edges"], 0,
        "the geometric constraint links none: {l}"
    );
    assert!(
        kept.len() * 4 < n,
        "the CDS keeps a small part: {}",
        kept.len()
    );
    let loo = &r["evaluation"]["loo_cds"];
    let (loc, total) = (
        loo["localized"].as_u64().unwrap(),
        loo["total"].as_u64().unwrap(),
    );
    assert_eq!(total as usize, n);
    assert!(
        loc * 100 >= total * 95,
        "leave-one-out localization {loc}/{total}"
    );
    let vote = &r["evaluation"]["loo_cluster"];
    let (c, t) = (
        vote["correct"].as_u64().unwrap(),
        vote["total"].as_u64().unwrap(),
    );
    assert!(c * 100 >= t * 95, "leave-one-out cluster vote {c}/{t}");
    assert!(r["cluster_room_ari"].as_f64().unwrap() > 0.5);
    let h = &r["evaluation"]["headings"];
    assert!(h["median"].as_f64().unwrap() < 0.05, "{h}");
    let runs = r["navigation"].as_array().unwrap();
    assert_eq!(runs.len(), 3);
    for run in runs {
        assert_eq!(run["arrived"], true, "{run}");
        let ratio = run["ratio"].as_f64().unwrap();
        assert!((1.0..1.3).contains(&ratio), "{run}");
        assert!(run["end_error_m"].as_f64().unwrap() < 0.5, "{run}");
    }
}

#[test]
fn demo_refuses_an_output_path_that_is_a_file() {
    let tmp = TempDir::new("demo-bad");
    let file = tmp.path().join("not-a-dir");
    std::fs::write(&file, b"keep me").unwrap();
    topomap_fails(&["demo", "--out", s(&file)], &["not-a-dir"]);
    assert_eq!(std::fs::read(&file).unwrap(), b"keep me");
}
