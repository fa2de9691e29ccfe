//! Image error metrics: RMSE, PSNR and SSIM, on images with channels in `[0, 1]`.

use anyhow::ensure;

/// PSNR reported for identical images (the true value is +∞, which JSON cannot carry).
pub const PSNR_IDENTICAL_DB: f64 = 100.0;

/// An RGB image with f64 channels in `[0, 1]`, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Rgb {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f64; 3]>,
}

impl Rgb {
    /// From tightly packed 8-bit RGBA (alpha ignored), as `glReadPixels` returns it.
    pub fn from_rgba8(width: u32, height: u32, rgba: &[u8]) -> anyhow::Result<Self> {
        ensure!(
            rgba.len() == (width as usize) * (height as usize) * 4,
            "expected {}×{}×4 bytes, got {}",
            width,
            height,
            rgba.len()
        );
        let pixels = rgba
            .chunks_exact(4)
            .map(|p| [p[0], p[1], p[2]].map(|c| f64::from(c) / 255.0))
            .collect();
        Ok(Self {
            width,
            height,
            pixels,
        })
    }

    /// From RGBA f32 (alpha ignored), each channel clamped to `[0, 1]`; a non-finite channel
    /// is an error (the stability check's business, not a quality to average over).
    pub fn from_rgba32f(width: u32, height: u32, rgba: &[f32]) -> anyhow::Result<Self> {
        ensure!(
            rgba.len() == (width as usize) * (height as usize) * 4,
            "expected {}×{}×4 floats, got {}",
            width,
            height,
            rgba.len()
        );
        ensure!(
            rgba.iter().all(|v| v.is_finite()),
            "the image has non-finite pixels"
        );
        let pixels = rgba
            .chunks_exact(4)
            .map(|p| [p[0], p[1], p[2]].map(|c| f64::from(c).clamp(0.0, 1.0)))
            .collect();
        Ok(Self {
            width,
            height,
            pixels,
        })
    }

    /// Rec. 709 luma of every pixel: SSIM is computed on it, as in Wang et al. for colour images.
    pub fn luma(&self) -> Vec<f64> {
        self.pixels
            .iter()
            .map(|[r, g, b]| 0.2126 * r + 0.7152 * g + 0.0722 * b)
            .collect()
    }
}

fn same_size(a: &Rgb, b: &Rgb) -> anyhow::Result<()> {
    ensure!(
        a.width == b.width && a.height == b.height && !a.pixels.is_empty(),
        "images differ in size ({}×{} vs {}×{}) or are empty",
        a.width,
        a.height,
        b.width,
        b.height
    );
    Ok(())
}

/// Root-mean-square difference over every channel of every pixel.
pub fn rmse(a: &Rgb, b: &Rgb) -> anyhow::Result<f64> {
    same_size(a, b)?;
    let sum: f64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| (0..3).map(|c| (p[c] - q[c]).powi(2)).sum::<f64>())
        .sum();
    Ok((sum / (a.pixels.len() * 3) as f64).sqrt())
}

/// Peak signal-to-noise ratio for peak 1: `20·log10(1 / rmse)`, [`PSNR_IDENTICAL_DB`] at 0.
pub fn psnr_db(rmse: f64) -> f64 {
    if rmse <= 0.0 {
        PSNR_IDENTICAL_DB
    } else {
        (20.0 * (1.0 / rmse).log10()).min(PSNR_IDENTICAL_DB)
    }
}

/// Gaussian window of SSIM: σ = 1.5, 11 taps (Wang, Bovik, Sheikh, Simoncelli 2004).
const SSIM_SIGMA: f64 = 1.5;
const SSIM_RADIUS: i64 = 5;
/// Stabilising constants for dynamic range 1: `(0.01)²` and `(0.03)²`.
const SSIM_C1: f64 = 0.0001;
const SSIM_C2: f64 = 0.0009;

/// Mean SSIM of the luma of two images, Gaussian window (σ 1.5, 11×11).
///
/// At the border the window is cut to the image and its weights renormalised, so even a 1×1 or
/// 4×4 image has a defined SSIM (the test targets are small). Identical images give exactly 1.
pub fn ssim(a: &Rgb, b: &Rgb) -> anyhow::Result<f64> {
    same_size(a, b)?;
    Ok(ssim_gray(a.width, a.height, &a.luma(), &b.luma()))
}

