//! Non-negative weighted least squares for the noise fits (docs/theory.md, "Variance curves
//! and fits", "Allan variance").
//!
//! With at most a handful of coefficients the exact NNLS solution is found by trying every
//! set of free coefficients: the optimum is the unconstrained least-squares solution on
//! its own support (KKT), so the feasible subset solution of least residual is it. Each
//! subset is solved by Householder QR of the column-scaled, row-weighted design, or by its
//! SVD (nalgebra) where the columns are nearly dependent. A support known to be likely (the
//! reweighted fit's previous step, a related fit's) is tried first and kept when it passes
//! the KKT check, which makes the search unnecessary.

use nalgebra::{DMatrix, DVector};

use crate::error::{check_finite, check_positive, Error, Result};
use crate::scale::{exponent, ldexp};

/// A fitted coefficient vector with its covariance.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    pub coef: Vec<f64>,
    /// Row-major `p x p` covariance of the coefficients.
    pub cov: Vec<f64>,
    /// Weighted residual sum of squares and its degrees of freedom (rows - free coefficients).
    pub chi2: f64,
    pub dof: usize,
}

/// Largest number of coefficients (2^p subsets are tried).
const MAX_COEF: usize = 8;

/// `min || (X c - y) / sigma ||^2` subject to `c >= 0`, exactly. `design` holds one row per
/// point. The covariance is that of the weighted least squares on the full design at the
/// solution, `(X' W X)^-1` (pseudo-inverse if singular), scaled by `chi2 / dof` unless
/// `absolute_sigma` (then `sigma` are true standard deviations).
pub fn nnls(design: &[Vec<f64>], y: &[f64], sigma: &[f64], absolute_sigma: bool) -> Result<Fit> {
    check_shapes(design, y, sigma)?;
    check_positive("sigma", sigma)?;
    let unit = UnitScale::of(design, y);
    let sigma: Vec<f64> = sigma.iter().map(|&s| ldexp(s, -unit.y_exp)).collect();
    let fit = nnls_unit(&unit.design, &unit.y, &sigma, absolute_sigma, None)?;
    unit.restore(fit)
}

/// A fit problem at unit scale: every design column and the values divided by the power of
/// two of their largest magnitude (exact), so the solution is the same for any unit of the
/// data (docs/theory.md, "Scale"); `restore` puts the scale back on the coefficients.
pub(crate) struct UnitScale {
    pub(crate) design: Vec<Vec<f64>>,
    pub(crate) y: Vec<f64>,
    pub(crate) col_exp: Vec<i32>,
    pub(crate) y_exp: i32,
}

impl UnitScale {
    pub(crate) fn of(design: &[Vec<f64>], y: &[f64]) -> Self {
        let p = design.first().map_or(0, Vec::len);
        let col_exp: Vec<i32> = (0..p)
            .map(|j| exponent(design.iter().fold(0.0, |m: f64, r| m.max(r[j].abs()))))
            .collect();
        let y_exp = exponent(y.iter().fold(0.0, |m: f64, v| m.max(v.abs())));
        UnitScale {
            design: design
                .iter()
                .map(|r| {
                    r.iter()
                        .zip(&col_exp)
                        .map(|(&x, &e)| ldexp(x, -e))
                        .collect()
                })
                .collect(),
            y: y.iter().map(|&v| ldexp(v, -y_exp)).collect(),
            col_exp,
            y_exp,
        }
    }

    fn restore(&self, mut fit: Fit) -> Result<Fit> {
        let p = self.col_exp.len();
        for (j, c) in fit.coef.iter_mut().enumerate() {
            *c = ldexp(*c, self.y_exp - self.col_exp[j]);
        }
        for i in 0..p {
            for j in 0..p {
                let e = 2 * self.y_exp - self.col_exp[i] - self.col_exp[j];
                fit.cov[i * p + j] = ldexp(fit.cov[i * p + j], e);
            }
        }
        if fit.coef.iter().chain(&fit.cov).any(|v| !v.is_finite()) {
            return Err(Error::invalid(
                "variance",
                "a fitted coefficient overflows the float range",
            ));
        }
        Ok(fit)
    }
}

