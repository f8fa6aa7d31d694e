//! The IEEE Std 952 fit of an Allan variance (docs/theory.md, "Allan variance"): the EDF-
//! and model-weighted non-negative fit of the squared coefficients, its covariance the
//! sandwich of the points' correlation (they come from one series), the mixed white PM +
//! white FM EDF where quantisation and angle random walk make the model, and the terms at
//! their bound dropped until none is left there. The caller brings the columns (at unit
//! scale) and reads the resolved terms from the result.

use nalgebra::DMatrix;

use crate::error::{Error, Result};
use crate::fit::fit_variances_hinted;
use crate::fit_errors::maximum;
use crate::stability::edf_white_pm_fm;

/// The correlation of Allan variances of one series by noise type (alpha) at 0..=5 octaves
/// apart (1 at 0), the last ratio continuing beyond 5 octaves.
#[derive(Debug, Clone)]
pub struct OctaveCorrelation {
    pub alphas: Vec<i32>,
    pub rows: Vec<[f64; 6]>,
}

impl OctaveCorrelation {
    /// The correlation at `d >= 0` octaves for noise type `alpha`: numpy's `interp` over the
    /// table within 5 octaves, the last ratio's powers beyond.
    fn at(&self, alpha: i32, d: f64) -> Result<f64> {
        let row = self
            .alphas
            .iter()
            .position(|&a| a == alpha)
            .map(|i| &self.rows[i])
            .ok_or_else(|| {
                Error::invalid("alpha", format!("no correlation for noise type {alpha}"))
            })?;
        if d > 5.0 {
            return Ok(row[5] * (row[5] / row[4]).powf(d - 5.0));
        }
        if d.is_nan() {
            return Ok(f64::NAN);
        }
        if d >= 5.0 {
            return Ok(row[5]);
        }
        let j = d.floor() as usize;
        let slope = row[j + 1] - row[j];
        Ok(slope * (d - j as f64) + row[j])
    }
}

/// The correlation matrix (row-major) of the Allan variances at `taus` of noise types
/// `alphas`: the geometric mean of the two points' types' correlation at their distance in
/// octaves.
pub fn point_correlation(
    taus: &[f64],
    alphas: &[i32],
    table: &OctaveCorrelation,
) -> Result<Vec<f64>> {
    let k = taus.len();
    if alphas.len() != k {
        return Err(Error::invalid("alphas", "needs one noise type per tau"));
    }
    let octaves: Vec<f64> = taus.iter().map(|t| t.log2()).collect();
    let mut by_type = vec![0.0; k * k];
    for i in 0..k {
        for j in 0..k {
            by_type[i * k + j] = table.at(alphas[i], (octaves[i] - octaves[j]).abs())?;
        }
    }
    let mut corr = vec![0.0; k * k];
    for i in 0..k {
        for j in 0..k {
            corr[i * k + j] = if i == j {
                1.0
            } else {
                (by_type[i * k + j] * by_type[j * k + i]).sqrt()
            };
        }
    }
    Ok(corr)
}

/// The EDF- and model-weighted non-negative fit of Allan variances `v` on `design`: each
/// point's standard error is `model sqrt(2 / edf)`, the model iterated from the data
/// (`fit_variances` with `edf + 1` in place of a segment count). With `corr` (the points'
/// correlation) the covariance is the sandwich `A^-1 X' S^-1 R S^-1 X A^-1` of the weighted
/// fit (`A = X' S^-2 X`, `S` the points' standard errors). Without `edf` every point has
/// the same relative weight. Returns (coef, cov row-major, chi2).
pub fn fit_squares(
    design: &[Vec<f64>],
    v: &[f64],
    edf: Option<&[f64]>,
    corr: Option<&[f64]>,
) -> Result<(Vec<f64>, Vec<f64>, f64)> {
    fit_squares_hinted(design, v, edf, corr, None)
}

