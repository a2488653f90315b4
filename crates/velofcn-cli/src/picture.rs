//! Small RGB pictures written as PNG: colour-mapped planes of a point map (the paper's Fig. 1(a) shows the `d`
//! channel this way), maps of network outputs, and simple overlays.
// A toolbox shared by several subcommands: not every build of the binary uses every item.
#![allow(dead_code)]

use anyhow::{Context, Result, bail};
use std::path::Path;

/// How a value in `[lo, hi]` becomes a colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Colormap {
    /// MATLAB's jet: dark blue (lo) - cyan - yellow - dark red (hi), as in Fig. 1.
    Jet,
    /// Black (lo) to white (hi).
    Gray,
}

impl Colormap {
    /// The colour of `t` in `[0, 1]` (clamped).
    pub fn rgb(self, t: f32) -> [u8; 3] {
        let t = if t.is_finite() {
            t.clamp(0.0, 1.0)
        } else {
            0.0
        };
        let to_u8 = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
        match self {
            Self::Gray => [to_u8(t); 3],
            Self::Jet => {
                // Each channel is a trapezoid over t: blue peaks at 0.25, green at 0.5, red at 0.75.
                let f = |c: f32| (1.5 - (4.0 * t - c).abs()).clamp(0.0, 1.0);
                [to_u8(f(3.0)), to_u8(f(2.0)), to_u8(f(1.0))]
            }
        }
    }
}

/// How values are spread over the colour map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transfer {
    /// Evenly in the value.
    Linear,
    /// Evenly in the logarithm of the value (for ranges: a car at 5 m and one at 50 m both get distinct colours);
    /// values <= 0 are empty.
    Log,
}

/// How [`RgbImage::from_plane`] maps values to colours.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneStyle {
    /// The colour map.
    pub colormap: Colormap,
    /// The values drawn at the two ends of the map; `None`: the min and max of the non-empty cells.
    pub range: Option<(f32, f32)>,
    /// Linear or logarithmic colour spacing.
    pub transfer: Transfer,
    /// Whether cells whose value is exactly 0 are empty (true for the point map's planes, whose empty cells are 0).
    pub zero_is_empty: bool,
    /// The colour of empty (and non-finite) cells.
    pub empty: [u8; 3],
}

impl Default for PlaneStyle {
    /// Jet, linear over the data's own range, zero cells empty and black.
    fn default() -> Self {
        Self {
            colormap: Colormap::Jet,
            range: None,
            transfer: Transfer::Linear,
            zero_is_empty: true,
            empty: [0, 0, 0],
        }
    }
}

/// An 8-bit RGB picture, row-major, `(x, y)` = (column, row) from the top-left corner.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width * height * 3` bytes.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// A picture filled with one colour.
    pub fn new(width: usize, height: usize, fill: [u8; 3]) -> Self {
        let mut data = Vec::with_capacity(width * height * 3);
        for _ in 0..width * height {
            data.extend_from_slice(&fill);
        }
        Self {
            width,
            height,
            data,
        }
    }

    /// One pixel per cell of a `rows x cols` row-major plane. `mask` (same size, non-zero = filled) marks the
    /// empty cells, as do non-finite values and, with `style.zero_is_empty`, zeros.
    pub fn from_plane(
        plane: &[f32],
        rows: usize,
        cols: usize,
        mask: Option<&[f32]>,
        style: &PlaneStyle,
    ) -> Result<Self> {
        if plane.len() != rows * cols {
            bail!("plane has {} values, expected {rows} x {cols}", plane.len());
        }
        if mask.is_some_and(|m| m.len() != plane.len()) {
            bail!("mask and plane sizes differ");
        }
        let log = style.transfer == Transfer::Log;
        let filled = |k: usize| {
            let v = plane[k];
            v.is_finite()
                && !(style.zero_is_empty && v == 0.0)
                && !(log && v <= 0.0)
                && mask.is_none_or(|m| m[k] != 0.0)
        };
        let f = |v: f32| {
            if log {
                v.max(f32::MIN_POSITIVE).ln()
            } else {
                v
            }
        };
        let (lo, hi) = style.range.map(|(a, b)| (f(a), f(b))).unwrap_or_else(|| {
            (0..plane.len())
                .filter(|&k| filled(k))
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), k| {
                    (a.min(f(plane[k])), b.max(f(plane[k])))
                })
        });
        let span = if hi > lo { hi - lo } else { 1.0 };
        let mut img = Self::new(cols, rows, style.empty);
        for k in (0..plane.len()).filter(|&k| filled(k)) {
            let c = style.colormap.rgb((f(plane[k]) - lo) / span);
            img.data[k * 3..k * 3 + 3].copy_from_slice(&c);
        }
        Ok(img)
    }

    /// The colour at `(x, y)`, `None` outside the picture.
    pub fn get(&self, x: usize, y: usize) -> Option<[u8; 3]> {
        (x < self.width && y < self.height).then(|| {
            let k = (y * self.width + x) * 3;
            [self.data[k], self.data[k + 1], self.data[k + 2]]
        })
    }

    /// Sets the colour at `(x, y)`; points outside the picture are ignored (so overlays may run off the edge).
    pub fn put(&mut self, x: i64, y: i64, rgb: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let k = (y as usize * self.width + x as usize) * 3;
            self.data[k..k + 3].copy_from_slice(&rgb);
        }
    }

    /// Each pixel repeated `sx` times across and `sy` times down (nearest neighbour).
    pub fn scaled(&self, sx: usize, sy: usize) -> Self {
        let (sx, sy) = (sx.max(1), sy.max(1));
        let mut out = Self::new(self.width * sx, self.height * sy, [0; 3]);
        for y in 0..out.height {
            for x in 0..out.width {
                let s = ((y / sy) * self.width + x / sx) * 3;
                let d = (y * out.width + x) * 3;
                out.data[d..d + 3].copy_from_slice(&self.data[s..s + 3]);
            }
        }
        out
    }

    /// Stacks pictures top to bottom (widths may differ; the rest is filled with `fill`).
    pub fn stack(images: &[&RgbImage], fill: [u8; 3]) -> Self {
        let width = images.iter().map(|i| i.width).max().unwrap_or(0);
        let height = images.iter().map(|i| i.height).sum();
        let mut out = Self::new(width, height, fill);
        let mut top = 0;
        for img in images {
            for y in 0..img.height {
                let d = ((top + y) * width) * 3;
                let s = y * img.width * 3;
                out.data[d..d + img.width * 3].copy_from_slice(&img.data[s..s + img.width * 3]);
            }
            top += img.height;
        }
        out
    }

    /// Writes the picture as an 8-bit RGB PNG.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        let file =
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let w = u32::try_from(self.width).context("picture too wide")?;
        let h = u32::try_from(self.height).context("picture too tall")?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc
            .write_header()
            .with_context(|| format!("writing {}", path.display()))?;
        writer
            .write_image_data(&self.data)
            .with_context(|| format!("writing {}", path.display()))?;
        writer
            .finish()
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(())
    }
}

