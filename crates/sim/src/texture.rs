//! Procedural grey textures with mip-map pyramids, and the poster pictures.
//!
//! Everything here is a pure function of its seeds: no data files, no global state. Intensities are
//! in `[0, 1]`. A [`Texture`] stores level 0 and its box-filtered mip levels (each level halves
//! both sides, down to 1×1) and is sampled trilinearly ([`Texture::sample`]): bilinear in the two
//! levels around the requested level of detail, then linear between them (Williams, "Pyramidal
//! parametrics", SIGGRAPH 1983). Texture coordinates are level-0 texels, `(u, v)` with `u` to the
//! right and `v` down; the centre of texel `(i, j)` is `(i + 0.5, j + 0.5)`.
//!
//! Generators:
//! - [`wall_texture`]: four styles chosen by `style % 4` (plaster noise, wood panelling, brick,
//!   wallpaper), their colours and scales from the seed; tileable. [`wall_texture_of`] also makes
//!   the periodic families (bricks that all look alike, tiles) and a photographic one
//!   ([`dead_leaves`]).
//! - [`floor_texture`] (tiles or carpet; [`floor_texture_of`]: periodic tiles, chequerboard),
//!   [`ceiling_texture`] (panels with lamps); tileable.
//! - [`fixture_picture`]: the one window and the one closed door of a building, repeated along
//!   its walls.
//! - [`poster_picture`]: rich, high-contrast pictures (fractal-noise "photos", ellipses,
//!   rectangles, stripe patches, glyph-like text lines, a frame) with structure at several scales;
//!   picture `j` of poster set `s` is a function of `(plan seed, s, j)` only.
//! - [`person_texture`]: the unwrapped surface of a standing person (trousers, a patterned shirt,
//!   a head).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use topomap_traits::{Error, Result};

/// Side of the tileable wall, floor and ceiling textures, texels.
pub const SURFACE_TEXELS: usize = 256;
/// Side of a poster picture, texels.
pub const POSTER_TEXELS: usize = 256;

/// SplitMix64 finaliser: a well-mixed 64-bit hash of `x`.
pub fn mix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// A hash of three words (order matters).
pub fn hash3(a: u64, b: u64, c: u64) -> u64 {
    mix64(mix64(mix64(a) ^ b) ^ c)
}

/// A hash mapped to `[0, 1)` (the top 24 bits).
pub fn unit_hash(h: u64) -> f32 {
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// `floor(x)` without a libm call (the baseline x86-64 target has no rounding instruction);
/// exact for `|x| < 2³¹`, 0 for NaN.
#[inline]
pub fn fast_floor(x: f32) -> f32 {
    let t = x as i32 as f32;
    if t > x { t - 1.0 } else { t }
}

/// `log2(x)` to about ±0.005 for positive normal `x`, from the float's bits (a quadratic on the
/// mantissa); used for the level of detail, where that accuracy is plenty.
#[inline]
pub fn fast_log2(x: f32) -> f32 {
    let b = x.to_bits();
    let e = ((b >> 23) & 0xFF) as i32 - 127;
    let m = f32::from_bits((b & 0x007F_FFFF) | 0x3F80_0000);
    e as f32 + (-0.344_848_43 * m + 2.024_665_8) * m - 1.674_877_6
}

/// One mip level: `w × h` texels, row-major.
#[derive(Debug, Clone, PartialEq)]
struct Level {
    w: usize,
    h: usize,
    /// Level texels per level-0 texel, horizontally and vertically.
    sx: f32,
    sy: f32,
    data: Vec<f32>,
}

impl Level {
    #[inline(always)]
    fn wrap_index(&self, x: isize, y: isize, wrap: bool) -> (usize, usize) {
        let (w, h) = (self.w as isize, self.h as isize);
        let (x, y) = if wrap {
            if self.w.is_power_of_two() && self.h.is_power_of_two() {
                (x & (w - 1), y & (h - 1))
            } else {
                (x.rem_euclid(w), y.rem_euclid(h))
            }
        } else {
            (x.clamp(0, w - 1), y.clamp(0, h - 1))
        };
        (x as usize, y as usize)
    }

    #[inline(always)]
    fn at(&self, x: isize, y: isize, wrap: bool) -> f32 {
        let (x, y) = self.wrap_index(x, y, wrap);
        // In range by construction; `get` keeps it panic-free anyway.
        self.data.get(y * self.w + x).copied().unwrap_or(0.0)
    }

    /// Bilinear sample at level coordinates (texel centres at `i + 0.5`).
    #[inline(always)]
    fn bilinear(&self, u: f32, v: f32, wrap: bool) -> f32 {
        let x = u - 0.5;
        let y = v - 0.5;
        let x0 = fast_floor(x);
        let y0 = fast_floor(y);
        let fx = x - x0;
        let fy = y - y0;
        let (xi, yi) = (x0 as isize, y0 as isize);
        let (xa, ya) = self.wrap_index(xi, yi, wrap);
        let (xb, yb) = self.wrap_index(xi + 1, yi + 1, wrap);
        let g = |x: usize, y: usize| self.data.get(y * self.w + x).copied().unwrap_or(0.0);
        let a = g(xa, ya);
        let b = g(xb, ya);
        let c = g(xa, yb);
        let d = g(xb, yb);
        let top = a + (b - a) * fx;
        let bot = c + (d - c) * fx;
        top + (bot - top) * fy
    }
}

/// A grey texture with its mip-map pyramid.
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    levels: Vec<Level>,
    wrap: bool,
}

