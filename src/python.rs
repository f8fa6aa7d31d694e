//! The only place that knows about Python: converts arrays, releases the GIL around the
//! numerical work, and maps `Error` to Python exceptions. The public API with its
//! argument coercion and docstrings is `python/rbrlg/__init__.py`.

use std::borrow::Cow;

use ndarray::{Array2, Array3};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2,
    PyReadonlyArray3, PyReadonlyArrayDyn,
};
use pyo3::exceptions::{PyKeyboardInterrupt, PyMemoryError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::curve::{self, CurveMethod};
use crate::error::{Cancel, Error};
use crate::estimate::{self, Tau};
use crate::simulate::{self, Model, Moments, Quantization, RateTable};
use crate::theory::{self, Noise};

impl From<Error> for PyErr {
    fn from(e: Error) -> PyErr {
        match e {
            Error::Memory { .. } => PyMemoryError::new_err(e.to_string()),
            Error::Interrupted => PyKeyboardInterrupt::new_err(e.to_string()),
            _ => PyValueError::new_err(e.to_string()),
        }
    }
}

/// The process the extension was loaded in: rayon's global pool lives there. A child made
/// by fork() inherits the pool's state but none of its threads, so parallel work handed to
/// it would wait forever (`multiprocessing`'s default start on Linux): in a child the work
/// runs in a pool of the child's own instead.
static LOADED_IN: std::sync::OnceLock<u32> = std::sync::OnceLock::new();

/// The pool of a forked child (made on first use there), with the child's process id.
static CHILD_POOL: std::sync::Mutex<Option<(u32, std::sync::Arc<rayon::ThreadPool>)>> =
    std::sync::Mutex::new(None);

/// The child's own pool when this is a forked child (None in the process that loaded us).
fn child_pool() -> PyResult<Option<std::sync::Arc<rayon::ThreadPool>>> {
    let pid = std::process::id();
    if *LOADED_IN.get_or_init(|| pid) == pid {
        return Ok(None);
    }
    let mut slot = CHILD_POOL
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    if let Some((owner, pool)) = slot.as_ref() {
        if *owner == pid {
            return Ok(Some(pool.clone()));
        }
    }
    let pool = std::sync::Arc::new(
        rayon::ThreadPoolBuilder::new()
            .build()
            .map_err(|e| PyValueError::new_err(format!("a thread pool for this process: {e}")))?,
    );
    *slot = Some((pid, pool.clone()));
    Ok(Some(pool))
}

/// `work` without the GIL, on rayon's pool (a forked child's own, see `LOADED_IN`).
fn detach_plain<T: Send>(py: Python<'_>, work: impl FnOnce() -> T + Send) -> PyResult<T> {
    let pool = child_pool()?;
    Ok(py.detach(|| match pool {
        Some(pool) => pool.install(work),
        None => work(),
    }))
}

/// `detach_plain` of fallible work, its error raised.
fn detach<T: Send>(py: Python<'_>, work: impl FnOnce() -> Result<T, Error> + Send) -> PyResult<T> {
    Ok(detach_plain(py, work)??)
}

/// Inputs at least this large (samples) run interruptibly; smaller ones finish in
/// milliseconds and are not worth a thread.
const INTERRUPTIBLE_MIN: usize = 1 << 20;

/// A flag that stops the interruptible work of the threads that watch it (`watch`): the
/// Python worker threads, where Ctrl-C is not seen (signals reach the main thread only),
/// run a step of an analysis watching the analysis's flag, which its caller sets when it is
/// interrupted or gives the step up.
#[pyclass(frozen, module = "rbrlg._rbrlg")]
struct Stop(std::sync::Arc<std::sync::atomic::AtomicBool>);

#[pymethods]
impl Stop {
    #[new]
    fn new() -> Self {
        Stop(Default::default())
    }

    /// Stop the watching threads' work at its next poll (within 50 ms).
    fn set(&self) {
        self.0.store(true, std::sync::atomic::Ordering::Relaxed);
    }

    #[getter]
    fn is_set(&self) -> bool {
        self.0.load(std::sync::atomic::Ordering::Relaxed)
    }
}

/// Arrays registered as checked in full (`crate::checked`) while this object is open: it
/// holds them, so that they stay alive at the registered addresses, and ends the
/// registrations when closed or collected. An analysis opens one on its record, so that
/// its kernels read the record's checks and scales instead of each scanning it again.
#[pyclass(frozen, module = "rbrlg._rbrlg")]
struct CheckedArrays {
    ids: std::sync::Mutex<Vec<u64>>,
    _held: Vec<Py<PyAny>>,
}

impl CheckedArrays {
    fn end(&self) {
        let mut ids = self.ids.lock().unwrap_or_else(|e| e.into_inner());
        for id in ids.drain(..) {
            crate::checked::unregister(id);
        }
    }
}

#[pymethods]
impl CheckedArrays {
    /// Registers each contiguous array of at least `checked::MIN_LEN` finite values.
    #[new]
    fn new(py: Python<'_>, arrays: Vec<PyReadonlyArray1<'_, f64>>) -> PyResult<Self> {
        let mut ids = Vec::new();
        let mut held = Vec::new();
        for a in &arrays {
            // (an array the kernels would copy is left to them)
            if let (Ok(()), Ok(values)) = (check_layout(a, "arrays"), a.as_slice()) {
                if let Some((id, _)) = detach_plain(py, || crate::checked::register(values))? {
                    ids.push(id);
                }
            }
            held.push(a.as_any().clone().unbind());
        }
        Ok(CheckedArrays {
            ids: std::sync::Mutex::new(ids),
            _held: held,
        })
    }

    /// How many of the arrays are registered (0 once closed).
    #[getter]
    fn registered(&self) -> usize {
        self.ids.lock().unwrap_or_else(|e| e.into_inner()).len()
    }

    /// Ends the registrations (idempotent).
    fn close(&self) {
        self.end();
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    #[pyo3(signature = (*_exc))]
    fn __exit__(&self, _exc: &Bound<'_, pyo3::types::PyTuple>) -> bool {
        self.end();
        false
    }
}

impl Drop for CheckedArrays {
    fn drop(&mut self) {
        self.end();
    }
}

/// Registrations open in the process (`CheckedArrays`), for the tests.
#[pyfunction]
fn checked_count() -> usize {
    crate::checked::count()
}

thread_local! {
    /// The flag this thread's interruptible work watches besides Ctrl-C (`watch`).
    static WATCHED: std::cell::RefCell<Option<std::sync::Arc<std::sync::atomic::AtomicBool>>> =
        const { std::cell::RefCell::new(None) };
}

/// This thread's interruptible work from now on stops when `stop` is set (None: only on
/// Ctrl-C, which the main thread sees).
#[pyfunction]
#[pyo3(signature = (stop))]
fn watch(stop: Option<&Bound<'_, Stop>>) {
    let flag = stop.map(|s| s.get().0.clone());
    WATCHED.with(|w| *w.borrow_mut() = flag);
}

/// Runs `work` without the GIL. Large work runs on a rayon pool thread (warm, and already
/// inside the pool for the work's own parallel loops) while this thread wakes every 50 ms
/// to let Python handle signals: on Ctrl-C the work is cancelled (its loops poll `cancel`)
/// and the KeyboardInterrupt is raised within a fraction of a second.
fn interruptible<T, F>(py: Python<'_>, size: usize, work: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce(&Cancel) -> Result<T, Error> + Send,
{
    let cancel = Cancel::new();
    if size < INTERRUPTIBLE_MIN || child_pool()?.is_some() {
        // (a forked child: in its own pool, without the wake-ups for signals)
        return detach(py, || work(&cancel));
    }
    let (tx, rx) = std::sync::mpsc::channel();
    // a Mutex makes the receiver shareable with the GIL-free closures below
    let rx = std::sync::Mutex::new(rx);
    let recv = |timeout: std::time::Duration| {
        rx.lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
            .recv_timeout(timeout)
    };
    let cancel = &cancel;
    let watched = WATCHED.with(|w| w.borrow().clone());
    let stopped = || {
        watched
            .as_ref()
            .is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed))
    };
    if stopped() {
        // (given up before it began: not started, rather than noticed at the first 10 ms
        // poll, by which time a quick kernel has answered)
        return Err(PyKeyboardInterrupt::new_err(
            "stopped: the work it was part of was interrupted",
        ));
    }
    rayon::in_place_scope(|scope| {
        scope.spawn(move |_| {
            // the receiver outlives the scope, so send cannot fail
            let _ = tx.send(work(cancel));
        });
        let mut interrupt = None;
        loop {
            // (the step's stop flag read without the GIL every 10 ms, since a worker's GIL is
            // slow to come back while the other steps' Python runs; the signals, which need
            // it, every 50 ms)
            let waited = py.detach(|| {
                for _ in 0..5 {
                    match recv(std::time::Duration::from_millis(10)) {
                        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                            if !cancel.is_set() && stopped() {
                                // the work stops at its next poll and sends Err(Interrupted)
                                cancel.set();
                                return Err(std::sync::mpsc::RecvTimeoutError::Timeout);
                            }
                        }
                        other => return other,
                    }
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout)
            });
            match waited {
                Ok(result) => return interrupt.map_or_else(|| Ok(result?), Err),
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                    if interrupt.is_none() {
                        // the work stops at its next poll and sends Err(Interrupted)
                        if let Err(e) = py.check_signals() {
                            cancel.set();
                            interrupt = Some(e);
                        } else if cancel.is_set() || stopped() {
                            cancel.set();
                            interrupt = Some(PyKeyboardInterrupt::new_err(
                                "stopped: the work it was part of was interrupted",
                            ));
                        }
                    }
                }
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(PyValueError::new_err(
                        "the computation ended without a result",
                    ))
                }
            }
        }
    })
}

