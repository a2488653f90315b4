//! Plane layouts of the map payloads and checked views over received samples.
//!
//! Both maps are `[f32]` slices of planes, each plane `rows * cols` cells in row-major order
//! (row = elevation, column = azimuth), so a plane range is an NCHW tensor of batch 1.

use velofcn_geom::PointMapRef;

use crate::header::{FrameHeader, SCHEMA_VERSION};

/// Planes of a point map: [`velofcn_geom::PLANES`], the one definition of the layout (d, z, x, y,
/// intensity, mask; see [`velofcn_geom::Plane`]).
pub const POINT_MAP_PLANES: usize = velofcn_geom::PLANES;

/// Planes of a box map: 2 objectness planes (softmax of deconv6a: background, vehicle), 24 box planes
/// (deconv6b: the 8 corners' offsets, eq. 3), then 2 front/rear planes (softmax: the probability that the vehicle
/// faces along the canonical heading of the cell's box, `velofcn_geom::Box3::canonical_for_view`, and that it
/// faces the opposite way; both 0.5 from a model without that head).
pub const BOX_MAP_PLANES: usize = 28;

/// Upper bound on rows and on columns accepted from shared memory (protects size arithmetic).
pub const MAX_DIM: u32 = 8192;

/// Number of `f32` in a point map payload of `rows x cols`.
pub const fn point_map_len(rows: usize, cols: usize) -> usize {
    POINT_MAP_PLANES * rows * cols
}

/// Number of `f32` in a box map payload of `rows x cols`.
pub const fn box_map_len(rows: usize, cols: usize) -> usize {
    BOX_MAP_PLANES * rows * cols
}

/// Why a received sample was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LayoutError {
    /// The header's schema version is not [`SCHEMA_VERSION`].
    #[error("schema version {found}, expected {expected}")]
    SchemaVersion {
        /// Version in the header.
        found: u32,
        /// Version this build speaks.
        expected: u32,
    },
    /// The header announces another number of planes than the topic carries.
    #[error("header says {found} planes, topic carries {expected}")]
    Planes {
        /// Planes in the header.
        found: u32,
        /// Planes of the topic.
        expected: usize,
    },
    /// Rows or columns are zero or above [`MAX_DIM`].
    #[error("dimensions {rows} x {cols} out of range 1..={MAX_DIM}")]
    Dimensions {
        /// Rows in the header.
        rows: u32,
        /// Columns in the header.
        cols: u32,
    },
    /// The payload length does not match `planes * rows * cols`.
    #[error("payload has {found} f32, header implies {expected}")]
    Length {
        /// Elements in the payload.
        found: usize,
        /// Elements implied by the header.
        expected: usize,
    },
}

/// Checks a map header against a payload of `len` f32 carrying `planes` planes: schema
/// version, plane count, dimensions in `1..=MAX_DIM`, and `len == planes * rows * cols`.
/// Returns the cells per plane.
pub fn check_map(header: &FrameHeader, len: usize, planes: usize) -> Result<usize, LayoutError> {
    if header.schema_version != SCHEMA_VERSION {
        return Err(LayoutError::SchemaVersion {
            found: header.schema_version,
            expected: SCHEMA_VERSION,
        });
    }
    if header.planes as usize != planes {
        return Err(LayoutError::Planes {
            found: header.planes,
            expected: planes,
        });
    }
    let (rows, cols) = (header.rows, header.cols);
    if rows == 0 || cols == 0 || rows > MAX_DIM || cols > MAX_DIM {
        return Err(LayoutError::Dimensions { rows, cols });
    }
    let cells = rows as usize * cols as usize;
    let expected = planes * cells;
    if len != expected {
        return Err(LayoutError::Length {
            found: len,
            expected,
        });
    }
    Ok(cells)
}

/// A point map checked against its header (version, planes, dimensions) and its payload
/// length, as the one point-map type every stage reads: [`velofcn_geom::PointMapRef`], in place.
pub fn point_map<'a>(
    header: &FrameHeader,
    data: &'a [f32],
) -> Result<PointMapRef<'a>, LayoutError> {
    check_map(header, data.len(), POINT_MAP_PLANES)?;
    PointMapRef::new(header.rows as usize, header.cols as usize, data).map_err(|_| {
        LayoutError::Length {
            found: data.len(),
            expected: POINT_MAP_PLANES * header.rows as usize * header.cols as usize,
        }
    })
}

