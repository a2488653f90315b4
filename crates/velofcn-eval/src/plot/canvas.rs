//! A small RGB raster with the few drawing operations the plots need (lines, rectangles, 8 x 8 bitmap text),
//! written as PNG.

use crate::EvalError;
use font8x8::UnicodeFonts;
use std::path::Path;

/// An RGB colour.
pub type Rgb = [u8; 3];

/// A `width x height` RGB image, row-major, origin at the top-left.
#[derive(Debug, Clone, PartialEq)]
pub struct Canvas {
    width: usize,
    height: usize,
    px: Vec<u8>,
}

impl Canvas {
    /// A canvas filled with `bg`.
    pub fn new(width: usize, height: usize, bg: Rgb) -> Self {
        let mut px = Vec::with_capacity(width * height * 3);
        for _ in 0..width * height {
            px.extend_from_slice(&bg);
        }
        Self { width, height, px }
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The colour at (x, y), if inside.
    pub fn get(&self, x: usize, y: usize) -> Option<Rgb> {
        (x < self.width && y < self.height).then(|| {
            let k = (y * self.width + x) * 3;
            [self.px[k], self.px[k + 1], self.px[k + 2]]
        })
    }

    /// Sets one pixel; outside pixels are ignored.
    pub fn set(&mut self, x: i64, y: i64, c: Rgb) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let k = (y as usize * self.width + x as usize) * 3;
            self.px[k..k + 3].copy_from_slice(&c);
        }
    }

    /// Fills the rectangle `[x0, x1) x [y0, y1)`, clipped.
    pub fn fill_rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb) {
        for y in y0.max(0)..y1.min(self.height as i64) {
            for x in x0.max(0)..x1.min(self.width as i64) {
                self.set(x, y, c);
            }
        }
    }

    /// A line from (x0, y0) to (x1, y1) in pixel coordinates, `thick` pixels wide (square pen), clipped.
    pub fn line(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, thick: u32, c: Rgb) {
        if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
            return;
        }
        // Keep the step count bounded for lines far outside the canvas.
        let lim = 4.0 * (self.width + self.height) as f64;
        let (x0, y0, x1, y1) = (
            x0.clamp(-lim, lim),
            y0.clamp(-lim, lim),
            x1.clamp(-lim, lim),
            y1.clamp(-lim, lim),
        );
        let steps = (x1 - x0).abs().max((y1 - y0).abs()).ceil().max(1.0) as usize;
        let r = i64::from(thick.max(1)) - 1;
        let lo = -(r / 2);
        let hi = r - r / 2;
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let x = (x0 + t * (x1 - x0)).round() as i64;
            let y = (y0 + t * (y1 - y0)).round() as i64;
            for dy in lo..=hi {
                for dx in lo..=hi {
                    self.set(x + dx, y + dy, c);
                }
            }
        }
    }

    /// Writes `text` with its top-left corner at (x, y), each glyph of the 8 x 8 font (font8x8's ASCII set) drawn
    /// `scale` pixels per dot and 8 `scale` pixels apart; characters outside the set are blanks. Returns the
    /// width written, pixels.
    pub fn text(&mut self, x: i64, y: i64, text: &str, scale: u32, c: Rgb) -> i64 {
        let s = i64::from(scale.max(1));
        let mut cx = x;
        for ch in text.chars() {
            if let Some(rows) = font8x8::BASIC_FONTS.get(ch) {
                for (r, bits) in rows.iter().enumerate() {
                    for b in 0..8 {
                        if bits & (1 << b) != 0 {
                            let (px, py) = (cx + b * s, y + r as i64 * s);
                            self.fill_rect(px, py, px + s, py + s, c);
                        }
                    }
                }
            }
            cx += 8 * s;
        }
        text_width(text, scale)
    }

    /// [`Canvas::text`] on a box of `bg`, 2 `scale` pixels wider than the text on each side, so that it reads
    /// over a picture.
    pub fn label(&mut self, x: i64, y: i64, text: &str, scale: u32, fg: Rgb, bg: Rgb) {
        let (w, h, pad) = (
            text_width(text, scale),
            8 * i64::from(scale.max(1)),
            i64::from(scale.max(1)) * 2,
        );
        self.fill_rect(x - pad, y - pad, x + w + pad, y + h + pad, bg);
        self.text(x, y, text, scale, fg);
    }

    /// Writes the canvas as an 8-bit RGB PNG.
    pub fn save_png(&self, path: &Path) -> Result<(), EvalError> {
        let file = std::fs::File::create(path).map_err(|e| EvalError::io(path, e))?;
        let w = std::io::BufWriter::new(file);
        let png_err = |e| EvalError::Png {
            path: path.to_path_buf(),
            source: e,
        };
        let mut enc = png::Encoder::new(w, self.width as u32, self.height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(png_err)?;
        writer.write_image_data(&self.px).map_err(png_err)?;
        writer.finish().map_err(png_err)
    }
}

