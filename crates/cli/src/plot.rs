//! Map pictures as SVG (plotters' SVG backend): nodes at positions, edges, walls, clusters,
//! highlighted nodes and driven paths; and a deterministic force-directed layout for maps without
//! ground-truth positions.
//!
//! Positions are metres (or layout units) in a world frame with x east and y north; the picture
//! keeps the aspect ratio (one metre is as long across as up) and puts north at the top.

use std::path::Path;

use plotters::prelude::*;
use topomap_traits::{Error, ErrorKind, Result};

/// What to draw.
#[derive(Debug, Clone, Copy)]
pub struct Picture<'a> {
    /// Title at the top.
    pub title: &'a str,
    /// Node positions `[x, y]` (x east, y north). Non-finite positions are not drawn.
    pub positions: &'a [[f64; 2]],
    /// Edges as node index pairs (pairs outside `positions` are ignored).
    pub edges: &'a [(usize, usize)],
    /// Label of each node (colours from a palette), if any.
    pub labels: Option<&'a [u32]>,
    /// Nodes drawn larger and outlined (e.g. a CDS), if any.
    pub highlight: Option<&'a [usize]>,
    /// Wall segments `[a, b]`, drawn grey.
    pub walls: &'a [[[f64; 2]; 2]],
    /// Named polylines (driven paths), coloured, with a legend.
    pub paths: &'a [(String, Vec<[f64; 2]>)],
}

/// Largest side of the drawing area, pixels.
const PLOT_SIZE: f64 = 1000.0;
/// Margin around the drawing area, pixels.
const MARGIN: f64 = 30.0;
/// Height of the title band, pixels.
const TITLE_HEIGHT: f64 = 36.0;
/// Height of a legend row, pixels.
const LEGEND_ROW: f64 = 20.0;

/// Label colours (tab20-like).
const PALETTE: [(u8, u8, u8); 20] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
    (174, 199, 232),
    (255, 187, 120),
    (152, 223, 138),
    (255, 152, 150),
    (197, 176, 213),
    (196, 156, 148),
    (247, 182, 210),
    (199, 199, 199),
    (219, 219, 141),
    (158, 218, 229),
];

/// Path colours (strong, distinct from the grey walls).
const PATH_COLOURS: [(u8, u8, u8); 6] = [
    (214, 39, 40),
    (31, 119, 180),
    (44, 160, 44),
    (255, 127, 14),
    (148, 103, 189),
    (23, 190, 207),
];

/// The palette colour of `label`.
pub fn label_colour(label: u32) -> RGBColor {
    let (r, g, b) = PALETTE[label as usize % PALETTE.len()];
    RGBColor(r, g, b)
}

fn finite(p: &[f64; 2]) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

/// World-to-pixel transform with equal scales on both axes.
struct Frame {
    min: [f64; 2],
    scale: f64,
    /// Pixel offsets of the drawing area's lower-left corner.
    x0: f64,
    y_bottom: f64,
}

impl Frame {
    fn px(&self, p: &[f64; 2]) -> (i32, i32) {
        let x = self.x0 + (p[0] - self.min[0]) * self.scale;
        let y = self.y_bottom - (p[1] - self.min[1]) * self.scale;
        (x.round() as i32, y.round() as i32)
    }
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::new(
        ErrorKind::Io,
        format!("cannot write picture {}: {e}", path.display()),
    )
}

