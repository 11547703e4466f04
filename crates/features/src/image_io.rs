//! Loading images (PNG, JPEG, PGM/PPM, TIFF) through the `image` crate into
//! [`GrayImage`] (`f32` intensities in `[0, 1]`), and saving grey images
//! as 8-bit PNG.
//!
//! # Conversion to grey
//!
//! * Grey images are taken as they are; colour images are converted with the Rec. 601 luma
//!   `Y = 0.299 R + 0.587 G + 0.114 B`, the coefficients of OpenCV's `cvtColor(…, COLOR_RGB2GRAY)`,
//!   computed in `f32` from the exact channel values. Unlike OpenCV's 8-bit conversion the result is
//!   **not** rounded to an integer level (it differs from OpenCV's by at most 0.5/255).
//! * 8-bit channels are divided by 255, 16-bit channels by 65535; float channels are taken as they
//!   are and clamped to `[0, 1]` (a non-finite float sample is an error).
//! * Alpha is ignored (neither premultiplied nor composited).
//!
//! # Limits
//!
//! The header is read first and absurdly large images ([`ImageLimits`]) are rejected with
//! [`ErrorKind::InvalidParameter`] naming the size *before* any pixel data is decoded; the same limits
//! are also handed to the decoder (`image::Limits`). Decoder panics, should a third-party decoder
//! have one, are caught and reported as [`ErrorKind::CorruptData`].
//!
//! # Errors
//!
//! Every error names the path (or `<bytes>` for [`decode_gray`]):
//!
//! | failure                                   | kind                                   |
//! |-------------------------------------------|----------------------------------------|
//! | missing file                              | [`ErrorKind::NotFound`] (source: the `io::Error`) |
//! | unreadable file                           | [`ErrorKind::Io`] (source: the `io::Error`) |
//! | undecodable or truncated data             | [`ErrorKind::CorruptData`]             |
//! | unknown format                            | [`ErrorKind::Unsupported`]             |
//! | zero width or height                      | [`ErrorKind::InvalidParameter`] (a PNG decoder refuses such an IHDR: `CorruptData`) |
//! | larger than the [`ImageLimits`]           | [`ErrorKind::InvalidParameter`]        |
//! | non-finite float sample                   | [`ErrorKind::NonFinite`]               |

use std::fmt;
use std::io::{Cursor, Read};
use std::path::Path;

use image::{DynamicImage, ImageDecoder, ImageError, ImageFormat, ImageReader};
use topomap_traits::{Error, ErrorKind, GrayImage, HasErrorKind, Result};

/// Size limits for decoding; images beyond them are rejected before their pixels are decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageLimits {
    /// Largest accepted width in pixels. Default 32768.
    pub max_width: u32,
    /// Largest accepted height in pixels. Default 32768.
    pub max_height: u32,
    /// Largest accepted `width · height`. Default 2²⁸ = 268 435 456 (a 16384 × 16384 image).
    pub max_pixels: u64,
    /// Largest total allocation of a load: the file (or encoded bytes), the decoded buffer and the
    /// `f32` grey image. Also handed to the decoder as `image::Limits::max_alloc`. Default 2 GiB.
    pub max_alloc_bytes: u64,
}

impl Default for ImageLimits {
    /// 32768 × 32768 at most, 2²⁸ (≈ 268 M) pixels at most, 2 GiB of allocations at most.
    fn default() -> Self {
        ImageLimits {
            max_width: 32768,
            max_height: 32768,
            max_pixels: 1 << 28,
            max_alloc_bytes: 2 << 30,
        }
    }
}

impl ImageLimits {
    fn to_image_limits(self) -> image::Limits {
        let mut l = image::Limits::default();
        l.max_image_width = Some(self.max_width);
        l.max_image_height = Some(self.max_height);
        l.max_alloc = Some(self.max_alloc_bytes);
        l
    }
}

/// An error of this module, carrying its kind, a message naming the input and the lower-level cause.
#[derive(Debug)]
struct ImageIoError {
    kind: ErrorKind,
    message: String,
    source: Option<Box<dyn std::error::Error + Send + Sync + 'static>>,
}

impl fmt::Display for ImageIoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for ImageIoError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.source
            .as_ref()
            .map(|e| e.as_ref() as &(dyn std::error::Error + 'static))
    }
}

impl HasErrorKind for ImageIoError {
    fn kind(&self) -> ErrorKind {
        self.kind
    }
}

fn err(kind: ErrorKind, message: String) -> Error {
    Error::new(kind, message)
}

fn err_with<E>(kind: ErrorKind, message: String, source: E) -> Error
where
    E: std::error::Error + Send + Sync + 'static,
{
    Error::wrap(ImageIoError {
        kind,
        message,
        source: Some(Box::new(source)),
    })
}

/// Maps an `image` decoding error to our kinds; in-memory I/O errors (unexpected end) mean truncation.
fn map_decode_error(name: &str, e: ImageError) -> Error {
    let kind = match &e {
        ImageError::Unsupported(_) => ErrorKind::Unsupported,
        ImageError::Limits(_) => ErrorKind::InvalidParameter,
        ImageError::Decoding(_) | ImageError::IoError(_) | ImageError::Parameter(_) => {
            ErrorKind::CorruptData
        }
        ImageError::Encoding(_) => ErrorKind::CorruptData,
    };
    let what = match kind {
        ErrorKind::Unsupported => "unsupported image",
        ErrorKind::InvalidParameter => "image exceeds the decoding limits",
        _ => "corrupt or truncated image",
    };
    err_with(kind, format!("{what} {name}: {e}"), e)
}

