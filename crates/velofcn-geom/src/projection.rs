//! The front-view projection of eq. (1) into the 2D point map.

use crate::GeomError;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

mod bins;
mod cone;
use bins::{Bins, settle};
use cone::Cone;

/// Number of planes in a point map.
pub const PLANES: usize = 6;

/// The planes of a point map, in storage order. Each plane is `rows x cols` f32, row-major.
///
/// The first two planes, `(d, z)`, are exactly the FCN's NCHW input for batch 1, so the network reads the map in
/// place. The others keep each cell's exact point for decoding (the inverse of eq. 3) and NMS.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum Plane {
    /// `d = sqrt(x^2 + y^2)`, metres (the paper's first channel).
    D = 0,
    /// `z`, metres (the paper's second channel).
    Z = 1,
    /// `x`, metres.
    X = 2,
    /// `y`, metres.
    Y = 3,
    /// The return's intensity (KITTI reflectance, 0..1).
    Intensity = 4,
    /// 1.0 where a point fell in the cell, 0.0 where the cell is empty.
    Mask = 5,
}

impl Plane {
    /// Every plane, in storage order.
    pub const ALL: [Plane; PLANES] = [
        Plane::D,
        Plane::Z,
        Plane::X,
        Plane::Y,
        Plane::Intensity,
        Plane::Mask,
    ];

    /// The plane's index in the map (its offset is `index * rows * cols`).
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The plane's name in lower case (`d`, `z`, `x`, `y`, `intensity`, `mask`), as the C header
    /// and the Python mirror spell it.
    pub const fn name(self) -> &'static str {
        match self {
            Plane::D => "d",
            Plane::Z => "z",
            Plane::X => "x",
            Plane::Y => "y",
            Plane::Intensity => "intensity",
            Plane::Mask => "mask",
        }
    }
}

/// How the projector maps angles to cells (eq. 1). Rows are elevation, columns are azimuth.
///
/// Row 0 is the top (`elevation_range_deg[1]`), column 0 the left edge (`azimuth_fov_deg[1]`, +y side), so the map
/// reads like an image seen from the sensor. A point at azimuth `theta` and elevation `phi` goes to
/// `row = floor((phi_max - phi) / delta_phi)`, `col = floor((theta_max - theta) / delta_theta)`: eq. (1) with the
/// map's origin at its top-left corner.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProjectorConfig {
    /// Azimuth step per column, degrees (the paper's delta-theta).
    pub delta_theta_deg: f64,
    /// Elevation step per row, degrees (the paper's delta-phi).
    pub delta_phi_deg: f64,
    /// Azimuth field of view `[min, max]`, degrees, in (-180, 180]; 0 is straight ahead (+x), positive is left.
    pub azimuth_fov_deg: [f64; 2],
    /// Elevation range `[min, max]`, degrees.
    pub elevation_range_deg: [f64; 2],
    /// Number of rows; must equal the elevation range over delta-phi (to half a row).
    pub rows: usize,
    /// Number of columns; must equal the azimuth FOV over delta-theta (to half a column).
    pub cols: usize,
}

impl Default for ProjectorConfig {
    /// The KITTI front view for an HDL-64E: the camera's 90 degrees at 512 columns (0.176 deg, about the sensor's
    /// 10 Hz azimuth step), and its 64 lasers' 27.2 degrees at 64 rows (0.425 deg, about twice delta-theta as the
    /// paper notes).
    fn default() -> Self {
        Self {
            delta_theta_deg: 90.0 / 512.0,
            delta_phi_deg: 27.2 / 64.0,
            azimuth_fov_deg: [-45.0, 45.0],
            elevation_range_deg: [-25.0, 2.2],
            rows: 64,
            cols: 512,
        }
    }
}

/// What happened to the points of one scan. `points` is the sum of all the other counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ProjectionStats {
    /// Points given.
    pub points: usize,
    /// Points that landed in a cell and were kept (the number of filled cells).
    pub kept: usize,
    /// Points that landed in a cell already holding a nearer point (dropped, as the paper does).
    pub farther_in_cell: usize,
    /// Points with a NaN or infinite coordinate (skipped).
    pub non_finite: usize,
    /// Points at the sensor's origin (no direction).
    pub at_origin: usize,
    /// Points outside the azimuth field of view.
    pub outside_azimuth: usize,
    /// Points outside the elevation range.
    pub outside_elevation: usize,
}

