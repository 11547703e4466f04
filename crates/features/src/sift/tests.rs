use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data");

/// A smooth random texture: a sum of Gaussian blobs of several sizes, periodic in x with period `w`
/// when `periodic`.
fn texture(w: usize, h: usize, seed: u64, periodic: bool) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut px = vec![0.3f32; w * h];
    let n = (w * h) / 90;
    for _ in 0..n {
        let cx = rng.random::<f32>() * w as f32;
        let cy = rng.random::<f32>() * h as f32;
        let s = 1.5 + rng.random::<f32>().powi(2) * 8.0;
        let a = (rng.random::<f32>() - 0.5) * 0.5;
        let rad = (3.0 * s) as isize + 1;
        for dy in -rad..=rad {
            let y = cy as isize + dy;
            if y < 0 || y >= h as isize {
                continue;
            }
            for dx in -rad..=rad {
                let mut x = cx as isize + dx;
                if periodic {
                    x = x.rem_euclid(w as isize);
                } else if x < 0 || x >= w as isize {
                    continue;
                }
                let fx = cx.floor() + dx as f32 - cx;
                let fy = cy.floor() + dy as f32 - cy;
                px[y as usize * w + x as usize] += a * (-(fx * fx + fy * fy) / (2.0 * s * s)).exp();
            }
        }
    }
    for v in px.iter_mut() {
        *v = v.clamp(0.0, 1.0);
    }
    px
}

fn gray(w: usize, h: usize, px: Vec<f32>) -> GrayImage {
    GrayImage::new(w as u32, h as u32, px).unwrap()
}

fn sift() -> SiftExtractor {
    SiftExtractor::new(SiftParams::default()).unwrap()
}

/// Loads an image with the `image` crate, Rec.601 luma like OpenCV, rounded to 8 bits.
fn load(path: &str) -> Option<GrayImage> {
    let img = image::open(path).ok()?.to_rgb8();
    let (w, h) = img.dimensions();
    let px = img
        .pixels()
        .map(|p| (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32).round() / 255.0)
        .collect();
    GrayImage::new(w, h, px).ok()
}

/// Ratio-test (0.8) matches query → train by brute force: `(query, train)`.
fn ratio_matches(q: &FeatureSet<Sift>, t: &FeatureSet<Sift>) -> Vec<(usize, usize)> {
    let td = t.descriptors();
    q.descriptors()
        .par_iter()
        .enumerate()
        .filter_map(|(i, a)| {
            let (mut b1, mut b2, mut bi) = (u32::MAX, u32::MAX, 0);
            for (j, b) in td.iter().enumerate() {
                let d: u32 =
                    a.0.iter()
                        .zip(b.0.iter())
                        .map(|(&x, &y)| {
                            let e = x as i32 - y as i32;
                            (e * e) as u32
                        })
                        .sum();
                if d < b1 {
                    b2 = b1;
                    b1 = d;
                    bi = j;
                } else if d < b2 {
                    b2 = d;
                }
            }
            ((b1 as f64) < 0.64 * b2 as f64).then_some((i, bi))
        })
        .collect()
}

fn project(h: &[f64; 9], x: f32, y: f32) -> (f64, f64) {
    let (x, y) = (x as f64, y as f64);
    let w = h[6] * x + h[7] * y + h[8];
    (
        (h[0] * x + h[1] * y + h[2]) / w,
        (h[3] * x + h[4] * y + h[5]) / w,
    )
}

/// Number of ratio-test matches within 3 px of the homography projection.
fn correct_matches(a: &FeatureSet<Sift>, b: &FeatureSet<Sift>, h: &[f64; 9]) -> usize {
    ratio_matches(a, b)
        .into_iter()
        .filter(|&(i, j)| {
            let ka = a.keypoints()[i];
            let kb = b.keypoints()[j];
            let (px, py) = project(h, ka.x, ka.y);
            ((px - kb.x as f64).powi(2) + (py - kb.y as f64).powi(2)).sqrt() < 3.0
        })
        .count()
}

fn parse_numbers(s: &str) -> Vec<f64> {
    s.split(|c: char| c.is_whitespace() || c == ',')
        .filter_map(|t| t.parse::<f64>().ok())
        .collect()
}

fn read_h_txt(path: &str) -> Option<[f64; 9]> {
    let v = parse_numbers(&std::fs::read_to_string(path).ok()?);
    v.get(..9)?.try_into().ok()
}

fn read_h_opencv_xml(path: &str) -> Option<[f64; 9]> {
    let s = std::fs::read_to_string(path).ok()?;
    let a = s.find("<data>")? + 6;
    let b = s[a..].find("</data>")? + a;
    let v = parse_numbers(&s[a..b]);
    v.get(..9)?.try_into().ok()
}

