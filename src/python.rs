//! The only place that knows about Python: converts arrays, releases the GIL around the
//! numerical work, and maps `Error` to Python exceptions. The public API with its
//! argument coercion and docstrings is `python/rbrlg/__init__.py`.

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArrayDyn};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::error::Error;
use crate::estimate::{self, Tau};
use crate::theory::{self, Noise};

impl From<Error> for PyErr {
    fn from(e: Error) -> PyErr {
        PyValueError::new_err(e.to_string())
    }
}

fn noise(b2: f64, sigma_r2: f64, sigma_q2: f64) -> Result<Noise, Error> {
    Noise::new(b2, sigma_r2, sigma_q2)
}

/// `sum(w * dtheta) / sum(w * tau)` per row; tau 0-D, (N,) or (R, N).
#[pyfunction]
fn weighted_rates<'py>(
    py: Python<'py>,
    dtheta: PyReadonlyArray2<'py, f64>,
    tau: PyReadonlyArrayDyn<'py, f64>,
    w: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let d = dtheta.as_array();
    let t = tau.as_array();
    let w = w.as_array().to_vec();
    let tau = match t.ndim() {
        0 => Tau::Scalar(t.iter().next().copied().unwrap_or(f64::NAN)),
        1 => Tau::Pattern(
            t.into_dimensionality()
                .map_err(|e| Error::invalid("tau", e.to_string()))?,
        ),
        2 => Tau::Full(
            t.into_dimensionality()
                .map_err(|e| Error::invalid("tau", e.to_string()))?,
        ),
        k => return Err(Error::invalid("tau", format!("must be 0-, 1- or 2-D, got {k}-D")).into()),
    };
    let rates = py.detach(|| estimate::weighted_rates(d, tau, &w))?;
    Ok(rates.into_pyarray(py))
}

/// Weights of a named estimator that needs no noise model.
#[pyfunction]
#[pyo3(signature = (n, method, m=None))]
fn weights<'py>(
    py: Python<'py>,
    n: usize,
    method: &str,
    m: Option<usize>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let w = match (method, m) {
        ("mean", _) => estimate::mean_weights(n)?,
        ("moving_average", Some(m)) => estimate::moving_average_weights(n, m)?,
        ("moving_average", None) => {
            return Err(Error::invalid("m", "is required for method='moving_average'").into())
        }
        ("triangle", _) => estimate::triangle_weights(n)?,
        ("parabolic", _) => estimate::parabolic_weights(n)?,
        (other, _) => {
            return Err(Error::invalid("method", format!("unknown method {other:?}")).into())
        }
    };
    Ok(w.into_pyarray(py))
}

#[pyfunction]
fn blue_weights<'py>(
    py: Python<'py>,
    tau: PyReadonlyArray1<'py, f64>,
    b2: f64,
    sigma_r2: f64,
    sigma_q2: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let noise = noise(b2, sigma_r2, sigma_q2)?;
    let tau = tau.as_array();
    let tau = tau
        .as_slice()
        .map(<[f64]>::to_vec)
        .unwrap_or_else(|| tau.to_vec());
    let w = py.detach(|| theory::blue_weights(&tau, &noise))?;
    Ok(w.into_pyarray(py))
}

/// Validates a noise model (each term a finite variance >= 0).
#[pyfunction]
fn check_noise(b2: f64, sigma_r2: f64, sigma_q2: f64) -> PyResult<()> {
    noise(b2, sigma_r2, sigma_q2)?;
    Ok(())
}

#[pyfunction]
fn ma_variance_ratios(n: u64, m: u64) -> PyResult<(f64, f64)> {
    Ok(theory::ma_variance_ratios(n, m)?)
}

#[pyfunction]
fn optimal_m_paper(n: u64) -> PyResult<u64> {
    Ok(theory::optimal_m_paper(n)?)
}

#[pyfunction]
fn optimal_m_exact(py: Python<'_>, n: u64, period: u64) -> PyResult<u64> {
    Ok(py.detach(|| theory::optimal_m_exact(n, period))?)
}

#[pyfunction]
fn optimal_m_noise(
    py: Python<'_>,
    n: u64,
    period: u64,
    tau: PyReadonlyArray1<'_, f64>,
    b2: f64,
    sigma_r2: f64,
    sigma_q2: f64,
) -> PyResult<u64> {
    let noise = noise(b2, sigma_r2, sigma_q2)?;
    let tau = tau.as_array().to_vec();
    Ok(py.detach(|| theory::optimal_m_noise(n, period, &tau, &noise))?)
}

#[pyfunction]
fn estimator_variance(
    py: Python<'_>,
    w: PyReadonlyArray1<'_, f64>,
    tau: PyReadonlyArray1<'_, f64>,
    b2: f64,
    sigma_r2: f64,
    sigma_q2: f64,
) -> PyResult<f64> {
    let noise = noise(b2, sigma_r2, sigma_q2)?;
    let (w, tau) = (w.as_array().to_vec(), tau.as_array().to_vec());
    Ok(py.detach(|| theory::estimator_variance(&w, &tau, &noise))?)
}

/// Eq 5 at every T.
#[pyfunction]
fn noise_variance<'py>(
    py: Python<'py>,
    t: PyReadonlyArray1<'py, f64>,
    b2: f64,
    sigma_r2: f64,
    sigma_q2: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let noise = noise(b2, sigma_r2, sigma_q2)?;
    let v = t
        .as_array()
        .iter()
        .map(|&t| noise.variance(t))
        .collect::<Result<Vec<f64>, Error>>()?;
    Ok(v.into_pyarray(py))
}

#[pymodule(gil_used = false)]
fn _rbrlg(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(weighted_rates, m)?)?;
    m.add_function(wrap_pyfunction!(weights, m)?)?;
    m.add_function(wrap_pyfunction!(blue_weights, m)?)?;
    m.add_function(wrap_pyfunction!(check_noise, m)?)?;
    m.add_function(wrap_pyfunction!(ma_variance_ratios, m)?)?;
    m.add_function(wrap_pyfunction!(optimal_m_paper, m)?)?;
    m.add_function(wrap_pyfunction!(optimal_m_exact, m)?)?;
    m.add_function(wrap_pyfunction!(optimal_m_noise, m)?)?;
    m.add_function(wrap_pyfunction!(estimator_variance, m)?)?;
    m.add_function(wrap_pyfunction!(noise_variance, m)?)?;
    Ok(())
}
