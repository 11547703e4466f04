//! Feature-set decoding on arbitrary bytes: an error, never a panic; what decodes re-encodes to the
//! same bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use topomap_features::serialize::{decode, encode};

fuzz_target!(|data: &[u8]| {
    if let Ok(set) = decode(data) {
        assert_eq!(encode(&set), data, "decode → encode is not the identity");
    }
});
