//! End to end on rendered panoramas: build → edges → reduce → cluster → localize → plan →
//! evaluate → export, through the real binary with `--json`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::collections::{BTreeMap, BTreeSet};

use common::*;
use topomap_sim::pose::Pose2;

fn dist(a: &Pose2, b: &Pose2) -> f64 {
    a.distance(b)
}

#[test]
fn pipeline_commands_give_their_keys_and_sane_values() {
    let tmp = TempDir::new("pipeline");
    let world = office();
    let poses = survey_poses();
    let n = poses.len();
    let by_name: BTreeMap<String, Pose2> = poses.iter().cloned().collect();
    let images = tmp.path().join("images");
    render_all(&world, &poses, &images);
    let truth = tmp.path().join("truth.json");
    write_truth(&poses, &truth);
    let map = tmp.path().join("map.sqlite");
    let spec = panorama_spec();

    // build
    let b = topomap_json(&[
        "build",
        "--images",
        s(&images),
        "--camera",
        &spec,
        "--map",
        s(&map),
        "--seed",
        "1",
    ]);
    for k in ["images", "edges", "pairs_verified", "seconds", "skipped"] {
        assert!(b.get(k).is_some(), "build lacks {k}: {b}");
    }
    assert_eq!(b["images"], n);
    let n_edges = b["edges"].as_u64().unwrap() as usize;
    assert!(
        n_edges >= n - 1,
        "a connected survey has at least n-1 edges: {b}"
    );
    assert!(b["pairs_verified"].as_u64().unwrap() as usize >= n_edges);
    assert!(b["seconds"].as_f64().unwrap() > 0.0);
    assert_eq!(b["skipped"].as_array().unwrap().len(), 0);

    // edges
    let e = topomap_json(&["edges", "--map", s(&map)]);
    // The same build on one thread stores the same edges.
    let map1 = tmp.path().join("map1.sqlite");
    topomap_json(&[
        "--threads",
        "1",
        "build",
        "--images",
        s(&images),
        "--camera",
        &spec,
        "--map",
        s(&map1),
        "--seed",
        "1",
    ]);
    assert_eq!(
        topomap_json(&["edges", "--map", s(&map1)]),
        e,
        "thread count changes the map"
    );
    assert_eq!(keys(&e), ["edges"]);
    let edges = e["edges"].as_array().unwrap();
    assert_eq!(edges.len(), n_edges);
    let mut adjacency: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut lengths = Vec::new();
    for edge in edges {
        for k in ["a", "b", "similarity", "inliers"] {
            assert!(edge.get(k).is_some(), "edge lacks {k}: {edge}");
        }
        let (a, b) = (edge["a"].as_str().unwrap(), edge["b"].as_str().unwrap());
        lengths.push(dist(&by_name[a], &by_name[b]));
        let sim = edge["similarity"].as_f64().unwrap();
        if sim > 0.0 {
            assert!(edge["inliers"].as_u64().unwrap() > 0, "{edge}");
            adjacency.entry(a.into()).or_default().insert(b.into());
            adjacency.entry(b.into()).or_default().insert(a.into());
        }
    }

    // Edges link nearby images (panoramas see far along the corridor, so some long ones).
    lengths.sort_by(f64::total_cmp);
    let median = lengths[lengths.len() / 2];
    assert!(
        median < 3.0,
        "median edge length {median:.2} m: {lengths:?}"
    );

    // reduce
    let r = topomap_json(&["reduce", "--map", s(&map)]);
    for k in ["kept", "n_kept", "n_total"] {
        assert!(r.get(k).is_some(), "reduce lacks {k}: {r}");
    }
    assert_eq!(r["n_total"], n);
    let kept: BTreeSet<String> = r["kept"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    assert_eq!(r["n_kept"].as_u64().unwrap() as usize, kept.len());
    assert!(!kept.is_empty() && kept.len() < n, "{r}");
    for (name, _) in &poses {
        let dominated = kept.contains(name)
            || adjacency
                .get(name)
                .is_some_and(|nb| nb.iter().any(|m| kept.contains(m)));
        assert!(dominated, "{name} is neither kept nor next to a kept image");
    }

    // cluster
    let c = topomap_json(&["cluster", "--map", s(&map), "-k", "2"]);
    for k in ["k", "ncut", "labels"] {
        assert!(c.get(k).is_some(), "cluster lacks {k}: {c}");
    }
    assert_eq!(c["k"], 2);
    let ncut = c["ncut"].as_f64().unwrap();
    assert!(ncut.is_finite() && ncut >= 0.0);
    let labels = c["labels"].as_object().unwrap();
    assert_eq!(labels.len(), n);
    // The two clusters follow the rooms (corridor vs office) for most images.
    let mut votes: BTreeMap<(&str, u64), usize> = BTreeMap::new();
    for (name, label) in labels {
        *votes
            .entry((room_of(&by_name[name]), label.as_u64().unwrap()))
            .or_default() += 1;
    }
    let agree = votes.get(&("corridor", 0)).copied().unwrap_or(0)
        + votes.get(&("office N1", 1)).copied().unwrap_or(0);
    let agree = agree.max(n - agree);
    assert!(agree >= n - 3, "clusters vs rooms: {votes:?}");
    let auto = topomap_json(&["cluster", "--map", s(&map), "--auto"]);
    assert!(auto["k"].as_u64().unwrap() >= 1);
    // Keep the k = 2 labels stored for the rest.
    topomap_json(&["cluster", "--map", s(&map), "-k", "2"]);

    // localize a held-out view
    let q_pose = Pose2::new(4.1, 1.15, 0.4);
    let query = tmp.path().join("query.png");
    render_to(&world, &q_pose, &query);
    let l = topomap_json(&["localize", "--map", s(&map), "--image", s(&query)]);
    for k in ["node", "similarity", "inliers", "cluster", "candidates"] {
        assert!(l.get(k).is_some(), "localize lacks {k}: {l}");
    }
    let node = l["node"].as_str().expect("localized");
    assert!(
        dist(&by_name[node], &q_pose) < 1.5,
        "localized at {node}: {l}"
    );
    assert!(l["similarity"].as_f64().unwrap() > 0.0);
    assert!(
        l["cluster"].is_u64(),
        "clusters are stored, so the vote runs: {l}"
    );
    assert!(!l["candidates"].as_array().unwrap().is_empty());
    let lr = topomap_json(&[
        "localize",
        "--map",
        s(&map),
        "--image",
        s(&query),
        "--reduced",
    ]);
    if let Some(node) = lr["node"].as_str() {
        assert!(
            kept.contains(node),
            "reduced localization at a dropped image {node}"
        );
    }
    for c in lr["candidates"].as_array().unwrap() {
        assert!(kept.contains(c["node"].as_str().unwrap()), "{c}");
    }

    // plan
    let (from, to) = (&poses[0].0, &poses[n - 1].0);
    for planner in ["dijkstra", "bfs", "hierarchical"] {
        let p = topomap_json(&[
            "plan",
            "--map",
            s(&map),
            "--from",
            from,
            "--to",
            to,
            "--planner",
            planner,
        ]);
        for k in ["route", "cost"] {
            assert!(p.get(k).is_some(), "plan lacks {k}: {p}");
        }
        let route: Vec<&str> = p["route"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        assert_eq!(route.first(), Some(&from.as_str()));
        assert_eq!(route.last(), Some(&to.as_str()));
        for w in route.windows(2) {
            assert!(
                adjacency[w[0]].contains(w[1]),
                "{planner}: {} → {} is no edge",
                w[0],
                w[1]
            );
        }
        assert!(p["cost"].as_f64().unwrap() > 0.0);
    }

    // evaluate
    let ev = topomap_json(&["evaluate", "--map", s(&map), "--truth", s(&truth)]);
    for k in ["loo_cds", "loo_cluster"] {
        assert!(ev.get(k).is_some(), "evaluate lacks {k}: {ev}");
    }
    let loo = &ev["loo_cds"];
    assert_eq!(loo["total"], n);
    let localized = loo["localized"].as_u64().unwrap() as usize;
    assert!(localized >= n * 3 / 4, "{ev}");
    let lc = &ev["loo_cluster"];
    assert!(lc["correct"].as_u64().unwrap() <= lc["total"].as_u64().unwrap());
    assert!(
        lc["correct"].as_u64().unwrap() as usize >= n * 3 / 4,
        "{ev}"
    );
    let median = ev["headings"]["median"]
        .as_f64()
        .expect("heading stats with truth");
    assert!(median < 0.1, "heading median {median}: {ev}");

    // export
    let svg = tmp.path().join("graph.svg");
    let x = topomap_json(&[
        "export",
        "--map",
        s(&map),
        "--svg",
        s(&svg),
        "--truth",
        s(&truth),
    ]);
    assert_eq!(x["positions"], "truth");
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        text.starts_with("<svg") && text.matches("<circle").count() >= n,
        "{}",
        &text[..200.min(text.len())]
    );
    let svg2 = tmp.path().join("layout.svg");
    let y = topomap_json(&["export", "--map", s(&map), "--svg", s(&svg2)]);
    assert_eq!(y["positions"], "layout");
    assert!(std::fs::read_to_string(&svg2).unwrap().starts_with("<svg"));

    // Human text: no JSON, but a summary line.
    let out = topomap(&["edges", "--map", s(&map)]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains(&format!("{n_edges} edges")), "{text}");
}
