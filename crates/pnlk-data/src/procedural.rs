//! Procedural CAD-like shapes: primitive families (boxes, cylinders, cones, ellipsoids, tori,
//! extrusions) and assemblies of them (table-, chair-, lamp-, vehicle-, shelf-, mug- and
//! bottle-like), each with random proportions, each a class. Families are split once and for
//! all into seen (training) and unseen (generalisation), as the paper splits ModelNet40.

use super::{DataError, Dataset, Sample};
use pnlk_geom::shapes::{cone, cuboid, cylinder, extrude, revolve, sphere, torus};
use pnlk_geom::{Se3, TriangleMesh, Twist, rng};
use rand::Rng;
use std::f32::consts::TAU;

/// A family of shapes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Family {
    /// A box with random side lengths.
    Box,
    /// A closed cylinder.
    Cylinder,
    /// A closed cone.
    Cone,
    /// A sphere scaled differently on each axis.
    Ellipsoid,
    /// A torus.
    Torus,
    /// A random star-shaped polygon extruded.
    Extrusion,
    /// A slab on four legs.
    Table,
    /// A base, a pole and an off-centre shade.
    Lamp,
    /// A seat on four legs with a backrest.
    Chair,
    /// A body, a cabin and four wheels.
    Vehicle,
    /// Two side panels and several boards.
    Shelf,
    /// A cup with a handle.
    Mug,
    /// A body of revolution with a neck.
    Bottle,
}

impl Family {
    /// Every family, in label order.
    pub const ALL: [Family; 13] = [
        Family::Box,
        Family::Cylinder,
        Family::Cone,
        Family::Ellipsoid,
        Family::Torus,
        Family::Extrusion,
        Family::Table,
        Family::Lamp,
        Family::Chair,
        Family::Vehicle,
        Family::Shelf,
        Family::Mug,
        Family::Bottle,
    ];
    /// The families training sees.
    pub const SEEN: [Family; 8] = [
        Family::Box,
        Family::Cylinder,
        Family::Cone,
        Family::Ellipsoid,
        Family::Torus,
        Family::Extrusion,
        Family::Table,
        Family::Lamp,
    ];
    /// The families kept out of training, to measure generalisation.
    pub const UNSEEN: [Family; 5] = [
        Family::Chair,
        Family::Vehicle,
        Family::Shelf,
        Family::Mug,
        Family::Bottle,
    ];

    /// The label: the position in [`Family::ALL`].
    pub fn label(self) -> usize {
        Self::ALL.iter().position(|f| *f == self).unwrap_or(0)
    }

