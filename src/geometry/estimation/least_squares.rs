//! The one Levenberg–Marquardt routine of the estimation: every refinement (the
//! homography's transfer error, F's and E's Sampson errors) runs through it.

use nalgebra::{SMatrix, SVector};

use crate::geometry::linalg::PointArray;

/// The normal equations JᵀJ and Jᵀr of a problem in N parameters.
pub type Normal<const N: usize> = (SMatrix<f64, N, N>, SVector<f64, N>);

/// How the routine gets the Jacobian of the residuals at a state.
pub enum Jacobian<F> {
    /// By central differences of this step, through the problem's own `moved`.
    CentralDifferences(f64),
    /// The normal equations written out: `F(state, residuals)`, `None` to stop.
    Analytic(F),
}

/// When the iterations stop.
#[derive(Debug, Clone, Copy)]
pub struct Stopping {
    /// Steps at most.
    pub iterations: usize,
    /// Dampings tried for one step before giving up.
    pub tries: usize,
    /// A step that gains less than this share of the cost is the last.
    pub min_gain: f64,
}

/// Levenberg–Marquardt on Σ rᵢ² over a state moved by N-vectors (`moved(state, p)`,
/// `None` where the move leaves the model), the damping scaled by JᵀJ's diagonal, until
/// `stop` or until the cost is that of an exact fit (1e-12 RMS). Returns the state and
/// its cost.
pub fn least_squares<S: Copy, const N: usize, F>(
    start: S,
    stop: Stopping,
    jacobian: Jacobian<F>,
    moved: impl Fn(&S, &SVector<f64, N>) -> Option<S>,
    residuals: impl Fn(&S, &mut PointArray<f64>),
) -> (S, f64)
where
    F: Fn(&S, &PointArray<f64>) -> Option<Normal<N>>,
{
    let cost = |r: &PointArray<f64>| r.iter().map(|v| v * v).sum::<f64>();
    let (mut state, mut r) = (start, PointArray::new());
    let mut trial = PointArray::new();
    residuals(&state, &mut r);
    let mut current = cost(&r);
    let mut mu = 1e-3;
    for _ in 0..stop.iterations {
        if !current.is_finite() || current <= 1e-24 * r.len() as f64 {
            break;
        }
        let normal = match &jacobian {
            Jacobian::Analytic(f) => f(&state, &r),
            Jacobian::CentralDifferences(h) => {
                central_differences(&state, &r, *h, &moved, &residuals)
            }
        };
        let Some((jtj, jtr)) = normal else { break };
        let mut improved = false;
        for _ in 0..stop.tries {
            let mut a = jtj;
            for d in 0..N {
                a[(d, d)] += mu * (jtj[(d, d)] + 1e-12);
            }
            let step = a.cholesky().map(|c| c.solve(&(-jtr)));
            let Some(candidate) = step.and_then(|p| moved(&state, &p)) else {
                mu *= 10.0;
                continue;
            };
            residuals(&candidate, &mut trial);
            let c = cost(&trial);
            if c < current {
                let gain = current - c;
                (state, current) = (candidate, c);
                std::mem::swap(&mut r, &mut trial);
                mu = (mu * 0.3).max(1e-12);
                improved = gain > stop.min_gain * current;
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }
    (state, current)
}

/// JᵀJ and Jᵀr with J by central differences of step `h`; `None` where a move leaves the
/// model.
fn central_differences<S, const N: usize>(
    state: &S,
    r: &PointArray<f64>,
    h: f64,
    moved: impl Fn(&S, &SVector<f64, N>) -> Option<S>,
    residuals: impl Fn(&S, &mut PointArray<f64>),
) -> Option<Normal<N>> {
    let (mut plus, mut minus) = (PointArray::new(), PointArray::new());
    let mut columns: [PointArray<f64>; N] = std::array::from_fn(|_| PointArray::new());
    for (c, column) in columns.iter_mut().enumerate() {
        let mut p = SVector::<f64, N>::zeros();
        p[c] = h;
        let (a, b) = (moved(state, &p)?, moved(state, &(-p))?);
        residuals(&a, &mut plus);
        residuals(&b, &mut minus);
        column.extend(plus.iter().zip(&minus).map(|(a, b)| (a - b) / (2.0 * h)));
    }
    let mut jtj = SMatrix::<f64, N, N>::zeros();
    let mut jtr = SVector::<f64, N>::zeros();
    for i in 0..r.len() {
        let j = SVector::<f64, N>::from_fn(|c, _| columns[c][i]);
        jtj += j * j.transpose();
        jtr += j * r[i];
    }
    Some((jtj, jtr))
}

/// The `Jacobian` of a problem that has no analytic one (its type parameter filled).
pub type Numeric<S, const N: usize> = Jacobian<fn(&S, &PointArray<f64>) -> Option<Normal<N>>>;
