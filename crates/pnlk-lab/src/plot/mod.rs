//! Line charts drawn with plotters, as SVG (text) and PNG (anti-aliased, with a TrueType font
//! compiled in: Ubuntu Light from `epaint_default_fonts`, so no system fonts are needed):
//! axes with ticks and units, a legend beside the plot, optional log scales, and labelled
//! reference lines. [`Picture`] is the pixel canvas of `render`'s pictures.

use plotters::coord::Shift;
use plotters::coord::combinators::IntoLogRange;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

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

/// The font family every text is drawn in.
const FONT: &str = "sans-serif";

/// Registers the compiled-in font with plotters (once per process).
fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType font, so this cannot fail; were it to, texts would
        // be left out of PNGs and nothing else.
        let _ = plotters::style::register_font(
            FONT,
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        );
    });
}

fn color(c: Rgb) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

/// The plot's size in pixels; the legend goes to its right.
const PLOT_W: u32 = 640;
const H: u32 = 500;
/// Pixels per character of the legend's text (an upper bound, for the image's width).
const CHAR_W: u32 = 8;

/// A drawing failure, as text (plotters' errors are generic over the backend).
fn drawing<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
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

    /// The image size: the plot plus room for the longest legend entry.
    fn size(&self) -> (u32, u32) {
        let legend = self
            .series
            .iter()
            .map(|s| s.name.chars().count() as u32)
            .max()
            .unwrap_or(0);
        (PLOT_W + 60 + legend * CHAR_W, H)
    }

    /// Draws the chart on `root` with the axes' scales.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        // Text is laid out with the font's metrics, in SVG too.
        register_font();
        root.fill(&WHITE).map_err(drawing)?;
        let (plot, legend) = root.split_horizontally(PLOT_W);
        let (x0, x1) = self.range(true);
        let (y0, y1) = self.range(false);
        match (self.log_x, self.log_y) {
            (false, false) => self.plot(&plot, x0..x1, y0..y1)?,
            (true, false) => self.plot(&plot, (x0..x1).log_scale(), y0..y1)?,
            (false, true) => self.plot(&plot, x0..x1, (y0..y1).log_scale())?,
            (true, true) => self.plot(&plot, (x0..x1).log_scale(), (y0..y1).log_scale())?,
        }
        // The legend, beside the plot: a line segment in the series' style and its name.
        for (i, s) in self.series.iter().enumerate() {
            let style = color(PALETTE[i % PALETTE.len()]).stroke_width(2);
            let y = 52 + 22 * i as i32;
            let segment = vec![(8, y), (32, y)];
            if s.dashed {
                legend
                    .draw(&DashedPathElement::new(segment, 6, 4, style))
                    .map_err(drawing)?;
            } else {
                legend
                    .draw(&PathElement::new(segment, style))
                    .map_err(drawing)?;
            }
            let text = Text::new(
                s.name.clone(),
                (38, y),
                TextStyle::from((FONT, 14).into_font()).pos(Pos::new(HPos::Left, VPos::Center)),
            );
            legend.draw(&text).map_err(drawing)?;
        }
        root.present().map_err(drawing)
    }

    /// The plot proper: the mesh, the reference lines and the series, on axes `x` and `y`.
    fn plot<DB, X, Y>(&self, area: &DrawingArea<DB, Shift>, x: X, y: Y) -> Result<(), String>
    where
        DB: DrawingBackend,
        X: AsRangedCoord<Value = f64>,
        Y: AsRangedCoord<Value = f64>,
        X::CoordDescType: ValueFormatter<f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        let mut chart = ChartBuilder::on(area)
            .caption(&self.title, (FONT, 17))
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(x, y)
            .map_err(drawing)?;
        let (log_x, log_y) = (self.log_x, self.log_y);
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .axis_desc_style((FONT, 15))
            .label_style((FONT, 13))
            .x_label_formatter(&|v| label(*v, log_x))
            .y_label_formatter(&|v| label(*v, log_y))
            .light_line_style(RGBColor(240, 240, 240))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()
            .map_err(drawing)?;
        let (xr, yr) = (chart.x_range(), chart.y_range());
        let red = RGBColor(180, 0, 0);
        let note = |t: &str, at: (f64, f64), h: HPos| {
            Text::new(
                t.to_string(),
                at,
                TextStyle::from((FONT, 13).into_font())
                    .color(&red)
                    .pos(Pos::new(h, VPos::Bottom)),
            )
        };
        if let Some((v, l)) = &self.h_line {
            let line = vec![(xr.start, *v), (xr.end, *v)];
            chart
                .draw_series(DashedLineSeries::new(line, 8, 5, red.stroke_width(1)))
                .map_err(drawing)?;
            chart
                .draw_series([note(l, (xr.end, *v), HPos::Right)])
                .map_err(drawing)?;
        }
        if let Some((v, l)) = &self.v_line {
            let line = vec![(*v, yr.start), (*v, yr.end)];
            chart
                .draw_series(DashedLineSeries::new(line, 8, 5, red.stroke_width(1)))
                .map_err(drawing)?;
            chart
                .draw_series([note(l, (*v, yr.end), HPos::Left)])
                .map_err(drawing)?;
        }
        let inside = |p: &&(f64, f64)| {
            p.0.is_finite() && p.1.is_finite() && (!log_x || p.0 > 0.0) && (!log_y || p.1 > 0.0)
        };
        for (i, s) in self.series.iter().enumerate() {
            let c = color(PALETTE[i % PALETTE.len()]);
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(inside)
                .map(|&(px, py)| (px, py.clamp(yr.start.min(yr.end), yr.end.max(yr.start))))
                .collect();
            if s.dashed {
                chart
                    .draw_series(DashedLineSeries::new(pts.clone(), 8, 5, c.stroke_width(2)))
                    .map_err(drawing)?;
            } else {
                chart
                    .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                    .map_err(drawing)?;
            }
            chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, 3, c.filled())))
                .map_err(drawing)?;
        }
        Ok(())
    }

    /// The chart as an SVG document.
    pub fn to_svg(&self) -> String {
        let mut s = String::new();
        {
            let root = SVGBackend::with_string(&mut s, self.size()).into_drawing_area();
            // The SVG backend writes into a string, and the font is compiled in: nothing
            // here fails on a chart's content.
            let _ = self.draw(&root);
        }
        s
    }

    /// The chart as PNG bytes.
    pub fn to_png(&self) -> Vec<u8> {
        let mut p = Picture::new(self.size());
        p.draw(|root| self.draw(root));
        p.to_png()
    }
}

