//! Writes valid seed inputs for the loader targets into `corpus/<target>/` (a feature set and a
//! vocabulary-tree index), so that the fuzzer starts past the magic numbers and checksums.
//! `fuzz/run.sh` runs it before fuzzing.

use std::sync::Arc;

use topomap_features::serialize::encode;
use topomap_traits::{FeatureSet, Keypoint, Sift};
use topomap_vocabtree::{IndexParams, VocabParams, VocabTreeIndex, Vocabulary};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let keypoints: Vec<Keypoint> = (0..3)
        .map(|i| Keypoint {
            x: i as f32,
            y: 2.0 * i as f32,
            scale: 1.6,
            orientation: 0.5,
            response: 0.03,
            octave: -1,
        })
        .collect();
    let descriptors: Vec<Sift> = (0..3u8).map(|i| Sift([i * 40; 128])).collect();
    let set = FeatureSet::new(keypoints, descriptors)?;
    std::fs::create_dir_all("corpus/feature_set_decode")?;
    std::fs::write("corpus/feature_set_decode/seed", encode(&set))?;

    let params = VocabParams { branching: 4, depth: 2, ..VocabParams::default() };
    let vocab = Arc::new(Vocabulary::random(&params)?);
    let index = VocabTreeIndex::new(vocab.clone(), IndexParams::default());
    index.insert_words(1, &[0, 1, 2, 3, 3])?;
    index.insert_words(9, &[5, 6])?;
    std::fs::create_dir_all("corpus/vocabtree_load")?;
    std::fs::write("corpus/vocabtree_load/index", index.to_bytes()?)?;
    std::fs::write("corpus/vocabtree_load/vocabulary", vocab.to_bytes())?;

    // A small map: two images, one edge, an exhaustive-index config (no training blob needed).
    use topomap_map::{BuildConfig, EdgeKind, EdgeRecord, MapStore, NewImage, SqliteStore};
    std::fs::create_dir_all("corpus/map_open")?;
    let path = std::path::Path::new("corpus/map_open/seed");
    if !path.exists() {
        let mut store = SqliteStore::create(path)?;
        let image = |name| NewImage {
            name,
            camera: "cylindrical:f=163",
            width: 1024,
            height: 256,
            features: &set,
        };
        store.add_images(&[image("a.png"), image("b.png")])?;
        store.put_edges(&[EdgeRecord {
            a: 0,
            b: 1,
            similarity: 0.4,
            tentative: 3,
            inliers: 3,
            outcome: None,
            pose: None,
            kind: EdgeKind::Pair,
        }])?;
        let config = BuildConfig { index: "exhaustive".into(), ..BuildConfig::default() };
        store.set_meta(topomap_map::config::CONFIG_KEY, &config.to_json())?;
    }
    Ok(())
}