/// Writes `picture` as an SVG file at `path`: equal aspect ratio, walls grey, edges thin, nodes
/// coloured by label, highlighted nodes larger and outlined, paths as coloured polylines with a
/// legend below the drawing.
///
/// Written atomically ([`crate::output::write_atomic`]). Errors: `Io` naming the file when it
/// cannot be written. Never panics on odd input (non-finite
/// positions and out-of-range edges are skipped). Complexity O(nodes + edges + path points).
pub fn write_svg(path: &Path, picture: &Picture<'_>) -> Result<()> {
    // Bounds over everything drawn.
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let mut grow = |p: &[f64; 2]| {
        if finite(p) {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    };
    picture.positions.iter().for_each(&mut grow);
    for w in picture.walls {
        grow(&w[0]);
        grow(&w[1]);
    }
    for (_, pts) in picture.paths {
        pts.iter().for_each(&mut grow);
    }
    if !(lo[0] <= hi[0] && lo[1] <= hi[1]) {
        lo = [0.0, 0.0];
        hi = [1.0, 1.0];
    }
    let span = [(hi[0] - lo[0]).max(1e-9), (hi[1] - lo[1]).max(1e-9)];
    let mut scale = (PLOT_SIZE / span[0]).min(PLOT_SIZE / span[1]);
    if !scale.is_finite() || scale <= 0.0 {
        scale = 1.0;
    }
    let (plot_w, plot_h) = ((span[0] * scale).max(200.0), (span[1] * scale).max(200.0));
    let legend_h = if picture.paths.is_empty() {
        0.0
    } else {
        picture.paths.len() as f64 * LEGEND_ROW + 10.0
    };
    let width = plot_w + 2.0 * MARGIN;
    let height = TITLE_HEIGHT + plot_h + 2.0 * MARGIN + legend_h;
    // Centre the drawing when a side was widened to the minimum.
    let frame = Frame {
        min: lo,
        scale,
        x0: MARGIN + 0.5 * (plot_w - span[0] * scale),
        y_bottom: TITLE_HEIGHT + MARGIN + plot_h - 0.5 * (plot_h - span[1] * scale),
    };
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, (width.ceil() as u32, height.ceil() as u32))
            .into_drawing_area();
        draw(&root, &frame, picture, height - legend_h - MARGIN * 0.5)
            .map_err(|e| io_err(path, e))?;
        root.present().map_err(|e| io_err(path, e))?;
    }
    // Whole or not at all: a full disk or a kill never leaves half a picture.
    crate::output::write_atomic(path, text.as_bytes()).map_err(|e| io_err(path, e))
}

type DrawResult = std::result::Result<(), DrawingAreaErrorKind<std::io::Error>>;