/// Refuses arrays whose byte strides are not whole multiples of the element size or whose
/// data are not aligned (e.g. structured-array field views): they cannot be read as typed
/// views. The Python layer passes contiguous copies of such arrays; this is the last guard.
fn check_layout<D: ndarray::Dimension>(
    arr: &numpy::PyReadonlyArray<'_, f64, D>,
    arg: &'static str,
) -> PyResult<()> {
    use numpy::PyUntypedArrayMethods;
    let elem = std::mem::size_of::<f64>() as isize;
    let aligned = (arr.as_array().as_ptr() as usize).is_multiple_of(std::mem::align_of::<f64>());
    if !aligned || arr.strides().iter().any(|s| s % elem != 0) {
        return Err(Error::invalid(
            arg,
            "has strides that are not multiples of 8 bytes or unaligned data; pass np.ascontiguousarray(x, dtype=float)",
        )
        .into());
    }
    Ok(())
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
    check_layout(&dtheta, "dtheta")?;
    check_layout(&tau, "tau")?;
    check_layout(&w, "w")?;
    let d = dtheta.as_array();
    let t = tau.as_array();
    let w = w.as_array();
    let w = w
        .as_slice()
        .map_or_else(|| Cow::Owned(w.to_vec()), Cow::Borrowed);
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
    let rates = detach(py, || estimate::weighted_rates(d, tau, &w))?;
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
    let w = match method {
        "triangle" => estimate::triangle_weights(n)?,
        _ => match polynomial(method, n, m)? {
            theory::Polynomial::Mean { n } => estimate::mean_weights(n)?,
            theory::Polynomial::MovingAverage { n, m } => estimate::moving_average_weights(n, m)?,
            theory::Polynomial::Parabolic { n } => estimate::parabolic_weights(n)?,
        },
    };
    Ok(w.into_pyarray(py))
}

/// The polynomial estimator a method name (and `m`) names over `n` samples.
fn polynomial(method: &str, n: usize, m: Option<usize>) -> Result<theory::Polynomial, Error> {
    match (method, m) {
        ("mean", _) => Ok(theory::Polynomial::Mean { n }),
        ("moving_average", Some(m)) => Ok(theory::Polynomial::MovingAverage { n, m }),
        ("moving_average", None) => Err(Error::invalid(
            "m",
            "is required for method='moving_average'",
        )),
        ("parabolic", _) => Ok(theory::Polynomial::Parabolic { n }),
        (other, _) => Err(Error::invalid(
            "method",
            format!("unknown method {other:?}"),
        )),
    }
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
    let tau = slice(&tau, "tau")?;
    let w = detach(py, || theory::blue_weights(&tau, &noise))?;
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
    detach(py, || theory::optimal_m_exact(n, period))
}

/// `optimal_m_exact` for many `n` at once.
#[pyfunction]
fn optimal_m_exact_many(py: Python<'_>, ns: Vec<u64>, period: u64) -> PyResult<Vec<u64>> {
    detach(py, || {
        ns.iter()
            .map(|&n| theory::optimal_m_exact(n, period))
            .collect::<Result<Vec<_>, _>>()
    })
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
    let tau = slice(&tau, "tau")?;
    detach(py, || theory::optimal_m_noise(n, period, &tau, &noise))
}

#[pyfunction]
#[pyo3(signature = (w, tau, b2, sigma_r2, sigma_q2, bias_corr_time=None))]
fn estimator_variance(
    py: Python<'_>,
    w: PyReadonlyArray1<'_, f64>,
    tau: PyReadonlyArray1<'_, f64>,
    b2: f64,
    sigma_r2: f64,
    sigma_q2: f64,
    bias_corr_time: Option<f64>,
) -> PyResult<f64> {
    let noise = noise(b2, sigma_r2, sigma_q2)?;
    let (w, tau) = (slice(&w, "w")?, slice(&tau, "tau")?);
    detach(py, || {
        theory::estimator_variance(&w, &tau, &noise, bias_corr_time)
    })
}

/// `(a, b)`: an estimator's design sums (docs/theory.md, "Estimators"), without copies.
#[pyfunction]
fn design_sums(
    py: Python<'_>,
    w: PyReadonlyArray1<'_, f64>,
    tau: PyReadonlyArray1<'_, f64>,
) -> PyResult<(f64, f64)> {
    let (w, tau) = (slice(&w, "w")?, slice(&tau, "tau")?);
    detach(py, || theory::normalized_design(&w, &tau))
}

/// `(rate, a, b)`: one record's weighted rate and its estimator's design sums in one pass.
#[pyfunction]
fn rate_and_design(
    py: Python<'_>,
    dtheta: PyReadonlyArray1<'_, f64>,
    tau: PyReadonlyArray1<'_, f64>,
    w: PyReadonlyArray1<'_, f64>,
) -> PyResult<(f64, f64, f64)> {
    let (d, tau, w) = (
        slice(&dtheta, "dtheta")?,
        slice(&tau, "tau")?,
        slice(&w, "w")?,
    );
    detach(py, || theory::rate_and_design(&d, &tau, &w))
}

