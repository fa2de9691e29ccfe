//! Thumbnails for the pages: a frame is 700×700 by default, five of them on a run page or a
//! column of them on a GPU page would be megabytes. Made with the `image` crate on first
//! request, then kept in `image_thumbs` (see [`super::store::thumbnail`]): one per image and
//! side, so the cache can never outgrow the image store, every server process sharing the
//! database shares it, and it survives restarts; an in-memory cache would be rebuilt by each
//! process and need its own eviction.

use super::png::{decode, encode};
use crate::error::Error;
use image::imageops::{resize, FilterType};

/// The only thumbnail side the pages ask for (pixels; the longer side of the frame).
pub const THUMB_SIDE: u32 = 160;

/// A thumbnail of `png` whose longer side is `side` (frames already that small are re-encoded
/// as they are).
pub fn make(png: &[u8], side: u32) -> Result<Vec<u8>, Error> {
    let img = decode(png)?;
    let (w, h) = img.dimensions();
    let scale = f64::from(side) / f64::from(w.max(h));
    if scale >= 1.0 {
        return encode(&img);
    }
    let tw = ((f64::from(w) * scale).round() as u32).max(1);
    let th = ((f64::from(h) * scale).round() as u32).max(1);
    encode(&resize(&img, tw, th, FilterType::Triangle))
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::RgbaImage;

    #[test]
    fn thumbnails_keep_the_aspect_and_are_never_larger() {
        let png = encode(&RgbaImage::new(700, 350)).expect("png");
        let t = decode(&make(&png, THUMB_SIDE).expect("thumb")).expect("decode");
        assert_eq!(t.dimensions(), (160, 80));
        let small = encode(&RgbaImage::new(64, 64)).expect("png");
        let t = decode(&make(&small, THUMB_SIDE).expect("thumb")).expect("decode");
        assert_eq!(t.dimensions(), (64, 64));
    }
}
