//! The calibrated relative pose of ≥ 5 matches (docs/MATH.md, "Estimating from matched
//! points"): the essential matrices of five matches by Stewénius' Gröbner-basis solver
//! (Stewénius, Engels & Nistér 2006), the one of all the matches chosen by cheirality
//! and Sampson error, then refined as [`refine_essential`] refines F.

use nalgebra::SMatrix;
use smallvec::SmallVec;

use super::consensus::spread;
use super::eigen::eigenvalues;
use super::epipolar::{essential_poses, refine_essential, sampson_residual, F_ITERATIONS};
use super::linear::Point;
use crate::geometry::deadline::Deadline;
use crate::geometry::error::{GeometryError, Result};
use crate::geometry::linalg::{all_finite, Mat3, Vec3};
use crate::geometry::path::rotation::skew;

/// A polynomial in (x, y, z) of degree ≤ 3, by its coefficients in [`MONOMIALS`] order.
type Poly = [f64; 20];

/// The monomials' exponents: the ten cubics first (they are eliminated), then the basis
/// of the quotient ring, [x², xy, xz, y², yz, z², x, y, z, 1].
const MONOMIALS: [[usize; 3]; 20] = [
    [3, 0, 0],
    [2, 1, 0],
    [2, 0, 1],
    [1, 2, 0],
    [1, 1, 1],
    [1, 0, 2],
    [0, 3, 0],
    [0, 2, 1],
    [0, 1, 2],
    [0, 0, 3],
    [2, 0, 0],
    [1, 1, 0],
    [1, 0, 1],
    [0, 2, 0],
    [0, 1, 1],
    [0, 0, 2],
    [1, 0, 0],
    [0, 1, 0],
    [0, 0, 1],
    [0, 0, 0],
];

/// PRODUCT[i][j]: where the product of monomials i and j sits, or 20 past degree 3.
const PRODUCT: [[usize; 20]; 20] = {
    let mut table = [[20; 20]; 20];
    let mut i = 0;
    while i < 20 {
        let mut j = 0;
        while j < 20 {
            let (p, q) = (MONOMIALS[i], MONOMIALS[j]);
            let e = [p[0] + q[0], p[1] + q[1], p[2] + q[2]];
            let mut k = 0;
            while k < 20 {
                let m = MONOMIALS[k];
                if m[0] == e[0] && m[1] == e[1] && m[2] == e[2] {
                    table[i][j] = k;
                }
                k += 1;
            }
            j += 1;
        }
        i += 1;
    }
    table
};

/// A polynomial of degree 1, by its coefficients of (x, y, z, 1).
type Linear = [f64; 4];

/// A polynomial of degree ≤ 2, by its coefficients in the basis [x², xy, xz, y², yz,
/// z², x, y, z, 1] (slots 10–19 of [`MONOMIALS`]).
type Quadratic = [f64; 10];

/// The product of two linear polynomials.
fn quadratic(a: &Linear, b: &Linear) -> Quadratic {
    [
        a[0] * b[0],
        a[0] * b[1] + a[1] * b[0],
        a[0] * b[2] + a[2] * b[0],
        a[1] * b[1],
        a[1] * b[2] + a[2] * b[1],
        a[2] * b[2],
        a[0] * b[3] + a[3] * b[0],
        a[1] * b[3] + a[3] * b[1],
        a[2] * b[3] + a[3] * b[2],
        a[3] * b[3],
    ]
}

/// out += q l, q of degree ≤ 2 and l linear: every cubic in the constraints is a sum
/// of these.
fn add_cubic(out: &mut Poly, q: &Quadratic, l: &Linear) {
    for (i, &cq) in q.iter().enumerate() {
        for (j, &cl) in l.iter().enumerate() {
            out[PRODUCT[10 + i][16 + j]] += cq * cl;
        }
    }
}

fn sub(a: &Quadratic, b: &Quadratic) -> Quadratic {
    std::array::from_fn(|k| a[k] - b[k])
}

