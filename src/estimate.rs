//! The static-rate estimators: every one is `sum(w * dtheta) / sum(w * tau)` for a
//! weight vector `w >= 0` (docs/theory.md, "Estimators"), so one batched kernel serves
//! them all.

use ndarray::{ArrayView1, ArrayView2};

use crate::error::{
    all_finite_from, check_alloc, check_finite, check_positive, check_positive_slice, filled,
    Error, Result,
};
use crate::scale::{exponent, finite_max_abs, ldexp};

/// Rows are estimated in parallel when the record batch holds more samples than this
/// (2 MB, ~80 us on one core: below it, handing out tasks costs more than it saves).
const PARALLEL_MIN_SAMPLES: usize = 2 * TASK_MIN_SAMPLES;
/// Smallest parallel task, in samples: 1 MB keeps each thread on one long stream for the
/// prefetchers (measured on (20000, 160) from rest: 1.45 ms at 1 MB, 1.8 ms at 256 kB, and
/// 1.5 ms at 2 MB, where too few tasks are left to balance).
const TASK_MIN_SAMPLES: usize = 1 << 17;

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
                check_tau_values(t.as_slice(), || check_positive("tau", t.iter()))
            }
            Tau::Full(t) => {
                if t.dim() != (rows, n) {
                    return Err(Error::invalid(
                        "tau",
                        format!("has shape {:?} but dtheta has shape ({rows}, {n})", t.dim()),
                    ));
                }
                check_tau_values(t.as_slice(), || check_positive("tau", t.iter()))
            }
        }
    }
}

