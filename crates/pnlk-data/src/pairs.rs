//! Registration pairs with known ground truth: a cloud, and a rigidly moved (optionally
//! resampled, noisy) copy of it.

use pnlk_geom::perturb::TestPerturbation;
use pnlk_geom::{GeomError, PointCloud, Se3, rng};

/// How to make a source from a template.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairSpec {
    /// The rotation angle of the perturbation, in degrees (about a random axis).
    pub angle_deg: f64,
    /// Each translation component is uniform in `[0, max_translation]`.
    pub max_translation: f64,
    /// Resample the source to this many points (independently of the template).
    pub resample: Option<usize>,
    /// Gaussian noise added to the source, standard deviation in the cloud's units.
    pub noise: f64,
    /// The seed of every random choice.
    pub seed: u64,
}

impl Default for PairSpec {
    fn default() -> Self {
        Self {
            angle_deg: 30.0,
            max_translation: 0.3,
            resample: None,
            noise: 0.0,
            seed: 0,
        }
    }
}

/// A source cloud made from a template, with the transform that maps it back.
#[derive(Debug, Clone)]
pub struct Pair {
    /// The moved copy.
    pub source: PointCloud,
    /// The ground truth mapping `source` onto the template (`G_gt = igt⁻¹`).
    pub truth: Se3,
    /// The perturbation drawn (template → source, the reference's `igt`).
    pub perturbation: TestPerturbation,
}

/// Makes a source from `template` as `spec` says: the reference's test perturbation
/// (`p1 = igt·p0`, a fixed angle about a uniform axis, translation uniform per axis), then the
/// optional resample and noise.
pub fn make_pair(template: &PointCloud, spec: &PairSpec) -> Result<Pair, GeomError> {
    template.validate()?;
    let mut r = rng(spec.seed);
    let perturbation = TestPerturbation::sample(spec.angle_deg, spec.max_translation, &mut r)?;
    let igt = perturbation.transform();
    let mut source = match spec.resample {
        Some(n) if n > 0 => template.resample(n, &mut r)?,
        Some(_) => return Err(GeomError::InvalidParameter("resample to 0 points".into())),
        None => template.clone(),
    };
    source.transform(&igt);
    source.add_gaussian_noise(spec.noise, &mut r)?;
    Ok(Pair {
        source,
        truth: igt.inverse(),
        perturbation,
    })
}