fn draw(
    root: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    frame: &Frame,
    picture: &Picture<'_>,
    legend_top: f64,
) -> DrawResult {
    root.fill(&WHITE)?;
    root.draw(&Text::new(
        picture.title.to_string(),
        (MARGIN as i32, (TITLE_HEIGHT * 0.3) as i32),
        ("sans-serif", 20).into_font().color(&BLACK),
    ))?;
    let wall_style = ShapeStyle {
        color: RGBColor(150, 150, 150).to_rgba(),
        filled: false,
        stroke_width: 3,
    };
    for w in picture.walls {
        if finite(&w[0]) && finite(&w[1]) {
            root.draw(&PathElement::new(
                vec![frame.px(&w[0]), frame.px(&w[1])],
                wall_style,
            ))?;
        }
    }
    let pos = picture.positions;
    let edge_style = ShapeStyle {
        color: RGBColor(90, 90, 90).mix(0.45),
        filled: false,
        stroke_width: 1,
    };
    for &(a, b) in picture.edges {
        if let (Some(pa), Some(pb)) = (pos.get(a), pos.get(b))
            && finite(pa)
            && finite(pb)
        {
            root.draw(&PathElement::new(
                vec![frame.px(pa), frame.px(pb)],
                edge_style,
            ))?;
        }
    }
    for (k, (_, pts)) in picture.paths.iter().enumerate() {
        let (r, g, b) = PATH_COLOURS[k % PATH_COLOURS.len()];
        let style = ShapeStyle {
            color: RGBColor(r, g, b).to_rgba(),
            filled: false,
            stroke_width: 2,
        };
        let line: Vec<(i32, i32)> = pts
            .iter()
            .filter(|p| finite(p))
            .map(|p| frame.px(p))
            .collect();
        if line.len() >= 2 {
            root.draw(&PathElement::new(line, style))?;
        }
    }
    let mut highlighted = vec![false; pos.len()];
    for &h in picture.highlight.unwrap_or(&[]) {
        if let Some(slot) = highlighted.get_mut(h) {
            *slot = true;
        }
    }
    let small = if pos.len() > 500 { 3 } else { 4 };
    // Plain nodes first, highlighted ones on top.
    for pass in [false, true] {
        for (i, p) in pos.iter().enumerate() {
            if highlighted.get(i).copied().unwrap_or(false) != pass || !finite(p) {
                continue;
            }
            let colour = match picture.labels.and_then(|l| l.get(i)) {
                Some(&l) => label_colour(l),
                None => RGBColor(31, 119, 180),
            };
            if pass {
                root.draw(&Circle::new(frame.px(p), small + 3, colour.filled()))?;
                root.draw(&Circle::new(
                    frame.px(p),
                    small + 3,
                    ShapeStyle {
                        color: BLACK.to_rgba(),
                        filled: false,
                        stroke_width: 2,
                    },
                ))?;
            } else {
                root.draw(&Circle::new(frame.px(p), small, colour.filled()))?;
            }
        }
    }
    for (k, (name, _)) in picture.paths.iter().enumerate() {
        let (r, g, b) = PATH_COLOURS[k % PATH_COLOURS.len()];
        let y = (legend_top + k as f64 * LEGEND_ROW) as i32;
        let x = MARGIN as i32;
        root.draw(&PathElement::new(
            vec![(x, y), (x + 30, y)],
            ShapeStyle {
                color: RGBColor(r, g, b).to_rgba(),
                filled: false,
                stroke_width: 3,
            },
        ))?;
        root.draw(&Text::new(
            name.clone(),
            (x + 40, y - 7),
            ("sans-serif", 14).into_font().color(&BLACK),
        ))?;
    }
    Ok(())
}

/// A deterministic force-directed layout (Fruchterman & Reingold, 1991) of `n` nodes with `edges`
/// (out-of-range pairs and self loops ignored), for maps without ground-truth positions. Initial
/// positions come from a hash of `seed` and the node index; the iterations are sequential, so the
/// output depends only on the input. Positions lie roughly in the unit square.
///
/// Complexity O(iterations · (n² + edges)), with 300 iterations for up to 300 nodes and fewer
/// (at least 30) above.
///
/// ```ignore
/// let p = spring_layout(3, &[(0, 1), (1, 2)], 0);
/// assert_eq!(p.len(), 3);
/// ```
pub fn spring_layout(n: usize, edges: &[(usize, usize)], seed: u64) -> Vec<[f64; 2]> {
    if n == 0 {
        return Vec::new();
    }
    if n == 1 {
        return vec![[0.5, 0.5]];
    }
    let mut pos: Vec<[f64; 2]> = (0..n as u64)
        .map(|i| {
            let a = splitmix(seed ^ splitmix(2 * i + 1));
            let b = splitmix(a);
            [unit(a), unit(b)]
        })
        .collect();
    let k = (1.0 / n as f64).sqrt();
    let iterations = if n <= 300 {
        300
    } else {
        (300 * 300 / n).max(30)
    };
    let t0 = 0.1;
    let mut disp = vec![[0.0f64; 2]; n];
    for it in 0..iterations {
        disp.iter_mut().for_each(|d| *d = [0.0, 0.0]);
        for i in 0..n {
            for j in i + 1..n {
                let d = [pos[i][0] - pos[j][0], pos[i][1] - pos[j][1]];
                let dist = d[0].hypot(d[1]).max(1e-6);
                let f = k * k / dist / dist;
                disp[i][0] += d[0] * f;
                disp[i][1] += d[1] * f;
                disp[j][0] -= d[0] * f;
                disp[j][1] -= d[1] * f;
            }
        }
        for &(a, b) in edges {
            if a >= n || b >= n || a == b {
                continue;
            }
            let d = [pos[a][0] - pos[b][0], pos[a][1] - pos[b][1]];
            let dist = d[0].hypot(d[1]).max(1e-6);
            let f = dist / k;
            disp[a][0] -= d[0] * f;
            disp[a][1] -= d[1] * f;
            disp[b][0] += d[0] * f;
            disp[b][1] += d[1] * f;
        }
        let t = t0 * (1.0 - it as f64 / iterations as f64) + 1e-4;
        for (p, d) in pos.iter_mut().zip(&disp) {
            let len = d[0].hypot(d[1]);
            if len > 0.0 && len.is_finite() {
                let step = len.min(t) / len;
                p[0] += d[0] * step;
                p[1] += d[1] * step;
            }
        }
    }
    pos
}

fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

fn unit(x: u64) -> f64 {
    (x >> 11) as f64 / (1u64 << 53) as f64
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use topomap_traits::HasErrorKind;

    #[test]
    fn spring_layout_is_deterministic_and_finite() {
        let edges: Vec<(usize, usize)> = (0..19)
            .map(|i| (i, i + 1))
            .chain([(0, 40), (3, 3)])
            .collect();
        let a = spring_layout(20, &edges, 7);
        let b = spring_layout(20, &edges, 7);
        assert_eq!(a, b);
        assert!(a.iter().all(|p| p[0].is_finite() && p[1].is_finite()));
        assert_ne!(a, spring_layout(20, &edges, 8));
        assert!(spring_layout(0, &[], 0).is_empty());
    }

    #[test]
    fn spring_layout_keeps_linked_nodes_closer_than_unlinked() {
        // Two cliques joined by nothing: within-clique distances are smaller than across.
        let mut edges = Vec::new();
        for a in 0..5 {
            for b in a + 1..5 {
                edges.push((a, b));
                edges.push((a + 5, b + 5));
            }
        }
        let p = spring_layout(10, &edges, 1);
        let d = |i: usize, j: usize| (p[i][0] - p[j][0]).hypot(p[i][1] - p[j][1]);
        let within = d(0, 1).max(d(5, 6));
        let across = d(0, 5).min(d(1, 6));
        assert!(within < across, "within {within} across {across}");
    }

    #[test]
    fn write_svg_draws_everything_and_survives_odd_input() {
        let dir = std::env::temp_dir().join(format!("topomap-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("x.svg");
        let positions = [[0.0, 0.0], [1.0, 2.0], [f64::NAN, 1.0], [3.0, 1.0]];
        let labels = [0, 1, 2, 25];
        let paths = vec![(
            "run 1".to_string(),
            vec![[0.0, 0.0], [1.0, 1.0], [3.0, 1.0]],
        )];
        write_svg(
            &path,
            &Picture {
                title: "test map",
                positions: &positions,
                edges: &[(0, 1), (1, 2), (2, 9), (1, 3)],
                labels: Some(&labels[..3]),
                highlight: Some(&[1, 17]),
                walls: &[[[-1.0, -1.0], [4.0, -1.0]]],
                paths: &paths,
            },
        )
        .unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        assert!(svg.starts_with("<svg"), "{}", &svg[..40.min(svg.len())]);
        assert!(svg.contains("test map") && svg.contains("run 1"));
        assert!(svg.contains("<circle"), "nodes are drawn");
        // Equal aspect: 5 m wide, 3 m high → the width is larger than the height's drawing.
        let bad = write_svg(
            &dir.join("no/such/dir/x.svg"),
            &Picture {
                title: "",
                positions: &[],
                edges: &[],
                labels: None,
                highlight: None,
                walls: &[],
                paths: &[],
            },
        );
        assert_eq!(bad.unwrap_err().kind(), ErrorKind::Io);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
