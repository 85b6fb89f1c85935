//! Seeing a registration: the two clouds before and after, in two colours, from three
//! viewpoints (a PNG drawn with plotters), and a self-contained HTML page with an
//! interactive 3-D view (drag to rotate, wheel to zoom) that opens from disk with no network.

use crate::plot::{Picture, Rgb};
use nalgebra::{Matrix3, Rotation3, Vector3};
use plotters::coord::Shift;
use plotters::prelude::*;
use pnlk_geom::{PointCloud, Se3, rng};

/// The template's colour.
pub const TEMPLATE: Rgb = [40, 90, 200];
/// The source's colour.
pub const SOURCE: Rgb = [230, 90, 20];

const PANEL: usize = 320;
const LABEL: usize = 28;

fn views() -> [(&'static str, Matrix3<f64>); 3] {
    let front = Matrix3::identity();
    let side =
        *Rotation3::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2).matrix();
    let iso = (Rotation3::from_axis_angle(&Vector3::x_axis(), 0.6)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), -0.8))
    .into_inner();
    [("front", front), ("side", side), ("oblique", iso)]
}

fn subsample(c: &PointCloud, n: usize) -> Vec<[f32; 3]> {
    if c.len() <= n {
        c.points().to_vec()
    } else {
        c.resample(n, &mut rng(5))
            .map(|s| s.points().to_vec())
            .unwrap_or_default()
    }
}

fn shade(c: Rgb, t: f64) -> Rgb {
    // t in [0, 1]: 1 near, 0 far.
    let k = 0.55 + 0.45 * t;
    c.map(|v| ((v as f64) * k + 255.0 * (1.0 - k) * 0.35) as u8)
}

/// Draws `clouds` (points, colour) into a panel at `(ox, oy)` seen through `view`, scaled so
/// that a sphere of `radius` about `centre` fits.
fn panel<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    origin: (usize, usize),
    clouds: &[(&[[f32; 3]], Rgb)],
    view: &Matrix3<f64>,
    centre: Vector3<f64>,
    radius: f64,
) -> Result<(), String> {
    let mut pts: Vec<(f64, f64, f64, Rgb)> = Vec::new();
    for (c, col) in clouds {
        for p in c.iter() {
            let q = view * (Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) - centre);
            pts.push((q.x, q.y, q.z, *col));
        }
    }
    // Painter's order: far (small z) first.
    pts.sort_by(|a, b| a.2.total_cmp(&b.2));
    let s = (PANEL as f64 / 2.0 - 8.0) / radius.max(1e-12);
    let (cx, cy) = (
        origin.0 as f64 + PANEL as f64 / 2.0,
        origin.1 as f64 + PANEL as f64 / 2.0,
    );
    for (x, y, z, col) in pts {
        let t = ((z / radius) * 0.5 + 0.5).clamp(0.0, 1.0);
        let [r, g, b] = shade(col, t);
        let at = ((cx + s * x).round() as i32, (cy - s * y).round() as i32);
        root.draw(&Circle::new(at, 1, RGBColor(r, g, b).filled()))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Text at `at` (pixels), 16 px, anchored by `h` and centred vertically.
fn label<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    at: (i32, i32),
    text: &str,
    h: plotters::style::text_anchor::HPos,
) -> Result<(), String> {
    use plotters::style::text_anchor::{Pos, VPos};
    let style = TextStyle::from(("sans-serif", 16).into_font()).pos(Pos::new(h, VPos::Center));
    root.draw(&Text::new(text.to_string(), at, style))
        .map_err(|e| e.to_string())
}

/// The PNG: two rows (before, after `transform` is applied to the source) of three views.
pub fn render_png(source: &PointCloud, template: &PointCloud, transform: &Se3) -> Vec<u8> {
    let s = subsample(source, 20_000);
    let t = subsample(template, 20_000);
    let after: Vec<[f32; 3]> = s.iter().map(|p| transform.apply_f32(*p)).collect();
    // Each row framed on its own clouds, so a large initial offset does not shrink "after".
    let frame = |src: &[[f32; 3]]| {
        let all: Vec<&[f32; 3]> = t.iter().chain(src).collect();
        let n = all.len().max(1) as f64;
        let centre = all.iter().fold(Vector3::zeros(), |a, p| {
            a + Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) / n
        });
        let radius = all
            .iter()
            .map(|p| (Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) - centre).norm())
            .fold(0.0, f64::max);
        (centre, radius)
    };
    let width = 3 * PANEL + 150;
    let height = 2 * PANEL + 2 * LABEL + 30;
    let mut picture = Picture::new((width as u32, height as u32));
    picture.draw(|root| {
        use plotters::style::text_anchor::HPos;
        for (row, (name, src)) in [("before", &s), ("after", &after)].iter().enumerate() {
            let y0 = 30 + row * (PANEL + LABEL);
            let (centre, radius) = frame(src);
            label(root, (10, (y0 + PANEL / 2) as i32), name, HPos::Left)?;
            for (col, (vname, view)) in views().iter().enumerate() {
                let x0 = 100 + col * (PANEL + 10);
                let clouds = [(t.as_slice(), TEMPLATE), (src.as_slice(), SOURCE)];
                panel(root, (x0, y0), &clouds, view, centre, radius)?;
                let at = ((x0 + PANEL / 2) as i32, (y0 + PANEL + 14) as i32);
                label(root, at, vname, HPos::Center)?;
            }
        }
        for (x, name, [r, g, b]) in [(90, "template", TEMPLATE), (250, "source", SOURCE)] {
            root.draw(&Circle::new((x, 14), 5, RGBColor(r, g, b).filled()))
                .map_err(|e| e.to_string())?;
            label(root, (x + 10, 14), name, HPos::Left)?;
        }
        Ok(())
    });
    picture.to_png()
}