/// Matches with fewer than this many have too few equations for E.
pub const MIN_MATCHES: usize = 5;

/// The essential matrices (x0ᵀ E x* = 0, x = K⁻¹(u, v, 1)) of five matches of rays:
/// E = xX + yY + zZ + W on the null space of the five equations, with det E = 0 and
/// 2EEᵀE − tr(EEᵀ)E = 0 — ten cubics, eliminated to an action matrix of x whose real
/// eigenvectors are the solutions. Up to 10, unit norm.
pub fn essentials(desired: &[Vec3; 5], initial: &[Vec3; 5]) -> SmallVec<[Mat3; 10]> {
    let mut found = SmallVec::new();
    // The five equations x0ᵢ ⊗ x*ᵢ in E's entries (row-major).
    let equations: [[f64; 9]; 5] =
        std::array::from_fn(|r| std::array::from_fn(|k| initial[r][k / 3] * desired[r][k % 3]));
    let Some(basis) = null_space(equations) else {
        return found;
    };
    // E's entries as polynomials of degree 1: x X + y Y + z Z + W.
    let e: [[Linear; 3]; 3] =
        std::array::from_fn(|r| std::array::from_fn(|c| basis.map(|b| b[(r, c)])));
    // The ten cubics' coefficients, in MONOMIALS order.
    let mut rows = [[0.0; 20]; 10];
    // det E by its first row's cofactors.
    let q = |(a, b): (usize, usize), (c, d): (usize, usize)| quadratic(&e[a][b], &e[c][d]);
    let minors = [
        sub(&q((1, 1), (2, 2)), &q((1, 2), (2, 1))),
        sub(&q((1, 2), (2, 0)), &q((1, 0), (2, 2))),
        sub(&q((1, 0), (2, 1)), &q((1, 1), (2, 0))),
    ];
    for (minor, l) in minors.iter().zip(&e[0]) {
        add_cubic(&mut rows[0], minor, l);
    }
    // M = EEᵀ − ½ tr(EEᵀ) I (symmetric), then the nine entries of M E, row-major.
    let mut m = [[[0.0; 10]; 3]; 3];
    for i in 0..3 {
        for j in 0..=i {
            let s = (0..3).fold([0.0; 10], |s: Quadratic, k| {
                let p = quadratic(&e[i][k], &e[j][k]);
                std::array::from_fn(|c| s[c] + p[c])
            });
            (m[i][j], m[j][i]) = (s, s);
        }
    }
    let half_trace: Quadratic =
        std::array::from_fn(|c| 0.5 * (m[0][0][c] + m[1][1][c] + m[2][2][c]));
    for (i, row) in m.iter_mut().enumerate() {
        row[i] = sub(&row[i], &half_trace);
    }
    for (ij, out) in rows.iter_mut().skip(1).enumerate() {
        let (i, j) = (ij / 3, ij % 3);
        for k in 0..3 {
            add_cubic(out, &m[i][k], &e[k][j]);
        }
    }
    let mut a = SMatrix::<f64, 10, 20>::from_fn(|r, c| rows[r][c]);
    if !gauss_jordan(&mut a) {
        return found;
    }
    // Multiplication by x on the basis b = [x², xy, xz, y², yz, z², x, y, z, 1]: x b₀..₅
    // are the cubics x³, x²y, x²z, xy², xyz, xz² (rows 0–5, = −B b); the rest are in b.
    let mut action = SMatrix::<f64, 10, 10>::zeros();
    for r in 0..6 {
        for j in 0..10 {
            action[(r, j)] = -a[(r, 10 + j)];
        }
    }
    for (r, j) in [(6, 0), (7, 1), (8, 2), (9, 6)] {
        action[(r, j)] = 1.0;
    }
    let Some(lambdas) = eigenvalues(action) else {
        return found;
    };
    for (lambda, im) in lambdas {
        if im.abs() > 1e-8 * (1.0 + lambda.abs()) {
            continue;
        }
        // The eigenvector with b₉ = 1: (M − λI) v = 0. Rows 6–8 say b₀ = λ b₆, b₁ = λ b₇,
        // b₂ = λ b₈; put in rows 0–5, they leave six equations in u = b₃…b₈.
        let shifted = |r: usize, j: usize| action[(r, j)] - if r == j { lambda } else { 0.0 };
        let lhs = SMatrix::<f64, 6, 6>::from_fn(|r, c| match c {
            0..=2 => shifted(r, c + 3),
            _ => shifted(r, c + 3) + lambda * shifted(r, c - 3),
        });
        let rhs = SMatrix::<f64, 6, 1>::from_fn(|r, _| -action[(r, 9)]);
        let Some(u) = lhs.lu().solve(&rhs) else {
            continue;
        };
        // The tenth row, b₆ = λ (x b₉ = x), checks it.
        if (u[3] - lambda).abs() > 1e-6 * (1.0 + lambda.abs()) {
            continue;
        }
        let (x, y, z) = (u[3], u[4], u[5]);
        let m = basis[0] * x + basis[1] * y + basis[2] * z + basis[3];
        let n = m.norm();
        if n > 0.0 && all_finite(&m) && found.len() < 10 {
            found.push(m / n);
        }
    }
    found
}

