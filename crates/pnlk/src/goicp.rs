//! Go-ICP (Yang, Li, Campbell, Jia, "Go-ICP: A Globally Optimal Solution to 3D ICP Point-Set
//! Registration", TPAMI 2016): the rigid transform that minimises the (trimmed) sum of squared
//! closest-point distances over all rotations and translations, by nested branch and bound,
//! with ICP inside to tighten the best error found. The baseline the paper compares PointNetLK
//! with on the bunny; slow, but it finds the answer from any start.
//!
//! - **Frame.** Both clouds are centred on their centroids and divided by the template's
//!   largest extent; rotations are searched in the angle-axis ball of radius π (cubes of
//!   `[-π, π]³`), translations in `[-0.5, 0.5]³` (half the template's extent each way).
//! - **Bounds.** For a rotation cube of half side σ_r about r₀, a source point x moves at most
//!   `γ_r = 2 sin(min(√3σ_r/2, π/2))‖x‖`; for a translation cube of half side σ_t, at most
//!   `γ_t = √3σ_t`. With `e_i` the closest-point distance at the cubes' centres, the
//!   objective over the cubes is at least `Σ max(e_i − γ_r − γ_t, 0)²` (of the kept points
//!   where trimmed) and at most its value at the centres.
//! - **Search.** The outer search pops the rotation cube of lowest bound and splits it in
//!   eight; for each part an inner search over translations gives its upper bound (γ_r = 0)
//!   and its lower bound. A better upper bound starts ICP from that pose. The search ends when
//!   the best error is within `ε · N` of the lowest open bound (ε-optimal), or after
//!   `max_nodes` rotation cubes (then `converged` is false). ε is `mse_threshold` plus a
//!   quarter of the square of the template's median point spacing: an independent sample of
//!   the same surface stays some way from the template's points at the answer, and without
//!   it the bounds could not close on a sparse template (1000 points of a unit-size shape:
//!   spacing about 0.025). A shape with a continuous symmetry (a pot, a bottle) has a whole
//!   circle of best rotations, which the bounds must cut finely all along: such pairs run
//!   into `max_nodes`.
//! - **After the search**: ICP from the centres of the open rotation cubes of lowest bound
//!   (a pose within ε of the best, a nearly symmetric shape turned over, may still be
//!   better), then generalized ICP ([`POLISH_METHOD`]) on all the source's points from the
//!   result (and from any of those in another basin, the closest fit kept): the
//!   point-to-point optimum of 500 points lies off the truth by a fraction of a point spacing.
//! - **Distances** come from a distance transform: the closest-template-point distance at the
//!   centre of each cell of a grid over the template's box (grown by a quarter of its extent),
//!   looked up at the nearest cell; outside the grid, the distance to the grid is added. A
//!   lookup is a few nanoseconds where a kd-tree query takes hundreds; the price is an error
//!   of up to about a cell diagonal in each bound, as in the paper's implementation. The
//!   reported `rmse` is measured by exact nearest neighbours.

use crate::icp::{IcpConfig, IcpMethod, IcpProblem, IcpResult, icp};
use nalgebra::{Matrix3, Vector3};
use pnlk_geom::knn::NearestNeighbors;
use pnlk_geom::metrics::PoseError;
use pnlk_geom::{GeomError, PointCloud, Se3, Spread, rng};
use rand::seq::index::sample;
use rayon::prelude::*;
use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::time::{Duration, Instant};

/// The translation domain's half width, × the template's largest extent.
pub const TRANSLATION_RANGE: f64 = 0.5;

/// The open cubes of lowest bound from whose centres ICP runs once the search has ended.
const OPEN_CUBES_CHECKED: usize = 64;

/// How far (degrees) an open cube's ICP result must lie from the search's to count as
/// another basin.
const OTHER_BASIN_DEG: f64 = 10.0;

