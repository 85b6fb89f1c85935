//! The demo: registration pairs from built-in shapes (and the shared real data when present),
//! registered from known initial angles, summarised per angle.
//!
//! Each pair is registered by every [`Method`] asked for (point-to-point ICP, PointNetLK with
//! a model, PointNetLK refined by ICP).

use crate::eval::methods::{Budget, Kind, Method};
use crate::report::{PAPER_THRESHOLDS, Summary};
use pnlk::icp::IcpMethod;
use pnlk::lk::LkConfig;
use pnlk::model::FeatureExtractor;
use pnlk_data::pairs::{PairSpec, make_pair};
use pnlk_geom::metrics::PoseError;
use pnlk_geom::{PointCloud, TriangleMesh, rng, shapes};
use std::path::{Path, PathBuf};

/// Demo settings.
#[derive(Debug, Clone)]
pub struct DemoConfig {
    /// Initial rotation angles, degrees.
    pub angles: Vec<f64>,
    /// Pairs per shape and angle.
    pub trials: usize,
    /// Points in each cloud (2048 by default, as in ModelNet40's HDF5 clouds: at 1000 the
    /// features' sampling noise alone moves PointNetLK's translation by about 0.004).
    pub points: usize,
    /// The seed of every random choice.
    pub seed: u64,
    /// PointNetLK updates (the paper's protocol: 10).
    pub lk_iterations: usize,
    /// ICP iterations at most (ICP starts from the centroid alignment, as LK does).
    pub icp_iterations: usize,
    /// Shapes per unseen procedural family.
    pub shapes_per_family: usize,
}

impl Default for DemoConfig {
    /// The quick demo: 0°, 30°, 60° and 90°, two pairs per shape (about a minute on two cores
    /// with the shared data).
    fn default() -> Self {
        Self {
            angles: vec![0.0, 30.0, 60.0, 90.0],
            trials: 2,
            points: 2048,
            seed: 1,
            lk_iterations: 10,
            icp_iterations: 50,
            shapes_per_family: 1,
        }
    }
}

impl DemoConfig {
    /// The README's large table: 0°–90° in steps of 10°, 5 pairs per shape, 4 shapes per
    /// unseen family.
    pub fn full() -> Self {
        Self {
            angles: (0..=9).map(|i| 10.0 * i as f64).collect(),
            trials: 5,
            shapes_per_family: 4,
            ..Self::default()
        }
    }
}

/// One dataset of the demo: named template clouds, dense and normalised to the unit box.
pub struct DemoSet {
    /// Its name in the table.
    pub name: String,
    /// The dense template clouds.
    pub clouds: Vec<PointCloud>,
}

/// One row of the demo table.
#[derive(Debug, Clone)]
pub struct DemoRow {
    /// The dataset.
    pub set: String,
    /// The initial angle, degrees.
    pub angle_deg: f64,
    /// Each method's errors (in the order asked for), summarised at the paper's thresholds.
    pub results: Vec<Summary>,
}

fn dense(mesh: &TriangleMesh, seed: u64) -> Result<PointCloud, pnlk_geom::GeomError> {
    let mut c = mesh
        .sample_surface(10_000, &mut rng(seed))?
        .without_normals();
    c.normalize_unit_box()?;
    Ok(c)
}

/// The built-in asymmetric shapes.
pub fn builtin_set() -> Result<DemoSet, pnlk_geom::GeomError> {
    let lamp = shapes::cylinder(0.3, 0.06, 24)
        .merge(&shapes::cylinder(0.03, 0.7, 12).translated([0.1, 0.0, 0.35]))
        .merge(&shapes::cone(0.18, 0.25, 16).translated([0.25, 0.1, 0.72]));
    let vehicle = shapes::cuboid([1.0, 0.45, 0.25])
        .merge(&shapes::cuboid([0.45, 0.4, 0.2]).translated([-0.15, 0.0, 0.22]))
        .merge(&shapes::torus(0.09, 0.04, 8, 16).translated([0.32, 0.25, -0.12]))
        .merge(&shapes::torus(0.11, 0.05, 8, 16).translated([-0.32, 0.25, -0.12]))
        .merge(&shapes::sphere(0.06, 6, 10).translated([0.5, -0.15, 0.05]));
    let clouds = [shapes::asymmetric_assembly(), lamp, vehicle]
        .iter()
        .enumerate()
        .map(|(i, m)| dense(m, 100 + i as u64))
        .collect::<Result<_, _>>()?;
    Ok(DemoSet {
        name: "built-in shapes".into(),
        clouds,
    })
}

