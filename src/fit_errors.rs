//! The noise fits of a variance curve at unit scale and their errors from the exact
//! covariance of the curve's points (docs/theory.md, "Errors of the noise fits", "Scale").
//!
//! A fit is solved with every column and the values divided by the power of two of their
//! largest magnitude (exact), so that its result is the same in any unit; its covariance
//! is the sandwich of the weighted fit, `A^-1 X' W C W X A^-1` (`A = X' W X`, `W` the
//! weights the fit ended with, `C` the points' covariance), or that of independent points.
//! `curve_fits` takes a curve's two fits (eq 5 and the exact design) and the covariance
//! they share in one call.

use nalgebra::DMatrix;

use crate::curve::CurveMethod;
use crate::error::{check_finite, Cancel, Error, Result};
use crate::fit::fit_variances_hinted;
use crate::scale::{exponent, ldexp};
use crate::theory::Noise;

/// numpy's `maximum`: NaN wins (`f64::max` would drop it, and so hide a failed fit).
pub(crate) fn maximum(x: f64, floor: f64) -> f64 {
    if x.is_nan() || x >= floor {
        x
    } else {
        floor
    }
}

/// One weighted non-negative solve at unit scale: the columns and the values divided by
/// their powers of two (`col_exp`, `v_exp`), the coefficients and their covariance at that
/// scale.
#[derive(Debug, Clone)]
pub struct Solved {
    pub xs: Vec<Vec<f64>>,
    pub vs: Vec<f64>,
    pub col_exp: Vec<i32>,
    pub v_exp: i32,
    pub coef: Vec<f64>,
    pub cov: Vec<f64>,
}

/// `fit_variances` of `v` on `design` (rows of `p` columns) at unit scale.
pub fn unit_solve(design: &[Vec<f64>], v: &[f64], segments: Option<&[f64]>) -> Result<Solved> {
    unit_solve_hinted(design, v, segments, None)
}

/// `unit_solve` with a support to try first (`fit_variances_hinted`: the same result).
fn unit_solve_hinted(
    design: &[Vec<f64>],
    v: &[f64],
    segments: Option<&[f64]>,
    support: Option<&[bool]>,
) -> Result<Solved> {
    let unit = crate::fit::UnitScale::of(design, v);
    let fit = fit_variances_hinted(&unit.design, &unit.y, segments, support)?;
    Ok(Solved {
        xs: unit.design,
        vs: unit.y,
        col_exp: unit.col_exp,
        v_exp: unit.y_exp,
        coef: fit.coef,
        cov: fit.cov,
    })
}

/// A fit in the data's units: coefficients (`>= 0`), standard errors and their covariance
/// (row-major; None where it leaves the float range, over or under).
#[derive(Debug, Clone, PartialEq)]
pub struct Fitted {
    pub coef: Vec<f64>,
    pub stderr: Vec<f64>,
    pub cov: Option<Vec<f64>>,
}