/// An orthonormal basis of the null space of five rows in 9 unknowns, as 3 × 3
/// matrices (row-major): the last four columns of Q in the Householder QR of their
/// transpose. `None` where the rows are dependent (a degenerate five).
fn null_space(mut rows: [[f64; 9]; 5]) -> Option<[Mat3; 4]> {
    let scale = rows.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut reflectors = [[0.0; 9]; 5];
    for c in 0..5 {
        // The reflector v (|v|² = 2) that zeroes row c's entries past c, applied to the rest.
        let norm = rows[c][c..].iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm.is_nan() || norm <= 1e-12 * scale {
            return None;
        }
        let alpha = if rows[c][c] > 0.0 { -norm } else { norm };
        let mut v = [0.0; 9];
        v[c..].copy_from_slice(&rows[c][c..]);
        v[c] -= alpha;
        let vn = v[c..].iter().map(|x| x * x).sum::<f64>().sqrt();
        v.iter_mut()
            .for_each(|x| *x *= std::f64::consts::SQRT_2 / vn);
        for row in rows.iter_mut().skip(c + 1) {
            let d: f64 = (c..9).map(|k| row[k] * v[k]).sum();
            (c..9).for_each(|k| row[k] -= d * v[k]);
        }
        reflectors[c] = v;
    }
    // Q eₖ for k = 6, 7, 8, 5 (the reflections applied last to first): E's constant
    // term last, where the solver drops fewer true roots (14 against 55 of 200,000 fives).
    Some(std::array::from_fn(|b| {
        let mut q = [0.0; 9];
        q[5 + (b + 1) % 4] = 1.0;
        for (c, v) in reflectors.iter().enumerate().rev() {
            let d: f64 = (c..9).map(|k| q[k] * v[k]).sum();
            (c..9).for_each(|k| q[k] -= d * v[k]);
        }
        Mat3::from_fn(|r, col| q[3 * r + col])
    }))
}

/// Gauss–Jordan elimination of the first 10 columns with partial pivoting, to [I | B];
/// false where they are singular (a degenerate five).
fn gauss_jordan(a: &mut SMatrix<f64, 10, 20>) -> bool {
    let scale = a.amax().max(f64::MIN_POSITIVE);
    for c in 0..10 {
        let p = (c..10)
            .max_by(|&i, &j| a[(i, c)].abs().total_cmp(&a[(j, c)].abs()))
            .unwrap_or(c);
        if a[(p, c)].abs() <= 1e-12 * scale {
            return false;
        }
        a.swap_rows(c, p);
        let pivot = a[(c, c)];
        for k in 0..20 {
            a[(c, k)] /= pivot;
        }
        for r in (0..10).filter(|&r| r != c) {
            let f = a[(r, c)];
            if f != 0.0 {
                for k in 0..20 {
                    a[(r, k)] -= f * a[(c, k)];
                }
            }
        }
    }
    true
}