/// Shapes of the procedural families that training never sees ([`Family::UNSEEN`]), `per_family`
/// of each, dense and in the unit box.
///
/// [`Family::UNSEEN`]: pnlk_data::procedural::Family::UNSEEN
pub fn unseen_set(per_family: usize, seed: u64) -> Result<DemoSet, pnlk_data::DataError> {
    use pnlk_data::Dataset;
    let set = pnlk_data::procedural::ProceduralSet::unseen(per_family, 10_000, seed);
    let clouds = (0..set.len())
        .map(|i| set.get(i).map(|s| s.cloud))
        .collect::<Result<_, _>>()?;
    Ok(DemoSet {
        name: "unseen procedural families".into(),
        clouds,
    })
}

/// A file of the shared data that could not be used, and why.
#[derive(Debug, Clone)]
pub struct Skipped {
    /// The file.
    pub path: PathBuf,
    /// What was wrong with it.
    pub reason: String,
}

/// Real shapes from a `shared/data` folder, where present: the ModelNet40 meshes under
/// `modelnet/` (sorted), and the Stanford bunny and dragon reconstructions; one set each.
/// Files that do not load are returned beside them, with the reason.
pub fn shared_sets(data: &Path) -> (Vec<DemoSet>, Vec<Skipped>) {
    let mut skipped = Vec::new();
    let mut load = |p: &Path| -> Option<PointCloud> {
        let cloud = match pnlk_io::load_mesh(p) {
            Ok(mesh) => dense(&mesh, 7).map_err(|e| e.to_string()),
            Err(e) => Err(e.to_string()),
        };
        cloud
            .inspect_err(|reason| {
                skipped.push(Skipped {
                    path: p.to_path_buf(),
                    reason: reason.clone(),
                })
            })
            .ok()
    };
    let mut meshes: Vec<PathBuf> = std::fs::read_dir(data.join("modelnet"))
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .flat_map(|d| std::fs::read_dir(d.path()).into_iter().flatten())
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("off")))
        .collect();
    meshes.sort();
    let scans = [
        "stanford_bunny/reconstruction/bun_zipper_res2.ply",
        "stanford_dragon/dragon_vrip_res4.ply",
    ];
    let sets = [
        ("ModelNet40 meshes", meshes),
        (
            "bunny and dragon",
            scans.iter().map(|f| data.join(f)).collect(),
        ),
    ];
    let sets = sets
        .into_iter()
        .filter_map(|(name, files)| {
            let clouds: Vec<PointCloud> = files.iter().filter_map(|f| load(f)).collect();
            (!clouds.is_empty()).then(|| DemoSet {
                name: name.into(),
                clouds,
            })
        })
        .collect();
    (sets, skipped)
}

