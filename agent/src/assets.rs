//! The procedural textures of every scene: a brick wall as a base colour map, a tangent-space
//! normal map and a height map, 512×512, each tiling seamlessly.
//!
//! The PNGs in `assets/textures/` are embedded in the binary ([`BASE_COLOR_PNG`],
//! [`NORMAL_PNG`], [`HEIGHT_PNG`]) so the agent is self-contained, and they are *made* by
//! [`generate`], so anyone can regenerate them:
//!
//! ```text
//! cargo run -p glperf-agent --bin glperf-gen-assets        # rewrites assets/textures/
//! ```
//!
//! A unit test decodes the shipped files and compares them pixel for pixel with [`generate`], so
//! the files cannot drift from the generator.
//!
//! # Conventions (the shaders rely on these)
//!
//! - Texture coordinate `u` grows with the PNG **column**, `v` grows with the PNG **row**: row 0
//!   of the PNG is uploaded first (`glTexImage2D` takes rows bottom-up, so row 0 lands at
//!   `v = 0`). No flip is applied anywhere.
//! - Height: 8-bit gray, 0 = deepest, 255 = highest. Mortar sits at about 0.1, brick faces at
//!   0.8–1.0 with noise, joined by bevels a few texels wide.
//! - Normal: derived from the *quantised* height map (what the shader samples), with a Sobel
//!   gradient that wraps around the edges:
//!   `n = normalize(-k·∂h/∂u, -k·∂h/∂v, 1)` in the (u, v, n) basis, where `h` is in [0, 1], `u`
//!   and `v` in texture units (one texture width = 1) and `k` = [`NORMAL_DEPTH`], the depth of
//!   the relief in texture units. Stored as `rgb = n·0.5 + 0.5`, alpha 255.
//! - Base colour: sRGB, alpha 255.
//!
//! # Determinism
//!
//! Only integer hashing and `+ − × ÷ √ floor` on `f64` are used (all correctly rounded by IEEE
//! 754), never `sin`/`exp`/`powf` whose last bit depends on the platform's libm, so every
//! machine generates the same bytes.

use std::path::Path;

use anyhow::Context as _;
use image::{GrayImage, ImageEncoder, Rgba, RgbaImage};

/// Width and height of every texture, in texels.
pub const TEXTURE_SIZE: u32 = 512;

/// Depth of the relief that the normal map describes, in texture units (the `k` of the module
/// doc). Equal to the simple-parallax scale of the thesis (0.04), so that bump mapping and the
/// parallax techniques see the same surface.
pub const NORMAL_DEPTH: f64 = 0.04;

/// Base colour map (RGBA8 sRGB PNG) as shipped in `assets/textures/base_color.png`.
pub static BASE_COLOR_PNG: &[u8] = include_bytes!("../../assets/textures/base_color.png");
/// Tangent-space normal map (RGBA8 PNG) as shipped in `assets/textures/normal.png`.
pub static NORMAL_PNG: &[u8] = include_bytes!("../../assets/textures/normal.png");
/// Height map (8-bit gray PNG) as shipped in `assets/textures/height.png`.
pub static HEIGHT_PNG: &[u8] = include_bytes!("../../assets/textures/height.png");

/// The three maps as made by [`generate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Generated {
    pub base_color: RgbaImage,
    pub normal: RgbaImage,
    pub height: GrayImage,
}

/// File names inside `assets/textures/`, in the order [`write_all`] writes them.
pub const FILE_NAMES: [&str; 3] = ["base_color.png", "normal.png", "height.png"];

// Layout of the wall, in texels. Every period divides TEXTURE_SIZE so the wall tiles, and the
// number of brick rows is even so the half-brick offset of odd rows tiles vertically too.
const BRICK_W: u32 = 128;
const BRICK_H: u32 = 64;
/// Half the mortar joint width, texels.
const MORTAR_HALF: f64 = 3.0;
/// Width of the bevel from mortar to brick face, texels.
const BEVEL: f64 = 5.0;
/// How far the brick outline wanders (noise), texels: bricks are not cut with a ruler.
const EDGE_JITTER: f64 = 1.5;