/// The error the polish after the search minimises: plane-to-plane, on both clouds' local
/// covariances. On the 42 ModelNet pairs of `pnlk eval angle --methods goicp` (0°–180°) it
/// solved 42 where point-to-plane solved 41 (that one polished from 0.74° to 1.09° off, now
/// to 0.39°), median errors 0.0019 / 0.28° against 0.0022 / 0.36°; on the bunny, 0.035°
/// against 0.026° (both about 3e-5 in translation).
pub const POLISH_METHOD: IcpMethod = IcpMethod::Gicp;

/// Settings of [`goicp`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoIcpConfig {
    /// The share of source points left out as outliers (the largest distances), 0–0.9.
    pub trim: f64,
    /// ε: the search stops once the best mean squared distance is within this of the lowest
    /// bound (in units of the template's largest extent, squared).
    pub mse_threshold: f64,
    /// Source points used (a seeded subsample of larger clouds).
    pub points: usize,
    /// Cells of the distance transform per axis.
    pub grid: usize,
    /// Rotation cubes expanded at most.
    pub max_nodes: usize,
    /// The seed of the subsample.
    pub seed: u64,
}

impl Default for GoIcpConfig {
    fn default() -> Self {
        Self {
            trim: 0.0,
            mse_threshold: 2.5e-4,
            points: 500,
            grid: 100,
            max_nodes: 1_000,
            seed: 0,
        }
    }
}

impl GoIcpConfig {
    /// Checks the settings: a clear error for one out of range.
    pub fn validate(&self) -> Result<(), GeomError> {
        let bad = |m: String| Err(GeomError::InvalidParameter(m));
        if !(0.0..=0.9).contains(&self.trim) {
            return bad(format!("Go-ICP's trim {} must be in [0, 0.9]", self.trim));
        }
        if !(self.mse_threshold > 0.0 && self.mse_threshold.is_finite()) {
            return bad(format!(
                "Go-ICP's MSE threshold {} must be positive",
                self.mse_threshold
            ));
        }
        if !(8..=512).contains(&self.grid) {
            return bad(format!(
                "Go-ICP's distance transform has {} cells per axis; it needs 8 to 512",
                self.grid
            ));
        }
        if self.points < 3 || self.max_nodes == 0 {
            return bad("Go-ICP needs at least 3 source points and 1 node".into());
        }
        Ok(())
    }
}

/// The outcome of [`goicp`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoIcpResult {
    /// Maps the source onto the template, in the clouds' units.
    pub transform: Se3,
    /// Whether the bounds closed within the threshold (ε-optimal); false when `max_nodes`
    /// ran out first.
    pub converged: bool,
    /// The root mean squared closest-point distance of the kept (untrimmed) source points at
    /// the result, by exact nearest neighbours, in the clouds' units.
    pub rmse: f64,
    /// Rotation cubes expanded.
    pub rotation_nodes: usize,
    /// ICP runs: from improved bounds, from the open cubes after the search, and the
    /// polishes.
    pub icp_runs: usize,
    /// Wall time.
    pub elapsed: Duration,
}

/// Closest-template-point distances on a grid.
struct DistanceTransform {
    lo: Vector3<f64>,
    cell: f64,
    n: usize,
    values: Vec<f32>,
}