    /// The lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Family::Box => "box",
            Family::Cylinder => "cylinder",
            Family::Cone => "cone",
            Family::Ellipsoid => "ellipsoid",
            Family::Torus => "torus",
            Family::Extrusion => "extrusion",
            Family::Table => "table",
            Family::Lamp => "lamp",
            Family::Chair => "chair",
            Family::Vehicle => "vehicle",
            Family::Shelf => "shelf",
            Family::Mug => "mug",
            Family::Bottle => "bottle",
        }
    }

    /// The family a name stands for.
    pub fn from_name(name: &str) -> Option<Family> {
        Self::ALL.iter().copied().find(|f| f.name() == name)
    }

    /// A random member of the family.
    pub fn make<R: Rng + ?Sized>(self, r: &mut R) -> TriangleMesh {
        let mut u = |lo: f32, hi: f32| lo + (hi - lo) * r.random::<f32>();
        match self {
            Family::Box => cuboid([u(0.3, 1.0), u(0.3, 1.0), u(0.3, 1.0)]),
            Family::Cylinder => cylinder(u(0.15, 0.5), u(0.3, 1.0), 32),
            Family::Cone => cone(u(0.2, 0.5), u(0.4, 1.0), 32),
            Family::Ellipsoid => {
                sphere(0.5, 16, 32).scaled([u(0.4, 1.0), u(0.6, 1.4), u(0.8, 1.8)])
            }
            Family::Torus => torus(u(0.3, 0.5), u(0.05, 0.2), 24, 32),
            Family::Extrusion => {
                let n = 5 + (u(0.0, 4.99) as usize);
                let outline: Vec<[f32; 2]> = (0..n)
                    .map(|i| {
                        let a = TAU * (i as f32 + u(-0.3, 0.3)) / n as f32;
                        let rad = u(0.25, 0.6);
                        [rad * a.cos(), rad * a.sin()]
                    })
                    .collect();
                extrude(&outline, u(0.1, 0.8))
            }
            Family::Table => {
                let (w, d, h, t, leg) = (
                    u(0.6, 1.2),
                    u(0.4, 0.8),
                    u(0.4, 0.8),
                    u(0.03, 0.08),
                    u(0.03, 0.08),
                );
                let mut m = cuboid([w, d, t]).translated([0.0, 0.0, h / 2.0]);
                for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
                    m = m.merge(&cuboid([leg, leg, h]).translated([
                        sx * (w / 2.0 - leg),
                        sy * (d / 2.0 - leg),
                        0.0,
                    ]));
                }
                m
            }
            Family::Lamp => {
                let (h, off) = (u(0.6, 1.2), u(0.0, 0.3));
                cylinder(u(0.15, 0.3), 0.05, 24)
                    .merge(&cylinder(0.03, h, 12).translated([0.0, 0.0, h / 2.0]))
                    .merge(&cone(u(0.12, 0.3), u(0.15, 0.35), 24).translated([off, 0.0, h]))
            }
            Family::Chair => {
                let (s, h, back, leg) = (u(0.4, 0.6), u(0.35, 0.5), u(0.3, 0.6), u(0.03, 0.06));
                let mut m = cuboid([s, s, 0.05]).translated([0.0, 0.0, h]);
                for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
                    m = m.merge(&cuboid([leg, leg, h]).translated([
                        sx * (s / 2.0 - leg),
                        sy * (s / 2.0 - leg),
                        h / 2.0,
                    ]));
                }
                m.merge(&cuboid([s, 0.05, back]).translated([0.0, s / 2.0, h + back / 2.0]))
            }
            Family::Vehicle => {
                let (l, w, hb) = (u(0.8, 1.2), u(0.4, 0.6), u(0.15, 0.3));
                let wheel = Se3::exp(&Twist::new(
                    std::f64::consts::FRAC_PI_2,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                ));
                let rw = u(0.08, 0.14);
                let mut m =
                    cuboid([l, w, hb]).merge(&cuboid([l * u(0.3, 0.6), w * 0.9, hb]).translated([
                        -l * u(0.0, 0.2),
                        0.0,
                        hb,
                    ]));
                for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
                    let c = cylinder(rw, 0.06, 16).transformed(&wheel);
                    m = m.merge(&c.translated([sx * l * 0.35, sy * w / 2.0, -hb / 2.0]));
                }
                m
            }
            Family::Shelf => {
                let (w, d, h) = (u(0.5, 1.0), u(0.2, 0.4), u(0.6, 1.2));
                let boards = 2 + (u(0.0, 3.99) as usize);
                let mut m = cuboid([0.03, d, h])
                    .translated([-w / 2.0, 0.0, 0.0])
                    .merge(&cuboid([0.03, d, h]).translated([w / 2.0, 0.0, 0.0]));
                for b in 0..boards {
                    let z = -h / 2.0 + h * b as f32 / (boards - 1) as f32;
                    m = m.merge(&cuboid([w, d, 0.03]).translated([0.0, 0.0, z]));
                }
                m.merge(&cuboid([w, 0.02, h]).translated([0.0, d / 2.0, 0.0]))
            }
            Family::Mug => {
                let (rad, h) = (u(0.2, 0.35), u(0.4, 0.8));
                let handle = Se3::exp(&Twist::new(
                    std::f64::consts::FRAC_PI_2,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                ));
                cylinder(rad, h, 32).merge(
                    &torus(h * 0.25, 0.03, 12, 24)
                        .transformed(&handle)
                        .translated([rad + h * 0.15, 0.0, 0.0]),
                )
            }
            Family::Bottle => {
                let (rad, h, neck) = (u(0.15, 0.3), u(0.5, 0.9), u(0.04, 0.08));
                revolve(
                    &[
                        (0.0, 0.0),
                        (rad, 0.0),
                        (rad, h * 0.6),
                        (neck, h * 0.8),
                        (neck, h),
                        (0.0, h),
                    ],
                    32,
                )
            }
        }
    }
}

/// A deterministic procedural data set: `per_family` shapes of each of `families`, each with
/// `points` surface samples in the unit box. Sample `i` is family `i mod F`, instance `i / F`.
#[derive(Debug, Clone)]
pub struct ProceduralSet {
    /// The families drawn from.
    pub families: Vec<Family>,
    /// Shapes per family.
    pub per_family: usize,
    /// Points per shape.
    pub points: usize,
    /// The seed of every shape.
    pub seed: u64,
}

impl ProceduralSet {
    /// The training families ([`Family::SEEN`]).
    pub fn seen(per_family: usize, points: usize, seed: u64) -> Self {
        Self {
            families: Family::SEEN.to_vec(),
            per_family,
            points,
            seed,
        }
    }

    /// The held-out families ([`Family::UNSEEN`]).
    pub fn unseen(per_family: usize, points: usize, seed: u64) -> Self {
        Self {
            families: Family::UNSEEN.to_vec(),
            per_family,
            points,
            seed,
        }
    }

    /// The family and mesh of sample `index`.
    pub fn mesh(&self, index: usize) -> (Family, TriangleMesh) {
        let f = self.families[index % self.families.len()];
        let instance = (index / self.families.len()) as u64;
        let mut r = rng(self.seed
            ^ (f.label() as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ instance.wrapping_mul(0xD1B5_4A32_D192_ED03));
        (f, f.make(&mut r))
    }
}

impl Dataset for ProceduralSet {
    fn len(&self) -> usize {
        self.families.len() * self.per_family
    }

    fn get(&self, index: usize) -> Result<Sample, DataError> {
        if index >= self.len() {
            return Err(DataError::Layout(format!(
                "sample {index} of a set of {}",
                self.len()
            )));
        }
        let (f, mesh) = self.mesh(index);
        let mut cloud = mesh
            .sample_surface(
                self.points,
                &mut rng(self.seed.wrapping_add(index as u64 * 7919)),
            )?
            .without_normals();
        cloud.normalize_unit_box()?;
        Ok(Sample {
            cloud,
            label: f.label(),
            class: f.name().to_string(),
        })
    }

    fn classes(&self) -> Vec<String> {
        Family::ALL.iter().map(|f| f.name().to_string()).collect()
    }
}
