//! An uploaded PNG is taken only when it is a PNG within the limits whose pixels hash to the
//! name it was uploaded under: the store then never holds a picture that does not show what
//! the runs naming it drew.

use crate::error::Error;
use glperf_shared::image::{is_sha256_hex, pixels_sha256, MAX_IMAGE_PIXELS};
use image::codecs::png::PngDecoder;
use image::{DynamicImage, RgbaImage};
use std::io::Cursor;

/// Width and height from the PNG signature and the IHDR chunk that must follow it.
fn header_size(png: &[u8]) -> Option<(u32, u32)> {
    const SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";
    let be = |at: usize| Some(u32::from_be_bytes(png.get(at..at + 4)?.try_into().ok()?));
    (png.starts_with(SIGNATURE) && png.get(12..16) == Some(&b"IHDR"[..])).then_some(())?;
    Some((be(16)?, be(20)?))
}

/// Decodes a PNG into RGBA8, refusing what is not a PNG and frames over
/// [`MAX_IMAGE_PIXELS`] (checked from the header, before anything is inflated).
pub fn decode(png: &[u8]) -> Result<RgbaImage, Error> {
    let not_png = |why: String| Error::BadRequest {
        code: "not_png",
        message: format!("the body is not a PNG image the server can read: {why}"),
    };
    let (w, h) = header_size(png).ok_or_else(|| not_png("no PNG signature and header".into()))?;
    if w == 0 || h == 0 || u64::from(w) * u64::from(h) > MAX_IMAGE_PIXELS {
        return Err(Error::invalid(
            "png",
            format!("a {w}×{h} frame is outside 1 to {MAX_IMAGE_PIXELS} pixels"),
        ));
    }
    let mut limits = image::Limits::default();
    // 16-bit RGBA at the largest frame, and no more.
    limits.max_alloc = Some(MAX_IMAGE_PIXELS * 8 + (1 << 20));
    let decoder =
        PngDecoder::with_limits(Cursor::new(png), limits).map_err(|e| not_png(e.to_string()))?;
    Ok(DynamicImage::from_decoder(decoder)
        .map_err(|e| not_png(e.to_string()))?
        .to_rgba8())
}

/// Checks an upload named `sha256`: the name's form, the PNG, the expected size when the client
/// said it (`width`, `height`), and that the pixels hash to the name. Returns the pixels.
pub fn verify(
    sha256: &str,
    png: &[u8],
    expected: (Option<u32>, Option<u32>),
) -> Result<RgbaImage, Error> {
    if !is_sha256_hex(sha256) {
        return Err(Error::invalid(
            "sha256",
            "must be 64 lower-case hex digits (the run's image.sha256)",
        ));
    }
    let img = decode(png)?;
    let mut wrong = Vec::new();
    for (field, want, got) in [
        ("width", expected.0, img.width()),
        ("height", expected.1, img.height()),
    ] {
        if let Some(want) = want.filter(|w| *w != got) {
            wrong.push(crate::error::FieldProblem {
                field: field.to_owned(),
                message: format!("the PNG is {got} pixels, not {want}"),
            });
        }
    }
    if !wrong.is_empty() {
        return Err(Error::Invalid(wrong));
    }
    let actual = pixels_sha256(img.as_raw());
    if actual != sha256 {
        return Err(Error::invalid(
            "sha256",
            format!(
                "the PNG's RGBA8 pixels (rows top to bottom) hash to {actual}, not to the \
                 sha256 it was sent as"
            ),
        ));
    }
    Ok(img)
}

/// The PNG the server stores and serves for checked pixels: encoded here from the pixels, so it
/// holds nothing the hash does not cover: only `IHDR`, `IDAT` and `IEND` (no text, colour
/// profile or gamma chunk to recolour it, no animation for a browser to play), however the
/// upload was encoded.
pub fn canonical(img: &RgbaImage) -> Result<Vec<u8>, Error> {
    encode(img)
}

/// Encodes RGBA8 pixels as PNG (stored frames, thumbnails, difference images): fast settings,
/// these are made while a client waits.
pub fn encode(img: &RgbaImage) -> Result<Vec<u8>, Error> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    use image::ImageEncoder;
    let mut out = Vec::new();
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Adaptive)
        .write_image(
            img.as_raw(),
            img.width(),
            img.height(),
            image::ExtendedColorType::Rgba8,
        )
        .map_err(|e| anyhow::anyhow!("encoding a PNG: {e}"))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> RgbaImage {
        RgbaImage::from_fn(5, 3, |x, y| {
            image::Rgba([x as u8 * 40, y as u8 * 80, 7, 255])
        })
    }

    #[test]
    fn a_png_is_taken_under_the_hash_of_its_pixels_only() {
        let img = sample();
        let png = encode(&img).expect("png");
        let sha = pixels_sha256(img.as_raw());
        assert_eq!(verify(&sha, &png, (Some(5), Some(3))).expect("ok"), img);
        assert_eq!(verify(&sha, &png, (None, None)).expect("ok"), img);

        let other = "0".repeat(64);
        let e = verify(&other, &png, (None, None)).expect_err("wrong hash");
        assert_eq!((e.status().as_u16(), e.code()), (422, "invalid"));
        let e = verify("ABC", &png, (None, None)).expect_err("bad name");
        assert_eq!(e.status().as_u16(), 422);
        let e = verify(&sha, b"\x89PNG but not really", (None, None)).expect_err("not png");
        assert_eq!((e.status().as_u16(), e.code()), (400, "not_png"));
        let e = verify(&sha, &png, (Some(4), Some(3))).expect_err("wrong size");
        match e {
            Error::Invalid(f) => assert_eq!(f[0].field, "width"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn giant_frames_are_refused_from_the_header() {
        // 4097×4097 of one colour compresses to a few kB but would inflate to 64 MiB.
        let big = RgbaImage::new(4097, 4097);
        let png = encode(&big).expect("png");
        let e = decode(&png).expect_err("too many pixels");
        assert_eq!(e.status().as_u16(), 422);
    }
}