impl DistanceTransform {
    /// The grid over the template's box grown by a quarter of its extent, `n` cells per axis.
    /// Each cell holding template points starts at its centre's exact squared distance to the
    /// nearest of them; three passes of the exact 1-D squared-distance transform (Felzenszwalb
    /// and Huttenlocher 2012) carry the values across the grid in O(cells), where a kd-tree
    /// query per cell took 1.5 s for 100³ cells of the bunny.
    fn new(template: &[[f32; 3]], n: usize) -> Result<Self, GeomError> {
        if template.is_empty() {
            return Err(GeomError::EmptyCloud);
        }
        let (mut lo, mut hi) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        );
        for p in template {
            let v = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            lo = lo.inf(&v);
            hi = hi.sup(&v);
        }
        let margin = 0.25 * (hi - lo).max();
        let (lo, hi) = (lo.add_scalar(-margin), hi.add_scalar(margin));
        let cell = (hi - lo).max() / n as f64;
        if !(cell > 0.0 && cell.is_finite()) {
            return Err(GeomError::ZeroExtent);
        }
        // Squared distances in cell units; FAR stands for "no point yet" (finite, so the
        // envelope's arithmetic never meets ∞ − ∞).
        const FAR: f64 = 1e12;
        let mut sq = vec![FAR; n * n * n];
        for p in template {
            let f = (Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) - lo) / cell;
            let i = f.map(|v| (v.floor().max(0.0) as usize).min(n - 1));
            let centre = i.map(|v| v as f64 + 0.5);
            let d = (f - centre).norm_squared();
            let at = (i.z * n + i.y) * n + i.x;
            sq[at] = sq[at].min(d);
        }
        let mut line = vec![0.0; n];
        let mut out = vec![0.0; n];
        let (mut v, mut z) = (vec![0usize; n], vec![0.0; n + 1]);
        for stride in [1, n, n * n] {
            for start in 0..n * n * n {
                // Each line along the axis once: its first cell has coordinate 0 on it.
                if (start / stride) % n != 0 {
                    continue;
                }
                for (k, l) in line.iter_mut().enumerate() {
                    *l = sq[start + k * stride];
                }
                squared_distance_1d(&line, &mut out, &mut v, &mut z);
                for (k, o) in out.iter().enumerate() {
                    sq[start + k * stride] = *o;
                }
            }
        }
        let values = sq.iter().map(|d| (d.sqrt() * cell) as f32).collect();
        Ok(Self {
            lo,
            cell,
            n,
            values,
        })
    }

    /// The distance from `p` to the template (nearest cell; beyond the grid, plus the way to it).
    fn distance(&self, p: &Vector3<f64>) -> f64 {
        let mut outside = 0.0f64;
        let mut idx = [0usize; 3];
        for a in 0..3 {
            let f = (p[a] - self.lo[a]) / self.cell;
            let max = (self.n - 1) as f64;
            let i = f.floor();
            if i < 0.0 {
                outside += (f * self.cell).powi(2);
            } else if i > max {
                outside += ((f - self.n as f64) * self.cell).powi(2);
            }
            idx[a] = i.clamp(0.0, max) as usize;
        }
        let v = self.values[(idx[2] * self.n + idx[1]) * self.n + idx[0]] as f64;
        v + outside.sqrt()
    }
}

