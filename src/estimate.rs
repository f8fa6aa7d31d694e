//! The static-rate estimators: every one is `sum(w * dtheta) / sum(w * tau)` for a
//! weight vector `w >= 0` (SPEC 2.1), so one batched kernel serves them all.

use ndarray::{ArrayView1, ArrayView2};
use rayon::prelude::*;

use crate::error::{check_finite, check_positive, Error, Result};

/// Rows are estimated in parallel when the record batch holds more samples than this.
const PARALLEL_MIN_SAMPLES: usize = 1 << 16;

/// The interval times of a batch of records.
#[derive(Debug, Clone, Copy)]
pub enum Tau<'a> {
    /// One interval time for every sample.
    Scalar(f64),
    /// One `(N,)` pattern shared by every row.
    Pattern(ArrayView1<'a, f64>),
    /// One interval time per sample, shape `(R, N)`.
    Full(ArrayView2<'a, f64>),
}

impl Tau<'_> {
    /// Checks that every interval time is finite and > 0 and that the shape fits `(rows, n)`.
    pub fn validate(&self, rows: usize, n: usize) -> Result<()> {
        match self {
            Tau::Scalar(t) => check_positive("tau", std::iter::once(t)),
            Tau::Pattern(t) => {
                if t.len() != n {
                    return Err(Error::invalid(
                        "tau",
                        format!(
                            "has length {} but dtheta has {n} samples per record",
                            t.len()
                        ),
                    ));
                }
                check_positive("tau", t.iter())
            }
            Tau::Full(t) => {
                if t.dim() != (rows, n) {
                    return Err(Error::invalid(
                        "tau",
                        format!("has shape {:?} but dtheta has shape ({rows}, {n})", t.dim()),
                    ));
                }
                check_positive("tau", t.iter())
            }
        }
    }
}

/// Number of moving-average windows that hold sample `i` (1-based): `min(i, M, P, N+1-i)`.
#[inline]
pub fn ma_weight(i: usize, n: usize, m: usize) -> f64 {
    let p = n + 1 - m;
    i.min(m).min(p).min(n + 1 - i) as f64
}

/// Checks `n >= 1` and `1 <= m <= n`.
pub fn check_m(n: usize, m: usize) -> Result<()> {
    if n == 0 {
        return Err(Error::invalid("n", "must be >= 1"));
    }
    if m == 0 || m > n {
        return Err(Error::invalid("m", format!("must be in 1..={n}, got {m}")));
    }
    Ok(())
}

/// Weights of the mean estimator (eq 3): all ones.
pub fn mean_weights(n: usize) -> Result<Vec<f64>> {
    if n == 0 {
        return Err(Error::invalid("n", "must be >= 1"));
    }
    Ok(vec![1.0; n])
}

/// Weights of the moving average of eq 7-8 with `m` windows of `P = n - m + 1` samples.
pub fn moving_average_weights(n: usize, m: usize) -> Result<Vec<f64>> {
    check_m(n, m)?;
    Ok((1..=n).map(|i| ma_weight(i, n, m)).collect())
}

/// The triangle ("Lambda") weights `min(i, n+1-i)`: the moving average with `M = net[(n+1)/2]`.
pub fn triangle_weights(n: usize) -> Result<Vec<f64>> {
    moving_average_weights(n, n.div_ceil(2).max(1))
}

/// The parabolic ("Omega") weights `i (n+1-i)`: the least-squares slope of the accumulated angle.
pub fn parabolic_weights(n: usize) -> Result<Vec<f64>> {
    if n == 0 {
        return Err(Error::invalid("n", "must be >= 1"));
    }
    Ok((1..=n).map(|i| (i as f64) * ((n + 1 - i) as f64)).collect())
}

/// Checks a user weight vector: length `n`, finite, `>= 0`, not all zero.
pub fn check_weights(w: &[f64], n: usize) -> Result<()> {
    if w.len() != n {
        return Err(Error::invalid(
            "w",
            format!(
                "has length {} but dtheta has {n} samples per record",
                w.len()
            ),
        ));
    }
    check_finite("w", w)?;
    if let Some(i) = w.iter().position(|&v| v < 0.0) {
        return Err(Error::invalid(
            "w",
            format!("must be >= 0, got {} at index {i}", w[i]),
        ));
    }
    if !w.iter().any(|&v| v > 0.0) {
        return Err(Error::invalid("w", "must have at least one weight > 0"));
    }
    Ok(())
}