#[test]
fn constant_image_gives_no_features() {
    for wrap in [false, true] {
        let img = gray(200, 150, vec![0.42; 200 * 150]).with_horizontal_wrap(wrap);
        assert!(sift().extract(&img).unwrap().is_empty());
    }
}

#[test]
fn tiny_images_give_empty_sets_without_panicking() {
    for (w, h) in [
        (1, 1),
        (1, 300),
        (300, 2),
        (3, 3),
        (7, 7),
        (12, 9),
        (16, 16),
        (40, 5),
    ] {
        for wrap in [false, true] {
            for up in [false, true] {
                let s = SiftExtractor::new(SiftParams {
                    upsample: up,
                    ..SiftParams::default()
                })
                .unwrap();
                let img = gray(w, h, texture(w, h, 3, false)).with_horizontal_wrap(wrap);
                let f = s.extract(&img).unwrap();
                for k in f.keypoints() {
                    assert!(k.x >= 0.0 && k.x < w as f32 && k.y >= 0.0 && k.y < h as f32);
                }
            }
        }
    }
}

#[test]
fn keypoints_lie_inside_the_image() {
    let (w, h) = (160, 120);
    for wrap in [false, true] {
        let img = gray(w, h, texture(w, h, 7, wrap)).with_horizontal_wrap(wrap);
        let f = sift().extract(&img).unwrap();
        assert!(f.len() > 20, "only {} features", f.len());
        for k in f.keypoints() {
            assert!(k.x >= 0.0 && k.x < w as f32, "x = {}", k.x);
            if !wrap {
                assert!(k.x <= (w - 1) as f32);
            }
            assert!(k.y >= 0.0 && k.y <= (h - 1) as f32, "y = {}", k.y);
            assert!(k.scale > 0.0 && k.response > 0.0);
            assert!(k.orientation >= 0.0 && k.orientation < std::f32::consts::TAU);
            assert!(k.octave >= -1);
        }
        // sorted by response, descending
        assert!(
            f.keypoints()
                .windows(2)
                .all(|p| p[0].response >= p[1].response)
        );
    }
}

#[test]
fn output_is_identical_across_thread_counts() {
    let (w, h) = (240, 180);
    for wrap in [false, true] {
        let img = gray(w, h, texture(w, h, 11, wrap)).with_horizontal_wrap(wrap);
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| sift().extract(&img).unwrap())
        };
        let a = run(1);
        let b = run(2);
        let c = run(2);
        assert!(!a.is_empty());
        assert_eq!(a, b);
        assert_eq!(b, c);
    }
}

#[test]
fn avx2_and_portable_kernels_give_identical_features() {
    let (w, h) = (200, 150);
    for wrap in [false, true] {
        let img = gray(w, h, texture(w, h, 5, wrap)).with_horizontal_wrap(wrap);
        simd::set_force_portable(true);
        let a = sift().extract(&img).unwrap();
        simd::set_force_portable(false);
        let b = sift().extract(&img).unwrap();
        assert!(!a.is_empty());
        assert_eq!(a, b);
    }
}

/// (response, y, scale, orientation bits, octave, descriptor, x).
type ShiftKey = (u32, u32, u32, u32, i32, [u8; 128], f32);

/// Features keyed by everything that must be bit-identical under a circular shift.
fn shift_keys(f: &FeatureSet<Sift>) -> Vec<ShiftKey> {
    let mut v: Vec<_> = f
        .keypoints()
        .iter()
        .zip(f.descriptors())
        .map(|(k, d)| {
            (
                k.response.to_bits(),
                k.y.to_bits(),
                k.scale.to_bits(),
                k.orientation.to_bits(),
                k.octave,
                d.0,
                k.x,
            )
        })
        .collect();
    v.sort_by(|a, b| {
        (a.0, a.1, a.2, a.3, a.4, a.5)
            .cmp(&(b.0, b.1, b.2, b.3, b.4, b.5))
            .then(a.6.total_cmp(&b.6))
    });
    v
}

