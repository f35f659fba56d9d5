//! The linear algebra the estimators share: Hartley's normalization, the rows of a DLT
//! and their null vector, the transfer error.

use nalgebra::{SMatrix, SVector, SymmetricEigen, Vector2};

use crate::geometry::error::{GeometryError, Result};
use crate::geometry::linalg::{all_finite, Mat3, Vec3};

pub type Point = Vector2<f64>;

pub(super) type Mat9 = SMatrix<f64, 9, 9>;

pub(super) type Vec9 = SVector<f64, 9>;

/// Hartley's normalization: centroid to the origin, mean distance √2.
#[derive(Debug, Clone, Copy)]
pub struct Normalization {
    pub t: Mat3,
    pub t_inv: Mat3,
}

impl Normalization {
    pub fn of<'a>(points: impl Iterator<Item = &'a Point> + Clone) -> Self {
        let n = points.clone().count().max(1) as f64;
        let c = points.clone().fold(Point::zeros(), |a, p| a + p) / n;
        let d = points.map(|p| (p - c).norm()).sum::<f64>() / n;
        let s = if d > 0.0 {
            std::f64::consts::SQRT_2 / d
        } else {
            1.0
        };
        let t = Mat3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0);
        let t_inv = Mat3::new(1.0 / s, 0.0, c.x, 0.0, 1.0 / s, c.y, 0.0, 0.0, 1.0);
        Self { t, t_inv }
    }

    #[inline]
    pub fn apply(&self, p: &Point) -> Vec3 {
        self.t * Vec3::new(p.x, p.y, 1.0)
    }
}

/// The projection of a homogeneous point, or `None` at infinity.
#[inline]
pub fn dehomogenize(h: &Vec3) -> Option<Point> {
    let p = Point::new(h.x / h.z, h.y / h.z);
    (p.x.is_finite() && p.y.is_finite()).then_some(p)
}

/// Distance in pixels between π(G x*) and x0 (infinite when G x* is at infinity).
pub fn transfer_error(g: &Mat3, desired: &Point, initial: &Point) -> f64 {
    dehomogenize(&(g * Vec3::new(desired.x, desired.y, 1.0)))
        .map_or(f64::INFINITY, |p| (p - initial).norm())
}

/// The unit null vector of a 9 × 9 normal matrix AᵀA and the conditioning of its null
/// space: √(λ₂/λ_max), small when the null space has dimension > 1.
pub(super) fn null_vector(ata: &Mat9) -> (Vec9, f64) {
    let eig = SymmetricEigen::new(*ata);
    let mut order: [usize; 9] = std::array::from_fn(|i| i);
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let max = eig.eigenvalues[order[8]].max(f64::MIN_POSITIVE);
    let second = eig.eigenvalues[order[1]].max(0.0);
    (
        eig.eigenvectors.column(order[0]).into_owned(),
        (second / max).sqrt(),
    )
}

pub(super) fn add_row(ata: &mut Mat9, row: &Vec9) {
    *ata += row * row.transpose();
}

/// The two DLT rows of a point match, x0 × H x* = 0, x* and x0 = (u, v, 1) homogeneous.
pub(super) fn add_point_rows(ata: &mut Mat9, x: &Vec3, y: &Vec3) {
    let (u, v) = (y.x, y.y);
    add_row(
        ata,
        &Vec9::from_column_slice(&[0.0, 0.0, 0.0, -x.x, -x.y, -1.0, v * x.x, v * x.y, v]),
    );
    add_row(
        ata,
        &Vec9::from_column_slice(&[x.x, x.y, 1.0, 0.0, 0.0, 0.0, -u * x.x, -u * x.y, -u]),
    );
}

pub(super) fn mat_of(v: &Vec9) -> Mat3 {
    Mat3::from_row_slice(v.as_slice())
}

/// Hartley-normalize both point sets; yields the normalizations and the normalized
/// homogeneous pairs (x*ᵢ, x0ᵢ).
pub(super) fn normalized_pairs<'a>(
    desired: &'a [Point],
    initial: &'a [Point],
) -> (
    Normalization,
    Normalization,
    impl Iterator<Item = (Vec3, Vec3)> + 'a,
) {
    let (nd, ni) = (
        Normalization::of(desired.iter()),
        Normalization::of(initial.iter()),
    );
    let pairs = desired
        .iter()
        .zip(initial)
        .map(move |(d, i)| (nd.apply(d), ni.apply(i)));
    (nd, ni, pairs)
}

/// Conditioning below which a linear system counts as degenerate.
pub const DEGENERATE: f64 = 1e-7;

pub(super) fn finite_or(g: Mat3, message: &str) -> Result<Mat3> {
    if all_finite(&g) && g.determinant() != 0.0 {
        Ok(g)
    } else {
        Err(GeometryError::degenerate("points", message))
    }
}
