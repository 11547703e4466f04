//! Verifiers on real image data from `../shared/data` (next to the workspace root).
//!
//! Every test skips (prints a line and passes) when the data folder is absent, and must pass when it
//! is present. The data is read in place, never copied into the project. Loaders return
//! `Result<_, String>` with messages naming the file and line, so a bad file fails a test with a
//! readable message instead of a panic inside the parser.
//!
//! Facts about the data that the tests rely on (checked by the tests where possible):
//! - `magsac_homogr/X_model.txt` maps **B → A** (`p_A ∝ M p_B`), not A → B as the data README says:
//!   its inverse reproduces the GT correspondences `X_vpts.txt` to < 0.001 px, the matrix itself is
//!   off by 154–5450 px (0.9 px on `city`, whose motion is nearly the identity). The test asserts
//!   this direction. Likewise the non-zero `magsac_kusvod2_fundamental/X_model.txt` matrices
//!   satisfy `p_Aᵀ M p_B = 0`, i.e. they are Fᵀ (half of them are all zeros); the tests do not use
//!   them.
//! - The label column of `X_pts.txt` is not an inlier label: the rows labelled `1` are the GT
//!   correspondences of `X_vpts.txt` appended to the tentative matches (MAGSAC's `makeInput.m`);
//!   the tentative SIFT matches are the rows labelled `0`. The tests run the verifiers on the
//!   label-0 rows only, so the GT points stay held out; inlier labels for the tentative matches are
//!   derived from the GT homography instead.
//! - In `magsac_kusvod2_fundamental`, several pairs share one tentative-match file (an indexing slip
//!   of the export): Brussels = booksh, Dresden = box, Kyoto = temple2, Leuven1 = castle,
//!   Leuven2 = corr, dino1 = graff, dino2 = head, kampa = temple1. At most one pair of each group
//!   can own those matches; the other pair's tentative matches come from a different scene.
//!
//! Run with `cargo test --release -p topomap-robust --test real_data -- --nocapture` to see the
//! measured tables.

// A test reports failure by panicking.
#![allow(clippy::panic, clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Point2, Vector2, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_geometry::camera::{Pinhole, PinholeParams};
use topomap_geometry::residual::{apply_homography, sampson_pixel_sq, transfer_sq};
use topomap_traits::{Correspondences, Outcome, Verification, Verifier};

// ---------------------------------------------------------------------------------------------
// Locating the data
// ---------------------------------------------------------------------------------------------

/// `../shared/data` relative to the workspace root, or `None` (after printing a skip line).
fn data_dir(test: &str) -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("skipping {test}: ../shared/data not found");
        None
    }
}

/// The sub-folder `name` of the data, or `None` (after printing a skip line).
fn data_subdir(test: &str, name: &str) -> Option<PathBuf> {
    let dir = data_dir(test)?.join(name);
    if dir.is_dir() {
        Some(dir)
    } else {
        println!("skipping {test}: ../shared/data/{name} not found");
        None
    }
}

// ---------------------------------------------------------------------------------------------
// Loaders (never panic; errors name the file and line)
// ---------------------------------------------------------------------------------------------

/// One tentative match of a MAGSAC `X_pts.txt` file.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LabelledMatch {
    a: Point2<f64>,
    b: Point2<f64>,
    label: u8,
}

/// A GT correspondence (`X_vpts.txt`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct PointPair {
    a: Point2<f64>,
    b: Point2<f64>,
}

fn read_text(path: &Path) -> Result<String, String> {
    std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))
}

fn parse_f64(path: &Path, line: usize, token: &str) -> Result<f64, String> {
    let v: f64 = token
        .parse()
        .map_err(|e| format!("{}:{line}: bad number {token:?}: {e}", path.display()))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!(
            "{}:{line}: non-finite number {token:?}",
            path.display()
        ))
    }
}

/// Numeric rows of a whitespace-separated text file with exactly `columns` numbers per row;
/// blank lines and `#` comments are skipped. Returns `(line number, row)` pairs (1-based lines).
fn parse_rows(path: &Path, columns: usize) -> Result<Vec<(usize, Vec<f64>)>, String> {
    let text = read_text(path)?;
    let mut rows = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = raw.split('#').next().unwrap_or("").trim();
        if content.is_empty() {
            continue;
        }
        let row = content
            .split_whitespace()
            .map(|t| parse_f64(path, line, t))
            .collect::<Result<Vec<f64>, String>>()?;
        if row.len() != columns {
            return Err(format!(
                "{}:{line}: expected {columns} numbers, found {}",
                path.display(),
                row.len()
            ));
        }
        rows.push((line, row));
    }
    Ok(rows)
}

/// A homogeneous pixel `(x, y, w)` as a point; errors when `w` is zero.
fn dehomogenize(path: &Path, line: usize, x: f64, y: f64, w: f64) -> Result<Point2<f64>, String> {
    if w == 0.0 {
        return Err(format!(
            "{}:{line}: homogeneous weight is zero",
            path.display()
        ));
    }
    Ok(Point2::new(x / w, y / w))
}

/// Every whitespace-separated number of `text`, whose first line is line `first_line` of `path`
/// (for error messages).
fn numbers(path: &Path, text: &str, first_line: usize) -> Result<Vec<f64>, String> {
    let mut values = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        for token in raw.split_whitespace() {
            values.push(parse_f64(path, first_line + i, token)?);
        }
    }
    Ok(values)
}

/// A 3×3 matrix written as 9 whitespace-separated numbers (row-major, any line breaks).
fn load_matrix3(path: &Path) -> Result<Matrix3<f64>, String> {
    let text = read_text(path)?;
    let values = numbers(path, &text, 1)?;
    if values.len() != 9 {
        return Err(format!(
            "{}: expected 9 numbers (3×3 matrix), found {}",
            path.display(),
            values.len()
        ));
    }
    Ok(Matrix3::from_row_slice(&values))
}

/// A MAGSAC `X_pts.txt`: rows `xA yA wA xB yB wB label`.
fn load_labelled_matches(path: &Path) -> Result<Vec<LabelledMatch>, String> {
    parse_rows(path, 7)?
        .into_iter()
        .map(|(line, r)| {
            let label = match r[6] {
                0.0 => 0,
                1.0 => 1,
                l => {
                    return Err(format!(
                        "{}:{line}: label must be 0 or 1, found {l}",
                        path.display()
                    ));
                }
            };
            Ok(LabelledMatch {
                a: dehomogenize(path, line, r[0], r[1], r[2])?,
                b: dehomogenize(path, line, r[3], r[4], r[5])?,
                label,
            })
        })
        .collect()
}

/// A MAGSAC `X_vpts.txt`: rows `xA yA wA xB yB wB`.
fn load_point_pairs(path: &Path) -> Result<Vec<PointPair>, String> {
    parse_rows(path, 6)?
        .into_iter()
        .map(|(line, r)| {
            Ok(PointPair {
                a: dehomogenize(path, line, r[0], r[1], r[2])?,
                b: dehomogenize(path, line, r[3], r[4], r[5])?,
            })
        })
        .collect()
}

