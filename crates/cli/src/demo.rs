//! `topomap demo`: the seed papers' experiments on the built-in simulated building.
//!
//! Renders the survey panoramas of [`FloorPlan::office`] (a corridor and six offices, two of which
//! share posters), builds the map into `OUT/map.sqlite` (vocabulary-tree shortlist, brute-force
//! ratio-test matching, planar 4-point verifier on bearings, the default similarity — the
//! navigation paper's pipeline), reduces it to a connected dominating set, clusters it with the
//! normalized cut, runs the leave-one-out evaluations against the ground truth of the simulator,
//! drives the subgoal controller between rooms, and writes `report.md`, `report.json` and four
//! pictures (`graph.svg`, `cds.svg`, `clusters.svg`, `route.svg`).
//!
//! The demo owns its output files: an old `OUT/map.sqlite` (with its `-wal`/`-shm` files) is
//! replaced; nothing else in `OUT` is touched.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use petgraph::visit::EdgeRef;
use serde::Serialize;
use topomap_graph::build::{BuildParams, CandidatePairs, build_appearance_graph_with};
use topomap_graph::cluster::{NormalizedCut, adjusted_rand_index};
use topomap_graph::registry::reducer_by_name;
use topomap_graph::similarity::Appearance;
use topomap_map::build::{BuildSummary, build_batch, extract_gray};
use topomap_map::evaluate::{EvalParams, Evaluation, Truth, TruthPose, evaluate};
use topomap_map::progress::Progress;
use topomap_map::{BuildConfig, Map, Pipeline, SqliteStore};
use topomap_nav::{NavMap, Perception, SubgoalNavigator, SubgoalParams};
use topomap_sim::drive::{DriveParams, drive};
use topomap_sim::floorplan::FloorPlan;
use topomap_sim::paths::FreeSpace;
use topomap_sim::pose::Pose2;
use topomap_sim::render::{RenderParams, default_panorama};
use topomap_sim::robot::{Robot, RobotParams};
use topomap_sim::survey::survey_poses;
use topomap_sim::world::{Scene, World, WorldParams};
use topomap_traits::{CameraModel, ClusterCount, Clusterer, Error, ErrorKind, Result};

use crate::plot::{Picture, write_svg};

/// Options of `topomap demo`.
#[derive(Debug, Clone)]
pub struct DemoArgs {
    /// Output directory (created if missing).
    pub out: PathBuf,
    /// Seed of every random choice.
    pub seed: u64,
    /// No progress bars.
    pub quiet: bool,
}

/// The navigation runs: start pose and goal position (the goal is the map image nearest to it).
const ROUTES: [(&str, [f64; 3], [f64; 2]); 3] = [
    ("S2 → N2", [9.0, -4.0, 1.0], [10.0, 5.5]),
    ("N3 → S1 (corridor)", [16.5, 5.0, 3.0], [3.0, -3.0]),
    ("N1 → S3", [1.5, 5.5, 0.0], [15.0, -3.5]),
];

/// One navigation run of the report.
#[derive(Debug, Clone, Serialize)]
struct RunReport {
    route: String,
    goal: String,
    arrived: bool,
    steps: usize,
    driven_m: f64,
    shortest_m: f64,
    ratio: f64,
    end_error_m: f64,
    collisions: usize,
    relocalizations: usize,
}

/// Seconds per stage.
#[derive(Debug, Clone, Default, Serialize)]
struct Timings {
    world: f64,
    render: f64,
    build: f64,
    reduce_cluster: f64,
    look_alike: f64,
    evaluate: f64,
    navigate: f64,
    pictures: f64,
    total: f64,
}

/// Everything the demo measured (`report.json`).
#[derive(Debug, Clone, Serialize)]
struct Report {
    seed: u64,
    images: usize,
    rooms: usize,
    pairs_verified: usize,
    /// The similarity measure of the map (the registry name `"auto"` resolves to).
    similarity: String,
    edges_appearance_only: usize,
    edges_geometric: usize,
    cross_room_edges_appearance_only: usize,
    cross_room_edges_geometric: usize,
    shared_poster_edges_appearance_only: usize,
    shared_poster_edges_geometric: usize,
    look_alike: LookAlike,
    cds_size: usize,
    clusters: usize,
    ncut: f64,
    cluster_room_ari: f64,
    cluster_room_purity: f64,
    evaluation: Evaluation,
    navigation: Vec<RunReport>,
    skipped: usize,
    timings: Timings,
    files: Vec<String>,
}