/// The vectorised check of contiguous interval times, with `located` (which names the
/// first bad value) only when it fails or the times are strided.
fn check_tau_values(
    contiguous: Option<&[f64]>,
    located: impl FnOnce() -> Result<()>,
) -> Result<()> {
    match contiguous {
        Some(s) => check_positive_slice("tau", s),
        None => located(),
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
    filled("n", n, 1.0)
}

/// Weights of the moving average of eq 7-8 with `m` windows of `P = n - m + 1` samples.
pub fn moving_average_weights(n: usize, m: usize) -> Result<Vec<f64>> {
    check_m(n, m)?;
    check_alloc("n", n as u128, 8)?;
    // min(i, n + 1 - i, top): the plateau filled at once, then the two ramps (they cannot
    // meet, top <= (n + 1) / 2)
    let top = m.min(n + 1 - m);
    let mut w = vec![top as f64; n];
    for i in 1..top {
        w[i - 1] = i as f64;
        w[n - i] = i as f64;
    }
    Ok(w)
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
    check_alloc("n", n as u128, 8)?;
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
    if all_finite_from(w, 0.0, false) && w.iter().any(|&v| v > 0.0) {
        return Ok(());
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
pub(crate) fn combine(acc: [f64; LANES], tail: f64) -> f64 {
    ((acc[0] + acc[2]) + (acc[1] + acc[3])) + tail
}

/// `sum(a * b)` over the common length.
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    dot_rows::<1>(&a[..n], &[&b[..n]], PREFETCH_AHEAD)[0]
}

/// `sum(a)` in `LANES` partial sums (a plain `sum()` is one chain of dependent adds).
pub fn lane_sum(a: &[f64]) -> f64 {
    let mut acc = [0.0f64; LANES];
    let mut chunks = a.chunks_exact(LANES);
    for c in &mut chunks {
        for k in 0..LANES {
            acc[k] += c[k];
        }
    }
    combine(acc, chunks.remainder().iter().sum())
}

/// `(lane_sum(a), the least value)` in one pass (the sum's order is `lane_sum`'s).
pub fn lane_sum_min(a: &[f64]) -> (f64, f64) {
    let (mut acc, mut low) = ([0.0f64; LANES], [f64::INFINITY; LANES]);
    let mut chunks = a.chunks_exact(LANES);
    for c in &mut chunks {
        for k in 0..LANES {
            acc[k] += c[k];
            low[k] = low[k].min(c[k]);
        }
    }
    let rest = chunks.remainder();
    let least = rest
        .iter()
        .fold(low.iter().fold(f64::INFINITY, |m, &v| m.min(v)), |m, &v| {
            m.min(v)
        });
    (combine(acc, rest.iter().sum()), least)
}

/// The `lane_sum` of `a` times `f` (a power of two), without storing the products.
pub fn scaled_lane_sum(a: &[f64], f: f64) -> f64 {
    let mut acc = [0.0f64; LANES];
    let mut chunks = a.chunks_exact(LANES);
    for c in &mut chunks {
        for k in 0..LANES {
            acc[k] += c[k] * f;
        }
    }
    let tail = chunks.remainder().iter().map(|&x| x * f).sum();
    combine(acc, tail)
}

/// Rows per group of the batched kernel.
const GROUP: usize = 8;
/// How far ahead (in f64) the kernel prefetches each long row (measured best for rows of
/// 10^5 samples from DRAM: 14 GB/s against 12.6 without).
const PREFETCH_AHEAD: isize = 256;
/// Rows up to this long are prefetched at the same place in the next group's rows instead
/// (a prefetch within a short row only fetches what the next row's stream fetches anyway;
/// measured 12.1 GB/s against 9.7 on (20000, 160) from DRAM, one core).
const SHORT_ROW: usize = 2048;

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

/// `dot(w, row)` for `G` rows at once (`w.len()` samples of each): `w` is read once for
/// the group (the trick of BLAS gemv). Lane `k` of a row sums the products at indices
/// `k mod LANES`, then `combine`: the arithmetic of every kernel below.
#[inline(always)]
fn dot_rows_generic<const G: usize>(w: &[f64], rows: &[&[f64]; G]) -> [f64; G] {
    let n = w.len();
    let rows: [&[f64]; G] = rows.map(|r| &r[..n]);
    let mut acc = [[0.0f64; LANES]; G];
    let chunks = n / LANES;
    for c in 0..chunks {
        let base = c * LANES;
        let wc = &w[base..base + LANES];
        for (r, row) in rows.iter().enumerate() {
            let xc = &row[base..base + LANES];
            for k in 0..LANES {
                acc[r][k] += wc[k] * xc[k];
            }
        }
    }
    let mut out = [0.0; G];
    for (r, row) in rows.iter().enumerate() {
        let mut tail = 0.0;
        for i in chunks * LANES..n {
            tail += w[i] * row[i];
        }
        out[r] = combine(acc[r], tail);
    }
    out
}

/// The same with AVX2 intrinsics: one 4-lane register per row and a separate multiply
/// and add (no FMA), so the results are bit-identical to the generic kernel. LLVM does not
/// vectorise the generic loop across rows, hence the intrinsics; the software prefetch (one
/// cache line per row every 8 samples, `ahead` f64 past the current one) keeps the G + 1
/// streams fed from L3/DRAM.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn dot_rows_avx2<const G: usize>(w: &[f64], rows: &[&[f64]; G], ahead: isize) -> [f64; G] {
    use std::arch::x86_64::*;
    let n = w.len();
    assert!(rows.iter().all(|r| r.len() >= n), "rows shorter than w");
    let chunks = n / LANES;
    let wp = w.as_ptr();
    let rp: [*const f64; G] = rows.map(|r| r.as_ptr());
    let mut acc = [_mm256_setzero_pd(); G];
    for c in 0..chunks {
        let base = c * LANES;
        if c % 2 == 0 {
            for p in rp {
                prefetch(p.wrapping_add(base).wrapping_offset(ahead));
            }
        }
        // SAFETY: base + LANES <= n <= the length of w and of every row (asserted above).
        let wv = unsafe { _mm256_loadu_pd(wp.add(base)) };
        for r in 0..G {
            let xv = unsafe { _mm256_loadu_pd(rp[r].add(base)) };
            acc[r] = _mm256_add_pd(acc[r], _mm256_mul_pd(wv, xv));
        }
    }
    let mut out = [0.0; G];
    for (r, row) in rows.iter().enumerate() {
        let mut lanes = [0.0f64; LANES];
        // SAFETY: lanes holds LANES = 4 f64.
        unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), acc[r]) };
        let mut tail = 0.0;
        for i in chunks * LANES..n {
            tail += w[i] * row[i];
        }
        out[r] = combine(lanes, tail);
    }
    out
}