/// `rate_and_design` of the mean, moving-average (`m`) or parabolic weights over the record,
/// made as they are read (`(method, m)` each, one read of the record for all) and, with
/// `blue` (`(b2, sigma_r2, sigma_q2)`), of the BLUE's at that noise without its weight
/// vector, on two threads.
#[pyfunction]
#[pyo3(signature = (dtheta, tau, methods, blue=None))]
fn rates_and_designs(
    py: Python<'_>,
    dtheta: PyReadonlyArray1<'_, f64>,
    tau: PyReadonlyArray1<'_, f64>,
    methods: Vec<(String, Option<usize>)>,
    blue: Option<(f64, f64, f64)>,
) -> PyResult<(Vec<theory::RateDesign>, Option<theory::RateDesign>)> {
    let blue = blue.map(|(b2, r2, q2)| noise(b2, r2, q2)).transpose()?;
    let (d, tau) = (slice(&dtheta, "dtheta")?, slice(&tau, "tau")?);
    let ws = methods
        .iter()
        .map(|(method, m)| polynomial(method, d.len(), *m))
        .collect::<Result<Vec<_>, Error>>()?;
    interruptible(py, d.len(), |cancel| {
        theory::rates_and_designs(&d, &tau, &ws, blue.as_ref(), cancel)
    })
}

/// The rate over each whole period and the mean period time.
#[pyfunction]
fn rate_series<'py>(
    py: Python<'py>,
    dtheta: PyReadonlyArray1<'py, f64>,
    tau: PyReadonlyArray1<'py, f64>,
    period: usize,
) -> PyResult<(Bound<'py, PyArray1<f64>>, f64)> {
    let (d, tau) = (slice(&dtheta, "dtheta")?, slice(&tau, "tau")?);
    let (rate, tau0) = detach(py, || crate::allan::rate_series(&d, &tau, period))?;
    Ok((rate.into_pyarray(py), tau0))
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
    let v = slice(&t, "T")?
        .iter()
        .map(|&t| noise.variance(t))
        .collect::<Result<Vec<f64>, Error>>()?;
    Ok(v.into_pyarray(py))
}

fn shape_error(e: ndarray::ShapeError) -> PyErr {
    Error::invalid("shape", e.to_string()).into()
}

#[allow(clippy::too_many_arguments)]
fn model(
    tau: PyReadonlyArray1<'_, f64>,
    omega0: f64,
    b2: f64,
    sigma_r2: f64,
    sigma_q2: f64,
    bias_corr_time: Option<f64>,
    quantization: &str,
) -> PyResult<Model> {
    let q = match quantization {
        "gauss" => Quantization::Gauss,
        "uniform" => Quantization::Uniform,
        other => {
            return Err(Error::invalid(
                "quantization",
                format!("must be 'gauss' or 'uniform', got {other:?}"),
            )
            .into())
        }
    };
    Ok(Model::new(
        slice(&tau, "tau")?.into_owned(),
        omega0,
        noise(b2, sigma_r2, sigma_q2)?,
        bias_corr_time,
        q,
    )?)
}

/// `reps` records of eq 1 as a (reps, n) array.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn simulate_records<'py>(
    py: Python<'py>,
    tau: PyReadonlyArray1<'py, f64>,
    omega0: f64,
    b2: f64,
    sigma_r2: f64,
    sigma_q2: f64,
    bias_corr_time: Option<f64>,
    quantization: &str,
    reps: usize,
    seed: u64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let model = model(
        tau,
        omega0,
        b2,
        sigma_r2,
        sigma_q2,
        bias_corr_time,
        quantization,
    )?;
    let n = model.n();
    let data = interruptible(py, reps.saturating_mul(n), |cancel| {
        simulate::simulate(&model, reps, seed, cancel)
    })?;
    matrix_out(py, (reps, n), data)
}

/// `n` standard normals of one stream: the generator alone (the benchmark's limit).
#[pyfunction]
fn standard_normals<'py>(
    py: Python<'py>,
    n: usize,
    seed: u64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let data = detach(py, || simulate::standard_normals(n, seed))?;
    Ok(data.into_pyarray(py))
}

/// Per-block (count, mean, m2) of every method: shape (n_blocks, methods, 3).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn monte_carlo_blocks<'py>(
    py: Python<'py>,
    tau: PyReadonlyArray1<'py, f64>,
    omega0: f64,
    b2: f64,
    sigma_r2: f64,
    sigma_q2: f64,
    bias_corr_time: Option<f64>,
    quantization: &str,
    weights: PyReadonlyArray2<'py, f64>,
    reps: usize,
    seed: u64,
    first_block: usize,
    n_blocks: usize,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let model = model(
        tau,
        omega0,
        b2,
        sigma_r2,
        sigma_q2,
        bias_corr_time,
        quantization,
    )?;
    let (weights, _) = design_rows(&weights, "weights")?;
    let k = weights.len();
    let stats = detach(py, || {
        simulate::monte_carlo_blocks(&model, &weights, reps, seed, first_block, n_blocks)
    })?;
    let flat: Vec<f64> = stats
        .iter()
        .flatten()
        .flat_map(|m| [m.count, m.mean, m.m2])
        .collect();
    Ok(Array3::from_shape_vec((n_blocks, k, 3), flat)
        .map_err(shape_error)?
        .into_pyarray(py))
}

/// Merges per-block moments (blocks, methods, 3) into (methods, 3), in block order.
#[pyfunction]
fn merge_moments<'py>(
    py: Python<'py>,
    stats: PyReadonlyArray3<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    check_layout(&stats, "stats")?;
    let s = stats.as_array();
    let (blocks, k, three) = s.dim();
    if three != 3 {
        return Err(Error::invalid("stats", "last axis must hold (count, mean, m2)").into());
    }
    let mut out = Vec::with_capacity(k * 3);
    for j in 0..k {
        let per_block: Vec<Moments> = (0..blocks)
            .map(|b| Moments {
                count: s[[b, j, 0]],
                mean: s[[b, j, 1]],
                m2: s[[b, j, 2]],
            })
            .collect();
        let m = Moments::merge(&per_block);
        out.extend([m.count, m.mean, m.m2]);
    }
    matrix_out(py, (k, 3), out)
}

/// The rate-table instrument; returns a dict of arrays.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn simulate_rate_table<'py>(
    py: Python<'py>,
    n: usize,
    omega0_dph: f64,
    b2: f64,
    sigma_r2: f64,
    bias_corr_time_h: Option<f64>,
    table_rate_dps: f64,
    accel_dps2: f64,
    pulse_deg: f64,
    jitter_s: f64,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let table = RateTable {
        n,
        omega0_dph,
        b2,
        sigma_r2,
        bias_corr_time_h,
        table_rate_dps,
        accel_dps2,
        pulse_deg,
        jitter_s,
    };
    let rec = interruptible(py, n, |cancel| table.run(seed, cancel))?;
    let out = PyDict::new(py);
    out.set_item("pass_times", rec.pass_times_h.into_pyarray(py))?;
    out.set_item("counts", rec.counts.into_pyarray(py))?;
    out.set_item("direction", rec.direction.into_pyarray(py))?;
    out.set_item("turns", rec.turns.into_pyarray(py))?;
    out.set_item("tau", rec.tau_h.into_pyarray(py))?;
    out.set_item("dtheta", rec.dtheta_deg.into_pyarray(py))?;
    out.set_item("bias", rec.bias_dph)?;
    Ok(out)
}

