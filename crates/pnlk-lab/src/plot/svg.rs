//! The SVG back end.

use super::Shape;
use std::fmt::Write;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

pub(crate) fn render(shapes: &[Shape], w: f64, h: f64) -> String {
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    );
    for sh in shapes {
        let _ = match sh {
            Shape::Line {
                a,
                b,
                color,
                width,
                dashed,
            } => writeln!(
                s,
                "<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"rgb({},{},{})\" stroke-width=\"{width}\"{}/>",
                a.0,
                a.1,
                b.0,
                b.1,
                color[0],
                color[1],
                color[2],
                if *dashed {
                    " stroke-dasharray=\"6,4\""
                } else {
                    ""
                }
            ),
            Shape::Dot { at, color, r } => writeln!(
                s,
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"{r}\" fill=\"rgb({},{},{})\"/>",
                at.0, at.1, color[0], color[1], color[2]
            ),
            Shape::Text {
                at,
                text,
                size,
                align,
                vertical,
            } => writeln!(
                s,
                "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"{size}\" text-anchor=\"{}\"{}>{}</text>",
                at.0,
                at.1,
                ["start", "middle", "end"][(*align).min(2) as usize],
                if *vertical {
                    format!(" transform=\"rotate(-90 {:.1} {:.1})\"", at.0, at.1)
                } else {
                    String::new()
                },
                esc(text)
            ),
        };
    }
    s.push_str("</svg>\n");
    s
}