/// `fountain_pts.txt`: a first line with the count, then rows `xA yA xB yB`.
fn load_counted_pairs(path: &Path) -> Result<Vec<PointPair>, String> {
    let text = read_text(path)?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((i0, first)) = lines.next() else {
        return Err(format!("{}: empty file", path.display()));
    };
    let count: usize = first.trim().parse().map_err(|e| {
        format!(
            "{}:{}: bad count {:?}: {e}",
            path.display(),
            i0 + 1,
            first.trim()
        )
    })?;
    let mut pairs = Vec::with_capacity(count.min(1 << 20));
    for (i, raw) in lines {
        let line = i + 1;
        let row = raw
            .split_whitespace()
            .map(|t| parse_f64(path, line, t))
            .collect::<Result<Vec<f64>, String>>()?;
        let [xa, ya, xb, yb] = row[..] else {
            return Err(format!(
                "{}:{line}: expected 4 numbers, found {}",
                path.display(),
                row.len()
            ));
        };
        pairs.push(PointPair {
            a: Point2::new(xa, ya),
            b: Point2::new(xb, yb),
        });
    }
    if pairs.len() != count {
        return Err(format!(
            "{}: header says {count} matches, found {}",
            path.display(),
            pairs.len()
        ));
    }
    Ok(pairs)
}

/// The text between `<tag>` and `</tag>`, and the line where it starts.
fn xml_element<'t>(path: &Path, text: &'t str, tag: &str) -> Result<(&'t str, usize), String> {
    let open = format!("<{tag}>");
    let close = format!("</{tag}>");
    let start = text
        .find(&open)
        .ok_or_else(|| format!("{}: no <{tag}> element", path.display()))?
        + open.len();
    let len = text[start..]
        .find(&close)
        .ok_or_else(|| format!("{}: <{tag}> is not closed", path.display()))?;
    let line = text[..start].matches('\n').count() + 1;
    Ok((&text[start..start + len], line))
}

/// A 3×3 `opencv-matrix` from an OpenCV FileStorage XML file (the 9 numbers of `<data>`).
fn load_opencv_matrix3(path: &Path) -> Result<Matrix3<f64>, String> {
    let text = read_text(path)?;
    for (tag, want) in [("rows", "3"), ("cols", "3")] {
        let (v, line) = xml_element(path, &text, tag)?;
        if v.trim() != want {
            return Err(format!(
                "{}:{line}: <{tag}> is {:?}, expected {want}",
                path.display(),
                v.trim()
            ));
        }
    }
    let (data, first_line) = xml_element(path, &text, "data")?;
    let values = numbers(path, data, first_line)?;
    if values.len() != 9 {
        return Err(format!(
            "{}:{first_line}: <data> holds {} numbers, expected 9",
            path.display(),
            values.len()
        ));
    }
    Ok(Matrix3::from_row_slice(&values))
}

/// Width and height from a PNG header (signature, then the IHDR chunk: bytes 16..24 big-endian).
fn png_size(path: &Path) -> Result<(u32, u32), String> {
    use std::io::Read;
    let mut head = [0u8; 24];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .map_err(|e| {
            format!(
                "{}: cannot read the 24-byte PNG header: {e}",
                path.display()
            )
        })?;
    if head[..8] != [0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A] || &head[12..16] != b"IHDR" {
        return Err(format!(
            "{}: not a PNG file (bad signature or no IHDR)",
            path.display()
        ));
    }
    let w = u32::from_be_bytes([head[16], head[17], head[18], head[19]]);
    let h = u32::from_be_bytes([head[20], head[21], head[22], head[23]]);
    if w == 0 || h == 0 {
        return Err(format!("{}: PNG size {w}×{h}", path.display()));
    }
    Ok((w, h))
}

/// Width and height from a binary PGM (`P5`) header; `#` comments allowed.
fn pgm_size(path: &Path) -> Result<(u32, u32), String> {
    use std::io::Read;
    let mut head = Vec::with_capacity(512);
    std::fs::File::open(path)
        .and_then(|f| f.take(512).read_to_end(&mut head))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let text = String::from_utf8_lossy(&head);
    let mut tokens = text
        .lines()
        .map(|l| l.split('#').next().unwrap_or(""))
        .flat_map(str::split_whitespace);
    if tokens.next() != Some("P5") {
        return Err(format!(
            "{}: not a binary PGM (no P5 magic)",
            path.display()
        ));
    }
    let mut dim = || -> Result<u32, String> {
        let t = tokens
            .next()
            .ok_or_else(|| format!("{}: PGM header ends early", path.display()))?;
        t.parse::<u32>()
            .ok()
            .filter(|&v| v > 0)
            .ok_or_else(|| format!("{}: bad PGM dimension {t:?}", path.display()))
    };
    let w = dim()?;
    let h = dim()?;
    Ok((w, h))
}

/// Pair names `X` of a folder holding `X_pts.txt` files, sorted.
fn pair_names(dir: &Path) -> Result<Vec<String>, String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            e.file_name()
                .to_str()
                .and_then(|n| n.strip_suffix("_pts.txt"))
                .map(str::to_owned)
        })
        .collect();
    names.sort();
    Ok(names)
}

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

fn ok<T>(r: Result<T, String>) -> T {
    match r {
        Ok(v) => v,
        Err(e) => panic!("{e}"),
    }
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.iter().sum::<f64>() / v.len() as f64
}

