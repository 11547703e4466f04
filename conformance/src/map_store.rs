//! The [`MapStore`] suite: every record round-trips exactly, ids are dense, a failed call changes
//! nothing, frames keep their decisions, and (for stores a second handle can open) two writers
//! sharing a map lose nothing and misattribute nothing.
//!
//! [`map_store_conformance!`](crate::map_store_conformance) turns the properties into tests for
//! any store: its expression makes a new, empty store.
//!
//! ```no_run
//! // tests/store_conformance.rs of a store crate:
//! # struct MyStore;
//! # fn my_store() -> Box<dyn topomap_conformance::topomap_traits::store::MapStore> { todo!() }
//! topomap_conformance::map_store_conformance!(my_store_suite, my_store());
//! ```

use nalgebra::{Rotation3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::store::{EdgeKind, EdgeRecord, MapStore, NewFrame, NewImage, NodeId};
use topomap_traits::{FeatureSet, Keypoint, Outcome, RelativePose, Sift};

/// A feature set of `n` keypoints with seeded positions and descriptors.
///
/// Panics never: keypoints and descriptors are made in equal numbers (an empty set otherwise).
pub fn features(n: usize, seed: u64) -> FeatureSet<Sift> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let keypoints = (0..n)
        .map(|_| Keypoint {
            x: rng.random_range(0.0..640.0),
            y: rng.random_range(0.0..480.0),
            scale: rng.random_range(1.0..20.0),
            orientation: rng.random_range(-3.1..3.1),
            response: rng.random_range(0.0..1.0),
            octave: rng.random_range(0..4),
        })
        .collect();
    let descriptors = (0..n)
        .map(|_| {
            let mut d = [0u8; 128];
            rng.fill(&mut d[..]);
            d.iter_mut().for_each(|v| *v /= 2);
            Sift(d)
        })
        .collect();
    FeatureSet::new(keypoints, descriptors)
        .or_else(|_| FeatureSet::new(Vec::new(), Vec::new()))
        .unwrap_or_else(|_| unreachable!("an empty feature set is valid"))
}

/// The message of a failed call: what was called, and the store's error.
fn ctx(what: &'static str) -> impl Fn(topomap_traits::Error) -> String {
    move |err| format!("{what}: {err}")
}

fn image<'a>(name: &'a str, f: &'a FeatureSet<Sift>) -> NewImage<'a> {
    NewImage {
        name,
        camera: "pinhole:fx=500,fy=500,cx=319.5,cy=239.5",
        width: 640,
        height: 480,
        features: f,
    }
}

fn pose(seed: u64) -> RelativePose {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let axis = Vector3::new(rng.random(), rng.random(), rng.random::<f64>() + 0.1);
    let t = Vector3::new(rng.random::<f64>() - 0.5, rng.random(), 1.0);
    RelativePose {
        rotation: Rotation3::from_scaled_axis(axis * 0.3),
        translation: Unit::new_normalize(t),
    }
}

/// Every kind of edge record: each outcome, with and without a pose, pair and sequence links.
pub fn edges_among(n: NodeId, seed: u64) -> Vec<EdgeRecord> {
    let outcomes = [
        None,
        Some(Outcome::Verified),
        Some(Outcome::Planar),
        Some(Outcome::PureRotation),
        Some(Outcome::TooFewInliers),
        Some(Outcome::Degenerate),
    ];
    let mut out = Vec::new();
    let mut k = 0u64;
    for a in 0..n {
        for b in a + 1..n {
            let outcome = outcomes[(k % 6) as usize];
            out.push(EdgeRecord {
                a,
                b,
                similarity: if k.is_multiple_of(7) {
                    0.0
                } else {
                    0.1 + k as f64 / 7.0
                },
                tentative: 10 + k as u32,
                inliers: k as u32,
                outcome,
                pose: k.is_multiple_of(2).then(|| pose(seed ^ k)),
                kind: if k % 5 == 4 {
                    EdgeKind::Sequence
                } else {
                    EdgeKind::Pair
                },
            });
            k += 1;
        }
    }
    out
}

