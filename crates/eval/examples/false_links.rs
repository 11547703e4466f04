//! What the false links of a world are: for every link between two views that share no surface
//! patch, the surfaces the renderer finds under both ends of its inliers.
//!
//! `cargo run --release -p topomap-eval --example false_links -- 1002 [--config JSON]`
//! (a generated world's seed; its camera is the harness's for that seed).

use std::collections::BTreeMap;

use topomap_eval::collection::run_collection;
use topomap_eval::worlds::{WorldScene, WorldSource, extract_rendered, world_specs};
use topomap_map::{BuildConfig, Pipeline};
use topomap_sim::render::{RenderParams, Surface, View};
use topomap_sim::world::World;
use topomap_traits::{Descriptor, Error, Result};

fn kind(world: &World, s: &Surface) -> String {
    match *s {
        Surface::Wall { room, edge } => format!("wall r{room} {edge:?}"),
        Surface::Poster { index } => match world.posters().get(index) {
            Some(p) => match p.fixture {
                Some(f) => format!("fixture {f:?}"),
                None => format!("poster s{} p{}", p.set, p.picture),
            },
            None => "poster ?".into(),
        },
        Surface::DoorFrame { room } => format!("door frame r{room}"),
        Surface::Floor { room } => format!("floor r{room}"),
        Surface::Ceiling { room } => format!("ceiling r{room}"),
        Surface::Person { .. } => "person".into(),
        Surface::Nothing => "nothing".into(),
    }
}

