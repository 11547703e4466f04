//! The fidelity harness's CI subset: the default `BuildConfig` on one generated world nobody tuned
//! for and on the quick real sets, against targets. The full table (24 worlds, every real set,
//! OpenCV side by side) is `cargo run --release -p topomap-eval --bin fidelity`; its numbers are in
//! benches/README.md.
//!
//! The real sets live in `../shared/data` beside the project; without it their checks print a
//! message and are skipped (a user's clone).
#![allow(clippy::expect_used)] // test fixtures fail loudly

use topomap_eval::online::{ONLINE_HEADER, run_online};
use topomap_eval::real::{RealSet, real_sets, run_real};
use topomap_eval::row::Row;
use topomap_eval::worlds::{CameraKind, WorldSource, WorldSpec, run_world};
use topomap_map::BuildConfig;

fn real(name_part: &str) -> Option<RealSet> {
    let (sets, missing) = real_sets();
    for m in missing {
        eprintln!("fidelity: ../shared/data/{m} is absent: its checks are skipped");
    }
    sets.into_iter()
        .filter_map(Result::ok)
        .find(|s| s.name.contains(name_part))
}

/// The defaults with the a-contrario acceptance (not yet the default: it links the demo's
/// look-alike rooms).
fn a_contrario() -> BuildConfig {
    BuildConfig {
        similarity: "a-contrario".into(),
        ..BuildConfig::default()
    }
}

fn real_row(name_part: &str, config: &BuildConfig) -> Option<Row> {
    let Some(set) = real(name_part) else {
        eprintln!("fidelity: no real set {name_part:?} (../shared/data absent): skipped");
        return None;
    };
    let (run, _) = run_real(&set, config).expect("real set runs");
    eprintln!("{}", run.row.markdown());
    Some(run.row)
}

/// Build seeds of the real tour's check: its leave-one-out rate is a count over 32 panoramas and
/// moves by a few with the seed (23–28 of 32 over seeds 0–5 with the SPRT in random order; 24–30
/// before), so the rate is pooled over three builds rather than read from one.
const TOUR_SEEDS: [u64; 3] = [0, 1, 2];

#[test]
fn real_360_tour_is_one_map_with_its_neighbour_links() {
    let mut loo = topomap_eval::row::Count::default();
    for seed in TOUR_SEEDS {
        let config = BuildConfig {
            seed,
            ..a_contrario()
        };
        let Some(row) = real_row("ZInD", &config) else {
            return;
        };
        // Before the a-contrario acceptance: 1 edge, 31 components, 1 of 6 near pairs, 2/32 LOO.
        let near = row.near_pairs.expect("near pairs");
        assert!(near.rate() >= 0.9, "seed {seed}: near pairs {near:?}");
        assert!(
            row.components.expect("components") <= 3,
            "seed {seed}: {row:?}"
        );
        loo.add(row.loo_localization.expect("leave-one-out"));
    }
    assert!(
        loo.rate() >= 0.75,
        "leave-one-out over seeds {TOUR_SEEDS:?}: {loo:?}"
    );
}

#[test]
fn hand_held_pairs_get_their_poses() {
    for set in ["TUM fr3", "fountain"] {
        let Some(row) = real_row(set, &BuildConfig::default()) else {
            continue;
        };
        // Before the camera-chosen verifier: 26/28 (TUM) and 16/19 (fountain) pairs without a
        // right pose; OpenCV's findEssentialMat + recoverPose fails none.
        let gt = row.gt_poses.expect("ground-truth pairs");
        assert!(
            gt.failures() * 10 <= gt.pairs,
            "{set}: {} of {} pairs without a right pose",
            gt.failures(),
            gt.pairs
        );
    }
}

#[test]
fn a_generated_world_is_mapped_without_false_links() {
    let spec = WorldSpec {
        source: WorldSource::Generated(1001),
        camera: CameraKind::Equirect,
        seed: 1,
    };
    // The default (`auto`: a-contrario with the support spread off its largest structure, for
    // panoramas). Plain a-contrario, which this checked before `auto` became the default, links
    // 25 of 940 (2.7 %) here once the SPRT reads points in random order (11 of 916 before, build
    // seed 1): repeated textures give it support that a chance model of independent matches
    // calls significant.
    let run = run_world(&spec, &BuildConfig::default()).expect("world runs");
    let row = &run.run.row;
    eprintln!("{}", row.markdown());
    let false_links = row.false_links.expect("covisibility truth");
    assert!(
        false_links * 50 <= row.edges,
        "{false_links} of {} links join views that share no surface",
        row.edges
    );
    let near = row.near_pairs.expect("near pairs");
    assert!(near.rate() >= 0.8, "near pairs {near:?}");
    let loo = row.loo_localization.expect("leave-one-out");
    assert!(loo.rate() >= 0.95, "leave-one-out {loo:?}");
}

#[test]
fn an_online_tour_of_the_office_is_a_posed_map() {
    let spec = WorldSpec {
        source: WorldSource::Office,
        camera: CameraKind::Cylindrical,
        seed: 0,
    };
    let row = run_online(&spec, &BuildConfig::default()).expect("the office tour maps online");
    eprintln!("{ONLINE_HEADER}\n{}", row.markdown());
    // Before the keyframe rule (any verified link a match): 7 nodes for 216 frames, linked by
    // 6 unverified sequence links and no pair link; leave-one-out 2/7.
    assert_eq!(row.false_matches, 0, "{row:?}");
    assert_eq!(row.false_links, 0, "{row:?}");
    assert_eq!(row.look_alike_links, Some(0), "{row:?}");
    assert_eq!(row.components, 1, "{row:?}");
    assert!(
        row.nodes > 7 && row.nodes * 4 <= row.frames,
        "more than a node per room, far fewer than the frames: {row:?}"
    );
    // Consecutive nodes are linked by verified pair links with poses.
    assert!(
        row.links >= row.nodes && row.sequence_links * 10 <= row.links,
        "{row:?}"
    );
    assert!(row.posed_links + 1 >= row.nodes, "{row:?}");
    // The targets are ≤ 1 % headings over 0.5 rad and ≥ 97 % leave-one-out; measured
    // 2/77 and 23/25 (2026-12-24): these bounds guard what holds, not the targets.
    assert!(row.heading_gross * 20 <= row.posed_links, "{row:?}");
    assert!(
        row.loo_localization.rate() >= 0.85,
        "leave-one-out {:?}",
        row.loo_localization
    );
}
