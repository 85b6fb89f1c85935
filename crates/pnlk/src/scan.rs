//! Scan-to-model registration, the paper's partial-visibility protocol: a scan (what a sensor
//! saw of an object, in the sensor's frame) registered onto a model of the whole object.
//!
//! Each pass puts the sensor where the current estimate says it is in the model's frame,
//! takes the model's points it sees ([`Visibility`]: the surface facing it, or the paper's
//! mean-depth model), moves the scan one step toward them — a PointNetLK update
//! ([`register_scan`]) or an ICP iteration ([`icp_scan`]) — and composes. Visibility is taken
//! again after every pass, until a pass moves the scan by less than the tolerance or the
//! passes run out.
//!
//! Both clouds are divided by the model's largest extent (as [`crate::register`] does), so
//! the network sees objects of about unit size; the transform is scaled back.

use crate::fit::{Fit, FitScorer};
use crate::icp::{IcpConfig, IcpMethod, icp};
use crate::lk::{LkConfig, LkStatus, prepare_template, register_batch};
use crate::model::{Bf16Unsupported, FeatureExtractor, Precision, PrecisionSetting};
use crate::search::SearchMode;
use pnlk_geom::partial::{
    depth_buffer, depth_span, masked, seen_from, seen_within, shared_part, views_around,
};
use pnlk_geom::{GeomError, PointCloud, Se3, Spread, rng};
use std::time::{Duration, Instant};
use strum::{Display, EnumString, VariantNames};

/// The fewest points a scan may have.
pub const MIN_SCAN_POINTS: usize = 20;

/// The most points of the scan and of the model's visible part that `register --scan` uses
/// per pass: visibility is taken again every pass, so more points cost more than they give.
pub const MAX_POINTS_PER_PASS: usize = 1000;

/// The arithmetic scan-to-model registration asks for where the user asks for `auto`: f32,
/// whatever the CPU. In bf16 (the last layer's inputs rounded) the partial model left two of
/// the ten raw Stanford bunny scans far off (ear_back 125°, bun045 20°: `register --scan
/// --sensor 0,0,1`), against all ten within 4.2° (median 1.3°) in f32; on `pnlk eval
/// partial`'s synthetic scans both placed 175 of 240, in about the same time (the passes'
/// visibility and updates cost more than the last layer there).
pub fn precision(setting: PrecisionSetting) -> Result<Precision, Bf16Unsupported> {
    match setting {
        PrecisionSetting::Auto => Ok(Precision::F32),
        asked => asked.resolve(),
    }
}

/// Points sampled on a mesh's surface when it is the model.
pub const MODEL_SAMPLES: usize = 10_000;

/// The model as the scan loop takes it from a file: a mesh's surface sampled at
/// [`MODEL_SAMPLES`] points (seeded), or the cloud as it is.
pub fn model_cloud(loaded: &pnlk_io::Loaded, seed: u64) -> Result<PointCloud, GeomError> {
    Ok(match loaded.mesh() {
        Some(m) => m
            .sample_surface(MODEL_SAMPLES, &mut rng(seed))?
            .without_normals(),
        None => loaded.cloud.clone(),
    })
}

/// Points per pass for a request of `points` (0: all): at most [`MAX_POINTS_PER_PASS`].
pub fn points_per_pass(points: usize) -> usize {
    if points == 0 {
        0
    } else {
        points.min(MAX_POINTS_PER_PASS)
    }
}

/// The ICP passes that refine a PointNetLK scan registration (`register --scan --refine
/// icp`): three iterations of `method` per visibility pass, the worst 20% of the pairs
/// dropped (the scan's points beyond the model's visible part).
pub fn refine_config(method: IcpMethod, max_distance: Option<f64>) -> IcpConfig {
    IcpConfig {
        method,
        max_iterations: 3,
        max_distance,
        trim: 0.2,
        ..IcpConfig::default()
    }
}

