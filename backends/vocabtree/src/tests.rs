//! Tests of the vocabulary and the index on synthetic data.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::{ErrorKind, FeatureSet, HasErrorKind, ImageIndex, Keypoint, Sift};

use crate::{IndexParams, VocabParams, VocabTreeIndex, Vocabulary, WordId};

fn kp() -> Keypoint {
    Keypoint {
        x: 0.0,
        y: 0.0,
        scale: 1.0,
        orientation: 0.0,
        response: 1.0,
        octave: 0,
    }
}

fn fs(d: Vec<Sift>) -> FeatureSet<Sift> {
    FeatureSet::new(vec![kp(); d.len()], d).unwrap()
}

/// Cluster centres; descriptors are centres plus small noise.
fn centres(n: usize, seed: u64) -> Vec<[u8; 128]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let mut c = [0u8; 128];
            for x in c.iter_mut() {
                *x = rng.random_range(20..236);
            }
            c
        })
        .collect()
}

fn noisy(c: &[u8; 128], rng: &mut ChaCha8Rng) -> Sift {
    let mut d = *c;
    for x in d.iter_mut() {
        *x = (*x as i32 + rng.random_range(-6..=6)).clamp(0, 255) as u8;
    }
    Sift(d)
}

/// `n` images of `f` features drawn from random clusters.
fn images(cs: &[[u8; 128]], n: usize, f: usize, seed: u64) -> Vec<Vec<Sift>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            (0..f)
                .map(|_| noisy(&cs[rng.random_range(0..cs.len())], &mut rng))
                .collect()
        })
        .collect()
}

fn small_params() -> VocabParams {
    VocabParams {
        branching: 4,
        depth: 3,
        iterations: 8,
        seed: 11,
        stop_fraction: 0.9,
    }
}

struct Fixture {
    voc: Arc<Vocabulary>,
    imgs: Vec<Vec<Sift>>,
}

fn fixture() -> Fixture {
    let cs = centres(64, 1);
    let train = images(&cs, 40, 40, 2);
    let refs: Vec<&[Sift]> = train.iter().map(|v| v.as_slice()).collect();
    let voc = Vocabulary::train(&refs, &small_params(), &mut |_| {}).unwrap();
    let imgs = images(&cs, 30, 25, 3);
    Fixture {
        voc: Arc::new(voc),
        imgs,
    }
}

fn build(fx: &Fixture, order: &[usize]) -> VocabTreeIndex {
    let index = VocabTreeIndex::new(fx.voc.clone(), IndexParams::default());
    for &i in order {
        index
            .insert(100 + i as u64, &fs(fx.imgs[i].clone()))
            .unwrap();
    }
    index
}

fn all_results(index: &VocabTreeIndex, fx: &Fixture) -> Vec<Vec<(u64, u32)>> {
    fx.imgs
        .iter()
        .map(|im| {
            index
                .query(&fs(im.clone()), 1000)
                .unwrap()
                .iter()
                .map(|c| (c.image, c.score.to_bits()))
                .collect()
        })
        .collect()
}

fn check_sorted(c: &[topomap_traits::Candidate]) {
    for w in c.windows(2) {
        assert!(
            w[0].score > w[1].score || (w[0].score == w[1].score && w[0].image < w[1].image),
            "not sorted: {:?} {:?}",
            (w[0].image, w[0].score),
            (w[1].image, w[1].score)
        );
    }
}

#[test]
fn stored_image_queried_with_own_features_ranks_first() {
    let fx = fixture();
    let order: Vec<usize> = (0..fx.imgs.len()).collect();
    let index = build(&fx, &order);
    assert_eq!(index.len(), fx.imgs.len());
    for (i, im) in fx.imgs.iter().enumerate() {
        let res = index.query(&fs(im.clone()), 5).unwrap();
        assert!(res.len() <= 5);
        check_sorted(&res);
        assert_eq!(res[0].image, 100 + i as u64, "image {i}");
        assert!(
            (res[0].score - 2.0).abs() < 1e-4,
            "self score {}",
            res[0].score
        );
        assert!(!res[0].correspondences.is_empty());
        for &(q, s) in &res[0].correspondences {
            assert!((q as usize) < im.len() && (s as usize) < im.len());
        }
    }
}

