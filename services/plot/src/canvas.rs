//! An RGB raster with the few drawing moves plots need, text in the 8x8 bitmap font that the
//! `font8x8` crate carries in code (so no font files and no system fonts), and PNG output.

use font8x8::{BASIC_FONTS, UnicodeFonts};
use std::io::{self, Write};

pub type Rgb = [u8; 3];

pub const WHITE: Rgb = [255, 255, 255];
pub const BLACK: Rgb = [0, 0, 0];
pub const GREY: Rgb = [128, 128, 128];
pub const LIGHT_GREY: Rgb = [215, 215, 215];

/// Glyph cell size of the font before scaling, pixels.
pub const GLYPH_PX: u32 = 8;

#[derive(Debug, Clone, PartialEq)]
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    /// Row-major RGB, 3 bytes a pixel.
    pub rgb: Vec<u8>,
}

/// Where text sits relative to its anchor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Align {
    Left,
    Centre,
    Right,
}

impl Canvas {
    pub fn new(width: u32, height: u32, background: Rgb) -> Canvas {
        let mut rgb = Vec::with_capacity((width * height * 3) as usize);
        for _ in 0..width * height {
            rgb.extend_from_slice(&background);
        }
        Canvas { width, height, rgb }
    }

    pub fn set(&mut self, x: i64, y: i64, c: Rgb) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = 3 * (y as usize * self.width as usize + x as usize);
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    pub fn get(&self, x: u32, y: u32) -> Rgb {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    pub fn fill_rect(&mut self, x: i64, y: i64, w: i64, h: i64, c: Rgb) {
        for yy in y..y + h {
            for xx in x..x + w {
                self.set(xx, yy, c);
            }
        }
    }

    /// A straight line, `dash` pixels on and off (0: solid), `thick` pixels wide.
    pub fn line(&mut self, p0: (f64, f64), p1: (f64, f64), c: Rgb, dash: u32, thick: i64) {
        let (dx, dy) = (p1.0 - p0.0, p1.1 - p0.1);
        let n = dx.abs().max(dy.abs()).ceil().max(1.0) as usize;
        for k in 0..=n {
            if dash > 0 && (k as u32 / dash) % 2 == 1 {
                continue;
            }
            let t = k as f64 / n as f64;
            let (x, y) = (p0.0 + t * dx, p0.1 + t * dy);
            let (x0, y0) = (
                x.round() as i64 - (thick - 1) / 2,
                y.round() as i64 - (thick - 1) / 2,
            );
            self.fill_rect(x0, y0, thick, thick, c);
        }
    }

    /// A circle outline.
    pub fn circle(&mut self, centre: (f64, f64), r: f64, c: Rgb, dash: u32) {
        let n = (2.0 * std::f64::consts::PI * r).ceil().max(8.0) as usize;
        for k in 0..n {
            if dash > 0 && (k as u32 / dash) % 2 == 1 {
                continue;
            }
            let a = k as f64 / n as f64 * std::f64::consts::TAU;
            self.set(
                (centre.0 + r * a.cos()).round() as i64,
                (centre.1 + r * a.sin()).round() as i64,
                c,
            );
        }
    }

    /// Width of a text in pixels at `scale`.
    pub fn text_width(text: &str, scale: u32) -> i64 {
        (text.chars().count() as u32 * GLYPH_PX * scale) as i64
    }

    /// Draws `text` with its top edge at `y`; unknown characters show as `?`.
    pub fn text(&mut self, x: i64, y: i64, text: &str, scale: u32, align: Align, c: Rgb) {
        let w = Canvas::text_width(text, scale);
        let x0 = match align {
            Align::Left => x,
            Align::Centre => x - w / 2,
            Align::Right => x - w,
        };
        let s = scale as i64;
        for (k, ch) in text.chars().enumerate() {
            let glyph = BASIC_FONTS
                .get(ch)
                .or_else(|| BASIC_FONTS.get('?'))
                .unwrap_or([0; 8]);
            let gx = x0 + k as i64 * GLYPH_PX as i64 * s;
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        self.fill_rect(gx + col * s, y + row as i64 * s, s, s, c);
                    }
                }
            }
        }
    }

    /// Text turned a quarter to the left (reading upwards), its centre at (x, y).
    pub fn text_up(&mut self, x: i64, y: i64, text: &str, scale: u32, c: Rgb) {
        let w = Canvas::text_width(text, scale);
        let s = scale as i64;
        for (k, ch) in text.chars().enumerate() {
            let glyph = BASIC_FONTS
                .get(ch)
                .or_else(|| BASIC_FONTS.get('?'))
                .unwrap_or([0; 8]);
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        // Glyph (col, row) -> (row, -col) rotated.
                        let px = x - 4 * s + row as i64 * s;
                        let py = y + w / 2 - (k as i64 * 8 + col) * s - s;
                        self.fill_rect(px, py, s, s, c);
                    }
                }
            }
        }
    }

    /// Writes the raster as an 8-bit RGB PNG.
    pub fn write_png(&self, w: impl Write) -> io::Result<()> {
        let mut enc = png::Encoder::new(w, self.width, self.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(io::Error::other)?;
        writer
            .write_image_data(&self.rgb)
            .map_err(io::Error::other)?;
        writer.finish().map_err(io::Error::other)
    }
}