/// Rows, coefficients and lengths of a fit problem, and finite values.
fn check_shapes(design: &[Vec<f64>], y: &[f64], sigma: &[f64]) -> Result<()> {
    let rows = design.len();
    let p = design.first().map_or(0, Vec::len);
    if p == 0 || p > MAX_COEF {
        return Err(Error::invalid(
            "design",
            format!("needs 1..={MAX_COEF} coefficients, got {p}"),
        ));
    }
    if rows < p {
        return Err(Error::invalid(
            "variance",
            format!("{rows} point(s) cannot determine {p} coefficients"),
        ));
    }
    if y.len() != rows || sigma.len() != rows || design.iter().any(|r| r.len() != p) {
        return Err(Error::invalid(
            "variance",
            "design, values and weights differ in length",
        ));
    }
    check_finite("variance", y)?;
    for row in design {
        check_finite("T", row)?;
    }
    Ok(())
}

/// Below this smallest `|R_ii|` of the QR factors of a subset's unit-norm columns, the
/// subset is solved by the SVD instead.
const QR_MIN_PIVOT: f64 = 1e-6;

/// The least-squares solution of `sub x = b` (`sub`'s columns at unit norm): by Householder
/// QR where the columns are clearly independent (every `|R_ii| >= QR_MIN_PIVOT`, so that
/// no singular value is near the SVD's cut), else by the SVD with singular values below
/// 1e-13 taken as 0. The same solution either way where both apply (to rounding), the QR a
/// few times cheaper on these small problems.
fn least_squares(sub: DMatrix<f64>, b: &DVector<f64>) -> Option<DVector<f64>> {
    let cols = sub.ncols();
    if sub.nrows() >= cols {
        let qr = sub.clone().qr();
        let r = qr.r();
        if (0..cols).all(|i| r[(i, i)].abs() >= QR_MIN_PIVOT) {
            let qtb = qr.q().transpose() * b;
            if let Some(x) = r.solve_upper_triangular(&qtb) {
                return Some(x);
            }
        }
    }
    sub.svd(true, true).solve(b, 1e-13).ok()
}

/// `nnls` on a problem already at unit scale.
fn nnls_unit(
    design: &[Vec<f64>],
    y: &[f64],
    sigma: &[f64],
    absolute_sigma: bool,
    support: Option<&[bool]>,
) -> Result<Fit> {
    nnls_solve(design, y, sigma, support)?.fit(absolute_sigma)
}

/// An NNLS solution with what its covariance is made from: the weighted design `a` and its
/// column norms (a reweighted fit takes the covariance of its last step only).
struct Solution {
    coef: Vec<f64>,
    chi2: f64,
    a: DMatrix<f64>,
    norms: Vec<f64>,
}

impl Solution {
    /// The fit with the covariance of the weighted least squares on the full design at the
    /// solution, scaled by `chi2 / dof` unless `absolute_sigma`.
    fn fit(self, absolute_sigma: bool) -> Result<Fit> {
        let Solution {
            coef,
            chi2,
            a,
            norms,
        } = self;
        let (rows, p) = a.shape();
        let free = coef.iter().filter(|&&c| c > 0.0).count();
        let dof = rows - free;
        // covariance of the full design, in scaled columns then back
        let scaled = DMatrix::from_fn(rows, p, |i, j| {
            if norms[j] > 0.0 {
                a[(i, j)] / norms[j]
            } else {
                0.0
            }
        });
        let info = scaled.transpose() * &scaled;
        let inv = info
            .clone()
            .try_inverse()
            .or_else(|| info.pseudo_inverse(1e-13).ok())
            .ok_or_else(|| Error::invalid("design", "singular design"))?;
        let scale = if absolute_sigma || dof == 0 {
            1.0
        } else {
            chi2 / dof as f64
        };
        let mut cov = vec![0.0; p * p];
        for i in 0..p {
            for j in 0..p {
                if norms[i] > 0.0 && norms[j] > 0.0 {
                    cov[i * p + j] = inv[(i, j)] / (norms[i] * norms[j]) * scale;
                }
            }
        }
        Ok(Fit {
            coef,
            cov,
            chi2,
            dof,
        })
    }
}

