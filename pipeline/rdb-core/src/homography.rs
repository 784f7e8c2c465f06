use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// Which image coordinates a homography file multiplies.
///
/// The ETH and UCY families differ, and this is the one place that knows how.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PixelConvention {
    /// `H @ [row, col, 1]`: the BIWI (ETH, HOTEL) files.
    RowCol,
    /// `H @ [col, row, 1]`: the OpenTraj convention of the ZARA `H.txt` files.
    ColRow,
    /// `H @ [col - W/2, H/2 - row, 1]`: UCY spline coordinates (origin at the
    /// image centre, y up), the frame in which `world.txt` of UCY is a per-axis scaling.
    CenteredYUp,
}

/// A 3x3 homography from image pixels to the ground plane in meters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "HomographyRepr", into = "HomographyRepr")]
pub struct Homography {
    /// Row-major matrix.
    pub matrix: [[f64; 3]; 3],
    /// The image coordinates it multiplies.
    pub convention: PixelConvention,
    /// Image width in pixels (needed by the centred convention).
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    inverse: [[f64; 3]; 3],
}

impl Homography {
    /// Builds a homography, refusing one that cannot be inverted.
    pub fn new(
        matrix: [[f64; 3]; 3],
        convention: PixelConvention,
        width: u32,
        height: u32,
    ) -> Result<Self> {
        let inverse = invert(&matrix)?;
        Ok(Self {
            matrix,
            convention,
            width,
            height,
            inverse,
        })
    }

    fn plane_of_pixel(&self, row: f64, col: f64) -> [f64; 2] {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        match self.convention {
            PixelConvention::RowCol => [row, col],
            PixelConvention::ColRow => [col, row],
            PixelConvention::CenteredYUp => [col - w / 2.0, h / 2.0 - row],
        }
    }

    fn pixel_of_plane(&self, p: [f64; 2]) -> (f64, f64) {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        match self.convention {
            PixelConvention::RowCol => (p[0], p[1]),
            PixelConvention::ColRow => (p[1], p[0]),
            PixelConvention::CenteredYUp => (h / 2.0 - p[1], p[0] + w / 2.0),
        }
    }

    /// Projects an image point (row, col) to the ground plane (x, y) in meters.
    pub fn pixel_to_world(&self, row: f64, col: f64) -> (f64, f64) {
        let [x, y] = apply(&self.matrix, self.plane_of_pixel(row, col));
        (x, y)
    }

    /// Projects a ground-plane point (x, y) in meters to the image (row, col).
    pub fn world_to_pixel(&self, x: f64, y: f64) -> (f64, f64) {
        self.pixel_of_plane(apply(&self.inverse, [x, y]))
    }

    /// Pixels per meter on the ground at an image point: the scale at which
    /// a person standing there is drawn.
    pub fn pixels_per_meter(&self, row: f64, col: f64) -> f64 {
        let (x0, y0) = self.pixel_to_world(row, col);
        let (x1, y1) = self.pixel_to_world(row + 1.0, col);
        let (x2, y2) = self.pixel_to_world(row, col + 1.0);
        let area = ((x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)).abs();
        1.0 / area.sqrt()
    }
}

/// The serialised form: the inverse is derived again on load.
#[derive(Serialize, Deserialize)]
struct HomographyRepr {
    matrix: [[f64; 3]; 3],
    convention: PixelConvention,
    width: u32,
    height: u32,
}

impl From<Homography> for HomographyRepr {
    fn from(h: Homography) -> Self {
        Self {
            matrix: h.matrix,
            convention: h.convention,
            width: h.width,
            height: h.height,
        }
    }
}

impl TryFrom<HomographyRepr> for Homography {
    type Error = Error;
    fn try_from(r: HomographyRepr) -> Result<Self> {
        Homography::new(r.matrix, r.convention, r.width, r.height)
    }
}

fn apply(m: &[[f64; 3]; 3], p: [f64; 2]) -> [f64; 2] {
    let v = [p[0], p[1], 1.0];
    let r = |i: usize| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2];
    let w = r(2);
    [r(0) / w, r(1) / w]
}

fn invert(m: &[[f64; 3]; 3]) -> Result<[[f64; 3]; 3]> {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    // Relative to the matrix's scale, so that a homography of tiny entries
    // (meters per pixel) is not mistaken for a singular one.
    let scale = m.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    if !det.is_finite() || scale == 0.0 || det.abs() < 1e-12 * scale.powi(3) {
        return Err(Error::SingularHomography { det });
    }
    let c =
        |r0: usize, r1: usize, c0: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    let adj = [
        [c(1, 2, 1, 2), -c(0, 2, 1, 2), c(0, 1, 1, 2)],
        [-c(1, 2, 0, 2), c(0, 2, 0, 2), -c(0, 1, 0, 2)],
        [c(1, 2, 0, 1), -c(0, 2, 0, 1), c(0, 1, 0, 1)],
    ];
    Ok(adj.map(|row| row.map(|v| v / det)))
}

#[cfg(test)]
mod tests {
    use super::*;

    const ETH: [[f64; 3]; 3] = [
        [2.8128700e-02, 2.0091900e-03, -4.6693600e+00],
        [8.0625700e-04, 2.5195500e-02, -5.0608800e+00],
        [3.4555400e-04, 9.2512200e-05, 4.6255300e-01],
    ];

    #[test]
    fn round_trip_every_convention() {
        for conv in [
            PixelConvention::RowCol,
            PixelConvention::ColRow,
            PixelConvention::CenteredYUp,
        ] {
            let h = Homography::new(ETH, conv, 640, 480).unwrap();
            let (x, y) = h.pixel_to_world(327.0, 276.0);
            let (r, c) = h.world_to_pixel(x, y);
            assert!(
                (r - 327.0).abs() < 1e-9 && (c - 276.0).abs() < 1e-9,
                "{conv:?}"
            );
        }
    }

    #[test]
    fn singular_is_refused() {
        let m = [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]];
        assert!(matches!(
            Homography::new(m, PixelConvention::RowCol, 10, 10),
            Err(Error::SingularHomography { .. })
        ));
    }

    #[test]
    fn scale_of_a_pure_scaling() {
        let m = [[0.02, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, 1.0]];
        let h = Homography::new(m, PixelConvention::ColRow, 100, 100).unwrap();
        assert!((h.pixels_per_meter(10.0, 10.0) - 50.0).abs() < 1e-9);
    }
}