#[test]
fn circular_shift_of_a_panorama_shifts_the_keypoints() {
    let (w, h) = (512usize, 128usize);
    let px = texture(w, h, 21, true);
    let img = gray(w, h, px.clone()).with_horizontal_wrap(true);
    let base = sift().extract(&img).unwrap();
    assert!(base.len() > 100, "only {} features", base.len());
    // 6 octaves (one up-sampled) → shifts by multiples of 2^5 columns
    for shift in [32usize, 160, 480] {
        let mut sh = vec![0.0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                sh[y * w + (x + shift) % w] = px[y * w + x];
            }
        }
        let simg = gray(w, h, sh).with_horizontal_wrap(true);
        let moved = sift().extract(&simg).unwrap();
        let (ka, kb) = (shift_keys(&base), shift_keys(&moved));
        assert_eq!(ka.len(), kb.len(), "shift {shift}");
        for (a, b) in ka.iter().zip(&kb) {
            assert_eq!(
                (a.0, a.1, a.2, a.3, a.4),
                (b.0, b.1, b.2, b.3, b.4),
                "shift {shift}"
            );
            assert_eq!(a.5, b.5, "descriptor differs, shift {shift}");
            let want = ((a.6 as f64 + shift as f64).rem_euclid(w as f64)) as f32;
            assert_eq!(
                b.6.to_bits(),
                want.to_bits(),
                "x {} vs {want} (shift {shift})",
                b.6
            );
        }
    }
}

/// Bilinear warp of `src` by the inverse of the similarity `p' = s·R(θ)·(p − c) + c`.
fn warp_similarity(src: &[f32], w: usize, h: usize, s: f32, theta: f32) -> Vec<f32> {
    let (cx, cy) = (w as f32 / 2.0, h as f32 / 2.0);
    let (ct, st) = (theta.cos(), theta.sin());
    let mut out = vec![0.5f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = (x as f32 - cx, y as f32 - cy);
            let sx = (ct * dx + st * dy) / s + cx;
            let sy = (-st * dx + ct * dy) / s + cy;
            if sx < 0.0 || sy < 0.0 || sx >= (w - 1) as f32 || sy >= (h - 1) as f32 {
                continue;
            }
            let (x0, y0) = (sx as usize, sy as usize);
            let (fx, fy) = (sx - x0 as f32, sy - y0 as f32);
            let p = |xx: usize, yy: usize| src[yy * w + xx];
            out[y * w + x] = (1.0 - fy) * ((1.0 - fx) * p(x0, y0) + fx * p(x0 + 1, y0))
                + fy * ((1.0 - fx) * p(x0, y0 + 1) + fx * p(x0 + 1, y0 + 1));
        }
    }
    out
}

#[test]
fn rotated_and_scaled_image_matches_its_original() {
    let (w, h) = (320usize, 320usize);
    let px = texture(w, h, 33, false);
    let (s, theta) = (0.8f32, 0.5f32);
    let warped = warp_similarity(&px, w, h, s, theta);
    let a = sift().extract(&gray(w, h, px)).unwrap();
    let b = sift().extract(&gray(w, h, warped)).unwrap();
    let (cx, cy) = (w as f64 / 2.0, h as f64 / 2.0);
    let (c, sn, sc) = ((theta as f64).cos(), (theta as f64).sin(), s as f64);
    // p' = s·R·(p − c) + c as a homography
    let hm = [
        sc * c,
        -sc * sn,
        cx - sc * (c * cx - sn * cy),
        sc * sn,
        sc * c,
        cy - sc * (sn * cx + c * cy),
        0.0,
        0.0,
        1.0,
    ];
    let m = ratio_matches(&a, &b);
    let good = correct_matches(&a, &b, &hm);
    assert!(good >= 100, "{good} correct of {} matches", m.len());
    assert!(good * 2 >= m.len(), "{good} correct of {} matches", m.len());
}

/// Correct-match floors on real pairs (ratio 0.8, within 3 px of the GT homography): 90 % of the
/// counts measured on this implementation (graf1→3: 420, boat 1→2: 2516, 1→3: 1870, 1→4: 689;
/// OpenCV 5.0 `SIFT_create()` on the same images: 392, 2414, 1789, 659).
#[test]
fn real_pairs_have_many_correct_matches() {
    let graf = format!("{DATA}/opencv_samples_pairs");
    let boat = format!("{DATA}/oxford_affine_boat");
    if !std::path::Path::new(&graf).exists() || !std::path::Path::new(&boat).exists() {
        eprintln!("skipping: {DATA} not present");
        return;
    }
    let mut cases = vec![(
        format!("{graf}/graf1.png"),
        format!("{graf}/graf3.png"),
        read_h_opencv_xml(&format!("{graf}/H1to3p.xml")).unwrap(),
        420usize,
    )];
    for (k, n) in [(2, 2516usize), (3, 1870), (4, 689)] {
        cases.push((
            format!("{boat}/img1.pgm"),
            format!("{boat}/img{k}.pgm"),
            read_h_txt(&format!("{boat}/H1to{k}p")).unwrap(),
            n,
        ));
    }
    let s = sift();
    for (a, b, hm, measured) in cases {
        let fa = s.extract(&load(&a).unwrap()).unwrap();
        let fb = s.extract(&load(&b).unwrap()).unwrap();
        let good = correct_matches(&fa, &fb, &hm);
        let floor = measured * 9 / 10;
        assert!(good >= floor, "{a} → {b}: {good} correct < {floor}");
    }
}

