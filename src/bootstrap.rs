//! Parametric bootstrap of the noise fits (docs/theory.md, "Errors of the noise fits"): the
//! points of one variance curve come from one record and are correlated, so the fits'
//! standard errors come from refitting curves of records drawn from the fitted model.

use rayon::prelude::*;

use crate::curve::{self, CurveMethod};
use crate::error::{Cancel, Result};
use crate::simulate::{block_rng, Model, Sampler};

/// The design a bootstrap replicate is refitted on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FitDesign {
    /// Eq 5: `(1, 1/T, 2/T^2)`.
    Eq5,
    /// The estimator's exact regressors `(1, a, b)`.
    Exact,
}

/// `(b2, sigma_r2, sigma_q2)` fitted to the curve (at `n_values`, by `method`) of each of
/// `reps` records drawn from `model` (replicate `r` from the stream `block_rng(seed, r)`, so
/// the result does not depend on the thread count).
pub fn bootstrap_fits(
    model: &Model,
    n_values: &[usize],
    method: &CurveMethod,
    design: FitDesign,
    reps: usize,
    seed: u64,
    cancel: &Cancel,
) -> Result<Vec<[f64; 3]>> {
    let sampler = Sampler::new(model);
    let out: Result<Vec<[f64; 3]>> = (0..reps)
        .into_par_iter()
        .map_init(
            || vec![0.0; model.n()],
            |record, r| {
                cancel.check()?;
                let mut rng = block_rng(seed, r as u64);
                sampler.record(&mut rng, record);
                let points = curve::variance_curve(record, &model.tau, n_values, method, cancel)?;
                let rows: Vec<Vec<f64>> = match design {
                    FitDesign::Eq5 => {
                        crate::fit::eq5_design(&points.iter().map(|p| p.t).collect::<Vec<_>>())?
                    }
                    FitDesign::Exact => points
                        .iter()
                        .map(|p| vec![1.0, p.design_a, p.design_b])
                        .collect(),
                };
                let v: Vec<f64> = points.iter().map(|p| p.variance).collect();
                let k: Vec<f64> = points.iter().map(|p| p.segments as f64).collect();
                let fit = crate::fit::fit_variances(&rows, &v, Some(&k))?;
                Ok([
                    fit.coef[0].max(0.0),
                    fit.coef[1].max(0.0),
                    fit.coef[2].max(0.0),
                ])
            },
        )
        .collect();
    cancel.check()?;
    out
}