/// Loads the image at `path` as grey with the default [`ImageLimits`].
///
/// The format is guessed from the content (not the extension). See the [module docs](self) for the
/// conversion and the errors. Complexity O(pixels).
///
/// ```no_run
/// let img = topomap_features::image_io::load_gray(std::path::Path::new("img1.pgm")).unwrap();
/// println!("{}×{}", img.width(), img.height());
/// ```
pub fn load_gray(path: &Path) -> Result<GrayImage> {
    load_gray_with(path, &ImageLimits::default())
}

/// Loads the image at `path` as grey, rejecting images beyond `limits`.
///
/// Errors: [`ErrorKind::NotFound`] when there is no such file, [`ErrorKind::Io`] when the file
/// cannot be opened or read otherwise (the `io::Error` is kept as the source), [`ErrorKind::InvalidParameter`] when the file itself is larger than
/// `limits.max_alloc_bytes`, otherwise as [`decode_gray`]; every message names the path.
pub fn load_gray_with(path: &Path, limits: &ImageLimits) -> Result<GrayImage> {
    let name = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|e| {
        err_with(
            ErrorKind::of_io(&e),
            format!("cannot open image {name}: {e}"),
            e,
        )
    })?;
    let len = file
        .metadata()
        .map_err(|e| err_with(ErrorKind::Io, format!("cannot stat image {name}: {e}"), e))?
        .len();
    if len > limits.max_alloc_bytes {
        return Err(err(
            ErrorKind::InvalidParameter,
            format!(
                "image file {name} has {len} bytes, more than the limit of {} bytes",
                limits.max_alloc_bytes
            ),
        ));
    }
    let mut bytes = Vec::with_capacity(usize::try_from(len).unwrap_or(0));
    file.take(limits.max_alloc_bytes.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| err_with(ErrorKind::Io, format!("cannot read image {name}: {e}"), e))?;
    if bytes.len() as u64 > limits.max_alloc_bytes {
        return Err(err(
            ErrorKind::InvalidParameter,
            format!(
                "image file {name} is larger than the limit of {} bytes",
                limits.max_alloc_bytes
            ),
        ));
    }
    decode_named(&bytes, limits, &name)
}

/// Decodes an encoded image (PNG, JPEG, PGM/PPM or TIFF; format guessed from the content) as grey.
///
/// Errors (messages name `<bytes>`): [`ErrorKind::Unsupported`] for an unknown format,
/// [`ErrorKind::CorruptData`] for undecodable or truncated data, [`ErrorKind::InvalidParameter`]
/// for a zero-size image or one beyond `limits` (checked from the header, before the pixels are
/// decoded), [`ErrorKind::NonFinite`] for a non-finite float sample. Never panics.
///
/// ```
/// use topomap_features::image_io::{decode_gray, ImageLimits};
/// let pgm = b"P5\n2 1\n255\n\x00\xff";
/// let img = decode_gray(pgm, &ImageLimits::default()).unwrap();
/// assert_eq!(img.pixels(), &[0.0, 1.0]);
/// ```
pub fn decode_gray(bytes: &[u8], limits: &ImageLimits) -> Result<GrayImage> {
    decode_named(bytes, limits, "<bytes>")
}

fn decode_named(bytes: &[u8], limits: &ImageLimits, name: &str) -> Result<GrayImage> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        decode_unguarded(bytes, limits, name)
    })) {
        Ok(r) => r,
        Err(_) => Err(err(
            ErrorKind::CorruptData,
            format!("corrupt image {name}: the decoder panicked"),
        )),
    }
}

fn reader<'a>(bytes: &'a [u8], name: &str) -> Result<ImageReader<Cursor<&'a [u8]>>> {
    let reader = ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| err_with(ErrorKind::Io, format!("cannot read image {name}: {e}"), e))?;
    match reader.format() {
        Some(ImageFormat::Png | ImageFormat::Jpeg | ImageFormat::Pnm | ImageFormat::Tiff) => {
            Ok(reader)
        }
        Some(f) => Err(err(
            ErrorKind::Unsupported,
            format!("image {name} is {f:?}; supported: PNG, JPEG, PGM/PPM, TIFF"),
        )),
        None => Err(err(
            ErrorKind::Unsupported,
            format!("unknown image format of {name} (supported: PNG, JPEG, PGM/PPM, TIFF)"),
        )),
    }
}