/// Refines a scan registration `coarse` by ICP passes ([`icp_scan`] with `cfg`): from
/// `coarse` with the full passes and with [`REFINE_SHORT_PASSES`] (no turned starts), and
/// from the start of `opts` (its `init`, else the centred start) with the turned starts of
/// `opts.search` where those passes leave the scan off the model, keeping the one that lays
/// the scan on the model best. So PointNetLK's result never leaves ICP worse off than
/// searched ICP alone, and the passes (whose visibility moves with the estimate, so the two
/// half shells match along a valley of poses) do not carry a close result away. With the
/// search from the start, `pnlk eval partial`'s `+ ICP` row placed 229, 221 and 220 of three
/// draws' 240 test pairs against 218, 217 and 212 without it (searched ICP alone: 218, 213,
/// 207), the gains where PointNetLK ended turned over.
pub fn refine_scan(
    scan: &PointCloud,
    model: &PointCloud,
    coarse: &ScanRegistration,
    cfg: &IcpConfig,
    opts: &ScanOptions,
) -> Result<ScanRegistration, GeomError> {
    let started = Instant::now();
    let from_start = icp_scan(scan, model, cfg, opts)?;
    let local = ScanOptions {
        search: SearchMode::Off,
        ..*opts
    };
    let from_coarse = |passes| {
        icp_scan(
            scan,
            model,
            cfg,
            &ScanOptions {
                init: Some(coarse.transform),
                passes,
                ..local
            },
        )
    };
    // Ties keep the earlier run.
    let runs = [
        from_coarse(opts.passes)?,
        from_coarse(REFINE_SHORT_PASSES)?,
        from_start,
    ];
    let best = runs
        .into_iter()
        .reduce(|best, r| {
            if r.fit.confidence > best.fit.confidence {
                r
            } else {
                best
            }
        })
        .expect("three runs");
    // The time of all three runs, not of the one kept.
    Ok(ScanRegistration {
        elapsed: started.elapsed(),
        ..best
    })
}

/// Visibility passes of [`refine_scan`]'s second ICP from PointNetLK's result, before the
/// last ICP onto the whole model. Started at the truth, the full passes of the partial-view
/// protocol drift up to 1–2°; with this candidate `--refine icp` placed 2 more of `pnlk eval
/// partial`'s 240 pairs at 0°–90° (ModelNet and the unseen families, 20 per cell).
pub const REFINE_SHORT_PASSES: usize = 1;

/// Settings of scan-to-model registration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanOptions {
    /// The sensor's position in the scan's frame (a depth camera's frame: the origin).
    pub sensor: [f64; 3],
    /// The most visibility passes.
    pub passes: usize,
    /// Stop when a pass rotates the scan by less than this (radians) and moves it by less
    /// than this times the model's size.
    pub tolerance: f64,
    /// Points of the scan and of the model's visible part used per pass (0: all).
    pub points: usize,
    /// The seed of the subsampling.
    pub seed: u64,
    /// The starting estimate, scan → model; `None`: the translation that puts the scan's
    /// centroid on the model's.
    pub init: Option<Se3>,
    /// Keep the start when it lays the scan on the model better than the result does
    /// ([`crate::fit`]).
    pub keep_start: bool,
    /// Whether to try turned starts too: `auto` where the passes from the start leave the
    /// scan off the model (not [`crate::fit::Fit::solved`]) or its points farther from it
    /// than the model's own lie from each other ([`crate::fit::SCAN_DISTANCE_MARGIN`]).
    pub search: SearchMode,
    /// Which of the model's points the sensor sees.
    pub visibility: Visibility,
}

/// How the passes decide which of the model's points the sensor sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Display, EnumString, VariantNames)]
#[strum(serialize_all = "kebab-case")]
pub enum Visibility {
    /// The surface facing the sensor, hidden parts left out
    /// ([`pnlk_geom::partial::depth_buffer`]): what a real scan holds.
    #[default]
    Surface,
    /// The paper's model: the points nearer than their mean distance
    /// ([`pnlk_geom::partial::seen_from`]), about half; for scans cut that way (`eval partial`).
    MeanDepth,
}

impl Default for ScanOptions {
    fn default() -> Self {
        Self {
            sensor: [0.0; 3],
            passes: 30,
            tolerance: 1e-4,
            points: 1000,
            seed: 0,
            init: None,
            keep_start: true,
            search: SearchMode::Auto,
            visibility: Visibility::Surface,
        }
    }
}