/// The exact NNLS solution at unit scale (`support`: one to try first), without its
/// covariance.
fn nnls_solve(
    design: &[Vec<f64>],
    y: &[f64],
    sigma: &[f64],
    support: Option<&[bool]>,
) -> Result<Solution> {
    let (rows, p) = (design.len(), design.first().map_or(0, Vec::len));
    let a = DMatrix::from_fn(rows, p, |i, j| design[i][j] / sigma[i]);
    let b = DVector::from_fn(rows, |i, _| y[i] / sigma[i]);
    if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
        return Err(Error::invalid(
            "variance",
            "the values span too many decades to be weighted by their relative errors in floats",
        ));
    }
    let norms: Vec<f64> = (0..p).map(|j| a.column(j).norm()).collect();
    let mut best: Option<(Vec<f64>, f64)> = None;
    // A support to try first (the previous step's of a reweighted fit): when its
    // least-squares solution is non-negative and no left-out coefficient could lower the
    // residual (the Karush-Kuhn-Tucker conditions, with the columns at unit norm), it is the
    // convex problem's minimum, which the search over every support below would find.
    if let Some(support) = support.filter(|s| s.len() == p) {
        let free: Vec<usize> = (0..p).filter(|&j| support[j] && norms[j] > 0.0).collect();
        let mut c = vec![0.0; p];
        let solved = free.is_empty() || {
            let sub = DMatrix::from_fn(rows, free.len(), |i, k| a[(i, free[k])] / norms[free[k]]);
            match least_squares(sub, &b) {
                Some(x) if x.iter().all(|v| v.is_finite() && *v > 0.0) => {
                    for (k, &j) in free.iter().enumerate() {
                        c[j] = x[k] / norms[j];
                    }
                    true
                }
                _ => false,
            }
        };
        if solved {
            let r = &b - &a * DVector::from_column_slice(&c);
            let tol = 1e-12 * b.norm();
            let optimal = (0..p).all(|j| {
                free.contains(&j) || norms[j] == 0.0 || a.column(j).dot(&r) / norms[j] <= tol
            });
            if optimal {
                best = Some((c, r.norm_squared()));
            }
        }
    }
    let masks = if best.is_some() { 0 } else { 1u32 << p };
    for mask in 0..masks {
        let free: Vec<usize> = (0..p)
            .filter(|&j| mask & (1 << j) != 0 && norms[j] > 0.0)
            .collect();
        if free.len() != mask.count_ones() as usize {
            continue;
        }
        let mut c = vec![0.0; p];
        if !free.is_empty() {
            let sub = DMatrix::from_fn(rows, free.len(), |i, k| a[(i, free[k])] / norms[free[k]]);
            let Some(x) = least_squares(sub, &b) else {
                continue;
            };
            if x.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
                continue;
            }
            for (k, &j) in free.iter().enumerate() {
                c[j] = x[k] / norms[j];
            }
        }
        let r = &a * DVector::from_column_slice(&c) - &b;
        let rss = r.norm_squared();
        // fewer free coefficients win near-ties (the support is then the smaller one)
        if best
            .as_ref()
            .is_none_or(|(_, v)| rss < v * (1.0 - 1e-12) - 1e-300)
        {
            best = Some((c, rss));
        }
    }
    let (coef, chi2) =
        best.ok_or_else(|| Error::invalid("variance", "no non-negative solution"))?;
    Ok(Solution {
        coef,
        chi2,
        a,
        norms,
    })
}

/// Fits `variance_i = sum_j c_j design_ij`, `c >= 0`, to sample variances, weighted by
/// their relative standard error: `sigma_i = v_i sqrt(2 / (K_i - 1))` with `K_i` segments
/// (absolute), or `sigma_i = v_i` without (relative, covariance scaled by chi2/dof). The
/// weights use the fitted `v_i` (iteratively reweighted, from the observed values), so
/// that low scatter points do not pull the fit down.
pub fn fit_variances(
    design: &[Vec<f64>],
    variance: &[f64],
    segments: Option<&[f64]>,
) -> Result<Fit> {
    fit_variances_hinted(design, variance, segments, None)
}

/// `fit_variances` with a support (the free coefficients) to try first on its first step,
/// e.g. that of a related fit: the same result (a wrong one fails the optimality check and
/// every support is searched, as without one), fewer solves when it is right.
pub fn fit_variances_hinted(
    design: &[Vec<f64>],
    variance: &[f64],
    segments: Option<&[f64]>,
    support: Option<&[bool]>,
) -> Result<Fit> {
    check_positive("variance", variance)?;
    check_shapes(design, variance, variance)?;
    if let Some(k) = segments {
        if k.len() != variance.len() {
            return Err(Error::invalid("segments", "needs one count per variance"));
        }
        check_finite("segments", k)?;
        if let Some(bad) = k.iter().find(|&&k| k < 2.0) {
            return Err(Error::invalid(
                "segments",
                format!("must be >= 2, got {bad}"),
            ));
        }
    }
    let unit = UnitScale::of(design, variance);
    let fit = fit_variances_unit(&unit.design, &unit.y, segments, support)?;
    unit.restore(fit)
}