/// How many of the matches `on` the pose (X0 = R X* + t) puts in front of both cameras: the depths
/// λ0, λ* of λ0 x0 = λ* R x* + t, in least squares, both positive.
fn in_front((r, t): &(Mat3, Vec3), on: &[usize], desired: &[Vec3], initial: &[Vec3]) -> usize {
    on.iter()
        .map(|&j| (&desired[j], &initial[j]))
        .filter(|(a, b)| {
            let ra = r * *a;
            // [b, −Ra] [λ0, λ*]ᵀ = t by the normal equations.
            let (bb, br, rr) = (b.dot(b), b.dot(&ra), ra.dot(&ra));
            let (bt, rt) = (b.dot(t), ra.dot(t));
            let det = bb * rr - br * br;
            if det.abs() <= 1e-15 * bb * rr {
                return false;
            }
            let l0 = (rr * bt - br * rt) / det;
            let ls = (br * bt - bb * rt) / det;
            l0 > 0.0 && ls > 0.0
        })
        .count()
}

/// The calibrated F (K⁻ᵀ E K⁻¹, unit norm) of ≥ 5 matches: fives of them solved by
/// [`essentials`] (every five up to 8 matches, else [`MAX_FIVES`] drawn; with `start`
/// and [`MATCHES_FOR_START`] matches, [`FIVES_WITH_START`]), each scored as the pose it
/// is refined from (the nearest essential matrix): the candidate that puts the most
/// matches in front (counts within n/20 as equal, and within 1 from 8 matches on: noise
/// turns a few of hundreds, and one of a few), then has the least Sampson error over
/// them (a spread pool of [`SCORE_POOL`] of them at most), refined by
/// [`refine_essential`]; `start` (the 8-point F, with ≥ 8 matches) is refined too, and
/// the better of the two kept. Below [`MATCHES_FOR_START`] matches, where both end with
/// half of the matches or more behind a camera, every candidate is refined. With exactly
/// 5 matches every candidate fits them exactly, and more than one may put them all in
/// front: the second value says how many did (1 when the pose is determined).
pub fn calibrated_fundamental(
    desired: &[Point],
    initial: &[Point],
    k: &Mat3,
    k_inv: &Mat3,
    start: Option<&Mat3>,
) -> Result<(Mat3, usize)> {
    let n = desired.len();
    if n < MIN_MATCHES {
        return Err(GeometryError::invalid(
            "points",
            format!("the five-point essential matrix takes at least 5 matches, got {n}"),
        ));
    }
    let (a, b) = (rays(desired, k_inv), rays(initial, k_inv));
    // (points in front, Sampson cost) of a pixel F over the matches `on`, the larger the
    // better.
    let score_on = |f: &Mat3, on: &[usize]| {
        let cost: f64 = on
            .iter()
            .map(|&j| sampson_residual(f, &desired[j], &initial[j]).powi(2))
            .sum();
        let front = most_in_front(&(k.transpose() * f * k), on, &a, &b);
        (front, if cost.is_finite() { cost } else { f64::MAX })
    };
    // The solver's candidates differ grossly: a spread pool ranks them as all would.
    let all: Vec<usize> = (0..n).collect();
    let pool = spread(n, SCORE_POOL);
    let score = |f: &Mat3| score_on(f, &all);
    let better_by = |slack: usize| {
        move |x: (usize, f64), y: (usize, f64)| {
            x.0 > y.0 + slack || (x.0 + slack >= y.0 && x.1 < y.1)
        }
    };
    // One point of 8 or more may fall behind a camera by noise alone (a point of little
    // parallax: the maximum-likelihood pose has one so in bench/noise.py's 3 + 5 off);
    // fewer fit every candidate nearly exactly, and then only cheirality tells.
    let slack = |m: usize| if m >= 8 { (m / 20).max(1) } else { m / 20 };
    let (better, better_in_pool) = (better_by(slack(n)), better_by(slack(pool.len())));
    let mut best: Option<((usize, f64), Mat3)> = None;
    // With 5 matches: the distinct candidates that put them all in front (up to sign).
    let mut valid: SmallVec<[Mat3; 10]> = SmallVec::new();
    // Below MATCHES_FOR_START matches, every candidate (the fallback's starts).
    let mut every: Vec<Mat3> = Vec::new();
    // With the 8-point start and many matches a few fives are a second opinion; with few,
    // the 8-point F is noise's, and the fives are all there is.
    let budget = if start.is_some() && n >= MATCHES_FOR_START {
        FIVES_WITH_START
    } else {
        MAX_FIVES
    };
    for five in fives(n, budget) {
        for e in essentials(&five.map(|i| a[i]), &five.map(|i| b[i])) {
            let Some(f) = pose_fundamental(&e, k_inv) else {
                continue;
            };
            let s = score_on(&f, &pool);
            let seen = valid
                .iter()
                .any(|v| (v - e).norm().min((v + e).norm()) < 1e-6);
            if n == MIN_MATCHES && s.0 == n && !seen {
                valid.push(e);
            }
            if best.as_ref().is_none_or(|(b, _)| better_in_pool(s, *b)) {
                best = Some((s, f));
            }
            if n < MATCHES_FOR_START {
                every.push(f);
            }
        }
    }
    let refine = |f: &Mat3| {
        let r = refine_essential(f, k, k_inv, desired, initial, F_ITERATIONS).unwrap_or(*f);
        (score(&r), r)
    };
    let keep_better = |found: &mut Option<((usize, f64), Mat3)>, f: &Mat3| {
        let other = refine(f);
        if found.as_ref().is_none_or(|(s, _)| better(other.0, *s)) {
            *found = Some(other);
        }
    };
    let mut found = None;
    for f in best.iter().map(|(_, f)| f).chain(start) {
        keep_better(&mut found, f);
    }
    // With few matches, where those refinements end with most points behind a camera,
    // every candidate is refined (56 fives × 10 at most): noise may leave the pose of
    // least error a basin the best-scored five does not start in (2 points of 8 behind,
    // bench/noise.py's 3 + 5 off at σ = 1 px, refused before).
    if found.as_ref().is_none_or(|((front, _), _)| 2 * front <= n) {
        for f in &every {
            keep_better(&mut found, f);
        }
    }
    in_front_of_most(found.map(|((front, _), f)| (front, f)), n).map(|f| (f, valid.len().max(1)))
}