/// A fit as Python sees it: (coefficients, covariance, chi2, dof).
type FitOut<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
    f64,
    usize,
);
/// Allan deviations and the number of terms behind each.
type DevOut<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<i64>>);

/// The variance curve (docs/theory.md, "Variance curves and fits"): a dict of equal-length arrays.
#[pyfunction]
#[pyo3(signature = (dtheta, tau, n_values, method, m=None, noise=None))]
fn variance_curve<'py>(
    py: Python<'py>,
    dtheta: PyReadonlyArray1<'py, f64>,
    tau: PyReadonlyArray1<'py, f64>,
    n_values: Vec<usize>,
    method: &str,
    m: Option<Vec<usize>>,
    noise: Option<(f64, f64, f64)>,
) -> PyResult<Bound<'py, PyDict>> {
    let method = curve_method(method, m, noise)?;
    let (d, t) = (slice(&dtheta, "dtheta")?, slice(&tau, "tau")?);
    let points = interruptible(py, d.len(), |cancel| {
        curve::variance_curve(&d, &t, &n_values, &method, cancel)
    })?;
    let out = PyDict::new(py);
    let col = |f: fn(&curve::CurvePoint) -> f64| points.iter().map(f).collect::<Vec<f64>>();
    out.set_item(
        "n",
        points
            .iter()
            .map(|p| p.n as i64)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    out.set_item("T", col(|p| p.t).into_pyarray(py))?;
    out.set_item("variance", col(|p| p.variance).into_pyarray(py))?;
    out.set_item(
        "segments",
        points
            .iter()
            .map(|p| p.segments as i64)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    out.set_item("design_a", col(|p| p.design_a).into_pyarray(py))?;
    out.set_item("design_b", col(|p| p.design_b).into_pyarray(py))?;
    Ok(out)
}

/// The rows of a design matrix and its number of columns.
fn design_rows(
    design: &PyReadonlyArray2<'_, f64>,
    arg: &'static str,
) -> PyResult<(Vec<Vec<f64>>, usize)> {
    check_layout(design, arg)?;
    let a = design.as_array();
    Ok((
        a.rows().into_iter().map(|r| r.to_vec()).collect(),
        a.ncols(),
    ))
}

fn fit_out(py: Python<'_>, fit: crate::fit::Fit, p: usize) -> PyResult<FitOut<'_>> {
    let cov = matrix_out(py, (p, p), fit.cov)?;
    Ok((fit.coef.into_pyarray(py), cov, fit.chi2, fit.dof))
}

/// Non-negative, iteratively reweighted fit of sample variances: (coef, cov, chi2, dof).
#[pyfunction]
#[pyo3(signature = (design, variance, segments=None))]
fn fit_variances<'py>(
    py: Python<'py>,
    design: PyReadonlyArray2<'py, f64>,
    variance: PyReadonlyArray1<'py, f64>,
    segments: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<FitOut<'py>> {
    let (x, p) = design_rows(&design, "design")?;
    let v = slice(&variance, "variance")?;
    let k = optional_slice(&segments, "segments")?;
    let fit = detach(py, || crate::fit::fit_variances(&x, &v, k.as_deref()))?;
    fit_out(py, fit, p)
}

/// Non-negative weighted least squares, relative or absolute sigma: (coef, cov, chi2, dof).
#[pyfunction]
fn nnls<'py>(
    py: Python<'py>,
    design: PyReadonlyArray2<'py, f64>,
    y: PyReadonlyArray1<'py, f64>,
    sigma: PyReadonlyArray1<'py, f64>,
    absolute_sigma: bool,
) -> PyResult<FitOut<'py>> {
    let (x, p) = design_rows(&design, "design")?;
    let (y, s) = (slice(&y, "adev")?, slice(&sigma, "sigma")?);
    let fit = detach(py, || crate::fit::nnls(&x, &y, &s, absolute_sigma))?;
    fit_out(py, fit, p)
}

/// Overlapping Allan deviation at the averaging factors `ms`: (adev, counts).
#[pyfunction]
fn oadev<'py>(
    py: Python<'py>,
    rate: PyReadonlyArray1<'py, f64>,
    tau0: f64,
    ms: Vec<usize>,
) -> PyResult<DevOut<'py>> {
    check_layout(&rate, "y")?;
    let view = rate.as_array();
    let owned;
    let y: &[f64] = match view.as_slice() {
        Some(s) => s,
        None => {
            owned = view.to_vec();
            &owned
        }
    };
    let out = interruptible(py, y.len().saturating_mul(ms.len().max(1)), |cancel| {
        crate::allan::oadev(y, tau0, &ms, cancel)
    })?;
    let dev: Vec<f64> = out.iter().map(|o| o.0).collect();
    let counts: Vec<i64> = out.iter().map(|o| o.1 as i64).collect();
    Ok((dev.into_pyarray(py), counts.into_pyarray(py)))
}

/// A read-only view of a contiguous array, else a contiguous copy.
fn slice<'a>(a: &'a PyReadonlyArray1<'_, f64>, arg: &'static str) -> PyResult<Cow<'a, [f64]>> {
    check_layout(a, arg)?;
    Ok(match a.as_slice() {
        Ok(s) => Cow::Borrowed(s),
        Err(_) => Cow::Owned(a.as_array().to_vec()),
    })
}

/// A row-major matrix of `shape` for Python.
fn matrix_out(
    py: Python<'_>,
    shape: (usize, usize),
    values: Vec<f64>,
) -> PyResult<Bound<'_, PyArray2<f64>>> {
    Ok(Array2::from_shape_vec(shape, values)
        .map_err(shape_error)?
        .into_pyarray(py))
}

/// `slice` of an optional argument.
fn optional_slice<'a>(
    a: &'a Option<PyReadonlyArray1<'_, f64>>,
    arg: &'static str,
) -> PyResult<Option<Cow<'a, [f64]>>> {
    a.as_ref().map(|a| slice(a, arg)).transpose()
}

/// An optional matrix argument's values, row-major.
fn optional_matrix(
    a: &Option<PyReadonlyArray2<'_, f64>>,
    arg: &'static str,
) -> PyResult<Option<Vec<f64>>> {
    match a {
        Some(c) => {
            check_layout(c, arg)?;
            Ok(Some(c.as_array().iter().copied().collect()))
        }
        None => Ok(None),
    }
}

/// The health check's interval scan: (rows of missing crossings, rows of pattern breaks).
#[pyfunction]
fn interval_scan(
    py: Python<'_>,
    tau: PyReadonlyArray1<'_, f64>,
    period: usize,
    longest: f64,
    tol: f64,
) -> PyResult<(Vec<usize>, Vec<usize>)> {
    let t = slice(&tau, "tau")?;
    detach_plain(py, || {
        crate::health::interval_scan(&t, period, longest, tol)
    })
}