impl Texture {
    /// A texture from `width × height` row-major texels in `[0, 1]` (values are clamped), with
    /// its box-filtered pyramid. `wrap` makes it tile (walls, floors); otherwise coordinates are
    /// clamped to the edge (posters).
    ///
    /// Errors: [`InvalidParameter`](topomap_traits::ErrorKind::InvalidParameter) for an empty size
    /// or a texel count that does not match; [`NonFinite`](topomap_traits::ErrorKind::NonFinite)
    /// for a non-finite texel. Complexity O(w·h).
    pub fn new(width: usize, height: usize, texels: Vec<f32>, wrap: bool) -> Result<Texture> {
        if width == 0 || height == 0 {
            return Err(Error::invalid(format!("empty texture {width}×{height}")));
        }
        if texels.len() != width * height {
            return Err(Error::invalid(format!(
                "{width}×{height} texture needs {} texels, got {}",
                width * height,
                texels.len()
            )));
        }
        if let Some(i) = texels.iter().position(|v| !v.is_finite()) {
            return Err(Error::non_finite(format!("texel {i} is not finite")));
        }
        let data = texels.into_iter().map(|v| v.clamp(0.0, 1.0)).collect();
        let mut levels = vec![Level {
            w: width,
            h: height,
            sx: 1.0,
            sy: 1.0,
            data,
        }];
        while let Some(last) = levels.last() {
            if last.w == 1 && last.h == 1 {
                break;
            }
            let (w, h) = ((last.w / 2).max(1), (last.h / 2).max(1));
            let mut out = Vec::with_capacity(w * h);
            for y in 0..h {
                for x in 0..w {
                    let (x0, y0) = (2 * x as isize, 2 * y as isize);
                    let s = last.at(x0, y0, wrap)
                        + last.at(x0 + 1, y0, wrap)
                        + last.at(x0, y0 + 1, wrap)
                        + last.at(x0 + 1, y0 + 1, wrap);
                    out.push(0.25 * s);
                }
            }
            levels.push(Level {
                w,
                h,
                sx: w as f32 / width as f32,
                sy: h as f32 / height as f32,
                data: out,
            });
        }
        Ok(Texture { levels, wrap })
    }

    /// Width of level 0, texels.
    pub fn width(&self) -> usize {
        self.levels.first().map_or(0, |l| l.w)
    }

    /// Height of level 0, texels.
    pub fn height(&self) -> usize {
        self.levels.first().map_or(0, |l| l.h)
    }

    /// Number of mip levels (level 0 included).
    pub fn level_count(&self) -> usize {
        self.levels.len()
    }

    /// Whether the texture tiles.
    pub fn wraps(&self) -> bool {
        self.wrap
    }

    /// The texel `(x, y)` of level `level` (wrapped or clamped like sampling), or `None` for a
    /// level that does not exist.
    pub fn texel(&self, level: usize, x: isize, y: isize) -> Option<f32> {
        self.levels.get(level).map(|l| l.at(x, y, self.wrap))
    }

    /// Trilinear sample at level-0 texel coordinates `(u, v)` and level of detail `lod`
    /// (`log2` of the footprint in level-0 texels; clamped to the pyramid; non-finite is 0).
    /// Non-finite coordinates give the mean of the texture. O(1).
    #[inline(always)]
    pub fn sample(&self, u: f32, v: f32, lod: f32) -> f32 {
        let top = self.levels.len().saturating_sub(1);
        let lod = if lod.is_finite() {
            lod.clamp(0.0, top as f32)
        } else {
            0.0
        };
        if !(u.is_finite() && v.is_finite()) {
            return self.levels.last().map_or(0.0, |l| l.at(0, 0, self.wrap));
        }
        let l0 = (lod.floor() as usize).min(top);
        let f = lod - l0 as f32;
        let sample_level = |l: usize| {
            self.levels
                .get(l)
                .map_or(0.0, |lev| lev.bilinear(u * lev.sx, v * lev.sy, self.wrap))
        };
        let a = sample_level(l0);
        if f <= 1e-4 || l0 == top {
            return a;
        }
        let b = sample_level(l0 + 1);
        a + (b - a) * f
    }

    /// The mean intensity (the top level).
    pub fn mean(&self) -> f32 {
        self.levels.last().map_or(0.0, |l| l.at(0, 0, false))
    }
}

// ---------------------------------------------------------------------------------------------
// Noise
// ---------------------------------------------------------------------------------------------

/// Smoothstep-interpolated value noise on an integer lattice with the given period (in lattice
/// cells; the noise tiles with that period), at point `(x, y)` in lattice units. In `[0, 1)`.
pub fn value_noise(seed: u64, x: f32, y: f32, period: u32) -> f32 {
    let p = period.max(1) as i64;
    let xf = fast_floor(x);
    let yf = fast_floor(y);
    let (fx, fy) = (x - xf, y - yf);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let (xi, yi) = (xf as i64, yf as i64);
    let g = |i: i64, j: i64| unit_hash(hash3(seed, i.rem_euclid(p) as u64, j.rem_euclid(p) as u64));
    let a = g(xi, yi);
    let b = g(xi + 1, yi);
    let c = g(xi, yi + 1);
    let d = g(xi + 1, yi + 1);
    let top = a + (b - a) * sx;
    let bot = c + (d - c) * sx;
    top + (bot - top) * sy
}

/// Tileable fractal (fBm) noise over a `size × size` tile: `octaves` layers of [`value_noise`],
/// the first with `base_cells` cells across the tile, each next with twice the cells and
/// `persistence` times the amplitude. Normalised to about `[0, 1]`.
pub fn fbm(
    seed: u64,
    x: f32,
    y: f32,
    size: usize,
    base_cells: u32,
    octaves: u32,
    persistence: f32,
) -> f32 {
    fbm_with(seed, x, y, size, base_cells, octaves, persistence, true)
}