/// Lanes of the dot-product kernels: each row's sum is accumulated in this many
/// interleaved partial sums, combined as `((l0 + l2) + (l1 + l3)) + tail`, the same way in
/// every kernel, so a row's result does not depend on which kernel or grouping computed it.
const LANES: usize = 4;

#[inline]
fn combine(acc: [f64; LANES], tail: f64) -> f64 {
    ((acc[0] + acc[2]) + (acc[1] + acc[3])) + tail
}

/// `sum(a * b)`.
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; LANES];
    let mut ca = a.chunks_exact(LANES);
    let mut cb = b.chunks_exact(LANES);
    for (x, y) in (&mut ca).zip(&mut cb) {
        for k in 0..LANES {
            acc[k] += x[k] * y[k];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        tail += x * y;
    }
    combine(acc, tail)
}

/// Rows per group of the batched kernel.
const GROUP: usize = 8;
/// How far ahead (in f64) the batched kernel prefetches each row.
const PREFETCH_AHEAD: usize = 128;

/// A cache hint; never dereferences, so any address is fine.
#[inline(always)]
fn prefetch(p: *const f64) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: prefetch is a hint that does not access memory and cannot fault.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p as *const i8);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// `dot(w, row)` for `GROUP` rows at once: `w` is read once for the group (the trick of
/// BLAS gemv), and each row's result is bit-identical to `dot(w, row)`.
#[inline(always)]
fn dot_rows_generic(w: &[f64], rows: &[&[f64]; GROUP]) -> [f64; GROUP] {
    let n = w.len();
    let rows: [&[f64]; GROUP] = rows.map(|r| &r[..n]);
    let mut acc = [[0.0f64; LANES]; GROUP];
    let chunks = n / LANES;
    for c in 0..chunks {
        let base = c * LANES;
        if c % 2 == 0 {
            // software prefetch, as BLAS does: the hardware prefetchers lose track of
            // GROUP + 1 streams once the data is out of cache
            for row in rows.iter() {
                prefetch(row.as_ptr().wrapping_add(base + PREFETCH_AHEAD));
            }
        }
        let wc = &w[base..base + LANES];
        for (r, row) in rows.iter().enumerate() {
            let xc = &row[base..base + LANES];
            for k in 0..LANES {
                acc[r][k] += wc[k] * xc[k];
            }
        }
    }
    let mut out = [0.0; GROUP];
    for (r, row) in rows.iter().enumerate() {
        let mut tail = 0.0;
        for i in chunks * LANES..n {
            tail += w[i] * row[i];
        }
        out[r] = combine(acc[r], tail);
    }
    out
}

/// The same compiled for AVX2 (wider loads; separate multiply and add as in the generic
/// code, so the results are identical).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn dot_rows_avx2(w: &[f64], rows: &[&[f64]; GROUP]) -> [f64; GROUP] {
    dot_rows_generic(w, rows)
}

#[inline]
fn dot_rows(w: &[f64], rows: &[&[f64]; GROUP]) -> [f64; GROUP] {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { dot_rows_avx2(w, rows) };
    }
    dot_rows_generic(w, rows)
}

/// `sum(w * x)` over a possibly strided row; a strided row is gathered first so that the
/// summation order, and so the result, is the same as for a contiguous array.
#[inline]
fn dot_view(w: &[f64], x: ArrayView1<f64>) -> f64 {
    match x.as_slice() {
        Some(s) => dot(w, s),
        None => dot(w, &x.to_vec()),
    }
}

