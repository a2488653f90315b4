//! Object models: cars, vans, trucks, pedestrians, cyclists and street furniture as unions of primitives, built
//! in the object's own frame (x forward, y left, z up from the ground under its centre).

use crate::shape::{Material, Shape, Surface};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use velofcn_kitti::ObjectType;

pub use crate::bodies::{BodyStyle, car, car_of, van};

/// One part in the object frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Part {
    /// Geometry relative to the object's ground point and heading.
    pub shape: Shape,
    /// Optics.
    pub material: Material,
}

/// An object's parts and its label box size.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// Class for labels; `None` for scenery (buildings, poles, vegetation).
    pub kind: Option<ObjectType>,
    /// The parts.
    pub parts: Vec<Part>,
    /// Label box length, width, height (tight around the parts).
    pub size: [f64; 3],
}

const TIRE: Material = Material::solid(0.05, 0.02);
const DARK_TRIM: Material = Material::solid(0.09, 0.03);

pub(crate) fn prism(cx: f64, cy: f64, l: f64, w: f64, z0: f64, z1: f64) -> Shape {
    Shape::prism(cx, cy, l, w, 0.0, z0, z1)
}

/// A car paint: dark, grey/silver, white or coloured.
pub(crate) fn paint(rng: &mut ChaCha8Rng) -> Material {
    let u: f64 = rng.random();
    let rho = if u < 0.3 {
        rng.random_range(0.04..0.12)
    } else if u < 0.65 {
        rng.random_range(0.18..0.36)
    } else if u < 0.85 {
        rng.random_range(0.42..0.62)
    } else {
        rng.random_range(0.14..0.3)
    };
    Material::solid(rho as f32, 0.05)
}

pub(crate) fn wheels(parts: &mut Vec<Part>, xs: &[f64], half_track: f64, radius: f64, width: f64) {
    for &x in xs {
        for side in [-1.0, 1.0] {
            parts.push(Part {
                shape: prism(x, side * half_track, 2.0 * radius, width, 0.0, 2.0 * radius),
                material: TIRE,
            });
        }
    }
}

/// A truck: cab plus cargo box on a chassis.
pub fn truck(rng: &mut ChaCha8Rng) -> Model {
    let (l, w, h) = (
        rng.random_range(6.5..11.0),
        rng.random_range(2.3..2.55),
        rng.random_range(2.8..3.7),
    );
    let paint = paint(rng);
    let cargo = Material::solid(rng.random_range(0.25..0.6), 0.06);
    let r = 0.5;
    let cab_len = 2.1;
    let mut parts = Vec::with_capacity(14);
    wheels(
        &mut parts,
        &[l / 2.0 - 1.2, -l / 2.0 + 1.5, -l / 2.0 + 2.9],
        w / 2.0 - 0.3,
        r,
        0.3,
    );
    parts.push(Part {
        shape: prism(l / 2.0 - cab_len / 2.0, 0.0, cab_len, w, 0.55, 2.0),
        material: paint,
    });
    parts.push(Part {
        shape: prism(
            l / 2.0 - cab_len / 2.0 - 0.1,
            0.0,
            cab_len - 0.2,
            w - 0.1,
            2.0,
            2.9f64.min(h),
        ),
        material: Material {
            surface: Surface::Cabin {
                glass_half: 0.5,
                glass_p: 0.15,
            },
            ..paint
        },
    });
    let box_len = l - cab_len - 0.25;
    parts.push(Part {
        shape: prism(-l / 2.0 + box_len / 2.0, 0.0, box_len, w, 1.15, h),
        material: cargo,
    });
    parts.push(Part {
        shape: prism(-l / 2.0 + box_len / 2.0, 0.0, box_len, w - 0.7, 0.55, 1.15),
        material: DARK_TRIM,
    });
    Model {
        kind: Some(ObjectType::Truck),
        parts,
        size: [l, w, h],
    }
}