/// `fit_squares` with a support to try first (`fit_variances_hinted`: the same result).
fn fit_squares_hinted(
    design: &[Vec<f64>],
    v: &[f64],
    edf: Option<&[f64]>,
    corr: Option<&[f64]>,
    support: Option<&[bool]>,
) -> Result<(Vec<f64>, Vec<f64>, f64)> {
    let segments: Option<Vec<f64>> = edf.map(|k| k.iter().map(|e| e + 1.0).collect());
    let fit = fit_variances_hinted(design, v, segments.as_deref(), support)?;
    let coef: Vec<f64> = fit.coef.iter().map(|&c| maximum(c, 0.0)).collect();
    let p = coef.len();
    let (Some(corr), Some(edf)) = (corr, edf) else {
        return Ok((coef, fit.cov, fit.chi2));
    };
    let k = v.len();
    if corr.len() != k * k {
        return Err(Error::invalid(
            "corr",
            "needs one correlation per pair of points",
        ));
    }
    let g = DMatrix::from_fn(k, p, |i, j| {
        let model: f64 = design[i].iter().zip(&coef).map(|(x, c)| x * c).sum();
        design[i][j] / (maximum(model, 1e-3 * v[i]) * (2.0 / edf[i]).sqrt())
    });
    let r = DMatrix::from_row_slice(k, k, corr);
    let a_inv = DMatrix::from_row_slice(p, p, &fit.cov);
    let out = &a_inv * (g.transpose() * r * &g) * &a_inv;
    let cov: Vec<f64> = (0..p * p).map(|ij| out[(ij / p, ij % p)]).collect();
    if !cov.iter().all(|c| c.is_finite()) {
        return Err(Error::invalid(
            "adev",
            "the covariance of the fit overflows the float range (points spanning too many decades)",
        ));
    }
    Ok((coef, cov, fit.chi2))
}

/// What `allan_fit` is given: the fitted terms' columns at unit scale (one row a point, the
/// exponentially correlated term's last when `markov`), the variances, their EDF (None:
/// equal relative weights), the taus and the identified noise types (for the points'
/// correlation), the OADEV's `(m, terms)` for the mixed EDF, each term's noise type and the
/// positions of Q and N among the terms.
pub struct AllanProblem<'a> {
    pub design: &'a [Vec<f64>],
    pub v: &'a [f64],
    pub edf: Option<&'a [f64]>,
    pub taus: &'a [f64],
    pub alphas: Option<&'a [i32]>,
    pub table: &'a OctaveCorrelation,
    pub mixed: Option<(&'a [usize], &'a [usize])>,
    pub term_alphas: &'a [i32],
    pub q_n: Option<(usize, usize)>,
    pub markov: bool,
}

/// The fit: the terms left in it (positions among the fitted), whether the correlated term
/// is, their coefficients and covariance (row-major); the first fit's coefficient and
/// standard error of every term and of the last column.
#[derive(Debug, Clone, PartialEq)]
pub struct AllanFit {
    pub names: Vec<usize>,
    pub markov_on: bool,
    pub coef: Vec<f64>,
    pub cov: Vec<f64>,
    pub first: Vec<(f64, f64)>,
    pub last_first: (f64, f64),
}

fn standard_errors(cov: &[f64], p: usize) -> Vec<f64> {
    (0..p)
        .map(|i| maximum(cov[i * p + i], 0.0).sqrt())
        .collect()
}