/// `fit_variances_hinted` on a problem already at unit scale.
fn fit_variances_unit(
    design: &[Vec<f64>],
    variance: &[f64],
    segments: Option<&[f64]>,
    first_support: Option<&[bool]>,
) -> Result<Fit> {
    let rel = |i: usize| segments.map_or(1.0, |k| (2.0 / (k[i] - 1.0)).sqrt());
    let mut model: Vec<f64> = variance.to_vec();
    // (each step's covariance is not needed: the last step's is taken at the end)
    let mut fit: Option<Solution> = None;
    for _ in 0..50 {
        let sigma: Vec<f64> = (0..variance.len())
            .map(|i| model[i].max(1e-3 * variance[i]) * rel(i))
            .collect();
        let support: Option<Vec<bool>> = match &fit {
            Some(f) => Some(f.coef.iter().map(|&c| c > 0.0).collect()),
            None => first_support.map(<[bool]>::to_vec),
        };
        let next = nnls_solve(design, variance, &sigma, support.as_deref())?;
        let new_model: Vec<f64> = design
            .iter()
            .map(|row| row.iter().zip(&next.coef).map(|(x, c)| x * c).sum())
            .collect();
        let converged = fit.as_ref().is_some_and(|f: &Solution| {
            f.coef
                .iter()
                .zip(&next.coef)
                .all(|(a, b)| (a - b).abs() <= 1e-12 * a.abs().max(b.abs()) + 1e-300)
        });
        model = new_model;
        fit = Some(next);
        if converged {
            break;
        }
    }
    fit.ok_or_else(|| Error::invalid("variance", "fit failed"))?
        .fit(segments.is_some())
}