fn check_size(
    w: u32,
    h: u32,
    bytes_per_pixel: u64,
    encoded: u64,
    limits: &ImageLimits,
    name: &str,
) -> Result<()> {
    if w == 0 || h == 0 {
        return Err(err(
            ErrorKind::InvalidParameter,
            format!("image {name} is empty ({w}×{h})"),
        ));
    }
    let pixels = w as u64 * h as u64;
    // Encoded bytes + decoded buffer + f32 output.
    let alloc = pixels
        .saturating_mul(bytes_per_pixel.saturating_add(4))
        .saturating_add(encoded);
    if w > limits.max_width
        || h > limits.max_height
        || pixels > limits.max_pixels
        || alloc > limits.max_alloc_bytes
    {
        return Err(err(
            ErrorKind::InvalidParameter,
            format!(
                "image {name} is {w}×{h} ({pixels} pixels, about {alloc} bytes to decode), beyond the limits of \
                 {}×{}, {} pixels, {} bytes",
                limits.max_width, limits.max_height, limits.max_pixels, limits.max_alloc_bytes
            ),
        ));
    }
    Ok(())
}

/// Strict decoding: a file must be whole. The decoders fill what a truncated file lacks (a JPEG
/// cut after its header decodes to a grey image with features), so the end of the data is
/// checked first: a JPEG needs an end-of-image marker after its last scan (entropy-coded data
/// cannot contain one: its `0xFF` bytes are stuffed), a PNG its `IEND` chunk.
fn check_whole(bytes: &[u8], format: Option<ImageFormat>, name: &str) -> Result<()> {
    let find_last = |pat: &[u8]| bytes.windows(pat.len()).rposition(|w| w == pat);
    let truncated = |what: &str| {
        Err(err(
            ErrorKind::CorruptData,
            format!("image {name} is truncated or damaged: {what}; a partial image is not used"),
        ))
    };
    match format {
        Some(ImageFormat::Jpeg) => {
            let Some(sos) = find_last(&[0xFF, 0xDA]) else {
                return truncated("no JPEG scan");
            };
            let tail = bytes.get(sos..).unwrap_or_default();
            if !tail.windows(2).any(|w| w == [0xFF, 0xD9]) {
                return truncated("no JPEG end-of-image marker after the last scan");
            }
            Ok(())
        }
        Some(ImageFormat::Png) => {
            // The IEND chunk: type, then its CRC (4 bytes); trailing bytes after it are allowed.
            if find_last(b"IEND").is_none() {
                return truncated("no PNG IEND chunk");
            }
            check_png_palette(bytes, name)
        }
        _ => Ok(()),
    }
}

/// A PNG's `PLTE` chunk must hold 1–256 RGB entries (a length that is a multiple of 3, at most
/// 768; PNG specification, 11.2.3). The png crate (0.18.1) panics on other lengths
/// (image-rs/image-png#694); the panic is caught, but the file is refused here first with the
/// reason. Walks the chunk list from the signature up to `IEND` or the first chunk that does not
/// fit (the decoder reports those).
fn check_png_palette(bytes: &[u8], name: &str) -> Result<()> {
    let mut pos = 8usize;
    while let Some(head) = bytes.get(pos..pos + 8) {
        let len = u32::from_be_bytes([head[0], head[1], head[2], head[3]]) as usize;
        let kind = &head[4..8];
        if kind == b"PLTE" && (len == 0 || !len.is_multiple_of(3) || len > 768) {
            return Err(err(
                ErrorKind::CorruptData,
                format!(
                    "image {name} is damaged: its PNG palette has {len} bytes, not 1–256 RGB                      entries (a multiple of 3 up to 768)"
                ),
            ));
        }
        if kind == b"IEND" {
            break;
        }
        let Some(next) = pos.checked_add(12).and_then(|p| p.checked_add(len)) else {
            break;
        };
        pos = next;
    }
    Ok(())
}

fn decode_unguarded(bytes: &[u8], limits: &ImageLimits, name: &str) -> Result<GrayImage> {
    // Pass 1: the header only (no limits on width/height, so that our own check names the size).
    let mut header = reader(bytes, name)?;
    check_whole(bytes, header.format(), name)?;
    let mut header_limits = image::Limits::default();
    header_limits.max_alloc = Some(limits.max_alloc_bytes);
    header.limits(header_limits);
    let decoder = header
        .into_decoder()
        .map_err(|e| map_decode_error(name, e))?;
    let (w, h) = decoder.dimensions();
    let bpp = decoder.color_type().bytes_per_pixel() as u64;
    check_size(w, h, bpp, bytes.len() as u64, limits, name)?;
    drop(decoder);

    // Pass 2: decode with the limits handed to the decoder as well.
    let mut full = reader(bytes, name)?;
    full.limits(limits.to_image_limits());
    let decoder = full.into_decoder().map_err(|e| map_decode_error(name, e))?;
    if decoder.dimensions() != (w, h) {
        return Err(err(
            ErrorKind::CorruptData,
            format!("image {name}: inconsistent header"),
        ));
    }
    let img = DynamicImage::from_decoder(decoder).map_err(|e| map_decode_error(name, e))?;
    to_gray(&img).map_err(|e| err(e.kind(), format!("image {name}: {}", e.message())))
}

/// Rec. 601 luma of exact channel values, in channel units.
#[inline]
fn luma(r: f32, g: f32, b: f32) -> f32 {
    0.299 * r + 0.587 * g + 0.114 * b
}

