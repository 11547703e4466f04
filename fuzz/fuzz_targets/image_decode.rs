//! Image decoding (PNG, JPEG, PNM, TIFF through the `image` crate) on arbitrary bytes, under small
//! limits: an error, never a panic or an allocation beyond the limits.
#![no_main]

use libfuzzer_sys::fuzz_target;
use topomap_features::image_io::{ImageLimits, decode_gray};

fuzz_target!(|data: &[u8]| {
    let limits = ImageLimits {
        max_width: 4096,
        max_height: 4096,
        max_pixels: 1 << 22,
        max_alloc_bytes: 1 << 26,
    };
    if let Ok(img) = decode_gray(data, &limits) {
        assert!(img.width() as u64 * img.height() as u64 <= limits.max_pixels);
    }
});
