//! The point cloud type and the operations on it: centring, normalisation, resampling, noise.

use crate::{GeomError, Se3};
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// A point cloud: contiguous `[f32; 3]` points and, optionally, one normal per point.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    points: Vec<[f32; 3]>,
    normals: Option<Vec<[f32; 3]>>,
}

/// An axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundingBox {
    /// The smallest coordinate on each axis.
    pub min: [f32; 3],
    /// The largest coordinate on each axis.
    pub max: [f32; 3],
}

impl BoundingBox {
    /// The box of `points`; `None` for none.
    pub fn of(points: &[[f32; 3]]) -> Option<Self> {
        let first = *points.first()?;
        let mut b = Self {
            min: first,
            max: first,
        };
        for p in points {
            for i in 0..3 {
                b.min[i] = b.min[i].min(p[i]);
                b.max[i] = b.max[i].max(p[i]);
            }
        }
        Some(b)
    }

    /// The extent on each axis.
    pub fn extent(&self) -> [f32; 3] {
        std::array::from_fn(|i| self.max[i] - self.min[i])
    }

    /// The largest extent over the three axes.
    pub fn max_extent(&self) -> f32 {
        let e = self.extent();
        e[0].max(e[1]).max(e[2])
    }
}

/// The similarity the reference's unit-box normalisation applied: `q = p / scale − offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnitBox {
    /// The largest bounding-box extent the points were divided by.
    pub scale: f64,
    /// The mean subtracted after scaling.
    pub offset: [f64; 3],
}

impl UnitBox {
    /// Maps a point of the original cloud into the unit box.
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        std::array::from_fn(|i| (p[i] as f64 / self.scale - self.offset[i]) as f32)
    }

    /// Maps a point of the unit box back to the original units.
    pub fn undo(&self, q: [f32; 3]) -> [f32; 3] {
        std::array::from_fn(|i| ((q[i] as f64 + self.offset[i]) * self.scale) as f32)
    }
}

/// How many dimensions a cloud's points span, by the spread of its covariance: a direction
/// counts when its variance is at least [`Spread::RELATIVE_VARIANCE`] of the widest one's
/// (a spread of 10⁻⁴ of the widest), so rounding noise on a plane still reads as a plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Spread {
    /// All points are one point.
    Coincident,
    /// The points lie on a line.
    Collinear,
    /// The points lie on a plane.
    Planar,
    /// The points span all three dimensions.
    Solid,
}

impl Spread {
    /// The smallest variance, relative to the widest direction's, that counts as a dimension.
    pub const RELATIVE_VARIANCE: f64 = 1e-8;

    /// The spread of `points`; an error for none.
    pub fn of(points: &[[f32; 3]]) -> Result<Self, GeomError> {
        let c = centroid(points)?;
        // Identical points have an empty box whatever the rounding of their mean.
        if BoundingBox::of(points).is_some_and(|b| b.max_extent() == 0.0) {
            return Ok(Spread::Coincident);
        }
        let mut cov = nalgebra::Matrix3::<f64>::zeros();
        for p in points {
            let d = nalgebra::Vector3::from_fn(|i, _| p[i] as f64 - c[i]);
            cov += d * d.transpose();
        }
        let mut e: Vec<f64> = cov.symmetric_eigenvalues().iter().copied().collect();
        e.sort_by(|a, b| b.total_cmp(a));
        let floor = Self::RELATIVE_VARIANCE * e[0];
        Ok(if e[0].is_nan() || e[0] <= 0.0 {
            Spread::Coincident
        } else if e[1] < floor {
            Spread::Collinear
        } else if e[2] < floor {
            Spread::Planar
        } else {
            Spread::Solid
        })
    }

    /// An error naming `what` (the source, the template, the model) when its points span
    /// less than `needed`.
    pub fn require(
        points: &[[f32; 3]],
        what: &'static str,
        needed: Spread,
    ) -> Result<(), GeomError> {
        let spread = Self::of(points)?;
        if spread < needed {
            Err(GeomError::Degenerate { what, spread })
        } else {
            Ok(())
        }
    }

    /// What the points do, for an error message.
    pub fn describe(self) -> &'static str {
        match self {
            Spread::Coincident => "all coincide: there is no shape to register",
            Spread::Collinear => "lie on a line: the rotation about that line cannot be found",
            Spread::Planar => {
                "lie on a plane: the turn about its normal and the shift along it cannot be found"
            }
            Spread::Solid => "span all three dimensions",
        }
    }
}