/// The projection of eq. (1), validated and ready to fill point maps.
#[derive(Debug, Clone)]
pub struct Projector {
    config: ProjectorConfig,
    inv_dt: f64,
    inv_dp: f64,
    theta_max: f64,
    phi_max: f64,
    /// The accepted azimuths as a cone, where they span under 180 degrees: see [`Cone`].
    cone: Option<Cone>,
    /// The column and row edges (`bins`): eq. (1) without the trigonometry where a point is clear of them. The
    /// columns' only where the cone exists (the tangent from the field's middle is then finite inside it).
    col_bins: Option<(Bins, (f64, f64))>,
    row_bins: Option<Bins>,
}

fn invalid(field: &'static str, reason: impl Into<String>) -> GeomError {
    GeomError::InvalidConfig {
        field,
        reason: reason.into(),
    }
}

impl Projector {
    /// Validates the config: positive finite steps, ordered ranges, and rows/cols consistent with them.
    pub fn new(config: ProjectorConfig) -> Result<Self, GeomError> {
        let c = &config;
        for (field, v) in [
            ("delta_theta_deg", c.delta_theta_deg),
            ("delta_phi_deg", c.delta_phi_deg),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(
                    field,
                    format!("must be a positive number of degrees, got {v}"),
                ));
            }
        }
        let [amin, amax] = c.azimuth_fov_deg;
        if !(amin.is_finite() && amax.is_finite() && amin < amax && amin >= -180.0 && amax <= 180.0)
        {
            return Err(invalid(
                "azimuth_fov_deg",
                format!("need -180 <= min < max <= 180, got [{amin}, {amax}]"),
            ));
        }
        let [emin, emax] = c.elevation_range_deg;
        if !(emin.is_finite() && emax.is_finite() && emin < emax && emin >= -90.0 && emax <= 90.0) {
            return Err(invalid(
                "elevation_range_deg",
                format!("need -90 <= min < max <= 90, got [{emin}, {emax}]"),
            ));
        }
        let span = |field, n: usize, want: f64, what: &str| {
            if n == 0 || (n as f64 - want).abs() > 0.5 {
                return Err(invalid(
                    field,
                    format!("{n} {field} do not span the {what} = {want:.2}"),
                ));
            }
            Ok(())
        };
        span(
            "cols",
            c.cols,
            (amax - amin) / c.delta_theta_deg,
            "FOV: (max - min) / delta_theta",
        )?;
        span(
            "rows",
            c.rows,
            (emax - emin) / c.delta_phi_deg,
            "elevation range: (max - min) / delta_phi",
        )?;
        if c.rows.saturating_mul(c.cols) > 1 << 24 {
            return Err(invalid("rows", "rows x cols exceeds 16M cells"));
        }
        let theta_max = amax.to_radians();
        let theta_lo = theta_max - c.cols as f64 * c.delta_theta_deg.to_radians();
        let (c_dt, c_dp) = (c.delta_theta_deg.to_radians(), c.delta_phi_deg.to_radians());
        let cone = Cone::new(theta_lo, theta_max);
        Ok(Self {
            config,
            inv_dt: 1.0 / c_dt,
            inv_dp: 1.0 / c_dp,
            theta_max,
            phi_max: emax.to_radians(),
            cone,
            col_bins: cone.and_then(|_| {
                let mid = (theta_lo + theta_max) / 2.0;
                let (s, c) = mid.sin_cos();
                Bins::new(theta_max, c_dt, config.cols, mid).map(|b| (b, (c, s)))
            }),
            row_bins: Bins::new(emax.to_radians(), c_dp, config.rows, 0.0),
        })
    }

    /// The validated config.
    pub fn config(&self) -> &ProjectorConfig {
        &self.config
    }

    /// Rows of the map (elevation).
    pub fn rows(&self) -> usize {
        self.config.rows
    }

    /// Columns of the map (azimuth).
    pub fn cols(&self) -> usize {
        self.config.cols
    }

    /// Floats in a point map buffer: `PLANES * rows * cols`.
    pub fn map_len(&self) -> usize {
        PLANES * self.rows() * self.cols()
    }

    /// The cell `(row, col)` of eq. (1) for a point, or why it has none.
    #[inline(always)]
    pub fn cell(&self, x: f64, y: f64, z: f64) -> Result<(usize, usize), Outside> {
        if !(x.is_finite() && y.is_finite() && z.is_finite()) {
            return Err(Outside::NonFinite);
        }
        let h2 = x * x + y * y;
        let range2 = h2 + z * z;
        if range2 == 0.0 {
            return Err(Outside::Origin);
        }
        if self.cone.is_some_and(|c| c.surely_outside(x, y)) {
            return Err(Outside::Azimuth);
        }
        let col = self.col_bins.as_ref().and_then(|(bins, (c, s))| {
            // tan of the azimuth from the field's middle.
            let t = (c * y - s * x) / (c * x + s * y);
            settle(bins.bin(x, y, t), Outside::Azimuth)
        });
        let c = match col {
            Some(c) => c?,
            None => self.col_by_formula(x, y)?,
        };
        let row = self.row_bins.as_ref().and_then(|bins| {
            let h = h2.sqrt();
            settle(bins.bin(h, z, z / h), Outside::Elevation)
        });
        let r = match row {
            Some(r) => r?,
            None => self.row_by_formula(z, range2.sqrt())?,
        };
        Ok((r, c))
    }

    /// Eq. (1)'s column: `floor((theta_max - atan2(y, x)) / delta_theta)`.
    fn col_by_formula(&self, x: f64, y: f64) -> Result<usize, Outside> {
        let c = ((self.theta_max - y.atan2(x)) * self.inv_dt).floor();
        if !(c >= 0.0 && c < self.cols() as f64) {
            return Err(Outside::Azimuth);
        }
        Ok(c as usize)
    }

    /// Eq. (1)'s row: `floor((phi_max - asin(z / range)) / delta_phi)`.
    fn row_by_formula(&self, z: f64, range: f64) -> Result<usize, Outside> {
        let r = ((self.phi_max - (z / range).asin()) * self.inv_dp).floor();
        if !(r >= 0.0 && r < self.rows() as f64) {
            return Err(Outside::Elevation);
        }
        Ok(r as usize)
    }

    /// Projects `points` (x, y, z, intensity) into `out`, a `PLANES x rows x cols` buffer (see [`Plane`]).
    ///
    /// `out` is fully overwritten: empty cells are `(d, z) = (0, 0)` with mask 0. Where two points fall in one cell
    /// the one nearer to the sensor (3D range) is kept. Nothing is allocated, so this can write straight into a
    /// shared-memory sample.
    pub fn project_into(
        &self,
        points: &[[f32; 4]],
        out: &mut [f32],
    ) -> Result<ProjectionStats, GeomError> {
        let n = self.rows() * self.cols();
        if out.len() != PLANES * n {
            return Err(GeomError::BufferSize {
                expected: PLANES * n,
                got: out.len(),
            });
        }
        out.fill(0.0);
        let mut st = ProjectionStats {
            points: points.len(),
            ..Default::default()
        };
        let (d_pl, rest) = out.split_at_mut(n);
        let (z_pl, rest) = rest.split_at_mut(n);
        let (x_pl, rest) = rest.split_at_mut(n);
        let (y_pl, rest) = rest.split_at_mut(n);
        let (i_pl, m_pl) = rest.split_at_mut(n);
        for p in points {
            let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
            let (r, c) = match self.cell(x, y, z) {
                Ok(rc) => rc,
                Err(Outside::NonFinite) => {
                    st.non_finite += 1;
                    continue;
                }
                Err(Outside::Origin) => {
                    st.at_origin += 1;
                    continue;
                }
                Err(Outside::Azimuth) => {
                    st.outside_azimuth += 1;
                    continue;
                }
                Err(Outside::Elevation) => {
                    st.outside_elevation += 1;
                    continue;
                }
            };
            let k = r * self.cols() + c;
            if m_pl[k] != 0.0 {
                let old = x_pl[k] * x_pl[k] + y_pl[k] * y_pl[k] + z_pl[k] * z_pl[k];
                let new = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
                st.farther_in_cell += 1;
                if new >= old {
                    continue;
                }
            } else {
                st.kept += 1;
            }
            d_pl[k] = p[0].hypot(p[1]);
            z_pl[k] = p[2];
            x_pl[k] = p[0];
            y_pl[k] = p[1];
            i_pl[k] = if p[3].is_finite() { p[3] } else { 0.0 };
            m_pl[k] = 1.0;
        }
        Ok(st)
    }

    /// Projects into a newly allocated [`PointMap`] (for tools and tests; the service uses [`Self::project_into`]).
    pub fn project(&self, points: &[[f32; 4]]) -> (PointMap, ProjectionStats) {
        let mut map = PointMap::zeros(self.rows(), self.cols());
        // The buffer has exactly map_len floats, so this cannot fail.
        let st = self.project_into(points, &mut map.data).unwrap_or_default();
        (map, st)
    }
}