/// `dot(w, row)` for each of `G` rows, on the fastest kernel this CPU has.
#[inline]
fn dot_rows<const G: usize>(w: &[f64], rows: &[&[f64]; G], ahead: isize) -> [f64; G] {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { dot_rows_avx2(w, rows, ahead) };
    }
    let _ = ahead;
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

/// `sum(w * row)` of rows `first..first + out.len()` of `x` into `out`, `GROUP` rows at a
/// time through the batched kernel where the rows are contiguous, one by one where not.
fn group_dots(w: &[f64], x: ArrayView2<f64>, first: usize, out: &mut [f64]) {
    let (_, n) = x.dim();
    let row_stride = x.strides()[0];
    let ahead = if n <= SHORT_ROW && row_stride > 0 {
        row_stride * GROUP as isize
    } else {
        PREFETCH_AHEAD
    };
    let row = |r: usize| x.row(first + r);
    let mut outs = out.chunks_exact_mut(GROUP);
    let mut r0 = 0;
    for o in &mut outs {
        let slices: [Option<&[f64]>; GROUP] = std::array::from_fn(|k| row(r0 + k).to_slice());
        if slices.iter().all(Option::is_some) {
            o.copy_from_slice(&dot_rows(w, &slices.map(Option::unwrap_or_default), ahead));
        } else {
            for (k, v) in o.iter_mut().enumerate() {
                *v = dot_view(w, row(r0 + k));
            }
        }
        r0 += GROUP;
    }
    for (k, o) in outs.into_remainder().iter_mut().enumerate() {
        *o = dot_view(w, row(r0 + k));
    }
}

/// `sum(w * row)` of every row, in parallel above a size threshold (the calling thread
/// works too, see `par`); tasks are whole groups written into their own part of `out`.
fn row_dots(w: &[f64], x: ArrayView2<f64>) -> Vec<f64> {
    let (rows, n) = x.dim();
    let mut out = vec![0.0; rows];
    if rows <= GROUP || rows * n < PARALLEL_MIN_SAMPLES {
        group_dots(w, x, 0, &mut out);
        return out;
    }
    let per_task = TASK_MIN_SAMPLES.div_ceil(n.max(1)).div_ceil(GROUP) * GROUP;
    crate::par::for_each_chunk(&mut out, per_task, |task, o| {
        group_dots(w, x, task * per_task, o);
    });
    out
}