/// The result of scan-to-model registration, in the clouds' own units.
#[derive(Debug, Clone)]
pub struct ScanRegistration {
    /// Maps the scan onto the model.
    pub transform: Se3,
    /// Visibility passes run.
    pub passes: usize,
    /// Whether the last pass moved the scan by less than the tolerance.
    pub converged: bool,
    /// Model points the sensor sees at the estimate (of those used per pass).
    pub visible: usize,
    /// The last pass's residual: PointNetLK's feature residual, or ICP's RMSE (model units).
    pub residual: f64,
    /// How well `transform` lays the scan on the model.
    pub fit: Fit,
    /// Whether the start was kept because it scored better than the passes' result.
    pub kept_start: bool,
    /// Whether turned starts were tried ([`ScanOptions::search`]).
    pub searched: bool,
    /// Wall time.
    pub elapsed: Duration,
}

impl ScanRegistration {
    /// `"kept-start"`, `"converged"` or `"max-passes"`.
    pub fn status(&self) -> &'static str {
        let stopped = if self.converged {
            "converged"
        } else {
            "max-passes"
        };
        crate::fit::status(self.kept_start, stopped)
    }
}

/// Registers `scan` onto `model` with PointNetLK, `updates` updates of the loop `lk` per
/// visibility pass, and once the passes end the whole loop `lk` (its directions and turned
/// frames, as [`crate::register::register`] runs it) between the parts of the scan and of the
/// model's visible part that both hold ([`SHARED_PART_FACTOR`]), up to [`FINISH_ROUNDS`]
/// times. The frames there placed 166 of `pnlk eval
/// partial`'s 240 ModelNet and unseen-family pairs at 0°–90° against 157 in the scan's own
/// frame (one round each), at 1.15× the time.
pub fn register_scan<F: FeatureExtractor + ?Sized>(
    net: &F,
    scan: &PointCloud,
    model: &PointCloud,
    (lk, updates): (&LkConfig, usize),
    opts: &ScanOptions,
) -> Result<ScanRegistration, GeomError> {
    let cfg = LkConfig {
        max_iterations: updates.max(1),
        ..*lk
    };
    let step = |visible: &[[f32; 3]], moved: &[[f32; 3]]| {
        let t = prepare_template(net, visible, &cfg)?;
        let r = register_batch(net, &[(&t, moved)], &cfg)?.remove(0);
        match r.status {
            LkStatus::SingularJacobian => Err(GeomError::InvalidParameter(
                "the model's visible part gives a singular Jacobian (a line, a plane?)".into(),
            )),
            LkStatus::NonFinite => Err(GeomError::InvalidParameter(
                "the features became NaN or infinite".into(),
            )),
            _ => Ok((r.transform, r.residual)),
        }
    };
    let whole_loop = |visible: &[[f32; 3]], _: &[[f32; 3]], moved: &[[f32; 3]]| {
        let (visible, moved) = shared(visible, moved)?;
        let o = crate::register::RegisterOptions {
            lk: *lk,
            points: 0,
            overlap: crate::overlap::OverlapMode::Off,
            search: crate::search::SearchConfig {
                mode: SearchMode::Off,
                ..Default::default()
            },
            ..Default::default()
        };
        let r = crate::register::register(net, &moved, &visible, &o)?;
        Ok((r.transform, r.lk.residual))
    };
    let views = match opts.visibility {
        Visibility::MeanDepth => FINISH_VIEWS,
        Visibility::Surface => 1,
    };
    scan_loop(
        scan,
        model,
        opts,
        (&step, SEARCH_GRID),
        (&whole_loop, FINISH_ROUNDS, views),
    )
}

/// How many times the gap between the scan and the model's visible part (their median
/// nearest distances, [`shared_part`]) a point may lie from the other cloud and still count in
/// [`register_scan`]'s last loop. The scan and the model's part the sensor sees at the
/// estimate end at edges that differ (where the cut falls on two samples, where the estimate
/// puts the sensor, a real scan's own reach): what only one of them holds pulls the features
/// apart, and the loop's answer sits off the truth by 1–2° and 0.01–0.02 on many pairs. In
/// `pnlk eval partial` PointNetLK alone placed 200, 197 and 200 of three draws' 240 test pairs
/// against 195, 183 and 196 with the whole parts (the ModelNet meshes to 60°: 91%, 89%, 94%
/// against 91%, 80%, 90%), and the ten raw Stanford bunny scans all within 1.96° against
/// 4.19°, in 0.91× the time. On the first two draws' pairs at 0°–60° (180 a draw) 2 placed 158
/// and 150, 1.5 placed 156 and 154, 3 placed 156 and 141 (the bunny scans: 1.96°, 1.32°, 1.72°).
pub const SHARED_PART_FACTOR: f64 = 2.0;