/// A calibrated pixel F that already fits these matches (the robust loop's, of
/// [`essential_inliers`]) refined on all of them ([`refine_essential`]), without the
/// fives of [`calibrated_fundamental`]: the robust loop chose it among 30. An error, as
/// there, where it puts half of the matches or fewer in front of both cameras.
pub fn refine_calibrated(
    f: &Mat3,
    desired: &[Point],
    initial: &[Point],
    k: &Mat3,
    k_inv: &Mat3,
) -> Result<Mat3> {
    let r = refine_essential(f, k, k_inv, desired, initial, F_ITERATIONS).unwrap_or(*f);
    let on: Vec<usize> = (0..desired.len()).collect();
    let (a, b) = (rays(desired, k_inv), rays(initial, k_inv));
    let front = most_in_front(&(k.transpose() * r * k), &on, &a, &b);
    in_front_of_most(Some((front, r)), desired.len())
}

/// The unit rays K⁻¹(u, v, 1) of pixels.
fn rays(points: &[Point], k_inv: &Mat3) -> Vec<Vec3> {
    let ray = |p: &Point| {
        let r = k_inv * Vec3::new(p.x, p.y, 1.0);
        r / r.norm()
    };
    points.iter().map(ray).collect()
}

/// The most of the matches `on` (rays `desired`, `initial`) one of E's four poses puts
/// in front of both cameras.
fn most_in_front(e: &Mat3, on: &[usize], desired: &[Vec3], initial: &[Vec3]) -> usize {
    essential_poses(e).map_or(0, |p| {
        p.iter()
            .map(|pose| in_front(pose, on, desired, initial))
            .max()
            .unwrap_or(0)
    })
}

