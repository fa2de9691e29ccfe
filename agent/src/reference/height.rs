//! The height field as the GPU samples it: 8-bit texels, bilinear filtering, `GL_REPEAT` wrap.

use glam::DVec2;
use image::GrayImage;

/// A height map in `[0, 1]` (texel value / 255), sampled the way `texture()` samples a
/// `GL_R8`/`GL_RGBA8` texture with `GL_LINEAR` filtering at mip level 0 and `GL_REPEAT` wrap.
///
/// Texel `(i, j)` has its centre at `((i + 0.5) / w, (j + 0.5) / h)`; `u` grows with the image
/// column and `v` with the image row (the convention of [`crate::assets`]). Values stay in f64 so
/// that the reference adds no rounding of its own: the only quantisation it shares with the GPU
/// is the 8-bit storage of the texels, which is in the data.
#[derive(Debug, Clone, PartialEq)]
pub struct HeightField {
    width: u32,
    height: u32,
    texels: Vec<f64>,
}

impl HeightField {
    /// Takes the 8-bit texels of `image` (0 = deepest, 255 = highest).
    pub fn from_gray(image: &GrayImage) -> Self {
        Self {
            width: image.width(),
            height: image.height(),
            texels: image.pixels().map(|p| f64::from(p.0[0]) / 255.0).collect(),
        }
    }

    /// A `size`×`size` field with every texel at `value` (clamped to `[0, 1]`).
    pub fn flat(size: u32, value: f64) -> Self {
        let size = size.max(1);
        Self {
            width: size,
            height: size,
            texels: vec![value.clamp(0.0, 1.0); (size * size) as usize],
        }
    }

    /// Builds a field from a function of the texel indices (values clamped to `[0, 1]`).
    pub fn from_fn(width: u32, height: u32, f: impl Fn(u32, u32) -> f64) -> Self {
        let (width, height) = (width.max(1), height.max(1));
        let mut texels = Vec::with_capacity((width * height) as usize);
        for j in 0..height {
            for i in 0..width {
                texels.push(f(i, j).clamp(0.0, 1.0));
            }
        }
        Self {
            width,
            height,
            texels,
        }
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// The texel at integer indices, wrapped like `GL_REPEAT` (any integer is valid).
    pub fn texel(&self, i: i64, j: i64) -> f64 {
        let w = i64::from(self.width);
        let h = i64::from(self.height);
        let x = i.rem_euclid(w) as usize;
        let y = j.rem_euclid(h) as usize;
        self.texels[y * self.width as usize + x]
    }

    /// Bilinear sample at `uv` (texture units, any value: the field repeats).
    ///
    /// A non-finite coordinate has no defined texel in GL either; the reference answers NaN so
    /// that a caller that lets one through sees it instead of a plausible height.
    pub fn sample(&self, uv: DVec2) -> f64 {
        if !uv.is_finite() {
            return f64::NAN;
        }
        let x = uv.x * f64::from(self.width) - 0.5;
        let y = uv.y * f64::from(self.height) - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (i, j) = (x0 as i64, y0 as i64);
        let top = self.texel(i, j) * (1.0 - fx) + self.texel(i + 1, j) * fx;
        let bottom = self.texel(i, j + 1) * (1.0 - fx) + self.texel(i + 1, j + 1) * fx;
        top * (1.0 - fy) + bottom * fy
    }

    /// The largest value of the field (what bilinear filtering can reach at most).
    pub fn max_value(&self) -> f64 {
        self.texels.iter().copied().fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texel_centres_return_the_texel() {
        let f = HeightField::from_fn(4, 2, |i, j| f64::from(i + 4 * j) / 7.0);
        for j in 0..2 {
            for i in 0..4 {
                let uv = DVec2::new((f64::from(i) + 0.5) / 4.0, (f64::from(j) + 0.5) / 2.0);
                assert!((f.sample(uv) - f64::from(i + 4 * j) / 7.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn halfway_between_centres_is_the_mean_and_the_edge_wraps() {
        let f = HeightField::from_fn(4, 1, |i, _| if i == 0 { 1.0 } else { 0.0 });
        // u = 0 lies halfway between texel 3 (centre 0.875 - 1) and texel 0 (centre 0.125).
        assert!((f.sample(DVec2::new(0.0, 0.5)) - 0.5).abs() < 1e-12);
        assert!((f.sample(DVec2::new(1.0, 0.5)) - 0.5).abs() < 1e-12);
        assert!((f.sample(DVec2::new(-7.0, 0.5)) - 0.5).abs() < 1e-12);
        assert!((f.sample(DVec2::new(0.25, 0.5)) - 0.5).abs() < 1e-12);
        assert!(f.sample(DVec2::new(0.625, 0.5)).abs() < 1e-12);
        assert!(f.sample(DVec2::new(f64::NAN, 0.5)).is_nan());
    }

    #[test]
    fn from_gray_scales_by_255() {
        let img = GrayImage::from_pixel(2, 2, image::Luma([51]));
        let f = HeightField::from_gray(&img);
        assert!((f.sample(DVec2::new(0.3, 0.9)) - 0.2).abs() < 1e-12);
        assert_eq!(f.max_value(), 0.2);
    }
}
