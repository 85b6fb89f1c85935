//! The demo: registration pairs from built-in shapes (and the shared real data when present),
//! registered from known initial angles, summarised per angle.
//!
//! Each pair is registered by point-to-point ICP and, when a model is given, by PointNetLK.

use crate::icp::{IcpConfig, icp};
use crate::model::FeatureExtractor;
use crate::pairs::{PairSpec, make_pair};
use crate::register::{RegisterOptions, register};
use crate::report::{PAPER_THRESHOLDS, Summary};
use pnlk_geom::metrics::PoseError;
use pnlk_geom::{PointCloud, Se3, TriangleMesh, rng, shapes};
use std::path::Path;

/// Demo settings.
#[derive(Debug, Clone)]
pub struct DemoConfig {
    /// Initial rotation angles, degrees.
    pub angles: Vec<f64>,
    /// Pairs per shape and angle.
    pub trials: usize,
    /// Points in each cloud.
    pub points: usize,
    /// The seed of every random choice.
    pub seed: u64,
}

impl Default for DemoConfig {
    fn default() -> Self {
        Self {
            angles: (0..=9).map(|i| 10.0 * i as f64).collect(),
            trials: 4,
            points: 1000,
            seed: 1,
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
    /// ICP's errors, summarised at the paper's thresholds.
    pub icp: Summary,
    /// PointNetLK's, when a model was given.
    pub lk: Option<Summary>,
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

/// Real scans and meshes from a `shared/data` folder, where they are present.
pub fn shared_set(data: &Path) -> Option<DemoSet> {
    let files = [
        "stanford_bunny/reconstruction/bun_zipper_res2.ply",
        "stanford_dragon/dragon_vrip_res4.ply",
        "modelnet/toilet/toilet_0001.off",
    ];
    let clouds: Vec<PointCloud> = files
        .iter()
        .filter_map(|f| {
            let mesh = pnlk_io::load_mesh(data.join(f)).ok()?;
            dense(&mesh, 7).ok()
        })
        .collect();
    (!clouds.is_empty()).then(|| DemoSet {
        name: "shared real data".into(),
        clouds,
    })
}

/// Registers every pair of a set at every angle (by ICP, and by PointNetLK with `model`) and
/// summarises per angle.
pub fn run_set(
    set: &DemoSet,
    cfg: &DemoConfig,
    model: Option<&dyn FeatureExtractor>,
    mut tick: impl FnMut(),
) -> Result<Vec<DemoRow>, pnlk_geom::GeomError> {
    let mut rows = Vec::new();
    let lk_opts = RegisterOptions {
        points: 0,
        ..RegisterOptions::default()
    };
    for (ai, &angle) in cfg.angles.iter().enumerate() {
        let mut icp_errors = Vec::new();
        let mut lk_errors = Vec::new();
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
                let r = icp(
                    &pair.source,
                    &template,
                    &Se3::identity(),
                    &IcpConfig::default(),
                )?;
                icp_errors.push(PoseError::between(&r.transform, &pair.truth));
                if let Some(net) = model {
                    let r = register(net, &pair.source, &template, &lk_opts)?;
                    lk_errors.push(PoseError::between(&r.transform, &pair.truth));
                }
                tick();
            }
        }
        rows.push(DemoRow {
            set: set.name.clone(),
            angle_deg: angle,
            icp: Summary::of(&icp_errors, PAPER_THRESHOLDS),
            lk: model.map(|_| Summary::of(&lk_errors, PAPER_THRESHOLDS)),
        });
    }
    Ok(rows)
}
