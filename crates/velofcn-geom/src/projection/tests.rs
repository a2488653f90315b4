use super::*;
use proptest::prelude::*;

fn proj() -> Projector {
    Projector::new(ProjectorConfig::default()).unwrap()
}

#[test]
fn default_config_is_valid_and_sized() {
    let p = proj();
    assert_eq!((p.rows(), p.cols()), (64, 512));
    assert_eq!(p.map_len(), 6 * 64 * 512);
}

#[test]
fn inconsistent_config_names_the_field() {
    let c = ProjectorConfig {
        cols: 600,
        ..Default::default()
    };
    assert!(matches!(
        Projector::new(c),
        Err(GeomError::InvalidConfig { field: "cols", .. })
    ));
    let c = ProjectorConfig {
        delta_phi_deg: f64::NAN,
        ..Default::default()
    };
    assert!(matches!(
        Projector::new(c),
        Err(GeomError::InvalidConfig {
            field: "delta_phi_deg",
            ..
        })
    ));
    let c = ProjectorConfig {
        elevation_range_deg: [3.0, 2.0],
        ..Default::default()
    };
    assert!(matches!(
        Projector::new(c),
        Err(GeomError::InvalidConfig {
            field: "elevation_range_deg",
            ..
        })
    ));
}

#[test]
fn straight_ahead_lands_in_the_middle_column() {
    let p = proj();
    let (r, c) = p.cell(20.0, 0.0, 0.0).unwrap();
    assert_eq!(c, 256);
    // Elevation 0 is 2.2 deg below the top: row floor(2.2 / 0.425) = 5.
    assert_eq!(r, 5);
    // Left (+y) is toward column 0.
    assert!(p.cell(20.0, 5.0, 0.0).unwrap().1 < 256);
}

#[test]
fn nearest_point_wins_and_counts_add_up() {
    let p = proj();
    let pts = [
        [20.0, 0.0, 0.0, 0.5],
        [10.0, 0.0, 0.0, 0.7], // same ray, nearer: replaces
        [30.0, 0.0, 0.0, 0.9], // same ray, farther: dropped
        [f32::NAN, 1.0, 1.0, 0.1],
        [0.0, 0.0, 0.0, 0.0],
        [-10.0, 0.0, 0.0, 0.0], // behind
        [10.0, 0.0, 8.0, 0.0],  // far above
    ];
    let mut out = vec![7.0; p.map_len()];
    let st = p.project_into(&pts, &mut out).unwrap();
    assert_eq!(
        st,
        ProjectionStats {
            points: 7,
            kept: 1,
            farther_in_cell: 2,
            non_finite: 1,
            at_origin: 1,
            outside_azimuth: 1,
            outside_elevation: 1
        }
    );
    let m = PointMapRef::new(64, 512, &out).unwrap();
    let k = 5 * 512 + 256;
    assert!(m.is_valid(k));
    assert_eq!(m.plane(Plane::D)[k], 10.0);
    assert_eq!(m.plane(Plane::Intensity)[k], 0.7);
    assert_eq!(m.filled(), 1);
    // Every other cell was reset to (d, z) = (0, 0).
    assert_eq!(m.plane(Plane::D).iter().filter(|&&v| v != 0.0).count(), 1);
}

#[test]
fn wrong_buffer_and_empty_scan() {
    let p = proj();
    assert!(matches!(
        p.project_into(&[], &mut [0.0; 3]),
        Err(GeomError::BufferSize { .. })
    ));
    let (m, st) = p.project(&[]);
    assert_eq!(st.points, 0);
    assert_eq!(m.view().filled(), 0);
    assert!(PointMapRef::new(64, 512, &m.data[1..]).is_err());
}

#[test]
fn full_circle_config() {
    let c = ProjectorConfig {
        delta_theta_deg: 360.0 / 2048.0,
        azimuth_fov_deg: [-180.0, 180.0],
        cols: 2048,
        ..ProjectorConfig::default()
    };
    let p = Projector::new(c).unwrap();
    assert!(p.cell(-10.0, 0.001, 0.0).is_ok());
    assert!(p.cell(-10.0, -0.001, 0.0).is_ok());
}