/// The width [`Canvas::text`] gives `text`, pixels.
pub fn text_width(text: &str, scale: u32) -> i64 {
    text.chars().count() as i64 * 8 * i64::from(scale.max(1))
}

/// A perceptually ordered colour ramp (dark blue, purple, orange, yellow; like "plasma") for `t` in [0, 1].
pub fn ramp(t: f64) -> Rgb {
    const STOPS: [Rgb; 5] = [
        [13, 8, 135],
        [126, 3, 168],
        [204, 71, 120],
        [248, 149, 64],
        [240, 249, 33],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    std::array::from_fn(|k| {
        (f64::from(a[k]) + f * (f64::from(b[k]) - f64::from(a[k]))).round() as u8
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_and_rect_hit_the_expected_pixels() {
        let mut c = Canvas::new(10, 8, [0, 0, 0]);
        c.line(0.0, 0.0, 9.0, 0.0, 1, [255, 0, 0]);
        assert!((0..10).all(|x| c.get(x, 0) == Some([255, 0, 0])));
        assert_eq!(c.get(0, 1), Some([0, 0, 0]));
        c.line(2.0, 1.0, 2.0, 7.0, 1, [0, 255, 0]);
        assert!((1..8).all(|y| c.get(2, y) == Some([0, 255, 0])));
        c.fill_rect(5, 5, 100, 100, [0, 0, 255]);
        assert_eq!(c.get(9, 7), Some([0, 0, 255]));
        assert_eq!(c.get(4, 5), Some([0, 0, 0]));
        // Far outside and non-finite lines draw nothing and do not hang.
        c.line(-1e12, -1e12, -1e11, -1e12, 3, [9, 9, 9]);
        c.line(f64::NAN, 0.0, 1.0, 1.0, 1, [9, 9, 9]);
        assert_eq!(c.get(0, 0), Some([255, 0, 0]));
    }

    /// "1" of the 8 x 8 font: its dots land where the glyph's bits say, scaled, and nothing else is drawn.
    #[test]
    fn text_draws_the_glyph_bits() {
        let glyph = font8x8::BASIC_FONTS.get('1').unwrap();
        let mut c = Canvas::new(40, 20, [0, 0, 0]);
        assert_eq!(c.text(3, 2, "1 ", 2, [255, 255, 255]), 32);
        for y in 0..20 {
            for x in 0..40 {
                let on = (3..19).contains(&x)
                    && (2..18).contains(&y)
                    && glyph[(y - 2) / 2] & (1 << ((x - 3) / 2)) != 0;
                let want = if on { [255, 255, 255] } else { [0, 0, 0] };
                assert_eq!(c.get(x, y), Some(want), "({x}, {y})");
            }
        }
        assert_eq!(text_width("1 ", 2), 32);
    }

    #[test]
    fn ramp_is_monotone_in_brightness_and_clamped() {
        let lum = |c: Rgb| 0.3 * f64::from(c[0]) + 0.59 * f64::from(c[1]) + 0.11 * f64::from(c[2]);
        let mut prev = -1.0;
        for i in 0..=20 {
            let l = lum(ramp(i as f64 / 20.0));
            assert!(l > prev, "{i}");
            prev = l;
        }
        assert_eq!(ramp(-3.0), ramp(0.0));
        assert_eq!(ramp(f64::NAN), ramp(0.0));
        assert_eq!(ramp(7.0), ramp(1.0));
    }

    #[test]
    fn png_round_trip() {
        let dir = std::env::temp_dir().join(format!("velofcn-eval-canvas-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("c.png");
        let mut c = Canvas::new(3, 2, [1, 2, 3]);
        c.set(2, 1, [200, 100, 50]);
        c.save_png(&path).unwrap();
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size().unwrap()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (3, 2));
        assert_eq!(&buf[..3], &[1, 2, 3]);
        assert_eq!(&buf[15..18], &[200, 100, 50]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