fn json_points(p: &[[f32; 3]]) -> String {
    let mut s = String::with_capacity(p.len() * 24);
    s.push('[');
    for (i, q) in p.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        s.push_str(&format!("{:.5},{:.5},{:.5}", q[0], q[1], q[2]));
    }
    s.push(']');
    s
}

/// A self-contained HTML page: drag to rotate, wheel to zoom, a button to switch between
/// before and after.
pub fn render_html(
    source: &PointCloud,
    template: &PointCloud,
    transform: &Se3,
    title: &str,
) -> String {
    let s = subsample(source, 8000);
    let t = subsample(template, 8000);
    let after: Vec<[f32; 3]> = s.iter().map(|p| transform.apply_f32(*p)).collect();
    let title = title.replace('&', "&amp;").replace('<', "&lt;");
    format!(
        r##"<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{title}</title>
<style>body{{font-family:sans-serif;margin:12px}}canvas{{border:1px solid #ccc;cursor:grab}}
.key span{{display:inline-block;width:12px;height:12px;margin:0 4px 0 12px}}</style></head>
<body><h3>{title}</h3>
<div class="key"><button id="toggle">show before</button> <b id="state">after</b>
<span style="background:rgb({tr},{tg},{tb})"></span>template <span style="background:rgb({sr},{sg},{sb})"></span>source
&nbsp; drag to rotate, wheel to zoom</div>
<canvas id="view" width="800" height="600"></canvas>
<script>
const T={t};const B={b};const A={a};
const cv=document.getElementById('view');const g=cv.getContext('2d');
let yaw=0.6,pitch=0.4,zoom=1,after=true;
function centre(){{let c=[0,0,0],n=0;for(const P of [T,A])for(let i=0;i<P.length;i+=3){{c[0]+=P[i];c[1]+=P[i+1];c[2]+=P[i+2];n++;}}
return c.map(v=>v/Math.max(n,1));}}
const C=centre();let R=1e-9;for(const P of [T,A])for(let i=0;i<P.length;i+=3){{R=Math.max(R,Math.hypot(P[i]-C[0],P[i+1]-C[1],P[i+2]-C[2]));}}
function draw(){{g.fillStyle='#fff';g.fillRect(0,0,cv.width,cv.height);
const cy=Math.cos(yaw),sy=Math.sin(yaw),cp=Math.cos(pitch),sp=Math.sin(pitch);const s=zoom*280/R;const pts=[];
for(const [P,col] of [[T,[{tr},{tg},{tb}]],[after?A:B,[{sr},{sg},{sb}]]])for(let i=0;i<P.length;i+=3){{
let x=P[i]-C[0],y=P[i+1]-C[1],z=P[i+2]-C[2];let x1=cy*x+sy*z,z1=-sy*x+cy*z;let y1=cp*y-sp*z1,z2=sp*y+cp*z1;pts.push([x1,y1,z2,col]);}}
pts.sort((a,b)=>a[2]-b[2]);for(const p of pts){{const k=0.55+0.45*Math.min(1,Math.max(0,p[2]/R*0.5+0.5));
g.fillStyle='rgb('+p[3].map(v=>Math.round(v*k+255*(1-k)*0.35)).join(',')+')';g.fillRect(400+s*p[0]-1.5,300-s*p[1]-1.5,3,3);}}
document.getElementById('state').textContent=after?'after':'before';document.getElementById('toggle').textContent=after?'show before':'show after';}}
let drag=null;cv.onmousedown=e=>{{drag=[e.clientX,e.clientY];}};window.onmouseup=()=>{{drag=null;}};
window.onmousemove=e=>{{if(!drag)return;yaw+=(e.clientX-drag[0])*0.01;pitch+=(e.clientY-drag[1])*0.01;drag=[e.clientX,e.clientY];draw();}};
cv.onwheel=e=>{{e.preventDefault();zoom*=Math.exp(-e.deltaY*0.001);draw();}};
document.getElementById('toggle').onclick=()=>{{after=!after;draw();}};draw();
</script></body></html>
"##,
        t = json_points(&t),
        b = json_points(&s),
        a = json_points(&after),
        tr = TEMPLATE[0],
        tg = TEMPLATE[1],
        tb = TEMPLATE[2],
        sr = SOURCE[0],
        sg = SOURCE[1],
        sb = SOURCE[2],
    )
}