/// Registers every pair of a set at every angle by every method and summarises per angle.
pub fn run_set(
    set: &DemoSet,
    cfg: &DemoConfig,
    methods: &[Method],
    mut tick: impl FnMut(),
) -> Result<Vec<DemoRow>, pnlk_geom::GeomError> {
    let mut rows = Vec::new();
    let budget = Budget {
        lk_iterations: cfg.lk_iterations,
        icp_iterations: cfg.icp_iterations,
        icp_from_centroids: true,
        icp_trim: 0.0,
    };
    for (ai, &angle) in cfg.angles.iter().enumerate() {
        let mut errors = vec![Vec::new(); methods.len()];
        for (ci, cloud) in set.clouds.iter().enumerate() {
            for t in 0..cfg.trials {
                let seed = cfg.seed ^ ((ai as u64) << 40 | (ci as u64) << 20 | t as u64);
                let template = cloud.resample(cfg.points, &mut rng(seed.wrapping_add(17)))?;
                let spec = PairSpec {
                    angle_deg: angle,
                    resample: Some(cfg.points),
                    seed,
                    ..PairSpec::default()
                };
                let pair = make_pair(cloud, &spec)?;
                let estimates = Method::run_all(methods, &pair.source, &template, &budget)?;
                for (estimate, e) in estimates.iter().zip(errors.iter_mut()) {
                    e.push(PoseError::between(&estimate.transform, &pair.truth));
                }
                tick();
            }
        }
        rows.push(DemoRow {
            set: set.name.clone(),
            angle_deg: angle,
            results: errors
                .iter()
                .map(|e| Summary::of(e, PAPER_THRESHOLDS))
                .collect(),
        });
    }
    Ok(rows)
}

/// The methods of the demo: point-to-point ICP, PointNetLK with `net` and the loop `lk`,
/// PointNetLK + ICP, and the learning3d checkpoint in the references' loop when given.
pub fn methods<'a>(
    net: &'a dyn FeatureExtractor,
    lk: LkConfig,
    reference: Option<&'a dyn FeatureExtractor>,
) -> Vec<Method<'a>> {
    let p2p = IcpMethod::PointToPoint;
    let mut methods = vec![
        ("ICP", Kind::Icp(p2p)),
        ("LK", Kind::Lk(net, lk)),
        ("LK+ICP", Kind::LkIcp(net, lk, p2p)),
    ];
    if let Some(r) = reference {
        methods.push(("learning3d", Kind::Lk(r, LkConfig::reference())));
    }
    methods
        .into_iter()
        .map(|(name, kind)| Method {
            name: name.into(),
            kind,
        })
        .collect()
}

/// The demo's data: the unseen procedural families, the built-in shapes, and the shared
/// data's sets when `data` is given (with the files that were skipped).
pub fn sets(
    cfg: &DemoConfig,
    data: Option<&Path>,
) -> Result<(Vec<DemoSet>, Vec<Skipped>), pnlk_data::DataError> {
    let mut sets = vec![unseen_set(cfg.shapes_per_family, cfg.seed)?, builtin_set()?];
    let mut skipped = Vec::new();
    if let Some(dir) = data {
        let (found, s) = shared_sets(dir);
        sets.extend(found);
        skipped = s;
    }
    Ok((sets, skipped))
}

/// The number of pairs [`run`] registers.
pub fn pair_count(sets: &[DemoSet], cfg: &DemoConfig) -> usize {
    sets.iter().map(|s| s.clouds.len()).sum::<usize>() * cfg.angles.len() * cfg.trials
}

/// Registers every set (see [`run_set`]); `tick` is called after each pair.
pub fn run(
    sets: &[DemoSet],
    cfg: &DemoConfig,
    methods: &[Method],
    mut tick: impl FnMut(),
) -> Result<Vec<DemoRow>, pnlk_geom::GeomError> {
    let mut rows = Vec::new();
    for set in sets {
        rows.extend(run_set(set, cfg, methods, &mut tick)?);
    }
    Ok(rows)
}

/// The demo table: per set and angle, each method's success rate and median rotation error.
pub fn table(methods: &[Method], rows: &[DemoRow]) -> String {
    let mut header = vec!["data", "angle", "pairs"];
    header.extend(methods.iter().map(|m| m.name.as_str()));
    let cells: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let mut row = vec![
                r.set.clone(),
                format!("{:.0}°", r.angle_deg),
                r.results.first().map_or(0, |s| s.count).to_string(),
            ];
            row.extend(r.results.iter().map(|s| {
                format!(
                    "{:>4.0}% {:>6.2}°",
                    100.0 * s.success_rate,
                    s.median_rotation_deg
                )
            }));
            row
        })
        .collect();
    crate::report::table(&header, &cells)
}