/// `np.quantile`'s values at `probs` of every `max(1, len / limit)`-th value when they
/// take at most 8 distinct values, else None (health check).
#[pyfunction]
fn few_value_quantiles(
    py: Python<'_>,
    values: PyReadonlyArray1<'_, f64>,
    probs: Vec<f64>,
    limit: usize,
) -> PyResult<Option<Vec<f64>>> {
    let v = slice(&values, "values")?;
    detach_plain(py, || crate::health::few_value_quantiles(&v, &probs, limit))
}

/// The bias period of interval times read off stretches (health check's `detect_period`).
#[pyfunction]
fn detect_period(
    py: Python<'_>,
    tau: PyReadonlyArray1<'_, f64>,
    starts: Vec<usize>,
    chunk: usize,
    max_period: usize,
    tol: f64,
) -> PyResult<Option<usize>> {
    let t = slice(&tau, "tau")?;
    detach(py, || {
        crate::health::detect_period(&t, &starts, chunk, max_period, tol)
    })
}

/// Whether every value is finite and `>= min` (`> min` when `strict`): one vectorised pass
/// (the health check's, before it locates a bad row).
#[pyfunction]
fn all_finite_from(
    py: Python<'_>,
    values: PyReadonlyArray1<'_, f64>,
    min: f64,
    strict: bool,
) -> PyResult<bool> {
    let v = slice(&values, "values")?;
    detach_plain(py, || crate::error::all_finite_from(&v, min, strict))
}

/// Rows equal to the one before (health check).
#[pyfunction]
fn repeated_rows(
    py: Python<'_>,
    dtheta: PyReadonlyArray1<'_, f64>,
    tau: PyReadonlyArray1<'_, f64>,
) -> PyResult<Vec<usize>> {
    let (d, t) = (slice(&dtheta, "dtheta")?, slice(&tau, "tau")?);
    if d.len() != t.len() {
        return Err(Error::invalid("tau", "needs one interval per dtheta").into());
    }
    detach_plain(py, || crate::health::repeated_rows(&d, &t))
}

/// The spike test's scan (health check): a dict of rows, x, total, squares, median.
#[pyfunction]
fn spike_scan<'py>(
    py: Python<'py>,
    dtheta: PyReadonlyArray1<'py, f64>,
    tau: PyReadonlyArray1<'py, f64>,
    window: usize,
    tol: f64,
    count: usize,
    sample: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let (d, t) = (slice(&dtheta, "dtheta")?, slice(&tau, "tau")?);
    let scan = detach(py, || {
        crate::health::spike_scan(&d, &t, window, tol, count, sample)
    })?;
    let out = PyDict::new(py);
    let (rows, x): (Vec<usize>, Vec<f64>) = scan.candidates.into_iter().unzip();
    out.set_item("rows", rows)?;
    out.set_item("x", x)?;
    out.set_item("total", scan.total)?;
    out.set_item("squares", scan.squares)?;
    out.set_item("median", scan.median)?;
    Ok(out)
}

/// Rosner's generalised ESD test over the spike scan's candidates: (rows removed in turn,
/// their distances in standard deviations of the rest, how many are spikes).
#[pyfunction]
fn esd_test(
    x: Vec<f64>,
    rows: Vec<usize>,
    total: f64,
    squares: f64,
    n: usize,
    limits: Vec<f64>,
) -> PyResult<(Vec<usize>, Vec<f64>, usize)> {
    let esd = crate::health::esd_test(&x, &rows, total, squares, n, &limits)?;
    Ok((esd.removed, esd.ratios, esd.count))
}

/// Numeric columns of a CSV (docs/theory.md, "Files"): a dict of columns (arrays) and lines
/// (array or None), or of stop: (kind, line) where the fast path cannot read the file.
#[pyfunction]
#[pyo3(signature = (path, header_line, delimiter, wanted, max_line))]
fn read_csv_columns<'py>(
    py: Python<'py>,
    path: &str,
    header_line: u64,
    delimiter: Option<&str>,
    wanted: Vec<usize>,
    max_line: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let delim = match delimiter {
        None => None,
        Some(d) if d.len() == 1 => Some(d.as_bytes()[0]),
        Some(d) => {
            return Err(Error::invalid("delimiter", format!("must be one byte, got {d:?}")).into())
        }
    };
    let got = detach(py, || {
        crate::csvread::read_file_columns(path, header_line, delim, &wanted, max_line)
    })?;
    let out = PyDict::new(py);
    match got {
        Ok(cols) => {
            let arrays: Vec<Bound<'py, PyArray1<f64>>> = cols
                .columns
                .into_iter()
                .map(|c| c.into_pyarray(py))
                .collect();
            out.set_item("columns", arrays)?;
            match cols.lines {
                Some(lines) => out.set_item(
                    "lines",
                    lines
                        .into_iter()
                        .map(|v| v as i64)
                        .collect::<Vec<i64>>()
                        .into_pyarray(py),
                )?,
                None => out.set_item("lines", py.None())?,
            }
        }
        Err(stop) => {
            let (kind, line) = match stop {
                crate::csvread::Stop::LongLine(l) => ("long line", l),
                crate::csvread::Stop::NotUtf8(l) => ("not utf-8", l),
                crate::csvread::Stop::Row(l) => ("row", l),
            };
            out.set_item("stop", (kind, line))?;
        }
    }
    Ok(out)
}

/// The EDF of white FM mixed with white PM (docs/theory.md, "Allan variance").
#[pyfunction]
fn edf_white_pm_fm(m: usize, n_phase: usize, ratio: f64) -> PyResult<f64> {
    Ok(crate::stability::edf_white_pm_fm(m, n_phase, ratio)?)
}

/// `(variances, terms)` of a rate series with missing samples (docs/theory.md, "Gaps").
#[pyfunction]
fn gap_variances<'py>(
    py: Python<'py>,
    y: PyReadonlyArray1<'py, f64>,
    kind: &str,
    ms: Vec<usize>,
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let kind = crate::gaps::GapKind::parse(kind)?;
    let data = y.as_array();
    let owned: Vec<f64> = data.iter().copied().collect();
    let out = detach(py, || crate::gaps::gap_variances(&owned, kind, &ms))?;
    Ok(out.into_iter().unzip())
}

/// The white-FM skewness factor of an overlapping block variance (docs/theory.md,
/// "Confidence of a deviation").
#[pyfunction]
fn skew_white_fm_blocks(coeffs: Vec<f64>, m: usize, n_phase: usize) -> PyResult<f64> {
    Ok(crate::stability::skew_white_fm_blocks(&coeffs, m, n_phase)?)
}

/// Greenhall's equivalent degrees of freedom at each `(alpha, m)` pair.
#[pyfunction]
fn edf_greenhall(
    py: Python<'_>,
    alphas: Vec<i32>,
    d: i32,
    ms: Vec<usize>,
    n_phase: usize,
    overlapping: bool,
    modified: bool,
) -> PyResult<Vec<f64>> {
    if alphas.len() != ms.len() {
        return Err(Error::invalid("alpha", "needs one value per averaging factor").into());
    }
    detach(py, || {
        alphas
            .iter()
            .zip(&ms)
            .map(|(&a, &m)| {
                crate::stability::edf_greenhall(a, d, m, n_phase, overlapping, modified)
            })
            .collect::<Result<Vec<f64>, Error>>()
    })
}

/// `(alpha rounded, alpha, differences taken, rho)` of the lag-1 noise identification.
type NoiseId = (i32, f64, usize, f64);

