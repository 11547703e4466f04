//! The image index of a map, by registry name: training (vocabulary, PCA basis), filling, and
//! keeping it in the store.
//!
//! | name | index | training state (blob) |
//! |---|---|---|
//! | `vocabtree` | [`VocabTreeIndex`] (Nistér–Stewénius vocabulary tree, tf-idf; trained with `config.vocab_branching`, `config.vocab_depth`, `config.seed`, stop list of words in more than `max(¼, 4/n)` of the `n` training images) | the [`Vocabulary`] bytes ([`VOCABULARY_BLOB`]) |
//! | `kdtree` | [`KdTreeIndex`] (nearest-descriptor votes in a PCA space) | the PCA fitting sample ([`PCA_SAMPLE_BLOB`]) |
//! | `exhaustive` | [`ExhaustiveIndex`] (ratio-test match counts against every image) | none |
//!
//! Only the training state is stored: the postings are refilled from the stored features on every
//! open ([`load_index`]; a quantization per descriptor, far cheaper than the build), so the index
//! always matches the stored images.

use std::sync::Arc;

use topomap_brute::{BruteForce, ExhaustiveIndex};
use topomap_kdtree::{KdIndexParams, KdTreeIndex, Pca};
use topomap_traits::{Error, ErrorKind, FeatureSet, ImageIndex, Result, Sift};
use topomap_vocabtree::{IndexParams, VocabParams, VocabTreeIndex, Vocabulary};

use crate::config::{BuildConfig, INDEX_NAMES};
use crate::progress::Progress;
use crate::store::MapStore;

/// Blob name of the vocabulary tree's vocabulary ([`Vocabulary::to_bytes`]).
pub const VOCABULARY_BLOB: &str = "index/vocabulary";
/// Blob name of the kd-tree index's PCA sample (see [`PCA_SAMPLE_BLOB`]'s format in the module
/// source: magic `TMPCA1\0\0`, dims `u32` LE, count `u32` LE, then `count × 128` descriptor bytes).
pub const PCA_SAMPLE_BLOB: &str = "index/kdtree-pca-sample";
/// PCA dimensions of the kd-tree index.
pub const KD_PCA_DIMS: usize = 16;

const PCA_MAGIC: &[u8; 8] = b"TMPCA1\0\0";

/// An empty index of `config.index` trained on `training` (the vocabulary tree's vocabulary, the
/// kd-tree's PCA basis; the exhaustive index needs none), deterministic under `config.seed`.
/// The training state is stored in `store` as a blob so that later opens and online additions
/// reuse it; when `store` already holds one, it is used and `training` is ignored.
///
/// Errors: an unknown index name (`InvalidParameter`, listing [`INDEX_NAMES`]); training with fewer
/// than 2 images holding descriptors (`TooFewSamples`); invalid vocabulary parameters; a stored
/// state that does not decode (`CorruptData`); store errors.
///
/// Complexity: vocabulary training `O(descriptors · depth · branching · iterations · 128)`;
/// the PCA on at most [`Pca::MAX_SAMPLE`] descriptors.
pub fn prepare_index(
    config: &BuildConfig,
    training: &[&FeatureSet],
    store: &mut dyn MapStore,
) -> Result<Arc<dyn ImageIndex>> {
    prepare_index_with(config, training, store, &Progress::new(true))
}

/// [`prepare_index`] with a progress bar for the vocabulary training.
///
/// Errors: as [`prepare_index`].
pub fn prepare_index_with(
    config: &BuildConfig,
    training: &[&FeatureSet],
    store: &mut dyn MapStore,
    progress: &Progress,
) -> Result<Arc<dyn ImageIndex>> {
    match config.index.as_str() {
        "vocabtree" => {
            let vocab = match store.blob(VOCABULARY_BLOB)? {
                Some(bytes) => decode_vocabulary(&bytes)?,
                None => {
                    // Another builder starting the map at the same time may store its own
                    // first: then every builder uses that one.
                    let vocab = train_vocabulary(config, training, progress)?;
                    let ours = vocab.to_bytes();
                    let stored = store.put_blob_if_absent(VOCABULARY_BLOB, &ours)?;
                    if stored == ours {
                        vocab
                    } else {
                        decode_vocabulary(&stored)?
                    }
                }
            };
            Ok(vocab_index(vocab))
        }
        "kdtree" => {
            let (dims, sample) = match store.blob(PCA_SAMPLE_BLOB)? {
                Some(bytes) => decode_sample(&bytes)?,
                None => {
                    let sample = pca_sample(training)?;
                    let ours = encode_sample(KD_PCA_DIMS, &sample);
                    let stored = store.put_blob_if_absent(PCA_SAMPLE_BLOB, &ours)?;
                    if stored == ours {
                        (KD_PCA_DIMS, sample)
                    } else {
                        decode_sample(&stored)?
                    }
                }
            };
            kd_index(config, dims, &sample)
        }
        "exhaustive" => exhaustive_index(config),
        other => Err(unknown(other)),
    }
}

