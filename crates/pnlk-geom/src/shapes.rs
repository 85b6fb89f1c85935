//! Primitive triangle meshes, so tests and demos can make data without files.

use crate::TriangleMesh;
use std::f64::consts::TAU;

/// An axis-aligned box centred at the origin with the given side lengths.
pub fn cuboid(size: [f32; 3]) -> TriangleMesh {
    let h = size.map(|s| s / 2.0);
    let vertices: Vec<[f32; 3]> = (0..8)
        .map(|i| {
            [
                if i & 1 == 0 { -h[0] } else { h[0] },
                if i & 2 == 0 { -h[1] } else { h[1] },
                if i & 4 == 0 { -h[2] } else { h[2] },
            ]
        })
        .collect();
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let triangles = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    TriangleMesh {
        vertices,
        triangles,
    }
}

/// A surface of revolution about z: `profile` gives (radius, z) pairs from bottom to top,
/// swept through `segments` steps; a zero radius closes the surface at that end.
pub fn revolve(profile: &[(f32, f32)], segments: usize) -> TriangleMesh {
    let segments = segments.max(3);
    let mut vertices = Vec::with_capacity(profile.len() * segments);
    for &(r, z) in profile {
        for s in 0..segments {
            let a = TAU * s as f64 / segments as f64;
            vertices.push([(r as f64 * a.cos()) as f32, (r as f64 * a.sin()) as f32, z]);
        }
    }
    let mut triangles = Vec::new();
    for ring in 0..profile.len().saturating_sub(1) {
        for s in 0..segments {
            let a = (ring * segments + s) as u32;
            let b = (ring * segments + (s + 1) % segments) as u32;
            let c = a + segments as u32;
            let d = b + segments as u32;
            triangles.push([a, b, d]);
            triangles.push([a, d, c]);
        }
    }
    TriangleMesh {
        vertices,
        triangles,
    }
}

/// A closed cylinder about z, centred at the origin.
pub fn cylinder(radius: f32, height: f32, segments: usize) -> TriangleMesh {
    let h = height / 2.0;
    revolve(&[(0.0, -h), (radius, -h), (radius, h), (0.0, h)], segments)
}

/// A closed cone about z with its apex up, centred at half height.
pub fn cone(radius: f32, height: f32, segments: usize) -> TriangleMesh {
    let h = height / 2.0;
    revolve(&[(0.0, -h), (radius, -h), (0.0, h)], segments)
}

/// A sphere centred at the origin.
pub fn sphere(radius: f32, rings: usize, segments: usize) -> TriangleMesh {
    let rings = rings.max(2);
    let profile: Vec<(f32, f32)> = (0..=rings)
        .map(|i| {
            let a = std::f64::consts::PI * i as f64 / rings as f64;
            (
                (radius as f64 * a.sin()) as f32,
                (-radius as f64 * a.cos()) as f32,
            )
        })
        .collect();
    revolve(&profile, segments)
}

/// A torus about z with major radius `major` and tube radius `minor`.
pub fn torus(major: f32, minor: f32, rings: usize, segments: usize) -> TriangleMesh {
    let rings = rings.max(3);
    let profile: Vec<(f32, f32)> = (0..=rings)
        .map(|i| {
            let a = TAU * i as f64 / rings as f64;
            (
                (major as f64 - minor as f64 * a.cos()) as f32,
                (-minor as f64 * a.sin()) as f32,
            )
        })
        .collect();
    revolve(&profile, segments)
}

/// A prism: the polygon `outline` (counter-clockwise in the xy plane, star-shaped about its
/// centroid) extruded from z = −height/2 to height/2, with both caps.
pub fn extrude(outline: &[[f32; 2]], height: f32) -> TriangleMesh {
    let n = outline.len();
    let h = height / 2.0;
    let c = outline.iter().fold([0f32; 2], |a, p| {
        [a[0] + p[0] / n as f32, a[1] + p[1] / n as f32]
    });
    let mut vertices: Vec<[f32; 3]> = Vec::with_capacity(2 * n + 2);
    for z in [-h, h] {
        vertices.extend(outline.iter().map(|p| [p[0], p[1], z]));
    }
    vertices.push([c[0], c[1], -h]);
    vertices.push([c[0], c[1], h]);
    let (cb, ct) = ((2 * n) as u32, (2 * n + 1) as u32);
    let mut triangles = Vec::with_capacity(4 * n);
    for i in 0..n {
        let (a, b) = (i as u32, ((i + 1) % n) as u32);
        let (a2, b2) = (a + n as u32, b + n as u32);
        triangles.extend([[a, b, b2], [a, b2, a2], [cb, b, a], [ct, a2, b2]]);
    }
    TriangleMesh {
        vertices,
        triangles,
    }
}

impl TriangleMesh {
    /// Applies a rigid transform to every vertex.
    pub fn transformed(mut self, g: &crate::Se3) -> Self {
        for v in &mut self.vertices {
            *v = g.apply_f32(*v);
        }
        self
    }

    /// Scales every vertex per axis.
    pub fn scaled(mut self, s: [f32; 3]) -> Self {
        for v in &mut self.vertices {
            for i in 0..3 {
                v[i] *= s[i];
            }
        }
        self
    }

    /// Moves every vertex by `d`.
    pub fn translated(mut self, d: [f32; 3]) -> Self {
        for v in &mut self.vertices {
            for i in 0..3 {
                v[i] += d[i];
            }
        }
        self
    }

    /// Appends another mesh's vertices and triangles.
    pub fn merge(mut self, other: &TriangleMesh) -> Self {
        let base = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + base)));
        self
    }
}

/// An asymmetric test object (a table-like assembly with one long leg and a knob): no rotation
/// maps it onto itself, so registration of it has a unique answer.
pub fn asymmetric_assembly() -> TriangleMesh {
    cuboid([1.0, 0.6, 0.08])
        .merge(&cylinder(0.05, 0.5, 12).translated([0.42, 0.22, -0.29]))
        .merge(&cylinder(0.05, 0.35, 12).translated([-0.42, 0.22, -0.215]))
        .merge(&cuboid([0.1, 0.1, 0.7]).translated([0.42, -0.22, -0.39]))
        .merge(&sphere(0.12, 8, 12).translated([-0.25, -0.1, 0.16]))
        .merge(&cone(0.1, 0.3, 12).translated([0.2, 0.15, 0.19]))
}