/// [`fbm`] (periodic) or [`fbm_free`] (no period).
#[allow(clippy::too_many_arguments)]
fn fbm_with(
    seed: u64,
    x: f32,
    y: f32,
    size: usize,
    base_cells: u32,
    octaves: u32,
    persistence: f32,
    periodic: bool,
) -> f32 {
    let mut sum = 0.0;
    let mut amp = 1.0;
    let mut norm = 0.0;
    let mut cells = base_cells.max(1);
    for o in 0..octaves.max(1) {
        let k = cells as f32 / size.max(1) as f32;
        let period = if periodic { cells } else { u32::MAX };
        sum += amp * value_noise(mix64(seed ^ u64::from(o)), x * k, y * k, period);
        norm += amp;
        amp *= persistence;
        cells = cells.saturating_mul(2);
    }
    sum / norm
}

fn clamp01(v: f32) -> f32 {
    v.clamp(0.0, 1.0)
}

/// Texels (width × height) of the wall textures: 18 m × 3 m at the default 128 texels per metre,
/// so that no wall of the office shows the same texel pattern twice.
pub const WALL_TEXELS: (usize, usize) = (2304, 384);
/// Texels (width × height) of the floor and ceiling textures: 8 m × 8 m at the default density.
pub const FLOOR_TEXELS: (usize, usize) = (1024, 1024);

/// Fractal noise like [`fbm`] with the frequencies of a `size`-texel tile but no period: the
/// pattern never repeats (used for the large surface textures).
pub fn fbm_free(
    seed: u64,
    x: f32,
    y: f32,
    size: usize,
    base_cells: u32,
    octaves: u32,
    persistence: f32,
) -> f32 {
    fbm_with(seed, x, y, size, base_cells, octaves, persistence, false)
}