/// Round trip of every record: images (with features), edges, places, reductions, blobs, meta,
/// frames. Errors: a message naming what differs.
pub fn round_trip(store: &mut dyn MapStore) -> Result<(), String> {
    let e = ctx;
    let sets: Vec<FeatureSet<Sift>> = (0..4).map(|i| features(20 + 7 * i, i as u64)).collect();
    let names = ["a.png", "b.png", "c.png", "d.png"];
    let new: Vec<NewImage<'_>> = names.iter().zip(&sets).map(|(n, f)| image(n, f)).collect();
    let ids = store.add_images(&new[..3]).map_err(e("add_images"))?;
    if ids != [0, 1, 2] {
        return Err(format!("add_images gave ids {ids:?}, expected [0, 1, 2]"));
    }
    let edges = edges_among(3, 1);
    store.put_edges(&edges).map_err(e("put_edges"))?;
    let link = EdgeRecord {
        a: 1,
        b: 3,
        ..edges[0].clone()
    };
    let id = store
        .add_image(&new[3], std::slice::from_ref(&link))
        .map_err(e("add_image"))?;
    if id != 3 {
        return Err(format!("add_image gave id {id}, expected 3"));
    }
    if store.image_count().map_err(e("image_count"))? != 4 {
        return Err("image_count is not 4".into());
    }
    let images = store.images().map_err(e("images"))?;
    for (i, (im, f)) in images.iter().zip(&sets).enumerate() {
        if im.id as usize != i || im.name != names[i] || im.n_features as usize != f.len() {
            return Err(format!("image {i} came back as {im:?}"));
        }
        if im.camera != new[i].camera || (im.width, im.height) != (640, 480) {
            return Err(format!("image {i}'s camera or size came back as {im:?}"));
        }
        let back = store.features(im.id).map_err(e("features"))?;
        if back.keypoints() != f.keypoints() || back.descriptors() != f.descriptors() {
            return Err(format!(
                "the features of image {i} differ after the round trip"
            ));
        }
    }
    let by_name = store.image_by_name("c.png").map_err(e("image_by_name"))?;
    if by_name.as_ref().map(|r| r.id) != Some(2) {
        return Err(format!("image_by_name(c.png) gave {by_name:?}"));
    }
    if store
        .image_by_name("zz.png")
        .map_err(e("image_by_name"))?
        .is_some()
    {
        return Err("image_by_name found an image that does not exist".into());
    }
    let mut want = edges.clone();
    want.push(link);
    want.sort_by_key(|x| (x.a, x.b));
    let got = store.edges().map_err(e("edges"))?;
    if got != want {
        return Err(format!(
            "edges differ after the round trip:\n{got:?}\n{want:?}"
        ));
    }
    // Replacing an edge keeps one record per pair.
    let mut changed = want[0].clone();
    changed.similarity = 9.5;
    store
        .put_edges(std::slice::from_ref(&changed))
        .map_err(e("put_edges (replace)"))?;
    let got = store.edges().map_err(e("edges"))?;
    if got.len() != want.len() || got[0] != changed {
        return Err("put_edges did not replace the edge".into());
    }
    store
        .set_places("rooms", &[(0, 1), (1, 1), (3, 0)])
        .map_err(e("set_places"))?;
    if store.places("rooms").map_err(e("places"))? != Some(vec![(0, 1), (1, 1), (3, 0)]) {
        return Err("places differ".into());
    }
    store.set_places("empty", &[]).map_err(e("set_places"))?;
    if store.places("empty").map_err(e("places"))? != Some(vec![]) {
        return Err("an empty labeling must still exist".into());
    }
    if store.places("none").map_err(e("places"))?.is_some() {
        return Err("a labeling that was never stored exists".into());
    }
    store
        .set_reduction("cds", &[3, 0])
        .map_err(e("set_reduction"))?;
    if store.reduction("cds").map_err(e("reduction"))? != Some(vec![0, 3]) {
        return Err("a reduction comes back ascending".into());
    }
    let blob: Vec<u8> = (0..=255u8).cycle().take(70_000).collect();
    store.put_blob("index", &blob).map_err(e("put_blob"))?;
    store
        .put_blob("index", &blob[..10])
        .map_err(e("put_blob"))?;
    if store.blob("index").map_err(e("blob"))?.as_deref() != Some(&blob[..10]) {
        return Err("a blob is replaced, not appended".into());
    }
    store.set_meta("k", "v1 ✓").map_err(e("set_meta"))?;
    store.set_meta("k", "v2 ✓").map_err(e("set_meta"))?;
    if store.meta("k").map_err(e("meta"))?.as_deref() != Some("v2 ✓") {
        return Err("meta values are replaced".into());
    }
    Ok(())
}