/// Lag-1 noise identification at each averaging factor: `(alpha_int, alpha, d, rho)` or
/// None where too few points remain.
#[pyfunction]
fn noise_ids(
    py: Python<'_>,
    x: PyReadonlyArray1<'_, f64>,
    afs: Vec<usize>,
    phase: bool,
    dmin: usize,
    dmax: usize,
) -> PyResult<Vec<Option<NoiseId>>> {
    check_layout(&x, "x")?;
    let view = x.as_array();
    let values: Cow<[f64]> = match view.as_slice() {
        Some(s) => Cow::Borrowed(s),
        None => Cow::Owned(view.to_vec()),
    };
    detach_plain(py, || {
        crate::par::map(afs.len(), |i| {
            crate::stability::noise_id(&values, afs[i], phase, dmin, dmax)
        })
    })
}

/// Parametric bootstrap of a curve fit: (reps, 3) coefficients refitted on the curves of
/// records drawn from `noise` with the record's `tau`.
#[pyfunction]
#[pyo3(signature = (tau, n_values, method, m, blue_noise, noise, bias_corr_time, design, reps, seed))]
#[allow(clippy::too_many_arguments)]
fn bootstrap_fits<'py>(
    py: Python<'py>,
    tau: PyReadonlyArray1<'py, f64>,
    n_values: Vec<usize>,
    method: &str,
    m: Option<Vec<usize>>,
    blue_noise: Option<(f64, f64, f64)>,
    noise: (f64, f64, f64),
    bias_corr_time: Option<f64>,
    design: &str,
    reps: usize,
    seed: u64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let method = match (method, m, blue_noise) {
        ("mean", _, _) => CurveMethod::Mean,
        ("moving_average", Some(m), _) => CurveMethod::MovingAverage(m),
        ("parabolic", _, _) => CurveMethod::Parabolic,
        ("blue", _, Some((b2, r2, q2))) => CurveMethod::Blue(Noise::new(b2, r2, q2)?),
        (other, _, _) => {
            return Err(Error::invalid("method", format!("cannot bootstrap {other:?}")).into())
        }
    };
    let design = match design {
        "eq5" => crate::bootstrap::FitDesign::Eq5,
        "exact" => crate::bootstrap::FitDesign::Exact,
        other => return Err(Error::invalid("design", format!("unknown {other:?}")).into()),
    };
    let model = model(tau, 0.0, noise.0, noise.1, noise.2, bias_corr_time, "gauss")?;
    let size = reps.saturating_mul(model.n());
    let fits = interruptible(py, size, |cancel| {
        crate::bootstrap::bootstrap_fits(&model, &n_values, &method, design, reps, seed, cancel)
    })?;
    let flat: Vec<f64> = fits.iter().flatten().copied().collect();
    matrix_out(py, (reps, 3), flat)
}

/// A deviation of the Allan family (`kind`: oadev, mdev, ohdev, totdev) at the averaging
/// factors `ms` with its confidence: a dict of dev, n, alpha, identified, edf, lo and hi
/// factors. `phase`: `rate` holds the differences of phase data (for the noise
/// identification).
#[pyfunction]
#[pyo3(signature = (rate, kind, ms, phase, alpha, level, greenhall_only))]
#[allow(clippy::too_many_arguments)]
fn deviation_confidence<'py>(
    py: Python<'py>,
    rate: PyReadonlyArray1<'py, f64>,
    kind: &str,
    ms: Vec<usize>,
    phase: bool,
    alpha: Option<Vec<i32>>,
    level: f64,
    greenhall_only: bool,
) -> PyResult<Bound<'py, PyDict>> {
    use crate::family::Kind;
    check_layout(&rate, "y")?;
    let view = rate.as_array();
    let values: Cow<[f64]> = match view.as_slice() {
        Some(s) => Cow::Borrowed(s),
        None => Cow::Owned(view.to_vec()),
    };
    let family = match kind {
        "oadev" => None,
        "mdev" => Some(Kind::Modified),
        "ohdev" => Some(Kind::Hadamard),
        "totdev" => Some(Kind::Total),
        other => return Err(Error::invalid("kind", format!("unknown deviation {other:?}")).into()),
    };
    let estimator = crate::stability::Estimator {
        d: if family == Some(Kind::Hadamard) { 3 } else { 2 },
        overlapping: true,
        modified: family == Some(Kind::Modified),
        greenhall_only,
        total: family == Some(Kind::Total),
    };
    let (dev, conf) = interruptible(py, values.len().saturating_mul(ms.len().max(1)), |cancel| {
        let (dev, ph) = match family {
            None => crate::allan::oadev_with_phase(&values, 1.0, &ms, cancel)?,
            Some(k) => crate::family::of_rate(&values, k, &ms, cancel)?,
        };
        let conf =
            crate::stability::confidence(&ph, phase, &ms, estimator, alpha.as_deref(), level)?;
        Ok((dev, conf))
    })?;
    let dict = PyDict::new(py);
    dict.set_item(
        "dev",
        dev.iter().map(|o| o.0).collect::<Vec<_>>().into_pyarray(py),
    )?;
    dict.set_item(
        "n",
        dev.iter()
            .map(|o| o.1 as i64)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    dict.set_item(
        "alpha",
        conf.iter()
            .map(|c| i64::from(c.alpha))
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    dict.set_item(
        "identified",
        conf.iter()
            .map(|c| c.identified)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    dict.set_item(
        "edf",
        conf.iter()
            .map(|c| c.edf)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    dict.set_item(
        "lo",
        conf.iter()
            .map(|c| c.lo)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    dict.set_item(
        "hi",
        conf.iter()
            .map(|c| c.hi)
            .collect::<Vec<_>>()
            .into_pyarray(py),
    )?;
    Ok(dict)
}

/// The chi-square quantile.
#[pyfunction]
fn chi2_ppf(p: f64, df: f64) -> PyResult<f64> {
    Ok(crate::quantile::chi2_ppf(p, df)?)
}

/// The covariance (P x P) of a variance curve's points under a Gaussian noise model
/// (docs/theory.md, "Errors of the noise fits").
#[pyfunction]
#[pyo3(signature = (tau, n_values, method, m, blue_noise, noise, corr_time))]
#[allow(clippy::too_many_arguments)]
fn curve_covariance<'py>(
    py: Python<'py>,
    tau: PyReadonlyArray1<'py, f64>,
    n_values: Vec<usize>,
    method: &str,
    m: Option<Vec<usize>>,
    blue_noise: Option<(f64, f64, f64)>,
    noise: (f64, f64, f64),
    corr_time: Option<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let method = curve_method(method, m, blue_noise)?;
    let t = slice(&tau, "tau")?;
    let noise = Noise::new(noise.0, noise.1, noise.2)?;
    let p = n_values.len();
    let cov = interruptible(py, t.len().saturating_mul(p * p / 8 + 1), |cancel| {
        crate::curve_cov::curve_covariance(&t, &n_values, &method, &noise, corr_time, cancel)
    })?;
    matrix_out(py, (p, p), cov)
}

/// A fit in the data's units for Python: (coef, stderr, covariance or None).
type FittedOut<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Option<Bound<'py, PyArray2<f64>>>,
);

fn fitted_out(py: Python<'_>, fit: crate::fit_errors::Fitted) -> PyResult<FittedOut<'_>> {
    let p = fit.coef.len();
    let cov = fit.cov.map(|c| matrix_out(py, (p, p), c)).transpose()?;
    Ok((fit.coef.into_pyarray(py), fit.stderr.into_pyarray(py), cov))
}

/// The weighted non-negative fit of variances at unit scale, in the data's units, its
/// covariance the sandwich of the points' covariance when given (docs/theory.md, "Errors of
/// the noise fits"): (coef, stderr, cov or None).
#[pyfunction]
#[pyo3(signature = (design, variance, segments, extra_powers, points_cov=None, points_cov_unit=false))]
fn unit_fit<'py>(
    py: Python<'py>,
    design: PyReadonlyArray2<'py, f64>,
    variance: PyReadonlyArray1<'py, f64>,
    segments: Option<PyReadonlyArray1<'py, f64>>,
    extra_powers: (i32, i32, i32),
    points_cov: Option<PyReadonlyArray2<'py, f64>>,
    points_cov_unit: bool,
) -> PyResult<FittedOut<'py>> {
    use crate::fit_errors::{unit_fit, unit_solve, PointsCov};
    let (x, _) = design_rows(&design, "design")?;
    let v = slice(&variance, "variance")?;
    let k = optional_slice(&segments, "segments")?;
    let c = optional_matrix(&points_cov, "points_cov")?;
    let extra = [extra_powers.0, extra_powers.1, extra_powers.2];
    let fit = detach(py, || {
        let solved = unit_solve(&x, &v, k.as_deref())?;
        let given = c.as_deref().map(|c| {
            if points_cov_unit {
                PointsCov::Unit(c)
            } else {
                PointsCov::Data(c)
            }
        });
        unit_fit(&solved, k.as_deref(), &extra, given)
    })?;
    fitted_out(py, fit)
}

/// A curve's eq 5 and exact-design fits with their errors from the exact covariance of its
/// points, computed once (docs/theory.md, "Errors of the noise fits"): two (coef, stderr,
/// cov or None).
#[pyfunction]
#[allow(clippy::too_many_arguments)] // the curve's estimator and its points
fn curve_fits<'py>(
    py: Python<'py>,
    tau: PyReadonlyArray1<'py, f64>,
    n_values: Vec<usize>,
    method: &str,
    m: Option<Vec<usize>>,
    blue_noise: Option<(f64, f64, f64)>,
    points: [PyReadonlyArray1<'py, f64>; 5],
    bias_time: f64,
) -> PyResult<(FittedOut<'py>, FittedOut<'py>)> {
    let method = curve_method(method, m, blue_noise)?;
    let t = slice(&tau, "tau")?;
    let names = ["T", "variance", "segments", "design_a", "design_b"];
    let cols = points
        .iter()
        .zip(names)
        .map(|(a, name)| slice(a, name))
        .collect::<PyResult<Vec<_>>>()?;
    let p = n_values.len();
    let [table, exact] = interruptible(py, t.len().saturating_mul(p * p / 8 + 1), |cancel| {
        let curve = crate::fit_errors::CurvePoints {
            t: &cols[0],
            variance: &cols[1],
            segments: &cols[2],
            design_a: &cols[3],
            design_b: &cols[4],
        };
        crate::fit_errors::curve_fits(&t, &n_values, &method, &curve, bias_time, cancel)
    })?;
    Ok((fitted_out(py, table)?, fitted_out(py, exact)?))
}

/// The octave correlation table from Python: (alpha, correlations at 1..=5 octaves).
fn octave_table(table: Vec<(i32, [f64; 5])>) -> crate::allan_fit::OctaveCorrelation {
    let (alphas, rows) = table
        .into_iter()
        .map(|(a, c)| (a, [1.0, c[0], c[1], c[2], c[3], c[4]]))
        .unzip();
    crate::allan_fit::OctaveCorrelation { alphas, rows }
}

/// The correlation matrix of Allan variances at `taus` of noise types `alphas`
/// (docs/theory.md, "Allan variance").
#[pyfunction]
fn point_correlation<'py>(
    py: Python<'py>,
    taus: PyReadonlyArray1<'py, f64>,
    alphas: Vec<i32>,
    table: Vec<(i32, [f64; 5])>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let t = slice(&taus, "taus")?;
    let corr = crate::allan_fit::point_correlation(&t, &alphas, &octave_table(table))?;
    matrix_out(py, (t.len(), t.len()), corr)
}

