//! What `image.sha256` of a scene result means, and the limits on the frames the agent sends
//! beside a run (`PUT /api/v1/images/{sha256}`).
//!
//! The hash covers the frame's **pixels**, not a file: the RGBA8 bytes of the frame at the
//! agent's `IMAGE_FRAME`, rows top to bottom (image order), `width × height × 4` bytes, no
//! header. A PNG of the frame (any PNG encoder, any compression level) decodes to exactly these
//! bytes, so the server can check an uploaded PNG against the hash the run reports, and two
//! drivers that draw the same picture have the same hash however their PNGs were compressed.
//! The dimensions are not hashed: they come with the run (`settings`) and the PNG.

use sha2::{Digest, Sha256};

/// Largest PNG body the server takes. A 700×700 frame (the default size) is at most ~1.9 MB
/// even stored uncompressed; this leaves room for 1024×1024 frames at any compression and
/// refuses anything larger with 413 before reading it whole.
pub const MAX_IMAGE_BYTES: usize = 8 * 1024 * 1024;

/// Largest frame (width × height) the server decodes: 2048×2048, 16 MiB of RGBA8. Checked from
/// the PNG header before decoding, so a small PNG that would inflate to gigabytes is refused.
pub const MAX_IMAGE_PIXELS: u64 = 2048 * 2048;

/// `image.sha256` of RGBA8 pixels (rows top to bottom): lowercase hex SHA-256.
pub fn pixels_sha256(rgba: &[u8]) -> String {
    hex::encode(Sha256::digest(rgba))
}

/// Whether `s` has the form of an `image.sha256`: 64 lowercase hex digits.
pub fn is_sha256_hex(s: &str) -> bool {
    s.len() == 64 && s.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f'))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hash_is_of_the_raw_pixels() {
        // SHA-256 of four zero bytes (one transparent black pixel).
        assert_eq!(
            pixels_sha256(&[0, 0, 0, 0]),
            "df3f619804a92fdb4057192dc43dd748ea778adc52bc498ce80524c014b81119"
        );
        assert!(is_sha256_hex(&pixels_sha256(b"x")));
        assert!(!is_sha256_hex(&"A".repeat(64)));
        assert!(!is_sha256_hex("abc"));
    }
}