/// Converts a decoded image to grey `f32` in `[0, 1]`: Rec. 601 luma `0.299 R + 0.587 G + 0.114 B`
/// for colour, 8-bit / 255, 16-bit / 65535, float clamped to `[0, 1]`, alpha ignored.
///
/// Errors: [`ErrorKind::InvalidParameter`] for a zero-size image, [`ErrorKind::NonFinite`] for a
/// non-finite float sample. Complexity O(pixels).
///
/// ```
/// use image::{DynamicImage, Rgb, RgbImage};
/// let rgb = DynamicImage::ImageRgb8(RgbImage::from_pixel(1, 1, Rgb([255, 0, 0])));
/// let g = topomap_features::image_io::to_gray(&rgb).unwrap();
/// assert!((g.pixels()[0] - 0.299).abs() < 1e-6);
/// ```
pub fn to_gray(image: &DynamicImage) -> Result<GrayImage> {
    let (w, h) = (image.width(), image.height());
    if w == 0 || h == 0 {
        return Err(Error::invalid(format!("empty image {w}×{h}")));
    }
    const S8: f32 = 255.0;
    const S16: f32 = 65535.0;
    let clamp = |v: f32| v.clamp(0.0, 1.0);
    let pixels: Vec<f32> = match image {
        DynamicImage::ImageLuma8(b) => b.as_raw().iter().map(|&v| v as f32 / S8).collect(),
        DynamicImage::ImageLumaA8(b) => b.pixels().map(|p| p.0[0] as f32 / S8).collect(),
        DynamicImage::ImageLuma16(b) => b.as_raw().iter().map(|&v| v as f32 / S16).collect(),
        DynamicImage::ImageLumaA16(b) => b.pixels().map(|p| p.0[0] as f32 / S16).collect(),
        DynamicImage::ImageRgb8(b) => b
            .pixels()
            .map(|p| clamp(luma(p.0[0] as f32, p.0[1] as f32, p.0[2] as f32) / S8))
            .collect(),
        DynamicImage::ImageRgba8(b) => b
            .pixels()
            .map(|p| clamp(luma(p.0[0] as f32, p.0[1] as f32, p.0[2] as f32) / S8))
            .collect(),
        DynamicImage::ImageRgb16(b) => b
            .pixels()
            .map(|p| clamp(luma(p.0[0] as f32, p.0[1] as f32, p.0[2] as f32) / S16))
            .collect(),
        DynamicImage::ImageRgba16(b) => b
            .pixels()
            .map(|p| clamp(luma(p.0[0] as f32, p.0[1] as f32, p.0[2] as f32) / S16))
            .collect(),
        DynamicImage::ImageRgb32F(b) => b.pixels().map(|p| luma(p.0[0], p.0[1], p.0[2])).collect(),
        DynamicImage::ImageRgba32F(b) => b.pixels().map(|p| luma(p.0[0], p.0[1], p.0[2])).collect(),
        other => other
            .to_rgb32f()
            .pixels()
            .map(|p| luma(p.0[0], p.0[1], p.0[2]))
            .collect(),
    };
    if let Some(i) = pixels.iter().position(|v| !v.is_finite()) {
        return Err(Error::non_finite(format!(
            "pixel {i} (column {}, row {}) is not finite",
            i as u64 % w as u64,
            i as u64 / w as u64
        )));
    }
    let pixels = pixels.into_iter().map(clamp).collect();
    GrayImage::new(w, h, pixels)
}