/// The viridis colour map (van der Walt and Smith, matplotlib 2.0), sampled at nine points and
/// interpolated linearly: perceptually even, and brighter for larger values.
const VIRIDIS: [Rgb; 9] = [
    [68, 1, 84],
    [72, 36, 117],
    [59, 82, 139],
    [44, 114, 142],
    [33, 145, 140],
    [39, 173, 129],
    [92, 200, 99],
    [170, 220, 50],
    [253, 231, 37],
];

/// The colour of `t` in 0..=1 (clamped).
pub fn viridis(t: f64) -> Rgb {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    [0, 1, 2].map(|k| (a[k] as f64 + f * (b[k] as f64 - a[k] as f64)).round() as u8)
}

/// Relative luminance of a colour (Rec. 709 weights), for tests and contrast.
pub fn luminance(c: Rgb) -> f64 {
    0.2126 * c[0] as f64 + 0.7152 * c[1] as f64 + 0.0722 * c[2] as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_gets_brighter_along_the_scale() {
        let mut last = -1.0;
        for k in 0..=100 {
            let l = luminance(viridis(k as f64 / 100.0));
            assert!(l > last, "{k}");
            last = l;
        }
        assert_eq!(viridis(-1.0), VIRIDIS[0]);
        assert_eq!(viridis(f64::NAN), VIRIDIS[0]);
        assert_eq!(viridis(2.0), VIRIDIS[8]);
    }

    #[test]
    fn text_draws_inside_its_box_and_the_png_decodes() {
        let mut c = Canvas::new(64, 20, WHITE);
        c.text(2, 2, "1e-3", 1, Align::Left, BLACK);
        let inked: Vec<(u32, u32)> = (0..20)
            .flat_map(|y| (0..64).map(move |x| (x, y)))
            .filter(|&(x, y)| c.get(x, y) == BLACK)
            .collect();
        assert!(inked.len() > 20);
        assert!(
            inked
                .iter()
                .all(|&(x, y)| (2..34).contains(&x) && (2..10).contains(&y))
        );
        let mut bytes = Vec::new();
        c.write_png(&mut bytes).unwrap();
        let mut dec = png::Decoder::new(std::io::Cursor::new(bytes))
            .read_info()
            .unwrap();
        let mut buf = vec![0; dec.output_buffer_size().unwrap()];
        let info = dec.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (64, 20));
        assert_eq!(&buf[..info.buffer_size()], &c.rgb[..]);
    }
}