/// Why a point has no cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outside {
    /// A coordinate is NaN or infinite.
    NonFinite,
    /// The point is at the origin.
    Origin,
    /// Outside the azimuth FOV.
    Azimuth,
    /// Outside the elevation range.
    Elevation,
}

/// An owned point map: [`PLANES`] planes of `rows x cols` f32.
#[derive(Debug, Clone, PartialEq)]
pub struct PointMap {
    /// Rows (elevation).
    pub rows: usize,
    /// Columns (azimuth).
    pub cols: usize,
    /// The planes in [`Plane`] order.
    pub data: Vec<f32>,
}

impl PointMap {
    /// An empty map.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            data: vec![0.0; PLANES * rows * cols],
        }
    }

    /// A borrowed view.
    pub fn view(&self) -> PointMapRef<'_> {
        PointMapRef {
            rows: self.rows,
            cols: self.cols,
            data: &self.data,
        }
    }
}

/// A borrowed point map, e.g. read in place from a shared-memory sample.
#[derive(Debug, Clone, Copy)]
pub struct PointMapRef<'a> {
    rows: usize,
    cols: usize,
    data: &'a [f32],
}

impl<'a> PointMapRef<'a> {
    /// Wraps `data`, checking that it holds `PLANES x rows x cols` floats.
    pub fn new(rows: usize, cols: usize, data: &'a [f32]) -> Result<Self, GeomError> {
        let expected = PLANES.saturating_mul(rows).saturating_mul(cols);
        if data.len() != expected {
            return Err(GeomError::BufferSize {
                expected,
                got: data.len(),
            });
        }
        Ok(Self { rows, cols, data })
    }