/// Saves `image` as an 8-bit grey PNG: each intensity is clamped to `[0, 1]`, scaled by 255 and
/// rounded to the nearest level.
///
/// Errors: [`ErrorKind::Io`] naming the path when the file cannot be created or written.
///
/// ```no_run
/// use topomap_traits::GrayImage;
/// let img = GrayImage::new(2, 1, vec![0.0, 1.0]).unwrap();
/// topomap_features::image_io::save_gray_png(&img, std::path::Path::new("out.png")).unwrap();
/// ```
pub fn save_gray_png(image: &GrayImage, path: &Path) -> Result<()> {
    let name = path.display().to_string();
    let buf: Vec<u8> = image
        .pixels()
        .iter()
        .map(|&v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
        .collect();
    let Some(img) = image::GrayImage::from_raw(image.width(), image.height(), buf) else {
        return Err(Error::invalid(format!(
            "cannot save {name}: pixel count does not match {}×{}",
            image.width(),
            image.height()
        )));
    };
    img.save_with_format(path, ImageFormat::Png)
        .map_err(|e| match e {
            ImageError::IoError(io) => err_with(
                ErrorKind::Io,
                format!("cannot write image {name}: {io}"),
                io,
            ),
            other => err_with(
                ErrorKind::Io,
                format!("cannot encode image {name}: {other}"),
                other,
            ),
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{ImageBuffer, Luma, Rgb};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::path::PathBuf;

    /// A unique temporary directory, removed on drop.
    struct TempDir(PathBuf);
    impl TempDir {
        fn new(tag: &str) -> Self {
            use std::sync::atomic::{AtomicU32, Ordering};
            static N: AtomicU32 = AtomicU32::new(0);
            let p = std::env::temp_dir().join(format!(
                "topomap-image-io-{tag}-{}-{}",
                std::process::id(),
                N.fetch_add(1, Ordering::Relaxed)
            ));
            std::fs::create_dir_all(&p).unwrap();
            TempDir(p)
        }
        fn path(&self, f: &str) -> PathBuf {
            self.0.join(f)
        }
    }
    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn gradient8(w: u32, h: u32) -> ImageBuffer<Luma<u8>, Vec<u8>> {
        ImageBuffer::from_fn(w, h, |x, y| Luma([((x * 7 + y * 13) % 256) as u8]))
    }

    fn rgb8(w: u32, h: u32) -> ImageBuffer<Rgb<u8>, Vec<u8>> {
        ImageBuffer::from_fn(w, h, |x, y| {
            Rgb([
                (x * 9 % 256) as u8,
                (y * 5 % 256) as u8,
                ((x + y) * 3 % 256) as u8,
            ])
        })
    }

    fn expected_rgb8(img: &ImageBuffer<Rgb<u8>, Vec<u8>>) -> Vec<f32> {
        img.pixels()
            .map(|p| {
                (0.299 * p.0[0] as f32 + 0.587 * p.0[1] as f32 + 0.114 * p.0[2] as f32) / 255.0
            })
            .collect()
    }

    /// Binary PGM (P5) or PPM (P6), 8- or 16-bit (big-endian samples), written by hand.
    fn pnm(img: &DynamicImage) -> Vec<u8> {
        let (magic, max, samples): (&str, u32, Vec<u16>) = match img {
            DynamicImage::ImageLuma8(b) => {
                ("P5", 255, b.as_raw().iter().map(|&v| v as u16).collect())
            }
            DynamicImage::ImageRgb8(b) => {
                ("P6", 255, b.as_raw().iter().map(|&v| v as u16).collect())
            }
            DynamicImage::ImageLuma16(b) => ("P5", 65535, b.as_raw().clone()),
            DynamicImage::ImageRgb16(b) => ("P6", 65535, b.as_raw().clone()),
            _ => unreachable!(),
        };
        let mut out = format!("{magic}\n{} {}\n{max}\n", img.width(), img.height()).into_bytes();
        for v in samples {
            if max == 255 {
                out.push(v as u8);
            } else {
                out.extend_from_slice(&v.to_be_bytes());
            }
        }
        out
    }

    fn assert_close(got: &[f32], want: &[f32], tol: f32) {
        assert_eq!(got.len(), want.len());
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!((g - w).abs() <= tol, "pixel {i}: {g} vs {w}");
        }
    }

    #[test]
    fn lossless_formats_round_trip_grey_rgb_and_16_bit() {
        let dir = TempDir::new("lossless");
        let g8 = DynamicImage::ImageLuma8(gradient8(37, 23));
        let c8 = DynamicImage::ImageRgb8(rgb8(37, 23));
        let g16 = DynamicImage::ImageLuma16(ImageBuffer::from_fn(37, 23, |x, y| {
            Luma([(x * 1777 + y * 2311) as u16])
        }));
        let c16 = DynamicImage::ImageRgb16(ImageBuffer::from_fn(37, 23, |x, y| {
            Rgb([(x * 1500) as u16, (y * 2800) as u16, 65535 - (x * y) as u16])
        }));
        let want_g8: Vec<f32> = gradient8(37, 23)
            .as_raw()
            .iter()
            .map(|&v| v as f32 / 255.0)
            .collect();
        let want_c8 = expected_rgb8(&rgb8(37, 23));
        let want_g16: Vec<f32> = g16
            .as_luma16()
            .unwrap()
            .as_raw()
            .iter()
            .map(|&v| v as f32 / 65535.0)
            .collect();
        let want_c16: Vec<f32> = c16
            .as_rgb16()
            .unwrap()
            .pixels()
            .map(|p| {
                (0.299 * p.0[0] as f32 + 0.587 * p.0[1] as f32 + 0.114 * p.0[2] as f32) / 65535.0
            })
            .collect();
        let cases: [(&DynamicImage, &Vec<f32>); 4] = [
            (&g8, &want_g8),
            (&c8, &want_c8),
            (&g16, &want_g16),
            (&c16, &want_c16),
        ];
        for (k, (img, want)) in cases.iter().enumerate() {
            for fmt in [ImageFormat::Png, ImageFormat::Tiff] {
                let p = dir.path(&format!("img{k}.{}", fmt.extensions_str()[0]));
                img.save_with_format(&p, fmt).unwrap();
                let got = load_gray(&p).unwrap();
                assert_eq!((got.width(), got.height()), (37, 23));
                assert_close(got.pixels(), want, 1e-6);
            }
            let p = dir.path(&format!("img{k}.pnm"));
            std::fs::write(&p, pnm(img)).unwrap();
            let got = load_gray(&p).unwrap();
            assert_close(got.pixels(), want, 1e-6);
        }
    }

    #[test]
    fn jpeg_round_trips_approximately() {
        let dir = TempDir::new("jpeg");
        // Smooth content so that JPEG at quality 100 stays within a few levels.
        let smooth = ImageBuffer::from_fn(64, 48, |x, y| Luma([(x * 2 + y) as u8 + 40]));
        let p = dir.path("g.jpg");
        DynamicImage::ImageLuma8(smooth.clone())
            .save_with_format(&p, ImageFormat::Jpeg)
            .unwrap();
        let got = load_gray(&p).unwrap();
        let want: Vec<f32> = smooth.as_raw().iter().map(|&v| v as f32 / 255.0).collect();
        assert_close(got.pixels(), &want, 6.0 / 255.0);
        let flat = ImageBuffer::from_pixel(32, 16, Rgb([200u8, 100, 50]));
        let p = dir.path("c.jpg");
        DynamicImage::ImageRgb8(flat)
            .save_with_format(&p, ImageFormat::Jpeg)
            .unwrap();
        let got = load_gray(&p).unwrap();
        assert_eq!((got.width(), got.height()), (32, 16));
        assert_close(got.pixels(), &[124.2 / 255.0; 512], 4.0 / 255.0);
    }

    #[test]
    fn luma_formula_on_known_colours() {
        let px = [
            [200u8, 100, 50],
            [255, 0, 0],
            [0, 255, 0],
            [0, 0, 255],
            [255, 255, 255],
        ];
        let want = [124.2 / 255.0, 0.299, 0.587, 0.114, 1.0];
        let img = ImageBuffer::from_fn(5, 1, |x, _| Rgb(px[x as usize]));
        let g = to_gray(&DynamicImage::ImageRgb8(img.clone())).unwrap();
        assert_close(g.pixels(), &want, 1e-6);
        // Alpha is ignored.
        let rgba = DynamicImage::ImageRgb8(img).to_rgba8();
        let mut rgba = rgba;
        for p in rgba.pixels_mut() {
            p.0[3] = 17;
        }
        let g = to_gray(&DynamicImage::ImageRgba8(rgba)).unwrap();
        assert_close(g.pixels(), &want, 1e-6);
        // Float: clamped to [0, 1]; NaN is an error.
        let f = DynamicImage::ImageRgb32F(ImageBuffer::from_fn(2, 1, |x, _| {
            if x == 0 {
                Rgb([2.0f32, 2.0, 2.0])
            } else {
                Rgb([-1.0, -1.0, -1.0])
            }
        }));
        let g = to_gray(&f).unwrap();
        assert_close(g.pixels(), &[1.0, 0.0], 0.0);
        let nan =
            DynamicImage::ImageRgb32F(ImageBuffer::from_pixel(1, 1, Rgb([f32::NAN, 0.0, 0.0])));
        assert_eq!(to_gray(&nan).unwrap_err().kind(), ErrorKind::NonFinite);
    }

    #[test]
    fn truncated_png_is_corrupt() {
        let mut png = Vec::new();
        DynamicImage::ImageRgb8(rgb8(40, 30))
            .write_to(&mut Cursor::new(&mut png), ImageFormat::Png)
            .unwrap();
        // Every cut after the 8-byte signature (shorter is an unknown format), down to a lost
        // IEND trailer: strict decoding uses whole files only.
        for cut in (8..png.len() - 4)
            .step_by(7)
            .chain([png.len() - 12, png.len() - 5])
        {
            let e = decode_gray(&png[..cut], &ImageLimits::default()).unwrap_err();
            assert_eq!(e.kind(), ErrorKind::CorruptData, "cut at {cut}: {e}");
            assert!(e.message().contains("<bytes>"), "{e}");
        }
        let mut flipped = png.clone();
        let mid = flipped.len() / 2;
        flipped[mid] ^= 0x55;
        assert!(decode_gray(&flipped, &ImageLimits::default()).is_err());
    }

    #[test]
    fn truncated_jpeg_is_corrupt_never_partly_used() {
        // A textured image, so that the scan is long.
        let img = image::GrayImage::from_fn(160, 120, |x, y| {
            image::Luma([((x * 7 + y * 13) ^ (x * y)) as u8])
        });
        let mut jpg = Vec::new();
        DynamicImage::ImageLuma8(img)
            .write_to(&mut Cursor::new(&mut jpg), ImageFormat::Jpeg)
            .unwrap();
        let whole = decode_gray(&jpg, &ImageLimits::default()).unwrap();
        assert_eq!((whole.width(), whole.height()), (160, 120));
        let mut cuts: Vec<usize> = (4..jpg.len() - 1).step_by(97).collect();
        cuts.extend([jpg.len() / 2, jpg.len() - 2, jpg.len() - 1]);
        for cut in cuts {
            let e = decode_gray(&jpg[..cut], &ImageLimits::default())
                .map(|g| (g.width(), g.height()))
                .unwrap_err();
            assert_eq!(
                e.kind(),
                ErrorKind::CorruptData,
                "cut at {cut} of {}: {e}",
                jpg.len()
            );
        }
        // Bytes after the end-of-image marker (camera trailers) are allowed.
        let mut trailer = jpg.clone();
        trailer.extend_from_slice(b"trailing vendor data");
        assert!(decode_gray(&trailer, &ImageLimits::default()).is_ok());
    }

    #[test]
    fn random_bytes_give_errors_not_panics() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let sigs: [&[u8]; 6] = [
            b"\x89PNG\r\n\x1a\n",
            b"\xff\xd8\xff",
            b"P5\n",
            b"P6 3 3 255\n",
            b"II*\x00",
            b"MM\x00*",
        ];
        for i in 0..600 {
            let len = rng.random_range(0..300);
            let mut b = vec![0u8; len];
            rng.fill(&mut b[..]);
            if i % 2 == 0 {
                let s = sigs[i / 2 % sigs.len()];
                b.splice(0..0, s.iter().copied());
            }
            let r = decode_gray(&b, &ImageLimits::default());
            if i % 2 == 1 {
                assert!(r.is_err());
            }
        }
        let e = decode_gray(b"hello, world", &ImageLimits::default()).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Unsupported);
        assert_eq!(
            decode_gray(&[], &ImageLimits::default())
                .unwrap_err()
                .kind(),
            ErrorKind::Unsupported
        );
    }

    fn chunk(v: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
        v.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        v.extend_from_slice(&body);
        v.extend_from_slice(&crc32fast::hash(&body).to_be_bytes());
    }

    /// A valid PNG signature and IHDR chunk claiming `w × h` (8-bit grey), then an IDAT with a tiny
    /// zlib stream (two zero bytes: much less than the claimed image) and IEND.
    fn png_header(w: u32, h: u32) -> Vec<u8> {
        let mut v = b"\x89PNG\r\n\x1a\n".to_vec();
        let mut ihdr = w.to_be_bytes().to_vec();
        ihdr.extend_from_slice(&h.to_be_bytes());
        ihdr.extend_from_slice(&[8, 0, 0, 0, 0]);
        chunk(&mut v, b"IHDR", &ihdr);
        // zlib header 78 01, stored final block of 2 bytes, Adler-32 of [0, 0] = 0x00020001.
        chunk(
            &mut v,
            b"IDAT",
            &[
                0x78, 0x01, 0x01, 0x02, 0x00, 0xfd, 0xff, 0, 0, 0x00, 0x02, 0x00, 0x01,
            ],
        );
        chunk(&mut v, b"IEND", &[]);
        v
    }

    /// A 1×1 8-bit paletted PNG with a `PLTE` chunk of `palette` bytes.
    fn paletted_png(palette: &[u8]) -> Vec<u8> {
        let mut v = b"\x89PNG\r\n\x1a\n".to_vec();
        chunk(&mut v, b"IHDR", &[0, 0, 0, 1, 0, 0, 0, 1, 8, 3, 0, 0, 0]);
        chunk(&mut v, b"PLTE", palette);
        // One row: filter byte 0, palette index 0 (a stored zlib block, as in `png_header`).
        chunk(
            &mut v,
            b"IDAT",
            &[
                0x78, 0x01, 0x01, 0x02, 0x00, 0xfd, 0xff, 0, 0, 0x00, 0x02, 0x00, 0x01,
            ],
        );
        chunk(&mut v, b"IEND", &[]);
        v
    }

    #[test]
    fn a_png_palette_of_a_wrong_length_is_refused_before_the_decoder_panics() {
        // Found by the image_decode fuzz target: png 0.18.1 panics on a PLTE of 4 bytes.
        let good = decode_gray(&paletted_png(&[255, 0, 0]), &ImageLimits::default()).unwrap();
        assert_eq!((good.width(), good.height()), (1, 1));
        for len in [0usize, 1, 4, 5, 769, 771] {
            let e = decode_gray(&paletted_png(&vec![7; len]), &ImageLimits::default()).unwrap_err();
            assert_eq!(e.kind(), ErrorKind::CorruptData, "{len}: {e}");
            assert!(
                e.message().contains(&format!("palette has {len} bytes")),
                "{e}"
            );
        }
    }

    #[test]
    fn huge_png_header_is_rejected_before_decoding() {
        // 10^10 pixels: decoding would need 10 GB (u8) + 40 GB (f32); the header check refuses first.
        let e = decode_gray(&png_header(100_000, 100_000), &ImageLimits::default()).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidParameter, "{e}");
        assert!(e.message().contains("100000×100000"), "{e}");
        // Tighter custom limits also apply, each on its own.
        let small = ImageLimits {
            max_width: 100,
            ..ImageLimits::default()
        };
        let e = decode_gray(&png_header(101, 10), &small).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidParameter);
        let few = ImageLimits {
            max_pixels: 99,
            ..ImageLimits::default()
        };
        assert_eq!(
            decode_gray(&png_header(10, 10), &few).unwrap_err().kind(),
            ErrorKind::InvalidParameter
        );
        let tiny_alloc = ImageLimits {
            max_alloc_bytes: 1000,
            ..ImageLimits::default()
        };
        assert_eq!(
            decode_gray(&png_header(20, 20), &tiny_alloc)
                .unwrap_err()
                .kind(),
            ErrorKind::InvalidParameter
        );
        // Within the limits, the header-only PNG is merely truncated.
        assert_eq!(
            decode_gray(&png_header(10, 10), &ImageLimits::default())
                .unwrap_err()
                .kind(),
            ErrorKind::CorruptData
        );
    }

    #[test]
    fn huge_pgm_header_is_rejected_before_decoding() {
        let e =
            decode_gray(b"P5\n100000 100000\n255\n\x00\x00", &ImageLimits::default()).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidParameter, "{e}");
        assert!(e.message().contains("100000×100000"), "{e}");
    }

    /// A little-endian baseline TIFF whose IFD claims `w × h` 8-bit grey with one tiny strip.
    fn tiff_header(w: u32, h: u32) -> Vec<u8> {
        let mut v = b"II*\x00".to_vec();
        v.extend_from_slice(&8u32.to_le_bytes());
        let entries: [(u16, u16, u32); 8] = [
            (256, 4, w),   // ImageWidth, LONG
            (257, 4, h),   // ImageLength, LONG
            (258, 3, 8),   // BitsPerSample, SHORT
            (259, 3, 1),   // Compression: none
            (262, 3, 1),   // Photometric: black is zero
            (273, 4, 200), // StripOffsets
            (278, 4, h),   // RowsPerStrip
            (279, 4, 4),   // StripByteCounts
        ];
        v.extend_from_slice(&(entries.len() as u16).to_le_bytes());
        for (tag, typ, val) in entries {
            v.extend_from_slice(&tag.to_le_bytes());
            v.extend_from_slice(&typ.to_le_bytes());
            v.extend_from_slice(&1u32.to_le_bytes());
            if typ == 3 {
                v.extend_from_slice(&(val as u16).to_le_bytes());
                v.extend_from_slice(&[0, 0]);
            } else {
                v.extend_from_slice(&val.to_le_bytes());
            }
        }
        v.extend_from_slice(&0u32.to_le_bytes());
        v.resize(204, 0);
        v
    }

    #[test]
    fn huge_tiff_header_is_rejected_before_decoding() {
        let e = decode_gray(&tiff_header(100_000, 100_000), &ImageLimits::default()).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidParameter, "{e}");
        assert!(e.message().contains("100000×100000"), "{e}");
        // The same header at a sane size decodes (2×2 from the 4-byte strip).
        let img = decode_gray(&tiff_header(2, 2), &ImageLimits::default()).unwrap();
        assert_eq!((img.width(), img.height()), (2, 2));
    }

    #[test]
    fn zero_size_is_an_error() {
        for bytes in [&b"P5\n0 0\n255\n"[..], b"P5\n0 5\n255\n", b"P6\n7 0\n255\n"] {
            let e = decode_gray(bytes, &ImageLimits::default()).unwrap_err();
            assert_eq!(e.kind(), ErrorKind::InvalidParameter, "{e}");
            assert!(e.message().contains("empty"), "{e}");
        }
        // The PNG decoder itself refuses a zero dimension in IHDR (a malformed header).
        let e = decode_gray(&png_header(0, 5), &ImageLimits::default()).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::CorruptData, "{e}");
        let empty = DynamicImage::ImageLuma8(ImageBuffer::new(0, 3));
        assert_eq!(
            to_gray(&empty).unwrap_err().kind(),
            ErrorKind::InvalidParameter
        );
    }

    #[test]
    fn missing_file_is_not_found_with_source_and_path() {
        let p = std::env::temp_dir().join("topomap-image-io-definitely-missing-7f3a.png");
        let e = load_gray(&p).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::NotFound);
        assert!(e.message().contains("definitely-missing"), "{e}");
        let mut src = std::error::Error::source(&e);
        let mut found = false;
        while let Some(s) = src {
            found |= s.downcast_ref::<std::io::Error>().is_some();
            src = s.source();
        }
        assert!(found, "io::Error kept as source");
        // A directory is not a readable image file either.
        let dir = TempDir::new("dir");
        let e = load_gray(&dir.0).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Io, "{e}");
    }

    #[test]
    fn file_errors_name_the_path() {
        let dir = TempDir::new("names");
        let p = dir.path("garbage.png");
        std::fs::write(&p, b"\x89PNG\r\n\x1a\nnot really").unwrap();
        let e = load_gray(&p).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::CorruptData);
        assert!(e.message().contains("garbage.png"), "{e}");
        let p = dir.path("text.png");
        std::fs::write(&p, b"just text").unwrap();
        let e = load_gray(&p).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Unsupported);
        assert!(e.message().contains("text.png"), "{e}");
    }

    #[test]
    fn save_gray_png_round_trips_8_bit_levels() {
        let dir = TempDir::new("save");
        let px: Vec<f32> = (0..60)
            .map(|i| i as f32 / 59.0)
            .chain([-0.5, 1.5])
            .collect();
        let img = GrayImage::new(31, 2, px.clone()).unwrap();
        let p = dir.path("out.png");
        save_gray_png(&img, &p).unwrap();
        let back = load_gray(&p).unwrap();
        let want: Vec<f32> = px
            .iter()
            .map(|v| (v.clamp(0.0, 1.0) * 255.0).round() / 255.0)
            .collect();
        assert_close(back.pixels(), &want, 1e-7);
        let bad = dir.path("no-such-dir").join("x.png");
        let e = save_gray_png(&img, &bad).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Io);
        assert!(e.message().contains("no-such-dir"), "{e}");
    }

    #[test]
    fn oxford_boat_img1_is_850_by_680() {
        let p = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data"))
            .join("oxford_affine_boat/img1.pgm");
        if !p.exists() {
            eprintln!("skipping: {} absent", p.display());
            return;
        }
        let img = load_gray(&p).unwrap();
        assert_eq!((img.width(), img.height()), (850, 680));
        assert!(img.pixels().iter().all(|v| (0.0..=1.0).contains(v)));
        let mean = img.pixels().iter().sum::<f32>() / img.pixels().len() as f32;
        assert!(mean > 0.1 && mean < 0.9, "mean {mean}");
    }
}