/// (coef, cov, chi2) of an Allan fit.
type SquaresOut<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>, f64);

/// The EDF- and model-weighted non-negative fit of Allan variances, its covariance the
/// sandwich of the points' correlation when given: (coef, cov, chi2).
#[pyfunction]
#[pyo3(signature = (design, variance, edf=None, corr=None))]
fn allan_squares<'py>(
    py: Python<'py>,
    design: PyReadonlyArray2<'py, f64>,
    variance: PyReadonlyArray1<'py, f64>,
    edf: Option<PyReadonlyArray1<'py, f64>>,
    corr: Option<PyReadonlyArray2<'py, f64>>,
) -> PyResult<SquaresOut<'py>> {
    let (x, p) = design_rows(&design, "design")?;
    let v = slice(&variance, "variance")?;
    let k = optional_slice(&edf, "edf")?;
    let r = optional_matrix(&corr, "corr")?;
    let (coef, cov, chi2) = detach(py, || {
        crate::allan_fit::fit_squares(&x, &v, k.as_deref(), r.as_deref())
    })?;
    Ok((coef.into_pyarray(py), matrix_out(py, (p, p), cov)?, chi2))
}

/// The output of `allan_fit`: the terms left (positions), whether the correlated term is,
/// coef, cov, the first fit's (coef, stderr) of each term and of the last column.
type AllanFitOut<'py> = (
    Vec<usize>,
    bool,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
    Vec<(f64, f64)>,
    (f64, f64),
);

/// The IEEE 952 fit of an Allan variance with its terms at their bound dropped
/// (docs/theory.md, "Allan variance").
#[pyfunction]
#[allow(clippy::too_many_arguments)] // the fit's columns, points and their correlation
fn allan_fit<'py>(
    py: Python<'py>,
    design: PyReadonlyArray2<'py, f64>,
    variance: PyReadonlyArray1<'py, f64>,
    edf: Option<PyReadonlyArray1<'py, f64>>,
    taus: PyReadonlyArray1<'py, f64>,
    alphas: Option<Vec<i32>>,
    table: Vec<(i32, [f64; 5])>,
    mixed: Option<(Vec<usize>, Vec<usize>)>,
    term_alphas: Vec<i32>,
    q_n: Option<(usize, usize)>,
    markov: bool,
) -> PyResult<AllanFitOut<'py>> {
    let (x, _) = design_rows(&design, "design")?;
    let v = slice(&variance, "variance")?;
    let k = optional_slice(&edf, "edf")?;
    let t = slice(&taus, "taus")?;
    let table = octave_table(table);
    let problem = crate::allan_fit::AllanProblem {
        design: &x,
        v: &v,
        edf: k.as_deref(),
        taus: &t,
        alphas: alphas.as_deref(),
        table: &table,
        mixed: mixed.as_ref().map(|(m, n)| (m.as_slice(), n.as_slice())),
        term_alphas: &term_alphas,
        q_n,
        markov,
    };
    let fit = detach(py, || crate::allan_fit::allan_fit(&problem))?;
    let p = fit.coef.len();
    Ok((
        fit.names,
        fit.markov_on,
        fit.coef.into_pyarray(py),
        matrix_out(py, (p, p), fit.cov)?,
        fit.first,
        fit.last_first,
    ))
}

