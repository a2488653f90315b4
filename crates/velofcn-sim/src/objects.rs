//! Object models: cars, vans, trucks, pedestrians, cyclists and street furniture as unions of primitives, built
//! in the object's own frame (x forward, y left, z up from the ground under its centre).

use crate::shape::{Material, Shape, Surface};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use velofcn_kitti::ObjectType;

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

fn prism(cx: f64, cy: f64, l: f64, w: f64, z0: f64, z1: f64) -> Shape {
    Shape::prism(cx, cy, l, w, 0.0, z0, z1)
}

/// A car paint: dark, grey/silver, white or coloured.
fn paint(rng: &mut ChaCha8Rng) -> Material {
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

fn wheels(parts: &mut Vec<Part>, xs: &[f64], half_track: f64, radius: f64, width: f64) {
    for &x in xs {
        for side in [-1.0, 1.0] {
            parts.push(Part {
                shape: prism(x, side * half_track, 2.0 * radius, width, 0.0, 2.0 * radius),
                material: TIRE,
            });
        }
    }
}

/// A passenger car (sedan, hatchback, wagon or SUV) with KITTI-like dimensions (mean h 1.53, w 1.63, l 3.88).
///
/// Parts: four tyres; bumpers at both ends and sills between the wheels, which leave the wheel arches open down to
/// the tyres; the body up to the belt line; the greenhouse (glass sides except the pillars, metal roof) set back
/// and narrower than the body (tumblehome).
pub fn car(rng: &mut ChaCha8Rng) -> Model {
    let style: f64 = rng.random();
    let (l, w, h, cab_frac, cab_shift): (f64, f64, f64, f64, f64) = if style < 0.45 {
        // Sedan: cabin in the middle, trunk behind.
        (
            rng.random_range(3.9..4.8),
            rng.random_range(1.6..1.85),
            rng.random_range(1.38..1.52),
            0.5,
            -0.04,
        )
    } else if style < 0.7 {
        // Hatchback: short, cabin to the rear.
        (
            rng.random_range(3.4..4.1),
            rng.random_range(1.55..1.75),
            rng.random_range(1.42..1.56),
            0.58,
            -0.12,
        )
    } else if style < 0.82 {
        // Wagon.
        (
            rng.random_range(4.3..4.9),
            rng.random_range(1.65..1.85),
            rng.random_range(1.42..1.55),
            0.62,
            -0.1,
        )
    } else {
        // SUV.
        (
            rng.random_range(4.0..4.8),
            rng.random_range(1.7..1.95),
            rng.random_range(1.6..1.85),
            0.6,
            -0.1,
        )
    };
    let paint = paint(rng);
    let r = rng.random_range(0.29..0.34) * (h / 1.45).sqrt();
    let wheel_x = l / 2.0 - rng.random_range(0.65..0.9);
    let belt = h * rng.random_range(0.58..0.64);
    let mut parts = Vec::with_capacity(10);
    wheels(&mut parts, &[wheel_x, -wheel_x], w / 2.0 - 0.15, r, 0.2);
    let bumper_len = l / 2.0 - wheel_x - r;
    for side in [-1.0, 1.0] {
        parts.push(Part {
            shape: prism(
                side * (l / 2.0 - bumper_len / 2.0),
                0.0,
                bumper_len,
                w - 0.04,
                0.22,
                2.0 * r,
            ),
            material: paint,
        });
    }
    parts.push(Part {
        shape: prism(0.0, 0.0, 2.0 * (wheel_x - r) - 0.05, w - 0.06, 0.2, 2.0 * r),
        material: paint,
    });
    parts.push(Part {
        shape: prism(0.0, 0.0, l - 0.1, w, 2.0 * r, belt),
        material: paint,
    });
    let cab_len = l * cab_frac;
    parts.push(Part {
        shape: prism(l * cab_shift, 0.0, cab_len, w - 0.18, belt, h),
        material: Material {
            surface: Surface::Cabin {
                glass_half: (cab_len / 2.0 - 0.22) as f32,
                glass_p: 0.15,
            },
            ..paint
        },
    });
    Model {
        kind: Some(ObjectType::Car),
        parts,
        size: [l, w, h],
    }
}

/// A van: tall box body, glass only around the front seats.
pub fn van(rng: &mut ChaCha8Rng) -> Model {
    let (l, w, h) = (
        rng.random_range(4.4..5.6),
        rng.random_range(1.85..2.05),
        rng.random_range(1.9..2.4),
    );
    let paint = paint(rng);
    let r = 0.34;
    let wheel_x = l / 2.0 - 0.8;
    let mut parts = Vec::with_capacity(10);
    wheels(&mut parts, &[wheel_x, -wheel_x], w / 2.0 - 0.17, r, 0.22);
    let hood = rng.random_range(0.5..0.9);
    parts.push(Part {
        shape: prism(0.0, 0.0, l - 0.05, w, 2.0 * r, 1.05),
        material: paint,
    });
    parts.push(Part {
        shape: prism(0.0, 0.0, 2.0 * (wheel_x - r), w - 0.05, 0.25, 2.0 * r),
        material: paint,
    });
    let front_len = 1.0;
    let front_x = l / 2.0 - hood - front_len / 2.0;
    parts.push(Part {
        shape: prism(front_x, 0.0, front_len, w - 0.1, 1.05, h - 0.05),
        material: Material {
            surface: Surface::Cabin {
                glass_half: 0.35,
                glass_p: 0.15,
            },
            ..paint
        },
    });
    let rear_len = l - hood - front_len;
    parts.push(Part {
        shape: prism(-l / 2.0 + rear_len / 2.0, 0.0, rear_len, w - 0.04, 1.05, h),
        material: paint,
    });
    Model {
        kind: Some(ObjectType::Van),
        parts,
        size: [l, w, h],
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
        let (a, b, c) = (
            rng.random_range(0.6..2.5),
            rng.random_range(0.5..1.5),
            rng.random_range(0.4..1.0),
        );
        let parts = vec![Part {
            shape: Shape::Ellipsoid {
                c: [0.0, 0.0, c * 0.8],
                r: [a, b, c],
                rot: [1.0, 0.0],
            },
            material: leaves,
        }];
        return Model {
            kind: None,
            parts,
            size: [2.0 * a, 2.0 * b, 1.8 * c],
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
