//! # A localization pipeline composed from traits at run time
//!
//! Every stage of topomap's pipeline is an object-safe trait, so a pipeline can be put together
//! from names (a config file, command-line flags) without generics: here a
//! `Box<dyn FeatureExtractor>`, an `Arc<dyn Matcher>`, a `Box<dyn ImageIndex>`, a
//! `Box<dyn Verifier>` and a `Box<dyn Similarity>`, each chosen by name.
//!
//! The example
//! 1. renders a survey of the simulated office (`topomap_sim`: a grid of panoramas, `--spacing`
//!    metres apart) and extracts their features — the map images;
//! 2. trains/fills the image index with them and builds the appearance graph on the index's
//!    shortlist (`--candidates` per image) — the map;
//! 3. renders `--queries` new panoramas at random places and headings (seeded) and localizes each
//!    one: index shortlist → match → verify → similarity, the best node wins;
//! 4. prints, per query, the node found, its similarity and inliers, the distance from the query's
//!    true position to the node's, and whether the node is in the query's room; then a summary.
//!
//! Run (defaults in brackets):
//!
//! ```text
//! cargo run --release -p topomap --example custom_pipeline -- \
//!     [--extractor sift|sift-1500|root-sift] [--matcher brute|kdtree] \
//!     [--index vocabtree|kdtree|exhaustive] \
//!     [--verifier planar|five-point|eight-point-essential|eight-point|homography] \
//!     [--similarity inlier-ratio|inlier-count|binary|appearance] \
//!     [--candidates 8] [--spacing 2] [--queries 12] [--seed 1]
//! ```
//!
//! With the defaults (sift, brute, vocabtree, planar, inlier-ratio) it takes about 15 s on two
//! cores, most of it rendering and SIFT; `--index kdtree` about 30 s. The verifiers on pixels (`eight-point`, `homography`) run too, but a panorama's
//! pixels do not follow their models — see the `swap_verifier` example.

use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap::graph::build::{PairRecord, evaluate_pair, pair_seed};
use topomap::graph::similarity::{SIMILARITY_NAMES, similarity_by_name};
use topomap::kdtree::{KdIndexParams, KdTreeIndex, KdTreeMatcher, KdTreeParams, Pca};
use topomap::prelude::*;
use topomap::robust::VERIFIER_NAMES;
use topomap::sim::floorplan::FloorPlan;
use topomap::sim::pose::Pose2;
use topomap::sim::render::{RenderParams, default_panorama};
use topomap::sim::survey::grid_poses;
use topomap::sim::world::{Scene, World, WorldParams};

/// Names accepted by `--extractor`.
const EXTRACTORS: [&str; 3] = ["sift", "sift-1500", "root-sift"];
/// Names accepted by `--matcher`.
const MATCHERS: [&str; 2] = ["brute", "kdtree"];
/// Names accepted by `--index`.
const INDEXES: [&str; 3] = ["vocabtree", "kdtree", "exhaustive"];
/// Distance of the map poses and the queries from the walls, metres.
const MARGIN: f64 = 0.5;
/// A query counts as localized well when its node is at most this far away, metres.
const NEAR_M: f64 = 2.0;

/// The command line.
#[derive(Debug, Clone)]
struct Args {
    extractor: String,
    matcher: String,
    index: String,
    verifier: String,
    similarity: String,
    candidates: usize,
    spacing: f64,
    queries: usize,
    seed: u64,
}

impl Default for Args {
    fn default() -> Self {
        Args {
            extractor: "sift".into(),
            matcher: "brute".into(),
            index: "vocabtree".into(),
            verifier: "planar".into(),
            similarity: "inlier-ratio".into(),
            candidates: 8,
            spacing: 2.0,
            queries: 12,
            seed: 1,
        }
    }
}

