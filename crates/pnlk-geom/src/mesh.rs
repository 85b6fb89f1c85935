//! Triangle meshes and area-weighted surface sampling.

use crate::{GeomError, PointCloud};
use rand::Rng;

/// A triangle mesh: vertices and triangles as vertex indices.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriangleMesh {
    /// The vertices.
    pub vertices: Vec<[f32; 3]>,
    /// The triangles, three vertex indices each.
    pub triangles: Vec<[u32; 3]>,
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f64; 3] {
    std::array::from_fn(|i| a[i] as f64 - b[i] as f64)
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

impl TriangleMesh {
    /// A mesh whose triangles are checked to refer to existing vertices.
    pub fn new(vertices: Vec<[f32; 3]>, triangles: Vec<[u32; 3]>) -> Result<Self, GeomError> {
        let mesh = Self {
            vertices,
            triangles,
        };
        mesh.validate()?;
        Ok(mesh)
    }

    /// Fails when a triangle refers to a vertex that does not exist.
    pub fn validate(&self) -> Result<(), GeomError> {
        let n = self.vertices.len();
        for (face, t) in self.triangles.iter().enumerate() {
            if let Some(&vertex) = t.iter().find(|&&v| v as usize >= n) {
                return Err(GeomError::FaceIndex {
                    face,
                    vertex,
                    vertices: n,
                });
            }
        }
        Ok(())
    }

    /// The area of each triangle.
    pub fn triangle_areas(&self) -> Vec<f64> {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i as usize]);
                0.5 * norm(cross(sub(b, a), sub(c, a)))
            })
            .collect()
    }

    /// The total surface area.
    pub fn area(&self) -> f64 {
        self.triangle_areas().iter().sum()
    }

    /// `n` points drawn uniformly over the surface (triangles chosen by area, points uniform
    /// in each triangle), with the triangles' unit normals.
    pub fn sample_surface<R: Rng + ?Sized>(
        &self,
        n: usize,
        rng: &mut R,
    ) -> Result<PointCloud, GeomError> {
        self.validate()?;
        let areas = self.triangle_areas();
        let mut cumulative = Vec::with_capacity(areas.len());
        let mut total = 0.0;
        for a in &areas {
            total += if a.is_finite() { *a } else { 0.0 };
            cumulative.push(total);
        }
        if !(total > 0.0 && total.is_finite()) {
            return Err(GeomError::DegenerateMesh);
        }
        let mut points = Vec::with_capacity(n);
        let mut normals = Vec::with_capacity(n);
        for _ in 0..n {
            let u: f64 = rng.random::<f64>() * total;
            let k = cumulative.partition_point(|&c| c <= u).min(areas.len() - 1);
            let [a, b, c] = self.triangles[k].map(|i| self.vertices[i as usize]);
            let (r1, r2): (f64, f64) = (rng.random(), rng.random());
            let s = r1.sqrt();
            let (wa, wb, wc) = (1.0 - s, s * (1.0 - r2), s * r2);
            points.push(std::array::from_fn(|i| {
                (wa * a[i] as f64 + wb * b[i] as f64 + wc * c[i] as f64) as f32
            }));
            let nrm = cross(sub(b, a), sub(c, a));
            let l = norm(nrm).max(f64::MIN_POSITIVE);
            normals.push(nrm.map(|v| (v / l) as f32));
        }
        PointCloud::with_normals(points, normals)
    }
}