/// An RGB image drawn by plotters' bitmap backend, encoded as PNG.
pub struct Picture {
    size: (u32, u32),
    rgb: Vec<u8>,
}

impl Picture {
    /// A white picture of `size` pixels.
    pub fn new(size: (u32, u32)) -> Self {
        register_font();
        Self {
            size,
            rgb: vec![255; size.0 as usize * size.1 as usize * 3],
        }
    }

    /// Draws on the picture through plotters; a drawing error leaves what was drawn.
    pub fn draw(
        &mut self,
        f: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
    ) {
        let root = BitMapBackend::with_buffer(&mut self.rgb, self.size).into_drawing_area();
        let _ = f(&root);
        let _ = root.present();
    }

    /// The colour at `(x, y)`.
    pub fn get(&self, x: u32, y: u32) -> Rgb {
        let i = 3 * (y as usize * self.size.0 as usize + x as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// The picture as PNG bytes (8-bit RGB).
    pub fn to_png(&self) -> Vec<u8> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.size.0, self.size.1);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            if let Ok(mut w) = enc.write_header() {
                let _ = w.write_image_data(&self.rgb);
            }
        }
        out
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
    fn labels_of_linear_and_log_axes() {
        assert_eq!(label(1e6, true), "10⁶");
        assert_eq!(label(1000.0, true), "1000");
        assert_eq!(label(0.5, false), "0.5");
        assert_eq!(label(-0.0, false), "0");
    }

    #[test]
    fn svg_has_the_labels_the_legend_and_the_points() {
        // plotters puts each text on its own line inside its element.
        let s = chart().to_svg().replace('\n', "");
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
    fn png_draws_the_series_and_text() {
        let c = chart();
        let mut p = Picture::new(c.size());
        p.draw(|root| c.draw(root));
        let (w, h) = c.size();
        let mut series = 0;
        let mut dark = 0;
        for y in 0..h {
            for x in 0..w {
                let px = p.get(x, y);
                series += usize::from(px == PALETTE[0]);
                dark += usize::from(px.iter().all(|&v| v < 90));
            }
        }
        assert!(series > 200, "the line and its dots: {series} pixels");
        assert!(dark > 200, "axes and text: {dark} pixels");
        assert!(c.to_png().starts_with(b"\x89PNG"));
        // A log-log chart draws too.
        let log = Chart {
            log_x: true,
            log_y: true,
            series: vec![Series {
                name: "t".into(),
                points: vec![(1e3, 1.0), (1e6, 1e3)],
                dashed: true,
            }],
            ..Default::default()
        };
        assert!(log.to_svg().contains("10⁶"));
    }
}