/// The part of the model's visible points and of the moved scan that both hold
/// ([`SHARED_PART_FACTOR`]), as clouds; both whole where either part would keep fewer than
/// [`MIN_SCAN_POINTS`].
fn shared(visible: &[[f32; 3]], moved: &[[f32; 3]]) -> Result<(PointCloud, PointCloud), GeomError> {
    let (in_visible, in_moved) = shared_part(visible, moved, SHARED_PART_FACTOR)?;
    let (v, m) = (masked(visible, &in_visible), masked(moved, &in_moved));
    Ok(if v.len() < MIN_SCAN_POINTS || m.len() < MIN_SCAN_POINTS {
        (
            PointCloud::new(visible.to_vec()),
            PointCloud::new(moved.to_vec()),
        )
    } else {
        (PointCloud::new(v), PointCloud::new(m))
    })
}

/// The most ICP iterations a visibility pass of `pnlk icp --scan` (and Python's
/// `icp(scan=True)`) runs, whatever `--max-iter` asks.
pub const MAX_ICP_ITERATIONS_PER_PASS: usize = 5;

/// Registers `scan` onto `model` with ICP, `cfg.max_iterations` iterations per visibility
/// pass (its `max_distance` in the clouds' units).
pub fn icp_scan(
    scan: &PointCloud,
    model: &PointCloud,
    cfg: &IcpConfig,
    opts: &ScanOptions,
) -> Result<ScanRegistration, GeomError> {
    let scale = extent(model)?;
    let cfg = IcpConfig {
        max_distance: cfg.max_distance.map(|d| d / scale),
        ..*cfg
    };
    let step = |visible: &[[f32; 3]], moved: &[[f32; 3]]| {
        let r = icp(
            &PointCloud::new(moved.to_vec()),
            &PointCloud::new(visible.to_vec()),
            &Se3::identity(),
            &cfg,
        )?;
        Ok((r.transform, r.rmse))
    };
    // The scan lies on the model's surface: near the answer its nearest model points are its
    // own, so ICP onto the whole model, trimmed little, settles what the passes left.
    // Generalized ICP whatever the passes' error ([`POLISH_METHOD`]).
    let polish = |_: &[[f32; 3]], whole: &[[f32; 3]], moved: &[[f32; 3]]| {
        let r = icp(
            &PointCloud::new(moved.to_vec()),
            &PointCloud::new(whole.to_vec()),
            &Se3::identity(),
            &IcpConfig {
                method: POLISH_METHOD,
                max_iterations: POLISH_ITERATIONS,
                trim: 0.05,
                ..cfg
            },
        )?;
        Ok((r.transform, r.rmse))
    };
    scan_loop(scan, model, opts, (&step, ICP_SEARCH_GRID), (&polish, 1, 1))
}

/// Whether a move `delta` rotates by less than `tolerance` radians and moves by less than
/// `tolerance` (scaled units): where a pass or a last round stops.
fn settled(delta: &Se3, tolerance: f64) -> bool {
    delta.angle_deg().to_radians() < tolerance && delta.translation.norm() < tolerance
}

fn extent(c: &PointCloud) -> Result<f64, GeomError> {
    c.validate()?;
    let e = c.bounding_box().map_or(0.0, |b| b.max_extent() as f64);
    if e > 0.0 && e.is_finite() {
        Ok(e)
    } else {
        Err(GeomError::ZeroExtent)
    }
}

fn scaled(c: &PointCloud, scale: f64, n: usize, seed: u64) -> Result<Vec<[f32; 3]>, GeomError> {
    let c = if n > 0 && c.len() > n {
        c.resample(n, &mut rng(seed))?
    } else {
        c.clone()
    };
    Ok(c.points()
        .iter()
        .map(|p| p.map(|v| (v as f64 / scale) as f32))
        .collect())
}

fn centroid(points: &[[f32; 3]]) -> Result<nalgebra::Vector3<f64>, GeomError> {
    Ok(pnlk_geom::centroid(points)?.into())
}