/// `width × height` texels of `f` at texel centres, rows in parallel (deterministic order).
fn tile_wh(width: usize, height: usize, f: impl Fn(f32, f32) -> f32 + Sync) -> Vec<f32> {
    use rayon::prelude::*;
    (0..height)
        .into_par_iter()
        .flat_map_iter(|y| {
            let f = &f;
            (0..width).map(move |x| clamp01(f(x as f32 + 0.5, y as f32 + 0.5)))
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Surfaces
// ---------------------------------------------------------------------------------------------

/// The wall styles. [`wall_texture`] picks one of the first four by `style % 4`; the periodic and
/// photographic families are chosen by name ([`Room::wall`](crate::floorplan::Room::wall)).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum WallStyle {
    /// Painted plaster with soft noise and speckles.
    Plaster,
    /// Vertical wooden planks with grain.
    Wood,
    /// Brick courses with mortar joints, each brick its own shade.
    Brick,
    /// A repeating wallpaper motif (with variations and missing motifs).
    Wallpaper,
    /// Brick courses whose bricks all look alike (a shade variation of a few per cent): a
    /// periodic wall, on which the ratio test fails and repeated features match the wrong brick.
    PeriodicBrick,
    /// Square glazed tiles with grout, all alike: periodic in both directions.
    Tiles,
    /// A "photographic" wall: a dead-leaves picture (occluding discs with a power-law size
    /// distribution, the model of natural-image statistics of Lee, Mumford and Huang 2001) under
    /// soft shading; no repeats.
    Photo,
}

/// The floor styles. The default ([`FloorStyle::Mixed`]) picks tiles with random shades or
/// carpet from the seed.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Default,
    serde::Serialize,
    serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum FloorStyle {
    /// Tiles with random shades, or carpet (fine fractal noise), from the seed.
    #[default]
    Mixed,
    /// Identical tiles with grout lines: periodic.
    PeriodicTiles,
    /// A chequerboard of two tile shades: periodic.
    Checker,
}

/// What a [`Fixture`](crate::floorplan::Fixture) shows: the same picture for every fixture of that
/// kind in the building, like the windows and doors of a real one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FixtureKind {
    /// A window: a frame with 2 × 3 panes of a bright, slightly graded sky.
    Window,
    /// A closed door: a dark leaf with four inset panels and a handle.
    Door,
}

impl WallStyle {
    /// The style of `style` (`style % 4`).
    pub fn of(style: u32) -> WallStyle {
        match style % 4 {
            0 => WallStyle::Plaster,
            1 => WallStyle::Wood,
            2 => WallStyle::Brick,
            _ => WallStyle::Wallpaper,
        }
    }
}

/// A tileable wall texture of [`WALL_TEXELS`] for room style `style` of the plan with seed
/// `plan_seed`. The style family is `style % 4` ([`WallStyle::of`]); brightness, scale and
/// pattern details come from `hash(plan_seed, style)`. Complexity O(texels).
pub fn wall_texture(plan_seed: u64, style: u32) -> Result<Texture> {
    wall_texture_of(plan_seed, style, WallStyle::of(style))
}

/// Row, column and position inside the brick of texel `(x, y)` in a running bond of bricks
/// `bw` × `bh` texels (odd rows shifted by half a brick).
fn brick_cell(x: f32, y: f32, bw: f32, bh: f32) -> (f32, f32, f32, f32) {
    let r = (y / bh).floor();
    let off = if (r as i64) % 2 == 1 { 0.5 * bw } else { 0.0 };
    let xx = x + off;
    let c = (xx / bw).floor();
    (r, c, xx / bw - c, y / bh - r)
}

/// [`wall_texture`] of the family `family` (any [`WallStyle`]), details from
/// `hash(plan_seed, style)`.
pub fn wall_texture_of(plan_seed: u64, style: u32, family: WallStyle) -> Result<Texture> {
    let n = SURFACE_TEXELS;
    let (tw, th) = WALL_TEXELS;
    let seed = hash3(plan_seed, 0x57A1, u64::from(style));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let base: f32 = rng.random_range(0.45..0.75);
    let texels = match family {
        WallStyle::PeriodicBrick => {
            let bw = [32.0f32, 42.67, 64.0][rng.random_range(0..3usize)];
            let rows = [12u32, 16, 24][rng.random_range(0..3usize)];
            let bh = n as f32 / rows as f32;
            let bw = n as f32 / (n as f32 / bw).round();
            let mortar: f32 = rng.random_range(0.7..0.9);
            tile_wh(tw, th, |x, y| {
                let (r, c, fx, fy) = brick_cell(x, y, bw, bh);
                if fx < 2.5 / bw || fy < 2.5 / bh {
                    return mortar;
                }
                // A few per cent of shade per brick and a faint grain: bricks look alike.
                let shade = unit_hash(hash3(seed, r as u64, c as u64)) - 0.5;
                base * 0.75 + 0.04 * shade + 0.03 * (fbm_free(seed ^ 3, x, y, n, 16, 2, 0.5) - 0.5)
            })
        }
        WallStyle::Tiles => {
            let per = [8u32, 12, 16][rng.random_range(0..3usize)];
            let cell = n as f32 / per as f32;
            let grout: f32 = if base > 0.6 { base - 0.3 } else { base + 0.25 };
            tile_wh(tw, th, |x, y| {
                let (fx, fy) = ((x / cell).fract(), (y / cell).fract());
                if fx < 0.06 || fy < 0.06 {
                    return grout;
                }
                // A glaze highlight in the same corner of every tile.
                let (dx, dy) = (fx - 0.3, fy - 0.3);
                base + 0.12 * (-(dx * dx + dy * dy) * 18.0).exp()
                    + 0.015 * (unit_hash(hash3(seed, x as u64, y as u64)) - 0.5)
            })
        }
        WallStyle::Photo => dead_leaves(seed, tw, th, rng.random_range(1.5..3.0), 140.0),
        WallStyle::Plaster => {
            let amp: f32 = rng.random_range(0.10..0.2);
            tile_wh(tw, th, |x, y| {
                let s = unit_hash(hash3(seed, x as u64, y as u64));
                let speck = if s > 0.985 { -0.15 } else { 0.0 };
                base + amp * (fbm_free(seed, x, y, n, 4, 6, 0.6) - 0.5) + speck
            })
        }
        WallStyle::Wood => {
            let planks = [8u32, 10, 12, 16][rng.random_range(0..4usize)];
            let pw = n as f32 / planks as f32;
            let contrast: f32 = rng.random_range(0.15..0.3);
            tile_wh(tw, th, |x, y| {
                let k = (x / pw).floor();
                let fx = x / pw - k;
                let shade = unit_hash(hash3(seed, 7, k as u64)) - 0.5;
                let grain = value_noise(seed ^ 0xA5, x * 0.5, y * 0.03, u32::MAX);
                let rings = (x * 0.9 + 6.0 * grain + 4.0 * (y * 0.02).sin()).sin();
                let gap = if !(0.05..=0.95).contains(&fx) {
                    -0.3
                } else {
                    0.0
                };
                base + 0.25 * shade + contrast * 0.5 * rings + gap
            })
        }
        WallStyle::Brick => {
            let bw = [32.0f32, 42.67, 51.2][rng.random_range(0..3usize)];
            let rows = [16u32, 20, 24][rng.random_range(0..3usize)];
            let bh = n as f32 / rows as f32;
            let bw = n as f32 / (n as f32 / bw).round();
            let mortar: f32 = rng.random_range(0.75..0.9);
            tile_wh(tw, th, |x, y| {
                let (r, c, fx, fy) = brick_cell(x, y, bw, bh);
                if fx < 2.0 / bw || fy < 2.0 / bh {
                    return mortar + 0.05 * (unit_hash(hash3(seed, x as u64, y as u64)) - 0.5);
                }
                let shade = unit_hash(hash3(seed, r as u64, c as u64)) - 0.5;
                base * 0.8 + 0.3 * shade + 0.12 * (fbm_free(seed ^ 3, x, y, n, 16, 3, 0.5) - 0.5)
            })
        }
        WallStyle::Wallpaper => {
            let reps = [4u32, 8][rng.random_range(0..2usize)];
            let cell = n as f32 / reps as f32;
            let motif = rng.random_range(0..3u32);
            let fg = if base > 0.6 { base - 0.3 } else { base + 0.25 };
            tile_wh(tw, th, |x, y| {
                let (fx, fy) = ((x / cell).fract() - 0.5, (y / cell).fract() - 0.5);
                let stripe = if ((x / cell) * 4.0).fract() < 0.08 {
                    0.08
                } else {
                    0.0
                };
                // Each motif varies a little and a few are missing, so the paper does not repeat
                // exactly (a perfectly periodic wall defeats the ratio test and links distant
                // places).
                let id = hash3(
                    seed ^ 0x3A11,
                    fast_floor(x / cell) as u64,
                    fast_floor(y / cell) as u64,
                );
                let fg = fg + 0.2 * (unit_hash(id) - 0.5);
                let present = unit_hash(mix64(id)) > 0.15;
                let inside = present
                    && match motif {
                        0 => fx.abs() + fy.abs() < 0.3, // diamonds
                        1 => fx * fx + fy * fy < 0.06,  // dots
                        _ => (fx.abs() < 0.06) || (fy.abs() < 0.06 && fx.abs() < 0.3), // crosses
                    };
                let t = 0.03 * (fbm_free(seed, x, y, n, 8, 3, 0.5) - 0.5);
                (if inside { fg } else { base }) + stripe + t
            })
        }
    };
    Texture::new(tw, th, texels, true)
}

/// A floor texture ([`FLOOR_TEXELS`] texels, no repeats within 8 m) for room style `style`: tiles with
/// random shades and grout for even `hash`, carpet (fine fractal noise) otherwise.
pub fn floor_texture(plan_seed: u64, style: u32) -> Result<Texture> {
    floor_texture_of(plan_seed, style, FloorStyle::Mixed)
}

/// [`floor_texture`] of the family `family`; [`FloorStyle::PeriodicTiles`] and
/// [`FloorStyle::Checker`] repeat every tile (two tiles) exactly.
pub fn floor_texture_of(plan_seed: u64, style: u32, family: FloorStyle) -> Result<Texture> {
    let n = SURFACE_TEXELS;
    let (tw, th) = FLOOR_TEXELS;
    let seed = hash3(plan_seed, 0xF100, u64::from(style));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let base: f32 = rng.random_range(0.3..0.6);
    if family != FloorStyle::Mixed {
        let per = [8u32, 16][rng.random_range(0..2usize)];
        let cell = n as f32 / per as f32;
        let other = if base > 0.45 { base - 0.25 } else { base + 0.3 };
        let checker = family == FloorStyle::Checker;
        let texels = tile_wh(tw, th, |x, y| {
            let (cx, cy) = (fast_floor(x / cell) as i64, fast_floor(y / cell) as i64);
            let (fx, fy) = ((x / cell).fract(), (y / cell).fract());
            if !checker && (fx < 0.04 || fy < 0.04) {
                return base * 0.5;
            }
            let v = if checker && (cx + cy).rem_euclid(2) == 1 {
                other
            } else {
                base
            };
            v + 0.01 * (unit_hash(hash3(seed, x as u64, y as u64)) - 0.5)
        });
        return Texture::new(tw, th, texels, true);
    }
    let texels = if rng.random_bool(0.5) {
        let per = [4u32, 8][rng.random_range(0..2usize)];
        let cell = n as f32 / per as f32;
        tile_wh(tw, th, |x, y| {
            let (cx, cy) = ((x / cell).floor(), (y / cell).floor());
            let (fx, fy) = ((x / cell).fract(), (y / cell).fract());
            if fx < 0.03 || fy < 0.03 {
                return base * 0.5;
            }
            let shade = unit_hash(hash3(seed, cx as u64, cy as u64)) - 0.5;
            base + 0.2 * shade + 0.06 * (fbm_free(seed, x, y, n, 16, 3, 0.5) - 0.5)
        })
    } else {
        tile_wh(tw, th, |x, y| {
            base + 0.25 * (fbm_free(seed, x, y, n, 8, 5, 0.7) - 0.5)
                + 0.1 * (unit_hash(hash3(seed, x as u64, y as u64)) - 0.5)
        })
    };
    Texture::new(tw, th, texels, true)
}

/// A ceiling texture ([`FLOOR_TEXELS`] texels): 0.5 m panels with dark seams, a random fifth of
/// them bright lamps.
pub fn ceiling_texture(plan_seed: u64, style: u32) -> Result<Texture> {
    let n = SURFACE_TEXELS;
    let (tw, th) = FLOOR_TEXELS;
    let seed = hash3(plan_seed, 0xCE11, u64::from(style));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let base: f32 = rng.random_range(0.6..0.8);
    let cell = n as f32 / 4.0;
    let texels = tile_wh(tw, th, |x, y| {
        let (cx, cy) = ((x / cell).floor(), (y / cell).floor());
        let (fx, fy) = ((x / cell).fract(), (y / cell).fract());
        if fx < 0.03 || fy < 0.03 {
            return base * 0.55;
        }
        if unit_hash(hash3(seed ^ 0x1A, cx as u64, cy as u64)) < 0.2
            && (0.15..0.85).contains(&fx)
            && (0.15..0.85).contains(&fy)
        {
            return 1.0;
        }
        base + 0.08 * (fbm_free(seed, x, y, n, 16, 3, 0.5) - 0.5)
    });
    Texture::new(tw, th, texels, true)
}

// ---------------------------------------------------------------------------------------------
// Posters and people
// ---------------------------------------------------------------------------------------------

/// Picture `picture` of poster set `set` in the plan with seed `plan_seed`: a
/// [`POSTER_TEXELS`]² non-tiling texture. A function of `(plan_seed, set, picture)` only.
///
/// Layers: a background (fractal-noise "photo", a gradient or flat), 6–14 filled ellipses and
/// rectangles of random sizes and grey levels, a patch of stripes, 2–5 lines of glyph-like
/// "text" (random strokes on a 3×4 grid), a dark frame. Edges are anti-aliased by 2×2
/// supersampling of the drawing, then the pyramid filters it further.
pub fn poster_picture(plan_seed: u64, set: u32, picture: u32) -> Result<Texture> {
    let n = POSTER_TEXELS;
    let seed = hash3(plan_seed ^ 0x9057_E125, u64::from(set), u64::from(picture));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let ss = 2usize;
    let m = n * ss;
    let mut img = vec![0.0f32; m * m];
    let nf = m as f32;
    // Background.
    match rng.random_range(0..3u32) {
        0 => {
            // Computed at the poster's resolution, replicated to the 2×2 drawing grid.
            let cells = rng.random_range(2..5u32);
            for y in 0..n {
                for x in 0..n {
                    let v = fbm(seed, x as f32 + 0.5, y as f32 + 0.5, n, cells, 6, 0.65);
                    let v = clamp01((v - 0.5) * 2.5 + 0.5);
                    for (dy, dx) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                        img[(ss * y + dy) * m + ss * x + dx] = v;
                    }
                }
            }
        }
        1 => {
            let (a, b): (f32, f32) = (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
            let ang: f32 = rng.random_range(0.0..std::f32::consts::TAU);
            let (s, c) = ang.sin_cos();
            for y in 0..m {
                for x in 0..m {
                    let t = ((x as f32 / nf - 0.5) * c + (y as f32 / nf - 0.5) * s) + 0.5;
                    img[y * m + x] = a + (b - a) * clamp01(t);
                }
            }
        }
        _ => {
            let v: f32 = rng.random_range(0.0..1.0);
            img.iter_mut().for_each(|p| *p = v);
        }
    }
    // Shapes at several scales.
    let shapes = rng.random_range(6..15u32);
    for _ in 0..shapes {
        let cx: f32 = rng.random_range(0.0..nf);
        let cy: f32 = rng.random_range(0.0..nf);
        let scale: f32 = nf * [0.03f32, 0.06, 0.12, 0.2][rng.random_range(0..4usize)];
        let rx = scale * rng.random_range(0.5..1.5f32);
        let ry = scale * rng.random_range(0.5..1.5f32);
        let ang: f32 = rng.random_range(0.0..std::f32::consts::PI);
        let (s, c) = ang.sin_cos();
        let val: f32 = if rng.random_bool(0.5) {
            rng.random_range(0.0..0.25)
        } else {
            rng.random_range(0.75..1.0)
        };
        let ellipse = rng.random_bool(0.5);
        let r = rx.max(ry) * 1.5;
        let (x0, x1) = ((cx - r).max(0.0) as usize, ((cx + r) as usize).min(m - 1));
        let (y0, y1) = ((cy - r).max(0.0) as usize, ((cy + r) as usize).min(m - 1));
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f32 - cx, y as f32 - cy);
                let (u, v) = ((dx * c + dy * s) / rx, (-dx * s + dy * c) / ry);
                let inside = if ellipse {
                    u * u + v * v <= 1.0
                } else {
                    u.abs() <= 1.0 && v.abs() <= 1.0
                };
                if inside {
                    img[y * m + x] = val;
                }
            }
        }
    }
    // Stripes patch.
    {
        let w: f32 = nf * rng.random_range(0.15..0.35);
        let h: f32 = nf * rng.random_range(0.1..0.3);
        let x0: f32 = rng.random_range(0.0..nf - w);
        let y0: f32 = rng.random_range(0.0..nf - h);
        let period: f32 = rng.random_range(6.0..20.0);
        let ang: f32 = rng.random_range(0.0..std::f32::consts::PI);
        let (s, c) = ang.sin_cos();
        for y in y0 as usize..(y0 + h) as usize {
            for x in x0 as usize..(x0 + w) as usize {
                let t = (x as f32 * c + y as f32 * s) / period;
                img[y * m + x] = if t.fract() < 0.5 { 0.1 } else { 0.9 };
            }
        }
    }
    // Glyph text lines.
    let lines = rng.random_range(2..6u32);
    let gh: f32 = nf * rng.random_range(0.035..0.06);
    let gw = gh * 0.7;
    let ink: f32 = if rng.random_bool(0.5) { 0.05 } else { 0.95 };
    let mut ty: f32 = rng.random_range(0.05..0.3) * nf;
    for _ in 0..lines {
        let mut tx: f32 = nf * rng.random_range(0.05..0.15);
        let end = nf * rng.random_range(0.5..0.95);
        if ty + gh >= nf {
            break;
        }
        while tx + gw < end {
            let strokes: u32 = rng.random();
            let stroke_w = (gw * 0.2).max(1.0);
            // 3×4 grid of nodes; 12 possible segments (horizontal and vertical).
            for k in 0..12u32 {
                if strokes >> k & 1 == 0 {
                    continue;
                }
                let (ax, ay, bx, by) = if k < 6 {
                    let (i, j) = (k % 2, k / 2); // horizontal: row j (0..3), columns i..i+1
                    (
                        i as f32 * 0.5,
                        j as f32 / 2.0,
                        (i + 1) as f32 * 0.5,
                        j as f32 / 2.0,
                    )
                } else {
                    let kk = k - 6;
                    let (i, j) = (kk % 3, kk / 3);
                    (
                        i as f32 * 0.5,
                        j as f32 * 0.5,
                        i as f32 * 0.5,
                        (j + 1) as f32 * 0.5,
                    )
                };
                let (ax, ay, bx, by) = (tx + ax * gw, ty + ay * gh, tx + bx * gw, ty + by * gh);
                let (xa, xb) = (ax.min(bx) - stroke_w * 0.5, ax.max(bx) + stroke_w * 0.5);
                let (ya, yb) = (ay.min(by) - stroke_w * 0.5, ay.max(by) + stroke_w * 0.5);
                for y in ya.max(0.0) as usize..(yb as usize).min(m) {
                    for x in xa.max(0.0) as usize..(xb as usize).min(m) {
                        img[y * m + x] = ink;
                    }
                }
            }
            tx += gw * 1.5;
            if rng.random_bool(0.15) {
                tx += gw; // a word gap
            }
        }
        ty += gh * 1.8;
    }
    // Frame.
    let fw = (nf * 0.02) as usize;
    for y in 0..m {
        for x in 0..m {
            if x < fw || y < fw || x >= m - fw || y >= m - fw {
                img[y * m + x] = 0.08;
            }
        }
    }
    // Down-sample the 2×2 drawing.
    let mut out = vec![0.0f32; n * n];
    for y in 0..n {
        for x in 0..n {
            let mut s = 0.0;
            for dy in 0..ss {
                for dx in 0..ss {
                    s += img[(y * ss + dy) * m + x * ss + dx];
                }
            }
            out[y * n + x] = s / (ss * ss) as f32;
        }
    }
    Texture::new(n, n, out, false)
}