fn io_err(path: &Path, what: &str, e: std::io::Error) -> Error {
    Error::new(ErrorKind::Io, format!("{what} {}: {e}", path.display()))
}

/// Runs the demo; returns the report as JSON (also written to `out/report.json`). Human-readable
/// text goes to stdout unless `json` is set.
///
/// Errors: an output directory that cannot be created or written (naming it), and any error of
/// the pipeline.
pub fn run(args: &DemoArgs, json: bool) -> Result<serde_json::Value> {
    let t_total = Instant::now();
    let mut timings = Timings::default();
    let out = &args.out;
    std::fs::create_dir_all(out).map_err(|e| io_err(out, "cannot create output directory", e))?;
    let progress = Progress::new(args.quiet || json);
    let say = |s: &str| {
        if !json && !args.quiet {
            eprintln!("{s}");
        }
    };

    // The world and its survey.
    let t = Instant::now();
    let plan = FloorPlan::office();
    let world = World::new(&plan, &WorldParams::default())?;
    let camera = default_panorama()?;
    let spec = topomap_sim::render::cylindrical_spec(&camera);
    let poses = survey_poses(&plan, 1.0, 0.4, Some(args.seed))?;
    timings.world = t.elapsed().as_secs_f64();
    say(&format!(
        "rendering {} panoramas of the simulated office ({} rooms)…",
        poses.len(),
        plan.rooms.len()
    ));
    let t = Instant::now();
    let bar = progress.bar(poses.len() as u64, "render");
    let mut images = Vec::with_capacity(poses.len());
    for (i, p) in poses.iter().enumerate() {
        let view = world.render(
            &p.pose,
            &camera,
            &Scene::default(),
            &RenderParams::default(),
        )?;
        images.push((image_name(i), view.image));
        bar.inc(1);
    }
    bar.finish_and_clear();
    timings.render = t.elapsed().as_secs_f64();

    // The map.
    let t = Instant::now();
    let config = BuildConfig {
        camera: spec.to_string(),
        seed: args.seed,
        ..BuildConfig::default()
    };
    let pipeline = Pipeline::new(&config)?;
    let (extracted, skipped) = extract_gray(images, &config.camera, &pipeline, &progress);
    if !skipped.is_empty() {
        return Err(Error::new(
            ErrorKind::Degenerate,
            format!(
                "{} rendered panoramas gave no features (first: {} — {})",
                skipped.len(),
                skipped[0].name,
                skipped[0].reason
            ),
        ));
    }
    let map_path = out.join("map.sqlite");
    if let Some(writer) = SqliteStore::writer_of(&map_path) {
        return Err(Error::new(
            ErrorKind::Busy,
            format!(
                "{} is being written by {writer}; choose another --out folder",
                map_path.display()
            ),
        )
        .with_input(out.display().to_string()));
    }
    for p in SqliteStore::files_of(&map_path) {
        if p.exists() {
            std::fs::remove_file(&p).map_err(|e| io_err(&p, "cannot replace", e))?;
        }
    }
    let mut store = SqliteStore::create(&map_path)?;
    say("building the map (SIFT, vocabulary tree, planar verification)…");
    let (summary, graph): (BuildSummary, _) =
        build_batch(&mut store, extracted, &config, &progress)?;
    let appearance = graph.rescore(&Appearance::default(), None)?;
    let room_of: Vec<usize> = poses.iter().map(|p| p.room).collect();
    let cross = |g: &petgraph::graph::UnGraph<u32, _>| {
        g.edge_references()
            .filter(|e| room_of[e.source().index()] != room_of[e.target().index()])
            .count()
    };
    let cross_room_appearance = cross(&appearance.graph);
    let cross_room_geometric = cross(&graph.graph);
    // Perceptual aliasing: edges between two different rooms that hang the same posters.
    let posters: Vec<u32> = plan.rooms.iter().map(|r| r.poster_set).collect();
    let aliased = |g: &petgraph::graph::UnGraph<u32, _>| {
        g.edge_references()
            .filter(|e| {
                look_alike_rooms(
                    &posters,
                    room_of[e.source().index()],
                    room_of[e.target().index()],
                )
            })
            .count()
    };
    let aliased_appearance = aliased(&appearance.graph);
    let aliased_geometric = aliased(&graph.graph);
    timings.build = t.elapsed().as_secs_f64();

    // Reduce and cluster.
    let t = Instant::now();
    let map = Map::load(&store)?;
    let t_alias = Instant::now();
    let look_alike = look_alike_pairs(&map, &room_of, &posters)?;
    timings.look_alike = t_alias.elapsed().as_secs_f64();
    let g = map.similarity_graph();
    let reducer = reducer_by_name("greedy-pruned")?;
    let kept: Vec<u32> = reducer
        .reduce(&g)?
        .into_iter()
        .map(|n| n.index() as u32)
        .collect();
    topomap_map::map::store_reduction(&mut store, reducer.name(), &kept)?;
    let clustering = NormalizedCut::recursive().cluster(&g, ClusterCount::Auto, args.seed)?;
    let labels = clustering.labels.clone();
    topomap_map::map::store_clusters(&mut store, &labels)?;
    let rooms_u32: Vec<u32> = room_of.iter().map(|&r| r as u32).collect();
    let ari = adjusted_rand_index(&labels, &rooms_u32)?;
    let purity = purity(&labels, &rooms_u32);
    timings.reduce_cluster = t.elapsed().as_secs_f64() - timings.look_alike;

    // Leave-one-out evaluations against the simulator's truth.
    say("leave-one-out localization against the CDS, cluster vote, headings…");
    let t = Instant::now();
    let truth = Truth {
        images: poses
            .iter()
            .enumerate()
            .map(|(i, p)| {
                (
                    image_name(i),
                    TruthPose {
                        x: p.pose.x,
                        y: p.pose.y,
                        theta: p.pose.theta,
                        room: plan.rooms.get(p.room).map(|r| r.name.clone()),
                    },
                )
            })
            .collect(),
    };
    let truth_path = out.join("truth.json");
    std::fs::write(
        &truth_path,
        serde_json::to_string_pretty(&truth).unwrap_or_default(),
    )
    .map_err(|e| io_err(&truth_path, "cannot write", e))?;
    let evaluation = evaluate(
        &map,
        Some(&labels),
        Some(&truth),
        &EvalParams {
            localize: topomap_map::localize::LocalizeParams {
                seed: args.seed,
                ..Default::default()
            },
            ..EvalParams::default()
        },
        &progress,
    )?;
    timings.evaluate = t.elapsed().as_secs_f64();

    // Navigation with the subgoal controller.
    say("driving between rooms with the subgoal controller…");
    let t = Instant::now();
    let cam: Arc<dyn CameraModel> = Arc::new(camera.clone());
    let nav_map = Arc::new(NavMap::new(
        map.features.clone(),
        cam,
        map.posed_similarity_graph(),
    )?);
    let mut perception = Perception::new(
        map.pipeline.matcher.clone(),
        map.pipeline.verifier.clone(),
        map.pipeline.similarity.clone(),
    );
    perception.matching = map.config.match_params();
    perception.sigma_global = map.config.sigma_global;
    perception.index = Some(map.index.clone());
    perception.index_k = map.config.candidates.max(1);
    let space = FreeSpace::new(&plan, RobotParams::default().radius)?;
    let mut runs = Vec::new();
    let mut paths = Vec::new();
    for (k, (label, start, goal_p)) in ROUTES.iter().enumerate() {
        let start = Pose2::new(start[0], start[1], start[2]);
        let goal = nearest(&poses, *goal_p);
        let seed = args.seed.wrapping_add(k as u64);
        let mut robot = Robot::new(&plan, start, RobotParams::default(), seed)?;
        let mut nav = SubgoalNavigator::new(
            nav_map.clone(),
            perception.clone(),
            goal,
            SubgoalParams {
                seed,
                ..SubgoalParams::default()
            },
        )?;
        let report = drive(
            &world,
            &mut robot,
            &camera,
            &*map.pipeline.extractor,
            &mut nav,
            &DriveParams::default(),
        )?;
        let gp = poses[goal].pose.position();
        let shortest = space
            .shortest_path(start.position(), gp)?
            .map_or(f64::NAN, |p| p.length);
        let end = report.trajectory.last().copied().unwrap_or(start);
        paths.push((
            label.to_string(),
            report.trajectory.iter().map(|p| [p.x, p.y]).collect(),
        ));
        runs.push(RunReport {
            route: label.to_string(),
            goal: image_name(goal),
            arrived: report.arrived,
            steps: report.steps,
            driven_m: report.path_length,
            shortest_m: shortest,
            ratio: report.path_length / shortest,
            end_error_m: (end.x - gp[0]).hypot(end.y - gp[1]),
            collisions: report.collisions,
            relocalizations: report.relocalizations,
        });
    }
    timings.navigate = t.elapsed().as_secs_f64();

    // Pictures.
    let t = Instant::now();
    let positions: Vec<[f64; 2]> = poses.iter().map(|p| [p.pose.x, p.pose.y]).collect();
    let edges: Vec<(usize, usize)> = g
        .edge_references()
        .map(|e| (e.source().index(), e.target().index()))
        .collect();
    let walls: Vec<[[f64; 2]; 2]> = plan.walls().iter().map(|w| [w.a, w.b]).collect();
    let kept_usize: Vec<usize> = kept.iter().map(|&k| k as usize).collect();
    let mut files = Vec::new();
    let pictures: [(&str, Picture<'_>); 4] = [
        (
            "graph.svg",
            Picture {
                title: "appearance graph (planar verifier, default similarity)",
                positions: &positions,
                edges: &edges,
                labels: Some(&rooms_u32),
                highlight: None,
                walls: &walls,
                paths: &[],
            },
        ),
        (
            "cds.svg",
            Picture {
                title: "connected dominating set",
                positions: &positions,
                edges: &edges,
                labels: None,
                highlight: Some(&kept_usize),
                walls: &walls,
                paths: &[],
            },
        ),
        (
            "clusters.svg",
            Picture {
                title: "normalized-cut clusters",
                positions: &positions,
                edges: &edges,
                labels: Some(&labels),
                highlight: None,
                walls: &walls,
                paths: &[],
            },
        ),
        (
            "route.svg",
            Picture {
                title: "driven paths (subgoal controller)",
                positions: &positions,
                edges: &[],
                labels: None,
                highlight: None,
                walls: &walls,
                paths: &paths,
            },
        ),
    ];
    for (name, picture) in &pictures {
        write_svg(&out.join(name), picture)?;
        files.push(name.to_string());
    }
    timings.pictures = t.elapsed().as_secs_f64();
    timings.total = t_total.elapsed().as_secs_f64();
    files.extend(["map.sqlite", "truth.json", "report.md", "report.json"].map(String::from));

    let report = Report {
        seed: args.seed,
        images: summary.images,
        rooms: plan.rooms.len(),
        pairs_verified: summary.pairs_verified,
        similarity: map.pipeline.similarity.name().to_string(),
        edges_appearance_only: appearance.graph.edge_count(),
        edges_geometric: graph.graph.edge_count(),
        cross_room_edges_appearance_only: cross_room_appearance,
        cross_room_edges_geometric: cross_room_geometric,
        shared_poster_edges_appearance_only: aliased_appearance,
        shared_poster_edges_geometric: aliased_geometric,
        look_alike,
        cds_size: kept.len(),
        clusters: clustering.k,
        ncut: clustering.ncut,
        cluster_room_ari: ari,
        cluster_room_purity: purity,
        evaluation,
        navigation: runs,
        skipped: skipped.len(),
        timings,
        files,
    };
    let md = markdown(&report);
    let md_path = out.join("report.md");
    std::fs::write(&md_path, &md).map_err(|e| io_err(&md_path, "cannot write", e))?;
    let value = serde_json::to_value(&report)
        .map_err(|e| Error::new(ErrorKind::Io, format!("report: {e}")))?;
    let json_path = out.join("report.json");
    std::fs::write(
        &json_path,
        serde_json::to_string_pretty(&value).unwrap_or_default(),
    )
    .map_err(|e| io_err(&json_path, "cannot write", e))?;
    if !json {
        println!("{md}");
        println!("wrote {} files to {}", report.files.len(), out.display());
    }
    Ok(value)
}

/// Every image pair between two rooms with the same posters, matched and verified whatever the
/// shortlist says: the perceptual-aliasing experiment of the hierarchical-map paper.
#[derive(Debug, Clone, Serialize)]
struct LookAlike {
    /// Pairs evaluated.
    pairs: usize,
    /// Pairs the appearance-only measure links (≥ 9 ratio-test matches).
    appearance_edges: usize,
    /// Pairs the map's geometric measure links.
    geometric_edges: usize,
}

/// Whether rooms `a` and `b` are different rooms that hang the same posters.
fn look_alike_rooms(posters: &[u32], a: usize, b: usize) -> bool {
    a != b && posters.get(a).is_some_and(|p| Some(p) == posters.get(b))
}

fn look_alike_pairs(map: &Map, room_of: &[usize], posters: &[u32]) -> Result<LookAlike> {
    let mut pairs = Vec::new();
    for a in 0..room_of.len() {
        for b in a + 1..room_of.len() {
            if look_alike_rooms(posters, room_of[a], room_of[b]) {
                pairs.push((a, b));
            }
        }
    }
    let inputs = map.image_inputs();
    let params = BuildParams {
        matching: map.config.match_params(),
        seed: map.config.seed,
        sigma_global: map.config.sigma_global,
        skip_hopeless: false,
    };
    let geometric = build_appearance_graph_with(
        &inputs,
        &CandidatePairs::Given(&pairs),
        &*map.pipeline.matcher,
        &*map.pipeline.verifier,
        &*map.pipeline.similarity,
        &params,
    )?;
    let appearance = geometric.rescore(&Appearance::default(), None)?;
    Ok(LookAlike {
        pairs: pairs.len(),
        appearance_edges: appearance.graph.edge_count(),
        geometric_edges: geometric.graph.edge_count(),
    })
}

/// The name of survey image `i`.
fn image_name(i: usize) -> String {
    format!("pano_{i:03}.png")
}

/// The survey image nearest to `p` (ties: the lower index).
fn nearest(poses: &[topomap_sim::survey::SurveyPose], p: [f64; 2]) -> usize {
    let mut best = (f64::INFINITY, 0);
    for (i, s) in poses.iter().enumerate() {
        let d = (s.pose.x - p[0]).hypot(s.pose.y - p[1]);
        if d < best.0 {
            best = (d, i);
        }
    }
    best.1
}

/// Fraction of nodes whose cluster's majority room is their room.
fn purity(labels: &[u32], rooms: &[u32]) -> f64 {
    let mut counts: BTreeMap<(u32, u32), usize> = BTreeMap::new();
    for (&l, &r) in labels.iter().zip(rooms) {
        *counts.entry((l, r)).or_default() += 1;
    }
    let mut best: BTreeMap<u32, usize> = BTreeMap::new();
    for (&(l, _), &c) in &counts {
        let b = best.entry(l).or_default();
        *b = (*b).max(c);
    }
    if labels.is_empty() {
        return 0.0;
    }
    best.values().sum::<usize>() as f64 / labels.len() as f64
}

fn pct(a: usize, b: usize) -> String {
    if b == 0 {
        "–".into()
    } else {
        format!("{:.1} %", 100.0 * a as f64 / b as f64)
    }
}

/// The report as markdown: the table next to the papers' figures, then the runs and timings.
fn markdown(r: &Report) -> String {
    let e = &r.evaluation;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# topomap demo: the simulated office (seed {})\n",
        r.seed
    );
    let _ = writeln!(
        s,
        "{} panoramas in {} rooms (a corridor and six offices; N1 and S3 share posters), \
         1 m survey grid plus poses through every door. Map: vocabulary-tree shortlist of 12, \
         brute-force ratio-test matching, planar 4-point verifier on bearings, {} \
         similarity. {} image pairs verified.\n",
        r.images, r.rooms, r.similarity, r.pairs_verified
    );
    let _ = writeln!(s, "| measure | this run | paper |");
    let _ = writeln!(s, "|---|---|---|");
    let _ = writeln!(
        s,
        "| images | {} | 234 (pruning), 240 (hierarchical map) |",
        r.images
    );
    let _ = writeln!(
        s,
        "| edges, appearance only → with geometry | {} → {} ({} dropped) | 3077 → 2536 (541 dropped) |",
        r.edges_appearance_only,
        r.edges_geometric,
        r.edges_appearance_only.saturating_sub(r.edges_geometric)
    );
    let _ = writeln!(
        s,
        "| edges between different rooms (most through doors), appearance only → with geometry | {} → {} | — |",
        r.cross_room_edges_appearance_only, r.cross_room_edges_geometric
    );
    let _ = writeln!(
        s,
        "| map edges between the two offices with the same posters (N1–S3), appearance only → with geometry | {} → {} | — |",
        r.shared_poster_edges_appearance_only, r.shared_poster_edges_geometric
    );
    let l = &r.look_alike;
    let _ = writeln!(
        s,
        "| all {} N1–S3 pairs forced through matching and verification: linked by appearance → by geometry | {} → {} | aliasing removed by the geometric constraint |",
        l.pairs, l.appearance_edges, l.geometric_edges
    );
    let _ = writeln!(
        s,
        "| CDS size | {} of {} ({}) | 25 of 234 (10.7 %) |",
        r.cds_size,
        r.images,
        pct(r.cds_size, r.images)
    );
    let _ = writeln!(
        s,
        "| leave-one-out localization against a CDS without the image | {}/{} ({}) | 226/234 (96.6 %) |",
        e.loo_cds.localized,
        e.loo_cds.total,
        pct(e.loo_cds.localized, e.loo_cds.total)
    );
    if let Some(c) = e.loo_cds.correct_within_2m {
        let _ = writeln!(
            s,
            "| … of which at a node within 2 m | {c}/{} ({}) | — |",
            e.loo_cds.total,
            pct(c, e.loo_cds.total)
        );
    }
    let _ = writeln!(
        s,
        "| clusters (normalized cut, automatic k) vs rooms | k = {}, ARI {:.3}, purity {:.3} | rooms found |",
        r.clusters, r.cluster_room_ari, r.cluster_room_purity
    );
    if let Some(c) = &e.loo_cluster {
        let _ = writeln!(
            s,
            "| leave-one-out cluster vote | {}/{} ({}) | 235/240 (97.9 %) |",
            c.correct,
            c.total,
            pct(c.correct, c.total)
        );
    }
    if let Some(h) = &e.headings {
        let _ = writeln!(
            s,
            "| heading error of the map's verified edges: σ, median; over 0.5 rad | {:.3}, {:.4} rad; {} of {} (max {:.2}) | σ = 0.31 rad |",
            h.sigma, h.median, h.gross, h.count, h.max
        );
    }
    let arrived = r.navigation.iter().filter(|n| n.arrived).count();
    let ratios: Vec<String> = r
        .navigation
        .iter()
        .map(|n| format!("{:.2}", n.ratio))
        .collect();
    let _ = writeln!(
        s,
        "| navigation: arrived, driven / shortest | {arrived}/{}, {} | 13.8 m vs 14.2 m |",
        r.navigation.len(),
        ratios.join(", ")
    );
    let _ = writeln!(s, "\n## Navigation runs (subgoal controller)\n");
    let _ = writeln!(
        s,
        "| route | goal | arrived | steps | driven m | shortest m | ratio | end error m | collisions |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for n in &r.navigation {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {} |",
            n.route,
            n.goal,
            n.arrived,
            n.steps,
            n.driven_m,
            n.shortest_m,
            n.ratio,
            n.end_error_m,
            n.collisions
        );
    }
    let t = &r.timings;
    let _ = writeln!(
        s,
        "\nSeconds: world {:.1}, render {:.1}, map {:.1}, look-alike pairs {:.1}, reduce + cluster \
         {:.2}, evaluate {:.1}, navigate {:.1}, pictures {:.2}; total {:.1}.",
        t.world,
        t.render,
        t.build,
        t.look_alike,
        t.reduce_cluster,
        t.evaluate,
        t.navigate,
        t.pictures,
        t.total
    );
    let _ = writeln!(
        s,
        "\nPictures: graph.svg (edges, nodes coloured by room), cds.svg (kept images), \
         clusters.svg (nodes coloured by cluster), route.svg (driven paths)."
    );
    s
}