/// `sum(w * row)` of every row, `GROUP` rows at a time when rows are contiguous, in
/// parallel above a size threshold.
fn row_dots(w: &[f64], x: ArrayView2<f64>) -> Vec<f64> {
    let (rows, n) = x.dim();
    let slices: Option<Vec<&[f64]>> = (0..rows).map(|r| x.row(r).to_slice()).collect();
    let Some(slices) = slices else {
        let each = |r: usize| dot_view(w, x.row(r));
        return if rows * n >= PARALLEL_MIN_SAMPLES {
            (0..rows).into_par_iter().map(each).collect()
        } else {
            (0..rows).map(each).collect()
        };
    };
    let group = |g: &[&[f64]]| -> Vec<f64> {
        let mut out = Vec::with_capacity(g.len());
        let mut groups = g.chunks_exact(GROUP);
        for q in &mut groups {
            let q: &[&[f64]; GROUP] = q
                .try_into()
                .unwrap_or_else(|_| unreachable!("chunks_exact"));
            out.extend(dot_rows(w, q));
        }
        out.extend(groups.remainder().iter().map(|r| dot(w, r)));
        out
    };
    if rows * n < PARALLEL_MIN_SAMPLES {
        return group(&slices);
    }
    // tasks of whole groups holding at least PARALLEL_MIN_SAMPLES / 4 samples
    let per_task = (PARALLEL_MIN_SAMPLES / 4 / n.max(1)).max(1).div_ceil(GROUP) * GROUP;
    slices.par_chunks(per_task).flat_map_iter(group).collect()
}

