//! Every verifier on arbitrary correspondences (any floats, NaN and infinities included): must return
//! an error or a verification, never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nalgebra::{Point2, Vector3};
use topomap_traits::Correspondences;

fn floats(data: &[u8]) -> Vec<f64> {
    data.chunks_exact(8)
        .map(|c| {
            let mut b = [0u8; 8];
            b.copy_from_slice(c);
            f64::from_le_bytes(b)
        })
        .collect()
}

fuzz_target!(|data: &[u8]| {
    let Some((&selector, rest)) = data.split_first() else { return };
    let f = floats(rest);
    let seed = selector as u64;
    let name = topomap_robust::VERIFIER_NAMES[selector as usize % topomap_robust::VERIFIER_NAMES.len()];
    let Ok(verifier) = topomap_robust::verifier_by_name(name) else { return };
    // 10 floats per correspondence: pixel a (2), pixel b (2), bearing a (3), bearing b (3).
    let n = f.len() / 10;
    let (mut pa, mut pb, mut ba, mut bb) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for c in f.chunks_exact(10).take(n) {
        pa.push(Point2::new(c[0], c[1]));
        pb.push(Point2::new(c[2], c[3]));
        ba.push(Vector3::new(c[4], c[5], c[6]));
        bb.push(Vector3::new(c[7], c[8], c[9]));
    }
    if let Ok(c) = Correspondences::from_pixels(pa, pb) {
        let _ = verifier.verify(&c, seed);
    }
    if let Ok(c) = Correspondences::from_bearings(ba, bb, 1e-3) {
        let _ = verifier.verify(&c, seed);
    }
});