fn usage() -> String {
    format!(
        "usage: custom_pipeline [--extractor {}] [--matcher {}] [--index {}] [--verifier {}] \
         [--similarity {}] [--candidates K] [--spacing METRES] [--queries N] [--seed N]",
        EXTRACTORS.join("|"),
        MATCHERS.join("|"),
        INDEXES.join("|"),
        VERIFIER_NAMES.join("|"),
        SIMILARITY_NAMES.join("|"),
    )
}

/// Parses `--flag value` pairs; every error names the flag and the bad value.
fn parse_args(mut it: impl Iterator<Item = String>) -> std::result::Result<Args, String> {
    fn one_of(flag: &str, value: String, names: &[&str]) -> std::result::Result<String, String> {
        if names.contains(&value.as_str()) {
            Ok(value)
        } else {
            Err(format!(
                "{flag}: unknown name `{value}` (one of {})",
                names.join(", ")
            ))
        }
    }
    fn number<T: std::str::FromStr>(flag: &str, value: &str) -> std::result::Result<T, String> {
        value
            .parse()
            .map_err(|_| format!("{flag}: `{value}` is not a valid number"))
    }
    let mut args = Args::default();
    while let Some(flag) = it.next() {
        if flag == "--help" || flag == "-h" {
            return Err(String::new()); // not an error: print the usage
        }
        let value = it.next().ok_or_else(|| format!("{flag}: missing value"))?;
        match flag.as_str() {
            "--extractor" => args.extractor = one_of(&flag, value, &EXTRACTORS)?,
            "--matcher" => args.matcher = one_of(&flag, value, &MATCHERS)?,
            "--index" => args.index = one_of(&flag, value, &INDEXES)?,
            "--verifier" => args.verifier = one_of(&flag, value, &VERIFIER_NAMES)?,
            "--similarity" => args.similarity = one_of(&flag, value, &SIMILARITY_NAMES)?,
            "--candidates" => args.candidates = number(&flag, &value)?,
            "--spacing" => args.spacing = number(&flag, &value)?,
            "--queries" => args.queries = number(&flag, &value)?,
            "--seed" => args.seed = number(&flag, &value)?,
            other => return Err(format!("unknown flag `{other}`")),
        }
    }
    if args.candidates == 0 {
        return Err("--candidates: must be at least 1".into());
    }
    if !(args.spacing.is_finite() && args.spacing >= 0.5) {
        return Err(format!(
            "--spacing: {} m is too small (at least 0.5)",
            args.spacing
        ));
    }
    Ok(args)
}

/// A feature extractor by name.
fn extractor_by_name(name: &str) -> Result<Box<dyn FeatureExtractor>> {
    let params = match name {
        "sift" => SiftParams::default(),
        "sift-1500" => SiftParams {
            max_features: Some(1500),
            ..SiftParams::default()
        },
        "root-sift" => SiftParams {
            root_sift: true,
            ..SiftParams::default()
        },
        other => return Err(Error::invalid(format!("unknown extractor `{other}`"))),
    };
    Ok(Box::new(SiftExtractor::new(params)?))
}

/// A descriptor matcher by name.
fn matcher_by_name(name: &str) -> Result<Arc<dyn Matcher>> {
    Ok(match name {
        "brute" => Arc::new(BruteForce::default()),
        "kdtree" => Arc::new(KdTreeMatcher::new(KdTreeParams::default())?),
        other => return Err(Error::invalid(format!("unknown matcher `{other}`"))),
    })
}

