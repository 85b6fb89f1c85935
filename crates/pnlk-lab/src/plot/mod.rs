//! Line charts drawn by pnlk itself, as SVG (text) and PNG (a small rasteriser with a bitmap
//! font, so no system fonts are needed): axes with ticks and units, a legend, optional log
//! scales, and a labelled threshold line.

mod font;
pub mod raster;
mod svg;

pub use raster::Canvas;

/// An RGB colour.
pub type Rgb = [u8; 3];

/// Colours of successive series.
pub const PALETTE: [Rgb; 8] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [255, 127, 14],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
];

/// One line of a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Its legend entry.
    pub name: String,
    /// Its points, in data units (non-finite points are skipped).
    pub points: Vec<(f64, f64)>,
    /// Drawn dashed.
    pub dashed: bool,
}

/// A line chart.
#[derive(Debug, Clone, Default)]
pub struct Chart {
    /// The title above the plot.
    pub title: String,
    /// The x axis label, with its unit.
    pub x_label: String,
    /// The y axis label, with its unit.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
    /// Logarithmic axes.
    pub log_x: bool,
    pub log_y: bool,
    /// A fixed y range (otherwise from the data).
    pub y_range: Option<(f64, f64)>,
    /// A horizontal reference line and its label (a success threshold, say).
    pub h_line: Option<(f64, String)>,
    /// A vertical reference line and its label (a ground-truth angle, say).
    pub v_line: Option<(f64, String)>,
}

/// What a chart is drawn from, in pixels; both back ends draw the same list.
#[derive(Debug, Clone)]
pub(crate) enum Shape {
    Line {
        a: (f64, f64),
        b: (f64, f64),
        color: Rgb,
        width: f64,
        dashed: bool,
    },
    Dot {
        at: (f64, f64),
        color: Rgb,
        r: f64,
    },
    /// Text anchored at its start (`align` 0), centre (1) or end (2); `vertical` turns it 90°
    /// counter-clockwise.
    Text {
        at: (f64, f64),
        text: String,
        size: f64,
        align: u8,
        vertical: bool,
    },
}

const PLOT_W: f64 = 560.0;
const H: f64 = 500.0;
const LEFT: f64 = 80.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 60.0;
/// Pixels per character of 12-point text (the raster font at scale 2).
const CHAR_W: f64 = 12.0;

/// "Nice" tick positions covering `[lo, hi]`.
fn linear_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = (hi - lo).max(1e-12);
    let raw = span / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= 10.0 + 1e-9)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() * step;
    (0..)
        .map(|i| first + i as f64 * step)
        .take_while(|v| *v <= hi + step * 1e-9)
        .collect()
}

fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let (a, b) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    (a..=b)
        .map(|e| 10f64.powi(e))
        .filter(|v| *v >= lo * 0.999 && *v <= hi * 1.001)
        .collect()
}

fn label(v: f64, log: bool) -> String {
    if log {
        let e = v.log10().round() as i32;
        if (-2..=3).contains(&e) {
            return format!("{}", v);
        }
        let sup: String = e
            .to_string()
            .chars()
            .map(|c| match c {
                '-' => '⁻',
                '0' => '⁰',
                '1' => '¹',
                '2' => '²',
                '3' => '³',
                '4' => '⁴',
                '5' => '⁵',
                '6' => '⁶',
                c => c,
            })
            .collect();
        return format!("10{sup}");
    }
    let s = format!("{:.4}", v);
    let s = s.trim_end_matches('0').trim_end_matches('.').to_string();
    if s == "-0" { "0".into() } else { s }
}