/// The points' covariance given to `unit_fit`: in the values' unit squared, or already at
/// their unit scale (divided by `2^(2 v_exp)`, as `curve_fits` computes it).
#[derive(Debug, Clone, Copy)]
pub enum PointsCov<'a> {
    Data(&'a [f64]),
    Unit(&'a [f64]),
}

/// The fit `solved` in the data's units, its covariance the sandwich of `points_cov` when
/// given (else that of independent points, the solve's). `extra_powers`: binary exponents
/// the caller already took out of the columns.
pub fn unit_fit(
    solved: &Solved,
    segments: Option<&[f64]>,
    extra_powers: &[i32],
    points_cov: Option<PointsCov<'_>>,
) -> Result<Fitted> {
    let p = solved.coef.len();
    let k = solved.vs.len();
    let unit = match points_cov {
        None => solved.cov.clone(),
        Some(PointsCov::Data(c) | PointsCov::Unit(c)) if c.len() != k * k => {
            return Err(Error::invalid(
                "points_cov",
                format!("must have shape ({k}, {k}), got {} values", c.len()),
            ))
        }
        Some(PointsCov::Unit(c)) => {
            check_finite("points_cov", c)?;
            sandwich(&solved.xs, &solved.vs, segments, &solved.coef, c)
        }
        Some(PointsCov::Data(c)) => {
            check_finite("points_cov", c)?;
            let scaled: Vec<f64> = c.iter().map(|&x| ldexp(x, -2 * solved.v_exp)).collect();
            sandwich(&solved.xs, &solved.vs, segments, &solved.coef, &scaled)
        }
    };
    let powers: Vec<i32> = (0..p)
        .map(|i| solved.v_exp - solved.col_exp[i] + extra_powers.get(i).copied().unwrap_or(0))
        .collect();
    let stderr: Vec<f64> = (0..p)
        .map(|i| ldexp(maximum(unit[i * p + i], 0.0).sqrt(), powers[i]))
        .collect();
    let coef: Vec<f64> = (0..p)
        .map(|i| ldexp(maximum(solved.coef[i], 0.0), powers[i]))
        .collect();
    let cov: Vec<f64> = (0..p * p)
        .map(|ij| ldexp(unit[ij], powers[ij / p] + powers[ij % p]))
        .collect();
    if !coef.iter().chain(&stderr).all(|v| v.is_finite()) {
        return Err(Error::invalid(
            "variance",
            "a fitted coefficient overflows the float range",
        ));
    }
    // a covariance whose terms underflow to 0 (or below the normal range) would claim exact
    // coefficients: None instead, the standard errors kept
    let kept = cov.iter().all(|v| v.is_finite())
        && !unit
            .iter()
            .zip(&cov)
            .any(|(&u, &c)| u != 0.0 && c.abs() < f64::MIN_POSITIVE);
    Ok(Fitted {
        coef,
        stderr,
        cov: kept.then_some(cov),
    })
}

/// numpy's `pinv` of a small square matrix: singular values at most `1e-15` of the largest
/// are taken as 0.
fn pinv(a: DMatrix<f64>) -> DMatrix<f64> {
    let (rows, cols) = a.shape();
    let svd = a.svd(true, true);
    let top = svd.singular_values.iter().fold(0.0f64, |m, &s| m.max(s));
    svd.pseudo_inverse(1e-15 * top)
        .unwrap_or_else(|_| DMatrix::from_element(cols, rows, f64::NAN))
}

/// `A^-1 X' W C W X A^-1` at unit scale (row-major `p x p`), `W` the weights the fit ended
/// with: each point's relative standard error `sqrt(2 / (K - 1))` times its fitted value
/// (at least 1e-3 of its observed one), as `fit_variances` weighs them. The coefficients
/// the fit left free get the sandwich of the fit on their own columns (a coefficient held
/// at its bound 0 does not vary with the data there); one at its bound gets that of the
/// full design, for its upper limit.
pub fn sandwich(
    x: &[Vec<f64>],
    v: &[f64],
    segments: Option<&[f64]>,
    coef: &[f64],
    points_cov: &[f64],
) -> Vec<f64> {
    let (k, p) = (x.len(), coef.len());
    let sigma: Vec<f64> = (0..k)
        .map(|i| {
            let model: f64 = x[i]
                .iter()
                .zip(coef)
                .map(|(a, &c)| a * maximum(c, 0.0))
                .sum();
            let rel = segments.map_or(1.0, |s| (2.0 / (s[i] - 1.0)).sqrt());
            maximum(model, 1e-3 * v[i]) * rel
        })
        .collect();
    let c = DMatrix::from_row_slice(k, k, points_cov);
    let on = |cols: &[usize]| -> DMatrix<f64> {
        let xc = DMatrix::from_fn(k, cols.len(), |i, j| x[i][cols[j]]);
        let xw = DMatrix::from_fn(k, cols.len(), |i, j| x[i][cols[j]] / (sigma[i] * sigma[i]));
        let a_inv = pinv(xc.transpose() * &xw);
        let out = &a_inv * (xw.transpose() * &c * &xw) * &a_inv;
        (&out + out.transpose()) * 0.5
    };
    let all: Vec<usize> = (0..p).collect();
    let full = on(&all);
    let free: Vec<usize> = (0..p).filter(|&i| coef[i] > 0.0).collect();
    let mut out = vec![0.0; p * p];
    if free.is_empty() || free.len() == p {
        for i in 0..p {
            for j in 0..p {
                out[i * p + j] = full[(i, j)];
            }
        }
        return out;
    }
    for i in 0..p {
        out[i * p + i] = full[(i, i)];
    }
    let sub = on(&free);
    for (a, &i) in free.iter().enumerate() {
        for (b, &j) in free.iter().enumerate() {
            out[i * p + j] = sub[(a, b)];
        }
    }
    out
}

/// A variance curve's points, as `curve::variance_curve` gives them.
#[derive(Debug, Clone, Copy)]
pub struct CurvePoints<'a> {
    pub t: &'a [f64],
    pub variance: &'a [f64],
    pub segments: &'a [f64],
    pub design_a: &'a [f64],
    pub design_b: &'a [f64],
}