/// A dead-leaves picture of `width × height` texels: discs of radius `r ∈ [r_min, r_max]` texels
/// with density `∝ r⁻³` (scale invariance), uniform grey levels, dropped front to back until the
/// picture is covered (at most 400 000 discs), under a soft fractal shading. The model of natural
/// image statistics of Lee, Mumford and Huang (2001): "photographic" structure at every scale,
/// never repeating. Deterministic in `seed`. Complexity O(width · height · log(r_max / r_min)).
pub fn dead_leaves(seed: u64, width: usize, height: usize, r_min: f32, r_max: f32) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(mix64(seed ^ 0xDEAD_1EAF));
    let mut img = vec![f32::NAN; width * height];
    let mut uncovered = width * height;
    let (a, b) = (r_min.max(0.5), r_max.max(r_min.max(0.5) + 0.5));
    // Inverse CDF of p(r) ∝ r⁻³ on [a, b].
    let (ia, ib) = (1.0 / (a * a), 1.0 / (b * b));
    let mut drops = 0usize;
    while uncovered > 0 && drops < 400_000 {
        drops += 1;
        let u: f32 = rng.random();
        let r = 1.0 / (ia - u * (ia - ib)).sqrt();
        let cx: f32 = rng.random_range(-r..width as f32 + r);
        let cy: f32 = rng.random_range(-r..height as f32 + r);
        let v: f32 = rng.random_range(0.05..0.95);
        let (x0, x1) = (
            (cx - r).max(0.0) as usize,
            ((cx + r).max(0.0) as usize).min(width - 1),
        );
        let (y0, y1) = (
            (cy - r).max(0.0) as usize,
            ((cy + r).max(0.0) as usize).min(height - 1),
        );
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f32 + 0.5 - cx, y as f32 + 0.5 - cy);
                if dx * dx + dy * dy <= r * r
                    && let Some(p) = img.get_mut(y * width + x)
                    && p.is_nan()
                {
                    *p = v;
                    uncovered -= 1;
                }
            }
        }
    }
    let n = SURFACE_TEXELS;
    img.iter_mut().enumerate().for_each(|(i, p)| {
        let (x, y) = ((i % width) as f32 + 0.5, (i / width) as f32 + 0.5);
        let shade = 0.85 + 0.3 * (fbm_free(seed, x, y, n, 2, 3, 0.5) - 0.5);
        *p = clamp01(if p.is_nan() { 0.5 } else { *p } * shade);
    });
    img
}