/// An (empty) image index by name, trained on the map's descriptors where it needs training.
fn index_by_name(name: &str, map: &[FeatureSet], seed: u64) -> Result<Box<dyn ImageIndex>> {
    let descriptors: Vec<&[Sift]> = map.iter().map(|f| f.descriptors()).collect();
    Ok(match name {
        "vocabtree" => {
            let params = VocabParams {
                branching: 10,
                depth: 4,
                seed,
                ..VocabParams::default()
            };
            let vocabulary = Vocabulary::train(&descriptors, &params, &mut |_| {})?;
            Box::new(VocabTreeIndex::new(
                Arc::new(vocabulary),
                IndexParams::default(),
            ))
        }
        "kdtree" => {
            // The projection is fitted on an evenly strided sample of the map's descriptors.
            let all: Vec<Sift> = descriptors.concat();
            let step = (all.len() / 20_000).max(1);
            let sample: Vec<Sift> = all.iter().step_by(step).copied().collect();
            Box::new(KdTreeIndex::new(
                KdIndexParams::default(),
                Pca::fit_leading(&sample, 16)?,
            )?)
        }
        "exhaustive" => Box::new(ExhaustiveIndex::new()),
        other => return Err(Error::invalid(format!("unknown index `{other}`"))),
    })
}

/// The components of the pipeline, all behind trait objects.
struct Pipeline {
    extractor: Box<dyn FeatureExtractor>,
    matcher: Arc<dyn Matcher>,
    verifier: Box<dyn Verifier>,
    similarity: Box<dyn Similarity>,
}

/// One localization: the best node, with its evidence.
struct Found {
    node: usize,
    similarity: f64,
    inliers: usize,
}