const MORTAR_HEIGHT: f64 = 0.1;

/// Makes the three maps. Deterministic: the same bytes on every call and every machine.
pub fn generate() -> Generated {
    let n = TEXTURE_SIZE;
    let mut base_color = RgbaImage::new(n, n);
    let mut height = GrayImage::new(n, n);
    for y in 0..n {
        for x in 0..n {
            let texel = wall_texel(x, y);
            height.put_pixel(x, y, image::Luma([to_u8(texel.height)]));
            let [r, g, b] = texel.color;
            base_color.put_pixel(x, y, Rgba([to_u8(r), to_u8(g), to_u8(b), 255]));
        }
    }
    let normal = normal_from_height(&height, NORMAL_DEPTH);
    Generated {
        base_color,
        normal,
        height,
    }
}

/// Writes `base_color.png`, `normal.png` and `height.png` into `dir` (created if missing).
pub fn write_all(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let g = generate();
    let [base_name, normal_name, height_name] = FILE_NAMES;
    write_png(
        &dir.join(base_name),
        g.base_color.as_raw(),
        image::ExtendedColorType::Rgba8,
    )?;
    write_png(
        &dir.join(normal_name),
        g.normal.as_raw(),
        image::ExtendedColorType::Rgba8,
    )?;
    write_png(
        &dir.join(height_name),
        g.height.as_raw(),
        image::ExtendedColorType::L8,
    )?;
    Ok(())
}

fn write_png(path: &Path, pixels: &[u8], color: image::ExtendedColorType) -> anyhow::Result<()> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let mut bytes = Vec::new();
    PngEncoder::new_with_quality(&mut bytes, CompressionType::Best, FilterType::Adaptive)
        .write_image(pixels, TEXTURE_SIZE, TEXTURE_SIZE, color)
        .with_context(|| format!("encoding {}", path.display()))?;
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// Tangent-space normal map of a height map, as described in the module doc: Sobel gradient with
/// wrap-around (so a tiling height map gives a tiling normal map), `depth` = relief depth in
/// texture units.
pub fn normal_from_height(height: &GrayImage, depth: f64) -> RgbaImage {
    let (w, h) = height.dimensions();
    let at = |x: i64, y: i64| -> f64 {
        let xi = x.rem_euclid(i64::from(w)) as u32;
        let yi = y.rem_euclid(i64::from(h)) as u32;
        f64::from(height.get_pixel(xi, yi).0[0]) / 255.0
    };
    let mut out = RgbaImage::new(w, h);
    for y in 0..i64::from(h) {
        for x in 0..i64::from(w) {
            // Sobel: central difference along one axis, [1 2 1]/4 smoothing along the other.
            // Divided by 8 it is the height change per texel; times the size, per texture unit.
            let dx = (at(x + 1, y - 1) + 2.0 * at(x + 1, y) + at(x + 1, y + 1))
                - (at(x - 1, y - 1) + 2.0 * at(x - 1, y) + at(x - 1, y + 1));
            let dy = (at(x - 1, y + 1) + 2.0 * at(x, y + 1) + at(x + 1, y + 1))
                - (at(x - 1, y - 1) + 2.0 * at(x, y - 1) + at(x + 1, y - 1));
            let dh_du = dx / 8.0 * f64::from(w);
            let dh_dv = dy / 8.0 * f64::from(h);
            let (nx, ny, nz) = (-depth * dh_du, -depth * dh_dv, 1.0);
            let len = (nx * nx + ny * ny + nz * nz).sqrt();
            let enc = |c: f64| to_u8(c / len * 0.5 + 0.5);
            out.put_pixel(x as u32, y as u32, Rgba([enc(nx), enc(ny), enc(nz), 255]));
        }
    }
    out
}