/// A walking pedestrian: two legs in stride, torso with arms, head.
pub fn pedestrian(rng: &mut ChaCha8Rng) -> Model {
    let h = rng.random_range(1.55..1.92);
    let cloth = Material::solid(rng.random_range(0.1..0.45), 0.06);
    let stride = rng.random_range(0.0..0.3);
    let leg = 0.47 * h;
    let mut parts = vec![
        Part {
            shape: prism(stride, 0.1, 0.16, 0.15, 0.0, leg),
            material: cloth,
        },
        Part {
            shape: prism(-stride, -0.1, 0.16, 0.15, 0.0, leg),
            material: cloth,
        },
        Part {
            shape: prism(0.0, 0.0, 0.26, 0.44, leg, 0.83 * h),
            material: cloth,
        },
    ];
    parts.push(Part {
        shape: Shape::Ellipsoid {
            c: [0.0, 0.0, 0.92 * h],
            r: [0.11, 0.09, 0.08 * h],
            rot: [1.0, 0.0],
        },
        material: Material::solid(0.3, 0.08),
    });
    let l = (2.0 * stride + 0.2).max(0.35) + rng.random_range(0.1..0.4);
    Model {
        kind: Some(ObjectType::Pedestrian),
        parts,
        size: [l, rng.random_range(0.5..0.75), h],
    }
}

/// A cyclist: bicycle (two wheels and a frame) with a rider.
pub fn cyclist(rng: &mut ChaCha8Rng) -> Model {
    let h = rng.random_range(1.55..1.85);
    let cloth = Material::solid(rng.random_range(0.1..0.45), 0.06);
    let frame = Material::solid(rng.random_range(0.2..0.6), 0.08);
    let parts = vec![
        Part {
            shape: prism(0.55, 0.0, 0.68, 0.05, 0.0, 0.68),
            material: TIRE,
        },
        Part {
            shape: prism(-0.55, 0.0, 0.68, 0.05, 0.0, 0.68),
            material: TIRE,
        },
        Part {
            shape: prism(0.0, 0.0, 1.0, 0.06, 0.35, 0.85),
            material: frame,
        },
        Part {
            shape: prism(0.0, 0.0, 0.3, 0.32, 0.5, 0.95),
            material: cloth,
        },
        Part {
            shape: prism(0.1, 0.0, 0.42, 0.4, 0.95, 0.82 * h),
            material: cloth,
        },
        Part {
            shape: Shape::Ellipsoid {
                c: [0.25, 0.0, 0.91 * h],
                r: [0.11, 0.09, 0.08 * h],
                rot: [1.0, 0.0],
            },
            material: Material::solid(0.3, 0.08),
        },
    ];
    Model {
        kind: Some(ObjectType::Cyclist),
        parts,
        size: [1.8, 0.6, h],
    }
}

/// A pole (street lamp or sign post), sometimes with a sign plate.
pub fn pole(rng: &mut ChaCha8Rng) -> Model {
    let h = rng.random_range(2.5..8.0);
    let r = rng.random_range(0.05..0.15);
    let mut parts = vec![Part {
        shape: Shape::Cylinder {
            c: [0.0, 0.0],
            r,
            z: [0.0, h],
        },
        material: Material::solid(0.3, 0.08),
    }];
    if h < 4.0 && rng.random_bool(0.6) {
        parts.push(Part {
            shape: prism(0.0, 0.0, 0.05, 0.7, h - 0.7, h),
            material: Material::solid(0.9, 0.05),
        });
    }
    Model {
        kind: None,
        parts,
        size: [2.0 * r, 2.0 * r, h],
    }
}

