//! The eigenvalues of a small real matrix without its Schur vectors: the five-point
//! solver needs only the action matrix's real eigenvalues, and nalgebra's bounded Schur
//! decomposition (`Schur::try_new`) always accumulates Q, which made 60 % of each solve.

use nalgebra::{linalg::Hessenberg, SMatrix};

/// The five-point solver's action matrices.
pub type Mat10 = SMatrix<f64, 10, 10>;

const N: usize = 10;

/// Iterations of the QR algorithm per eigenvalue before giving up.
pub const MAX_ITERATIONS: usize = 30;

/// The eigenvalues (re, im) of `m` by the Francis double-shift QR algorithm on its
/// Hessenberg form (Wilkinson & Reinsch's `hqr`, as in Numerical Recipes §11.6), complex
/// pairs adjacent; `None` where it did not converge within [`MAX_ITERATIONS`] an
/// eigenvalue, or `m` is not finite.
pub fn eigenvalues(m: Mat10) -> Option<[(f64, f64); N]> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let h = Hessenberg::new(m).h();
    let mut a: [[f64; N]; N] = std::array::from_fn(|r| std::array::from_fn(|c| h[(r, c)]));
    let mut out = [(0.0f64, 0.0f64); N];
    let norm: f64 = (0..N)
        .flat_map(|r| (r.saturating_sub(1)..N).map(move |c| (r, c)))
        .map(|(r, c)| a[r][c].abs())
        .sum();
    // The shift accumulated by exceptional shifts.
    let mut t = 0.0f64;
    let mut nn = N as isize - 1;
    while nn >= 0 {
        let mut its = 0;
        loop {
            let n = nn as usize;
            // The last negligible subdiagonal element at or above row n.
            let mut l = n;
            while l >= 1 {
                let s = a[l - 1][l - 1].abs() + a[l][l].abs();
                let s = if s == 0.0 { norm } else { s };
                if a[l][l - 1].abs() + s == s {
                    a[l][l - 1] = 0.0;
                    break;
                }
                l -= 1;
            }
            let mut x = a[n][n];
            if l == n {
                out[n] = (x + t, 0.0);
                nn -= 1;
                break;
            }
            let mut y = a[n - 1][n - 1];
            let mut w = a[n][n - 1] * a[n - 1][n];
            if l == n - 1 {
                // A 2 × 2 block: two real roots or a complex pair.
                let p = 0.5 * (y - x);
                let q = p * p + w;
                let z = q.abs().sqrt();
                x += t;
                if q >= 0.0 {
                    let z = p + z.copysign(p);
                    let second = if z != 0.0 { x - w / z } else { x + z };
                    out[n - 1] = (x + z, 0.0);
                    out[n] = (second, 0.0);
                } else {
                    out[n - 1] = (x + p, -z);
                    out[n] = (x + p, z);
                }
                nn -= 2;
                break;
            }
            if its == MAX_ITERATIONS {
                return None;
            }
            if its == 10 || its == 20 {
                // An exceptional shift, to break a cycle.
                t += x;
                for (i, row) in a.iter_mut().enumerate().take(n + 1) {
                    row[i] -= x;
                }
                let s = a[n][n - 1].abs() + a[n - 1][n - 2].abs();
                x = 0.75 * s;
                y = x;
                w = -0.4375 * s * s;
            }
            its += 1;
            double_shift_step(&mut a, l, n, (x, y, w));
        }
    }
    out.iter()
        .all(|(re, im)| re.is_finite() && im.is_finite())
        .then_some(out)
}