/// Decodes one of the embedded PNGs into RGBA8 (gray is expanded), e.g. for upload.
pub fn decode_rgba(png: &[u8]) -> anyhow::Result<RgbaImage> {
    Ok(
        image::load_from_memory_with_format(png, image::ImageFormat::Png)
            .context("decoding an embedded PNG")?
            .to_rgba8(),
    )
}

/// Decodes the embedded height map into 8-bit gray.
pub fn decode_gray(png: &[u8]) -> anyhow::Result<GrayImage> {
    Ok(
        image::load_from_memory_with_format(png, image::ImageFormat::Png)
            .context("decoding an embedded PNG")?
            .to_luma8(),
    )
}

struct Texel {
    height: f64,
    color: [f64; 3],
}

/// Height and colour of the wall at texel (x, y). Periodic in both axes with period
/// [`TEXTURE_SIZE`].
fn wall_texel(x: u32, y: u32) -> Texel {
    let n = TEXTURE_SIZE;
    let (x, y) = (x % n, y % n);
    let row = y / BRICK_H;
    let offset = if row % 2 == 1 { BRICK_W / 2 } else { 0 };
    let xs = (x + offset) % n;
    let col = xs / BRICK_W;
    let brick = hash3(row, col, 0xb51c);

    // Distance (texels, from the texel centre) to the nearest brick boundary.
    let lx = f64::from(xs - col * BRICK_W) + 0.5;
    let ly = f64::from(y - row * BRICK_H) + 0.5;
    let dx = lx.min(f64::from(BRICK_W) - lx);
    let dy = ly.min(f64::from(BRICK_H) - ly);
    let jitter = (fbm(x, y, 16, 3, 0x0ed9) - 0.5) * 2.0 * EDGE_JITTER;
    let d = dx.min(dy) + jitter;
    // 0 in the mortar, 1 on the face, a smooth bevel between.
    let s = smoothstep(((d - MORTAR_HALF) / BEVEL).clamp(0.0, 1.0));

    // Each brick has its own slight tilt of level and its own pitted, weathered face.
    let face = 0.84 + 0.06 * unit(brick) + 0.10 * (fbm(x, y, 8, 5, 0xface) - 0.5) * 2.0
        - 0.12 * pits(x, y);
    let face = face.clamp(0.72, 1.0);
    let mortar = MORTAR_HEIGHT + 0.05 * (fbm(x, y, 64, 3, 0x3047) - 0.5) * 2.0;
    let height = mortar + (face - mortar) * s;

    // Colour: brick red to brown per brick, mottled; mortar grey; bevels slightly darker
    // (less light reaches into the joint).
    let tone = unit(hash3(row, col, 0xc010));
    let hue = unit(hash3(row, col, 0x40e5));
    let brick_rgb = [
        0.50 + 0.22 * tone,
        0.20 + 0.10 * tone + 0.06 * hue,
        0.14 + 0.06 * tone + 0.05 * hue,
    ];
    let mottle = 0.82 + 0.30 * fbm(x, y, 16, 4, 0x5707);
    let grain = 0.94 + 0.12 * fbm(x, y, 128, 2, 0x9a17);
    let mortar_rgb = [0.40, 0.38, 0.35];
    let mortar_shade = 0.75 + 0.35 * fbm(x, y, 64, 3, 0x3047);
    let edge_shade = 0.7 + 0.3 * s;
    let mut color = [0.0; 3];
    for (c, (b, m)) in color.iter_mut().zip(brick_rgb.iter().zip(mortar_rgb)) {
        let brick_c = b * mottle * grain;
        let mortar_c = m * mortar_shade * grain;
        *c = (mortar_c + (brick_c - mortar_c) * s) * edge_shade;
    }
    Texel { height, color }
}