/// Whether `store` holds the training state `config`'s index needs (a vocabulary, a PCA sample;
/// the exhaustive index needs none), so that [`prepare_index`] trains on nothing.
///
/// Errors: an unknown index name (`InvalidParameter`); store errors.
pub fn has_training_state(config: &BuildConfig, store: &dyn MapStore) -> Result<bool> {
    match config.index.as_str() {
        "vocabtree" => Ok(store.blob(VOCABULARY_BLOB)?.is_some()),
        "kdtree" => Ok(store.blob(PCA_SAMPLE_BLOB)?.is_some()),
        "exhaustive" => Ok(true),
        other => Err(unknown(other)),
    }
}

/// The index of a stored map: its stored training state, filled with `features` (image `i` under
/// id `i`). Errors: `CorruptData` when the store lacks the training state its index needs or it
/// does not decode; an unknown index name (`InvalidParameter`); store errors.
///
/// Complexity: one insertion per image (quantization of its descriptors).
pub fn load_index(
    config: &BuildConfig,
    features: &[FeatureSet],
    store: &dyn MapStore,
) -> Result<Arc<dyn ImageIndex>> {
    let missing = |what: &str| {
        Error::new(
            ErrorKind::CorruptData,
            format!(
                "the map's {:?} index has no stored {what} (blob missing)",
                config.index
            ),
        )
    };
    let index = match config.index.as_str() {
        "vocabtree" => {
            let bytes = store
                .blob(VOCABULARY_BLOB)?
                .ok_or_else(|| missing("vocabulary"))?;
            vocab_index(decode_vocabulary(&bytes)?)
        }
        "kdtree" => {
            let bytes = store
                .blob(PCA_SAMPLE_BLOB)?
                .ok_or_else(|| missing("PCA sample"))?;
            let (dims, sample) = decode_sample(&bytes)?;
            kd_index(config, dims, &sample)?
        }
        "exhaustive" => exhaustive_index(config)?,
        other => return Err(unknown(other)),
    };
    fill(&*index, features)?;
    Ok(index)
}

/// Inserts `features[i]` under id `i`. Errors: those of [`ImageIndex::insert`].
pub fn fill(index: &dyn ImageIndex, features: &[FeatureSet]) -> Result<()> {
    for (i, f) in features.iter().enumerate() {
        index.insert(i as u64, f)?;
    }
    Ok(())
}

fn unknown(name: &str) -> Error {
    Error::invalid(format!("unknown index {name:?}; known: {INDEX_NAMES:?}"))
}

fn vocab_index(vocab: Vocabulary) -> Arc<dyn ImageIndex> {
    Arc::new(VocabTreeIndex::new(Arc::new(vocab), IndexParams::default()))
}

fn kd_index(config: &BuildConfig, dims: usize, sample: &[Sift]) -> Result<Arc<dyn ImageIndex>> {
    let basis = Pca::fit(sample, dims)?;
    let params = KdIndexParams {
        ratio: config.ratio,
        ..KdIndexParams::default()
    };
    Ok(Arc::new(KdTreeIndex::new(params, basis)?))
}

fn exhaustive_index(config: &BuildConfig) -> Result<Arc<dyn ImageIndex>> {
    Ok(Arc::new(ExhaustiveIndex::<Sift>::with_matcher(
        Box::new(BruteForce::default()),
        config.match_params(),
    )?))
}

fn decode_vocabulary(bytes: &[u8]) -> Result<Vocabulary> {
    Vocabulary::from_bytes(bytes).map_err(|e| {
        Error::new(
            ErrorKind::CorruptData,
            format!("stored vocabulary does not decode: {}", e.message()),
        )
    })
}

