//! Passenger-car and van bodies: six body styles with their size ranges, built from stacked prisms whose
//! footprints shrink towards the top (rounded bonnet, boot and roof; a raked windscreen), glass in the greenhouse.
//! Every part lies inside the label box `[l, w, h]`, which is tight: the body spans the full length and width, the
//! roof reaches the full height.

use crate::objects::{Model, Part, paint, prism, wheels};
use crate::shape::{Material, Surface};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use velofcn_kitti::ObjectType;

/// A passenger-car body style.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyStyle {
    /// Small city car: short, tall for its length, cabin over most of it.
    City,
    /// Hatchback: cabin to the rear, no boot.
    Hatchback,
    /// Sedan: bonnet, cabin in the middle, boot.
    Sedan,
    /// Estate: long roof to the rear.
    Wagon,
    /// Sport-utility vehicle: tall, wide, high belt line.
    Suv,
    /// People carrier (minivan): long and tall, short bonnet, the cabin over nearly all of it.
    Minivan,
}

impl BodyStyle {
    /// All styles with their draw weights (compact cars are common in KITTI's Karlsruhe).
    pub const WEIGHTED: [(BodyStyle, f64); 6] = [
        (BodyStyle::City, 0.12),
        (BodyStyle::Hatchback, 0.3),
        (BodyStyle::Sedan, 0.24),
        (BodyStyle::Wagon, 0.14),
        (BodyStyle::Suv, 0.12),
        (BodyStyle::Minivan, 0.08),
    ];

    /// Draws a style by [`BodyStyle::WEIGHTED`].
    pub fn draw(rng: &mut ChaCha8Rng) -> Self {
        let mut u: f64 = rng.random();
        for (s, w) in Self::WEIGHTED {
            if u < w {
                return s;
            }
            u -= w;
        }
        BodyStyle::Sedan
    }

    /// Length, width and height ranges, metres, as KITTI labels them. KITTI's car boxes are tighter than
    /// catalogue sizes: their mean is about 3.9 x 1.6 x 1.56 m (the car anchor of the published KITTI detectors,
    /// VoxelNet, SECOND and PointPillars), where a catalogue's mix of these styles averages about 4.3 x 1.77 m.
    /// The ranges are catalogue ones scaled by 0.9 in length and 0.915 in width, for a mean over
    /// [`BodyStyle::WEIGHTED`] of about 3.9 x 1.62 x 1.54 m.
    pub fn size_ranges(self) -> [[f64; 2]; 3] {
        match self {
            BodyStyle::City => [[3.1, 3.42], [1.46, 1.57], [1.45, 1.6]],
            BodyStyle::Hatchback => [[3.38, 3.87], [1.5, 1.65], [1.42, 1.55]],
            BodyStyle::Sedan => [[3.83, 4.46], [1.54, 1.72], [1.4, 1.5]],
            BodyStyle::Wagon => [[3.96, 4.5], [1.57, 1.72], [1.44, 1.55]],
            BodyStyle::Suv => [[3.78, 4.37], [1.63, 1.83], [1.62, 1.9]],
            BodyStyle::Minivan => [[3.87, 4.68], [1.6, 1.78], [1.6, 1.85]],
        }
    }

    /// Greenhouse length as a fraction of the body, its centre's shift along x (negative: to the rear) as a
    /// fraction of the length, and the belt line as a fraction of the height.
    fn cabin(self) -> (f64, f64, f64) {
        match self {
            BodyStyle::City => (0.66, -0.07, 0.56),
            BodyStyle::Hatchback => (0.6, -0.11, 0.58),
            BodyStyle::Sedan => (0.5, -0.04, 0.6),
            BodyStyle::Wagon => (0.64, -0.11, 0.6),
            BodyStyle::Suv => (0.62, -0.1, 0.62),
            BodyStyle::Minivan => (0.76, -0.07, 0.55),
        }
    }
}

/// A passenger car of a random style (labelled Car).
pub fn car(rng: &mut ChaCha8Rng) -> Model {
    let style = BodyStyle::draw(rng);
    car_of(style, rng)
}