/// Small round pits in the brick faces (0 = none, 1 = deepest), a few per brick.
fn pits(x: u32, y: u32) -> f64 {
    // One candidate pit per 32×32 cell, at a hashed position, with a hashed radius; most cells
    // have none. Neighbouring cells are visited so pits can straddle cell borders.
    const CELL: u32 = 32;
    let cells = TEXTURE_SIZE / CELL;
    let (cx, cy) = (x / CELL, y / CELL);
    let mut depth: f64 = 0.0;
    for oy in [cells - 1, 0, 1] {
        for ox in [cells - 1, 0, 1] {
            let (gx, gy) = ((cx + ox) % cells, (cy + oy) % cells);
            let h = hash3(gx, gy, 0x9175);
            // A third of the cells hold a pit.
            if let 1 | 2 = h % 3 {
                continue;
            }
            let px = f64::from(gx * CELL) + unit(hash3(gx, gy, 1)) * f64::from(CELL);
            let py = f64::from(gy * CELL) + unit(hash3(gx, gy, 2)) * f64::from(CELL);
            let radius = 1.5 + 3.0 * unit(hash3(gx, gy, 3));
            let size = f64::from(TEXTURE_SIZE);
            let wrap = |d: f64| d - size * (d / size + 0.5).floor();
            let ddx = wrap(f64::from(x) + 0.5 - px);
            let ddy = wrap(f64::from(y) + 0.5 - py);
            let r = (ddx * ddx + ddy * ddy).sqrt() / radius;
            if r < 1.0 {
                depth = depth.max(smoothstep(1.0 - r));
            }
        }
    }
    depth
}

/// Fractal value noise in [0, 1], periodic over the texture: `octaves` layers, the first with
/// `cells` lattice cells across the texture, each next one twice as fine and half as strong.
fn fbm(x: u32, y: u32, cells: u32, octaves: u32, seed: u32) -> f64 {
    let mut sum = 0.0;
    let mut norm = 0.0;
    let mut amp = 1.0;
    let mut c = cells;
    for o in 0..octaves {
        sum += amp * value_noise(x, y, c, seed.wrapping_add(o * 0x1000));
        norm += amp;
        amp *= 0.5;
        c = (c * 2).min(TEXTURE_SIZE);
    }
    sum / norm
}

/// Value noise in [0, 1] on a lattice of `cells`×`cells` cells across the texture, wrapping, so
/// it tiles. Smoothstep-interpolated between hashed lattice values.
fn value_noise(x: u32, y: u32, cells: u32, seed: u32) -> f64 {
    let cell = f64::from(TEXTURE_SIZE) / f64::from(cells);
    let fx = (f64::from(x) + 0.5) / cell;
    let fy = (f64::from(y) + 0.5) / cell;
    let (ix, iy) = (fx.floor(), fy.floor());
    let (tx, ty) = (smoothstep(fx - ix), smoothstep(fy - iy));
    let (ix, iy) = (ix as u32 % cells, iy as u32 % cells);
    let (jx, jy) = ((ix + 1) % cells, (iy + 1) % cells);
    let v = |a: u32, b: u32| unit(hash3(a, b, seed));
    let top = v(ix, iy) + (v(jx, iy) - v(ix, iy)) * tx;
    let bottom = v(ix, jy) + (v(jx, jy) - v(ix, jy)) * tx;
    top + (bottom - top) * ty
}

fn smoothstep(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// Integer hash of a lattice point (Wellons' `lowbias32` on a combined key).
fn hash3(a: u32, b: u32, seed: u32) -> u32 {
    let mut h = a
        .wrapping_mul(0x9e37_79b1)
        .wrapping_add(b.wrapping_mul(0x85eb_ca77))
        .wrapping_add(seed.wrapping_mul(0xc2b2_ae3d));
    h ^= h >> 16;
    h = h.wrapping_mul(0x7feb_352d);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846c_a68b);
    h ^= h >> 16;
    h
}

/// A hash as a number in [0, 1).
fn unit(h: u32) -> f64 {
    f64::from(h >> 8) / f64::from(1u32 << 24)
}