/// A curve's estimator from its name, windows and BLUE noise.
fn curve_method(
    method: &str,
    m: Option<Vec<usize>>,
    noise: Option<(f64, f64, f64)>,
) -> PyResult<CurveMethod> {
    Ok(match (method, m, noise) {
        ("mean", _, _) => CurveMethod::Mean,
        ("moving_average", Some(m), _) => CurveMethod::MovingAverage(m),
        ("parabolic", _, _) => CurveMethod::Parabolic,
        ("blue", _, Some((b2, r2, q2))) => CurveMethod::Blue(Noise::new(b2, r2, q2)?),
        (other, _, _) => {
            return Err(
                Error::invalid("method", format!("cannot make a curve with {other:?}")).into(),
            )
        }
    })
}

/// Student's t quantile.
#[pyfunction]
fn t_ppf(p: f64, nu: f64) -> PyResult<f64> {
    Ok(crate::quantile::t_ppf(p, nu)?)
}

/// Student's t quantiles of pairs `(p_i, nu_i)`, spread over the threads (each the number
/// `t_ppf` gives).
#[pyfunction]
fn t_ppf_many(py: Python<'_>, p: Vec<f64>, nu: Vec<f64>) -> PyResult<Vec<f64>> {
    if p.len() != nu.len() {
        return Err(Error::invalid("nu", "needs one value per p").into());
    }
    let out = detach_plain(py, || {
        crate::par::map(p.len(), |i| crate::quantile::t_ppf(p[i], nu[i]))
    })?;
    Ok(out.into_iter().collect::<crate::error::Result<_>>()?)
}

/// The REML noise of a record made of clean `segments` (docs/theory.md, "The noise of one
/// record"): a dict of sigma_r2, sigma_q2, cov (2 x 2 or None), dof, fit_samples, rate, rho.
#[pyfunction]
fn record_noise<'py>(
    py: Python<'py>,
    dtheta: PyReadonlyArray1<'py, f64>,
    tau: PyReadonlyArray1<'py, f64>,
    segments: Vec<(usize, usize)>,
) -> PyResult<Bound<'py, PyDict>> {
    let (d, t) = (slice(&dtheta, "dtheta")?, slice(&tau, "tau")?);
    let fit = interruptible(py, d.len(), |cancel| {
        crate::record_noise::record_noise(&d, &t, &segments, cancel)
    })?;
    let out = PyDict::new(py);
    out.set_item("sigma_r2", fit.sigma_r2)?;
    out.set_item("sigma_q2", fit.sigma_q2)?;
    match fit.cov {
        Some(c) => out.set_item("cov", matrix_out(py, (2, 2), c.to_vec())?)?,
        None => out.set_item("cov", py.None())?,
    }
    out.set_item("dof", fit.dof)?;
    out.set_item("fit_samples", fit.fit_samples)?;
    out.set_item("rate", fit.rate)?;
    out.set_item("rho", fit.rho)?;
    Ok(out)
}

/// The chi-square survival function (p-value).
#[pyfunction]
fn chi2_sf(x: f64, df: f64) -> PyResult<f64> {
    Ok(crate::quantile::chi2_sf(x, df)?)
}

/// The F survival function (p-value of a residual sum on an estimated scale).
#[pyfunction]
fn f_sf(x: f64, d1: f64, d2: f64) -> PyResult<f64> {
    Ok(crate::quantile::f_sf(x, d1, d2)?)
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
    m.add_function(wrap_pyfunction!(optimal_m_exact_many, m)?)?;
    m.add_function(wrap_pyfunction!(estimator_variance, m)?)?;
    m.add_function(wrap_pyfunction!(design_sums, m)?)?;
    m.add_function(wrap_pyfunction!(rate_and_design, m)?)?;
    m.add_function(wrap_pyfunction!(rates_and_designs, m)?)?;
    m.add_function(wrap_pyfunction!(rate_series, m)?)?;
    m.add_function(wrap_pyfunction!(noise_variance, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_records, m)?)?;
    m.add_function(wrap_pyfunction!(monte_carlo_blocks, m)?)?;
    m.add_function(wrap_pyfunction!(merge_moments, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_rate_table, m)?)?;
    m.add_function(wrap_pyfunction!(variance_curve, m)?)?;
    m.add_function(wrap_pyfunction!(fit_variances, m)?)?;
    m.add_function(wrap_pyfunction!(unit_fit, m)?)?;
    m.add_function(wrap_pyfunction!(curve_fits, m)?)?;
    m.add_function(wrap_pyfunction!(esd_test, m)?)?;
    m.add_function(wrap_pyfunction!(point_correlation, m)?)?;
    m.add_function(wrap_pyfunction!(allan_squares, m)?)?;
    m.add_function(wrap_pyfunction!(allan_fit, m)?)?;
    m.add_function(wrap_pyfunction!(nnls, m)?)?;
    m.add_function(wrap_pyfunction!(oadev, m)?)?;
    m.add_function(wrap_pyfunction!(edf_greenhall, m)?)?;
    m.add_function(wrap_pyfunction!(edf_white_pm_fm, m)?)?;
    m.add_function(wrap_pyfunction!(skew_white_fm_blocks, m)?)?;
    m.add_function(wrap_pyfunction!(standard_normals, m)?)?;
    m.add_function(wrap_pyfunction!(interval_scan, m)?)?;
    m.add_function(wrap_pyfunction!(detect_period, m)?)?;
    m.add_function(wrap_pyfunction!(few_value_quantiles, m)?)?;
    m.add_function(wrap_pyfunction!(repeated_rows, m)?)?;
    m.add_function(wrap_pyfunction!(all_finite_from, m)?)?;
    m.add_function(wrap_pyfunction!(spike_scan, m)?)?;
    m.add_function(wrap_pyfunction!(read_csv_columns, m)?)?;
    m.add_function(wrap_pyfunction!(noise_ids, m)?)?;
    m.add_function(wrap_pyfunction!(deviation_confidence, m)?)?;
    m.add_function(wrap_pyfunction!(chi2_ppf, m)?)?;
    m.add_function(wrap_pyfunction!(chi2_sf, m)?)?;
    m.add_function(wrap_pyfunction!(f_sf, m)?)?;
    m.add_function(wrap_pyfunction!(gap_variances, m)?)?;
    m.add_function(wrap_pyfunction!(t_ppf, m)?)?;
    m.add_function(wrap_pyfunction!(t_ppf_many, m)?)?;
    m.add_function(wrap_pyfunction!(curve_covariance, m)?)?;
    m.add_function(wrap_pyfunction!(record_noise, m)?)?;
    m.add_function(wrap_pyfunction!(bootstrap_fits, m)?)?;
    m.add_class::<Stop>()?;
    m.add_class::<CheckedArrays>()?;
    m.add_function(wrap_pyfunction!(checked_count, m)?)?;
    m.add_function(wrap_pyfunction!(watch, m)?)?;
    m.add("BLOCK_REPS", simulate::BLOCK_REPS)?;
    m.add("BLOCK_SAMPLES", crate::allan::BLOCK)?;
    // the one source of the version: Cargo.toml (maturin gives it to the wheel's metadata)
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