/// `out[q] = min_p (q − p)² + f[p]`: the lower envelope of parabolas (Felzenszwalb and
/// Huttenlocher, "Distance Transforms of Sampled Functions", 2012).
fn squared_distance_1d(f: &[f64], out: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    let meet = |q: usize, p: usize| {
        let (qf, pf) = (q as f64, p as f64);
        ((f[q] + qf * qf) - (f[p] + pf * pf)) / (2.0 * qf - 2.0 * pf)
    };
    for q in 1..n {
        // z[0] = −∞ ends the loop at k = 0 at the latest.
        let mut s = meet(q, v[k]);
        while s <= z[k] {
            k -= 1;
            s = meet(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let d = q as f64 - v[k] as f64;
        *o = d * d + f[v[k]];
    }
}

/// A cube of the search, ordered by its lower bound (the lowest first out of the heap).
#[derive(Debug, Clone, Copy)]
struct Node {
    centre: Vector3<f64>,
    half: f64,
    lower: f64,
}

impl PartialEq for Node {
    fn eq(&self, o: &Self) -> bool {
        self.lower == o.lower
    }
}
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Node {
    fn cmp(&self, o: &Self) -> Ordering {
        o.lower.total_cmp(&self.lower)
    }
}

fn children(n: &Node) -> impl Iterator<Item = (Vector3<f64>, f64)> + '_ {
    let h = n.half / 2.0;
    (0..8).map(move |k| {
        let s = |b: usize| if k & b == 0 { -h } else { h };
        (n.centre + Vector3::new(s(1), s(2), s(4)), h)
    })
}

struct Problem {
    data: Vec<Vector3<f64>>,
    norms: Vec<f64>,
    dt: DistanceTransform,
    /// Points kept by the trimming.
    kept: usize,
    /// The stop threshold on the sum of squares: `mse_threshold · kept`.
    sse_threshold: f64,
}

impl Problem {
    /// The sum of the `kept` smallest of `sq`.
    fn trimmed_sum(&self, sq: &mut [f64]) -> f64 {
        if self.kept < sq.len() {
            sq.select_nth_unstable_by(self.kept - 1, |a, b| a.total_cmp(b));
            sq[..self.kept].iter().sum()
        } else {
            sq.iter().sum()
        }
    }

    /// The (trimmed) sum of squared distances of the data under (R, t).
    fn error(&self, r: &Matrix3<f64>, t: &Vector3<f64>) -> f64 {
        let mut sq: Vec<f64> = self
            .data
            .iter()
            .map(|x| self.dt.distance(&(r * x + t)).powi(2))
            .collect();
        self.trimmed_sum(&mut sq)
    }

    /// The inner search over translations for the rotated data (`uncertainty`: each point's
    /// γ_r, or none for an upper bound): the least objective found below `best` and where.
    fn translations(
        &self,
        rotated: &[Vector3<f64>],
        uncertainty: Option<&[f64]>,
        mut best: f64,
    ) -> (f64, Option<Vector3<f64>>) {
        let mut at = None;
        let mut heap = BinaryHeap::new();
        heap.push(Node {
            centre: Vector3::zeros(),
            half: TRANSLATION_RANGE,
            lower: 0.0,
        });
        let mut e = vec![0.0; rotated.len()];
        let mut sq = vec![0.0; rotated.len()];
        while let Some(node) = heap.pop() {
            if best - node.lower < self.sse_threshold {
                break;
            }
            for (c, h) in children(&node) {
                for (i, x) in rotated.iter().enumerate() {
                    let d = self.dt.distance(&(x + c));
                    e[i] = uncertainty.map_or(d, |u| (d - u[i]).max(0.0));
                    sq[i] = e[i] * e[i];
                }
                let upper = self.trimmed_sum(&mut sq);
                if upper < best {
                    best = upper;
                    at = Some(c);
                }
                let gamma = 3f64.sqrt() * h;
                for (s, v) in sq.iter_mut().zip(&e) {
                    *s = (v - gamma).max(0.0).powi(2);
                }
                let lower = self.trimmed_sum(&mut sq);
                if lower < best {
                    heap.push(Node {
                        centre: c,
                        half: h,
                        lower,
                    });
                }
            }
        }
        (best, at)
    }
}

/// A rotation cube with its bounds: the upper one at its centre rotation (and the
/// translation that gave it, where it beat the best so far) and the lower one.
struct Bounded {
    centre: Vector3<f64>,
    half: f64,
    rotation: Matrix3<f64>,
    upper: f64,
    at: Option<Vector3<f64>>,
    lower: f64,
}

/// A seeded subsample of at most `n` points, as f64 vectors about `centre` divided by `scale`.
fn normalised(
    points: &[[f32; 3]],
    centre: &Vector3<f64>,
    scale: f64,
    n: usize,
    seed: u64,
) -> Vec<Vector3<f64>> {
    let pick: Vec<usize> = if points.len() > n {
        sample(&mut rng(seed), points.len(), n).into_vec()
    } else {
        (0..points.len()).collect()
    };
    pick.into_iter()
        .map(|i| {
            let p = points[i];
            (Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) - centre) / scale
        })
        .collect()
}

fn cloud(v: &[Vector3<f64>]) -> PointCloud {
    PointCloud::new(
        v.iter()
            .map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect(),
    )
}