#[test]
fn max_features_keeps_the_strongest() {
    let (w, h) = (200, 160);
    let img = gray(w, h, texture(w, h, 9, false));
    let all = sift().extract(&img).unwrap();
    let capped = SiftExtractor::new(SiftParams {
        max_features: Some(25),
        ..SiftParams::default()
    })
    .unwrap()
    .extract(&img)
    .unwrap();
    assert!(all.len() > 25);
    assert_eq!(capped.len(), 25);
    assert_eq!(capped.keypoints(), &all.keypoints()[..25]);
}

#[test]
fn root_sift_changes_descriptors_not_keypoints() {
    let (w, h) = (200, 160);
    let img = gray(w, h, texture(w, h, 9, false));
    let a = sift().extract(&img).unwrap();
    let b = SiftExtractor::new(SiftParams {
        root_sift: true,
        ..SiftParams::default()
    })
    .unwrap()
    .extract(&img)
    .unwrap();
    assert_eq!(a.keypoints(), b.keypoints());
    assert_ne!(a.descriptors(), b.descriptors());
    for d in b.descriptors() {
        let n: f32 = d.0.iter().map(|&v| (v as f32 / 512.0).powi(2)).sum();
        assert!((n - 1.0).abs() < 0.05, "{n}");
    }
}

#[test]
fn bad_parameters_are_rejected() {
    let bad = [
        SiftParams {
            octave_layers: 0,
            ..SiftParams::default()
        },
        SiftParams {
            sigma: 0.0,
            ..SiftParams::default()
        },
        SiftParams {
            sigma: f32::NAN,
            ..SiftParams::default()
        },
        SiftParams {
            contrast_threshold: -0.1,
            ..SiftParams::default()
        },
        SiftParams {
            edge_threshold: 0.0,
            ..SiftParams::default()
        },
        SiftParams {
            edge_threshold: f32::INFINITY,
            ..SiftParams::default()
        },
        SiftParams {
            assumed_blur: -1.0,
            ..SiftParams::default()
        },
        SiftParams {
            max_features: Some(0),
            ..SiftParams::default()
        },
    ];
    for p in bad {
        use topomap_traits::HasErrorKind;
        let e = SiftExtractor::new(p).unwrap_err();
        assert_eq!(
            e.kind(),
            topomap_traits::ErrorKind::InvalidParameter,
            "{p:?}"
        );
    }
    assert!(SiftParams::default().check().is_ok());
    assert_eq!(sift().name(), "sift");
    assert_eq!(sift().params(), &SiftParams::default());
}

#[test]
fn orientation_follows_the_image_rotation_sense() {
    // rotating the image clockwise as displayed by θ must decrease the (counter-clockwise)
    // orientation of corresponding keypoints by θ
    let (w, h) = (128usize, 128usize);
    let px = texture(w, h, 41, false);
    let theta = 0.3f32;
    // p' = R(θ)·p in y-down pixel coordinates turns the image clockwise as displayed
    let warped = warp_similarity(&px, w, h, 1.0, theta);
    let a = sift().extract(&gray(w, h, px)).unwrap();
    let b = sift().extract(&gray(w, h, warped)).unwrap();
    let (cx, cy) = (w as f32 / 2.0, h as f32 / 2.0);
    let (c, s) = (theta.cos(), theta.sin());
    let mut diffs = Vec::new();
    for ka in a.keypoints() {
        let (dx, dy) = (ka.x - cx, ka.y - cy);
        let (px, py) = (c * dx - s * dy + cx, s * dx + c * dy + cy);
        if let Some(kb) = b.keypoints().iter().find(|kb| {
            (kb.x - px).abs() < 0.5
                && (kb.y - py).abs() < 0.5
                && (kb.scale / ka.scale - 1.0).abs() < 0.1
        }) {
            let mut d = kb.orientation - ka.orientation;
            d = (d + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI;
            diffs.push(d);
        }
    }
    assert!(diffs.len() > 10, "{} pairs", diffs.len());
    diffs.sort_by(f32::total_cmp);
    let med = diffs[diffs.len() / 2];
    // clockwise as displayed by θ → counter-clockwise orientation decreases by θ
    assert!(
        (med + theta).abs() < 0.05,
        "median orientation change {med}"
    );
}