/// The F found when it puts more than half of the `n` matches in front of both cameras.
fn in_front_of_most(found: Option<(usize, Mat3)>, n: usize) -> Result<Mat3> {
    match found {
        Some((front, f)) if 2 * front > n => Ok(f),
        _ => Err(GeometryError::degenerate(
            "points",
            "no essential matrix of the matches puts them in front of both cameras: check K \
             and the matches, or give `epipole`",
        )),
    }
}

/// The pixel F (unit norm) of the pose nearest to `e`, the one the refinement starts
/// from: neither an uncalibrated F nor the solver's roots of a near-planar five need be
/// essential, and a candidate is scored as what it will be refined from.
fn pose_fundamental(e: &Mat3, k_inv: &Mat3) -> Option<Mat3> {
    let [(r, t), ..] = essential_poses(e)?;
    let f = k_inv.transpose() * skew(&t) * r * k_inv;
    let norm = f.norm();
    (norm > 0.0 && all_finite(&f)).then(|| f / norm)
}

/// Fives [`essential_inliers`] draws for its start (fewer, by MSAC's stop at the best's
/// share, 8 at least, gave another start and lost a caller's plane point on one of
/// bench/sift.py's two faces).
const ROBUST_FIVES: usize = 30;

/// The most matches [`essential_inliers`] fits and scores its pose on.
const ESSENTIAL_POOL: usize = 1000;

/// Passes of [`essential_inliers`] at most.
const ESSENTIAL_PASSES: usize = 3;

/// The matches a calibrated camera's F holds within `tau` px (Sampson distance), from
/// those an uncalibrated F holds (`mask`): F's 7 degrees of freedom put the epipole
/// anywhere, so mismatches displaced alike (a repeated texture) share one F with a plane,
/// where E's pose must be the plane's too and drops them. The start is the pose of the
/// essential matrix, of fives drawn from the mask, with the least truncated cost
/// Σ min(r², τ²) over it (over [`SCORE_POOL`] of its matches at most; as MSAC scores: the mask's mismatches cannot pull it, where a
/// least-squares fit to them gave 3 px); then refined on its matches
/// ([`refine_essential`]) and masked again, until the mask no longer changes; with the
/// pixel F of that pose. `None` where no essential matrix comes of the mask, or once
/// `deadline` has passed.
pub fn essential_inliers(
    desired: &[Point],
    initial: &[Point],
    mask: &[bool],
    tau: f64,
    (k, k_inv): (&Mat3, &Mat3),
    deadline: Deadline,
) -> Option<(Vec<bool>, Mat3)> {
    // The fits and scores run on a spread pool of the mask's matches: a pose has 5
    // parameters, and a detector's 20,000 would outlive a deadline in one refinement.
    let pool = |mask: &[bool]| -> Vec<usize> {
        let held: Vec<usize> = (0..mask.len()).filter(|&j| mask[j]).collect();
        spread(held.len(), ESSENTIAL_POOL)
            .iter()
            .map(|&q| held[q])
            .collect()
    };
    let of = |s: &[usize]| -> (Vec<Point>, Vec<Point>) {
        s.iter().map(|&j| (desired[j], initial[j])).unzip()
    };
    let held = pool(mask);
    if held.len() < MIN_MATCHES {
        return None;
    }
    // The candidates are scored on fewer: their differences are gross.
    let scored: Vec<usize> = spread(held.len(), SCORE_POOL)
        .iter()
        .map(|&q| held[q])
        .collect();
    // The truncated cost, `None` once it reaches `bound`: such a candidate cannot win.
    let cost = |f: &Mat3, bound: f64| -> Option<f64> {
        let r = |j: usize| sampson_residual(f, &desired[j], &initial[j]);
        let mut sum = 0.0;
        for &j in &scored {
            sum += r(j).powi(2).min(tau * tau);
            if sum >= bound {
                return None;
            }
        }
        Some(sum)
    };
    let ray = |p: &Point| k_inv * Vec3::new(p.x, p.y, 1.0);
    let mut best: Option<(f64, Mat3)> = None;
    for five in fives(held.len(), ROBUST_FIVES) {
        if deadline.passed() {
            return None;
        }
        let a = five.map(|j| ray(&desired[held[j]]));
        let b = five.map(|j| ray(&initial[held[j]]));
        for f in essentials(&a, &b)
            .iter()
            .filter_map(|e| pose_fundamental(e, k_inv))
        {
            let bound = best.as_ref().map_or(f64::INFINITY, |(b, _)| *b);
            if let Some(c) = cost(&f, bound) {
                best = Some((c, f));
            }
        }
    }
    let (_, mut f) = best?;
    let within = |f: &Mat3| -> Vec<bool> {
        let r = |(d, i): (&Point, &Point)| sampson_residual(f, d, i).abs();
        desired.iter().zip(initial).map(|m| r(m) <= tau).collect()
    };
    let mut mask = within(&f);
    for _ in 0..ESSENTIAL_PASSES {
        if deadline.passed() {
            return None;
        }
        let (d, i) = of(&pool(&mask));
        f = refine_essential(&f, k, k_inv, &d, &i, F_ITERATIONS).unwrap_or(f);
        let next = within(&f);
        if next == mask {
            break;
        }
        mask = next;
    }
    Some((mask, f))
}