/// The picture of fixture `kind` in the plan with seed `plan_seed` ([`POSTER_TEXELS`]², not
/// tiling): every window (door) of a building shows the same one. Complexity O(POSTER_TEXELS²).
pub fn fixture_picture(plan_seed: u64, kind: FixtureKind) -> Result<Texture> {
    let n = POSTER_TEXELS;
    let nf = n as f32;
    let seed = hash3(plan_seed ^ 0xF1C5, kind as u64, 0);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let frame: f32 = rng.random_range(0.15..0.35);
    let texels: Vec<f32> = match kind {
        FixtureKind::Window => {
            let sky: f32 = rng.random_range(0.8..0.95);
            (0..n * n)
                .map(|i| {
                    let (x, y) = ((i % n) as f32 + 0.5, (i / n) as f32 + 0.5);
                    let (fx, fy) = (x / nf, y / nf);
                    let border = 0.06;
                    let mullion = |f: f32, k: f32| ((f * k).fract() < 0.04 * k) && f > border;
                    if fx < border || fy < border || fx > 1.0 - border || fy > 1.0 - border {
                        frame
                    } else if mullion(fx, 2.0) || mullion(fy, 3.0) {
                        frame + 0.05
                    } else {
                        sky - 0.15 * fy
                            + 0.02 * (value_noise(seed, x * 0.05, y * 0.05, u32::MAX) - 0.5)
                    }
                })
                .collect()
        }
        FixtureKind::Door => {
            let leaf: f32 = rng.random_range(0.25..0.5);
            (0..n * n)
                .map(|i| {
                    let (x, y) = ((i % n) as f32 + 0.5, (i / n) as f32 + 0.5);
                    let (fx, fy) = (x / nf, y / nf);
                    let panel = |a: f32, b: f32, f: f32| f > a && f < b;
                    let inset = (panel(0.15, 0.45, fx) || panel(0.55, 0.85, fx))
                        && (panel(0.08, 0.45, fy) || panel(0.55, 0.92, fy));
                    let rim = (panel(0.13, 0.47, fx) || panel(0.53, 0.87, fx))
                        && (panel(0.06, 0.47, fy) || panel(0.53, 0.94, fy));
                    let (hx, hy) = (fx - 0.9, fy - 0.5);
                    if !(0.03..=0.97).contains(&fx) || fy < 0.02 {
                        frame
                    } else if hx * hx + 0.2 * hy * hy < 0.0009 {
                        0.9
                    } else if inset {
                        leaf + 0.08
                    } else if rim {
                        leaf - 0.12
                    } else {
                        leaf + 0.01 * (value_noise(seed, x * 0.5, y * 0.02, u32::MAX) - 0.5)
                    }
                })
                .collect()
        }
    };
    Texture::new(n, n, texels, false)
}