/// A box map checked against its header, read in place.
#[derive(Debug, Clone, Copy)]
pub struct BoxMapView<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
}

impl<'a> BoxMapView<'a> {
    /// Checks the header (version, planes, dimensions) against the payload length.
    pub fn new(header: &FrameHeader, data: &'a [f32]) -> Result<Self, LayoutError> {
        check_map(header, data.len(), BOX_MAP_PLANES)?;
        Ok(Self {
            data,
            rows: header.rows as usize,
            cols: header.cols as usize,
        })
    }

    /// Rows (elevation).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Columns (azimuth).
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// The 2 objectness planes, `2 * rows * cols`.
    pub fn objectness(&self) -> &'a [f32] {
        &self.data[..2 * self.rows * self.cols]
    }

    /// The 24 box planes, `24 * rows * cols`.
    pub fn boxes(&self) -> &'a [f32] {
        &self.data[2 * self.rows * self.cols..26 * self.rows * self.cols]
    }

    /// The 2 front/rear planes, `2 * rows * cols`.
    pub fn heading(&self) -> &'a [f32] {
        &self.data[26 * self.rows * self.cols..]
    }

    /// The box planes followed by the front/rear planes, `26 * rows * cols`: what
    /// `velofcn_detector::Detector::detect` reads.
    pub fn boxes_and_heading(&self) -> &'a [f32] {
        &self.data[2 * self.rows * self.cols..]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use velofcn_geom::Plane;

    fn header(rows: u32, cols: u32, planes: u32) -> FrameHeader {
        FrameHeader::new(0, 1, rows, cols, planes)
    }

    #[test]
    fn point_map_planes_are_disjoint_and_ordered() {
        let (r, c) = (3, 5);
        let data: Vec<f32> = (0..point_map_len(r, c)).map(|i| i as f32).collect();
        let v = point_map(&header(3, 5, 6), &data).unwrap();
        assert_eq!(v.plane(Plane::D)[0], 0.0);
        assert_eq!(v.plane(Plane::Z)[0], 15.0);
        assert_eq!(v.plane(Plane::Mask)[14], (6 * 15 - 1) as f32);
        assert_eq!(v.fcn_input().len(), 30);
        assert_eq!(v.fcn_input()[29], 29.0);
    }

    #[test]
    fn box_map_splits_objectness_and_boxes() {
        let data = vec![0.5f32; box_map_len(2, 4)];
        let data: Vec<f32> = (0..data.len()).map(|i| i as f32).collect();
        let v = BoxMapView::new(&header(2, 4, 28), &data).unwrap();
        assert_eq!(v.objectness().len(), 16);
        assert_eq!(v.boxes().len(), 24 * 8);
        assert_eq!((v.boxes()[0], v.heading()[0]), (16.0, 16.0 + 24.0 * 8.0));
        assert_eq!(v.heading().len(), 16);
        assert_eq!(v.boxes_and_heading().len(), 26 * 8);
    }

    #[test]
    fn inconsistent_headers_are_rejected() {
        let data = vec![0.0f32; point_map_len(4, 4)];
        assert!(matches!(
            point_map(&header(4, 5, 6), &data),
            Err(LayoutError::Length {
                found: 96,
                expected: 120
            })
        ));
        assert!(matches!(
            point_map(&header(4, 4, 2), &data),
            Err(LayoutError::Planes { .. })
        ));
        assert!(matches!(
            point_map(&header(0, 4, 6), &data),
            Err(LayoutError::Dimensions { .. })
        ));
        assert!(matches!(
            point_map(&header(u32::MAX, u32::MAX, 6), &data),
            Err(LayoutError::Dimensions { .. })
        ));
        let mut h = header(4, 4, 6);
        h.schema_version = 99;
        assert!(matches!(
            point_map(&h, &data),
            Err(LayoutError::SchemaVersion { .. })
        ));
        assert!(point_map(&header(4, 4, 6), &data).is_ok());
    }
}
