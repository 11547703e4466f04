//! SIFT extraction speed on a 640×480 frame and a 1024×256 panorama-sized image, single-threaded
//! (a one-thread rayon pool) and with rayon's default thread count.
//!
//! Images: a TUM fr3 frame (640×480) and the Oxford boat img1 resized to 1024 wide and cropped to
//! 256 rows, from `../shared/data`; a procedural texture of the same size when absent. Compare with
//! OpenCV: `cv2.setNumThreads(1); cv2.SIFT_create().detectAndCompute(img, None)`.
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;
use topomap_features::image_io::load_gray;
use topomap_features::sift::{SiftExtractor, SiftParams};
use topomap_traits::{FeatureExtractor, GrayImage};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data");

/// A deterministic smooth texture (sum of sines with incommensurate frequencies and a hash noise).
fn procedural(w: u32, h: u32) -> GrayImage {
    let px = (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f32, (i / w) as f32);
            let n = ((i.wrapping_mul(2_654_435_761) >> 16) & 0xff) as f32 / 255.0;
            let v = 0.5
                + 0.2 * (x * 0.11 + (y * 0.05).sin() * 3.0).sin()
                + 0.15 * (y * 0.17 + (x * 0.031).cos() * 4.0).sin()
                + 0.1 * ((x * 0.37).sin() * (y * 0.29).cos())
                + 0.05 * (n - 0.5);
            v.clamp(0.0, 1.0)
        })
        .collect();
    GrayImage::new(w, h, px).unwrap_or_else(|_| unreachable!())
}

/// Bilinear resize of `img` to width `w2` (aspect kept), then the top `h2` rows.
fn resize_crop(img: &GrayImage, w2: u32, h2: u32) -> Option<GrayImage> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let s = w as f32 / w2 as f32;
    let full_h = ((h as f32 / s) as u32).max(h2);
    let src = img.pixels();
    let mut px = Vec::with_capacity((w2 * h2) as usize);
    for y in 0..h2.min(full_h) {
        let sy = ((y as f32 + 0.5) * s - 0.5).clamp(0.0, (h - 1) as f32);
        let (y0, fy) = (sy as usize, sy.fract());
        let y1 = (y0 + 1).min(h - 1);
        for x in 0..w2 {
            let sx = ((x as f32 + 0.5) * s - 0.5).clamp(0.0, (w - 1) as f32);
            let (x0, fx) = (sx as usize, sx.fract());
            let x1 = (x0 + 1).min(w - 1);
            let p = |yy: usize, xx: usize| src[yy * w + xx];
            px.push(
                (1.0 - fy) * ((1.0 - fx) * p(y0, x0) + fx * p(y0, x1))
                    + fy * ((1.0 - fx) * p(y1, x0) + fx * p(y1, x1)),
            );
        }
    }
    GrayImage::new(w2, h2, px).ok()
}

fn images() -> Vec<(&'static str, GrayImage)> {
    let tum =
        Path::new(DATA).join("tum_fr3_long_office_household_sparse/rgb/1341847980.722988.png");
    let boat = Path::new(DATA).join("oxford_affine_boat/img1.pgm");
    let i640 = load_gray(&tum)
        .ok()
        .filter(|i| i.width() == 640 && i.height() == 480);
    let pano = load_gray(&boat)
        .ok()
        .and_then(|i| resize_crop(&i, 1024, 256));
    if i640.is_none() || pano.is_none() {
        eprintln!("shared data absent: using procedural textures");
    }
    vec![
        ("640x480", i640.unwrap_or_else(|| procedural(640, 480))),
        ("1024x256", pano.unwrap_or_else(|| procedural(1024, 256))),
    ]
}

fn bench_sift(c: &mut Criterion) {
    let sift = SiftExtractor::new(SiftParams::default()).unwrap_or_else(|_| unreachable!());
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap_or_else(|_| unreachable!());
    let mut g = c.benchmark_group("sift");
    g.sample_size(20);
    for (name, img) in images() {
        g.bench_function(format!("{name}/1-thread"), |b| {
            b.iter(|| one.install(|| black_box(sift.extract(black_box(&img)))))
        });
        g.bench_function(format!("{name}/default-threads"), |b| {
            b.iter(|| black_box(sift.extract(black_box(&img))))
        });
    }
    g.finish();
}

criterion_group!(benches, bench_sift);
criterion_main!(benches);