impl Chart {
    fn range(&self, x: bool) -> (f64, f64) {
        let log = if x { self.log_x } else { self.log_y };
        let vals = self
            .series
            .iter()
            .flat_map(|s| s.points.iter())
            .map(|p| if x { p.0 } else { p.1 })
            .chain(if x {
                self.v_line.as_ref().map(|v| v.0)
            } else {
                self.h_line.as_ref().map(|h| h.0)
            })
            .filter(|v| v.is_finite() && (!log || *v > 0.0));
        let (mut lo, mut hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        if let (false, Some(r)) = (x, self.y_range) {
            return r;
        }
        if !lo.is_finite() {
            return if log { (1.0, 10.0) } else { (0.0, 1.0) };
        }
        if log {
            lo = 10f64.powf(lo.log10().floor());
            hi = 10f64.powf(hi.log10().ceil());
            if hi <= lo {
                hi = lo * 10.0;
            }
        } else {
            if hi - lo < 1e-12 {
                hi = lo + 1.0;
            }
            if !x {
                let pad = 0.05 * (hi - lo);
                lo -= pad;
                hi += pad;
            }
        }
        (lo, hi)
    }

    /// The image width: the plot plus room for the longest legend entry and the title.
    fn width(&self) -> f64 {
        let legend = self
            .series
            .iter()
            .map(|s| s.name.chars().count())
            .max()
            .unwrap_or(0) as f64;
        let right = 60.0 + legend * CHAR_W;
        let title = self.title.chars().count() as f64 * CHAR_W + 40.0;
        (LEFT + PLOT_W + right).max(title)
    }

    pub(crate) fn shapes(&self) -> Vec<Shape> {
        let (x0, x1) = self.range(true);
        let (y0, y1) = self.range(false);
        let (pw, ph) = (PLOT_W, H - TOP - BOTTOM);
        let w = self.width();
        let tx = |v: f64| -> f64 {
            let f = if self.log_x {
                (v.log10() - x0.log10()) / (x1.log10() - x0.log10())
            } else {
                (v - x0) / (x1 - x0)
            };
            LEFT + f * pw
        };
        let ty = |v: f64| -> f64 {
            let f = if self.log_y {
                (v.log10() - y0.log10()) / (y1.log10() - y0.log10())
            } else {
                (v - y0) / (y1 - y0)
            };
            TOP + (1.0 - f) * ph
        };
        let black = [0, 0, 0];
        let grey = [220, 220, 220];
        let mut out = Vec::new();
        let line = |a, b, color, width, dashed| Shape::Line {
            a,
            b,
            color,
            width,
            dashed,
        };
        let text = |at, t: &str, size, align, vertical| Shape::Text {
            at,
            text: t.to_string(),
            size,
            align,
            vertical,
        };
        // Grid and ticks.
        let xt = if self.log_x {
            log_ticks(x0, x1)
        } else {
            linear_ticks(x0, x1)
        };
        let yt = if self.log_y {
            log_ticks(y0, y1)
        } else {
            linear_ticks(y0, y1)
        };
        for &v in &xt {
            let x = tx(v);
            out.push(line((x, TOP), (x, TOP + ph), grey, 1.0, false));
            out.push(line((x, TOP + ph), (x, TOP + ph + 5.0), black, 1.0, false));
            out.push(text(
                (x, TOP + ph + 20.0),
                &label(v, self.log_x),
                12.0,
                1,
                false,
            ));
        }
        for &v in &yt {
            let y = ty(v);
            out.push(line((LEFT, y), (LEFT + pw, y), grey, 1.0, false));
            out.push(line((LEFT - 5.0, y), (LEFT, y), black, 1.0, false));
            out.push(text(
                (LEFT - 8.0, y + 4.0),
                &label(v, self.log_y),
                12.0,
                2,
                false,
            ));
        }
        // Axes box.
        for (a, b) in [
            ((LEFT, TOP), (LEFT + pw, TOP)),
            ((LEFT + pw, TOP), (LEFT + pw, TOP + ph)),
            ((LEFT + pw, TOP + ph), (LEFT, TOP + ph)),
            ((LEFT, TOP + ph), (LEFT, TOP)),
        ] {
            out.push(line(a, b, black, 1.0, false));
        }
        out.push(text((w / 2.0, 24.0), &self.title, 12.0, 1, false));
        out.push(text(
            (LEFT + pw / 2.0, H - 14.0),
            &self.x_label,
            13.0,
            1,
            false,
        ));
        out.push(text((22.0, TOP + ph / 2.0), &self.y_label, 13.0, 1, true));
        // Reference lines.
        let red = [180, 0, 0];
        if let Some((v, l)) = &self.h_line {
            let y = ty(*v);
            out.push(line((LEFT, y), (LEFT + pw, y), red, 1.0, true));
            out.push(text((LEFT + pw - 4.0, y - 5.0), l, 11.0, 2, false));
        }
        if let Some((v, l)) = &self.v_line {
            let x = tx(*v);
            out.push(line((x, TOP), (x, TOP + ph), red, 1.0, true));
            out.push(text((x + 4.0, TOP + 14.0), l, 11.0, 0, false));
        }
        // Series and legend.
        let inside = |p: &(f64, f64)| {
            p.0.is_finite()
                && p.1.is_finite()
                && (!self.log_x || p.0 > 0.0)
                && (!self.log_y || p.1 > 0.0)
        };
        for (i, s) in self.series.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|p| inside(p))
                .map(|p| (tx(p.0), ty(p.1).clamp(TOP, TOP + ph)))
                .collect();
            for w in pts.windows(2) {
                out.push(line(w[0], w[1], color, 2.0, s.dashed));
            }
            for p in &pts {
                out.push(Shape::Dot {
                    at: *p,
                    color,
                    r: 3.0,
                });
            }
            let ly = TOP + 12.0 + 20.0 * i as f64;
            let lx = LEFT + pw + 12.0;
            out.push(line((lx, ly), (lx + 24.0, ly), color, 2.0, s.dashed));
            out.push(text((lx + 30.0, ly + 4.0), &s.name, 12.0, 0, false));
        }
        out
    }

    /// The chart as an SVG document.
    pub fn to_svg(&self) -> String {
        svg::render(&self.shapes(), self.width(), H)
    }

    /// The chart as PNG bytes.
    pub fn to_png(&self) -> Vec<u8> {
        let mut c = Canvas::new(self.width().ceil() as usize, H as usize, [255, 255, 255]);
        c.draw(&self.shapes());
        c.to_png()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart() -> Chart {
        Chart {
            title: "t".into(),
            x_label: "angle (degrees)".into(),
            y_label: "success (%)".into(),
            series: vec![Series {
                name: "LK".into(),
                points: vec![(0.0, 100.0), (45.0, 50.0), (90.0, 0.0)],
                dashed: false,
            }],
            y_range: Some((0.0, 100.0)),
            h_line: Some((50.0, "threshold".into())),
            ..Default::default()
        }
    }

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(
            linear_ticks(0.0, 90.0),
            vec![0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0]
        );
        let t = linear_ticks(0.0, 1.0);
        assert_eq!(t.len(), 11);
        assert!((t[10] - 1.0).abs() < 1e-12);
        assert_eq!(log_ticks(500.0, 1e6), vec![1e3, 1e4, 1e5, 1e6]);
        assert_eq!(label(1e6, true), "10⁶");
        assert_eq!(label(0.5, false), "0.5");
    }

    #[test]
    fn svg_has_the_labels_the_legend_and_the_points() {
        let s = chart().to_svg();
        for t in [
            "angle (degrees)",
            "success (%)",
            ">LK<",
            "threshold",
            ">90<",
        ] {
            assert!(s.contains(t), "{t} missing");
        }
        assert_eq!(s.matches("<circle").count(), 3);
    }

    #[test]
    fn png_puts_the_series_where_the_data_is() {
        let c = chart();
        let mut canvas = Canvas::new(c.width().ceil() as usize, H as usize, [255, 255, 255]);
        canvas.draw(&c.shapes());
        // (0, 100) is the plot's top-left corner, drawn in the first series' colour.
        assert_eq!(canvas.get(LEFT as usize, TOP as usize + 1), PALETTE[0]);
        // (90, 0) is the bottom-right corner.
        assert_eq!(
            canvas.get((LEFT + PLOT_W) as usize - 1, (H - BOTTOM) as usize - 1),
            PALETTE[0]
        );
        assert!(c.to_png().starts_with(b"\x89PNG"));
    }
}