/// The mean of `points`, in `f64`; an error for none.
pub fn centroid(points: &[[f32; 3]]) -> Result<[f64; 3], GeomError> {
    if points.is_empty() {
        return Err(GeomError::EmptyCloud);
    }
    let mut s = [0.0f64; 3];
    for p in points {
        for i in 0..3 {
            s[i] += p[i] as f64;
        }
    }
    let n = points.len() as f64;
    Ok(s.map(|v| v / n))
}

impl PointCloud {
    /// A cloud without normals.
    pub fn new(points: Vec<[f32; 3]>) -> Self {
        Self {
            points,
            normals: None,
        }
    }

    /// A cloud with one normal per point.
    pub fn with_normals(points: Vec<[f32; 3]>, normals: Vec<[f32; 3]>) -> Result<Self, GeomError> {
        if normals.len() != points.len() {
            return Err(GeomError::NormalCount {
                points: points.len(),
                normals: normals.len(),
            });
        }
        Ok(Self {
            points,
            normals: Some(normals),
        })
    }

    /// The points.
    pub fn points(&self) -> &[[f32; 3]] {
        &self.points
    }

    /// The points, for changing in place.
    pub fn points_mut(&mut self) -> &mut [[f32; 3]] {
        &mut self.points
    }

    /// The normals, when the cloud has them.
    pub fn normals(&self) -> Option<&[[f32; 3]]> {
        self.normals.as_deref()
    }

    /// Drops the normals.
    pub fn without_normals(mut self) -> Self {
        self.normals = None;
        self
    }

    /// Splits the cloud into points and normals.
    pub fn into_parts(self) -> (Vec<[f32; 3]>, Option<Vec<[f32; 3]>>) {
        (self.points, self.normals)
    }

    /// The number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Fails on an empty cloud or a NaN/infinite coordinate, naming the first bad point.
    pub fn validate(&self) -> Result<(), GeomError> {
        if self.points.is_empty() {
            return Err(GeomError::EmptyCloud);
        }
        match self
            .points
            .iter()
            .position(|p| p.iter().any(|v| !v.is_finite()))
        {
            Some(index) => Err(GeomError::NonFinite {
                index,
                value: self.points[index],
            }),
            None => Ok(()),
        }
    }

    /// The axis-aligned bounding box, `None` for an empty cloud.
    pub fn bounding_box(&self) -> Option<BoundingBox> {
        BoundingBox::of(&self.points)
    }

    /// The mean of the points, accumulated in `f64`.
    pub fn centroid(&self) -> Result<[f64; 3], GeomError> {
        centroid(&self.points)
    }

    /// Moves every point by `d`.
    pub fn translate(&mut self, d: [f64; 3]) {
        for p in &mut self.points {
            for i in 0..3 {
                p[i] = (p[i] as f64 + d[i]) as f32;
            }
        }
    }

    /// Centres the cloud on its mean and returns the mean that was subtracted.
    pub fn centre(&mut self) -> Result<[f64; 3], GeomError> {
        let c = self.centroid()?;
        self.translate(c.map(|v| -v));
        Ok(c)
    }

    /// Applies a rigid transform to points (and rotates normals) in place.
    pub fn transform(&mut self, g: &Se3) {
        for p in &mut self.points {
            *p = g.apply_f32(*p);
        }
        if let Some(ns) = &mut self.normals {
            for n in ns {
                *n = g.rotate_f32(*n);
            }
        }
    }

    /// A transformed copy.
    pub fn transformed(&self, g: &Se3) -> Self {
        let mut c = self.clone();
        c.transform(g);
        c
    }

    /// The reference's unit-box normalisation: divide by the largest bounding-box extent, then
    /// subtract the mean. Returns the similarity applied, so it can be undone.
    pub fn normalize_unit_box(&mut self) -> Result<UnitBox, GeomError> {
        let b = self.bounding_box().ok_or(GeomError::EmptyCloud)?;
        let scale = b.max_extent() as f64;
        if !(scale > 0.0 && scale.is_finite()) {
            return Err(GeomError::ZeroExtent);
        }
        for p in &mut self.points {
            for v in p.iter_mut() {
                *v = (*v as f64 / scale) as f32;
            }
        }
        let offset = self.centroid()?;
        self.translate(offset.map(|v| -v));
        Ok(UnitBox { scale, offset })
    }

    /// The points at `indices` (and their normals), in that order.
    ///
    /// # Panics
    /// When an index is out of range; the indices come from this crate's samplers.
    pub fn select(&self, indices: &[usize]) -> Self {
        Self {
            points: indices.iter().map(|&i| self.points[i]).collect(),
            normals: self
                .normals
                .as_ref()
                .map(|ns| indices.iter().map(|&i| ns[i]).collect()),
        }
    }