proptest! {
    /// The cell equals eq. (1) computed directly, for random points.
    #[test]
    fn cell_matches_eq1(x in -80.0..80.0f64, y in -80.0..80.0f64, z in -5.0..3.0f64) {
        let p = proj();
        let c = p.config();
        let theta = y.atan2(x).to_degrees();
        let phi = (z / (x * x + y * y + z * z).sqrt()).asin().to_degrees();
        let col = ((c.azimuth_fov_deg[1] - theta) / c.delta_theta_deg).floor();
        let row = ((c.elevation_range_deg[1] - phi) / c.delta_phi_deg).floor();
        let inside = col >= 0.0 && col < c.cols as f64 && row >= 0.0 && row < c.rows as f64;
        match p.cell(x, y, z) {
            Ok((r, cc)) => {
                prop_assert!(inside);
                // Degrees vs radians may differ in the last ulp right at a cell border.
                prop_assert!((r as f64 - row).abs() <= 1.0 && (cc as f64 - col).abs() <= 1.0);
                let eps = 1e-9;
                let at_border = ((c.azimuth_fov_deg[1] - theta) / c.delta_theta_deg).fract() < eps
                    || ((c.elevation_range_deg[1] - phi) / c.delta_phi_deg).fract() < eps;
                if !at_border { prop_assert_eq!((r as f64, cc as f64), (row, col)); }
            }
            Err(_) => prop_assert!(!inside || (x * x + y * y + z * z) == 0.0 || col.fract() == 0.0 || row.fract() == 0.0),
        }
    }

    /// Each kept cell holds the exact x, y, z and d of a point given.
    #[test]
    fn cells_keep_exact_points(pts in proptest::collection::vec((1.0..60.0f32, -40.0..40.0f32, -3.0..1.0f32, 0.0..1.0f32), 0..300)) {
        let p = proj();
        let pts: Vec<[f32; 4]> = pts.into_iter().map(|(a, b, c, d)| [a, b, c, d]).collect();
        let (m, st) = p.project(&pts);
        let v = m.view();
        prop_assert_eq!(st.points, st.kept + st.farther_in_cell + st.non_finite + st.at_origin + st.outside_azimuth + st.outside_elevation);
        prop_assert_eq!(v.filled(), st.kept);
        for k in 0..v.rows() * v.cols() {
            if !v.is_valid(k) { continue; }
            let q = [v.plane(Plane::X)[k], v.plane(Plane::Y)[k], v.plane(Plane::Z)[k]];
            let src = pts.iter().find(|s| s[0] == q[0] && s[1] == q[1] && s[2] == q[2]);
            prop_assert!(src.is_some());
            prop_assert_eq!(v.plane(Plane::D)[k], q[0].hypot(q[1]));
            let (r, c) = p.cell(q[0] as f64, q[1] as f64, q[2] as f64).unwrap();
            prop_assert_eq!(r * v.cols() + c, k);
        }
    }
}

/// The default config with 512 columns over the azimuth field `fov` (degrees).
fn with_fov(fov: [f64; 2]) -> ProjectorConfig {
    ProjectorConfig {
        delta_theta_deg: (fov[1] - fov[0]) / 512.0,
        azimuth_fov_deg: fov,
        cols: 512,
        ..ProjectorConfig::default()
    }
}

proptest! {
    /// The atan2-free azimuth pre-check never changes an answer: the projector with it agrees with the same
    /// projector without it, for points anywhere and points within a hair of the first and last accepted azimuth.
    #[test]
    fn cone_precheck_agrees_with_eq1(
        fov in prop_oneof![Just([-45.0, 45.0]), Just([-30.0, 60.0]), Just([10.0, 100.0]), Just([-100.0, -20.0]),
                           Just([-89.0, 90.0]), Just([-180.0, 180.0])],
        range in 0.5..120.0f64, z in -5.0..3.0f64, edge in 0usize..3,
        offset in prop_oneof![-1e-6..1e-6f64, -1e-8..1e-8f64, -1e-12..1e-12f64],
        any_theta in -3.2..3.2f64,
    ) {
        let (cols, c) = (512, with_fov(fov));
        let with = Projector::new(c).unwrap();
        prop_assert_eq!(with.cone.is_some(), fov[1] - fov[0] < 180.0);
        let mut without = with.clone();
        without.cone = None;
        let (lo, hi) = (with.theta_max - cols as f64 * c.delta_theta_deg.to_radians(), with.theta_max);
        let theta = match edge {
            0 => lo + offset,
            1 => hi + offset,
            _ => any_theta,
        };
        let (x, y) = (range * theta.cos(), range * theta.sin());
        prop_assert_eq!(with.cell(x, y, z), without.cell(x, y, z));
    }
}

/// Eq. (1) by its formula alone: no cone, no edge test.
fn by_formula(p: &Projector, x: f64, y: f64, z: f64) -> Result<(usize, usize), Outside> {
    let range = (x * x + y * y + z * z).sqrt();
    if range == 0.0 {
        return Err(Outside::Origin);
    }
    let c = p.col_by_formula(x, y)?;
    Ok((p.row_by_formula(z, range)?, c))
}

proptest! {
    /// The edge test (`bins`) never changes an answer: the cell equals eq. (1)'s formula for points anywhere and
    /// for points within a hair of any column edge and any row edge, on several fields of view.
    #[test]
    fn edge_test_agrees_with_eq1(
        fov in prop_oneof![Just([-45.0, 45.0]), Just([-30.0, 60.0]), Just([-100.0, -20.0]), Just([-89.0, 90.0]),
                           Just([-180.0, 180.0])],
        range in 0.5..120.0f64, col_edge in 0usize..=512, row_edge in 0usize..=64, on_edge in 0usize..4,
        offset in prop_oneof![-1e-6..1e-6f64, -1e-9..1e-9f64, -1e-13..1e-13f64],
        any_theta in -3.2..3.2f64, any_phi in -0.6..0.2f64,
    ) {
        let c = with_fov(fov);
        let p = Projector::new(c).unwrap();
        // The columns' table needs the field within 89 degrees of its middle.
        prop_assert_eq!(p.col_bins.is_some(), fov[1] - fov[0] <= 178.0);
        prop_assert!(p.row_bins.is_some());
        let col_at = p.theta_max - col_edge as f64 * c.delta_theta_deg.to_radians() + offset;
        let row_at = c.elevation_range_deg[1].to_radians() - row_edge as f64 * c.delta_phi_deg.to_radians() + offset;
        let (theta, phi) = match on_edge {
            0 => (col_at, any_phi),
            1 => (any_theta, row_at),
            2 => (col_at, row_at),
            _ => (any_theta, any_phi),
        };
        let (h, z) = (range * phi.cos(), range * phi.sin());
        let (x, y) = (h * theta.cos(), h * theta.sin());
        prop_assert_eq!(p.cell(x, y, z), by_formula(&p, x, y, z));
    }
}
