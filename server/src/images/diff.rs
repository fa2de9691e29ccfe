//! How different two frames of the same scene, index and size are, and when that counts as
//! "draws it visibly differently".
//!
//! The same driver on the same GPU draws the same frame bit for bit (the frame index fixes the
//! camera and the lights), so its frames share a sha256 and are never even compared: identical
//! means infinite PSNR. Different drivers legitimately differ in rounding, in the last bit of a
//! texture filter or in which side of an edge a pixel falls; those differences are a level or
//! two, scattered, and leave the PSNR far above 40 dB. A changed parallax offset, a missing
//! shadow or a broken layer search moves or darkens whole surfaces and takes the PSNR into the
//! 20s. Hence the threshold: below [`VISIBLE_PSNR_DB`] a frame is listed as visibly different
//! (40 dB is also where image-compression practice puts "differences hard to see").

use image::{Rgba, RgbaImage};
use serde::{Deserialize, Serialize};

/// Frames whose PSNR against the reference is below this (dB) are drawn visibly differently.
pub const VISIBLE_PSNR_DB: f64 = 40.0;

/// A pixel counts in [`Comparison::diff_pixels`] when one of its R, G, B channels differs by
/// more than this many levels (of 255): more than rounding and filtering noise.
pub const DIFF_LEVEL: u8 = 8;

/// Two frames of the same size compared over R, G and B (alpha is not shown, so not compared).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Comparison {
    /// Peak signal-to-noise ratio in dB, 10·log10(255² / MSE); `null` when the pixels are equal
    /// (infinite).
    pub psnr_db: Option<f64>,
    /// Largest difference of one channel, 0 to 255.
    pub max_diff: u8,
    /// Pixels with a channel differing by more than [`DIFF_LEVEL`].
    pub diff_pixels: u64,
    pub pixels: u64,
}

impl Comparison {
    /// Of two frames with equal pixels.
    pub const IDENTICAL: Comparison = Comparison {
        psnr_db: None,
        max_diff: 0,
        diff_pixels: 0,
        pixels: 0,
    };

    /// Below the threshold of [`VISIBLE_PSNR_DB`].
    pub fn visibly_different(&self) -> bool {
        self.psnr_db.is_some_and(|p| p < VISIBLE_PSNR_DB)
    }
}

/// Compares `a` with `reference`; `None` when their sizes differ (such frames are never
/// compared: they are not the same measurement).
pub fn compare(a: &RgbaImage, reference: &RgbaImage) -> Option<Comparison> {
    if a.dimensions() != reference.dimensions() {
        return None;
    }
    let (mut sq, mut max_diff, mut diff_pixels) = (0u64, 0u8, 0u64);
    for (p, q) in a.pixels().zip(reference.pixels()) {
        let mut px_max = 0u8;
        for c in 0..3 {
            let d = p[c].abs_diff(q[c]);
            sq += u64::from(d) * u64::from(d);
            px_max = px_max.max(d);
        }
        max_diff = max_diff.max(px_max);
        diff_pixels += u64::from(px_max > DIFF_LEVEL);
    }
    let pixels = u64::from(a.width()) * u64::from(a.height());
    let psnr_db = (sq > 0).then(|| {
        let mse = sq as f64 / (pixels * 3) as f64;
        10.0 * (255.0f64 * 255.0 / mse).log10()
    });
    Some(Comparison {
        psnr_db,
        max_diff,
        diff_pixels,
        pixels,
    })
}

/// The difference image: black where the frames agree, red where a channel differs by more
/// than [`DIFF_LEVEL`], its brightness the largest channel difference scaled ×4 (so a
/// difference of 64 levels is full red), grey for the smaller, noise-level differences.
pub fn difference_image(a: &RgbaImage, reference: &RgbaImage) -> Option<RgbaImage> {
    if a.dimensions() != reference.dimensions() {
        return None;
    }
    Some(RgbaImage::from_fn(a.width(), a.height(), |x, y| {
        let (p, q) = (a.get_pixel(x, y), reference.get_pixel(x, y));
        let d = (0..3).map(|c| p[c].abs_diff(q[c])).max().unwrap_or(0);
        let v = d.saturating_mul(4);
        if d > DIFF_LEVEL {
            Rgba([v, 0, 0, 255])
        } else {
            Rgba([v, v, v, 255])
        }
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient() -> RgbaImage {
        RgbaImage::from_fn(32, 32, |x, y| {
            Rgba([(x * 8) as u8, (y * 8) as u8, 100, 255])
        })
    }

    #[test]
    fn identical_frames_have_infinite_psnr_and_are_not_flagged() {
        let c = compare(&gradient(), &gradient()).expect("same size");
        assert_eq!(c.psnr_db, None);
        assert_eq!((c.max_diff, c.diff_pixels, c.pixels), (0, 0, 1024));
        assert!(!c.visibly_different());
    }

    #[test]
    fn rounding_noise_is_not_visible_but_a_shift_is() {
        let reference = gradient();
        let mut noisy = reference.clone();
        for (i, p) in noisy.pixels_mut().enumerate() {
            if i % 3 == 0 {
                p[0] = p[0].saturating_add(1);
            }
        }
        let c = compare(&noisy, &reference).expect("same size");
        assert!(c.psnr_db.expect("differs") > 50.0, "{c:?}");
        assert_eq!((c.max_diff, c.diff_pixels), (1, 0));
        assert!(!c.visibly_different());

        // The same picture moved by 4 pixels: off by 32 levels, less at the clamped edge.
        let shifted = RgbaImage::from_fn(32, 32, |x, y| *reference.get_pixel((x + 4).min(31), y));
        let c = compare(&shifted, &reference).expect("same size");
        assert!(c.psnr_db.expect("differs") < VISIBLE_PSNR_DB, "{c:?}");
        assert!(c.visibly_different());
        assert_eq!(c.max_diff, 32);
        assert_eq!(c.diff_pixels, 30 * 32);
        let d = difference_image(&shifted, &reference).expect("same size");
        assert_eq!(*d.get_pixel(0, 0), Rgba([128, 0, 0, 255]));
        assert_eq!(*d.get_pixel(31, 0), Rgba([0, 0, 0, 255]));
    }

    #[test]
    fn frames_of_other_sizes_are_not_compared() {
        assert_eq!(compare(&gradient(), &RgbaImage::new(16, 32)), None);
        assert!(difference_image(&gradient(), &RgbaImage::new(16, 32)).is_none());
    }
}