/// Mean SSIM of two single-channel images of `width`×`height` values in `[0, 1]`.
pub fn ssim_gray(width: u32, height: u32, x: &[f64], y: &[f64]) -> f64 {
    let (w, h) = (i64::from(width), i64::from(height));
    let kernel: Vec<f64> = (-SSIM_RADIUS..=SSIM_RADIUS)
        .map(|d| (-((d * d) as f64) / (2.0 * SSIM_SIGMA * SSIM_SIGMA)).exp())
        .collect();
    let mut total = 0.0;
    for py in 0..h {
        for px in 0..w {
            let (mut sw, mut mx, mut my, mut xx, mut yy, mut xy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
            for dy in -SSIM_RADIUS..=SSIM_RADIUS {
                let qy = py + dy;
                if !(0..h).contains(&qy) {
                    continue;
                }
                for dx in -SSIM_RADIUS..=SSIM_RADIUS {
                    let qx = px + dx;
                    if !(0..w).contains(&qx) {
                        continue;
                    }
                    let k =
                        kernel[(dy + SSIM_RADIUS) as usize] * kernel[(dx + SSIM_RADIUS) as usize];
                    let i = (qy * w + qx) as usize;
                    let (a, b) = (x[i], y[i]);
                    sw += k;
                    mx += k * a;
                    my += k * b;
                    xx += k * a * a;
                    yy += k * b * b;
                    xy += k * a * b;
                }
            }
            let (mx, my) = (mx / sw, my / sw);
            let vx = (xx / sw - mx * mx).max(0.0);
            let vy = (yy / sw - my * my).max(0.0);
            let cxy = xy / sw - mx * my;
            total += ((2.0 * mx * my + SSIM_C1) * (2.0 * cxy + SSIM_C2))
                / ((mx * mx + my * my + SSIM_C1) * (vx + vy + SSIM_C2));
        }
    }
    total / (w * h) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gray(width: u32, height: u32, f: impl Fn(u32, u32) -> f64) -> Rgb {
        let mut pixels = Vec::new();
        for y in 0..height {
            for x in 0..width {
                let v = f(x, y);
                pixels.push([v, v, v]);
            }
        }
        Rgb {
            width,
            height,
            pixels,
        }
    }

    #[test]
    fn identical_images_have_zero_error_and_unit_ssim() {
        let a = gray(9, 7, |x, y| f64::from((x * 7 + y * 3) % 5) / 4.0);
        assert_eq!(rmse(&a, &a).unwrap(), 0.0);
        assert_eq!(psnr_db(0.0), PSNR_IDENTICAL_DB);
        assert!((ssim(&a, &a).unwrap() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn rmse_and_psnr_of_a_constant_shift() {
        let a = gray(4, 4, |_, _| 0.2);
        let b = gray(4, 4, |_, _| 0.3);
        let e = rmse(&a, &b).unwrap();
        assert!((e - 0.1).abs() < 1e-12);
        assert!((psnr_db(e) - 20.0).abs() < 1e-9);
    }

    #[test]
    fn ssim_of_two_constant_images_is_the_luminance_term() {
        // No variance: the structure term is C2/C2 = 1 and SSIM = (2ab + C1) / (a² + b² + C1).
        let a = gray(5, 5, |_, _| 0.2);
        let b = gray(5, 5, |_, _| 0.6);
        let expect = (2.0 * 0.2 * 0.6 + SSIM_C1) / (0.04 + 0.36 + SSIM_C1);
        assert!((ssim(&a, &b).unwrap() - expect).abs() < 1e-9);
    }

    #[test]
    fn ssim_falls_with_noise_and_is_symmetric() {
        let a = gray(16, 16, |x, y| f64::from((x / 4 + y / 4) % 2));
        let small = gray(16, 16, |x, y| {
            (f64::from((x / 4 + y / 4) % 2) + if (x + y) % 2 == 0 { 0.05 } else { -0.05 })
                .clamp(0.0, 1.0)
        });
        let big = gray(16, 16, |x, y| {
            (f64::from((x / 4 + y / 4) % 2) + if (x + y) % 2 == 0 { 0.3 } else { -0.3 })
                .clamp(0.0, 1.0)
        });
        let s_small = ssim(&a, &small).unwrap();
        let s_big = ssim(&a, &big).unwrap();
        assert!(s_small < 1.0 && s_big < s_small, "{s_small} {s_big}");
        assert!((ssim(&small, &a).unwrap() - s_small).abs() < 1e-12);
        // An inverted pattern is anti-correlated: SSIM near or below zero.
        let inv = gray(16, 16, |x, y| 1.0 - f64::from((x / 4 + y / 4) % 2));
        assert!(ssim(&a, &inv).unwrap() < 0.1);
    }

    #[test]
    fn sizes_must_match() {
        let a = gray(4, 4, |_, _| 0.0);
        let b = gray(4, 5, |_, _| 0.0);
        assert!(rmse(&a, &b).is_err());
        assert!(ssim(&a, &b).is_err());
        assert!(Rgb::from_rgba8(2, 2, &[0; 15]).is_err());
        assert!(Rgb::from_rgba32f(1, 1, &[0.0, f32::NAN, 0.0, 1.0]).is_err());
        let c = Rgb::from_rgba32f(1, 1, &[-0.5, 0.25, 2.0, 1.0]).unwrap();
        assert_eq!(c.pixels[0], [0.0, 0.25, 1.0]);
    }
}