/// Localizes `query` in the map: the index's top `k`, each matched and verified with the query as
/// image A, the node with the highest similarity (ties: the index's order). `None` when no
/// candidate has `S > 0`.
fn localize(
    pipeline: &Pipeline,
    index: &dyn ImageIndex,
    map: &[ImageInput<'_>],
    sigma_global: Option<f64>,
    query: &ImageInput<'_>,
    k: usize,
    seed: u64,
) -> Result<Option<Found>> {
    let shortlist = index.query(query.features, k)?;
    let q = map.len(); // the query's id in messages and seeds
    let mut best: Option<Found> = None;
    for candidate in shortlist {
        let node = usize::try_from(candidate.image)
            .map_err(|_| Error::invalid("index returned an id beyond usize"))?;
        let Some(image) = map.get(node) else {
            return Err(Error::invalid(format!(
                "index returned unknown node {node}"
            )));
        };
        let record: PairRecord = evaluate_pair(
            (q, query),
            (node, image),
            &*pipeline.matcher,
            &*pipeline.verifier,
            &MatchParams::default(),
            None,
            pair_seed(seed, q, node),
        )?;
        let s = pipeline
            .similarity
            .similarity(&record.evidence(sigma_global))?;
        if s > 0.0 && best.as_ref().is_none_or(|b| s > b.similarity) {
            best = Some(Found {
                node,
                similarity: s,
                inliers: record.n_inliers(),
            });
        }
    }
    Ok(best)
}

fn run(args: &Args) -> Result<()> {
    let t0 = Instant::now();
    let pipeline = Pipeline {
        extractor: extractor_by_name(&args.extractor)?,
        matcher: matcher_by_name(&args.matcher)?,
        verifier: verifier_by_name(&args.verifier)?,
        similarity: similarity_by_name(&args.similarity)?,
    };
    println!(
        "pipeline: extractor {} ({}), matcher {}, index {}, verifier {} ({:?}), similarity {}",
        args.extractor,
        pipeline.extractor.name(),
        pipeline.matcher.name(),
        args.index,
        pipeline.verifier.name(),
        pipeline.verifier.space(),
        pipeline.similarity.name()
    );

    // 1. The map images: a survey grid of panoramas.
    let plan = FloorPlan::office();
    let world = World::new(&plan, &WorldParams::default())?;
    let camera = default_panorama()?;
    let render = |pose: &Pose2| -> Result<GrayImage> {
        Ok(world
            .render(pose, &camera, &Scene::default(), &RenderParams::default())?
            .image)
    };
    let survey = grid_poses(&plan, args.spacing, MARGIN, Some(args.seed))?;
    let mut features = Vec::with_capacity(survey.len());
    for s in &survey {
        features.push(pipeline.extractor.extract(&render(&s.pose)?)?);
    }
    let t_images = t0.elapsed().as_secs_f64();

    // 2. The index and the appearance graph on its shortlist.
    let index = index_by_name(&args.index, &features, args.seed)?;
    let images: Vec<ImageInput<'_>> = features
        .iter()
        .map(|f| ImageInput::with_camera(f, &camera))
        .collect();
    fill_index(&*index, &images)?;
    // Each image's shortlist leaves the image itself out (`ImageIndex::query_excluding`).
    let candidates = CandidatePairs::Shortlist {
        index: &*index,
        k: args.candidates,
    };
    let graph = build_appearance_graph_with(
        &images,
        &candidates,
        &*pipeline.matcher,
        &*pipeline.verifier,
        &*pipeline.similarity,
        &BuildParams {
            seed: args.seed,
            ..BuildParams::default()
        },
    )?;
    let t_map = t0.elapsed().as_secs_f64();
    println!(
        "map: {} panoramas ({:.0} features on average), {} pairs verified, {} edges; {:.1} s images, {:.1} s index + graph",
        images.len(),
        features.iter().map(FeatureSet::len).sum::<usize>() as f64 / features.len().max(1) as f64,
        graph.records.len(),
        graph.graph.edge_count(),
        t_images,
        t_map - t_images
    );

    // 3. Queries at random places (seeded), localized one by one.
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed ^ 0x51E5_0F0E_C0DE);
    let (mut localized, mut near, mut same_room) = (0usize, 0usize, 0usize);
    let mut errors = Vec::new();
    let t_q = Instant::now();
    println!(
        "query  true position (room)      → node  its position (room)     S       inliers  distance"
    );
    for qi in 0..args.queries {
        let room_index = rng.random_range(0..plan.rooms.len());
        let Some(room) = plan.rooms.get(room_index) else {
            continue;
        };
        let x = rng.random_range(room.min[0] + MARGIN..room.max[0] - MARGIN);
        let y = rng.random_range(room.min[1] + MARGIN..room.max[1] - MARGIN);
        let theta = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let pose = Pose2::new(x, y, theta);
        let qf = pipeline.extractor.extract(&render(&pose)?)?;
        let query = ImageInput::with_camera(&qf, &camera);
        let found = localize(
            &pipeline,
            &*index,
            &images,
            graph.sigma_global,
            &query,
            args.candidates,
            args.seed.wrapping_add(qi as u64),
        )?;
        let here = format!("({x:5.2}, {y:5.2}) {:<10}", room.name);
        match found.and_then(|f| survey.get(f.node).map(|s| (f, s))) {
            Some((f, s)) => {
                let d = pose.distance(&s.pose);
                let node_room = plan.rooms.get(s.room).map_or("?", |r| r.name.as_str());
                localized += 1;
                near += usize::from(d <= NEAR_M);
                same_room += usize::from(s.room == room_index);
                errors.push(d);
                println!(
                    "{qi:>5}  {here} → {:>4}  ({:5.2}, {:5.2}) {node_room:<10}  {:.3}  {:>7}  {d:5.2} m",
                    f.node, s.pose.x, s.pose.y, f.similarity, f.inliers
                );
            }
            None => println!("{qi:>5}  {here} → not localized (no candidate with S > 0)"),
        }
    }
    errors.sort_by(f64::total_cmp);
    let median = errors.get(errors.len() / 2).copied().unwrap_or(f64::NAN);
    println!(
        "summary: {localized}/{} localized, {near} within {NEAR_M} m, {same_room} in the right room, median distance {median:.2} m; {:.2} s per query; {:.1} s in all",
        args.queries,
        t_q.elapsed().as_secs_f64() / args.queries.max(1) as f64,
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

fn main() -> ExitCode {
    let args = match parse_args(std::env::args().skip(1)) {
        Ok(a) => a,
        Err(e) if e.is_empty() => {
            println!("{}", usage());
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            eprintln!("error: {e}\n{}", usage());
            return ExitCode::from(2);
        }
    };
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