/// A curve's two fits with their errors from the exact covariance of its points: eq 5
/// (`(b2, sigma_r2, sigma_q2)` on `(1, 1/T, 2/T^2)`) and the exact design (`(1, a, b)`).
/// The covariance is computed once, under the exact design's fit (the physical noise),
/// at the values' unit scale, its bias correlated over `bias_time` times the longest
/// segment time.
pub fn curve_fits(
    tau: &[f64],
    n_values: &[usize],
    method: &CurveMethod,
    points: &CurvePoints<'_>,
    bias_time: f64,
    cancel: &Cancel,
) -> Result<[Fitted; 2]> {
    let k = points.variance.len();
    if [points.t, points.segments, points.design_a, points.design_b]
        .iter()
        .any(|c| c.len() != k)
        || n_values.len() != k
    {
        return Err(Error::invalid(
            "curve",
            "T, variance, segments, design_a, design_b and n must have one value per point",
        ));
    }
    let segments = Some(points.segments);
    let exact_design: Vec<Vec<f64>> = (0..k)
        .map(|i| vec![1.0, points.design_a[i], points.design_b[i]])
        .collect();
    let solved = unit_solve(&exact_design, points.variance, segments)?;
    let physical = unit_fit(&solved, segments, &[0, 0, 0], None)?;
    // the noise at the values' unit scale (the covariance is quadratic in it)
    let scaled: Vec<f64> = physical
        .coef
        .iter()
        .map(|&c| ldexp(c, -solved.v_exp))
        .collect();
    let noise = Noise::new(scaled[0], scaled[1], scaled[2])?;
    let t_max = crate::lanes::max_of(points.t);
    let corr_time = (noise.b2 > 0.0).then_some(bias_time * t_max);
    let cov = crate::curve_cov::curve_covariance(tau, n_values, method, &noise, corr_time, cancel)?;
    // eq 5 with T at unit scale (a power of two, exact), so that 1/T^2 cannot overflow
    let et = exponent(t_max);
    let eq5_design: Vec<Vec<f64>> = points
        .t
        .iter()
        .map(|&t| {
            let ts = ldexp(t, -et);
            vec![1.0, 1.0 / ts, 2.0 / (ts * ts)]
        })
        .collect();
    if eq5_design.iter().flatten().any(|v| !v.is_finite()) {
        return Err(Error::invalid("T", "too wide a range for 1/T^2 in floats"));
    }
    // (eq 5's columns are the exact design's terms in turn: its support tried first)
    let support: Vec<bool> = solved.coef.iter().map(|&c| c > 0.0).collect();
    let table = unit_fit(
        &unit_solve_hinted(&eq5_design, points.variance, segments, Some(&support))?,
        segments,
        &[0, et, 2 * et],
        Some(PointsCov::Unit(&cov)),
    )?;
    let exact = unit_fit(&solved, segments, &[0, 0, 0], Some(PointsCov::Unit(&cov)))?;
    Ok([table, exact])
}
