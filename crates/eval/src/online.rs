//! The online row of a world: a robot drives a tour through the building, and the online builder
//! ([`OnlineBuilder`]) maps the frames as they come; the map and every frame's outcome are
//! measured against the renderer's truth.
//!
//! The tour is [`tour_poses`] (shortest paths between random waypoints, one frame every
//! [`ONLINE_FRAME_SPACING`] metres, one capture session); the map is built with the given
//! [`BuildConfig`] (`online = true`, the world's camera and seed). Columns:
//!
//! - **matched frames** are frames that matched a map node and were not added; a **false match**
//!   shares no surface patch with its node (the robot would believe it is somewhere it does not
//!   see); the match distance is the metres between the frame and its node;
//! - links are the map's pair links (its sequence links, `S = 0` odometry links between
//!   consecutive nodes, are counted apart); false links, look-alike links, headings and pose
//!   failures as in the batch table ([`crate::collection`]);
//! - leave-one-out localization of the map's nodes ([`evaluate_map`]).

use std::time::Instant;

use serde::Serialize;
use topomap_map::evaluate::Truth;
use topomap_map::online::{FrameOutcome, OnlineBuilder};
use topomap_map::{BuildConfig, EdgeKind, Map, MapStore, Pipeline, SqliteStore};
use topomap_sim::landmarks::tour_poses;
use topomap_sim::pose::Pose2;
use topomap_traits::{FeatureSet, Outcome, Result};

use crate::collection::{components, evaluate_map, pose_measures};
use crate::row::Count;
use crate::worlds::{WorldScene, WorldSpec, extract_rendered};

/// Metres between consecutive frames of the online tour.
pub const ONLINE_FRAME_SPACING: f64 = 0.3;

/// One world's online map, measured.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct OnlineRow {
    /// World name.
    pub name: String,
    /// Camera model of the frames.
    pub camera: String,
    /// Frames of the tour.
    pub frames: usize,
    /// Nodes of the map (frames added).
    pub nodes: usize,
    /// Frames that matched a node (not added).
    pub matched: usize,
    /// Matched frames that share no surface with their node.
    pub false_matches: usize,
    /// Median distance (metres) between a matched frame and its node.
    pub match_distance_median: Option<f64>,
    /// 95th percentile of that distance.
    pub match_distance_p95: Option<f64>,
    /// Pair links of the map.
    pub links: usize,
    /// Sequence links (`S = 0`) of the map.
    pub sequence_links: usize,
    /// Pair links between nodes that share no surface.
    pub false_links: usize,
    /// Pair links between two rooms that hang the same posters (`None`: no such rooms).
    pub look_alike_links: Option<usize>,
    /// Connected components of the map (pair and sequence links).
    pub components: usize,
    /// Pair links with a pose (outcome Verified).
    pub posed_links: usize,
    /// Posed links whose heading is off by more than 0.5 rad.
    pub heading_gross: usize,
    /// Median heading error of the posed links, radians.
    pub heading_median: Option<f64>,
    /// Pair links of at least 0.2 m without a pose or with a wrong one.
    pub link_pose_failures: Count,
    /// Leave-one-out localization of the nodes.
    pub loo_localization: Count,
    /// Wall-clock seconds of the online build (extraction excluded).
    pub build_seconds: f64,
}

/// The online table's header (Markdown).
pub const ONLINE_HEADER: &str = "| world | camera | frames | nodes | matched frames (false) | match distance median / 95 % | pair links (sequence) | false links | look-alike links | components | heading > 0.5 rad (median) | link pose failures | LOO localization | build s |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|";

fn metres(v: Option<f64>) -> String {
    v.map_or("–".into(), |m| format!("{m:.2} m"))
}

fn share(n: usize, d: usize) -> String {
    if d == 0 {
        format!("{n}/0")
    } else {
        format!("{n}/{d} ({:.1} %)", 100.0 * n as f64 / d as f64)
    }
}

impl OnlineRow {
    /// The row as one Markdown table line (see [`ONLINE_HEADER`]).
    pub fn markdown(&self) -> String {
        format!(
            "| {} | {} | {} | {} | {} ({}) | {} / {} | {} ({}) | {} | {} | {} | {}, {} | {} | {} | {:.1} |",
            self.name,
            self.camera,
            self.frames,
            self.nodes,
            self.matched,
            self.false_matches,
            metres(self.match_distance_median),
            metres(self.match_distance_p95),
            self.links,
            self.sequence_links,
            share(self.false_links, self.links),
            self.look_alike_links.map_or("–".into(), |n| n.to_string()),
            self.components,
            share(self.heading_gross, self.posed_links),
            self.heading_median
                .map_or("–".into(), |m| format!("{m:.4} rad")),
            share(self.link_pose_failures.hits, self.link_pose_failures.total),
            share(self.loo_localization.hits, self.loo_localization.total),
            self.build_seconds
        )
    }
}

/// The whole online table.
pub fn online_markdown(rows: &[OnlineRow]) -> String {
    let mut out = String::from(ONLINE_HEADER);
    for r in rows {
        out.push('\n');
        out.push_str(&r.markdown());
    }
    out.push('\n');
    out
}