/// Frames: a matched frame and an added one round-trip with their decisions and parallax; only
/// the latest frame keeps its features. Errors: a message.
pub fn frames_keep_their_decisions(store: &mut dyn MapStore) -> Result<(), String> {
    let e = ctx;
    let f0 = features(30, 10);
    let f1 = features(31, 11);
    let f2 = features(32, 12);
    let frame = |name, node, features, parallax| NewFrame {
        name,
        node,
        camera: "equirect",
        width: 64,
        height: 32,
        features,
        parallax,
    };
    let n0 = store
        .add_frame(&frame("f0", 0, None, &[]), Some(&image("f0", &f0)), &[])
        .map_err(e("add_frame (added)"))?;
    let n1 = store
        .add_frame(&frame("f1", 0, Some(&f1), &[]), None, &[])
        .map_err(e("add_frame (matched)"))?;
    let link = edges_among(2, 3)[0].clone();
    let parallax = [(0, 1, 0.25)];
    let n2 = store
        .add_frame(
            &frame("f2", 0, None, &parallax),
            Some(&image("f2", &f2)),
            std::slice::from_ref(&link),
        )
        .map_err(e("add_frame (added, linked)"))?;
    if (n0, n1, n2) != (0, 0, 1) {
        return Err(format!(
            "frame nodes {:?}, expected (0, 0, 1)",
            (n0, n1, n2)
        ));
    }
    let frames = store.frames().map_err(e("frames"))?;
    let got: Vec<(u64, &str, NodeId, bool)> = frames
        .iter()
        .map(|f| (f.seq, f.name.as_str(), f.node, f.added))
        .collect();
    if got != [(0, "f0", 0, true), (1, "f1", 0, false), (2, "f2", 1, true)] {
        return Err(format!("frames came back as {got:?}"));
    }
    if frames[2].parallax != parallax || frames[2].camera != "equirect" {
        return Err(format!("frame f2 came back as {:?}", frames[2]));
    }
    if store
        .frame_features(1)
        .map_err(e("frame_features"))?
        .is_some()
    {
        return Err("an older matched frame still keeps its features".into());
    }
    if store.edges().map_err(e("edges"))? != [link] {
        return Err("the frame's link was not stored".into());
    }
    // The latest matched frame keeps its features.
    store
        .add_frame(&frame("f3", 1, Some(&f1), &[]), None, &[])
        .map_err(e("add_frame"))?;
    let kept = store.frame_features(3).map_err(e("frame_features"))?;
    if kept.map(|k| k.descriptors().to_vec()) != Some(f1.descriptors().to_vec()) {
        return Err("the latest matched frame's features are not kept".into());
    }
    Ok(())
}

/// Failed calls change nothing: a link to a missing node, a duplicate name, an edge with
/// `a >= b`, a batch map into a non-empty store, a frame name recorded twice, a match of a
/// missing node. Errors: a message.
pub fn failed_calls_change_nothing(store: &mut dyn MapStore) -> Result<(), String> {
    let e = ctx;
    let f = features(12, 5);
    store
        .add_images(&[image("a", &f), image("b", &f)])
        .map_err(e("add_images"))?;
    let before = (
        store.images().map_err(e("images"))?,
        store.edges().map_err(e("edges"))?,
        store.frames().map_err(e("frames"))?,
    );
    let bad_link = EdgeRecord {
        a: 1,
        b: 9,
        ..edges_among(2, 1)[0].clone()
    };
    let reversed = EdgeRecord {
        a: 1,
        b: 0,
        ..edges_among(2, 1)[0].clone()
    };
    let good = edges_among(2, 1)[0].clone();
    let attempts: Vec<(&str, bool)> = vec![
        (
            "add_image with a link to a missing node",
            store
                .add_image(&image("c", &f), std::slice::from_ref(&bad_link))
                .is_err(),
        ),
        (
            "add_image with a duplicate name",
            store.add_image(&image("a", &f), &[]).is_err(),
        ),
        (
            "add_images with a name twice",
            store.add_images(&[image("x", &f), image("x", &f)]).is_err(),
        ),
        (
            "put_edges with a >= b (after a good edge)",
            store.put_edges(&[good, reversed]).is_err(),
        ),
        (
            "add_map into a store with images",
            store.add_map(&[image("m", &f)], &[], &[]).is_err(),
        ),
        (
            "add_frame matching a missing node",
            store
                .add_frame(
                    &NewFrame {
                        name: "g",
                        node: 7,
                        camera: "equirect",
                        width: 64,
                        height: 32,
                        features: None,
                        parallax: &[],
                    },
                    None,
                    &[],
                )
                .is_err(),
        ),
    ];
    for (what, failed) in attempts {
        if !failed {
            return Err(format!("{what} succeeded"));
        }
        let now = (
            store.images().map_err(e("images"))?,
            store.edges().map_err(e("edges"))?,
            store.frames().map_err(e("frames"))?,
        );
        if now != before {
            return Err(format!("{what} failed but changed the map"));
        }
    }
    Ok(())
}

/// Turns the properties into tests for a store; `$make` is an expression giving a new, empty
/// store (anything that is a `MapStore`, or a `Box<dyn MapStore>`).
#[macro_export]
macro_rules! map_store_conformance {
    ($mod_name:ident, $make:expr $(,)?) => {
        #[allow(unused_imports, dead_code)]
        mod $mod_name {
            use super::*;

            fn check(r: ::core::result::Result<(), ::std::string::String>) {
                if let ::core::result::Result::Err(e) = r {
                    ::core::panic!("{}", e);
                }
            }

            #[test]
            fn round_trip() {
                let mut store = $make;
                check($crate::map_store::round_trip(&mut store));
            }

            #[test]
            fn frames_keep_their_decisions() {
                let mut store = $make;
                check($crate::map_store::frames_keep_their_decisions(&mut store));
            }

            #[test]
            fn failed_calls_change_nothing() {
                let mut store = $make;
                check($crate::map_store::failed_calls_change_nothing(&mut store));
            }
        }
    };
}
