//! Side-by-side anchor, topomap side: extracts SIFT features from image files with
//! `topomap-features`, writes them for `benches/anchors/sift_compare.py`, and times extraction on one
//! thread.
//!
//! Usage: `anchor_sift OUT_DIR REPEATS IMAGE...`. For every image `NAME.ext` it writes
//! `OUT_DIR/NAME.kp` (little-endian f32 records x, y, scale, orientation, response) and
//! `OUT_DIR/NAME.desc` (128 bytes per feature), and prints one JSON line
//! `{"image", "width", "height", "features", "median_ms", "times_ms"}` with the single-threaded
//! extraction times of `REPEATS` runs (after one warm-up). Images whose file name contains `pano`
//! are extracted as 360° panoramas (columns wrap).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use topomap_features::image_io::load_gray;
use topomap_features::sift::{SiftExtractor, SiftParams};
use topomap_traits::FeatureExtractor;

fn main() {
    if let Err(e) = run() {
        eprintln!("anchor_sift: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [out, repeats, images @ ..] = args.as_slice() else {
        return Err("usage: anchor_sift OUT_DIR REPEATS IMAGE...".into());
    };
    let out = PathBuf::from(out);
    let repeats: usize = repeats.parse()?;
    std::fs::create_dir_all(&out)?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let sift = SiftExtractor::new(SiftParams::default())?;
    for path in images {
        let path = Path::new(path);
        let name = path
            .file_stem()
            .and_then(|s| s.to_str())
            .ok_or_else(|| format!("bad image path {}", path.display()))?;
        let wraps = name.contains("pano");
        let image = load_gray(path)?.with_horizontal_wrap(wraps);
        let features = pool.install(|| sift.extract(&image))?;
        let mut times = Vec::with_capacity(repeats);
        for _ in 0..repeats {
            let t = Instant::now();
            let f = pool.install(|| sift.extract(&image))?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(f);
        }
        let mut kp =
            std::io::BufWriter::new(std::fs::File::create(out.join(format!("{name}.kp")))?);
        for k in features.keypoints() {
            for v in [k.x, k.y, k.scale, k.orientation, k.response] {
                kp.write_all(&v.to_le_bytes())?;
            }
        }
        kp.flush()?;
        let mut desc =
            std::io::BufWriter::new(std::fs::File::create(out.join(format!("{name}.desc")))?);
        for d in features.descriptors() {
            desc.write_all(&d.0)?;
        }
        desc.flush()?;
        let mut sorted = times.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted.get(sorted.len() / 2).copied().unwrap_or(f64::NAN);
        println!(
            "{}",
            serde_json::json!({
                "image": name,
                "width": image.width(),
                "height": image.height(),
                "wraps": wraps,
                "features": features.len(),
                "median_ms": median,
                "times_ms": times,
            })
        );
    }
    Ok(())
}