/// The `q`-quantile (0 ≤ q ≤ 1, nearest rank) of `v`, sorted in place.
fn quantile(v: &mut [f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v.get(i).copied()
}

/// Renders a tour through `spec`'s world, builds its map online with `config` (the world's
/// camera and seed, `online = true`) and measures it.
///
/// Errors: world generation, the tour, rendering, extraction, the online build and the
/// evaluation.
pub fn run_online(spec: &WorldSpec, config: &BuildConfig) -> Result<OnlineRow> {
    let scene = WorldScene::new(spec)?;
    let plan = &scene.plan;
    let area: f64 = plan.rooms.iter().map(|r| r.area()).sum();
    let n = (area as usize).clamp(150, 400);
    let tour = tour_poses(plan, n, ONLINE_FRAME_SPACING, 0.35, spec.seed)?;
    let poses: Vec<(Pose2, usize)> = tour
        .iter()
        .map(|&p| (p, plan.room_at(p.position()).unwrap_or(0)))
        .collect();
    // One session: a robot's one drive.
    let poses = scene.free_poses(poses, true);
    let (images, patches) = scene.render(&poses)?;
    let config = BuildConfig {
        camera: scene.spec_text.clone(),
        seed: spec.seed,
        online: true,
        ..config.clone()
    };
    let pipeline = Pipeline::new(&config)?;
    let frames = extract_rendered(&scene.name, images, &scene.spec_text, &pipeline)?;
    let truth = scene.truth(&poses, &patches);
    let covis = |a: usize, b: usize| truth.covisible.as_ref().map_or(1, |c| c(a, b));

    let mut store = SqliteStore::in_memory()?;
    let t = Instant::now();
    let training: Vec<&FeatureSet> = frames.iter().map(|f| &f.features).collect();
    let mut builder = OnlineBuilder::new(&mut store, &config, &training)?;
    // The frame of each node, and the matched frames with their node.
    let mut node_frame: Vec<usize> = Vec::new();
    let mut matches: Vec<(usize, u32)> = Vec::new();
    for (i, f) in frames.iter().enumerate() {
        match builder.push(f)? {
            FrameOutcome::Added { .. } => node_frame.push(i),
            FrameOutcome::Matched { node, .. } => matches.push((i, node)),
        }
    }
    let loops = builder.loop_report().clone();
    drop(builder);
    let build_seconds = t.elapsed().as_secs_f64();
    eprintln!(
        "online loop constraints: {} new links judged, {} reversed, {} withdrawn",
        loops.checked,
        loops.reversed.len(),
        loops.withdrawn.len()
    );

    let frame_of = |node: u32| node_frame.get(node as usize).copied();
    let mut row = OnlineRow {
        name: scene.name.clone(),
        camera: spec.camera.name().to_string(),
        frames: frames.len(),
        nodes: node_frame.len(),
        matched: matches.len(),
        build_seconds,
        ..OnlineRow::default()
    };
    let mut distances = Vec::new();
    for &(f, node) in &matches {
        let Some(nf) = frame_of(node) else { continue };
        if covis(f, nf) == 0 {
            row.false_matches += 1;
        }
        if let Some((_, d)) = (truth.relative)(nf, f) {
            distances.push(d);
        }
    }
    row.match_distance_median = quantile(&mut distances, 0.5);
    row.match_distance_p95 = quantile(&mut distances, 0.95);

    let edges = store.edges()?;
    let mut all = Vec::with_capacity(edges.len());
    let mut pair_links = Vec::new();
    for e in &edges {
        let (Some(a), Some(b)) = (frame_of(e.a), frame_of(e.b)) else {
            continue;
        };
        all.push((e.a as usize, e.b as usize));
        match e.kind {
            EdgeKind::Sequence => row.sequence_links += 1,
            EdgeKind::Pair => {
                let pose = e.pose.filter(|_| e.outcome == Some(Outcome::Verified));
                pair_links.push((a, b, pose));
            }
        }
    }
    row.links = pair_links.len();
    row.false_links = pair_links
        .iter()
        .filter(|&&(a, b, _)| covis(a, b) == 0)
        .count();
    if !truth.look_alike.is_empty() {
        row.look_alike_links = Some(
            pair_links
                .iter()
                .filter(|&&(a, b, _)| truth.look_alike(a, b))
                .count(),
        );
    }
    row.components = components(row.nodes, &all);
    let pm = pose_measures(pair_links.iter().copied(), &truth.relative);
    row.posed_links = pm.posed;
    row.heading_gross = pm.heading_gross;
    row.heading_median = pm.heading_median;
    row.link_pose_failures = pm.failures;

    let map = Map::load(&store)?;
    let eval_truth = Truth {
        images: node_frame
            .iter()
            .filter_map(|&f| {
                let p = truth.poses.get(f)?.clone()?;
                Some((frames.get(f)?.name.clone(), p))
            })
            .collect(),
    };
    let ev = evaluate_map(&map, None, &eval_truth, config.seed)?;
    row.loo_localization = Count {
        hits: ev.loo_cds.localized,
        total: ev.loo_cds.total,
    };
    Ok(row)
}