/// Estimates the static rate of every row of `dtheta` with weights `w`:
/// `sum(w * dtheta) / sum(w * tau)` (SPEC 2.1). Rows run in parallel above a size threshold.
pub fn weighted_rates(dtheta: ArrayView2<f64>, tau: Tau, w: &[f64]) -> Result<Vec<f64>> {
    let (rows, n) = dtheta.dim();
    if rows == 0 || n == 0 {
        return Err(Error::invalid(
            "dtheta",
            format!("is empty (shape ({rows}, {n})); a record needs at least one sample"),
        ));
    }
    check_weights(w, n)?;
    tau.validate(rows, n)?;
    // sum(w * tau) is shared by all rows unless tau has one row per record.
    let shared_denominator = match tau {
        Tau::Scalar(t) => Some(t * w.iter().sum::<f64>()),
        Tau::Pattern(t) => Some(dot_view(w, t)),
        Tau::Full(_) => None,
    };
    let numerators = row_dots(w, dtheta);
    let rates: Vec<f64> = match (shared_denominator, tau) {
        (Some(den), _) => numerators.iter().map(|num| num / den).collect(),
        (None, Tau::Full(t)) => numerators
            .iter()
            .zip(row_dots(w, t))
            .map(|(num, den)| num / den)
            .collect(),
        (None, _) => unreachable!("tau without a shared denominator is Full"),
    };
    // A NaN or inf anywhere in a row makes its weighted sum non-finite (weights are finite
    // and NaN/inf propagate through products and sums), so checking the results suffices;
    // only then is the record scanned to name the first bad value.
    if let Some(r) = rates.iter().position(|v| !v.is_finite()) {
        let row = dtheta.row(r);
        if let Some(c) = row.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                arg: "dtheta",
                index: r * n + c,
            });
        }
        return Err(Error::invalid(
            "dtheta",
            format!("row {r}: the weighted sum overflows; rescale the data"),
        ));
    }
    Ok(rates)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::{array, Array2};

    #[test]
    fn ma_weights_are_the_window_counts() {
        // N = 5, M = 2 -> windows [1..4], [2..5]
        assert_eq!(
            moving_average_weights(5, 2).unwrap(),
            vec![1.0, 2.0, 2.0, 2.0, 1.0]
        );
        assert_eq!(moving_average_weights(5, 1).unwrap(), vec![1.0; 5]);
        assert_eq!(triangle_weights(5).unwrap(), vec![1.0, 2.0, 3.0, 2.0, 1.0]);
        assert_eq!(triangle_weights(4).unwrap(), vec![1.0, 2.0, 2.0, 1.0]);
        assert_eq!(parabolic_weights(3).unwrap(), vec![3.0, 4.0, 3.0]);
        for n in 1..30 {
            for m in 1..=n {
                let w = moving_average_weights(n, m).unwrap();
                let total: f64 = w.iter().sum();
                assert_eq!(total, (m * (n + 1 - m)) as f64);
                assert_eq!(w, moving_average_weights(n, n + 1 - m).unwrap());
            }
        }
    }

    #[test]
    fn bad_m_and_n_are_errors() {
        assert_eq!(check_m(5, 0).unwrap_err().arg(), "m");
        assert_eq!(check_m(5, 6).unwrap_err().arg(), "m");
        assert_eq!(check_m(0, 1).unwrap_err().arg(), "n");
        assert!(mean_weights(0).is_err());
        assert!(parabolic_weights(0).is_err());
    }

    #[test]
    fn noise_free_data_gives_the_rate() {
        let tau = array![1.0, 2.0, 3.0, 4.0, 1.0, 2.0, 3.0, 4.0];
        let omega = 7.25;
        let d = Array2::from_shape_fn((3, 8), |(_, j)| omega * tau[j]);
        for m in 1..=8 {
            let w = moving_average_weights(8, m).unwrap();
            for r in weighted_rates(d.view(), Tau::Pattern(tau.view()), &w).unwrap() {
                assert!((r - omega).abs() < 1e-12 * omega);
            }
        }
    }

    #[test]
    fn equals_eq_8_for_constant_tau() {
        let d = array![[1.0, 3.0, 2.0, 5.0, 4.0]];
        let (n, m, tau) = (5usize, 2usize, 0.5);
        let p = n - m + 1;
        let f: f64 = (0..m)
            .map(|k| d.row(0).slice(ndarray::s![k..k + p]).sum() / p as f64)
            .sum();
        let eq8 = f / (m as f64 * tau);
        let w = moving_average_weights(n, m).unwrap();
        let r = weighted_rates(d.view(), Tau::Scalar(tau), &w).unwrap()[0];
        assert!((r - eq8).abs() < 1e-14);
    }

    #[test]
    fn strided_rows_match_contiguous() {
        let big = Array2::from_shape_fn((4, 20), |(i, j)| (i * 31 + j * 7) as f64 % 11.0);
        let view = big.slice(ndarray::s![.., ..;2]);
        let owned = view.to_owned();
        let w = moving_average_weights(10, 3).unwrap();
        let a = weighted_rates(view, Tau::Scalar(1.0), &w).unwrap();
        let b = weighted_rates(owned.view(), Tau::Scalar(1.0), &w).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn bad_input_is_named() {
        let d = array![[1.0, f64::NAN, 2.0]];
        let w = [1.0; 3];
        let e = weighted_rates(d.view(), Tau::Scalar(1.0), &w).unwrap_err();
        assert_eq!(
            e,
            Error::NonFinite {
                arg: "dtheta",
                index: 1
            }
        );
        let d = array![[1.0, 2.0, 2.0]];
        assert_eq!(
            weighted_rates(d.view(), Tau::Scalar(0.0), &w)
                .unwrap_err()
                .arg(),
            "tau"
        );
        assert_eq!(
            weighted_rates(d.view(), Tau::Scalar(1.0), &[1.0, -1.0, 1.0])
                .unwrap_err()
                .arg(),
            "w"
        );
        let tau = array![1.0, 2.0];
        assert_eq!(
            weighted_rates(d.view(), Tau::Pattern(tau.view()), &w)
                .unwrap_err()
                .arg(),
            "tau"
        );
        let empty = Array2::<f64>::zeros((1, 0));
        assert_eq!(
            weighted_rates(empty.view(), Tau::Scalar(1.0), &[])
                .unwrap_err()
                .arg(),
            "dtheta"
        );
    }

    #[test]
    fn parallel_path_matches_serial() {
        let d = Array2::from_shape_fn((600, 160), |(i, j)| {
            ((i * 7919 + j * 104729) % 1000) as f64 * 1e-3
        });
        let w = moving_average_weights(160, 13).unwrap();
        let all = weighted_rates(d.view(), Tau::Scalar(2.0), &w).unwrap();
        for r in [0, 299, 599] {
            let one =
                weighted_rates(d.slice(ndarray::s![r..r + 1, ..]), Tau::Scalar(2.0), &w).unwrap();
            assert_eq!(one[0], all[r]);
        }
    }
}