/// One visibility pass's move: `step(visible model points, moved scan)` returns the update
/// that brings the moved scan onto them, and its residual.
type Step<'a> = dyn Fn(&[[f32; 3]], &[[f32; 3]]) -> Result<(Se3, f64), GeomError> + Sync + 'a;

/// The last move once the passes end: `finish(visible model points, whole model, moved scan)`.
type Finish<'a> =
    dyn Fn(&[[f32; 3]], &[[f32; 3]], &[[f32; 3]]) -> Result<(Se3, f64), GeomError> + 'a;

/// Rounds of [`register_scan`]'s whole loop once the passes end, visibility taken again
/// before each. In `pnlk eval partial` (the partial model, 240 pairs of the ModelNet meshes
/// and the unseen families at 0°–90°) PointNetLK alone placed 166 with one round, 172 with
/// three, 175 with six and with twelve; six cost 1.27× one in median time per pair (1.06× in
/// the mean: the passes dominate the slow pairs). With the views and the matched cut (whose
/// rounds cost more: about 130 ms each, 80–90% of an unsearched pair's time) three rounds, or
/// rounds that stop once one moves less than 0.005 (radians and model sizes), placed 190
/// against 195, at about 0.6–0.8× the time a pair: six stay.
pub const FINISH_ROUNDS: usize = 6;

/// Views of the model's visible part that [`register_scan`]'s last loop averages under the
/// paper's mean-depth visibility ([`Visibility::MeanDepth`]): the sensor where the estimate
/// puts it and turned [`FINISH_VIEW_TURN_DEG`] each way about two axes across its line of
/// sight ([`pnlk_geom::partial::views_around`]); the loop's corrections from the five are
/// averaged. The cut at the mean depth moves with the sample's mean, so the model's visible
/// part and the scan end at edges that differ by chance; averaging over nearby cuts evens
/// that out. In `pnlk eval partial` PointNetLK alone placed 188 of the 240 test pairs against
/// 175 (nine views: 187; turns of 6°: 182; a second draw 182 against 164), at 1.8–3.2× the
/// median time a pair. With the views' cuts matched to the scan ([`Cut::Scan`]) they still
/// count: 195 with five, 180 with one, 197 with nine, 195 with five at 2° (they also average
/// the network's sampling noise). With the surface visibility (real scans) it is not used: on
/// the ten raw bunny scans it left them within 5.0° (median 2.0°) against 4.2° (1.3°) with one
/// view.
pub const FINISH_VIEWS: usize = 5;

/// How far [`FINISH_VIEWS`]' turned sensors are turned, degrees.
pub const FINISH_VIEW_TURN_DEG: f64 = 3.0;

/// Rotations of the search's grid ([`crate::search::grid`]) that PointNetLK tries as starts
/// where the passes from the start do not lay the scan on the model. Of `pnlk eval
/// partial`'s 60 test pairs at 90° (`--angles 90 --trials 20`) 48 placed 42 and 96 placed 45
/// against 42, at 1.2× and 1.8× the mean time a pair there; ten screening passes
/// ([`SEARCH_PASSES`]) 44 (1.1×), three updates a screening pass 43 (1.15×): its screening
/// passes' reach, not the starts, is what it lacks there.
pub const SEARCH_GRID: usize = 24;

/// The search grid of [`icp_scan`]: its passes are cheap, and 48 starts placed 48 of the same
/// 60 pairs against 42 with [`SEARCH_GRID`] (96: 47), at 1.2× its mean time a pair there.
pub const ICP_SEARCH_GRID: usize = 48;

/// Passes every search start gets, on [`SEARCH_POINTS`] points, before the best by geometry go on.
const SEARCH_PASSES: usize = 5;

/// Points of the scan and of the model's visible part per screening pass.
const SEARCH_POINTS: usize = 256;

/// Screened starts that go on to the full passes. Six, in `pnlk eval partial` (two draws of
/// 240 test pairs): PointNetLK alone 198 and 185 against 195 and 183, searched ICP 212 and 209
/// against 210 and 208, all at 90°, at 1.2–1.3× the mean time of a pair there; but the ten
/// raw bunny scans (all searched) took 1.45× as long for the same errors, so three.
const SEARCH_KEEP: usize = 3;

/// Iterations of [`icp_scan`]'s last ICP, onto the whole model.
const POLISH_ITERATIONS: usize = 30;