#[test]
fn score_is_two_minus_l1_distance_of_normalized_tfidf() {
    let fx = fixture();
    let order: Vec<usize> = (0..fx.imgs.len()).collect();
    let index = build(&fx, &order);
    let idf = fx.voc.idf();
    let vec_of = |im: &[Sift]| {
        let mut v = vec![0f64; fx.voc.n_words()];
        for d in im {
            v[fx.voc.quantize(d) as usize] += 1.0;
        }
        for (x, w) in v.iter_mut().zip(idf) {
            *x *= *w as f64;
        }
        let n: f64 = v.iter().sum();
        v.iter_mut().for_each(|x| *x /= n);
        v
    };
    let q = &fx.imgs[0];
    let qv = vec_of(q);
    let res = index.query(&fs(q.clone()), 1000).unwrap();
    let mut seen = 0;
    for (i, im) in fx.imgs.iter().enumerate() {
        let dv = vec_of(im);
        let l1: f64 = qv.iter().zip(&dv).map(|(a, b)| (a - b).abs()).sum();
        let want = 2.0 - l1;
        let got = res.iter().find(|c| c.image == 100 + i as u64);
        match got {
            Some(c) => {
                seen += 1;
                assert!(
                    (c.score as f64 - want).abs() < 1e-4,
                    "{} vs {want}",
                    c.score
                );
            }
            None => assert!(want < 1e-6, "image {i} missing with score {want}"),
        }
    }
    assert!(seen > 1);
}

#[test]
fn insertion_order_does_not_change_scores() {
    let fx = fixture();
    let fwd: Vec<usize> = (0..fx.imgs.len()).collect();
    let mut shuffled = fwd.clone();
    shuffled.reverse();
    shuffled.swap(3, 17);
    let a = build(&fx, &fwd);
    let b = build(&fx, &shuffled);
    assert_eq!(all_results(&a, &fx), all_results(&b, &fx));
    // Also bit-identical after compaction (base instead of delta).
    b.compact().unwrap();
    assert_eq!(all_results(&a, &fx), all_results(&b, &fx));
}

#[test]
fn ties_sorted_by_ascending_id_and_k_respected() {
    let voc = Arc::new(
        Vocabulary::random(&VocabParams {
            depth: 2,
            ..Default::default()
        })
        .unwrap(),
    );
    let index = VocabTreeIndex::new(voc, IndexParams::default());
    for id in [9u64, 3, 7, 5, 1] {
        index.insert_words(id, &[1, 2, 3]).unwrap();
    }
    index.insert_words(4, &[1, 2, 50]).unwrap();
    let r = index.query_words(&[1, 2, 3], 3).unwrap();
    assert_eq!(r.iter().map(|c| c.image).collect::<Vec<_>>(), vec![1, 3, 5]);
    let r = index.query_words(&[1, 2, 3], 10).unwrap();
    assert_eq!(
        r.iter().map(|c| c.image).collect::<Vec<_>>(),
        vec![1, 3, 5, 7, 9, 4]
    );
    assert!(index.query_words(&[1, 2, 3], 0).unwrap().is_empty());
    assert!(index.query_words(&[77], 10).unwrap().is_empty());
}

#[test]
fn inserting_existing_id_is_invalid_parameter() {
    let fx = fixture();
    let index = build(&fx, &[0, 1]);
    let e = index.insert(100, &fs(fx.imgs[2].clone())).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    let e = index.insert_words(5, &[u32::MAX]).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    // After compaction the id lives in the base: still rejected.
    index.compact().unwrap();
    assert!(index.insert(101, &fs(fx.imgs[2].clone())).is_err());
    // Removed ids can be reused.
    assert!(index.remove(101).unwrap());
    assert!(!index.remove(101).unwrap());
    index.insert(101, &fs(fx.imgs[2].clone())).unwrap();
    assert_eq!(index.len(), 2);
}