/// A tree (trunk and a partly transparent crown) or a bush.
pub fn vegetation(rng: &mut ChaCha8Rng) -> Model {
    let leaves = Material {
        reflectance: rng.random_range(0.3..0.45),
        spread: 0.12,
        surface: Surface::Foliage {
            mean_free_path: rng.random_range(0.4..1.5),
        },
    };
    if rng.random_bool(0.3) {
        // A bush: a few overlapping foliage blobs.
        let n = rng.random_range(2..=4);
        let mut parts = Vec::with_capacity(n);
        for _ in 0..n {
            let r = [
                rng.random_range(0.4..1.3),
                rng.random_range(0.35..1.0),
                rng.random_range(0.3..0.8),
            ];
            let c = [
                rng.random_range(-0.6..0.6),
                rng.random_range(-0.4..0.4),
                r[2] * rng.random_range(0.6..1.0),
            ];
            parts.push(Part {
                shape: Shape::Ellipsoid {
                    c,
                    r,
                    rot: [1.0, 0.0],
                },
                material: leaves,
            });
        }
        let size = footprint(&parts);
        return Model {
            kind: None,
            parts,
            size,
        };
    }
    let trunk_h = rng.random_range(1.8..3.5);
    let tr = rng.random_range(0.1..0.3);
    let (cr, ch) = (rng.random_range(1.2..3.5), rng.random_range(1.2..3.5));
    let parts = vec![
        Part {
            shape: Shape::Cylinder {
                c: [0.0, 0.0],
                r: tr,
                z: [0.0, trunk_h + ch * 0.5],
            },
            material: Material::solid(0.22, 0.06),
        },
        Part {
            shape: Shape::Ellipsoid {
                c: [0.0, 0.0, trunk_h + ch],
                r: [cr, cr * 0.9, ch],
                rot: [1.0, 0.0],
            },
            material: leaves,
        },
    ];
    Model {
        kind: None,
        parts,
        size: [2.0 * cr, 2.0 * cr, trunk_h + 2.0 * ch],
    }
}

/// A building block or a wall, `length` along its heading and `depth` across.
pub fn building(rng: &mut ChaCha8Rng, length: f64, depth: f64) -> Model {
    let h = if depth < 1.0 {
        rng.random_range(1.0..2.6)
    } else {
        rng.random_range(4.0..20.0)
    };
    let mat = Material::solid(rng.random_range(0.18..0.45), 0.08);
    let parts = vec![Part {
        shape: prism(0.0, 0.0, length, depth, 0.0, h),
        material: mat,
    }];
    Model {
        kind: None,
        parts,
        size: [length, depth, h],
    }
}

/// Foliage of a hedge or bush.
fn foliage(rng: &mut ChaCha8Rng) -> Material {
    Material {
        reflectance: rng.random_range(0.3..0.45),
        spread: 0.12,
        surface: Surface::Foliage {
            mean_free_path: rng.random_range(0.3..1.0),
        },
    }
}

/// The size `[l, w, h]` of the box centred on the object's ground point (x, y = 0, z from 0) around all parts.
fn footprint(parts: &[Part]) -> [f64; 3] {
    let (mut hx, mut hy, mut top) = (0.0f64, 0.0f64, 0.0f64);
    for p in parts {
        let (x, y, z) = match p.shape {
            Shape::Prism { c, half, rot, z } => (
                c[0].abs() + (rot[0] * half[0]).abs() + (rot[1] * half[1]).abs(),
                c[1].abs() + (rot[1] * half[0]).abs() + (rot[0] * half[1]).abs(),
                z[1],
            ),
            Shape::Cylinder { c, r, z } => (c[0].abs() + r, c[1].abs() + r, z[1]),
            Shape::Ellipsoid { c, r, rot } => (
                c[0].abs() + (rot[0] * r[0]).hypot(rot[1] * r[1]),
                c[1].abs() + (rot[1] * r[0]).hypot(rot[0] * r[1]),
                c[2] + r[2],
            ),
        };
        (hx, hy, top) = (hx.max(x), hy.max(y), top.max(z));
    }
    [2.0 * hx, 2.0 * hy, top]
}