/// Writes a `rows x cols` plane as a colour-mapped PNG, each cell drawn as `scale_x x scale_y` pixels, with the
/// default [`PlaneStyle`] (zeros and non-finite values are empty and black; the range is the data's own).
pub fn write_plane_png(
    path: &Path,
    plane: &[f32],
    rows: usize,
    cols: usize,
    scale_x: usize,
    scale_y: usize,
    colormap: Colormap,
) -> Result<()> {
    let style = PlaneStyle {
        colormap,
        ..PlaneStyle::default()
    };
    RgbImage::from_plane(plane, rows, cols, None, &style)?
        .scaled(scale_x, scale_y)
        .save_png(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jet_runs_blue_to_red() {
        assert_eq!(Colormap::Jet.rgb(0.0), [0, 0, 128]);
        assert_eq!(Colormap::Jet.rgb(0.5), [128, 255, 128]);
        assert_eq!(Colormap::Jet.rgb(1.0), [128, 0, 0]);
        assert_eq!(Colormap::Jet.rgb(f32::NAN), Colormap::Jet.rgb(0.0));
        assert_eq!(Colormap::Gray.rgb(2.0), [255; 3]);
    }

    #[test]
    fn plane_colours_skip_empty_cells_and_use_the_data_range() {
        let plane = [0.0, 10.0, 20.0, f32::NAN, 30.0, 5.0];
        let mask = [1.0, 1.0, 1.0, 1.0, 1.0, 0.0];
        let img = RgbImage::from_plane(&plane, 2, 3, Some(&mask), &PlaneStyle::default()).unwrap();
        assert_eq!((img.width, img.height), (3, 2));
        assert_eq!(img.get(0, 0), Some([0, 0, 0])); // zero: empty
        assert_eq!(img.get(1, 0), Some(Colormap::Jet.rgb(0.0))); // the minimum, 10
        assert_eq!(img.get(2, 0), Some(Colormap::Jet.rgb(0.5)));
        assert_eq!(img.get(0, 1), Some([0, 0, 0])); // NaN
        assert_eq!(img.get(1, 1), Some(Colormap::Jet.rgb(1.0)));
        assert_eq!(img.get(2, 1), Some([0, 0, 0])); // masked out
        assert!(RgbImage::from_plane(&plane, 3, 3, None, &PlaneStyle::default()).is_err());
    }

    #[test]
    fn log_transfer_spaces_decades_evenly() {
        let plane = [1.0, 10.0, 100.0, -1.0];
        let style = PlaneStyle {
            transfer: Transfer::Log,
            ..PlaneStyle::default()
        };
        let img = RgbImage::from_plane(&plane, 1, 4, None, &style).unwrap();
        assert_eq!(img.get(0, 0), Some(Colormap::Jet.rgb(0.0)));
        assert_eq!(img.get(1, 0), Some(Colormap::Jet.rgb(0.5)));
        assert_eq!(img.get(2, 0), Some(Colormap::Jet.rgb(1.0)));
        assert_eq!(img.get(3, 0), Some([0, 0, 0]));
        let fixed = PlaneStyle {
            range: Some((1.0, 10_000.0)),
            ..style
        };
        let img = RgbImage::from_plane(&plane, 1, 4, None, &fixed).unwrap();
        assert_eq!(img.get(2, 0), Some(Colormap::Jet.rgb(0.5)));
    }

    #[test]
    fn scaling_stacking_and_png_round_trip() {
        let mut img = RgbImage::new(2, 1, [1, 2, 3]);
        img.put(1, 0, [9, 9, 9]);
        img.put(-1, 5, [7, 7, 7]); // ignored
        let big = img.scaled(2, 3);
        assert_eq!((big.width, big.height), (4, 3));
        assert_eq!(big.get(1, 2), Some([1, 2, 3]));
        assert_eq!(big.get(2, 0), Some([9, 9, 9]));
        let both = RgbImage::stack(&[&img, &big], [0; 3]);
        assert_eq!((both.width, both.height), (4, 4));
        assert_eq!(both.get(3, 0), Some([0, 0, 0]));
        let path = std::env::temp_dir().join(format!("velofcn-picture-{}.png", std::process::id()));
        both.save_png(&path).unwrap();
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let mut reader = dec.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (4, 4));
        assert_eq!(&buf[..info.buffer_size()], &both.data[..]);
        std::fs::remove_file(&path).unwrap();
    }
}
