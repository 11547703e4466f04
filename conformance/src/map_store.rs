//! The [`MapStore`] suite: every record round-trips exactly, ids are dense, a failed call changes
//! nothing, frames keep their decisions, [`NEW_NODE`] names a new image in its links; and for
//! stores with a [`StoreSite`] (a file, a server database) several writers at once lose and
//! misattribute nothing, readers during writes see whole writes, a writer killed with SIGKILL loses
//! nothing it reported, and damage (changed features, a newer schema, another application's data)
//! is detected.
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
use topomap_traits::store::{
    EdgeKind, EdgeRecord, FrameRecord, ImageRecord, MapStore, NEW_NODE, Named, NewFrame, NewImage,
    NodeId,
};
use topomap_traits::{ErrorKind, FeatureSet, HasErrorKind, Keypoint, Outcome, RelativePose, Sift};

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
    // Many at once, in the order asked (repeats included); an unknown id is NotFound.
    let many = store.features_of(&[3, 0, 3]).map_err(e("features_of"))?;
    let want_many = [&sets[3], &sets[0], &sets[3]];
    if many.len() != 3
        || many
            .iter()
            .zip(want_many)
            .any(|(g, w)| g.descriptors() != w.descriptors() || g.keypoints() != w.keypoints())
    {
        return Err("features_of(&[3, 0, 3]) does not give those images' features in order".into());
    }
    match store.features_of(&[1, 9]) {
        Err(err) if err.kind() == ErrorKind::NotFound => {}
        other => {
            return Err(format!(
                "features_of an unknown id gave {:?}, not NotFound",
                other.map(|v| v.len())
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
    for (kind, want) in [
        (Named::Places, vec!["empty", "rooms"]),
        (Named::Reductions, vec!["cds"]),
        (Named::Blobs, vec!["index"]),
        (Named::Meta, vec!["k"]),
    ] {
        let got = store.names(kind).map_err(e("names"))?;
        if got != want {
            return Err(format!("names({kind:?}) = {got:?}, expected {want:?}"));
        }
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
        track: "",
        expected_seq: None,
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

/// What a failed call must leave as it was: images, edges and frames.
type MapState = (Vec<ImageRecord>, Vec<EdgeRecord>, Vec<FrameRecord>);

fn map_state(store: &dyn MapStore) -> Result<MapState, String> {
    let e = ctx;
    Ok((
        store.images().map_err(e("images"))?,
        store.edges().map_err(e("edges"))?,
        store.frames().map_err(e("frames"))?,
    ))
}

/// Frames of several writers: each track's latest matched frame keeps its features; a frame
/// decided on a map that has since gained a node or a link (`expected_seq` before them) is
/// refused with `Conflict` and changes nothing, one decided before frames that only matched is
/// stored; `frames_from`, `images_from` and `edges_of` agree
/// with the whole reads; `set_meta_if_absent` and `put_blob_if_absent` keep the first value.
/// Errors: a message.
pub fn frames_of_many_writers(store: &mut dyn MapStore) -> Result<(), String> {
    let e = ctx;
    let (fa, fb) = (features(20, 21), features(22, 23));
    let frame = |name, node, features, track, expected_seq| NewFrame {
        name,
        node,
        camera: "equirect",
        width: 64,
        height: 32,
        features,
        parallax: &[],
        track,
        expected_seq,
    };
    store
        .add_frame(
            &frame("a0", 0, None, "a", Some(0)),
            Some(&image("a0", &fa)),
            &[],
        )
        .map_err(e("add_frame a0"))?;
    store
        .add_frame(&frame("a1", 0, Some(&fa), "a", Some(1)), None, &[])
        .map_err(e("add_frame a1"))?;
    store
        .add_frame(&frame("b0", 0, Some(&fb), "b", Some(2)), None, &[])
        .map_err(e("add_frame b0"))?;
    // Each track's latest matched frame keeps its features.
    let kept = |store: &dyn MapStore, seq| -> Result<Option<Vec<Sift>>, String> {
        Ok(store
            .frame_features(seq)
            .map_err(e("frame_features"))?
            .map(|f| f.descriptors().to_vec()))
    };
    if kept(store, 1)? != Some(fa.descriptors().to_vec()) {
        return Err("track a's latest frame lost its features to track b's frame".into());
    }
    if kept(store, 2)? != Some(fb.descriptors().to_vec()) {
        return Err("track b's latest frame does not keep its features".into());
    }
    // Decided before a0 added its node: refused, nothing changed.
    let link = EdgeRecord {
        a: 0,
        b: NEW_NODE,
        ..edges_among(2, 5)[0].clone()
    };
    let refused = |store: &mut dyn MapStore,
                   f: &NewFrame<'_>,
                   im: Option<&NewImage<'_>>,
                   links: &[EdgeRecord],
                   why: &str|
     -> Result<(), String> {
        let before = map_state(store)?;
        match store.add_frame(f, im, links) {
            Err(err) if err.kind() == ErrorKind::Conflict => {}
            Err(err) => return Err(format!("{why}: failed with {err}, not Conflict")),
            Ok(_) => return Err(format!("{why}: stored")),
        }
        if map_state(store)? != before {
            return Err(format!("{why}: the refused frame changed the map"));
        }
        Ok(())
    };
    refused(
        store,
        &frame("a2", 0, None, "a", Some(0)),
        Some(&image("a2", &fa)),
        std::slice::from_ref(&link),
        "a frame decided before a node was added",
    )?;
    // Decided after a0: the frames since only matched, without links, and do not conflict.
    let id = store
        .add_frame(
            &frame("a2", 0, None, "a", Some(1)),
            Some(&image("a2", &fa)),
            std::slice::from_ref(&link),
        )
        .map_err(e("add_frame a2 after frames that changed nothing"))?;
    if id != 1 {
        return Err(format!("frame a2 became node {id}, expected 1"));
    }
    // A frame that stored a link (b1) conflicts with one decided before it.
    let with_link = NewFrame {
        parallax: &[(0, 1, 2.0)],
        ..frame("b1", 1, Some(&fb), "b", Some(4))
    };
    store
        .add_frame(&with_link, None, &[edges_among(2, 6)[0].clone()])
        .map_err(e("add_frame b1 (matched, with a link)"))?;
    refused(
        store,
        &frame("a3", 1, Some(&fa), "a", Some(4)),
        None,
        &[],
        "a frame decided before a link was stored",
    )?;
    // Track a moved on (a2), then track b (b1): their older frames' features are dropped.
    if kept(store, 1)?.is_some() || kept(store, 2)?.is_some() || kept(store, 4)?.is_none() {
        return Err("a new frame of a track did not drop only that track's kept features".into());
    }
    let frames = store.frames().map_err(e("frames"))?;
    let tracks: Vec<&str> = frames.iter().map(|f| f.track.as_str()).collect();
    if tracks != ["a", "a", "b", "a", "b"] {
        return Err(format!("tracks came back as {tracks:?}"));
    }
    if store.frames_from(2).map_err(e("frames_from"))? != frames[2..] {
        return Err("frames_from(2) is not the frames from 2 on".into());
    }
    if !store.frames_from(9).map_err(e("frames_from"))?.is_empty() {
        return Err("frames_from past the end is not empty".into());
    }
    if store.images_from(1).map_err(e("images_from"))? != store.images().map_err(e("images"))?[1..]
    {
        return Err("images_from(1) is not the images from 1 on".into());
    }
    let stored = store.edges().map_err(e("edges"))?;
    if store.edges_of(&[(0, 1), (0, 5)]).map_err(e("edges_of"))? != stored
        || !store.edges_of(&[(0, 5)]).map_err(e("edges_of"))?.is_empty()
    {
        return Err("edges_of does not give the stored edges of the pairs asked".into());
    }
    // The first value stays.
    if store
        .set_meta_if_absent("k", "first")
        .map_err(e("set_meta_if_absent"))?
        != "first"
        || store
            .set_meta_if_absent("k", "second")
            .map_err(e("set_meta_if_absent"))?
            != "first"
        || store.meta("k").map_err(e("meta"))?.as_deref() != Some("first")
    {
        return Err("set_meta_if_absent does not keep the first value".into());
    }
    if store
        .put_blob_if_absent("b", b"one")
        .map_err(e("put_blob_if_absent"))?
        != b"one"
        || store
            .put_blob_if_absent("b", b"two")
            .map_err(e("put_blob_if_absent"))?
            != b"one"
        || store.blob("b").map_err(e("blob"))?.as_deref() != Some(&b"one"[..])
    {
        return Err("put_blob_if_absent does not keep the first blob".into());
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
    let before = map_state(store)?;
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
                        track: "",
                        expected_seq: None,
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
        if map_state(store)? != before {
            return Err(format!("{what} failed but changed the map"));
        }
    }
    Ok(())
}

/// Links naming [`NEW_NODE`] are stored with the new image's id, for `add_image` and for
/// `add_frame` with an image; a matched frame's link naming it is refused. Errors: a message.
pub fn new_node_names_the_new_image(store: &mut dyn MapStore) -> Result<(), String> {
    let e = ctx;
    let f = features(9, 21);
    store
        .add_images(&[image("a", &f), image("b", &f)])
        .map_err(e("add_images"))?;
    let template = edges_among(2, 9)[0].clone();
    let link = |a| EdgeRecord {
        a,
        b: NEW_NODE,
        ..template.clone()
    };
    let id = store
        .add_image(&image("c", &f), &[link(0), link(1)])
        .map_err(e("add_image with NEW_NODE"))?;
    let frame = |name| NewFrame {
        name,
        node: 0,
        camera: "equirect",
        width: 64,
        height: 32,
        features: None,
        parallax: &[],
        track: "",
        expected_seq: None,
    };
    let fid = store
        .add_frame(&frame("d"), Some(&image("d", &f)), &[link(2)])
        .map_err(e("add_frame with NEW_NODE"))?;
    if (id, fid) != (2, 3) {
        return Err(format!("new ids {:?}, expected (2, 3)", (id, fid)));
    }
    let want: Vec<(NodeId, NodeId)> = vec![(0, 2), (1, 2), (2, 3)];
    let got: Vec<(NodeId, NodeId)> = store
        .edges()
        .map_err(e("edges"))?
        .iter()
        .map(|x| (x.a, x.b))
        .collect();
    if got != want {
        return Err(format!(
            "NEW_NODE links stored as {got:?}, expected {want:?}"
        ));
    }
    if store.add_frame(&frame("g"), None, &[link(1)]).is_ok() {
        return Err("a matched frame's link to NEW_NODE was accepted".into());
    }
    Ok(())
}

/// Where a store keeps its map, for the properties that need more than one handle on it: several
/// writers, readers during writes, a writer killed in another process, damage behind the store's
/// back. A file for SQLite, a database (and map name) on a server for a server store.
///
/// The suite makes a site with [`new_site`](StoreSite::new_site) (a fresh, unused location) and
/// re-creates it in a child process from [`location`](StoreSite::location) with
/// [`at`](StoreSite::at).
pub trait StoreSite: Sync + Sized {
    /// Whether the backend can run here: `Err(why)` for a server store on a machine without the
    /// server (the suite's tests then print `why` and pass without testing: install the server
    /// to run them). Default: always.
    fn available() -> Result<(), String> {
        Ok(())
    }
    /// A fresh location nobody uses (the suite calls `create` on it next).
    fn new_site() -> topomap_traits::Result<Self>;
    /// The site at `location` (as [`location`](StoreSite::location) printed it).
    fn at(location: &str) -> topomap_traits::Result<Self>;
    /// The location as text (a path, a URL).
    fn location(&self) -> String;
    /// Creates the empty map and returns its first writer.
    fn create(&self) -> topomap_traits::Result<Box<dyn MapStore>>;
    /// Another writer on the map, one that may write beside others (every call its own
    /// transaction, ids allocated by the store).
    fn open_shared(&self) -> topomap_traits::Result<Box<dyn MapStore>>;
    /// A reader of the map.
    fn open_reader(&self) -> topomap_traits::Result<Box<dyn MapStore>>;
    /// A reader of the map as one snapshot (its reads see the map as it was when it was opened).
    fn open_snapshot(&self) -> topomap_traits::Result<Box<dyn MapStore>>;
    /// Damages the stored features of image `id` behind the store's back (one byte changed).
    fn damage_features(&self, id: NodeId) -> topomap_traits::Result<()>;
    /// Marks the map as written by a newer schema than this build knows.
    fn make_newer(&self) -> topomap_traits::Result<()>;
    /// Replaces the map by data of another application at the same location (for a file: a
    /// database that is not a map).
    fn make_foreign(&self) -> topomap_traits::Result<()>;
    /// Removes the map and whatever the site made (best effort).
    fn remove(&self);
}

/// The features writer `w` stores as its `i`-th image.
fn writer_features(w: usize, i: usize) -> FeatureSet<Sift> {
    features(5 + (w * 7 + i) % 11, (w as u64) << 32 | i as u64)
}

/// The link writer `w` stores from its image `i − 1` (id `prev`) to its image `i` (id `b`).
fn writer_link(w: usize, i: usize, prev: NodeId, b: NodeId) -> EdgeRecord {
    EdgeRecord {
        a: prev,
        b,
        similarity: (w * 1000 + i) as f64 / 8.0,
        tentative: i as u32,
        inliers: w as u32,
        outcome: Some(Outcome::Verified),
        pose: Some(pose((w * 1000 + i) as u64)),
        kind: EdgeKind::Pair,
    }
}

/// Checks a map written by writers `0..counts.len()`, each of which stored images `w{w}-{i}` for
/// `i < counts[w]` ([`write_images`]), each linked to its predecessor: every image present once
/// with its own features, every link joining the right images with the right record, nothing
/// else, ids dense. Errors: a message naming the first difference.
pub fn check_writers_map(store: &dyn MapStore, counts: &[usize]) -> Result<(), String> {
    let e = ctx;
    let images = store.images().map_err(e("images"))?;
    let total: usize = counts.iter().sum();
    if images.len() != total {
        return Err(format!("{} images stored, {total} written", images.len()));
    }
    let mut id_of = std::collections::HashMap::new();
    for (k, im) in images.iter().enumerate() {
        if im.id as usize != k {
            return Err(format!("ids are not dense: image {k} has id {}", im.id));
        }
        id_of.insert(im.name.clone(), im.id);
    }
    let mut want = Vec::new();
    for (w, &n) in counts.iter().enumerate() {
        for i in 0..n {
            let name = format!("w{w}-{i}");
            let Some(&id) = id_of.get(&name) else {
                return Err(format!("image {name} was written but is missing"));
            };
            let f = store.features(id).map_err(e("features"))?;
            let mine = writer_features(w, i);
            if f.keypoints() != mine.keypoints() || f.descriptors() != mine.descriptors() {
                return Err(format!(
                    "image {name} (id {id}) holds another image's features"
                ));
            }
            if i > 0 {
                let prev = id_of[&format!("w{w}-{}", i - 1)];
                want.push(writer_link(w, i, prev, id));
            }
        }
    }
    want.sort_by_key(|x| (x.a, x.b));
    let got = store.edges().map_err(e("edges"))?;
    if got != want {
        let wrong = got.iter().find(|x| !want.contains(x));
        return Err(format!(
            "{} edges stored, {} written; first wrong or missing: {wrong:?}",
            got.len(),
            want.len()
        ));
    }
    Ok(())
}

/// Stores writer `w`'s images `w{w}-{i}`, `i` in `from..to`, through `store`, each with its
/// features and a link to the previous one (`prev`: the id of image `from − 1`, if any) naming the
/// new image [`NEW_NODE`]; calls `each(i, id)` after each. Returns the ids. Errors: a message
/// naming the image.
pub fn write_images(
    store: &mut dyn MapStore,
    w: usize,
    from: usize,
    to: usize,
    mut prev: Option<NodeId>,
    mut each: impl FnMut(usize, NodeId),
) -> Result<Vec<NodeId>, String> {
    let mut ids = Vec::new();
    for i in from..to {
        let f = writer_features(w, i);
        let name = format!("w{w}-{i}");
        let links: Vec<EdgeRecord> = prev
            .map(|p| writer_link(w, i, p, NEW_NODE))
            .into_iter()
            .collect();
        let id = store
            .add_image(&image(&name, &f), &links)
            .map_err(|err| format!("writer {w}: add_image {name}: {err}"))?;
        ids.push(id);
        each(i, id);
        prev = Some(id);
    }
    Ok(ids)
}

/// Several writers at once: `writers` threads, each with its own shared writer, store `per`
/// images each with a link to its previous one. Nothing is lost, nothing misattributed (every
/// image has its own features, every link joins its writer's consecutive images), ids dense.
pub fn shared_writers_lose_nothing<S: StoreSite>(
    site: &S,
    writers: usize,
    per: usize,
) -> Result<(), String> {
    let e = ctx;
    drop(site.create().map_err(e("create"))?);
    let results: Vec<Result<Vec<NodeId>, String>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..writers)
            .map(|w| {
                scope.spawn(move || {
                    let mut store = site
                        .open_shared()
                        .map_err(|err| format!("writer {w}: open_shared: {err}"))?;
                    write_images(&mut *store, w, 0, per, None, |_, _| ())
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err("a writer thread panicked".into()))
            })
            .collect()
    });
    let mut all = Vec::new();
    for r in results {
        all.extend(r?);
    }
    all.sort_unstable();
    if all != (0..(writers * per) as NodeId).collect::<Vec<_>>() {
        return Err(format!("the writers were given ids {all:?}"));
    }
    let reader = site.open_reader().map_err(e("open_reader"))?;
    check_writers_map(&*reader, &vec![per; writers])
}

/// Readers during writes: while a writer stores `n` images (each with its link, one call each),
/// a reader reads again and again and never sees an edge to an image it cannot read, an image
/// without its features, or fewer images than before; at the end it sees the whole map.
pub fn readers_see_whole_writes<S: StoreSite>(site: &S, n: usize) -> Result<(), String> {
    let e = ctx;
    let mut writer = site.create().map_err(e("create"))?;
    let reader = site.open_reader().map_err(e("open_reader"))?;
    let done = std::sync::atomic::AtomicBool::new(false);
    let (wrote, read) = std::thread::scope(|scope| {
        let done = &done;
        let w = scope.spawn(move || {
            let r = write_images(&mut *writer, 0, 0, n, None, |_, _| ());
            done.store(true, std::sync::atomic::Ordering::SeqCst);
            r
        });
        let mut seen = 0usize;
        let mut reads = 0usize;
        let check = loop {
            let finished = done.load(std::sync::atomic::Ordering::SeqCst);
            // Edges first, then images: every edge read must name images that exist by then.
            let edges = match reader.edges() {
                Ok(x) => x,
                Err(err) => break Err(format!("read {reads}: edges: {err}")),
            };
            let count = match reader.image_count() {
                Ok(c) => c,
                Err(err) => break Err(format!("read {reads}: image_count: {err}")),
            };
            if count < seen {
                break Err(format!("read {reads}: {count} images after {seen}"));
            }
            seen = count;
            if let Some(x) = edges.iter().find(|x| x.b as usize >= count) {
                break Err(format!("read {reads}: edge {x:?} but {count} images"));
            }
            if count > 0
                && let Err(err) = reader.features(count as NodeId - 1)
            {
                break Err(format!("read {reads}: the newest image's features: {err}"));
            }
            reads += 1;
            if finished {
                break Ok(reads);
            }
        };
        let wrote = w
            .join()
            .unwrap_or_else(|_| Err("the writer thread panicked".into()));
        (wrote, check)
    });
    wrote?;
    let reads = read?;
    if reads < 2 {
        return Err(format!("the reader read only {reads} times"));
    }
    check_writers_map(&*reader, &[n])
}

/// Snapshots stand still: a snapshot reader opened after `n` images reads exactly those images,
/// edges and features while a writer stores `n` more; a new reader sees them all. Errors: a
/// message.
pub fn snapshots_stand_still<S: StoreSite>(site: &S, n: usize) -> Result<(), String> {
    let e = ctx;
    let mut writer = site.create().map_err(e("create"))?;
    let ids = write_images(&mut *writer, 0, 0, n, None, |_, _| ())?;
    let snapshot = site.open_snapshot().map_err(e("open_snapshot"))?;
    let seen = |s: &dyn MapStore| -> Result<_, String> {
        Ok((
            s.image_count().map_err(e("image_count"))?,
            s.images().map_err(e("images"))?,
            s.edges().map_err(e("edges"))?,
        ))
    };
    let before = seen(&*snapshot)?;
    write_images(&mut *writer, 0, n, 2 * n, ids.last().copied(), |_, _| ())?;
    if seen(&*snapshot)? != before {
        return Err("a snapshot reader saw images stored after it was opened".into());
    }
    if before.0 != n {
        return Err(format!(
            "the snapshot holds {} images, expected {n}",
            before.0
        ));
    }
    if let Err(err) = snapshot.features(n as NodeId - 1) {
        return Err(format!(
            "the snapshot cannot read its own images' features: {err}"
        ));
    }
    if snapshot.features(n as NodeId).is_ok() {
        return Err("the snapshot reads the features of an image stored after it".into());
    }
    let fresh = site.open_reader().map_err(e("open_reader"))?;
    check_writers_map(&*fresh, &[2 * n])
}

/// Environment variable that turns the suite's helper test into a writer process (its value: the
/// site's location).
pub const CHILD_WRITER_ENV: &str = "TOPOMAP_STORE_SUITE_CHILD";

/// The writer process of [`killed_writer_loses_nothing`]: stores writer 0's images (each with its
/// link) into the map at `location`, printing `stored <i>` after each, until it is killed (or
/// 100 000 images). Errors: a message.
pub fn child_writer<S: StoreSite>(location: &str) -> Result<(), String> {
    use std::io::Write;
    let site = S::at(location).map_err(ctx("site"))?;
    let mut store = site.open_shared().map_err(ctx("open_shared"))?;
    let mut out = std::io::stdout();
    write_images(&mut *store, 0, 0, 100_000, None, |i, _| {
        let _ = writeln!(out, "stored {i}");
        let _ = out.flush();
    })
    .map(|_| ())
}

/// A writer killed mid-write (SIGKILL, another process: the test binary itself, running the
/// helper test `test` with [`CHILD_WRITER_ENV`] set) after it reported `after` images: the map
/// holds every image it reported (and those it stored before the kill arrived), each whole
/// (features, link), and a new writer goes
/// on from there. Errors: a message.
pub fn killed_writer_loses_nothing<S: StoreSite>(
    site: &S,
    test: &str,
    after: usize,
) -> Result<(), String> {
    use std::io::BufRead;
    let e = ctx;
    drop(site.create().map_err(e("create"))?);
    let exe = std::env::current_exe().map_err(|err| format!("current_exe: {err}"))?;
    let mut child = std::process::Command::new(exe)
        .args([
            test,
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_WRITER_ENV, site.location())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .map_err(|err| format!("cannot start the writer process: {err}"))?;
    let stdout = child.stdout.take().ok_or("no stdout of the writer")?;
    let mut reported = 0usize;
    for line in std::io::BufReader::new(stdout).lines() {
        let Ok(line) = line else { break };
        if line.starts_with("stored ") {
            reported += 1;
            if reported == after {
                break;
            }
        }
    }
    let _ = child.kill(); // SIGKILL on Unix
    let _ = child.wait();
    if reported < after {
        return Err(format!(
            "the writer process reported {reported} images before it ended, expected {after}"
        ));
    }
    let reader = site
        .open_reader()
        .map_err(e("open_reader after the kill"))?;
    let n = reader.image_count().map_err(e("image_count"))?;
    // The writer goes on between its report and the kill: it may have stored more, never less.
    if n < reported {
        return Err(format!("{n} images after the kill, {reported} reported"));
    }
    check_writers_map(&*reader, &[n])?;
    drop(reader);
    let mut store = site
        .open_shared()
        .map_err(e("open_shared after the kill"))?;
    let prev = Some(n as NodeId - 1);
    write_images(&mut *store, 0, n, n + 3, prev, |_, _| ())?;
    drop(store);
    let reader = site.open_reader().map_err(e("open_reader"))?;
    check_writers_map(&*reader, &[n + 3])
}

/// Damage is detected: features changed behind the store's back read as `CorruptData` (never as
/// other features); a map marked with a newer schema is refused with `Unsupported` by readers and
/// writers; another application's data at the location is refused with `CorruptData`. Errors: a
/// message.
pub fn damage_is_detected<S: StoreSite>(site: &S) -> Result<(), String> {
    use topomap_traits::{ErrorKind, HasErrorKind};
    let e = ctx;
    let mut store = site.create().map_err(e("create"))?;
    write_images(&mut *store, 0, 0, 3, None, |_, _| ())?;
    drop(store);
    site.damage_features(1).map_err(e("damage_features"))?;
    let reader = site.open_reader().map_err(e("open_reader"))?;
    match reader.features(1) {
        Ok(f)
            if f.descriptors() == writer_features(0, 1).descriptors()
                && f.keypoints() == writer_features(0, 1).keypoints() =>
        {
            return Err("damage_features left the features as they were".into());
        }
        Ok(_) => return Err("damaged features read back without an error".into()),
        Err(err) if err.kind() != ErrorKind::CorruptData => {
            return Err(format!(
                "damaged features: {err} (kind {:?}, expected CorruptData)",
                err.kind()
            ));
        }
        Err(_) => {}
    }
    if reader.features(0).is_err() || reader.features(2).is_err() {
        return Err("the undamaged images cannot be read".into());
    }
    drop(reader);
    site.make_newer().map_err(e("make_newer"))?;
    for (what, r) in [
        ("a reader", site.open_reader().map(|_| ())),
        ("a writer", site.open_shared().map(|_| ())),
    ] {
        match r {
            Ok(()) => return Err(format!("{what} opened a map of a newer schema")),
            Err(err) if err.kind() != ErrorKind::Unsupported => {
                return Err(format!(
                    "{what} of a newer schema: {err} (expected Unsupported)"
                ));
            }
            Err(_) => {}
        }
    }
    site.make_foreign().map_err(e("make_foreign"))?;
    for (what, r) in [
        ("a reader", site.open_reader().map(|_| ())),
        ("a writer", site.open_shared().map(|_| ())),
    ] {
        match r {
            Ok(()) => return Err(format!("{what} opened another application's data")),
            Err(err) if err.kind() != ErrorKind::CorruptData => {
                return Err(format!(
                    "{what} of foreign data: {err} (expected CorruptData)"
                ));
            }
            Err(_) => {}
        }
    }
    Ok(())
}

/// Turns the properties into tests for a store; `$make` is an expression giving a new, empty
/// store (anything that is a `MapStore`, or a `Box<dyn MapStore>`).
///
/// With `site = SiteType` (a [`StoreSite`]), also: three shared writers at once
/// ([`shared_writers_lose_nothing`]), a reader during writes ([`readers_see_whole_writes`]), a
/// writer process killed with SIGKILL ([`killed_writer_loses_nothing`]; the helper test
/// `child_writer_process` is `#[ignore]`d and runs only as that process), and damage detection
/// ([`damage_is_detected`]).
#[macro_export]
macro_rules! map_store_conformance {
    (@tests $make:expr, [$($site:ty)?]) => {
        fn check(r: ::core::result::Result<(), ::std::string::String>) {
            if let ::core::result::Result::Err(e) = r {
                ::core::panic!("{}", e);
            }
        }

        /// Whether the backend runs here (always, without a site); prints why not.
        fn available() -> bool {
            $(
                if let ::core::result::Result::Err(why) =
                    <$site as $crate::map_store::StoreSite>::available()
                {
                    ::std::eprintln!("skipped: {}", why);
                    return false;
                }
            )?
            true
        }

        #[test]
        fn round_trip() {
            if !available() {
                return;
            }
            let mut store = $make;
            check($crate::map_store::round_trip(&mut store));
        }

        #[test]
        fn frames_keep_their_decisions() {
            if !available() {
                return;
            }
            let mut store = $make;
            check($crate::map_store::frames_keep_their_decisions(&mut store));
        }

        #[test]
        fn frames_of_many_writers() {
            if !available() {
                return;
            }
            let mut store = $make;
            check($crate::map_store::frames_of_many_writers(&mut store));
        }

        #[test]
        fn failed_calls_change_nothing() {
            if !available() {
                return;
            }
            let mut store = $make;
            check($crate::map_store::failed_calls_change_nothing(&mut store));
        }

        #[test]
        fn new_node_names_the_new_image() {
            if !available() {
                return;
            }
            let mut store = $make;
            check($crate::map_store::new_node_names_the_new_image(&mut store));
        }
    };
    (@site $site:ty) => {
        /// Runs a property on a fresh site and removes it afterwards.
        fn on_site(
            property: impl FnOnce(&$site) -> ::core::result::Result<(), ::std::string::String>,
        ) {
            if !available() {
                return;
            }
            let site = match <$site as $crate::map_store::StoreSite>::new_site() {
                ::core::result::Result::Ok(s) => s,
                ::core::result::Result::Err(e) => ::core::panic!("new_site: {}", e),
            };
            let r = property(&site);
            $crate::map_store::StoreSite::remove(&site);
            check(r);
        }

        #[test]
        fn shared_writers_lose_nothing() {
            on_site(|s| $crate::map_store::shared_writers_lose_nothing(s, 3, 25));
        }

        #[test]
        fn readers_see_whole_writes() {
            on_site(|s| $crate::map_store::readers_see_whole_writes(s, 60));
        }

        #[test]
        fn snapshots_stand_still() {
            on_site(|s| $crate::map_store::snapshots_stand_still(s, 12));
        }

        #[test]
        fn killed_writer_loses_nothing() {
            let path = ::core::module_path!();
            let test = ::std::format!(
                "{}::child_writer_process",
                path.split_once("::").map_or(path, |p| p.1)
            );
            on_site(|s| $crate::map_store::killed_writer_loses_nothing(s, &test, 40));
        }

        #[test]
        #[ignore = "the writer process of killed_writer_loses_nothing"]
        fn child_writer_process() {
            if let ::core::result::Result::Ok(location) =
                ::std::env::var($crate::map_store::CHILD_WRITER_ENV)
            {
                check($crate::map_store::child_writer::<$site>(&location));
            }
        }

        #[test]
        fn damage_is_detected() {
            on_site(|s| $crate::map_store::damage_is_detected(s));
        }
    };
    ($mod_name:ident, $make:expr $(,)?) => {
        #[allow(unused_imports, dead_code)]
        mod $mod_name {
            use super::*;
            $crate::map_store_conformance!(@tests $make, []);
        }
    };
    ($mod_name:ident, $make:expr, site = $site:ty $(,)?) => {
        #[allow(unused_imports, dead_code)]
        mod $mod_name {
            use super::*;
            $crate::map_store_conformance!(@tests $make, [$site]);
            $crate::map_store_conformance!(@site $site);
        }
    };
}
