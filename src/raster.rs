//! A small RGB raster canvas for the pictures the program writes as PNG (the crack patterns):
//! filled convex polygons and thick line segments with opacity, in pixel coordinates, encoded
//! with the `png` crate.

use std::path::Path;

/// An RGB canvas, row-major from the top-left pixel, white on creation.
pub struct Canvas {
    /// Width (px).
    pub width: usize,
    /// Height (px).
    pub height: usize,
    /// Pixels, 3 bytes each.
    pub rgb: Vec<u8>,
}

/// A colour and an opacity in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Paint {
    /// Red, green, blue.
    pub rgb: [u8; 3],
    /// Opacity.
    pub alpha: f64,
}

impl Canvas {
    /// A white canvas.
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            rgb: vec![255; 3 * width * height],
        }
    }

    fn blend(&mut self, x: usize, y: usize, p: Paint) {
        let k = 3 * (y * self.width + x);
        for c in 0..3 {
            let old = self.rgb[k + c] as f64;
            self.rgb[k + c] = (old + p.alpha * (p.rgb[c] as f64 - old)).round().clamp(0.0, 255.0) as u8;
        }
    }

    /// Fills a convex polygon (any orientation): every pixel whose centre lies inside.
    pub fn fill_convex(&mut self, poly: &[[f64; 2]], p: Paint) {
        if poly.len() < 3 {
            return;
        }
        let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for v in poly {
            x0 = x0.min(v[0]);
            y0 = y0.min(v[1]);
            x1 = x1.max(v[0]);
            y1 = y1.max(v[1]);
        }
        let area: f64 = (0..poly.len())
            .map(|i| {
                let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
                a[0] * b[1] - b[0] * a[1]
            })
            .sum();
        let s = area.signum();
        let (ix0, iy0) = (x0.floor().max(0.0) as usize, y0.floor().max(0.0) as usize);
        let ix1 = (x1.ceil() as usize).min(self.width);
        let iy1 = (y1.ceil() as usize).min(self.height);
        for y in iy0..iy1 {
            for x in ix0..ix1 {
                let c = [x as f64 + 0.5, y as f64 + 0.5];
                let inside = (0..poly.len()).all(|i| {
                    let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
                    s * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])) >= 0.0
                });
                if inside {
                    self.blend(x, y, p);
                }
            }
        }
    }

    /// Draws a segment of width `w` px: every pixel whose centre is within w/2 of it.
    pub fn line(&mut self, a: [f64; 2], b: [f64; 2], w: f64, p: Paint) {
        let r = 0.5 * w.max(1.0);
        let x0 = (a[0].min(b[0]) - r).floor().max(0.0) as usize;
        let y0 = (a[1].min(b[1]) - r).floor().max(0.0) as usize;
        let x1 = ((a[0].max(b[0]) + r).ceil() as usize).min(self.width);
        let y1 = ((a[1].max(b[1]) + r).ceil() as usize).min(self.height);
        let d = [b[0] - a[0], b[1] - a[1]];
        let l2 = d[0] * d[0] + d[1] * d[1];
        for y in y0..y1 {
            for x in x0..x1 {
                let c = [x as f64 + 0.5 - a[0], y as f64 + 0.5 - a[1]];
                let t = if l2 > 0.0 {
                    ((c[0] * d[0] + c[1] * d[1]) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (ex, ey) = (c[0] - t * d[0], c[1] - t * d[1]);
                if ex * ex + ey * ey <= r * r {
                    self.blend(x, y, p);
                }
            }
        }
    }

    /// Writes the canvas as an 8-bit RGB PNG.
    pub fn save_png(&self, path: &Path) -> std::io::Result<()> {
        let file = std::fs::File::create(path)?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), self.width as u32, self.height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(std::io::Error::other)?;
        w.write_image_data(&self.rgb).map_err(std::io::Error::other)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filled_square_covers_its_pixels_only() {
        let mut c = Canvas::new(10, 10);
        let black = Paint {
            rgb: [0, 0, 0],
            alpha: 1.0,
        };
        c.fill_convex(&[[2.0, 2.0], [6.0, 2.0], [6.0, 6.0], [2.0, 6.0]], black);
        let dark = c.rgb.chunks(3).filter(|p| p[0] == 0).count();
        assert_eq!(dark, 16);
        // Half opacity over white is mid grey.
        let mut g = Canvas::new(1, 1);
        g.fill_convex(
            &[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
            Paint {
                rgb: [0, 0, 0],
                alpha: 0.5,
            },
        );
        assert_eq!(g.rgb[0], 128);
    }

    #[test]
    fn line_width() {
        let mut c = Canvas::new(20, 20);
        c.line(
            [2.0, 10.0],
            [18.0, 10.0],
            2.0,
            Paint {
                rgb: [0, 0, 0],
                alpha: 1.0,
            },
        );
        let col: Vec<u8> = (0..20).map(|y| c.rgb[3 * (y * 20 + 10)]).collect();
        assert_eq!(col.iter().filter(|&&v| v == 0).count(), 2);
    }
}