    /// The points whose mask entry is true.
    pub fn filter(&self, mask: &[bool]) -> Self {
        let idx: Vec<usize> = mask
            .iter()
            .enumerate()
            .filter(|(_, m)| **m)
            .map(|(i, _)| i)
            .collect();
        self.select(&idx)
    }

    /// A seeded resample to `n` points, as the reference: a random subset without replacement
    /// when the cloud has at least `n` points, else random permutations repeated until `n`.
    pub fn resample<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> Result<Self, GeomError> {
        Ok(self.select(&resample_indices(self.len(), n, rng)?))
    }

    /// The cloud itself, or where it has more than `n` points (`n` > 0) a subsample of `n`
    /// drawn with `seed`: a bound on the cost of a stage on dense clouds.
    pub fn at_most(&self, n: usize, seed: u64) -> Result<Self, GeomError> {
        if n > 0 && self.len() > n {
            self.resample(n, &mut crate::rng(seed))
        } else {
            Ok(self.clone())
        }
    }

    /// Adds Gaussian noise of standard deviation `sigma` to every coordinate.
    pub fn add_gaussian_noise<R: Rng + ?Sized>(
        &mut self,
        sigma: f64,
        rng: &mut R,
    ) -> Result<(), GeomError> {
        if sigma == 0.0 {
            return Ok(());
        }
        let normal = Normal::new(0.0, sigma)
            .map_err(|_| GeomError::InvalidParameter(format!("noise sigma {sigma}")))?;
        for p in &mut self.points {
            for v in p.iter_mut() {
                *v = (*v as f64 + normal.sample(rng)) as f32;
            }
        }
        Ok(())
    }

    /// The reference classifier's jitter: Gaussian noise of `sigma` clipped to `±clip`.
    pub fn jitter<R: Rng + ?Sized>(
        &mut self,
        sigma: f64,
        clip: f64,
        rng: &mut R,
    ) -> Result<(), GeomError> {
        let normal = Normal::new(0.0, sigma)
            .map_err(|_| GeomError::InvalidParameter(format!("jitter sigma {sigma}")))?;
        for p in &mut self.points {
            for v in p.iter_mut() {
                let d: f64 = normal.sample(rng);
                *v = (*v as f64 + d.clamp(-clip, clip)) as f32;
            }
        }
        Ok(())
    }
}

impl PointCloud {
    /// One point per occupied voxel of side `size`: the mean of the points in it (normals are
    /// averaged and renormalised). Output order follows the first point of each voxel.
    pub fn voxel_downsample(&self, size: f64) -> Result<Self, GeomError> {
        if !(size > 0.0 && size.is_finite()) {
            return Err(GeomError::InvalidParameter(format!(
                "voxel size {size} must be positive"
            )));
        }
        self.validate()?;
        let mut index: std::collections::HashMap<[i64; 3], usize> =
            std::collections::HashMap::new();
        let mut sums: Vec<([f64; 3], [f64; 3], usize)> = Vec::new();
        for (i, p) in self.points.iter().enumerate() {
            let key = p.map(|v| (v as f64 / size).floor() as i64);
            let slot = *index.entry(key).or_insert_with(|| {
                sums.push(([0.0; 3], [0.0; 3], 0));
                sums.len() - 1
            });
            let s = &mut sums[slot];
            for k in 0..3 {
                s.0[k] += p[k] as f64;
            }
            if let Some(ns) = &self.normals {
                for k in 0..3 {
                    s.1[k] += ns[i][k] as f64;
                }
            }
            s.2 += 1;
        }
        let points = sums
            .iter()
            .map(|s| s.0.map(|v| (v / s.2 as f64) as f32))
            .collect();
        let normals = self.normals.as_ref().map(|_| {
            sums.iter()
                .map(|s| {
                    let l = (s.1[0] * s.1[0] + s.1[1] * s.1[1] + s.1[2] * s.1[2])
                        .sqrt()
                        .max(f64::MIN_POSITIVE);
                    s.1.map(|v| (v / l) as f32)
                })
                .collect()
        });
        Ok(Self { points, normals })
    }
}

/// Indices for [`PointCloud::resample`].
pub fn resample_indices<R: Rng + ?Sized>(
    len: usize,
    n: usize,
    rng: &mut R,
) -> Result<Vec<usize>, GeomError> {
    if len == 0 {
        return Err(GeomError::EmptyCloud);
    }
    if len >= n {
        return Ok(rand::seq::index::sample(rng, len, n).into_vec());
    }
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let mut perm: Vec<usize> = (0..len).collect();
        rand::seq::SliceRandom::shuffle(perm.as_mut_slice(), rng);
        let take = (n - out.len()).min(len);
        out.extend_from_slice(&perm[..take]);
    }
    Ok(out)
}