fn train_vocabulary(
    config: &BuildConfig,
    training: &[&FeatureSet],
    progress: &Progress,
) -> Result<Vocabulary> {
    let images: Vec<&[Sift]> = training
        .iter()
        .map(|f| f.descriptors())
        .filter(|d| !d.is_empty())
        .collect();
    if images.len() < 2 {
        return Err(Error::too_few(format!(
            "the vocabulary tree index needs training features of at least 2 images, got {}",
            images.len()
        )));
    }
    // The stop list drops words seen in more than a fraction of the training images; on a small
    // collection the default quarter would stop every word two images share, so the fraction
    // is at least 4 images' worth.
    let stop_fraction = (4.0 / images.len() as f32).clamp(0.25, 1.0);
    let params = VocabParams {
        branching: config.vocab_branching,
        depth: config.vocab_depth,
        seed: config.seed,
        stop_fraction,
        ..VocabParams::default()
    };
    let bar = progress.bar(1000, "vocabulary");
    let vocab = Vocabulary::train(&images, &params, &mut |p| {
        bar.set_position((p.fraction().clamp(0.0, 1.0) * 1000.0) as u64);
    });
    bar.finish_and_clear();
    vocab
}

/// An evenly strided sample of at most [`Pca::MAX_SAMPLE`] descriptors of `training`, in image
/// and feature order (deterministic, no RNG).
fn pca_sample(training: &[&FeatureSet]) -> Result<Vec<Sift>> {
    let total: usize = training.iter().map(|f| f.len()).sum();
    if total < 2 {
        return Err(Error::too_few(format!(
            "the kd-tree index needs at least 2 training descriptors, got {total}"
        )));
    }
    let m = total.min(Pca::MAX_SAMPLE);
    let all = training.iter().flat_map(|f| f.descriptors().iter());
    let mut out = Vec::with_capacity(m);
    let mut next = 0usize; // index into the sample whose source position we wait for
    for (i, d) in all.enumerate() {
        // Sample k takes the descriptor at position floor(k · total / m).
        while next < m && next * total / m == i {
            out.push(*d);
            next += 1;
        }
    }
    Ok(out)
}

fn encode_sample(dims: usize, sample: &[Sift]) -> Vec<u8> {
    let mut out = Vec::with_capacity(16 + 128 * sample.len());
    out.extend_from_slice(PCA_MAGIC);
    out.extend_from_slice(&(dims as u32).to_le_bytes());
    out.extend_from_slice(&(sample.len() as u32).to_le_bytes());
    for d in sample {
        out.extend_from_slice(&d.0);
    }
    out
}

fn decode_sample(bytes: &[u8]) -> Result<(usize, Vec<Sift>)> {
    let corrupt = |m: &str| {
        Error::new(
            ErrorKind::CorruptData,
            format!("stored PCA sample is corrupt: {m}"),
        )
    };
    let (Some(magic), Some(dims), Some(count)) =
        (bytes.get(..8), bytes.get(8..12), bytes.get(12..16))
    else {
        return Err(corrupt("too short"));
    };
    if magic != PCA_MAGIC {
        return Err(corrupt("bad magic"));
    }
    let word = |b: &[u8]| -> Result<usize> {
        let a: [u8; 4] = b.try_into().map_err(|_| corrupt("bad header"))?;
        Ok(u32::from_le_bytes(a) as usize)
    };
    let (dims, count) = (word(dims)?, word(count)?);
    let body = bytes.get(16..).unwrap_or_default();
    if body.len() != count.saturating_mul(128) {
        return Err(corrupt("length does not match the count"));
    }
    let sample = body
        .chunks_exact(128)
        .map(|c| {
            let mut d = [0u8; 128];
            d.copy_from_slice(c);
            Sift(d)
        })
        .collect();
    Ok((dims, sample))
}

#[cfg(test)]
mod tests {
    use super::*;
    use topomap_traits::HasErrorKind;

    #[test]
    fn pca_sample_round_trips_and_is_strided() {
        let kp = topomap_traits::Keypoint {
            x: 0.0,
            y: 0.0,
            scale: 1.0,
            orientation: 0.0,
            response: 1.0,
            octave: 0,
        };
        let descs: Vec<Sift> = (0..10u8).map(|i| Sift([i; 128])).collect();
        let f = FeatureSet::new(vec![kp; 10], descs).unwrap();
        let s = pca_sample(&[&f, &f]).unwrap();
        assert_eq!(s.len(), 20);
        assert_eq!(s[10], Sift([0; 128]));
        let (dims, back) = decode_sample(&encode_sample(16, &s)).unwrap();
        assert_eq!((dims, back), (16, s.clone()));
        let mut bad = encode_sample(16, &s);
        bad.pop();
        assert_eq!(
            decode_sample(&bad).unwrap_err().kind(),
            ErrorKind::CorruptData
        );
    }
}
