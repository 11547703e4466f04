//! Timing / dump helper for the SIFT extractor (development tool).
//!
//! - `sift_time time <image> [reps] [wrap]`: median extraction time (set `RAYON_NUM_THREADS=1` for
//!   single-threaded numbers);
//! - `sift_time dump <image> <out.bin>`: writes `n: u32`, then per feature `x, y, scale, orientation,
//!   response` as `f32` and the 128 descriptor bytes;
//! - `sift_time stats <image>`: feature count per octave.
use std::error::Error;
use std::io::Write;
use topomap_features::sift::{SiftExtractor, SiftParams};
use topomap_traits::{FeatureExtractor, GrayImage};

/// Loads an image as grey with Rec.601 luma rounded to 8 bits (like OpenCV's `cvtColor`).
fn load(path: &str) -> Result<GrayImage, Box<dyn Error>> {
    let img = image::open(path)?.to_rgb8();
    let (w, h) = img.dimensions();
    let px: Vec<f32> = img
        .pixels()
        .map(|p| (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32).round() / 255.0)
        .collect();
    Ok(GrayImage::new(w, h, px)?)
}

/// User + system CPU time of this process from `/proc/self/stat` (Linux; 0 elsewhere).
fn cpu_seconds() -> f64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    let Some(rest) = s.rsplit(')').next() else {
        return 0.0;
    };
    let f: Vec<f64> = rest
        .split_whitespace()
        .filter_map(|t| t.parse().ok())
        .collect();
    // fields after the command: state(skipped, non-numeric) … utime is field 14, stime 15 overall
    f.get(10)
        .zip(f.get(11))
        .map_or(0.0, |(u, s)| (u + s) / 100.0)
}

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().collect();
    let sift = SiftExtractor::new(SiftParams::default())?;
    let arg = |i: usize| args.get(i).map(String::as_str).unwrap_or("");
    match arg(1) {
        "time" => {
            let img = load(arg(2))?.with_horizontal_wrap(arg(4) == "wrap");
            let reps: usize = arg(3).parse().unwrap_or(15).max(1);
            let mut ts = Vec::new();
            let mut n = 0;
            let cpu0 = cpu_seconds();
            for _ in 0..reps {
                let t = std::time::Instant::now();
                let f = sift.extract(&img)?;
                ts.push(t.elapsed().as_secs_f64() * 1e3);
                n = f.len();
            }
            let cpu = (cpu_seconds() - cpu0) * 1e3 / reps as f64;
            ts.sort_by(f64::total_cmp);
            println!(
                "{} n={} median {:.1} ms min {:.1} ms cpu/iter {:.1} ms",
                arg(2),
                n,
                ts[ts.len() / 2],
                ts[0],
                cpu
            );
        }
        "dump" => {
            let f = sift.extract(&load(arg(2))?)?;
            let mut out = std::io::BufWriter::new(std::fs::File::create(arg(3))?);
            out.write_all(&(f.len() as u32).to_le_bytes())?;
            for (k, d) in f.keypoints().iter().zip(f.descriptors()) {
                for v in [k.x, k.y, k.scale, k.orientation, k.response] {
                    out.write_all(&v.to_le_bytes())?;
                }
                out.write_all(&d.0)?;
            }
        }
        "stats" => {
            let f = sift.extract(&load(arg(2))?)?;
            let mut per_octave = [0usize; 12];
            for k in f.keypoints() {
                per_octave[(k.octave + 1).clamp(0, 11) as usize] += 1;
            }
            println!("n={} per octave (from −1): {:?}", f.len(), per_octave);
        }
        _ => eprintln!("usage: sift_time time|dump|stats <image> …"),
    }
    Ok(())
}