/// Fives tried at most: every five of 8 matches.
pub const MAX_FIVES: usize = 56;

/// The most matches the candidates of [`calibrated_fundamental`] and
/// [`essential_inliers`] are ranked on.
pub const SCORE_POOL: usize = 200;

/// Fives tried beside the 8-point start, from [`MATCHES_FOR_START`] matches on.
pub const FIVES_WITH_START: usize = 6;

/// The matches from which the 8-point F is a start worth more than [`MAX_FIVES`] fives:
/// with 8 at σ = 1 px it fits their noise (an RMS of 0.01 px), and its E and the 6 fives
/// beside it missed the pose of least error in 2 of 100 scenes of bench/noise.py's
/// 3 + 5 (cost 29 and 16 against 8.5 and 4.2; 80 and 66 px off at s*(0.5)).
pub const MATCHES_FOR_START: usize = 20;

/// The fives of 0..n tried: every one in lexicographic order while there are at most
/// `budget`, else that many drawn (seeded by n, so a request's answer repeats).
fn fives(n: usize, budget: usize) -> Vec<[usize; 5]> {
    let all = combinations(n, budget);
    if all.len() <= budget {
        return all;
    }
    let mut state = 0x9e37_79b9_7f4a_7c15_u64 ^ n as u64;
    let mut next = move |bound: usize| {
        // xorshift64*: cheap, and enough to spread the draws.
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 33) as usize % bound
    };
    (0..budget)
        .map(|_| {
            let mut five = [0usize; 5];
            let mut k = 0;
            while k < 5 {
                let i = next(n);
                if !five[..k].contains(&i) {
                    five[k] = i;
                    k += 1;
                }
            }
            five
        })
        .collect()
}

/// Every 5-subset of 0..n in lexicographic order, none past `budget` + 1.
fn combinations(n: usize, budget: usize) -> Vec<[usize; 5]> {
    let mut out = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            for c in b + 1..n {
                for d in c + 1..n {
                    for e in d + 1..n {
                        if out.len() > budget {
                            return out;
                        }
                        out.push([a, b, c, d, e]);
                    }
                }
            }
        }
    }
    out
}