/// Estimates the static rate of every row of `dtheta` with weights `w`:
/// `sum(w * dtheta) / sum(w * tau)` (docs/theory.md, "Estimators"). Rows run in parallel
/// above a size threshold.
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
    // Weights far from order one are brought to it first (they cancel in the ratio).
    let w_scaled;
    let w = match crate::scale::shift_for(crate::lanes::max_of(w)) {
        0 => w,
        shift => {
            w_scaled = crate::scale::scaled(w, shift).into_owned();
            &w_scaled[..]
        }
    };
    // sum(w * tau) is shared by all rows unless tau has one row per record.
    let shared_denominator = match tau {
        Tau::Scalar(t) => Some(t * lane_sum(w)),
        Tau::Pattern(t) => Some(dot_view(w, t)),
        Tau::Full(_) => None,
    };
    let mut rates = row_dots(w, dtheta);
    let row_denominators = match tau {
        Tau::Full(t) => Some(row_dots(w, t)),
        _ => None,
    };
    // The common case in one vectorised pass: every sum safe, every quotient finite.
    let count_safe = |v: &[f64]| v.iter().map(|&x| is_safe_sum(x) as usize).sum::<usize>();
    let sums_safe = match (&row_denominators, shared_denominator) {
        (Some(dens), _) => count_safe(&rates) + count_safe(dens) == 2 * rows,
        (None, Some(den)) => is_safe_sum(den) && count_safe(&rates) == rows,
        (None, None) => unreachable!("tau without a shared denominator is Full"),
    };
    if sums_safe {
        match (&row_denominators, shared_denominator) {
            (Some(dens), _) => rates.iter_mut().zip(dens).for_each(|(r, d)| *r /= d),
            (_, Some(den)) => rates.iter_mut().for_each(|r| *r /= den),
            (None, None) => unreachable!("tau without a shared denominator is Full"),
        }
        if rates.iter().map(|r| r.is_finite() as usize).sum::<usize>() == rows {
            return Ok(rates);
        }
        // a quotient overflowed: recompute the sums of those rows below
        let mut again = row_dots(w, dtheta);
        std::mem::swap(&mut rates, &mut again);
    }
    for (r, rate) in rates.iter_mut().enumerate() {
        let num = *rate;
        let den = match (&row_denominators, shared_denominator) {
            (Some(dens), _) => dens[r],
            (None, Some(den)) => den,
            (None, None) => unreachable!("tau without a shared denominator is Full"),
        };
        *rate = if is_safe_sum(num) && is_safe_sum(den) && (num / den).is_finite() {
            num / den
        } else {
            // A NaN or inf in a row makes its sum non-finite (weights are finite), so only
            // such rows, and those whose sums overflowed or fell towards the subnormals,
            // are looked at again: named if bad, else estimated at unit scale.
            rescaled_rate(dtheta, tau, w, r)?
        };
    }
    Ok(rates)
}

/// Below this magnitude (about 2^-300) a sum may have lost digits to subnormal products.
const SUM_TINY: f64 = 1e-90;

/// A sum that neither overflowed nor fell to where subnormal products lose digits.
/// Branch-free (`&`, not `contains`'s `&&`) so that the counting passes vectorise.
#[inline(always)]
#[allow(clippy::manual_range_contains)]
pub(crate) fn is_safe_sum(x: f64) -> bool {
    let a = x.abs();
    (a >= SUM_TINY) & (a < f64::INFINITY)
}

/// The rate of row `r` with its record and interval times each brought to order one by a
/// power of two, so that nothing overflows or underflows in the sums (docs/theory.md, "Scale").
fn rescaled_rate(dtheta: ArrayView2<f64>, tau: Tau, w: &[f64], r: usize) -> Result<f64> {
    let n = w.len();
    let row = dtheta.row(r).to_vec();
    let Some(max_d) = finite_max_abs(&row) else {
        let c = row.iter().position(|v| !v.is_finite()).unwrap_or(0);
        return Err(Error::NonFinite {
            arg: "dtheta",
            index: r * n + c,
        });
    };
    if max_d == 0.0 {
        return Ok(0.0);
    }
    let (ed, et) = (exponent(max_d), tau_exponent(tau, r));
    let d: Vec<f64> = row.iter().map(|&v| ldexp(v, -ed)).collect();
    let num = dot(w, &d);
    let den = match tau {
        Tau::Scalar(t) => ldexp(t, -et) * lane_sum(w),
        Tau::Pattern(t) => dot(w, &t.iter().map(|&v| ldexp(v, -et)).collect::<Vec<_>>()),
        Tau::Full(t) => dot(
            w,
            &t.row(r).iter().map(|&v| ldexp(v, -et)).collect::<Vec<_>>(),
        ),
    };
    let rate = ldexp(num / den, ed - et);
    if !rate.is_finite() {
        return Err(Error::invalid(
            "dtheta",
            format!("row {r}: the rate overflows the float range (|rate| > 1.8e308)"),
        ));
    }
    Ok(rate)
}

/// The binary exponent of the largest interval time of row `r`.
fn tau_exponent(tau: Tau, r: usize) -> i32 {
    let max = match tau {
        Tau::Scalar(t) => t,
        Tau::Pattern(t) => t.iter().fold(0.0, |m: f64, &v| m.max(v)),
        Tau::Full(t) => t.row(r).iter().fold(0.0, |m: f64, &v| m.max(v)),
    };
    exponent(max)
}