/// One implicit double-shift QR step on the active block l..=n of the Hessenberg `a`,
/// started where two consecutive subdiagonal elements are small; (x, y, w) define the
/// shifts (the trailing 2 × 2 block's x = a[n][n], y = a[n−1][n−1], w = their product
/// of off-diagonals).
fn double_shift_step(a: &mut [[f64; N]; N], l: usize, n: usize, (x, y, w): (f64, f64, f64)) {
    let (mut p, mut q, mut r);
    let mut m = n - 2;
    loop {
        let z = a[m][m];
        let (rr, ss) = (x - z, y - z);
        p = (rr * ss - w) / a[m + 1][m] + a[m][m + 1];
        q = a[m + 1][m + 1] - z - rr - ss;
        r = a[m + 2][m + 1];
        let s = p.abs() + q.abs() + r.abs();
        p /= s;
        q /= s;
        r /= s;
        if m == l {
            break;
        }
        let u = a[m][m - 1].abs() * (q.abs() + r.abs());
        let v = p.abs() * (a[m - 1][m - 1].abs() + z.abs() + a[m + 1][m + 1].abs());
        if u + v == v {
            break;
        }
        m -= 1;
    }
    for i in m + 2..=n {
        a[i][i - 2] = 0.0;
        if i != m + 2 {
            a[i][i - 3] = 0.0;
        }
    }
    for k in m..n {
        let mut scale = 0.0;
        if k != m {
            p = a[k][k - 1];
            q = a[k + 1][k - 1];
            r = if k != n - 1 { a[k + 2][k - 1] } else { 0.0 };
            scale = p.abs() + q.abs() + r.abs();
            if scale != 0.0 {
                p /= scale;
                q /= scale;
                r /= scale;
            }
        }
        let s = (p * p + q * q + r * r).sqrt().copysign(p);
        if s == 0.0 {
            continue;
        }
        if k == m {
            if l != m {
                a[k][k - 1] = -a[k][k - 1];
            }
        } else {
            a[k][k - 1] = -s * scale;
        }
        p += s;
        let (vx, vy, vz) = (p / s, q / s, r / s);
        q /= p;
        r /= p;
        // Three rows at once, by column: an index is clearer than three iterators.
        #[allow(clippy::needless_range_loop)]
        for j in k..=n {
            let mut d = a[k][j] + q * a[k + 1][j];
            if k != n - 1 {
                d += r * a[k + 2][j];
                a[k + 2][j] -= d * vz;
            }
            a[k + 1][j] -= d * vy;
            a[k][j] -= d * vx;
        }
        for row in a.iter_mut().take(n.min(k + 3) + 1).skip(l) {
            let mut d = vx * row[k] + vy * row[k + 1];
            if k != n - 1 {
                d += vz * row[k + 2];
                row[k + 2] -= d * r;
            }
            row[k + 1] -= d * q;
            row[k] -= d;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against nalgebra's Schur decomposition on random matrices, and on a matrix of
    /// known real and complex eigenvalues.
    #[test]
    fn the_eigenvalues_are_the_schur_forms() {
        let mut state = 7u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let sorted = |mut v: Vec<(f64, f64)>| {
            v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
            v
        };
        for _ in 0..500 {
            let m = Mat10::from_fn(|_, _| next());
            let ours = sorted(eigenvalues(m).expect("converges").to_vec());
            let schur = nalgebra::Schur::try_new(m, 1e-14, 1000).expect("converges");
            let theirs = sorted(
                schur
                    .complex_eigenvalues()
                    .iter()
                    .map(|c| (c.re, c.im))
                    .collect(),
            );
            for (a, b) in ours.iter().zip(&theirs) {
                assert!(
                    (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9,
                    "{a:?} {b:?}"
                );
            }
        }
        // Eigenvalues 1…8 and 0.5 ± 2i, hidden by a similarity.
        let mut d = Mat10::zeros();
        for i in 0..8 {
            d[(i, i)] = (i + 1) as f64;
        }
        d[(8, 8)] = 0.5;
        d[(9, 9)] = 0.5;
        d[(8, 9)] = 2.0;
        d[(9, 8)] = -2.0;
        let s = Mat10::from_fn(|r, c| if r == c { 2.0 } else { next() });
        let m = s * d * s.try_inverse().expect("invertible");
        let ours = sorted(eigenvalues(m).expect("converges").to_vec());
        let mut truth: Vec<(f64, f64)> = (1..=8).map(|k| (k as f64, 0.0)).collect();
        truth.extend([(0.5, -2.0), (0.5, 2.0)]);
        for (a, b) in ours.iter().zip(&sorted(truth)) {
            assert!(
                (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9,
                "{a:?} {b:?}"
            );
        }
        assert!(eigenvalues(Mat10::from_element(f64::NAN)).is_none());
    }
}
