//! A small RGB rasteriser: lines, dots, bitmap text, points, and PNG encoding.

use super::{Rgb, Shape, font};

/// An RGB image being drawn.
#[derive(Debug, Clone)]
pub struct Canvas {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    pixels: Vec<u8>,
}

impl Canvas {
    /// A canvas filled with `background`.
    pub fn new(width: usize, height: usize, background: Rgb) -> Self {
        let pixels = background
            .iter()
            .copied()
            .cycle()
            .take(width * height * 3)
            .collect();
        Self {
            width,
            height,
            pixels,
        }
    }

    /// Sets one pixel (outside the canvas: nothing).
    pub fn put(&mut self, x: i64, y: i64, c: Rgb) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            self.pixels[i..i + 3].copy_from_slice(&c);
        }
    }

    /// The colour of a pixel.
    pub fn get(&self, x: usize, y: usize) -> Rgb {
        let i = (y * self.width + x) * 3;
        [self.pixels[i], self.pixels[i + 1], self.pixels[i + 2]]
    }

    /// A filled disc.
    pub fn disc(&mut self, cx: f64, cy: f64, r: f64, c: Rgb) {
        let ri = r.ceil() as i64;
        let (x0, y0) = (cx.round() as i64, cy.round() as i64);
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                if (dx * dx + dy * dy) as f64 <= r * r + 0.25 {
                    self.put(x0 + dx, y0 + dy, c);
                }
            }
        }
    }

    /// A line of `width` pixels, optionally dashed.
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), c: Rgb, width: f64, dashed: bool) {
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let steps = (len.ceil() as usize).max(1);
        let r = (width / 2.0).max(0.5);
        for i in 0..=steps {
            if dashed && (i / 6) % 5 >= 3 {
                continue;
            }
            let t = i as f64 / steps as f64;
            let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            if r <= 0.75 {
                self.put(x.round() as i64, y.round() as i64, c);
            } else {
                self.disc(x, y, r - 0.5, c);
            }
        }
    }

    /// Text in the bitmap font, `scale` pixels per font pixel, anchored by `align` (0 start,
    /// 1 centre, 2 end) at its baseline; `vertical` runs it upwards.
    pub fn text(&mut self, at: (f64, f64), s: &str, scale: usize, align: u8, vertical: bool) {
        let n = s.chars().count();
        let adv = 6 * scale;
        let total = (n * adv) as f64;
        let shift = match align {
            1 => total / 2.0,
            2 => total,
            _ => 0.0,
        };
        for (i, ch) in s.chars().enumerate() {
            let g = font::glyph(ch);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..5 {
                    if bits & (1 << (4 - col)) == 0 {
                        continue;
                    }
                    for sy in 0..scale {
                        for sx in 0..scale {
                            let u = i as f64 * adv as f64 - shift + (col * scale + sx) as f64;
                            let v = ((row * scale + sy) as f64) - (7 * scale) as f64;
                            let (x, y) = if vertical {
                                (at.0 + v + (7 * scale) as f64 / 2.0, at.1 - u)
                            } else {
                                (at.0 + u, at.1 + v)
                            };
                            self.put(x.round() as i64, y.round() as i64, [0, 0, 0]);
                        }
                    }
                }
            }
        }
    }

    pub(crate) fn draw(&mut self, shapes: &[Shape]) {
        for s in shapes {
            match s {
                Shape::Line {
                    a,
                    b,
                    color,
                    width,
                    dashed,
                } => self.line(*a, *b, *color, *width, *dashed),
                Shape::Dot { at, color, r } => self.disc(at.0, at.1, *r, *color),
                Shape::Text {
                    at,
                    text,
                    size,
                    align,
                    vertical,
                } => {
                    let scale = if *size >= 12.0 { 2 } else { 1 };
                    self.text(*at, text, scale, *align, *vertical)
                }
            }
        }
    }

    /// The image as PNG bytes (8-bit RGB).
    pub fn to_png(&self) -> Vec<u8> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width as u32, self.height as u32);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            if let Ok(mut w) = enc.write_header() {
                let _ = w.write_image_data(&self.pixels);
            }
        }
        out
    }
}
