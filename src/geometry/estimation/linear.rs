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

/// AᵀA of a linear system in 9 unknowns, summed a row at a time on its lower triangle
/// only, packed row by row: a row costs 45 products instead of 81 and a 9 × 9
/// temporary, which made much of every 8-point fit and F refinement over hundreds of
/// matches. [`Gram9::matrix`] is the whole symmetric matrix.
#[derive(Debug, Clone, Copy)]
pub(super) struct Gram9([f64; 45]);

impl Gram9 {
    pub(super) fn new() -> Self {
        Self([0.0; 45])
    }

    /// Adds row rowᵀ.
    #[inline]
    pub(super) fn add(&mut self, row: &[f64; 9]) {
        let mut at = 0;
        for a in 0..9 {
            let ra = row[a];
            for b in &row[..=a] {
                self.0[at] += ra * b;
                at += 1;
            }
        }
    }

    /// The whole symmetric AᵀA.
    pub(super) fn matrix(&self) -> Mat9 {
        let mut m = Mat9::zeros();
        let mut at = 0;
        for a in 0..9 {
            for b in 0..=a {
                m[(a, b)] = self.0[at];
                m[(b, a)] = self.0[at];
                at += 1;
            }
        }
        m
    }
}

/// AᵀA of a homography's system, whose rows are each w ⊗ a: a 3-vector of weights on
/// the rows of H times a point a (the DLT's x0 × H x* = 0, the transfer error's
/// Jacobian). Each match adds W ⊗ a aᵀ, W the 3 × 3 sum of its rows' w wᵀ: 36 products,
/// where its two rows of 9 cost 162 as dense rows.
#[derive(Debug, Clone, Copy)]
pub(super) struct KroneckerGram {
    /// Σ Wₖₗ a aᵀ for the 6 (k ≤ l) blocks, each its 6 (i ≤ j) entries.
    blocks: [[f64; 6]; 6],
}

/// (k, l) of the 6 entries of a symmetric 3 × 3 in the order
/// [`KroneckerGram`] takes them.
const SYM3: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];

/// The position in [`SYM3`] of (k, l), either order.
fn sym3(k: usize, l: usize) -> usize {
    let (k, l) = if k <= l { (k, l) } else { (l, k) };
    [[0, 1, 2], [1, 3, 4], [2, 4, 5]][k][l]
}

impl KroneckerGram {
    pub(super) fn new() -> Self {
        Self {
            blocks: [[0.0; 6]; 6],
        }
    }

    /// Adds W ⊗ a aᵀ, W given as its entries (00, 01, 02, 11, 12, 22).
    #[inline]
    pub(super) fn add(&mut self, w: &[f64; 6], a: &Vec3) {
        let aa = SYM3.map(|(i, j)| a[i] * a[j]);
        for (block, wk) in self.blocks.iter_mut().zip(w) {
            for (entry, p) in block.iter_mut().zip(&aa) {
                *entry += wk * p;
            }
        }
    }

    /// Adds a match's two DLT rows, x0 × H x* = 0 with x* and x0 = (u, v, 1): the rows
    /// (1, 0, −u) ⊗ x* and (0, −1, v) ⊗ x*.
    #[inline]
    pub(super) fn add_point(&mut self, x: &Vec3, y: &Vec3) {
        let (u, v) = (y.x, y.y);
        self.add(&[1.0, 0.0, -u, 1.0, -v, u * u + v * v], x);
    }

    /// The whole symmetric 9 × 9 matrix.
    pub(super) fn matrix(&self) -> Mat9 {
        Mat9::from_fn(|r, c| self.blocks[sym3(r / 3, c / 3)][sym3(r % 3, c % 3)])
    }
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