/// The unwrapped surface of person `seed`: 128 texels around × 256 texels from head (row 0) to
/// feet, tiling around: dark trousers on the lower 45 %, a shirt with a seeded pattern (stripes,
/// checks or plain with noise), a skin-toned face band and hair on top.
pub fn person_texture(seed: u64) -> Result<Texture> {
    let (w, h) = (128usize, 256usize);
    let s = mix64(seed ^ 0x9E50_0000);
    let mut rng = ChaCha8Rng::seed_from_u64(s);
    let trousers: f32 = rng.random_range(0.05..0.35);
    let shirt: f32 = rng.random_range(0.2..0.9);
    let shirt2: f32 = if shirt > 0.5 {
        shirt - 0.35
    } else {
        shirt + 0.35
    };
    let pattern = rng.random_range(0..3u32);
    let period: f32 = rng.random_range(6.0..16.0);
    let skin: f32 = rng.random_range(0.45..0.8);
    let hair: f32 = rng.random_range(0.05..0.5);
    let mut out = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let (xf, yf) = (x as f32, y as f32);
            let t = yf / h as f32;
            let v = if t < 0.04 {
                hair
            } else if t < 0.13 {
                // Face on the front half, hair at the back.
                if (32..96).contains(&x) { skin } else { hair }
            } else if t < 0.16 {
                skin * 0.9
            } else if t < 0.55 {
                let on = match pattern {
                    0 => (yf / period).fract() < 0.5,
                    1 => ((xf / period).floor() + (yf / period).floor()) as i64 % 2 == 0,
                    _ => value_noise(s, xf / 8.0, yf / 8.0, 16) > 0.5,
                };
                if on { shirt } else { shirt2 }
            } else {
                trousers + 0.05 * (unit_hash(hash3(s, x as u64, y as u64)) - 0.5)
            };
            out.push(v);
        }
    }
    Texture::new(w, h, out, true)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pyramid_levels_halve_down_to_one_texel_and_keep_the_mean() {
        // A power-of-two texture: every box filter step averages whole 2 × 2 blocks.
        let t = floor_texture(1, 2).unwrap();
        assert_eq!(t.level_count(), 11); // 1024² → 1
        assert_eq!(wall_texture(1, 2).unwrap().level_count(), 12); // 2304 × 384 → 1 × 1
        let (w, h) = FLOOR_TEXELS;
        let mean0 = t.levels[0].data.iter().map(|&v| f64::from(v)).sum::<f64>() / (w * h) as f64;
        assert!(
            (f64::from(t.mean()) - mean0).abs() < 1e-4,
            "{} {}",
            t.mean(),
            mean0
        );
    }

    #[test]
    fn trilinear_sample_interpolates_between_levels_and_texels() {
        let t = Texture::new(2, 2, vec![0.0, 1.0, 1.0, 0.0], false).unwrap();
        // At a texel centre, level 0.
        assert_eq!(t.sample(0.5, 0.5, 0.0), 0.0);
        assert_eq!(t.sample(1.5, 0.5, 0.0), 1.0);
        // Between the two centres.
        assert!((t.sample(1.0, 0.5, 0.0) - 0.5).abs() < 1e-6);
        // Level 1 is the mean 0.5; half-way between levels.
        assert!((t.sample(0.5, 0.5, 1.0) - 0.5).abs() < 1e-6);
        assert!((t.sample(0.5, 0.5, 0.5) - 0.25).abs() < 1e-6);
        // Bad input does not panic.
        assert!(t.sample(f32::NAN, 0.0, f32::INFINITY).is_finite());
        assert!(Texture::new(2, 2, vec![0.0; 3], false).is_err());
        assert!(Texture::new(1, 1, vec![f32::NAN], false).is_err());
    }

    #[test]
    fn fast_floor_and_log2_match_the_library_functions() {
        for &x in &[-3.5f32, -1.0, -0.2, 0.0, 0.7, 1.0, 12345.6] {
            assert_eq!(fast_floor(x), x.floor(), "{x}");
        }
        let mut x = 1e-6f32;
        while x < 1e6 {
            assert!((fast_log2(x) - x.log2()).abs() < 0.01, "{x}");
            x *= 1.37;
        }
    }

    #[test]
    fn posters_depend_only_on_seed_set_and_index() {
        let a = poster_picture(7, 1, 3).unwrap();
        let b = poster_picture(7, 1, 3).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, poster_picture(7, 1, 4).unwrap());
        assert_ne!(a, poster_picture(7, 2, 3).unwrap());
        assert_ne!(a, poster_picture(8, 1, 3).unwrap());
        // High contrast: a wide spread of intensities.
        let d = &a.levels[0].data;
        let lo = d.iter().filter(|&&v| v < 0.3).count();
        let hi = d.iter().filter(|&&v| v > 0.7).count();
        assert!(lo > 1000 && hi > 1000, "{lo} {hi}");
    }

    #[test]
    fn wall_styles_differ_wrap_and_do_not_repeat_within_a_wall() {
        let t: Vec<Texture> = (0..4).map(|s| wall_texture(2007, s).unwrap()).collect();
        let (w, h) = WALL_TEXELS;
        for i in 0..4 {
            for j in 0..i {
                assert_ne!(t[i], t[j]);
            }
            // Wrapping: sampling one texture width apart gives the same value.
            let a = t[i].sample(10.3, 20.7, 0.0);
            let b = t[i].sample(10.3 + w as f32, 20.7 - h as f32, 0.0);
            assert!((a - b).abs() < 1e-5);
            // No 2 m (256-texel) period: texels one old tile apart differ.
            let d = &t[i].levels[0].data;
            let mut diff = 0.0f32;
            for y in 0..h {
                for x in 0..w - 256 {
                    diff += (d[y * w + x] - d[y * w + x + 256]).abs();
                }
            }
            let mean = diff / (h * (w - 256)) as f32;
            assert!(
                mean > 0.02,
                "style {i}: mean difference {mean} one tile apart"
            );
        }
        assert!(floor_texture(1, 1).is_ok() && ceiling_texture(1, 1).is_ok());
        assert!(person_texture(3).is_ok());
    }
}