/// A passenger car of `style`.
///
/// Parts: four tyres; bumpers at both ends and sills between the wheels, which leave the wheel arches open down
/// to the tyres; the lower body up to the shoulder and above it a shorter, narrower upper body to the belt line
/// (rounded bonnet and boot edges); the greenhouse as two stacked prisms, the upper shorter and narrower than
/// the lower (raked screens, tumblehome, a rounded roof), glazed except for the pillars and the roof.
pub fn car_of(style: BodyStyle, rng: &mut ChaCha8Rng) -> Model {
    let [lr, wr, hr] = style.size_ranges();
    let (l, w, h) = (
        rng.random_range(lr[0]..lr[1]),
        rng.random_range(wr[0]..wr[1]),
        rng.random_range(hr[0]..hr[1]),
    );
    let (cab_frac, cab_shift, belt_frac) = style.cabin();
    let paint = paint(rng);
    let r = rng.random_range(0.29..0.34) * (h / 1.45).sqrt();
    let wheel_x = l / 2.0 - rng.random_range(0.62..0.85f64).min(l * 0.22);
    let belt = h * (belt_frac + rng.random_range(-0.02..0.02));
    let mut parts = Vec::with_capacity(11);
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
    // Lower body to the shoulder over the full length and width (it sets the label's l and w), then the
    // rounded upper edge of bonnet and boot.
    let shoulder = 2.0 * r + 0.6 * (belt - 2.0 * r);
    parts.push(Part {
        shape: prism(0.0, 0.0, l, w, 2.0 * r, shoulder),
        material: paint,
    });
    let round = rng.random_range(0.08..0.2);
    parts.push(Part {
        shape: prism(0.0, 0.0, l - 2.0 * round, w - 0.05, shoulder, belt),
        material: paint,
    });
    // Greenhouse: two tiers from the belt line to the roof.
    let cab_len = l * cab_frac;
    let cab_x = l * cab_shift;
    let gh = h - belt;
    let tiers = [(0.0, 0.7, 1.0, 0.16), (0.7, 1.0, 0.78, 0.32)];
    for (z0, z1, len_frac, narrow) in tiers {
        let len = cab_len * len_frac;
        parts.push(Part {
            shape: prism(cab_x, 0.0, len, w - narrow, belt + z0 * gh, belt + z1 * gh),
            material: Material {
                surface: Surface::Cabin {
                    glass_half: (len / 2.0 - 0.2).max(0.0) as f32,
                    glass_p: 0.15,
                },
                ..paint
            },
        });
    }
    Model {
        kind: Some(ObjectType::Car),
        parts,
        size: [l, w, h],
    }
}

