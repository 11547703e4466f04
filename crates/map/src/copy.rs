//! Copying a whole map between stores (a file and a server, either way), record for record, and
//! comparing two maps.
//!
//! A batch map (no frames) is copied in one transaction ([`MapStore::add_map`]). An online map is
//! copied by replaying its frames in sequence order ([`MapStore::add_frame`], each frame with the
//! links it stored, named by its parallax list), so that the copy keeps every frame's decision and
//! a build resumed on the copy goes on exactly as on the original; edges no frame names are
//! written after the frames. Labelings, kept sets, blobs and meta values follow. The copy is then
//! compared with the original ([`compare`]).

use std::collections::HashMap;

use topomap_traits::{Error, ErrorKind, Result};

use crate::store::{EdgeRecord, MapStore, Named, NewFrame, NewImage, NodeId};

/// What a copy wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CopySummary {
    /// Images copied.
    pub images: usize,
    /// Edges copied.
    pub edges: usize,
    /// Online frames replayed.
    pub frames: usize,
    /// Labelings, kept sets, blobs and meta values copied.
    pub named: usize,
}

/// Copies every record of `from` into `to`, which must be empty, then checks that `to` equals
/// `from` ([`compare`]).
///
/// Errors: `InvalidParameter` if `to` holds images or meta values; `Unsupported` for an online map
/// whose images are not all frames in id order (a map recorded before frames were); those of the
/// stores; `CorruptData` if the copy differs (naming the first difference).
pub fn copy_map(from: &dyn MapStore, to: &mut dyn MapStore) -> Result<CopySummary> {
    let n_to = to.image_count()?;
    let meta_to = to.names(Named::Meta)?;
    if n_to > 0 || !meta_to.is_empty() {
        return Err(Error::invalid(format!(
            "the destination holds {n_to} images and {} meta values; a copy goes into a new map",
            meta_to.len()
        )));
    }
    let images = from.images()?;
    let edges = from.edges()?;
    let frames = from.frames()?;
    let meta: Vec<(String, String)> = from
        .names(Named::Meta)?
        .into_iter()
        .map(|k| {
            let v = from.meta(&k)?.unwrap_or_default();
            Ok((k, v))
        })
        .collect::<Result<_>>()?;
    let features = images
        .iter()
        .map(|im| from.features(im.id))
        .collect::<Result<Vec<_>>>()?;
    let new_images: Vec<NewImage<'_>> = images
        .iter()
        .zip(&features)
        .map(|(im, f)| NewImage {
            name: &im.name,
            camera: &im.camera,
            width: im.width,
            height: im.height,
            features: f,
        })
        .collect();
    if frames.is_empty() {
        let meta_refs: Vec<(&str, &str)> =
            meta.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
        to.add_map(&new_images, &edges, &meta_refs)?;
    } else {
        let added: Vec<NodeId> = frames.iter().filter(|f| f.added).map(|f| f.node).collect();
        if added != (0..images.len() as NodeId).collect::<Vec<_>>() {
            return Err(Error::new(
                ErrorKind::Unsupported,
                format!(
                    "the online map's {} images are not its {} added frames in id order (a map \
                     recorded before frames were): it cannot be replayed",
                    images.len(),
                    added.len()
                ),
            ));
        }
        for (k, v) in &meta {
            to.set_meta(k, v)?;
        }
        let by_pair: HashMap<(NodeId, NodeId), &EdgeRecord> =
            edges.iter().map(|e| ((e.a, e.b), e)).collect();
        for f in &frames {
            let links: Vec<EdgeRecord> = f
                .parallax
                .iter()
                .filter_map(|&(a, b, _)| by_pair.get(&(a.min(b), a.max(b))).map(|e| (*e).clone()))
                .collect();
            let kept = from.frame_features(f.seq)?;
            let frame = NewFrame {
                name: &f.name,
                node: f.node,
                camera: &f.camera,
                width: f.width,
                height: f.height,
                features: kept.as_ref(),
                parallax: &f.parallax,
                track: &f.track,
                // The copy follows the original frame by frame (another writer on the
                // destination is a conflict, not a reordering).
                expected_seq: Some(f.seq),
            };
            let image = f.added.then(|| new_images[f.node as usize]);
            let node = to.add_frame(&frame, image.as_ref(), &links)?;
            if node != f.node {
                return Err(Error::new(
                    ErrorKind::CorruptData,
                    format!(
                        "frame `{}` became node {node} in the copy, {} in the original (another \
                         writer on the destination?)",
                        f.name, f.node
                    ),
                ));
            }
        }
        // The edges no frame names, and (rewritten with the same values) those the frames did.
        to.put_edges(&edges)?;
    }
    let mut named = meta.len();
    for name in from.names(Named::Places)? {
        let labels = from.places(&name)?.unwrap_or_default();
        to.set_places(&name, &labels)?;
        named += 1;
    }
    for name in from.names(Named::Reductions)? {
        let kept = from.reduction(&name)?.unwrap_or_default();
        to.set_reduction(&name, &kept)?;
        named += 1;
    }
    for name in from.names(Named::Blobs)? {
        let bytes = from.blob(&name)?.unwrap_or_default();
        to.put_blob(&name, &bytes)?;
        named += 1;
    }
    compare(from, &*to)?;
    Ok(CopySummary {
        images: images.len(),
        edges: edges.len(),
        frames: frames.len(),
        named,
    })
}

/// Checks that two maps hold the same records: images (with their features), edges, frames (and
/// the kept features of the latest), labelings, kept sets, blobs and meta values.
///
/// Errors: `CorruptData` naming the first difference; those of the stores.
pub fn compare(a: &dyn MapStore, b: &dyn MapStore) -> Result<()> {
    let differ = |what: String| {
        Err(Error::new(
            ErrorKind::CorruptData,
            format!("the maps differ: {what}"),
        ))
    };
    let images = a.images()?;
    if images != b.images()? {
        return differ("images".into());
    }
    for im in &images {
        let (fa, fb) = (a.features(im.id)?, b.features(im.id)?);
        if fa.keypoints() != fb.keypoints() || fa.descriptors() != fb.descriptors() {
            return differ(format!("the features of image {} `{}`", im.id, im.name));
        }
    }
    if a.edges()? != b.edges()? {
        return differ("edges".into());
    }
    let frames = a.frames()?;
    if frames != b.frames()? {
        return differ("frames".into());
    }
    if let Some(last) = frames.last() {
        let (ka, kb) = (a.frame_features(last.seq)?, b.frame_features(last.seq)?);
        let same = match (&ka, &kb) {
            (None, None) => true,
            (Some(x), Some(y)) => {
                x.keypoints() == y.keypoints() && x.descriptors() == y.descriptors()
            }
            _ => false,
        };
        if !same {
            return differ("the latest frame's kept features".into());
        }
    }
    for kind in [Named::Places, Named::Reductions, Named::Blobs, Named::Meta] {
        let names = a.names(kind)?;
        if names != b.names(kind)? {
            return differ(format!("the names of the {kind:?}"));
        }
        for n in &names {
            let same = match kind {
                Named::Places => a.places(n)? == b.places(n)?,
                Named::Reductions => a.reduction(n)? == b.reduction(n)?,
                Named::Blobs => a.blob(n)? == b.blob(n)?,
                Named::Meta => a.meta(n)? == b.meta(n)?,
            };
            if !same {
                return differ(format!("{kind:?} `{n}`"));
            }
        }
    }
    Ok(())
}
