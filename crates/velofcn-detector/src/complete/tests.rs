use super::*;
use nalgebra::Vector3;
use proptest::prelude::*;
use velofcn_geom::bev_iou;

fn typical() -> CompleteConfig {
    CompleteConfig {
        length: 3.8,
        width: 1.58,
    }
}

/// The coordinate of the face of `b` nearest the sensor (origin) along the unit axis `(ux, uy)`.
fn near_face(b: &Box3, (ux, uy): (f64, f64), half: f64) -> f64 {
    let centre = ux * b.center.x + uy * b.center.y;
    if centre > 0.0 {
        centre - half
    } else {
        centre + half
    }
}

/// A 4.2 m car 30 m ahead, seen from behind, boxed 3.0 m long with its rear face on the truth's: completed to
/// 3.8 m at its front, it keeps its rear face and reaches BEV IoU 0.7 with the truth. Seen from behind, the
/// sensor lies between its sides: the width is left alone.
#[test]
fn a_car_seen_from_behind_grows_at_its_hidden_end() {
    let truth = Box3::new(Vector3::new(30.0, 0.0, -0.9), 4.2, 1.8, 1.5, 0.0);
    let mut b = Box3::new(Vector3::new(29.4, 0.0, -0.9), 3.0, 1.5, 1.5, 0.0);
    let before = bev_iou(&b, &truth);
    let rear = near_face(&b, (1.0, 0.0), b.length / 2.0);
    typical().complete(&mut b);
    assert!((b.length - 3.8).abs() < 1e-12, "{b:?}");
    assert_eq!(b.width, 1.5);
    assert!((near_face(&b, (1.0, 0.0), b.length / 2.0) - rear).abs() < 1e-12);
    let after = bev_iou(&b, &truth);
    assert!(
        before < 0.7 && after >= 0.7,
        "IoU {before:.3} -> {after:.3}"
    );
}

/// A car seen broadside (sensor between its ends) keeps its length; its near side stays while it widens.
#[test]
fn a_car_seen_broadside_keeps_its_length() {
    let mut b = Box3::new(Vector3::new(1.0, -15.0, -0.9), 3.2, 1.4, 1.5, 0.0);
    let side = near_face(&b, (0.0, 1.0), b.width / 2.0);
    typical().complete(&mut b);
    assert_eq!(b.length, 3.2);
    assert!((b.width - 1.58).abs() < 1e-12);
    assert!((near_face(&b, (0.0, 1.0), b.width / 2.0) - side).abs() < 1e-12);
    assert_eq!(b.center.x, 1.0);
}

#[test]
fn bad_sizes_are_named() {
    for (c, field) in [
        (
            CompleteConfig {
                length: -1.0,
                width: 0.0,
            },
            "complete.length",
        ),
        (
            CompleteConfig {
                length: 0.0,
                width: f64::NAN,
            },
            "complete.width",
        ),
    ] {
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains(field), "{e}");
    }
    assert!(typical().validate().is_ok());
    assert!(!CompleteConfig::default().enabled());
}

proptest! {
    /// For any box: the heading, height and vertical centre stay; each size becomes at least the typical one
    /// exactly when the sensor lies beyond one of that axis's faces (else it stays); the face towards the sensor
    /// stays in place. Off (0, 0), nothing moves.
    #[test]
    fn the_seen_faces_stay_where_they_were(
        x in -60.0..60.0f64, y in -60.0..60.0f64, yaw in -3.2..3.2f64,
        length in 0.5..6.0f64, width in 0.5..2.5f64,
    ) {
        let b = Box3::new(Vector3::new(x, y, -0.9), length, width, 1.5, yaw);
        let mut off = b;
        CompleteConfig::default().complete(&mut off);
        prop_assert_eq!(off, b);
        let mut g = b;
        typical().complete(&mut g);
        prop_assert_eq!((g.yaw, g.height, g.center.z), (b.yaw, b.height, b.center.z));
        let (s, c) = yaw.sin_cos();
        for (u, size, grown, to) in [
            ((c, s), b.length, g.length, 3.8),
            ((-s, c), b.width, g.width, 1.58),
        ] {
            let sensor = (u.0 * x + u.1 * y).abs();
            if sensor > size / 2.0 {
                prop_assert!((grown - size.max(to)).abs() < 1e-9);
                let (n0, n1) = (near_face(&b, u, size / 2.0), near_face(&g, u, grown / 2.0));
                prop_assert!((n0 - n1).abs() < 1e-9, "near face {} -> {}", n0, n1);
            } else {
                prop_assert_eq!(grown, size);
            }
        }
    }
}