fn at(view: &View, x: f32, y: f32) -> Option<(&Surface, [f32; 3])> {
    let w = view.image.width() as usize;
    let h = view.image.height() as usize;
    let (c, r) = (x.round() as isize, y.round() as isize);
    if c < 0 || r < 0 || c as usize >= w || r as usize >= h {
        return None;
    }
    let k = r as usize * w + c as usize;
    Some((
        view.surfaces.as_ref()?.get(k)?,
        *view.points.as_ref()?.get(k)?,
    ))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seed: u64 = args
        .first()
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| Error::invalid("usage: false_links SEED [--config JSON]"))?;
    let mut config = BuildConfig::default();
    if let Some(i) = args.iter().position(|a| a == "--config") {
        let text = args
            .get(i + 1)
            .ok_or_else(|| Error::invalid("--config needs JSON"))?;
        config = topomap_eval::patch_config(&config, text).map_err(Error::invalid)?;
    }
    let index = seed
        .checked_sub(1000)
        .ok_or_else(|| Error::invalid("a generated world's seed (1000 or more)"))?;
    let spec = world_specs(index as usize + 1)
        .into_iter()
        .find(|s| s.source == WorldSource::Generated(seed))
        .ok_or_else(|| Error::invalid("no such world"))?;
    let scene = WorldScene::new(&spec)?;
    let poses = scene.survey(&spec)?;
    let (images, patches) = scene.render(&poses)?;
    let config = BuildConfig {
        camera: scene.spec_text.clone(),
        seed: spec.seed,
        ..config
    };
    let pipeline = Pipeline::new(&config)?;
    let extracted = extract_rendered(&scene.name, images, &scene.spec_text, &pipeline)?;
    let keypoints: Vec<Vec<(f32, f32)>> = extracted
        .iter()
        .map(|e| e.features.keypoints().iter().map(|k| (k.x, k.y)).collect())
        .collect();
    // Squared distance of every feature to the nearest other feature of its own image that is not
    // at its location (SIFT's other orientations of one keypoint are the same observation).
    let self_near: Vec<Vec<f32>> = extracted
        .iter()
        .map(|e| {
            let (kp, ds) = (e.features.keypoints(), e.features.descriptors());
            (0..ds.len())
                .map(|i| {
                    (0..ds.len())
                        .filter(|&j| {
                            (kp[i].x - kp[j].x).powi(2) + (kp[i].y - kp[j].y).powi(2) > 4.0
                        })
                        .map(|j| ds[i].distance_sq(&ds[j]))
                        .fold(f32::INFINITY, f32::min)
                })
                .collect()
        })
        .collect();
    let descriptors: Vec<_> = extracted
        .iter()
        .map(|e| e.features.descriptors().to_vec())
        .collect();
    let r2 = config.ratio * config.ratio;
    // Inliers whose match passes the ratio test against both images' own repetitions.
    let unique = |a: usize, b: usize, i: u32, j: u32| {
        let d = descriptors[a][i as usize].distance_sq(&descriptors[b][j as usize]);
        d < r2 * self_near[a][i as usize] && d < r2 * self_near[b][j as usize]
    };
    let truth = scene.truth(&poses, &patches);
    let run = run_collection(extracted, &config, &truth)?;
    println!(
        "{} ({}): {} edges",
        scene.name,
        spec.camera.name(),
        run.row.edges
    );
    let covis = truth
        .covisible
        .as_ref()
        .ok_or_else(|| Error::invalid("no covisibility"))?;
    let params = RenderParams {
        ground_truth: true,
        ..RenderParams::default()
    };
    let cam = scene.camera.as_dyn();
    let mut totals: BTreeMap<String, usize> = BTreeMap::new();
    // Share of unique inliers on the true and false links; links left with r = unique inliers /
    // min(features) over 0.05.
    let (mut share_true, mut share_false) = (Vec::new(), Vec::new());
    let (mut kept_true, mut kept_false) = (0usize, 0usize);
    for r in &run.graph.records {
        let (a, b) = (r.a as usize, r.b as usize);
        if run
            .graph
            .graph
            .find_edge((a as u32).into(), (b as u32).into())
            .is_none()
        {
            continue;
        }
        let Some(v) = &r.verification else { continue };
        let inl: Vec<(u32, u32)> = r
            .matches
            .iter()
            .zip(&v.inliers)
            .filter(|x| *x.1)
            .map(|x| *x.0)
            .collect();
        let n_unique = inl.iter().filter(|&&(i, j)| unique(a, b, i, j)).count();
        let share = n_unique as f64 / inl.len().max(1) as f64;
        let kept = n_unique as f64 / r.features_a.min(r.features_b).max(1) as f64 > 0.05;
        if covis(a, b) == 0 {
            share_false.push(share);
            kept_false += kept as usize;
        } else {
            share_true.push(share);
            kept_true += kept as usize;
        }
    }
    let q = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let at = |f: f64| {
            v.get(((v.len() as f64 - 1.0) * f).round() as usize)
                .copied()
                .unwrap_or(f64::NAN)
        };
        format!(
            "5 % {:.2} / median {:.2} / 95 % {:.2}",
            at(0.05),
            at(0.5),
            at(0.95)
        )
    };
    println!(
        "unique inliers: true links {} ({}), {} with unique r > 0.05; false links {} ({}), {} kept",
        share_true.len(),
        q(&mut share_true),
        kept_true,
        share_false.len(),
        q(&mut share_false),
        kept_false
    );
    for r in &run.graph.records {
        let (a, b) = (r.a as usize, r.b as usize);
        if run
            .graph
            .graph
            .find_edge((a as u32).into(), (b as u32).into())
            .is_none()
            || covis(a, b) != 0
        {
            continue;
        }
        let Some(v) = &r.verification else { continue };
        let (pa, pb) = (poses[a], poses[b]);
        let va = scene
            .world
            .render(&pa.0, cam, &scene.sessions[pa.2], &params)?;
        let vb = scene
            .world
            .render(&pb.0, cam, &scene.sessions[pb.2], &params)?;
        let mut kinds: BTreeMap<String, usize> = BTreeMap::new();
        let mut moved: Vec<f32> = Vec::new();
        for (&(i, j), &inlier) in r.matches.iter().zip(&v.inliers) {
            if !inlier {
                continue;
            }
            let (xa, ya) = keypoints[a][i as usize];
            let (xb, yb) = keypoints[b][j as usize];
            let (Some((sa, qa)), Some((sb, qb))) = (at(&va, xa, ya), at(&vb, xb, yb)) else {
                continue;
            };
            let key = format!("{} | {}", kind(&scene.world, sa), kind(&scene.world, sb));
            *kinds.entry(key).or_default() += 1;
            let d = (0..3).map(|k| (qa[k] - qb[k]).powi(2)).sum::<f32>().sqrt();
            moved.push(d);
        }
        moved.sort_by(f32::total_cmp);
        let median = moved.get(moved.len() / 2).copied().unwrap_or(f32::NAN);
        println!(
            "{a}-{b}: rooms {} {} ({} / {}), {:.2} m apart, {:?}, {} inliers of {} tentative, \
             log10 NFA {:?}, off structure {:?}, inlier points apart median {median:.2} m",
            pa.1,
            pb.1,
            scene.plan.rooms[pa.1].name,
            scene.plan.rooms[pb.1].name,
            pa.0.distance(&pb.0),
            v.outcome,
            v.n_inliers(),
            r.matches.len(),
            v.log10_nfa.map(|x| x.round()),
            v.log10_nfa_off_plane.map(|x| x.round()),
        );
        let mut sorted: Vec<(&String, &usize)> = kinds.iter().collect();
        sorted.sort_by(|x, y| y.1.cmp(x.1));
        for (k, n) in sorted.iter().take(4) {
            println!("    {n:4}  {k}");
            let general = k
                .split(" | ")
                .map(|s| s.split(" r").next().unwrap_or(s).to_string())
                .collect::<Vec<_>>()
                .join(" | ");
            *totals.entry(general).or_default() += **n;
        }
    }
    println!("inliers of the false links by surface (top four kinds per link):");
    let mut sorted: Vec<(String, usize)> = totals.into_iter().collect();
    sorted.sort_by_key(|y| std::cmp::Reverse(y.1));
    for (k, n) in sorted {
        println!("  {n:6}  {k}");
    }
    Ok(())
}