/// Eq 5's design: columns `(1, 1/T, 2/T^2)` for `(b2, sigma_r2, sigma_q2)`.
pub fn eq5_design(t: &[f64]) -> Result<Vec<Vec<f64>>> {
    check_positive("T", t)?;
    Ok(t.iter()
        .map(|&t| vec![1.0, 1.0 / t, 2.0 / (t * t)])
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform numbers in [0, 1) from a seeded linear congruential stream (reproducible
    /// test problems).
    fn uniform(seed: u64) -> impl FnMut() -> f64 {
        let mut state = seed;
        move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// The QR solve of clearly independent columns is the SVD's least-squares solution (to
    /// rounding), and dependent columns go to the SVD (its minimum-norm solution).
    #[test]
    fn least_squares_by_qr_equals_the_svd() {
        let mut u = uniform(11);
        for case in 0..100 {
            let (rows, cols) = (4 + case % 20, 1 + case % 4);
            let mut a = DMatrix::from_fn(rows, cols, |i, j| {
                (1.0 + i as f64).powi(-(j as i32)) + 0.1 * u()
            });
            if case % 5 == 4 && cols >= 2 {
                // a column the sum of two others (rank deficient): the SVD's
                let c = a.column(0) + a.column(1);
                a.set_column(cols - 1, &c);
            }
            for mut c in a.column_iter_mut() {
                let norm = c.norm();
                c /= norm;
            }
            let b = DVector::from_fn(rows, |_, _| u() - 0.5);
            let got = least_squares(a.clone(), &b).unwrap();
            let want = a.clone().svd(true, true).solve(&b, 1e-13).unwrap();
            for (x, y) in got.iter().zip(want.iter()) {
                assert!(
                    (x - y).abs() <= 1e-9 * y.abs().max(1.0),
                    "case {case}: {x} vs {y}"
                );
            }
        }
    }

    /// `fit_variances_hinted` gives `fit_variances`' fit whatever the hint.
    #[test]
    fn a_hinted_fit_is_the_fit() {
        let t: Vec<f64> = (0..20).map(|i| 1.0 + i as f64).collect();
        let design = eq5_design(&t).unwrap();
        for truth in [
            [1.0, 2.0, 0.5],
            [0.0, 2.0, 0.5],
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 3.0],
        ] {
            let v: Vec<f64> = design
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    let model: f64 = r.iter().zip(&truth).map(|(a, c)| a * c).sum();
                    model * (1.0 + 0.05 * ((i * 7 % 5) as f64 - 2.0)) + 1e-6
                })
                .collect();
            let k = vec![30.0; v.len()];
            let plain = fit_variances(&design, &v, Some(&k)).unwrap();
            for mask in 0u32..8 {
                let hint: Vec<bool> = (0..3).map(|j| mask & (1 << j) != 0).collect();
                let got = fit_variances_hinted(&design, &v, Some(&k), Some(&hint)).unwrap();
                for (a, b) in got.coef.iter().zip(&plain.coef) {
                    assert!(
                        (a - b).abs() <= 1e-9 * b.abs().max(1e-12),
                        "{truth:?} {hint:?}: {a} vs {b}"
                    );
                }
            }
        }
    }

    /// A support tried first, right or wrong, gives the minimum the search over every
    /// support gives (a wrong one fails its optimality check and the search runs).
    #[test]
    fn a_hinted_support_gives_the_full_search_minimum() {
        let mut u = uniform(3);
        for case in 0..200 {
            let (rows, p) = (6 + case % 9, 1 + case % 5);
            let design: Vec<Vec<f64>> = (0..rows)
                .map(|i| {
                    (0..p)
                        .map(|j| (1.0 + i as f64).powi(-j) * (0.5 + u()))
                        .collect()
                })
                .collect();
            // some true coefficients zero, so that supports differ
            let truth: Vec<f64> = (0..p).map(|_| if u() < 0.4 { 0.0 } else { u() }).collect();
            let y: Vec<f64> = design
                .iter()
                .map(|r| {
                    r.iter().zip(&truth).map(|(a, c)| a * c).sum::<f64>() * (0.8 + 0.4 * u()) + 1e-3
                })
                .collect();
            let sigma: Vec<f64> = y.iter().map(|v| v * (0.5 + u())).collect();
            let full = nnls_unit(&design, &y, &sigma, true, None).unwrap();
            for mask in 0u32..(1 << p) {
                let hint: Vec<bool> = (0..p).map(|j| mask & (1 << j) != 0).collect();
                let got = nnls_unit(&design, &y, &sigma, true, Some(&hint)).unwrap();
                for (a, b) in got.coef.iter().zip(&full.coef) {
                    assert!(
                        (a - b).abs() <= 1e-9 * b.abs().max(1e-12),
                        "case {case}: {a} vs {b}"
                    );
                }
                assert!((got.chi2 - full.chi2).abs() <= 1e-9 * full.chi2.max(1e-300));
            }
        }
    }

    #[test]
    fn recovers_an_exact_curve() {
        let t: Vec<f64> = (1..30).map(|i| 0.02 * i as f64).collect();
        let truth = [2.1e-8, 1.7e-8, 4.55e-10];
        let design = eq5_design(&t).unwrap();
        let v: Vec<f64> = design
            .iter()
            .map(|r| r.iter().zip(&truth).map(|(a, b)| a * b).sum())
            .collect();
        for seg in [None, Some(vec![50.0; v.len()])] {
            let f = fit_variances(&design, &v, seg.as_deref()).unwrap();
            for (c, want) in f.coef.iter().zip(&truth) {
                assert!((c - want).abs() < 1e-9 * want, "{c} vs {want}");
            }
        }
    }

    #[test]
    fn stays_non_negative() {
        // data that an unconstrained fit would explain with a negative b2
        let t: Vec<f64> = (1..20).map(|i| 0.05 * i as f64).collect();
        let v: Vec<f64> = t
            .iter()
            .map(|t| 1e-8 / t + 1e-10 / (t * t) - 3e-9)
            .map(|v: f64| v.max(1e-12))
            .collect();
        let f = fit_variances(&eq5_design(&t).unwrap(), &v, None).unwrap();
        assert!(f.coef.iter().all(|&c| c >= 0.0));
        assert_eq!(f.coef[0], 0.0);
    }

    #[test]
    fn bad_input() {
        let design = eq5_design(&[1.0, 2.0]).unwrap();
        assert_eq!(
            fit_variances(&design, &[1.0, 2.0], None).unwrap_err().arg(),
            "variance"
        );
        let design = eq5_design(&[1.0, 2.0, 3.0]).unwrap();
        assert_eq!(
            fit_variances(&design, &[1.0, -2.0, 1.0], None)
                .unwrap_err()
                .arg(),
            "variance"
        );
        assert_eq!(
            fit_variances(&design, &[1.0, 2.0, 1.0], Some(&[1.0, 5.0, 5.0]))
                .unwrap_err()
                .arg(),
            "segments"
        );
        assert_eq!(eq5_design(&[1.0, 0.0]).unwrap_err().arg(), "T");
    }
}