/// A van (labelled Van): tall box body with a rounded roof edge, glass only around the front seats.
pub fn van(rng: &mut ChaCha8Rng) -> Model {
    let (l, w, h) = (
        rng.random_range(4.4..5.6),
        rng.random_range(1.85..2.05),
        rng.random_range(1.9..2.4),
    );
    let paint = paint(rng);
    let r = 0.34;
    let wheel_x = l / 2.0 - 0.8;
    let mut parts = Vec::with_capacity(11);
    wheels(&mut parts, &[wheel_x, -wheel_x], w / 2.0 - 0.17, r, 0.22);
    let hood = rng.random_range(0.5..0.9);
    parts.push(Part {
        shape: prism(0.0, 0.0, l, w, 2.0 * r, 1.05),
        material: paint,
    });
    parts.push(Part {
        shape: prism(0.0, 0.0, 2.0 * (wheel_x - r), w - 0.05, 0.25, 2.0 * r),
        material: paint,
    });
    let front_len = 1.0;
    let front_x = l / 2.0 - hood - front_len / 2.0;
    parts.push(Part {
        shape: prism(front_x, 0.0, front_len, w - 0.1, 1.05, h - 0.12),
        material: Material {
            surface: Surface::Cabin {
                glass_half: 0.35,
                glass_p: 0.15,
            },
            ..paint
        },
    });
    let rear_len = l - hood - front_len;
    let rear_x = -l / 2.0 + rear_len / 2.0;
    parts.push(Part {
        shape: prism(rear_x, 0.0, rear_len, w - 0.04, 1.05, h - 0.1),
        material: paint,
    });
    parts.push(Part {
        shape: prism(rear_x - 0.05, 0.0, rear_len - 0.2, w - 0.2, h - 0.1, h),
        material: paint,
    });
    Model {
        kind: Some(ObjectType::Van),
        parts,
        size: [l, w, h],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shape::Shape;
    use rand::SeedableRng;

    /// The parts' tight bounds in the object frame: [min, max] of x, y, z.
    fn extent(m: &Model) -> [[f64; 2]; 3] {
        let mut e = [[f64::INFINITY, f64::NEG_INFINITY]; 3];
        for p in &m.parts {
            let Shape::Prism { c, half, rot, z } = p.shape else {
                panic!("bodies are prisms");
            };
            assert!(rot == [1.0, 0.0], "unturned parts");
            for (k, lo, hi) in [
                (0, c[0] - half[0], c[0] + half[0]),
                (1, c[1] - half[1], c[1] + half[1]),
                (2, z[0], z[1]),
            ] {
                e[k] = [e[k][0].min(lo), e[k][1].max(hi)];
            }
        }
        e
    }

    #[test]
    fn every_style_fits_its_ranges_and_the_label_box_is_tight() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for (style, _) in BodyStyle::WEIGHTED {
            let ranges = style.size_ranges();
            for _ in 0..50 {
                let m = car_of(style, &mut rng);
                let [l, w, h] = m.size;
                for (k, v) in [l, w, h].into_iter().enumerate() {
                    assert!(
                        (ranges[k][0]..=ranges[k][1]).contains(&v),
                        "{style:?} axis {k}: {v}"
                    );
                }
                let e = extent(&m);
                for (k, size) in [l, w, h].into_iter().enumerate() {
                    let (lo, hi) = if k == 2 {
                        (0.0, size)
                    } else {
                        (-size / 2.0, size / 2.0)
                    };
                    assert!(
                        e[k][0] >= lo - 1e-9 && e[k][1] <= hi + 1e-9,
                        "{style:?} axis {k}"
                    );
                    assert!(
                        (e[k][0] - lo).abs() < 1e-9 && (e[k][1] - hi).abs() < 1e-9,
                        "tight"
                    );
                }
                // The greenhouse narrows and shortens upwards, and carries glass.
                let cabin: Vec<_> = m
                    .parts
                    .iter()
                    .filter(|p| matches!(p.material.surface, Surface::Cabin { .. }))
                    .collect();
                assert_eq!(cabin.len(), 2);
                for pair in cabin.windows(2) {
                    let (Shape::Prism { half: a, .. }, Shape::Prism { half: b, .. }) =
                        (pair[0].shape, pair[1].shape)
                    else {
                        unreachable!()
                    };
                    assert!(b[0] < a[0] && b[1] < a[1]);
                }
            }
        }
        for _ in 0..30 {
            let m = van(&mut rng);
            let e = extent(&m);
            assert!((e[0][1] - m.size[0] / 2.0).abs() < 1e-9 && (e[2][1] - m.size[2]).abs() < 1e-9);
        }
    }

    #[test]
    fn styles_are_drawn_with_their_weights() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let n = 4000;
        let hatch = (0..n)
            .filter(|_| BodyStyle::draw(&mut rng) == BodyStyle::Hatchback)
            .count();
        assert!((hatch as f64 / n as f64 - 0.3).abs() < 0.03, "{hatch}");
    }

    #[test]
    fn cars_average_kittis_label_size() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let n = 4000;
        let mut sum = [0.0; 3];
        for _ in 0..n {
            let m = car(&mut rng);
            for (s, v) in sum.iter_mut().zip(m.size) {
                *s += v / n as f64;
            }
        }
        assert!((sum[0] - 3.9).abs() < 0.05, "length {}", sum[0]);
        assert!((sum[1] - 1.62).abs() < 0.03, "width {}", sum[1]);
        assert!((sum[2] - 1.54).abs() < 0.03, "height {}", sum[2]);
    }
}