/// The fit of `problem` (docs/theory.md, "Allan variance"): a term at its bound (0, or of an
/// undefined error) is dropped and the rest refitted until none is left there; where the
/// first fit's Q and N make at least 0.9 of a point's model, that point's EDF is the mixed
/// white PM + white FM one and its correlation that of the term dominating it, then refitted.
pub fn allan_fit(problem: &AllanProblem<'_>) -> Result<AllanFit> {
    let pr = problem;
    let k = pr.v.len();
    let width = pr.design.first().map_or(0, Vec::len);
    let terms = pr.term_alphas.len();
    if pr.design.len() != k || width != terms + usize::from(pr.markov) || pr.taus.len() != k {
        return Err(Error::invalid(
            "design",
            "needs one row a point and one column a term (and the correlated term's)",
        ));
    }
    let mut edf: Option<Vec<f64>> = pr.edf.map(<[f64]>::to_vec);
    let mut corr = match pr.alphas {
        Some(a) => Some(point_correlation(pr.taus, a, pr.table)?),
        None => None,
    };
    let columns = |names: &[usize], markov_on: bool| -> Vec<usize> {
        names
            .iter()
            .copied()
            .chain(markov_on.then_some(terms))
            .collect()
    };
    // each refit tries the support of the fit before it first (its columns left free
    // where it had them free; the same result, fewer solves)
    let solve = |cols: &[usize],
                 edf: Option<&[f64]>,
                 corr: Option<&[f64]>,
                 before: Option<(&[usize], &[f64])>| {
        let design: Vec<Vec<f64>> = pr
            .design
            .iter()
            .map(|row| cols.iter().map(|&c| row[c]).collect())
            .collect();
        let support: Option<Vec<bool>> = before.map(|(was, coef)| {
            cols.iter()
                .map(|c| {
                    was.iter()
                        .position(|w| w == c)
                        .is_some_and(|i| coef[i] > 0.0)
                })
                .collect()
        });
        fit_squares_hinted(&design, pr.v, edf, corr, support.as_deref())
    };
    let mut names: Vec<usize> = (0..terms).collect();
    let mut cols = columns(&names, pr.markov);
    let (mut coef, mut cov, _) = solve(&cols, edf.as_deref(), corr.as_deref(), None)?;
    if let (Some((mix_m, mix_terms)), Some(k_edf), Some((qi, ni))) =
        (pr.mixed, edf.as_mut(), pr.q_n)
    {
        // the parts of each point's model by term (the correlated term's left out)
        let parts: Vec<Vec<f64>> = names
            .iter()
            .zip(&coef)
            .map(|(&n, &c)| pr.design.iter().map(|row| row[n] * c).collect())
            .collect();
        let mut dominant = vec![0i32; k];
        for point in 0..k {
            let total = parts.iter().fold(0.0, |s, part| s + part[point]);
            let (q, n) = (parts[qi][point], parts[ni][point]);
            if q + n >= 0.9 * total && n > 0.0 {
                let m = mix_m[point];
                let ratio = q / n * m as f64 / 3.0;
                k_edf[point] = edf_white_pm_fm(m, mix_terms[point] + 2 * m, ratio)?;
            }
            // numpy's argmax: the first of the largest
            let mut best = 0;
            for (j, part) in parts.iter().enumerate() {
                if part[point] > parts[best][point] {
                    best = j;
                }
            }
            dominant[point] = pr.term_alphas[names[best]];
        }
        corr = Some(point_correlation(pr.taus, &dominant, pr.table)?);
        (coef, cov, _) = solve(&cols, edf.as_deref(), corr.as_deref(), Some((&cols, &coef)))?;
    }
    let p = coef.len();
    let se = standard_errors(&cov, p);
    let first: Vec<(f64, f64)> = names.iter().map(|&i| (coef[i], se[i])).collect();
    let last_first = (coef[p - 1], se[p - 1]);
    let mut markov_on = pr.markov;
    loop {
        let p = coef.len();
        let se = standard_errors(&cov, p);
        let Some(worst) = (0..p).find(|&i| !(coef[i] > 0.0 && se[i].is_finite())) else {
            break;
        };
        if markov_on && worst == p - 1 {
            markov_on = false;
        } else {
            names.remove(worst);
        }
        if names.is_empty() && !markov_on {
            coef.clear();
            cov.clear();
            break;
        }
        let next = columns(&names, markov_on);
        (coef, cov, _) = solve(&next, edf.as_deref(), corr.as_deref(), Some((&cols, &coef)))?;
        cols = next;
    }
    Ok(AllanFit {
        names,
        markov_on,
        coef,
        cov,
        first,
        last_first,
    })
}