/// The error of [`icp_scan`]'s last ICP: plane-to-plane covariances on both clouds settle
/// nearer the truth than point-to-plane does on two independent samples (the partial-view
/// protocol, ICP passes started at the truth, 20 pairs per group: the worst tenth 0.7–1.0°
/// away against 0.9–1.7°).
const POLISH_METHOD: IcpMethod = IcpMethod::Gicp;

/// The scan and the model divided by the model's size, and where the sensor is.
struct Scene {
    scale: f64,
    scan: Vec<[f32; 3]>,
    model: Vec<[f32; 3]>,
    model_box: pnlk_geom::BoundingBox,
    sensor: nalgebra::Vector3<f64>,
    visibility: Visibility,
    /// The model's median neighbour spacing (scaled).
    spacing: f64,
    points: usize,
    seed: u64,
    /// The scan's [`depth_span`] from the sensor (scaled): where [`Cut::Scan`] cuts.
    scan_span: f64,
}

/// Where the mean-depth visibility ([`Visibility::MeanDepth`]) cuts the model's visible part.
#[derive(Clone, Copy)]
enum Cut {
    /// At the model's own mean depth, as the scan was cut: the passes', whose estimate may be
    /// far off.
    Own,
    /// At the scan's depth span from the model's nearest point ([`seen_within`]), so that the
    /// two parts end at the same edge: the last loop's, near the answer. Where that leaves
    /// fewer than [`MIN_SCAN_POINTS`], the model's own cut. In `pnlk eval partial`
    /// PointNetLK alone placed 195 of the 240 test pairs against 188 with the own cut, 183
    /// against 182 on a second draw (the near misses, within 5° and 0.02, 36 against 51 on the
    /// two); cut so in the passes too, 193, and searched ICP's passes 204 against 210.
    Scan,
}

/// Where a run of passes ended (scaled units).
#[derive(Clone, Copy)]
struct Passed {
    g: Se3,
    passes: usize,
    converged: bool,
    visible: usize,
    residual: f64,
}

impl Scene {
    fn new(scan: &PointCloud, model: &PointCloud, opts: &ScanOptions) -> Result<Self, GeomError> {
        scan.validate()?;
        if scan.len() < MIN_SCAN_POINTS {
            return Err(GeomError::InvalidParameter(format!(
                "the scan has {} points; scan-to-model registration needs at least {MIN_SCAN_POINTS}",
                scan.len()
            )));
        }
        if opts.sensor.iter().any(|v| !v.is_finite()) {
            return Err(GeomError::InvalidParameter(format!(
                "the sensor position {:?} is not finite",
                opts.sensor
            )));
        }
        let scale = extent(model)?;
        // The model densely (visibility halves it), the sensor in the same units.
        let model_pts = scaled(model, scale, 4 * opts.points, opts.seed.wrapping_add(1))?;
        // A flat model's visible side and the scan's pose on it are not fixed.
        Spread::require(&model_pts, "model", Spread::Solid)?;
        Spread::require(scan.points(), "scan", Spread::Planar)?;
        let model_box = pnlk_geom::BoundingBox::of(&model_pts).ok_or(GeomError::EmptyCloud)?;
        let scan_pts = scaled(scan, scale, opts.points, opts.seed)?;
        let sensor = opts.sensor.map(|v| v / scale);
        let scan_span = depth_span(&scan_pts, sensor)?;
        let tree = pnlk_geom::knn::NearestNeighbors::new(&model_pts)?;
        let spacing = crate::fit::median_spacing(&tree, &model_pts, &mut rng(opts.seed ^ 0x5ACE));
        Ok(Self {
            visibility: opts.visibility,
            spacing,
            scale,
            scan: scan_pts,
            model: model_pts,
            model_box,
            sensor: nalgebra::Vector3::from(sensor),
            scan_span,
            points: opts.points,
            seed: opts.seed,
        })
    }

    fn unscaled(&self, g: &Se3) -> Se3 {
        Se3::new(g.rotation, g.translation * self.scale)
    }

    /// The model's points that the sensor sees with the scan at `g` (at most `cap`, 0: all);
    /// an error where the sensor is inside the model or sees too little of it.
    fn visible(&self, g: &Se3, cap: usize, seed: u64) -> Result<Vec<[f32; 3]>, GeomError> {
        self.visible_from(g.apply(&self.sensor), cap, seed, Cut::Own)
    }

