//! OpenCV's essential-matrix pipeline on the same image pairs, through the anchors virtualenv of
//! `benches/anchors` (`benches/anchors/.venv`, made by `benches/anchors/run.sh` or
//! `python3 -m venv benches/anchors/.venv && benches/anchors/.venv/bin/pip install
//! opencv-python-headless==5.0.0.93 numpy==2.4.6`) and the script `benches/anchors/relpose_opencv.py`.

use std::path::PathBuf;

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
use serde_json::{Value, json};
use topomap_traits::RelativePose;

use crate::real::RealImage;

/// The anchors' Python interpreter, if the virtualenv exists.
pub fn python() -> Option<PathBuf> {
    let p = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../benches/anchors/.venv/bin/python"
    ));
    p.is_file().then_some(p)
}

/// OpenCV's relative pose (`X_b = R·X_a + t`) of every pair `(a, b)` of `images` (pinhole
/// images only; `None` for a pair OpenCV found no essential matrix for), or an error message
/// (no virtualenv, the script failed).
pub fn opencv_relpose(
    images: &[RealImage],
    pairs: &[(usize, usize)],
) -> Result<Vec<Option<RelativePose>>, String> {
    let py = python().ok_or("no anchors virtualenv at benches/anchors/.venv")?;
    let script = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../benches/anchors/relpose_opencv.py"
    ));
    let k = |im: &RealImage| -> Result<Vec<f64>, String> {
        let k =
            im.k.ok_or_else(|| format!("{}: not a pinhole image", im.name))?;
        Ok((0..9).map(|i| k[(i / 3, i % 3)]).collect())
    };
    let mut list = Vec::with_capacity(pairs.len());
    for &(a, b) in pairs {
        let (ia, ib) = (
            images.get(a).ok_or("pair out of range")?,
            images.get(b).ok_or("pair out of range")?,
        );
        list.push(json!({
            "a": ia.path, "b": ib.path, "K_a": k(ia)?, "K_b": k(ib)?,
            "dist_a": ia.distortion, "dist_b": ib.distortion,
        }));
    }
    let dir = std::env::temp_dir().join(format!("topomap-fidelity-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let (src, dst) = (dir.join("pairs.json"), dir.join("poses.json"));
    std::fs::write(&src, json!({ "pairs": list }).to_string())
        .map_err(|e| format!("{}: {e}", src.display()))?;
    let status = std::process::Command::new(&py)
        .arg(&script)
        .arg(&src)
        .arg(&dst)
        .env("OMP_NUM_THREADS", "1")
        .status()
        .map_err(|e| format!("{}: {e}", py.display()))?;
    if !status.success() {
        return Err(format!(
            "{} {} failed: {status}",
            py.display(),
            script.display()
        ));
    }
    let text = std::fs::read_to_string(&dst).map_err(|e| format!("{}: {e}", dst.display()))?;
    std::fs::remove_dir_all(&dir).ok();
    let out: Vec<Value> =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", dst.display()))?;
    Ok(out
        .iter()
        .map(|v| {
            let r: Vec<f64> = serde_json::from_value(v.get("R")?.clone()).ok()?;
            let t: Vec<f64> = serde_json::from_value(v.get("t")?.clone()).ok()?;
            if r.len() != 9 || t.len() != 3 {
                return None;
            }
            let m = Matrix3::from_fn(|i, j| r[i * 3 + j]);
            let t = Vector3::new(t[0], t[1], t[2]);
            (t.norm() > 0.0).then(|| RelativePose {
                rotation: Rotation3::from_matrix(&m),
                translation: Unit::new_normalize(t),
            })
        })
        .collect())
}
