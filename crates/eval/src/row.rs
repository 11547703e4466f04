//! A row of the fidelity table and the table as Markdown.

use serde::Serialize;

/// `hits` of `total`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Count {
    /// How many met the condition.
    pub hits: usize,
    /// How many were tried.
    pub total: usize,
}

impl Count {
    /// `hits / total` (NaN for an empty count).
    pub fn rate(&self) -> f64 {
        if self.total == 0 {
            f64::NAN
        } else {
            self.hits as f64 / self.total as f64
        }
    }

    /// Adds another count.
    pub fn add(&mut self, other: Count) {
        self.hits += other.hits;
        self.total += other.total;
    }
}

/// Relative poses of a set's ground-truth pairs against the truth.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct PoseStats {
    /// Pairs with a true baseline of at least 0.2 m (the pairs counted).
    pub pairs: usize,
    /// Pairs without a pose (no model, a degeneracy outcome without one).
    pub no_pose: usize,
    /// Pairs whose pose is off by more than 5° in rotation or 10° in translation direction.
    pub wrong: usize,
    /// Median rotation error of the pairs with a pose, radians.
    pub rotation_median: Option<f64>,
    /// Median translation-direction error of the pairs with a pose, radians.
    pub direction_median: Option<f64>,
}

impl PoseStats {
    /// Pairs without a pose or with a wrong one.
    pub fn failures(&self) -> usize {
        self.no_pose + self.wrong
    }
}

/// One world or real set of the fidelity table. `None` marks a measure the row has no truth for.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Row {
    /// World or set name.
    pub name: String,
    /// Camera model of the images.
    pub camera: String,
    /// Images in the map.
    pub images: usize,
    /// Image pairs matched and verified by the build.
    pub pairs_verified: usize,
    /// Edges of the map.
    pub edges: usize,
    /// Edges between images that share no surface patch.
    pub false_links: Option<usize>,
    /// Edges between two rooms that hang the same posters.
    pub look_alike_links: Option<usize>,
    /// Near pairs (one room, < 1.5 m, seeing the same surfaces) that are linked.
    pub near_pairs: Option<Count>,
    /// Connected components of the map.
    pub components: Option<usize>,
    /// Edges with a pose (outcome Verified).
    pub posed_edges: usize,
    /// Posed edges whose heading is off by more than 0.5 rad.
    pub heading_gross: Option<usize>,
    /// Median heading error of the posed edges, radians.
    pub heading_median: Option<f64>,
    /// Edges with a baseline of at least 0.2 m without a pose or with a wrong one.
    pub edge_pose_failures: Option<Count>,
    /// The set's ground-truth pairs through topomap's verifier.
    pub gt_poses: Option<PoseStats>,
    /// The same pairs through OpenCV (SIFT, ratio test, `findEssentialMat`, `recoverPose`).
    pub opencv_poses: Option<PoseStats>,
    /// Adjusted Rand index of the automatic-k normalized cut against the rooms.
    pub ari: Option<f64>,
    /// Number of clusters of that cut.
    pub clusters: Option<usize>,
    /// Leave-one-out localization against a CDS without the image.
    pub loo_localization: Option<Count>,
    /// Leave-one-out cluster vote.
    pub loo_cluster: Option<Count>,
    /// Wall-clock seconds of the build (extraction excluded).
    pub build_seconds: f64,
}

fn pct(n: usize, d: usize) -> String {
    if d == 0 {
        "–".into()
    } else {
        format!("{:.1} %", 100.0 * n as f64 / d as f64)
    }
}

fn count(c: &Option<Count>) -> String {
    c.map_or("–".into(), |c| {
        format!("{}/{} ({})", c.hits, c.total, pct(c.hits, c.total))
    })
}

fn opt<T: std::fmt::Display>(v: &Option<T>) -> String {
    v.as_ref().map_or("–".into(), |v| v.to_string())
}

fn deg(v: Option<f64>) -> String {
    v.map_or("–".into(), |r| format!("{:.2}°", r.to_degrees()))
}

fn poses(p: &Option<PoseStats>) -> String {
    p.map_or("–".into(), |p| {
        format!(
            "{}/{} ({} none, {} wrong); rot {}, dir {}",
            p.failures(),
            p.pairs,
            p.no_pose,
            p.wrong,
            deg(p.rotation_median),
            deg(p.direction_median)
        )
    })
}

/// The table header (Markdown).
pub const HEADER: &str = "| world / set | camera | images | edges | false links | look-alike links | near pairs linked | components | heading > 0.5 rad (median) | edge pose failures | GT pairs: pose failures, median errors — topomap | — OpenCV | ARI (k) | LOO localization | LOO cluster vote | build s |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|";

impl Row {
    /// The row as one Markdown table line (see [`HEADER`]).
    pub fn markdown(&self) -> String {
        let false_links = self
            .false_links
            .map_or("–".into(), |f| format!("{f} ({})", pct(f, self.edges)));
        let heading = match self.heading_gross {
            Some(g) => format!(
                "{g}/{} ({}), {}",
                self.posed_edges,
                pct(g, self.posed_edges),
                self.heading_median
                    .map_or("–".into(), |m| format!("{m:.4} rad"))
            ),
            None => "–".into(),
        };
        let ari = match (self.ari, self.clusters) {
            (Some(a), Some(k)) => format!("{a:.3} ({k})"),
            _ => "–".into(),
        };
        format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.1} |",
            self.name,
            self.camera,
            self.images,
            self.edges,
            false_links,
            opt(&self.look_alike_links),
            count(&self.near_pairs),
            opt(&self.components),
            heading,
            count(&self.edge_pose_failures),
            poses(&self.gt_poses),
            poses(&self.opencv_poses),
            ari,
            count(&self.loo_localization),
            count(&self.loo_cluster),
            self.build_seconds
        )
    }
}

/// The whole table: header, rows, then the line on unrelated pairs.
pub fn markdown(rows: &[Row], unrelated: Option<Count>) -> String {
    let mut out = String::from(HEADER);
    for r in rows {
        out.push('\n');
        out.push_str(&r.markdown());
    }
    if let Some(u) = unrelated {
        out.push_str(&format!(
            "\n\nUnrelated pairs (images of different worlds and sets) verified: {}/{}",
            u.hits, u.total
        ));
    }
    out.push('\n');
    out
}