fn median(v: &[f64]) -> f64 {
    let mut s: Vec<f64> = v.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

/// Symmetric transfer distance, pixels: `sqrt((d(b, Ha)² + d(a, H⁻¹b)²) / 2)`.
fn transfer(h: &Matrix3<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    transfer_sq(h, a, b).sqrt()
}

fn mean_transfer(h: &Matrix3<f64>, pairs: &[PointPair]) -> f64 {
    mean(
        &pairs
            .iter()
            .map(|p| transfer(h, &p.a, &p.b))
            .collect::<Vec<_>>(),
    )
}

fn shifted(pairs: &[PointPair], s: f64) -> Vec<PointPair> {
    let d = Vector2::new(s, s);
    pairs
        .iter()
        .map(|p| PointPair {
            a: p.a + d,
            b: p.b + d,
        })
        .collect()
}

fn model_matrix(v: &Verification, what: &str) -> Matrix3<f64> {
    match &v.model {
        Some(m) => m.matrix,
        None => panic!("{what}: no model (outcome {:?})", v.outcome),
    }
}

fn verify(verifier: &dyn Verifier, data: &Correspondences, seed: u64, what: &str) -> Verification {
    match verifier.verify(data, seed) {
        Ok(v) => v,
        Err(e) => panic!("{what}: verifier {} failed: {e}", verifier.name()),
    }
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

const SEED: u64 = 20_240_601;

/// Appends a line to a `String` buffer (tests run in parallel; each prints its table in one go).
macro_rules! outln {
    ($out:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($out, $($arg)*);
    }};
}

// ---------------------------------------------------------------------------------------------
// 1. magsac_homogr: homography verifier against GT correspondences
// ---------------------------------------------------------------------------------------------

/// One row of the homogr table.
struct HomogrRow {
    name: String,
    n: usize,
    inliers: usize,
    /// Mean symmetric transfer error of the GT points under the estimate, px.
    err: f64,
    /// Same with the GT points shifted by −1 px (as if they were 1-based), px.
    err_shifted: f64,
    /// Same under the identity, px.
    identity: f64,
    /// DLT on the tentative matches within 3 px of the GT homography: the error floor the
    /// tentative matches' own noise allows, px.
    oracle: f64,
    /// Verifier inliers within 8 px of the GT homography / verifier inliers.
    precision: f64,
    /// Tentative matches within 3 px of the GT homography that the verifier keeps / those matches.
    recall: f64,
    outcome: Outcome,
}

#[test]
fn homography_matches_ground_truth_on_magsac_homogr() {
    let test = "homography_matches_ground_truth_on_magsac_homogr";
    let Some(dir) = data_subdir(test, "magsac_homogr") else {
        return;
    };
    let names = ok(pair_names(&dir));
    assert_eq!(names.len(), 16, "expected the 16 pairs of the homogr set");
    let verifier = ok(topomap_robust::verifier_by_name("homography").map_err(|e| e.to_string()));
    let mut rows = Vec::new();
    let (mut pooled_tp, mut pooled_inl, mut pooled_rec_tp, mut pooled_rec_n) = (0, 0, 0, 0);
    for name in &names {
        let all = ok(load_labelled_matches(&dir.join(format!("{name}_pts.txt"))));
        let vpts = ok(load_point_pairs(&dir.join(format!("{name}_vpts.txt"))));
        let model = ok(load_matrix3(&dir.join(format!("{name}_model.txt"))));
        let tentative: Vec<LabelledMatch> = all.iter().copied().filter(|m| m.label == 0).collect();
        let appended: Vec<LabelledMatch> = all.iter().copied().filter(|m| m.label == 1).collect();
        // What the label means: the label-1 rows are the GT points, appended (full precision here,
        // 6 decimals in the vpts file).
        assert_eq!(
            appended.len(),
            vpts.len(),
            "{name}: label-1 rows vs GT points"
        );
        for (m, v) in appended.iter().zip(&vpts) {
            assert!(
                (m.a - v.a).norm() < 1e-5 && (m.b - v.b).norm() < 1e-5,
                "{name}: label-1 row {m:?} is not the GT point {v:?}"
            );
        }
        // Direction of the GT model: the inverse of X_model.txt fits the GT points (< 0.001 px on
        // every pair; the matrix itself is off by 0.9–5450 px), so X_model.txt maps B → A.
        let Some(model_inv) = model.try_inverse() else {
            panic!("{name}: singular GT model");
        };
        let fit = mean_transfer(&model_inv, &vpts);
        assert!(
            fit < 0.01 && mean_transfer(&model, &vpts) > 0.5,
            "{name}: expected X_model.txt to map B → A (inverse fits the GT points to {fit} px)"
        );
        let h_gt = model_inv;

        let pa: Vec<Point2<f64>> = tentative.iter().map(|m| m.a).collect();
        let pb: Vec<Point2<f64>> = tentative.iter().map(|m| m.b).collect();
        let data = ok(Correspondences::from_pixels(pa, pb).map_err(|e| e.to_string()));
        let found = verify(verifier.as_ref(), &data, SEED, name);
        assert_eq!(
            found.inliers.len(),
            tentative.len(),
            "{name}: inlier mask length"
        );
        let h = model_matrix(&found, name);

        let gt_err: Vec<f64> = tentative
            .iter()
            .map(|m| transfer(&h_gt, &m.a, &m.b))
            .collect();
        let n_inl = found.n_inliers();
        let tp = (0..tentative.len())
            .filter(|&i| found.inliers[i] && gt_err[i] <= 8.0)
            .count();
        let close: Vec<usize> = (0..tentative.len()).filter(|&i| gt_err[i] <= 3.0).collect();
        let rec_tp = close.iter().filter(|&&i| found.inliers[i]).count();
        pooled_tp += tp;
        pooled_inl += n_inl;
        pooled_rec_tp += rec_tp;
        pooled_rec_n += close.len();
        let (oa, ob): (Vec<_>, Vec<_>) = close
            .iter()
            .map(|&i| (tentative[i].a, tentative[i].b))
            .unzip();
        let oracle = topomap_geometry::homography::homography_dlt(&oa, &ob, None)
            .map_or(f64::NAN, |h| mean_transfer(&h, &vpts));
        rows.push(HomogrRow {
            name: name.clone(),
            n: tentative.len(),
            inliers: n_inl,
            err: mean_transfer(&h, &vpts),
            err_shifted: mean_transfer(&h, &shifted(&vpts, -1.0)),
            identity: mean_transfer(&Matrix3::identity(), &vpts),
            oracle,
            precision: tp as f64 / n_inl.max(1) as f64,
            recall: rec_tp as f64 / close.len().max(1) as f64,
            outcome: found.outcome,
        });
    }

    let mut out = String::new();
    outln!(
        out,
        "{:<14} {:>4} {:>4} {:>8} {:>8} {:>8} {:>8} {:>6} {:>6}  outcome",
        "pair",
        "n",
        "inl",
        "GT err",
        "GT-1 err",
        "identity",
        "oracle",
        "prec",
        "recall"
    );
    for r in &rows {
        outln!(
            out,
            "{:<14} {:>4} {:>4} {:>8.3} {:>8.3} {:>8.1} {:>8.3} {:>6.3} {:>6.3}  {:?}",
            r.name,
            r.n,
            r.inliers,
            r.err,
            r.err_shifted,
            r.identity,
            r.oracle,
            r.precision,
            r.recall,
            r.outcome
        );
    }
    let errs: Vec<f64> = rows.iter().map(|r| r.err).collect();
    let pooled_precision = pooled_tp as f64 / pooled_inl.max(1) as f64;
    let pooled_recall = pooled_rec_tp as f64 / pooled_rec_n.max(1) as f64;
    let shift_worse = rows.iter().filter(|r| r.err_shifted > r.err).count();
    let shift_better = rows.iter().filter(|r| r.err_shifted < r.err).count();
    outln!(
        out,
        "median GT error over pairs {:.3} px; pooled precision {pooled_precision:.4}, recall {pooled_recall:.4}; \
         shifting the GT points by −1 px is worse on {shift_worse} pairs, better on {shift_better}",
        median(&errs)
    );
    print!("{out}");

    // Bounds. Measured with SEED and, to keep them independent of the sampling details, with seeds
    // 1..=30: the error floor (oracle) is 0.5–3.6 px because the tentative matches themselves
    // scatter by 1–2 px around the GT homography and the GT points lie partly outside the matched
    // region; the 6 px threshold lets the estimate wander further on pairs with few inliers
    // (BruggeSquare 2.5–9.4 px, ExtremeZoom 4.2–427 px over the 30 seeds).
    const PAIR_BOUND_PX: f64 = 5.0; // ≥ 14 of 16 pairs within it on every one of the 30 seeds (15 at SEED)
    const MIN_PAIRS_WITHIN: usize = 14;
    const MEDIAN_BOUND_PX: f64 = 2.5; // median over pairs: 1.84 at SEED, ≤ 2.02 over the 30 seeds
    let failures: Vec<String> = rows
        .iter()
        .filter(|r| r.outcome != Outcome::Verified)
        .map(|r| format!("{}: outcome {:?}", r.name, r.outcome))
        .collect();
    assert!(failures.is_empty(), "{failures:#?}");
    let within = rows.iter().filter(|r| r.err <= PAIR_BOUND_PX).count();
    assert!(
        within >= MIN_PAIRS_WITHIN,
        "only {within} of {} pairs have a mean GT error ≤ {PAIR_BOUND_PX} px",
        rows.len()
    );
    assert!(
        median(&errs) <= MEDIAN_BOUND_PX,
        "median GT error {} px",
        median(&errs)
    );
    // The bound is meaningful: the identity fails it on every pair but `city`, whose true motion is
    // itself nearly the identity (0.5 px); the identity's smallest error elsewhere is 58 px.
    for r in rows.iter().filter(|r| r.name != "city") {
        assert!(
            r.identity > 4.0 * PAIR_BOUND_PX,
            "{}: identity error only {} px",
            r.name,
            r.identity
        );
    }
    // Inlier mask against inlier labels derived from the GT homography (the file's labels are not
    // inlier labels). Precision: at SEED every pair ≥ 0.917; over 30 seeds at most one pair per seed
    // below 0.9 and the pooled precision ≥ 0.985. Recall of the matches within 3 px of the GT: at
    // most 3 pairs per seed below 0.9.
    let low_precision: Vec<&str> = rows
        .iter()
        .filter(|r| r.precision < 0.9)
        .map(|r| r.name.as_str())
        .collect();
    assert!(
        low_precision.len() <= 1,
        "precision < 0.9 on {low_precision:?}"
    );
    assert!(
        pooled_precision >= 0.97,
        "pooled precision {pooled_precision}"
    );
    let low_recall: Vec<&str> = rows
        .iter()
        .filter(|r| r.recall < 0.9)
        .map(|r| r.name.as_str())
        .collect();
    assert!(low_recall.len() <= 3, "recall < 0.9 on {low_recall:?}");
    assert!(pooled_recall >= 0.95, "pooled recall {pooled_recall}");
    // Pixel convention: the GT points as given fit the estimates better than shifted by −1 px on
    // most pairs (13 vs 3 at SEED), i.e. they use the tentative matches' convention.
    assert!(
        shift_worse > shift_better,
        "GT points look 1-based ({shift_better} pairs better shifted)"
    );
}

// ---------------------------------------------------------------------------------------------
// 2. graf and boat: GT homographies with synthetic correspondences
// ---------------------------------------------------------------------------------------------

/// Correspondences from `h_gt`: a grid over A (points mapping inside B), 0.5 px Gaussian noise
/// on both sides, and as many outliers (uniform over each image) as grid points. Returns the data,
/// the noise-free grid pairs and the inlier mask.
/// A 20×20 grid of image-A points (cell centres) and their GT images in B, for those inside B.
fn gt_grid(h_gt: &Matrix3<f64>, size_a: (u32, u32), size_b: (u32, u32)) -> Vec<PointPair> {
    let (wa, ha) = (f64::from(size_a.0), f64::from(size_a.1));
    let (wb, hb) = (f64::from(size_b.0), f64::from(size_b.1));
    let inside_b = |p: &Point2<f64>| p.x >= 0.0 && p.y >= 0.0 && p.x <= wb - 1.0 && p.y <= hb - 1.0;
    let mut clean = Vec::new();
    const STEPS: usize = 20;
    for i in 0..STEPS {
        for j in 0..STEPS {
            let a = Point2::new(
                (wa - 1.0) * (i as f64 + 0.5) / STEPS as f64,
                (ha - 1.0) * (j as f64 + 0.5) / STEPS as f64,
            );
            if let Some(b) = apply_homography(h_gt, &a).filter(inside_b) {
                clean.push(PointPair { a, b });
            }
        }
    }
    clean
}

fn synthetic_homography_data(
    h_gt: &Matrix3<f64>,
    size_a: (u32, u32),
    size_b: (u32, u32),
    seed: u64,
) -> (Correspondences, Vec<PointPair>, Vec<bool>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (wa, ha) = (f64::from(size_a.0), f64::from(size_a.1));
    let (wb, hb) = (f64::from(size_b.0), f64::from(size_b.1));
    let clean = gt_grid(h_gt, size_a, size_b);
    let mut items: Vec<(Point2<f64>, Point2<f64>, bool)> = clean
        .iter()
        .map(|p| {
            let na = Vector2::new(0.5 * gauss(&mut rng), 0.5 * gauss(&mut rng));
            let nb = Vector2::new(0.5 * gauss(&mut rng), 0.5 * gauss(&mut rng));
            (p.a + na, p.b + nb, true)
        })
        .collect();
    for _ in 0..clean.len() {
        let a = Point2::new(
            rng.random_range(0.0..wa - 1.0),
            rng.random_range(0.0..ha - 1.0),
        );
        let b = Point2::new(
            rng.random_range(0.0..wb - 1.0),
            rng.random_range(0.0..hb - 1.0),
        );
        items.push((a, b, false));
    }
    items.shuffle(&mut rng);
    let truth = items.iter().map(|x| x.2).collect();
    let (pa, pb): (Vec<_>, Vec<_>) = items.iter().map(|x| (x.0, x.1)).unzip();
    let data = ok(Correspondences::from_pixels(pa, pb).map_err(|e| e.to_string()));
    (data, clean, truth)
}

/// Runs the homography verifier on synthetic data from `h_gt`; returns (mean clean-grid error,
/// precision, recall, grid points, identity's mean clean-grid error) after asserting the outcome.
fn check_synthetic_homography(
    name: &str,
    h_gt: &Matrix3<f64>,
    size_a: (u32, u32),
    size_b: (u32, u32),
    seed: u64,
) -> (f64, f64, f64, usize, f64) {
    let (data, clean, truth) = synthetic_homography_data(h_gt, size_a, size_b, seed);
    let verifier = topomap_robust::homography();
    let found = verify(&verifier, &data, seed, name);
    assert_eq!(found.outcome, Outcome::Verified, "{name}");
    let h = model_matrix(&found, name);
    let err = mean_transfer(&h, &clean);
    let tp = found
        .inliers
        .iter()
        .zip(&truth)
        .filter(|(f, t)| **f && **t)
        .count();
    let precision = tp as f64 / found.n_inliers().max(1) as f64;
    let recall = tp as f64 / truth.iter().filter(|t| **t).count().max(1) as f64;
    let identity = mean_transfer(&Matrix3::identity(), &clean);
    (err, precision, recall, clean.len(), identity)
}

#[test]
fn homography_graf1_to_graf3() {
    let test = "homography_graf1_to_graf3";
    let Some(root) = data_dir(test) else {
        return;
    };
    // (name, GT homography A → B, size of A, size of B)
    type Case = (String, Matrix3<f64>, (u32, u32), (u32, u32));
    let mut cases: Vec<Case> = Vec::new();
    let graf = root.join("opencv_samples_pairs");
    if graf.is_dir() {
        let h = ok(load_opencv_matrix3(&graf.join("H1to3p.xml")));
        let sa = ok(png_size(&graf.join("graf1.png")));
        let sb = ok(png_size(&graf.join("graf3.png")));
        cases.push(("graf1→graf3".into(), h, sa, sb));
    } else {
        println!("skipping graf in {test}: ../shared/data/opencv_samples_pairs not found");
    }
    let boat = root.join("oxford_affine_boat");
    if boat.is_dir() {
        let sa = ok(pgm_size(&boat.join("img1.pgm")));
        assert_eq!(sa, (850, 680), "boat img1 size");
        for k in 2..=4 {
            let h = ok(load_matrix3(&boat.join(format!("H1to{k}p"))));
            let sb = ok(pgm_size(&boat.join(format!("img{k}.pgm"))));
            cases.push((format!("boat1→boat{k}"), h, sa, sb));
        }
    } else {
        println!("skipping boat in {test}: ../shared/data/oxford_affine_boat not found");
    }
    // Bound: mean symmetric transfer error on the noise-free grid ≤ 0.5 px, tighter than the 1 px
    // asked for: with 0.5 px noise on ~390 inliers the measured error is 0.08–0.10 px. The
    // identity is off by 77–307 px (asserted > 10 px, so the bound is meaningful).
    let mut out = String::new();
    outln!(
        out,
        "{:<12} {:>9} {:>9} {:>5} {:>8} {:>7} {:>7} {:>9}",
        "case",
        "A size",
        "B size",
        "grid",
        "err px",
        "prec",
        "recall",
        "identity"
    );
    let mut results = Vec::new();
    for (i, (name, h_gt, sa, sb)) in cases.iter().enumerate() {
        let (err, precision, recall, n, identity) =
            check_synthetic_homography(name, h_gt, *sa, *sb, SEED + i as u64);
        results.push((name, err, precision, recall, n, identity));
        outln!(
            out,
            "{:<12} {:>9} {:>9} {:>5} {:>8.3} {:>7.3} {:>7.3} {:>9.1}",
            name,
            format!("{}×{}", sa.0, sa.1),
            format!("{}×{}", sb.0, sb.1),
            n,
            err,
            precision,
            recall,
            identity
        );
    }
    print!("{out}");
    for (name, err, precision, recall, n, identity) in results {
        assert!(n >= 100, "{name}: only {n} grid points map inside B");
        assert!(err <= 0.5, "{name}: mean transfer error {err} px");
        assert!(
            identity > 10.0,
            "{name}: the identity is within {identity} px: bound meaningless"
        );
        // 0.5 px noise against a 6 px threshold: every inlier kept; a uniform outlier falls in the
        // 6 px band with probability ~1e-4.
        assert!(
            precision >= 0.98 && recall >= 0.98,
            "{name}: precision {precision}, recall {recall}"
        );
    }
}

/// graf and boat end to end on real features: our SIFT on the image files, exact ratio-test
/// matching (brute force, 0.8), the homography verifier; the estimate against the GT homography.
#[test]
fn homography_from_real_sift_matches_on_graf_and_boat() {
    use topomap_brute::BruteForce;
    use topomap_features::image_io::load_gray;
    use topomap_features::sift::{SiftExtractor, SiftParams};
    use topomap_traits::{FeatureExtractor, MatchParams, Matcher};

    let test = "homography_from_real_sift_matches_on_graf_and_boat";
    let Some(root) = data_dir(test) else {
        return;
    };
    let mut cases: Vec<(String, PathBuf, PathBuf, Matrix3<f64>)> = Vec::new();
    let graf = root.join("opencv_samples_pairs");
    if graf.is_dir() {
        let h = ok(load_opencv_matrix3(&graf.join("H1to3p.xml")));
        cases.push((
            "graf1→graf3".into(),
            graf.join("graf1.png"),
            graf.join("graf3.png"),
            h,
        ));
    } else {
        println!("skipping graf in {test}: ../shared/data/opencv_samples_pairs not found");
    }
    let boat = root.join("oxford_affine_boat");
    if boat.is_dir() {
        for k in 2..=4 {
            let h = ok(load_matrix3(&boat.join(format!("H1to{k}p"))));
            cases.push((
                format!("boat1→boat{k}"),
                boat.join("img1.pgm"),
                boat.join(format!("img{k}.pgm")),
                h,
            ));
        }
    } else {
        println!("skipping boat in {test}: ../shared/data/oxford_affine_boat not found");
    }
    const GT_PX: f64 = 6.0;
    let sift = ok(SiftExtractor::new(SiftParams::default()).map_err(|e| e.to_string()));
    let extract = |p: &Path| {
        let img = ok(load_gray(p).map_err(|e| e.to_string()));
        let f = ok(sift.extract(&img).map_err(|e| e.to_string()));
        (f, (img.width(), img.height()))
    };
    // Measured at SEED (matches / inliers / inliers within 6 px of the GT / mean grid transfer
    // error): graf 699 / 567 / 0.880 / 1.82 px; boat 1→2, 1→3, 1→4: 2667 / 2536, 2023 / 1879,
    // 880 / 695, all inliers within 6 px of the GT, 0.15 / 0.07 / 0.75 px. graf's strong viewpoint
    // change leaves 12 % of the 6 px inliers farther than that from the GT. Bounds: verified,
    // ≥ 400 inliers, ≥ 85 % of them within 6 px (the verifier's threshold) of the GT, grid error
    // ≤ 2.5 px (the identity is off by 77–307 px).
    println!(
        "{:<12} {:>8} {:>8} {:>8} {:>9} {:>8}",
        "pair", "matches", "inliers", "correct", "grid px", "identity"
    );
    for (i, (name, pa, pb, h_gt)) in cases.iter().enumerate() {
        let (fa, sa) = extract(pa);
        let (fb, sb) = extract(pb);
        let matches = ok(BruteForce::new()
            .match_descriptors(fa.descriptors(), fb.descriptors(), &MatchParams::default())
            .map_err(|e| e.to_string()));
        let (a, b): (Vec<Point2<f64>>, Vec<Point2<f64>>) = matches
            .iter()
            .map(|m| {
                let ka = fa.keypoints()[m.query as usize];
                let kb = fb.keypoints()[m.train as usize];
                (
                    Point2::new(f64::from(ka.x), f64::from(ka.y)),
                    Point2::new(f64::from(kb.x), f64::from(kb.y)),
                )
            })
            .unzip();
        let data =
            ok(Correspondences::from_pixels(a.clone(), b.clone()).map_err(|e| e.to_string()));
        let found = verify(&topomap_robust::homography(), &data, SEED + i as u64, name);
        assert_eq!(found.outcome, Outcome::Verified, "{name}");
        let h = model_matrix(&found, name);
        let inliers: Vec<usize> = (0..a.len()).filter(|&j| found.inliers[j]).collect();
        let correct = inliers
            .iter()
            .filter(|&&j| apply_homography(h_gt, &a[j]).is_some_and(|p| (p - b[j]).norm() < GT_PX))
            .count();
        let grid = gt_grid(h_gt, sa, sb);
        let err = mean_transfer(&h, &grid);
        let identity = mean_transfer(&Matrix3::identity(), &grid);
        let frac = correct as f64 / inliers.len().max(1) as f64;
        println!(
            "{name:<12} {:>8} {:>8} {:>8.3} {err:>9.3} {identity:>8.1}",
            matches.len(),
            inliers.len(),
            frac
        );
        assert!(inliers.len() >= 400, "{name}: {} inliers", inliers.len());
        assert!(
            frac >= 0.85,
            "{name}: only {frac} of the inliers agree with the GT"
        );
        assert!(
            err <= 2.5 && identity > 10.0,
            "{name}: grid error {err} px (identity {identity})"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// 3. kusvod2: eight-point fundamental matrix against GT correspondences
// ---------------------------------------------------------------------------------------------

/// One row of the kusvod2 table.
struct KusvodRow {
    name: String,
    n: usize,
    inliers: usize,
    gt_points: usize,
    /// Median Sampson distance of the GT points under the estimated F, px.
    median: f64,
    /// Same with the GT points shifted by −1 px.
    median_shifted: f64,
    /// Names of the other pairs with the identical tentative-match file.
    shares_with: Vec<String>,
    outcome: Outcome,
}

#[test]
fn fundamental_on_kusvod2_gt_correspondences_have_low_sampson_error() {
    let test = "fundamental_on_kusvod2_gt_correspondences_have_low_sampson_error";
    let Some(dir) = data_subdir(test, "magsac_kusvod2_fundamental") else {
        return;
    };
    let verifier = ok(topomap_robust::verifier_by_name("eight-point").map_err(|e| e.to_string()));
    let mut out = String::new();
    // Pairs with GT points (`stairs` has tentative matches only) and their tentative matches.
    let mut pairs: Vec<(String, Vec<LabelledMatch>, Vec<PointPair>)> = Vec::new();
    for name in ok(pair_names(&dir)) {
        let vpath = dir.join(format!("{name}_vpts.txt"));
        if !vpath.exists() {
            outln!(out, "{name}: no GT points, not evaluated");
            continue;
        }
        let all = ok(load_labelled_matches(&dir.join(format!("{name}_pts.txt"))));
        let vpts = ok(load_point_pairs(&vpath));
        let tentative: Vec<LabelledMatch> = all.into_iter().filter(|m| m.label == 0).collect();
        pairs.push((name, tentative, vpts));
    }
    assert_eq!(
        pairs.len(),
        24,
        "expected the 24 kusvod2 pairs with GT points"
    );
    // Pairs sharing one tentative-match file (exact equality): those matches belong to one pair
    // of the group at most.
    let mut groups: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for (name, tentative, _) in &pairs {
        let key = format!("{tentative:?}");
        groups.entry(key).or_default().push(name.clone());
    }

    let mut rows = Vec::new();
    for (name, tentative, vpts) in &pairs {
        let (pa, pb): (Vec<_>, Vec<_>) = tentative.iter().map(|m| (m.a, m.b)).unzip();
        let data = ok(Correspondences::from_pixels(pa, pb).map_err(|e| e.to_string()));
        let found = verify(verifier.as_ref(), &data, SEED, name);
        assert_eq!(
            found.inliers.len(),
            tentative.len(),
            "{name}: inlier mask length"
        );
        let f = model_matrix(&found, name);
        let sampson = |pts: &[PointPair]| -> f64 {
            median(
                &pts.iter()
                    .map(|p| sampson_pixel_sq(&f, &p.a, &p.b).sqrt())
                    .collect::<Vec<_>>(),
            )
        };
        let shares_with = groups
            .values()
            .find(|g| g.contains(name))
            .map(|g| g.iter().filter(|n| *n != name).cloned().collect())
            .unwrap_or_default();
        rows.push(KusvodRow {
            name: name.clone(),
            n: tentative.len(),
            inliers: found.n_inliers(),
            gt_points: vpts.len(),
            median: sampson(vpts),
            median_shifted: sampson(&shifted(vpts, -1.0)),
            shares_with,
            outcome: found.outcome,
        });
    }

    // Bound on the median Sampson distance of a pair's GT points: 2 px. Measured at SEED: the 16
    // distinct tentative sets' best pairs 0.12–1.32 px except `box` (49.8 px, outcome Planar: a
    // box on a plane, F not determined); pairs holding another pair's matches 8.7–183 px. Over
    // seeds 1..=30, 12–16 pairs (27 of 30 seeds ≥ 13) are within 2 px; pairs with borrowed
    // matches never (≥ 8.06 px).
    const BOUND_PX: f64 = 2.0;
    outln!(
        out,
        "{:<10} {:>4} {:>4} {:>3} {:>9} {:>9}  {:<9} shares matches with",
        "pair",
        "n",
        "inl",
        "GT",
        "median",
        "median-1",
        "outcome"
    );
    for r in &rows {
        outln!(
            out,
            "{:<10} {:>4} {:>4} {:>3} {:>9.3} {:>9.3}  {:<9} {}",
            r.name,
            r.n,
            r.inliers,
            r.gt_points,
            r.median,
            r.median_shifted,
            format!("{:?}", r.outcome),
            r.shares_with.join(", ")
        );
    }
    let within = |n: &String| rows.iter().any(|r| &r.name == n && r.median <= BOUND_PX);
    let passing = rows.iter().filter(|r| r.median <= BOUND_PX).count();
    let verified = rows
        .iter()
        .filter(|r| r.outcome == Outcome::Verified)
        .count();
    let planar: Vec<&str> = rows
        .iter()
        .filter(|r| r.outcome == Outcome::Planar)
        .map(|r| r.name.as_str())
        .collect();
    // One value per distinct tentative set: its best pair (the owner, if any).
    let best_per_set: Vec<f64> = groups
        .values()
        .map(|g| {
            rows.iter()
                .filter(|r| g.contains(&r.name))
                .map(|r| r.median)
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    outln!(
        out,
        "{passing} of {} pairs within {BOUND_PX} px; {} distinct tentative sets, median of their best \
         pair {:.3} px; outcomes: {verified} Verified, Planar {planar:?}",
        rows.len(),
        groups.len(),
        median(&best_per_set)
    );
    print!("{out}");

    for r in &rows {
        assert!(
            matches!(r.outcome, Outcome::Verified | Outcome::Planar),
            "{}: outcome {:?}",
            r.name,
            r.outcome
        );
    }
    // A model fitted to one scene's matches does not explain another scene's GT points.
    for g in groups.values().filter(|g| g.len() > 1) {
        let fitting: Vec<&String> = g.iter().filter(|n| within(n)).collect();
        assert!(
            fitting.len() <= 1,
            "one tentative set fits the GT points of {fitting:?}"
        );
    }
    // A large majority of the distinct tentative sets (16 here; 24 if the data gets fixed) give a
    // model within the bound on their pair: at least all but 3 (15 of 16 at SEED).
    assert!(
        passing + 3 >= groups.len(),
        "only {passing} pairs within {BOUND_PX} px for {} distinct tentative sets",
        groups.len()
    );
    // Typical accuracy: the median over the distinct sets is sub-pixel (0.47 px at SEED).
    assert!(
        median(&best_per_set) <= 1.0,
        "median over sets {} px",
        median(&best_per_set)
    );
}

// ---------------------------------------------------------------------------------------------
// 4. fountain-P11: calibrated relative pose, five-point against eight-point-essential
// ---------------------------------------------------------------------------------------------

/// A pinhole camera from a 3×3 intrinsic matrix (normalized so `K[2][2] = 1`; the skew term,
/// ~1e-6 of fx on fountain, is dropped: the camera model has none).
fn pinhole_from_k(
    path: &Path,
    k: &Matrix3<f64>,
    width: u32,
    height: u32,
) -> Result<Pinhole, String> {
    let s = k[(2, 2)];
    if !(s.is_finite() && s != 0.0) || k[(2, 0)] != 0.0 || k[(2, 1)] != 0.0 || k[(1, 0)] != 0.0 {
        return Err(format!(
            "{}: not an upper-triangular intrinsic matrix",
            path.display()
        ));
    }
    let k = k / s;
    if k[(0, 1)].abs() > 1e-3 * k[(0, 0)].abs() {
        return Err(format!(
            "{}: skew {} is not negligible",
            path.display(),
            k[(0, 1)]
        ));
    }
    Pinhole::new(PinholeParams {
        width,
        height,
        fx: k[(0, 0)],
        fy: k[(1, 1)],
        cx: k[(0, 2)],
        cy: k[(1, 2)],
        ..Default::default()
    })
    .map_err(|e| format!("{}: {e}", path.display()))
}

/// Closest approach of the optical axes (+z) of A and of B (`pose` maps A to B): the depths along
/// A's and B's axes, or `None` when the axes are parallel.
fn axes_convergence(pose: &topomap_traits::RelativePose) -> Option<(f64, f64)> {
    // In A's frame: A's axis x = s·z, B's axis x = C + u·d with d = Rᵀ z.
    let c = pose.direction_to_other();
    let d = pose.rotation.inverse() * Vector3::z();
    let z = Vector3::z();
    let (zz, zd, dd) = (1.0, z.dot(&d), d.dot(&d));
    let den = zz * dd - zd * zd;
    if den.abs() < 1e-12 {
        return None;
    }
    let (zc, dc) = (z.dot(&c), d.dot(&c));
    let s = (zc * dd - zd * dc) / den;
    let u = (zd * zc - zz * dc) / den;
    Some((s, u))
}

#[test]
fn relative_pose_on_fountain() {
    let test = "relative_pose_on_fountain";
    let Some(dir) = data_subdir(test, "magsac_essential_fountain") else {
        return;
    };
    // fountain-P11 images are 3072×2048 (the JPEG's size; it only bounds the camera's image).
    let (w, h) = (3072, 2048);
    let load_camera = |file: &str| -> (Matrix3<f64>, Pinhole) {
        let path = dir.join(file);
        let k = ok(load_matrix3(&path));
        let cam = ok(pinhole_from_k(&path, &k, w, h));
        (k / k[(2, 2)], cam)
    };
    let (k_a, cam_a) = load_camera("fountain1.K");
    let (k_b, cam_b) = load_camera("fountain2.K");
    let pairs = ok(load_counted_pairs(&dir.join("fountain_pts.txt")));
    let (pa, pb): (Vec<_>, Vec<_>) = pairs.iter().map(|p| (p.a, p.b)).unzip();
    let data = ok(Correspondences::from_cameras(&cam_a, &cam_b, pa, pb).map_err(|e| e.to_string()));
    let n = data.len();

    let mut out = String::new();
    outln!(
        out,
        "{:<22} {:<9} {:>4} {:>6} {:>7} {:>24} {:>8} {:>8}",
        "verifier",
        "outcome",
        "inl",
        "ratio",
        "angle°",
        "C = −Rᵀt (A's frame)",
        "heading°",
        "yaw°"
    );
    let mut report =
        |name: &str, outcome: Outcome, inl: usize, pose: &topomap_traits::RelativePose| {
            let c = pose.direction_to_other();
            outln!(
                out,
                "{:<22} {:<9} {:>4} {:>6.3} {:>7.3} {:>24} {:>8.2} {:>8.2}",
                name,
                format!("{outcome:?}"),
                inl,
                inl as f64 / n as f64,
                pose.rotation.angle().to_degrees(),
                format!("({:+.4}, {:+.4}, {:+.4})", c.x, c.y, c.z),
                pose.ground_heading().to_degrees(),
                pose.ground_yaw().to_degrees()
            );
        };
    let mut results = Vec::new();
    for name in ["five-point", "eight-point-essential"] {
        let v = ok(topomap_robust::verifier_by_name(name).map_err(|e| e.to_string()));
        let found = verify(v.as_ref(), &data, SEED, name);
        assert_eq!(found.inliers.len(), n, "{name}: inlier mask length");
        let Some(pose) = found.model.as_ref().and_then(|m| m.pose) else {
            panic!("{name}: no pose (outcome {:?})", found.outcome);
        };
        report(name, found.outcome, found.n_inliers(), &pose);
        results.push((found.outcome, found.n_inliers() as f64 / n as f64, pose));
    }
    // An independent path (0.13° and 0.27° from five-point at SEED): the fundamental matrix on
    // pixels, E = K_Bᵀ F K_A, cheirality on the F inliers.
    let found_f = verify(&topomap_robust::eight_point(), &data, SEED, "eight-point");
    let f = model_matrix(&found_f, "eight-point");
    let e_from_f = k_b.transpose() * f * k_a;
    let f_inliers: Vec<usize> = (0..n).filter(|&i| found_f.inliers[i]).collect();
    let Some((ba, bb)) = data.bearings() else {
        panic!("fountain: no bearings");
    };
    let Some((pose_f, _)) =
        topomap_geometry::pose::pose_from_essential(&e_from_f, ba, bb, &f_inliers)
    else {
        panic!("fountain: no pose from K_Bᵀ F K_A");
    };
    report(
        "eight-point F → KᵀFK",
        found_f.outcome,
        found_f.n_inliers(),
        &pose_f,
    );

    let (outcome5, ratio5, pose5) = results[0];
    let (outcome8, ratio8, pose8) = results[1];
    let rot = pose5.rotation_error(&pose8).to_degrees();
    let trans = pose5.translation_error(&pose8).to_degrees();
    let rot_f = pose5.rotation_error(&pose_f).to_degrees();
    let trans_f = pose5.translation_error(&pose_f).to_degrees();
    let axes = axes_convergence(&pose5);
    outln!(
        out,
        "five-point vs eight-point-essential: rotation {rot:.3}°, translation {trans:.3}°; \
         vs F: rotation {rot_f:.3}°, translation {trans_f:.3}°; optical axes meet at depths {axes:?}"
    );
    print!("{out}");

    // No GT pose in the folder: consistency. Measured at SEED and over seeds 1..=10:
    // five-point 207–216 inliers of 270 (ratio 0.767–0.800). eight-point-essential, since its refit
    // also offers an LM pose refinement (the linear 8-point system is nearly rank deficient on this
    // largely planar facade): 215–216 (ratio 0.796–0.800) over SEED and seeds 1..=8, against 91–214
    // before. Five-point and eight-point-essential rotations agree to 0.01–0.44° (0.02° at SEED);
    // the F-derived pose is the most seed-sensitive (0.09–1.6° from five-point over seeds 1..=8).
    assert_eq!(outcome5, Outcome::Verified, "five-point outcome");
    assert_eq!(outcome8, Outcome::Verified, "eight-point-essential outcome");
    assert!(ratio5 >= 0.75, "five-point inlier ratio {ratio5}");
    assert!(
        ratio8 >= 0.75,
        "eight-point-essential inlier ratio {ratio8}"
    );
    assert!(rot <= 1.0, "rotations differ by {rot}°");
    assert!(trans <= 1.5, "translations differ by {trans}°");
    assert!(
        rot_f <= 1.0 && trans_f <= 1.5,
        "pose from F differs: {rot_f}°, {trans_f}°"
    );
    // The motion itself: B stands to A's left and somewhat ahead (C_x < 0), the cameras turn right
    // (yaw < 0) about the vertical (the rotation axis is within 10° of ±y), and the optical axes
    // converge in front of both cameras: the photographer walks around the fountain looking at it.
    let c = pose5.direction_to_other();
    assert!(c.x < -0.8 && c.y.abs() < 0.15, "direction to B {c:?}");
    assert!(pose5.ground_yaw() < 0.0, "yaw {}", pose5.ground_yaw());
    let axis_y = pose5.rotation.axis().map_or(0.0, |a| a.y.abs());
    assert!(
        axis_y > 10f64.to_radians().cos(),
        "rotation axis |y| = {axis_y}"
    );
    assert!(
        axes.is_some_and(|(s, u)| s > 0.0 && u > 0.0),
        "optical axes {axes:?}"
    );
}

// ---------------------------------------------------------------------------------------------
// 5. Loaders: bad files are errors naming the file and line, never panics
// ---------------------------------------------------------------------------------------------

/// A scratch directory unique to this process, removed on drop.
struct Scratch(PathBuf);

impl Scratch {
    fn new() -> Scratch {
        let dir = std::env::temp_dir().join(format!("topomap_real_data_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }

    fn file(&self, name: &str, contents: &[u8]) -> PathBuf {
        let path = self.0.join(name);
        std::fs::write(&path, contents).unwrap();
        path
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Asserts that `r` is an error mentioning every string of `needles`.
fn assert_err<T: std::fmt::Debug>(r: Result<T, String>, needles: &[&str]) {
    match r {
        Ok(v) => panic!("expected an error mentioning {needles:?}, got Ok({v:?})"),
        Err(e) => {
            for n in needles {
                assert!(e.contains(n), "error {e:?} does not mention {n:?}");
            }
        }
    }
}

#[test]
fn loaders_report_bad_files_with_file_and_line() {
    let s = Scratch::new();
    // X_pts.txt
    let good = "1 2 1 3 4 1 0\n\n10 20 2 30 40 2 1\n";
    let pts = load_labelled_matches(&s.file("good_pts.txt", good.as_bytes())).unwrap();
    assert_eq!(pts.len(), 2);
    assert_eq!(pts[1].a, Point2::new(5.0, 10.0));
    assert_eq!(pts[1].label, 1);
    let bad_pts: [(&str, &str, &str); 6] = [
        ("short_pts.txt", "1 2 1 3 4 1 0\n1 2 3\n", ":2:"),
        ("word_pts.txt", "1 2 1 3 4 1 0\n\n1 2 x 3 4 1 0\n", ":3:"),
        ("nan_pts.txt", "1 2 1 NaN 4 1 0\n", ":1:"),
        ("inf_pts.txt", "1 2 1 inf 4 1 0\n", "non-finite"),
        ("label_pts.txt", "1 2 1 3 4 1 2\n", "label"),
        ("weight_pts.txt", "1 2 0 3 4 1 0\n", "weight is zero"),
    ];
    for (name, text, what) in bad_pts {
        let path = s.file(name, text.as_bytes());
        assert_err(load_labelled_matches(&path), &[name, what]);
    }
    assert_err(
        load_labelled_matches(&s.0.join("missing_pts.txt")),
        &["missing_pts.txt"],
    );
    // Invalid UTF-8 is an error, not a panic.
    assert_err(
        load_labelled_matches(&s.file("binary_pts.txt", &[0xff, 0xfe, 0x00])),
        &["binary_pts.txt"],
    );

    // X_vpts.txt
    let vpts = "# header\n1 2 1 3 4 1\n";
    assert_eq!(
        load_point_pairs(&s.file("good_vpts.txt", vpts.as_bytes()))
            .unwrap()
            .len(),
        1
    );
    assert_err(
        load_point_pairs(&s.file("bad_vpts.txt", b"# h\n1 2 1 3 4 1 0\n")),
        &["bad_vpts.txt:2:", "expected 6"],
    );

    // 3×3 text matrices
    let m = load_matrix3(&s.file("good.K", b"1 0 2\n0 3 4\n0 0 1")).unwrap();
    assert_eq!(m[(1, 2)], 4.0);
    assert_err(
        load_matrix3(&s.file("eight.K", b"1 0 2\n0 3 4\n0 0")),
        &["eight.K", "found 8"],
    );
    assert_err(
        load_matrix3(&s.file("word.K", b"1 0 2\n0 3 4\n0 zero 1")),
        &["word.K:3:"],
    );

    // fountain_pts.txt
    let fp = "2\n1 2 3 4\n5 6 7 8\n";
    assert_eq!(
        load_counted_pairs(&s.file("good_fp.txt", fp.as_bytes())).unwrap()[1].b,
        Point2::new(7.0, 8.0)
    );
    assert_err(
        load_counted_pairs(&s.file("count_fp.txt", b"3\n1 2 3 4\n")),
        &["count_fp.txt", "header says 3"],
    );
    assert_err(
        load_counted_pairs(&s.file("head_fp.txt", b"two\n1 2 3 4\n")),
        &["head_fp.txt:1:"],
    );
    assert_err(
        load_counted_pairs(&s.file("row_fp.txt", b"2\n1 2 3 4\n5 6 7\n")),
        &["row_fp.txt:3:", "expected 4"],
    );
    assert_err(
        load_counted_pairs(&s.file("empty_fp.txt", b"")),
        &["empty_fp.txt", "empty"],
    );

    // OpenCV FileStorage XML
    let xml = "<?xml version=\"1.0\"?>\n<opencv_storage>\n<H type_id=\"opencv-matrix\">\n<rows>3</rows>\n<cols>3</cols>\n<dt>d</dt>\n<data>\n 1 0 0\n 0 1 0\n 0 0 1 </data></H>\n</opencv_storage>\n";
    assert_eq!(
        load_opencv_matrix3(&s.file("good.xml", xml.as_bytes())).unwrap(),
        Matrix3::identity()
    );
    assert_err(
        load_opencv_matrix3(&s.file("nodata.xml", xml.replace("<data>", "<dat>").as_bytes())),
        &["nodata.xml", "<data>"],
    );
    assert_err(
        load_opencv_matrix3(&s.file("rows.xml", xml.replace("<rows>3", "<rows>4").as_bytes())),
        &["rows.xml:4:"],
    );
    assert_err(
        load_opencv_matrix3(&s.file("word.xml", xml.replace(" 0 1 0", " 0 one 0").as_bytes())),
        &["word.xml:9:"],
    );
    assert_err(
        load_opencv_matrix3(&s.file("short.xml", xml.replace(" 0 0 1 ", " 0 0 ").as_bytes())),
        &["short.xml:7:", "8 numbers"],
    );

    // PNG and PGM headers
    let mut png = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A, 0, 0, 0, 13];
    png.extend_from_slice(b"IHDR");
    png.extend_from_slice(&800u32.to_be_bytes());
    png.extend_from_slice(&640u32.to_be_bytes());
    assert_eq!(png_size(&s.file("good.png", &png)).unwrap(), (800, 640));
    assert_err(
        png_size(&s.file("short.png", &png[..20])),
        &["short.png", "header"],
    );
    let mut not_png = png.clone();
    not_png[1] = b'J';
    assert_err(
        png_size(&s.file("jpeg.png", &not_png)),
        &["jpeg.png", "not a PNG"],
    );
    assert_eq!(
        pgm_size(&s.file("good.pgm", b"P5\n# c\n850 680\n255\n")).unwrap(),
        (850, 680)
    );
    assert_err(
        pgm_size(&s.file("p2.pgm", b"P2\n850 680\n255\n")),
        &["p2.pgm", "P5"],
    );
    assert_err(
        pgm_size(&s.file("trunc.pgm", b"P5\n850")),
        &["trunc.pgm", "ends early"],
    );
    assert_err(
        pgm_size(&s.file("zero.pgm", b"P5 0 680 255\n")),
        &["zero.pgm", "dimension"],
    );
}