fn to_u8(c: f64) -> u8 {
    (c * 255.0 + 0.5).floor().clamp(0.0, 255.0) as u8
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::OnceLock;

    fn generated() -> &'static Generated {
        static G: OnceLock<Generated> = OnceLock::new();
        G.get_or_init(generate)
    }

    #[test]
    fn shipped_pngs_match_the_generator() {
        let g = generated();
        let base = decode_rgba(BASE_COLOR_PNG).expect("base colour decodes");
        let normal = decode_rgba(NORMAL_PNG).expect("normal decodes");
        let height = decode_gray(HEIGHT_PNG).expect("height decodes");
        let hint = "regenerate with `cargo run -p glperf-agent --bin glperf-gen-assets`";
        assert!(
            base == g.base_color,
            "base_color.png differs from generate(); {hint}"
        );
        assert!(
            normal == g.normal,
            "normal.png differs from generate(); {hint}"
        );
        assert!(
            height == g.height,
            "height.png differs from generate(); {hint}"
        );
        for png in [BASE_COLOR_PNG, NORMAL_PNG, HEIGHT_PNG] {
            assert!(
                png.len() < 1024 * 1024,
                "a shipped PNG is {} bytes",
                png.len()
            );
        }
    }

    #[test]
    fn generate_is_deterministic() {
        assert!(generate() == *generated());
    }

    #[test]
    fn write_all_writes_decodable_files() {
        let dir = tempfile::tempdir().expect("tempdir");
        write_all(dir.path()).expect("write_all");
        let height = std::fs::read(dir.path().join("height.png")).expect("height.png written");
        assert!(decode_gray(&height).expect("decodes") == generated().height);
        for name in FILE_NAMES {
            assert!(dir.path().join(name).is_file(), "{name} missing");
        }
    }

    #[test]
    fn height_levels_are_mortar_low_and_faces_high() {
        let h = &generated().height;
        // Centre of brick (row 0, col 0) and the middle of the horizontal joint between rows 0
        // and 1 (away from the vertical joints).
        let face = f64::from(h.get_pixel(64, 32).0[0]) / 255.0;
        let mortar = f64::from(h.get_pixel(64, 0).0[0]) / 255.0;
        assert!((0.72..=1.0).contains(&face), "face height {face}");
        assert!((0.03..=0.17).contains(&mortar), "mortar height {mortar}");
        // A good share of each level across the whole map.
        let total = f64::from(TEXTURE_SIZE * TEXTURE_SIZE);
        let low = h.pixels().filter(|p| p.0[0] < 50).count() as f64 / total;
        let high = h.pixels().filter(|p| p.0[0] > 190).count() as f64 / total;
        assert!((0.05..0.3).contains(&low), "mortar share {low}");
        assert!(high > 0.5, "face share {high}");
        // Faces are not flat: noise gives many distinct levels.
        let mut levels = [false; 256];
        for p in h.pixels() {
            levels[usize::from(p.0[0])] = true;
        }
        assert!(levels.iter().filter(|&&l| l).count() > 100);
    }

    fn decode_normal(p: &Rgba<u8>) -> [f64; 3] {
        [0, 1, 2].map(|i| f64::from(p.0[i]) / 255.0 * 2.0 - 1.0)
    }

    #[test]
    fn normals_are_unit_length_within_quantisation() {
        for p in generated().normal.pixels() {
            let [x, y, z] = decode_normal(p);
            let len = (x * x + y * y + z * z).sqrt();
            // Each component is off by at most 1/255 after rounding.
            assert!((len - 1.0).abs() < 0.012, "normal {p:?} has length {len}");
            assert!(z > 0.0, "normal {p:?} points into the surface");
            assert_eq!(p.0[3], 255);
        }
    }

    #[test]
    fn normal_leans_against_a_known_slope() {
        // Height rising with u (the column) and flat in v: the normal must lean towards -u,
        // have no v component, and its tilt must match atan(k * dh/du). A deep relief (k = 1)
        // makes the tilt large against the quantisation step.
        let n = 64;
        let depth = 1.0;
        let ramp = GrayImage::from_fn(n, n, |x, _| image::Luma([(x * 4) as u8]));
        let normal = normal_from_height(&ramp, depth);
        let [nx, ny, nz] = decode_normal(normal.get_pixel(n / 2, n / 2));
        let dh_du = 4.0 / 255.0 * f64::from(n);
        let expected = -depth * dh_du / (1.0 + (depth * dh_du).powi(2)).sqrt();
        assert!(expected < -0.5);
        assert!((nx - expected).abs() < 0.01, "nx {nx}, expected {expected}");
        assert!(ny.abs() < 0.005, "ny {ny}");
        assert!(
            (nz - (1.0 - expected * expected).sqrt()).abs() < 0.01,
            "nz {nz}"
        );

        // Height rising with v (the row): the normal leans towards -v by the same amount.
        let ramp_v = GrayImage::from_fn(n, n, |_, y| image::Luma([(y * 4) as u8]));
        let [nx, ny, _] = decode_normal(normal_from_height(&ramp_v, depth).get_pixel(5, 5));
        assert!(
            (ny - expected).abs() < 0.01 && nx.abs() < 0.005,
            "({nx}, {ny})"
        );
    }

    #[test]
    fn shipped_normals_follow_the_height_gradient() {
        let g = generated();
        let h = |x: u32, y: u32| {
            let n = TEXTURE_SIZE;
            i32::from(g.height.get_pixel(x % n, y % n).0[0])
        };
        let n = TEXTURE_SIZE;
        let mut checked = 0;
        for y in 0..n {
            for x in 0..n {
                let du = h(x + 1, y) - h(x + n - 1, y);
                let nx = decode_normal(g.normal.get_pixel(x, y))[0];
                let dv = h(x, y + 1) - h(x, y + n - 1);
                let ny = decode_normal(g.normal.get_pixel(x, y))[1];
                // Steep bevels only, where smoothing across rows cannot flip the sign.
                if du.abs() > 40 && (h(x + 1, y + 1) - h(x + n - 1, y + 1)) * du > 0 {
                    assert!(nx * f64::from(du) < 0.0, "({x},{y}) du {du} nx {nx}");
                    checked += 1;
                }
                if dv.abs() > 40 && (h(x + 1, y + 1) - h(x + 1, y + n - 1)) * dv > 0 {
                    assert!(ny * f64::from(dv) < 0.0, "({x},{y}) dv {dv} ny {ny}");
                    checked += 1;
                }
            }
        }
        assert!(checked > 1000, "only {checked} steep texels");
    }

    /// Mean absolute difference between columns `a` and `b` (or rows, when `rows`).
    fn mean_step(img: &RgbaImage, a: u32, b: u32, rows: bool) -> f64 {
        let n = TEXTURE_SIZE;
        let mut sum = 0.0;
        for i in 0..n {
            let (p, q) = if rows {
                (img.get_pixel(i, a), img.get_pixel(i, b))
            } else {
                (img.get_pixel(a, i), img.get_pixel(b, i))
            };
            for c in 0..3 {
                sum += (f64::from(p.0[c]) - f64::from(q.0[c])).abs();
            }
        }
        sum / f64::from(n * 3)
    }

    #[test]
    fn maps_tile_seamlessly() {
        let g = generated();
        let height = image::DynamicImage::ImageLuma8(g.height.clone()).to_rgba8();
        let last = TEXTURE_SIZE - 1;
        for (name, img) in [
            ("base_color", &g.base_color),
            ("normal", &g.normal),
            ("height", &height),
        ] {
            for rows in [false, true] {
                // The step across the seam must look like any step inside the map.
                let seam = mean_step(img, last, 0, rows);
                let inside = (1..TEXTURE_SIZE)
                    .map(|i| mean_step(img, i - 1, i, rows))
                    .sum::<f64>()
                    / f64::from(last);
                assert!(
                    seam <= 2.0 * inside + 0.5,
                    "{name}: seam step {seam} vs {inside} inside (rows: {rows})"
                );
            }
        }
    }
}
