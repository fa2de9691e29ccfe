//! The frame a scene result's `image.sha256` names, kept so that it can be shown, not only
//! recognised: the server stores it once per distinct picture and compares drivers with it.
//!
//! The hash is of the RGBA8 pixels, rows top to bottom ([`glperf_shared::image`]); [`Frame::png`]
//! encodes exactly those pixels losslessly, so the server can check the PNG against the hash.

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::ImageEncoder;

/// One scene's frame at `IMAGE_FRAME`, at the render size.
#[derive(Clone, PartialEq, Eq)]
pub struct Frame {
    pub scene: u8,
    pub width: u32,
    pub height: u32,
    /// RGBA8, rows top to bottom, `width * height * 4` bytes.
    pub rgba: Vec<u8>,
    /// [`glperf_shared::image::pixels_sha256`] of `rgba`: the run's `image.sha256`.
    pub sha256: String,
}

impl std::fmt::Debug for Frame {
    // The pixels would fill a terminal.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Frame")
            .field("scene", &self.scene)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("sha256", &self.sha256)
            .finish_non_exhaustive()
    }
}

impl Frame {
    /// A frame of these pixels, hashed.
    pub fn new(scene: u8, width: u32, height: u32, rgba: Vec<u8>) -> Frame {
        let sha256 = glperf_shared::image::pixels_sha256(&rgba);
        Frame {
            scene,
            width,
            height,
            rgba,
            sha256,
        }
    }

    /// The frame as a lossless RGBA8 PNG. Best compression with adaptive filters: it is sent
    /// once and stored for good, so a smaller file is worth the encoder's extra milliseconds.
    pub fn png(&self) -> anyhow::Result<Vec<u8>> {
        let mut bytes = Vec::new();
        PngEncoder::new_with_quality(&mut bytes, CompressionType::Best, FilterType::Adaptive)
            .write_image(
                &self.rgba,
                self.width,
                self.height,
                image::ExtendedColorType::Rgba8,
            )?;
        Ok(bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_png_decodes_to_the_hashed_pixels() {
        let rgba: Vec<u8> = (0..6 * 4 * 4).map(|i| (i * 37 % 256) as u8).collect();
        let frame = Frame::new(3, 6, 4, rgba);
        let png = frame.png().expect("encode");
        let back = image::load_from_memory_with_format(&png, image::ImageFormat::Png)
            .expect("decode")
            .to_rgba8();
        assert_eq!((back.width(), back.height()), (6, 4));
        assert_eq!(
            glperf_shared::image::pixels_sha256(back.as_raw()),
            frame.sha256
        );
    }
}