    /// The model's points that a sensor at `at` (the model's frame, scaled) sees, the
    /// mean-depth visibility cut at `cut`.
    fn visible_from(
        &self,
        at: nalgebra::Vector3<f64>,
        cap: usize,
        seed: u64,
        cut: Cut,
    ) -> Result<Vec<[f32; 3]>, GeomError> {
        let b = &self.model_box;
        if (0..3).all(|i| at[i] > b.min[i] as f64 && at[i] < b.max[i] as f64) {
            return Err(GeomError::InvalidParameter(
                "the sensor is inside the model's bounding box at the estimate: put it where the \
                 scan was taken from, outside the object (--sensor X,Y,Z, scan frame)"
                    .into(),
            ));
        }
        let sensor = [at[0], at[1], at[2]];
        let visible = match self.visibility {
            Visibility::Surface => masked(
                &self.model,
                &depth_buffer(&self.model, sensor, self.spacing)?,
            ),
            Visibility::MeanDepth => match cut {
                Cut::Scan => {
                    let matched = seen_within(&self.model, sensor, self.scan_span)?;
                    if matched.len() >= MIN_SCAN_POINTS {
                        matched
                    } else {
                        seen_from(&self.model, sensor)?
                    }
                }
                Cut::Own => seen_from(&self.model, sensor)?,
            },
        };
        if visible.len() < MIN_SCAN_POINTS {
            return Err(GeomError::InvalidParameter(format!(
                "the sensor sees {} points of the model; it needs at least {MIN_SCAN_POINTS}",
                visible.len()
            )));
        }
        if cap > 0 && visible.len() > cap {
            return Ok(PointCloud::new(visible)
                .resample(cap, &mut rng(seed))?
                .points()
                .to_vec());
        }
        Ok(visible)
    }

    /// `g` with its translation replaced by the one that puts the moved scan's centroid on
    /// that of the model's visible part (the whole model's centroid lies behind a partial
    /// scan's), taken twice since the visible part depends on where the sensor is.
    fn centred(&self, g: Se3) -> Result<Se3, GeomError> {
        let c = g.rotation * centroid(&self.scan)?;
        let mut g = Se3::new(g.rotation, centroid(&self.model)? - c);
        for _ in 0..2 {
            let seen = self.visible(&g, 0, self.seed)?;
            g = Se3::new(g.rotation, centroid(&seen)? - c);
        }
        Ok(g)
    }

    /// Up to `passes` visibility passes from `g` on `scan` (the scene's scan or a subset),
    /// the visible part capped at `cap` points.
    fn passes(
        &self,
        mut g: Se3,
        scan: &[[f32; 3]],
        (passes, cap): (usize, usize),
        tolerance: f64,
        step: &Step,
    ) -> Result<Passed, GeomError> {
        let mut out = Passed {
            g,
            passes: 0,
            converged: false,
            visible: 0,
            residual: f64::NAN,
        };
        for pass in 0..passes.max(1) {
            let visible = self.visible(&g, cap, self.seed.wrapping_add(2 + pass as u64))?;
            let moved: Vec<[f32; 3]> = scan.iter().map(|p| g.apply_f32(*p)).collect();
            let (delta, r) = step(&visible, &moved)?;
            g = delta * g;
            out = Passed {
                g,
                passes: pass + 1,
                converged: settled(&delta, tolerance),
                visible: visible.len(),
                residual: r,
            };
            if out.converged {
                break;
            }
        }
        Ok(out)
    }
}