    /// Rows (elevation).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Columns (azimuth).
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// One plane, `rows x cols`.
    pub fn plane(&self, p: Plane) -> &'a [f32] {
        let n = self.rows * self.cols;
        &self.data[p as usize * n..(p as usize + 1) * n]
    }

    /// All planes.
    pub fn data(&self) -> &'a [f32] {
        self.data
    }

    /// The FCN input: planes d and z, an NCHW tensor `1 x 2 x rows x cols`, in place (Sec. 2.1).
    pub fn fcn_input(&self) -> &'a [f32] {
        &self.data[..2 * self.rows * self.cols]
    }

    /// Whether cell `k` (row-major index) holds a point.
    pub fn is_valid(&self, k: usize) -> bool {
        self.plane(Plane::Mask)[k] != 0.0
    }

    /// The exact 3D point of cell `k`.
    pub fn point(&self, k: usize) -> Vector3<f64> {
        Vector3::new(
            self.plane(Plane::X)[k] as f64,
            self.plane(Plane::Y)[k] as f64,
            self.plane(Plane::Z)[k] as f64,
        )
    }

    /// The number of filled cells.
    pub fn filled(&self) -> usize {
        self.plane(Plane::Mask)
            .iter()
            .filter(|&&m| m != 0.0)
            .count()
    }
}

#[cfg(test)]
mod tests;