/// A hedge `length` metres long along x: a row of overlapping foliage ellipsoids of varying size and height,
/// irregular in plan and on top.
pub fn hedge(rng: &mut ChaCha8Rng, length: f64) -> Model {
    let leaves = foliage(rng);
    let h = rng.random_range(0.6..1.9);
    let depth = rng.random_range(0.5..1.3);
    let n = ((length / rng.random_range(1.6..2.6)).ceil() as usize).max(2);
    let step = length / n as f64;
    let mut parts = Vec::with_capacity(n);
    for i in 0..n {
        let rz = 0.5 * h * rng.random_range(0.8..1.1);
        let ra = (0.5 * step * rng.random_range(1.1..1.5)).min(length / 2.0);
        let x = -length / 2.0 + (i as f64 + 0.5) * step;
        parts.push(Part {
            shape: Shape::Ellipsoid {
                c: [
                    x.clamp(-length / 2.0 + ra, length / 2.0 - ra),
                    rng.random_range(-0.1..0.1),
                    rz * rng.random_range(0.8..1.0),
                ],
                r: [ra, 0.5 * depth * rng.random_range(0.8..1.1), rz],
                rot: [1.0, 0.0],
            },
            material: leaves,
        });
    }
    let size = footprint(&parts);
    Model {
        kind: None,
        parts,
        size,
    }
}

/// A fence `length` metres long along x: a thin panel (boards, or a wire mesh that lets part of the pulses
/// through) on posts every 2.5-4 m.
pub fn fence(rng: &mut ChaCha8Rng, length: f64) -> Model {
    let h = rng.random_range(0.8..2.0);
    let panel = if rng.random_bool(0.5) {
        Material::solid(rng.random_range(0.15..0.4), 0.08)
    } else {
        Material {
            reflectance: rng.random_range(0.2..0.45),
            spread: 0.1,
            surface: Surface::Foliage {
                mean_free_path: rng.random_range(0.03..0.1),
            },
        }
    };
    let post = Material::solid(rng.random_range(0.2..0.45), 0.06);
    let thick = rng.random_range(0.03..0.06);
    let bottom = rng.random_range(0.0..0.15);
    let mut parts = vec![Part {
        shape: prism(0.0, 0.0, length, thick, bottom, h),
        material: panel,
    }];
    let n = ((length / rng.random_range(2.5..4.0)).ceil() as usize).max(1);
    for i in 0..=n {
        parts.push(Part {
            shape: Shape::Cylinder {
                c: [
                    -length / 2.0 + 0.05 + i as f64 * (length - 0.1) / n as f64,
                    0.0,
                ],
                r: 0.05,
                z: [0.0, h + 0.05],
            },
            material: post,
        });
    }
    let size = footprint(&parts);
    Model {
        kind: None,
        parts,
        size,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn hedges_fences_and_bushes_are_irregular_and_inside_their_size() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for k in 0..40 {
            let len = 2.0 + k as f64 * 0.4;
            let models = [
                hedge(&mut rng, len),
                fence(&mut rng, len),
                vegetation(&mut rng),
            ];
            for m in &models {
                let [l, w, h] = m.size;
                let f = footprint(&m.parts);
                assert!(l > 0.0 && w > 0.0 && h > 0.0);
                assert!(
                    (0..3).all(|k| f[k] <= m.size[k] + 1e-9),
                    "{f:?} {:?}",
                    m.size
                );
            }
            assert!(footprint(&models[0].parts) == models[0].size);
            let (hg, fe) = (&models[0], &models[1]);
            assert!(hg.size[0] <= len + 1e-9 && hg.parts.len() >= 2);
            assert!(
                hg.parts
                    .iter()
                    .all(|p| matches!(p.shape, Shape::Ellipsoid { .. }))
            );
            let radii: Vec<f64> = hg
                .parts
                .iter()
                .map(|p| match p.shape {
                    Shape::Ellipsoid { r, .. } => r[2],
                    _ => unreachable!(),
                })
                .collect();
            assert!(
                radii.iter().any(|&r| (r - radii[0]).abs() > 1e-6),
                "varying sizes"
            );
            assert!(fe.size[1] < 0.11 && (fe.size[0] - len).abs() < 1e-9 && fe.parts.len() >= 2);
        }
    }
}