#[test]
fn removed_images_never_come_back() {
    let fx = fixture();
    let order: Vec<usize> = (0..fx.imgs.len()).collect();
    let index = build(&fx, &order);
    index.compact().unwrap();
    // Some removals in the base, then more insertions (delta) and removals there.
    let extra = images(&centres(64, 1), 5, 25, 99);
    for (j, im) in extra.iter().enumerate() {
        index.insert(500 + j as u64, &fs(im.clone())).unwrap();
    }
    let removed: Vec<u64> = vec![100, 105, 117, 129, 501, 504];
    for &id in &removed {
        assert!(index.remove(id).unwrap());
    }
    assert_eq!(index.len(), fx.imgs.len() + extra.len() - removed.len());
    let check = |ix: &VocabTreeIndex| {
        for im in fx.imgs.iter().chain(extra.iter()) {
            let r = ix.query(&fs(im.clone()), 1000).unwrap();
            check_sorted(&r);
            for c in &r {
                assert!(!removed.contains(&c.image), "removed {} returned", c.image);
            }
        }
    };
    check(&index);
    let before = all_results(&index, &fx);
    let bytes = index.to_bytes().unwrap();
    let loaded = VocabTreeIndex::from_bytes(&bytes, &fx.voc).unwrap();
    check(&loaded);
    assert_eq!(all_results(&loaded, &fx), before);
    let dir = std::env::temp_dir().join(format!("vocabtree-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("removed.idx");
    index.save(&path).unwrap();
    let mapped = VocabTreeIndex::open(&path, &fx.voc).unwrap();
    assert!(mapped.is_mapped());
    check(&mapped);
    assert_eq!(mapped.len(), index.len());
    index.compact().unwrap();
    check(&index);
    assert_eq!(all_results(&index, &fx), before);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn save_load_round_trip_gives_identical_results() {
    let fx = fixture();
    let order: Vec<usize> = (0..20).collect();
    let index = build(&fx, &order);
    index.compact().unwrap();
    for i in 20..fx.imgs.len() {
        index
            .insert(100 + i as u64, &fs(fx.imgs[i].clone()))
            .unwrap();
    }
    let full = |ix: &VocabTreeIndex| -> Vec<Vec<topomap_traits::Candidate>> {
        fx.imgs
            .iter()
            .map(|im| ix.query(&fs(im.clone()), 7).unwrap())
            .collect()
    };
    let want = full(&index);
    let dir = std::env::temp_dir().join(format!("vocabtree-rt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("rt.idx");
    index.save(&path).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), index.to_bytes().unwrap());
    let a = VocabTreeIndex::open(&path, &fx.voc).unwrap();
    let b = VocabTreeIndex::open_in_memory(&path, &fx.voc).unwrap();
    let c = VocabTreeIndex::from_bytes(&index.to_bytes().unwrap(), &fx.voc).unwrap();
    assert_eq!(full(&a), want);
    assert_eq!(full(&b), want);
    assert_eq!(full(&c), want);
    // Saving over a mapped file leaves the mapping valid (write + rename).
    index.insert(999, &fs(fx.imgs[0].clone())).unwrap();
    index.save(&path).unwrap();
    assert_eq!(full(&a), want);
    std::fs::remove_dir_all(&dir).ok();
}

fn small_index_bytes(fx: &Fixture) -> Vec<u8> {
    let index = build(fx, &[0, 1, 2, 3, 4]);
    index.remove(102).unwrap();
    index.to_bytes().unwrap()
}

#[test]
fn every_truncation_is_an_error() {
    let fx = fixture();
    let bytes = small_index_bytes(&fx);
    assert!(VocabTreeIndex::from_bytes(&bytes, &fx.voc).is_ok());
    for len in 0..bytes.len() {
        let e = VocabTreeIndex::from_bytes(&bytes[..len], &fx.voc)
            .err()
            .unwrap_or_else(|| panic!("truncation to {len} accepted"));
        assert_eq!(e.kind(), ErrorKind::CorruptData, "len {len}");
    }
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(VocabTreeIndex::from_bytes(&longer, &fx.voc).is_err());
}

#[test]
fn a_byte_flip_anywhere_is_an_error() {
    let fx = fixture();
    let bytes = small_index_bytes(&fx);
    // Every byte: header, every section and the padding between them.
    for i in 0..bytes.len() {
        for mask in [0x01u8, 0x80] {
            let mut b = bytes.clone();
            b[i] ^= mask;
            let r = VocabTreeIndex::from_bytes(&b, &fx.voc);
            assert!(r.is_err(), "flip of byte {i} (mask {mask:#x}) accepted");
        }
    }
}

#[test]
fn opening_with_another_vocabulary_is_an_error() {
    let fx = fixture();
    let bytes = small_index_bytes(&fx);
    let mut p = small_params();
    p.seed = 12;
    let cs = centres(64, 1);
    let train = images(&cs, 40, 40, 2);
    let refs: Vec<&[Sift]> = train.iter().map(|v| v.as_slice()).collect();
    let other = Arc::new(Vocabulary::train(&refs, &p, &mut |_| {}).unwrap());
    assert_ne!(other.hash(), fx.voc.hash());
    let e = VocabTreeIndex::from_bytes(&bytes, &other).err().unwrap();
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    // Same tree, different idf: also refused.
    let mut v2 = (*fx.voc).clone();
    let words: Vec<Vec<WordId>> = vec![vec![0, 1], vec![1, 2]];
    let wr: Vec<&[WordId]> = words.iter().map(|v| v.as_slice()).collect();
    v2.fit_idf(&wr, 1.0).unwrap();
    let e = VocabTreeIndex::from_bytes(&bytes, &Arc::new(v2))
        .err()
        .unwrap();
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
}

#[test]
fn training_is_deterministic_across_thread_counts() {
    let cs = centres(200, 5);
    let train = images(&cs, 30, 400, 6);
    let refs: Vec<&[Sift]> = train.iter().map(|v| v.as_slice()).collect();
    let params = VocabParams {
        branching: 6,
        depth: 4,
        iterations: 6,
        seed: 3,
        stop_fraction: 0.5,
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| Vocabulary::train(&refs, &params, &mut |_| {}).unwrap())
    };
    let a = run(1);
    let b = run(2);
    assert_eq!(a.to_bytes(), b.to_bytes());
    assert_eq!(a.hash(), b.hash());
    assert!(a.n_words() > 100);
    // A different seed gives a different tree.
    let c = Vocabulary::train(&refs, &VocabParams { seed: 4, ..params }, &mut |_| {}).unwrap();
    assert_ne!(a.hash(), c.hash());
}

#[test]
fn training_partition_matches_quantize_and_idf() {
    let cs = centres(64, 1);
    let train = images(&cs, 40, 40, 2);
    let refs: Vec<&[Sift]> = train.iter().map(|v| v.as_slice()).collect();
    let mut last = None;
    let voc = Vocabulary::train(&refs, &small_params(), &mut |p| last = Some(p)).unwrap();
    let p = last.unwrap();
    assert_eq!(p.done, p.total);
    assert_eq!(p.fraction(), 1.0);
    // idf recomputed from quantized training images equals the trained idf.
    let words: Vec<Vec<WordId>> = train.iter().map(|im| voc.quantize_all(im)).collect();
    let wr: Vec<&[WordId]> = words.iter().map(|v| v.as_slice()).collect();
    let mut v2 = voc.clone();
    v2.fit_idf(&wr, small_params().stop_fraction).unwrap();
    assert_eq!(v2.idf(), voc.idf());
    assert_eq!(v2.hash(), voc.hash());
    // Word centres quantize to their own word.
    for w in 0..voc.n_words() as u32 {
        assert_eq!(voc.quantize(&voc.word_centre(w).unwrap()), w);
    }
}

#[test]
fn vocabulary_round_trip_and_corruption() {
    let fx = fixture();
    let bytes = fx.voc.to_bytes();
    let back = Vocabulary::from_bytes(&bytes).unwrap();
    assert_eq!(&back, &*fx.voc);
    assert_eq!(back.hash(), fx.voc.hash());
    for len in (0..bytes.len()).step_by(7) {
        assert_eq!(
            Vocabulary::from_bytes(&bytes[..len]).unwrap_err().kind(),
            ErrorKind::CorruptData
        );
    }
    for i in (0..bytes.len()).step_by(3) {
        let mut b = bytes.clone();
        b[i] ^= 0x10;
        assert!(Vocabulary::from_bytes(&b).is_err(), "flip at {i}");
    }
    let dir = std::env::temp_dir().join(format!("vocabtree-voc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("v.voc");
    fx.voc.save(&path).unwrap();
    assert_eq!(Vocabulary::load(&path).unwrap().hash(), fx.voc.hash());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_training_input_is_an_error() {
    let one = vec![Sift([1; 128]); 20];
    let e = Vocabulary::train(&[one.as_slice()], &small_params(), &mut |_| {}).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::TooFewSamples);
    let e = Vocabulary::train(
        &[one.as_slice(), one.as_slice()],
        &VocabParams {
            branching: 1,
            ..small_params()
        },
        &mut |_| {},
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidParameter);
    // Identical descriptors: the root stays a leaf, one word with idf 0 (present in every image).
    let v = Vocabulary::train(
        &[one.as_slice(), one.as_slice()],
        &small_params(),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(v.n_words(), 1);
    assert_eq!(v.idf(), &[0.0]);
}

#[test]
fn concurrent_queries_during_inserts() {
    let fx = fixture();
    let index = build(&fx, &[0, 1, 2, 3, 4]);
    let more = images(&centres(64, 1), 200, 25, 42);
    std::thread::scope(|s| {
        s.spawn(|| {
            for (j, im) in more.iter().enumerate() {
                index.insert(1000 + j as u64, &fs(im.clone())).unwrap();
                if j % 50 == 49 {
                    index.remove(1000 + j as u64 - 10).unwrap();
                }
            }
        });
        for t in 0..2 {
            let index = &index;
            let fx = &fx;
            s.spawn(move || {
                for r in 0..100 {
                    let q = &fx.imgs[(r + t) % 5];
                    let res = index.query(&fs(q.clone()), 10).unwrap();
                    check_sorted(&res);
                    assert_eq!(res[0].image, 100 + ((r + t) % 5) as u64);
                }
            });
        }
    });
    assert_eq!(index.len(), 5 + 200 - 4);
}

#[test]
fn correspondences_are_capped_per_word() {
    let voc = Arc::new(
        Vocabulary::random(&VocabParams {
            depth: 2,
            ..Default::default()
        })
        .unwrap(),
    );
    let mut index = VocabTreeIndex::new(
        voc,
        IndexParams {
            max_pairs_per_word: 3,
        },
    );
    index.insert_words(1, &[5, 5, 5, 6]).unwrap();
    let r = index.query_words(&[6, 5, 5], 1).unwrap();
    // word 5: query features 1, 2 × stored 0, 1, 2 → first 3 pairs; word 6: (0, 3).
    assert_eq!(r[0].correspondences, vec![(1, 0), (1, 1), (1, 2), (0, 3)]);
    index.set_params(IndexParams {
        max_pairs_per_word: 0,
    });
    assert!(
        index.query_words(&[6], 1).unwrap()[0]
            .correspondences
            .is_empty()
    );
}

#[test]
fn opening_truncated_or_empty_files_is_an_error() {
    let fx = fixture();
    let bytes = small_index_bytes(&fx);
    let dir = std::env::temp_dir().join(format!("vocabtree-open-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("t.idx");
    for len in [0, 1, 255, 256, bytes.len() / 2, bytes.len() - 1] {
        std::fs::write(&path, &bytes[..len]).unwrap();
        assert!(VocabTreeIndex::open(&path, &fx.voc).is_err(), "len {len}");
        assert!(
            VocabTreeIndex::open_in_memory(&path, &fx.voc).is_err(),
            "len {len}"
        );
    }
    let e = VocabTreeIndex::open(dir.join("missing.idx"), &fx.voc)
        .err()
        .unwrap();
    assert_eq!(e.kind(), ErrorKind::Io);
    std::fs::remove_dir_all(&dir).ok();
}