/// The visibility loop ([`ScanOptions`]): passes from the start; where they leave the scan
/// off the model and the search applies, passes from `grid` turned starts too
/// ([`SEARCH_GRID`], [`ICP_SEARCH_GRID`]), the best by geometry kept; then `finish` on the
/// final visible part (its corrections averaged over `views` around the sensor,
/// [`FINISH_VIEWS`]), up to `rounds` times (the visible part taken again after each), while
/// it lays the scan at least as well and moves it by more than the tolerance.
fn scan_loop(
    scan: &PointCloud,
    model: &PointCloud,
    opts: &ScanOptions,
    (step, grid): (&Step, usize),
    (finish, rounds, views): (&Finish, usize, usize),
) -> Result<ScanRegistration, GeomError> {
    use rayon::prelude::*;
    let started = Instant::now();
    let scene = Scene::new(scan, model, opts)?;
    let scorer = FitScorer::new(scan, model, opts.seed)?;
    let fit = |g: &Se3| scorer.fit(&scene.unscaled(g));
    let g0 = match opts.init {
        Some(g) => Se3::new(g.rotation, g.translation / scene.scale),
        None => scene.centred(Se3::identity())?,
    };
    let full = (opts.passes, scene.points);
    let mut best = scene.passes(g0, &scene.scan, full, opts.tolerance, step)?;
    let mut best_fit = fit(&best.g);
    let mut searched = false;
    // The shared rule, and in `auto` also a scan lying loosely on the model.
    let loose = !scorer.lies_close(&best_fit, crate::fit::SCAN_DISTANCE_MARGIN);
    if opts.search.applies(&best_fit) || (opts.search == SearchMode::Auto && loose) {
        searched = true;
        let few = crate::search::seeded_subset(&scene.scan, SEARCH_POINTS, opts.seed ^ 0x5CA7);
        // A turned start can put the sensor inside the model or show it too little of it
        // (a sensor near the object): such starts drop out instead of failing the pair.
        let starts: Vec<Se3> = crate::search::grid(grid)
            .into_iter()
            .filter_map(|r| {
                scene
                    .centred(Se3::new(r, nalgebra::Vector3::zeros()) * g0)
                    .ok()
            })
            .collect();
        let mut screened: Vec<(f64, Se3)> = starts
            .par_iter()
            .filter_map(|g| {
                let screening = (SEARCH_PASSES, SEARCH_POINTS);
                let p = scene
                    .passes(*g, &few, screening, opts.tolerance, step)
                    .ok()?;
                Some((fit(&p.g).confidence, p.g))
            })
            .collect();
        screened.sort_by(|a, b| b.0.total_cmp(&a.0));
        screened.truncate(SEARCH_KEEP);
        let continued: Vec<Passed> = screened
            .par_iter()
            .filter_map(|(_, g)| {
                scene
                    .passes(*g, &scene.scan, full, opts.tolerance, step)
                    .ok()
            })
            .collect();
        for c in continued {
            let f = fit(&c.g);
            if f.confidence > best_fit.confidence {
                (best, best_fit) = (c, f);
            }
        }
    }
    let centre = centroid(&scene.model)?;
    for _ in 0..rounds.max(1) {
        let at = best.g.apply(&scene.sensor);
        let visible = scene.visible_from(at, scene.points, scene.seed, Cut::Scan)?;
        let moved: Vec<[f32; 3]> = scene.scan.iter().map(|p| best.g.apply_f32(*p)).collect();
        // The passes' result stands where the last step fails or scores lower.
        let Ok((mut delta, r)) = finish(&visible, &scene.model, &moved) else {
            break;
        };
        if views > 1 {
            // A turned view that sees too little of the model, or whose loop fails, drops out.
            let (mut sum, mut n) = (delta.log(), 1.0);
            for view in views_around(at.into(), centre.into(), views, FINISH_VIEW_TURN_DEG)?
                .into_iter()
                .skip(1)
            {
                let Ok(seen) = scene.visible_from(view.into(), scene.points, scene.seed, Cut::Scan)
                else {
                    continue;
                };
                if let Ok((d, _)) = finish(&seen, &scene.model, &moved) {
                    sum += d.log();
                    n += 1.0;
                }
            }
            delta = Se3::exp(&(sum / n));
        }
        let g = delta * best.g;
        let f = fit(&g);
        if f.confidence < best_fit.confidence {
            break;
        }
        (best.g, best.residual, best_fit) = (g, r, f);
        if settled(&delta, opts.tolerance) {
            break;
        }
    }
    let result = scene.unscaled(&best.g);
    let first = scene.unscaled(&g0);
    let checked = scorer.check(&result, opts.keep_start.then_some(&first));
    Ok(ScanRegistration {
        transform: checked.transform,
        fit: checked.fit,
        kept_start: checked.kept_start,
        searched,
        passes: best.passes,
        converged: best.converged,
        visible: best.visible,
        residual: best.residual,
        elapsed: started.elapsed(),
    })
}