#[cfg(test)]
mod tests {
    /// The fused passes give `lane_sum` and `min_of` (of `scale_all`'s values) bit for bit.
    #[test]
    fn fused_sums_equal_the_passes() {
        for len in 0..23usize {
            let v: Vec<f64> = (0..len)
                .map(|i| ((i * 7919) % 31) as f64 * 0.3 - 4.0)
                .collect();
            let (sum, least) = lane_sum_min(&v);
            assert_eq!(sum.to_bits(), lane_sum(&v).to_bits(), "{len}");
            assert_eq!(least.to_bits(), crate::lanes::min_of(&v).to_bits(), "{len}");
            let total = scaled_lane_sum(&v, 0.125);
            let want = crate::scale::scale_all(&v, -3);
            assert_eq!(total.to_bits(), lane_sum(&want).to_bits(), "{len}");
        }
    }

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
                let counts: Vec<f64> = (1..=n).map(|i| ma_weight(i, n, m)).collect();
                assert_eq!(w, counts, "n = {n}, m = {m}");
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
    fn strided_and_reversed_batches_match_contiguous_in_parallel() {
        let rows = 2 * PARALLEL_MIN_SAMPLES / 160 + 5;
        let big =
            Array2::from_shape_fn((rows, 320), |(i, j)| ((i * 31 + j * 7) % 101) as f64 - 50.0);
        let w = moving_average_weights(160, 40).unwrap();
        for view in [
            big.slice(ndarray::s![.., ..;2]),
            big.slice(ndarray::s![..;-1, 10..170]),
            big.slice(ndarray::s![..;3, 160..]),
        ] {
            let owned = view.to_owned();
            let a = weighted_rates(view, Tau::Scalar(1.5), &w).unwrap();
            let b = weighted_rates(owned.view(), Tau::Scalar(1.5), &w).unwrap();
            assert_eq!(a, b);
            let one =
                weighted_rates(owned.slice(ndarray::s![7..8, ..]), Tau::Scalar(1.5), &w).unwrap();
            assert_eq!(one[0], a[7]);
        }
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
    fn every_kernel_gives_the_same_bits() {
        // values of very different magnitudes make any change of summation order visible
        let val = |i: usize| ((i * 7919 % 1013) as f64 - 500.0) * 10f64.powi((i % 7) as i32 - 3);
        for n in [1usize, 3, 4, 5, 8, 13, 160, 1001] {
            let w: Vec<f64> = (0..n).map(|i| (i % 5) as f64 + 0.125).collect();
            let data: Vec<Vec<f64>> = (0..GROUP)
                .map(|r| (0..n).map(|i| val(i + 37 * r)).collect())
                .collect();
            let rows: [&[f64]; GROUP] = std::array::from_fn(|r| data[r].as_slice());
            let generic = dot_rows_generic(&w, &rows);
            assert_eq!(dot_rows(&w, &rows, 8), generic, "n = {n}");
            for r in 0..GROUP {
                assert_eq!(
                    dot(&w, rows[r]).to_bits(),
                    generic[r].to_bits(),
                    "n = {n}, row {r}"
                );
            }
            let summed: f64 = w.iter().zip(rows[0]).map(|(a, b)| a * b).sum();
            assert!((generic[0] - summed).abs() <= 1e-9 * summed.abs().max(1.0));
        }
    }

    #[test]
    fn parallel_path_matches_serial() {
        let rows = PARALLEL_MIN_SAMPLES / 160 + 3;
        let d = Array2::from_shape_fn((rows, 160), |(i, j)| {
            ((i * 7919 + j * 104729) % 1000) as f64 * 1e-3
        });
        let w = moving_average_weights(160, 13).unwrap();
        let all = weighted_rates(d.view(), Tau::Scalar(2.0), &w).unwrap();
        for r in [0, 299, rows / 2, rows - 1] {
            let one =
                weighted_rates(d.slice(ndarray::s![r..r + 1, ..]), Tau::Scalar(2.0), &w).unwrap();
            assert_eq!(one[0], all[r]);
        }
    }
}