/// Registers `source` onto `template` globally: the ε-optimal (trimmed) least-squares rigid
/// transform from any start.
pub fn goicp(
    source: &PointCloud,
    template: &PointCloud,
    cfg: &GoIcpConfig,
) -> Result<GoIcpResult, GeomError> {
    let started = Instant::now();
    cfg.validate()?;
    source.validate()?;
    template.validate()?;
    for (what, c) in [("source", source), ("template", template)] {
        if c.len() < crate::register::MIN_POINTS {
            return Err(GeomError::TooFewPoints {
                what,
                points: c.len(),
                needed: crate::register::MIN_POINTS,
            });
        }
    }
    let scale = template
        .bounding_box()
        .map_or(0.0, |b| b.max_extent() as f64);
    if !(scale > 0.0 && scale.is_finite()) {
        return Err(GeomError::ZeroExtent);
    }
    // A flat template leaves a turn and a shift free: the bounds never close on them, and
    // the search would run to its node limit for minutes.
    Spread::require(source.points(), "source", Spread::Planar)?;
    Spread::require(template.points(), "template", Spread::Solid)?;
    let ct = Vector3::from(template.centroid()?);
    let cs = Vector3::from(source.centroid()?);
    let t_points = normalised(template.points(), &ct, scale, usize::MAX, 0);
    let data = normalised(source.points(), &cs, scale, cfg.points, cfg.seed);
    let norms: Vec<f64> = data.iter().map(|x| x.norm()).collect();
    // An independent sample of the same surface stays some way from the template's points
    // even at the answer; a quarter of the squared spacing added to ε lets the bounds close
    // on sparse templates (twice the squared spacing accepted an airplane 4.6° off: the
    // bound then stops at the first pose below it, not at the best).
    let t_cloud = cloud(&t_points);
    let tree = NearestNeighbors::new(t_cloud.points())?;
    let spacing = crate::fit::median_spacing(&tree, t_cloud.points(), &mut rng(0));
    let floor = 0.25 * spacing * spacing;
    let kept = (((1.0 - cfg.trim) * data.len() as f64).ceil() as usize).clamp(1, data.len());
    let problem = Problem {
        dt: DistanceTransform::new(t_cloud.points(), cfg.grid)?,
        data,
        norms,
        kept,
        sse_threshold: (cfg.mse_threshold + floor) * kept as f64,
    };
    let d_cloud = cloud(&problem.data);
    let icp_cfg = IcpConfig {
        method: IcpMethod::PointToPoint,
        max_iterations: 50,
        trim: cfg.trim,
        ..IcpConfig::default()
    };
    // ICP from a pose, its error measured as the search measures it.
    let refine = |g: Se3| -> Result<(f64, Se3), GeomError> {
        let r = icp(&d_cloud, &t_cloud, &g, &icp_cfg)?.transform;
        Ok((problem.error(&r.rotation, &r.translation), r))
    };
    let (mut best, mut pose) = refine(Se3::identity())?;
    let mut icp_runs = 1;
    let mut heap = BinaryHeap::new();
    heap.push(Node {
        centre: Vector3::zeros(),
        half: std::f64::consts::PI,
        lower: 0.0,
    });
    let (mut nodes, mut converged) = (0usize, false);
    while let Some(node) = heap.pop() {
        if best - node.lower < problem.sse_threshold {
            converged = true;
            break;
        }
        if nodes >= cfg.max_nodes {
            break;
        }
        nodes += 1;
        let parts: Vec<(Vector3<f64>, f64)> = children(&node)
            .filter(|(c, h)| {
                // Only cubes that reach into the ball of radius π.
                let near = c.map(|v| (v.abs() - h).max(0.0));
                near.norm() <= std::f64::consts::PI
            })
            .collect();
        let bound = best;
        // Each part's upper bound (the best translation at its centre rotation) and lower bound.
        let evaluated: Vec<Bounded> = parts
            .par_iter()
            .map(|&(c, h)| {
                let r = Se3::exp(&pnlk_geom::Twist::new(c.x, c.y, c.z, 0.0, 0.0, 0.0)).rotation;
                let rotated: Vec<Vector3<f64>> = problem.data.iter().map(|x| r * x).collect();
                let (upper, at) = problem.translations(&rotated, None, bound);
                let g = 2.0
                    * (3f64.sqrt() * h / 2.0)
                        .min(std::f64::consts::FRAC_PI_2)
                        .sin();
                let unc: Vec<f64> = problem.norms.iter().map(|n| g * n).collect();
                let (lower, _) = problem.translations(&rotated, Some(&unc), upper.min(bound));
                Bounded {
                    centre: c,
                    half: h,
                    rotation: r,
                    upper,
                    at,
                    lower,
                }
            })
            .collect();
        for b in evaluated {
            if let Some(t) = b.at.filter(|_| b.upper < best) {
                best = b.upper;
                pose = Se3::new(b.rotation, t);
                let (e, g) = refine(pose)?;
                icp_runs += 1;
                if e < best {
                    best = e;
                    pose = g;
                }
            }
            if b.lower < best {
                heap.push(Node {
                    centre: b.centre,
                    half: b.half,
                    lower: b.lower,
                });
            }
        }
    }
    // The (trimmed) sum of squares by exact neighbours (the search's came from the grid).
    let exact_error = |g: &Se3| {
        let mut sq: Vec<f64> = problem
            .data
            .iter()
            .map(|x| {
                let p = g.rotation * x + g.translation;
                tree.nearest(&[p.x as f32, p.y as f32, p.z as f32]).1 as f64
            })
            .collect();
        problem.trimmed_sum(&mut sq)
    };
    let mut exact = exact_error(&pose);
    // ICP on all the source's points ([`POLISH_METHOD`]) polishes the result: on independent
    // samples point-to-point ICP's optimum lies off the truth by about a point spacing.
    let all = cloud(&normalised(
        source.points(),
        &cs,
        scale,
        crate::register::REFINE_POINTS,
        cfg.seed,
    ));
    let polish = IcpProblem::new(
        &all,
        &t_cloud,
        &IcpConfig {
            method: POLISH_METHOD,
            ..icp_cfg
        },
    )?;
    let mut polished = polish.run(&pose, &[None])?;
    // The cubes still open lie within ε of the best: a pose there may be better by less than
    // ε (a nearly symmetric shape turned over is as close as that). ICP from the centres of
    // the lowest-bounded ones; a result in another basin (beyond OTHER_BASIN_DEG) is polished
    // too and replaces the first where it lies closer. Within the basin the differences are
    // the samples' noise (taking the lowest point-to-point error there cost precision).
    let exhausted = heap.is_empty();
    let mut open: Vec<Node> = heap.into_iter().filter(|n| n.lower < best).collect();
    open.sort_by(|a, b| a.lower.total_cmp(&b.lower));
    open.truncate(OPEN_CUBES_CHECKED);
    let tried: Vec<Result<Option<IcpResult>, GeomError>> = open
        .par_iter()
        .map(|n| {
            let c = n.centre;
            let r = Se3::exp(&pnlk_geom::Twist::new(c.x, c.y, c.z, 0.0, 0.0, 0.0)).rotation;
            let g = refine(Se3::new(r, pose.translation))?.1;
            let apart = PoseError::between(&g, &pose).rotation_deg > OTHER_BASIN_DEG;
            apart.then(|| polish.run(&g, &[None])).transpose()
        })
        .collect();
    icp_runs += 1 + tried.len();
    for t in tried {
        if let Some(t) = t? {
            icp_runs += 1;
            if t.rmse < polished.rmse {
                polished = t;
            }
        }
    }
    // Kept where it stays within ε of the best error (a guard against a polish that
    // wandered).
    let e = exact_error(&polished.transform);
    if e.is_finite() && e < exact + problem.sse_threshold {
        (exact, pose) = (e, polished.transform);
    }
    // Back to the clouds' frame: y = k(R(x − cs)/k + t) + ct.
    let transform = Se3::new(
        pose.rotation,
        ct - pose.rotation * cs + pose.translation * scale,
    );
    Ok(GoIcpResult {
        transform,
        converged: converged || exhausted,
        rmse: (exact / kept as f64).sqrt() * scale,
        rotation_nodes: nodes,
        icp_runs,
        elapsed: started.elapsed(),
    })
}
