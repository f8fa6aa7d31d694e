//! Exact variances of the estimators under the measurement model of eq 1, the optimal
//! number of windows, and the best linear unbiased estimator (docs/theory.md, "Estimators").

use crate::error::{
    check_positive, check_positive_max, check_positive_slice, check_variance, Cancel, Error, Result,
};
use crate::estimate::check_m;
use crate::lanes::max_of;
use crate::scale::{exponent, frexp, ldexp, scaled};
use std::borrow::Cow;

/// Largest record length the closed forms accept: `s l^2 <= n^3` stays exact in u128.
pub const MAX_N: u64 = 1 << 42;

/// Fails unless `1 <= n <= MAX_N`.
pub fn check_n(n: u64) -> Result<()> {
    if n == 0 {
        return Err(Error::invalid("n", "must be >= 1"));
    }
    if n > MAX_N {
        return Err(Error::invalid(
            "n",
            format!("must be <= 2**42 ({MAX_N}) for exact integer arithmetic, got {n}"),
        ));
    }
    Ok(())
}

/// The two noise variances as the weights `(r, q)` of `r tau'_i` against `q`, where
/// `tau' = tau / 2^tau_exp`: both divided by one power of two so that the larger is of order
/// one (exactly, whatever the unit of either). Only their ratio matters to the BLUE and to
/// the noise-aware `m`.
fn relative_noise(noise: &Noise, tau_exp: i32) -> (f64, f64) {
    let (fr, er) = frexp(noise.sigma_r2);
    let (fq, eq) = frexp(noise.sigma_q2);
    let er = er + tau_exp;
    let top = match (noise.sigma_r2 > 0.0, noise.sigma_q2 > 0.0) {
        (true, true) => er.max(eq),
        (true, false) => er,
        _ => eq,
    };
    (ldexp(fr, er - top), ldexp(fq, eq - top))
}

/// The noise of eq 5: `sigma^2(T) = b2 + sigma_r2 / T + 2 sigma_q2 / T^2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    /// B^2, the bias-instability floor (rate^2).
    pub b2: f64,
    /// sigma_R^2, the angle-random-walk coefficient squared (rate^2 x time).
    pub sigma_r2: f64,
    /// sigma_Q^2, the variance of one latch error (angle^2).
    pub sigma_q2: f64,
}

impl Noise {
    pub fn new(b2: f64, sigma_r2: f64, sigma_q2: f64) -> Result<Self> {
        check_variance("b2", b2)?;
        check_variance("sigma_r2", sigma_r2)?;
        check_variance("sigma_q2", sigma_q2)?;
        Ok(Noise {
            b2,
            sigma_r2,
            sigma_q2,
        })
    }

    /// Eq 5, the variance of the mean estimator over a measuring time `t`.
    pub fn variance(&self, t: f64) -> Result<f64> {
        check_positive("T", std::iter::once(&t))?;
        Ok(self.b2 + self.sigma_r2 / t + 2.0 * self.sigma_q2 / (t * t))
    }
}

/// `(min(m, p), max(m, p))` with `p = n - m + 1`: the MA weights depend on this pair only.
#[inline]
fn short_long(n: u64, m: u64) -> (u64, u64) {
    let p = n + 1 - m;
    (m.min(p), m.max(p))
}

/// Eq 13 and 14 as `(sigma_R'/sigma_R, sigma_Q'/sigma_Q)`: the moving average's standard
/// deviations relative to the mean estimator over the same `T = n tau`, constant tau.
///
/// With `s = min(M, P)`, `l = max(M, P)` both branches of eq 13 are
/// `n (s (3 l - s) + 1) / (3 s l^2)` and both branches of eq 14 are `n^2 / (s l^2)`;
/// the integer part is exact in u128 and nothing cancels, so it holds for n up to 10^12.
pub fn ma_variance_ratios(n: u64, m: u64) -> Result<(f64, f64)> {
    check_n(n)?;
    check_m(n as usize, m as usize)?;
    let (s, l) = short_long(n, m);
    let arw_num = (s as u128) * (3 * l as u128 - s as u128) + 1;
    let (nf, sf, lf) = (n as f64, s as f64, l as f64);
    let arw = (nf / lf) * (arw_num as f64 / (3.0 * sf * lf));
    let quant = (nf / lf) * (nf / lf) / sf;
    Ok((arw.sqrt(), quant.sqrt()))
}

/// `m p max(m, p)`: eq 14 is `n^2 /` this, so the exact optimum maximises it (exactly, in u128).
#[inline]
fn quantization_key(n: u64, m: u64) -> u128 {
    let (s, l) = short_long(n, m);
    (s as u128) * (l as u128) * (l as u128)
}

/// Checks that some `m` in `1..=n` has `(n - m + 1) % period == 0`.
fn check_period(n: u64, period: u64) -> Result<()> {
    check_n(n)?;
    if period == 0 {
        return Err(Error::invalid("period", "must be >= 1"));
    }
    if n < period {
        return Err(Error::invalid(
            "period",
            format!("no m in 1..={n} leaves windows of a whole number of periods of {period}"),
        ));
    }
    Ok(())
}

/// The candidates of a period constraint: `m` in `1..=n` with `(n - m + 1) % period == 0`.
fn feasible_m(n: u64, period: u64) -> Result<impl Iterator<Item = u64>> {
    check_period(n, period)?;
    // p = n - m + 1 in {period, 2 period, ...} <= n
    Ok((1..=n / period).rev().map(move |k| n + 1 - k * period))
}

/// The paper's rule `net[(n+1)/3]` (at least 1).
pub fn optimal_m_paper(n: u64) -> Result<u64> {
    check_n(n)?;
    Ok(((n + 1) / 3).max(1))
}

/// The integer minimiser of eq 14 among the feasible `m`; ties go to the smaller `m`.
///
/// O(1): `m P max(m, P)` is `s (n+1-s)^2` with `s = min(m, P)`, unimodal in `s` with its
/// peak at `(n+1)/3`. On the side `m <= P` the feasible `m` are `n + 1 - k period`, on the
/// side `m > P` the feasible `P` are `k period`; on each side only the feasible points next
/// to the peak can win, so a handful of candidates are compared exactly.
pub fn optimal_m_exact(n: u64, period: u64) -> Result<u64> {
    check_period(n, period)?;
    // integers throughout (n <= 2^42): the candidates are exact for every n accepted
    let peak = (n + 1) / 3;
    let mut candidates: Vec<u64> = Vec::with_capacity(16);
    // side m <= P: m = n + 1 - k period, k near (n + 1 - peak) / period;
    // side m > P: P = k period, m = n + 1 - k period, k near peak / period
    for centre in [(n + 1 - peak) / period, peak / period] {
        for k in centre.saturating_sub(2)..=centre + 3 {
            if k >= 1 && k * period <= n {
                candidates.push(n + 1 - k * period);
            }
        }
    }
    // the extremes of the feasible set, for tiny n
    candidates.push(n + 1 - (n / period) * period);
    candidates.push(n + 1 - period);
    let mut best: Option<(u64, u128)> = None;
    for m in candidates {
        let key = quantization_key(n, m);
        if best.is_none_or(|(bm, k)| key > k || (key == k && m < bm)) {
            best = Some((m, key));
        }
    }
    best.map(|(m, _)| m)
        .ok_or_else(|| Error::invalid("period", "no feasible m"))
}

simd_dispatch! {
    /// The `m` that minimises the whole variance `b2 + (sigma_r2 sum w^2 tau + sigma_q2 2 s) /
    /// (sum w tau)^2` among the feasible `m` (ties to the smaller `m`). O(n).
    /// (on the CPU's vectors)
    pub fn optimal_m_noise(n: u64, period: u64, tau: &[f64], noise: &Noise) -> Result<u64> {
        if tau.len() as u64 != n {
            return Err(Error::invalid(
                "tau",
                format!("has length {} but n is {n}", tau.len()),
            ));
        }
        let tau_max = check_positive_max("tau", tau)?;
        check_period(n, period)?;
        if noise.sigma_r2 == 0.0 && noise.sigma_q2 == 0.0 {
            // Every MA has the same variance b2: the tie goes to the smallest feasible m.
            return feasible_m(n, period)?
                .min()
                .ok_or_else(|| Error::invalid("period", "no feasible m"));
        }
        // at unit scale: tau' = tau / 2^e and the variances as relative weights (r, q)
        let tau_exp = exponent(tau_max);
        let (r, q) = relative_noise(noise, tau_exp);
        // tau at unit scale as it is read, one multiplication by 2^-e (`scale_all`'s values),
        // without a scaled copy of the record's length; a copy only beyond that range
        let (tau, unit) = if (-1000..=1000).contains(&tau_exp) {
            (Cow::Borrowed(tau), ldexp(1.0, -tau_exp))
        } else {
            (scaled(tau, tau_exp), 1.0)
        };
        // m and n + 1 - m give the same weights (short side s, long side n + 1 - s), so every
        // short side s is visited once, streaming: the sums over the first s and the last s - 1
        // samples grow by one term each, and the flat middle is the rest. O(n), no arrays.
        let len = tau.len();
        // (in lanes: a running sum would be a chain of additions a sample, about 1.5 ms at
        // 1.2e6 samples; `unit` is a power of two, so the scaled sum is the sum scaled)
        let total = crate::estimate::lane_sum(&tau) * unit;
        let (mut f0, mut f1, mut f2) = (0.0f64, 0.0f64, 0.0f64); // sum_{i<=s} i^k tau_i
        let (mut b0, mut b1, mut b2) = (0.0f64, 0.0f64, 0.0f64); // sum_{j<s} j^k tau_{n+1-j}
        let mut best: Option<(u64, f64)> = None;
        // m is feasible when period divides n + 1 - m: for m = s that is n + 1 - s, for
        // m = n + 1 - s it is s, both kept mod period by steps (no integer division a step)
        let (mut long_rest, mut short_rest) = (n % period, 0u64); // (n + 1 - s), s mod period
        for s in 1..=len.div_ceil(2) {
            let x = s as f64;
            let t = tau[s - 1] * unit;
            f0 += t;
            f1 += x * t;
            f2 += x * x * t;
            if s >= 2 {
                let (j, tb) = ((s - 1) as f64, tau[len + 1 - s] * unit);
                b0 += tb;
                b1 += j * tb;
                b2 += j * j * tb;
            }
            short_rest = if short_rest + 1 == period {
                0
            } else {
                short_rest + 1
            };
            let su = s as u64;
            let feasible = [(su, long_rest == 0), (n + 1 - su, short_rest == 0)];
            long_rest = if long_rest == 0 {
                period - 1
            } else {
                long_rest - 1
            };
            if !feasible.iter().any(|&(_, f)| f) {
                continue;
            }
            let flat = total - f0 - b0;
            let w_tau = f1 + x * flat + b1;
            let w2_tau = f2 + x * x * flat + b2;
            let var = (r * w2_tau + q * 2.0 * x) / (w_tau * w_tau);
            if !var.is_finite() {
                return Err(too_wide_tau());
            }
            // the feasible m of this short side: m = s (window n + 1 - s) and m = n + 1 - s
            for (m, ok) in feasible {
                if ok && best.is_none_or(|(bm, v)| var < v || (var == v && m < bm)) {
                    best = Some((m, var));
                }
            }
        }
        best.map(|(m, _)| m)
            .ok_or_else(|| Error::invalid("period", "no feasible m"))
    }
}

/// The exact variance of `sum w dtheta / sum w tau` under eq 1 (docs/theory.md, "Estimators"):
/// `[sigma_r2 sum w^2 tau + sigma_q2 sum_{i=0}^{N} (w_{i+1} - w_i)^2] / (sum w tau)^2` plus
/// the bias term, with `w_0 = w_{N+1} = 0`. The bias term is `b2` for a bias constant over
/// the record (`bias_corr_time = None`), else that of a first-order Gauss-Markov bias
/// (`bias_variance`).
pub fn estimator_variance(
    w: &[f64],
    tau: &[f64],
    noise: &Noise,
    bias_corr_time: Option<f64>,
) -> Result<f64> {
    crate::estimate::check_weights(w, tau.len())?;
    check_positive_slice("tau", tau)?;
    // weights and times at unit scale (powers of two): the ratios below do not change,
    // and nothing overflows or underflows for any unit (docs/theory.md, "Scale")
    let w = scaled(w, exponent(max_of(w)));
    let tau_exp = exponent(max_of(tau));
    let tau = scaled(tau, tau_exp);
    let (arw, steps, w_tau) = design_sums(&w, &tau);
    if let Some(tc) = bias_corr_time {
        check_positive("bias_corr_time", std::iter::once(&tc))?;
    }
    // at the intervals' scale a correlation time far beyond (or below) the float range is
    // its limit: a constant bias (or one independent from interval to interval)
    let bias = bias_variance(
        &w,
        &tau,
        noise.b2,
        bias_corr_time.map(|tc| ldexp(tc, -tau_exp).clamp(f64::MIN_POSITIVE, f64::MAX)),
    )?;
    let arw_part = ldexp(noise.sigma_r2 * (arw / (w_tau * w_tau)), -tau_exp);
    let steps_part = ldexp(noise.sigma_q2 * (steps / (w_tau * w_tau)), -2 * tau_exp);
    let total = arw_part + steps_part + bias;
    if !total.is_finite() {
        return Err(Error::invalid(
            "noise",
            "the estimator's variance overflows the float range",
        ));
    }
    Ok(total)
}

/// Variance that a stationary Gauss-Markov bias of variance `b2` and correlation time
/// `corr_time` adds to `sum w b tau / sum w tau`, with `corr(b_i, b_j) = exp(-|c_i - c_j| /
/// corr_time)` between interval midpoints `c_i` (the model `simulate` samples). O(N) by the
/// recursion `A_i = phi_i (A_{i-1} + u_{i-1})`, `u = w tau`. `None`: constant bias, `b2`.
pub fn bias_variance(w: &[f64], tau: &[f64], b2: f64, corr_time: Option<f64>) -> Result<f64> {
    let Some(tc) = corr_time else { return Ok(b2) };
    check_positive("bias_corr_time", std::iter::once(&tc))?;
    let (mut total, mut carry, mut sum_u) = (0.0, 0.0, 0.0);
    let mut prev: Option<(f64, f64)> = None; // (u, tau) of the previous sample
    for (&wi, &ti) in w.iter().zip(tau) {
        let u = wi * ti;
        if let Some((u_prev, t_prev)) = prev {
            carry = (-(0.5 * (t_prev + ti)) / tc).exp() * (carry + u_prev);
        }
        total += u * u + 2.0 * u * carry;
        sum_u += u;
        prev = Some((u, ti));
    }
    Ok(b2 * total / (sum_u * sum_u))
}

/// The design sums of an estimator (docs/theory.md, "Estimators"): `a = sum(w^2 tau) /
/// (sum w tau)^2` and `b = sum (w_{i+1} - w_i)^2 / (sum w tau)^2`, so that its variance is
/// `b2 + sigma_r2 a + sigma_q2 b`. One pass, with `w` and `tau` brought to unit scale by
/// powers of two on the fly (exact; no copies), for any unit.
pub fn normalized_design(w: &[f64], tau: &[f64]) -> Result<(f64, f64)> {
    crate::estimate::check_weights(w, tau.len())?;
    check_positive_slice("tau", tau)?;
    let (ew, et) = (exponent(max_of(w)), exponent(max_of(tau)));
    let (fw, ft) = (ldexp(1.0, -ew), ldexp(1.0, -et));
    let (arw, steps, w_tau) = scaled_design_sums(w, tau, fw, ft);
    let a = ldexp(arw / (w_tau * w_tau), -et);
    let b = ldexp(steps / (w_tau * w_tau), -2 * et);
    if !(a.is_finite() && b.is_finite()) {
        return Err(Error::invalid(
            "tau",
            "the design sums (1/T, 1/T^2) overflow the float range; the interval times span too many decades",
        ));
    }
    Ok((a, b))
}

/// `(sum w^2 tau, sum of squared weight steps, sum w tau)` of one weight vector.
pub fn design_sums(w: &[f64], tau: &[f64]) -> (f64, f64, f64) {
    scaled_design_sums(w, tau, 1.0, 1.0)
}

/// `design_sums` of `w fw` and `tau ft` (powers of two: the unit scale), in one pass.
fn scaled_design_sums(w: &[f64], tau: &[f64], fw: f64, ft: f64) -> (f64, f64, f64) {
    design_pass(w, tau, fw, ft, None).0
}

/// One pass over an estimator's weights `w` (times `fw`) and `tau` (times `ft`): the
/// design sums `(sum w^2 tau, sum of squared weight steps, sum w tau)`, and with `dtheta`
/// the rate's `(sum w dtheta, sum w tau)` of the unscaled weights, summed and combined as
/// `estimate::dot` sums them (so the rate is `weighted_rate`'s to the bit). Four lanes a
/// sum (sample i in lane i mod 4, the last n mod 4 in order after them; the steps
/// `w_i - w_(i-1)` likewise from i = 1, with `w_0` and `w_(n-1)` at the ends, w 0 outside).
#[inline(always)]
fn design_pass<W: Weights + ?Sized>(
    w: &W,
    tau: &[f64],
    fw: f64,
    ft: f64,
    dtheta: Option<&[f64]>,
) -> ((f64, f64, f64), Option<(f64, f64)>) {
    let mut lanes = Lanes::default();
    // the samples the pass reads: the common length
    let n = w
        .len()
        .min(tau.len())
        .min(dtheta.map_or(usize::MAX, <[f64]>::len));
    lanes.add_chunks(w, tau, fw, ft, dtheta, 0..n / 4, n);
    lanes.total(w, tau, fw, ft, dtheta, n)
}

/// `design_pass`'s lane sums, added chunk by chunk (the chunks in any runs, in order: the
/// same sums), so that several estimators can share one read of the record.
#[derive(Default, Clone, Copy)]
struct Lanes {
    arw: [f64; 4],
    w_tau: [f64; 4],
    steps: [f64; 4],
    wd: [f64; 4],
    wt: [f64; 4],
}

impl Lanes {
    /// The chunks `chunks` of four samples (of `n`).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn add_chunks<W: Weights + ?Sized>(
        &mut self,
        w: &W,
        tau: &[f64],
        fw: f64,
        ft: f64,
        dtheta: Option<&[f64]>,
        chunks: std::ops::Range<usize>,
        n: usize,
    ) {
        let Lanes {
            arw,
            w_tau,
            steps,
            wd,
            wt,
        } = self;
        // the steps' chunks: of w[1..] against w[..n - 1], one fewer when 4 divides n
        let step_chunks = n.saturating_sub(1) / 4;
        // (steps of 0 leave the sums as they are: a plateau's chunks skip them)
        let flat = w.flat_chunks();
        for c in chunks {
            let base = 4 * c;
            let (w4, t4) = (w.four(base), &tau[base..base + 4]);
            for k in 0..4 {
                let (x, t) = (w4[k] * fw, t4[k] * ft);
                arw[k] += x * x * t;
                w_tau[k] += x * t;
            }
            if let Some(d) = dtheta {
                let d4 = &d[base..base + 4];
                for k in 0..4 {
                    wd[k] += w4[k] * d4[k];
                    wt[k] += w4[k] * t4[k];
                }
            }
            if c < step_chunks && !flat.contains(&c) {
                let h4 = w.four(base + 1);
                for k in 0..4 {
                    let s = (h4[k] - w4[k]) * fw;
                    steps[k] += s * s;
                }
            }
        }
    }

    /// The totals, with the last `n mod 4` samples (once every chunk is added).
    fn total<W: Weights + ?Sized>(
        &self,
        w: &W,
        tau: &[f64],
        fw: f64,
        ft: f64,
        dtheta: Option<&[f64]>,
        n: usize,
    ) -> ((f64, f64, f64), Option<(f64, f64)>) {
        if n == 0 {
            return ((0.0, 0.0, 0.0), dtheta.map(|_| (0.0, 0.0)));
        }
        let chunks = n / 4;
        let step_chunks = (n - 1) / 4;
        let rest = 4 * chunks..n;
        let tail =
            |f: &dyn Fn(f64, f64) -> f64| -> f64 { rest.clone().map(|i| f(w.at(i), tau[i])).sum() };
        let arw = crate::lanes::total4(self.arw) + tail(&|x, t| (x * fw) * (x * fw) * (t * ft));
        let w_tau = crate::lanes::total4(self.w_tau) + tail(&|x, t| (x * fw) * (t * ft));
        let (first, last) = (w.at(0) * fw, w.at(n - 1) * fw);
        let steps = crate::lanes::total4(self.steps)
            + (4 * step_chunks..n - 1)
                .map(|i| ((w.at(i + 1) - w.at(i)) * fw) * ((w.at(i + 1) - w.at(i)) * fw))
                .sum::<f64>()
            + first * first
            + last * last;
        // the rate's sums: each tail one running sum from 0, as `dot` adds it
        let rate = dtheta.map(|d| {
            let dot_tail = |x: &[f64]| {
                let mut s = 0.0;
                for i in rest.clone() {
                    s += w.at(i) * x[i];
                }
                s
            };
            (
                crate::estimate::combine(self.wd, dot_tail(d)),
                crate::estimate::combine(self.wt, dot_tail(tau)),
            )
        });
        ((arw, steps, w_tau), rate)
    }
}

/// Where `design_pass` reads its weights: a slice, or a polynomial estimator's weights made
/// as they are read.
pub(crate) trait Weights {
    fn len(&self) -> usize;
    /// `w[i]`.
    fn at(&self, i: usize) -> f64;
    /// `w[i..i + 4]`.
    fn four(&self, i: usize) -> [f64; 4];
    /// Chunks `c` whose four steps `w[4c + k + 1] - w[4c + k]` are all 0 (a plateau), which
    /// add nothing to the steps' sums (none by default).
    #[inline(always)]
    fn flat_chunks(&self) -> std::ops::Range<usize> {
        0..0
    }
    /// The largest weight.
    fn max(&self) -> f64;
}

impl Weights for [f64] {
    #[inline(always)]
    fn len(&self) -> usize {
        <[f64]>::len(self)
    }
    #[inline(always)]
    fn at(&self, i: usize) -> f64 {
        self[i]
    }
    #[inline(always)]
    fn four(&self, i: usize) -> [f64; 4] {
        [self[i], self[i + 1], self[i + 2], self[i + 3]]
    }
    fn max(&self) -> f64 {
        max_of(self)
    }
}

/// The weights of `estimate::{mean, moving_average, parabolic}_weights(n, ..)` to the bit
/// (integers below 2^53, so every step exact), made from the index as they are read: the
/// estimates of a long record without a weight vector of its length to write and read.
#[derive(Debug, Clone, Copy)]
pub enum Polynomial {
    Mean {
        n: usize,
    },
    /// `min(i, n + 1 - i, top)`, `top = min(m, n + 1 - m)`.
    MovingAverage {
        n: usize,
        m: usize,
    },
    /// `i (n + 1 - i)`.
    Parabolic {
        n: usize,
    },
}

impl Polynomial {
    /// The weight of sample `j` (1-based, as an exact float).
    #[inline(always)]
    fn of(&self, j: f64) -> f64 {
        match *self {
            Polynomial::Mean { .. } => 1.0,
            Polynomial::MovingAverage { n, m } => ma_weight_of(j, (n + 1) as f64, ma_top(n, m)),
            Polynomial::Parabolic { n } => parabolic_weight_of(j, (n + 1) as f64),
        }
    }

    /// The weights as a vector (the fallback of the rate's sums).
    pub fn to_vec(&self) -> Vec<f64> {
        (0..Weights::len(self)).map(|i| self.at(i)).collect()
    }

    /// Checks `n` (and `m` against it) as the weight functions do.
    pub fn check(&self) -> Result<()> {
        match *self {
            Polynomial::Mean { n } | Polynomial::Parabolic { n } if n == 0 => {
                Err(Error::invalid("n", "must be >= 1"))
            }
            Polynomial::MovingAverage { n, m } => crate::estimate::check_m(n, m),
            _ => Ok(()),
        }
    }
}

/// `min(j, n + 1 - j, top)`: the moving average's weight of sample `j` (1-based), by
/// compares, not f64::min (its NaN rule costs a blend a lane; no NaN here).
#[inline(always)]
fn ma_weight_of(j: f64, n1: f64, top: f64) -> f64 {
    let lesser = |a: f64, b: f64| if a < b { a } else { b };
    lesser(lesser(j, n1 - j), top)
}

/// The moving average's plateau, `min(m, n + 1 - m)`.
#[inline(always)]
fn ma_top(n: usize, m: usize) -> f64 {
    m.min(n + 1 - m) as f64
}

/// `j (n + 1 - j)`: the parabolic weight of sample `j` (1-based).
#[inline(always)]
fn parabolic_weight_of(j: f64, n1: f64) -> f64 {
    j * (n1 - j)
}

/// A polynomial estimator's weights with its kind fixed, `of(j)` the weight of sample `j`
/// (1-based): `Polynomial`'s values without a match a sample.
struct Fixed<F: Fn(f64) -> f64> {
    n: usize,
    of: F,
    /// `Weights::flat_chunks`.
    flat: std::ops::Range<usize>,
}

/// The chunks on the plateau `top <= j <= n + 1 - top` (1-based) of `min(j, n + 1 - j, top)`:
/// chunk `c`'s steps pair samples `4c + 1 ..= 4c + 5`.
fn plateau_chunks(n: usize, top: usize) -> std::ops::Range<usize> {
    let first = (top + 2) / 4;
    match (n + 1).checked_sub(top + 5) {
        Some(room) => first..(room / 4 + 1).max(first),
        None => 0..0,
    }
}

impl<F: Fn(f64) -> f64> Weights for Fixed<F> {
    fn len(&self) -> usize {
        self.n
    }
    #[inline(always)]
    fn at(&self, i: usize) -> f64 {
        (self.of)((i + 1) as f64)
    }
    #[inline(always)]
    fn four(&self, i: usize) -> [f64; 4] {
        let j = (i + 1) as f64;
        [
            (self.of)(j),
            (self.of)(j + 1.0),
            (self.of)(j + 2.0),
            (self.of)(j + 3.0),
        ]
    }
    fn max(&self) -> f64 {
        self.at((self.n - 1) / 2).max(self.at(self.n / 2))
    }
    #[inline(always)]
    fn flat_chunks(&self) -> std::ops::Range<usize> {
        self.flat.clone()
    }
}

impl Weights for Polynomial {
    fn len(&self) -> usize {
        match *self {
            Polynomial::Mean { n }
            | Polynomial::MovingAverage { n, .. }
            | Polynomial::Parabolic { n } => n,
        }
    }
    #[inline(always)]
    fn at(&self, i: usize) -> f64 {
        self.of((i + 1) as f64)
    }
    #[inline(always)]
    fn four(&self, i: usize) -> [f64; 4] {
        let j = (i + 1) as f64;
        [
            self.of(j),
            self.of(j + 1.0),
            self.of(j + 2.0),
            self.of(j + 3.0),
        ]
    }
    fn max(&self) -> f64 {
        // the weights rise to the middle and fall after it
        let n = Weights::len(self);
        self.at((n - 1) / 2).max(self.at(n / 2))
    }
}

/// The rate `sum w dtheta / sum w tau` and the design sums `(a, b)` of one record and one
/// estimator's weights in one pass (`weighted_rate` and `normalized_design` to the bit, the
/// record read once): `analyze`'s estimates. The rate falls back to `weighted_rates` where
/// the pass's sums are not safe (a NaN, weights far from order one, sums near the ends of
/// the float range).
pub fn rate_and_design(dtheta: &[f64], tau: &[f64], w: &[f64]) -> Result<(f64, f64, f64)> {
    check_lengths(dtheta, tau)?;
    crate::estimate::check_weights(w, tau.len())?;
    check_positive_slice("tau", tau)?;
    rate_and_design_of(dtheta, tau, w, || Cow::Borrowed(w))
}

fn check_lengths(dtheta: &[f64], tau: &[f64]) -> Result<()> {
    if dtheta.len() != tau.len() {
        return Err(Error::invalid(
            "tau",
            format!("has length {} but dtheta has {}", tau.len(), dtheta.len()),
        ));
    }
    Ok(())
}

/// `rate_and_design` of checked weights of the record's length and a checked `tau`;
/// `vector` gives the weights as a slice for the fallback.
#[inline(always)]
fn rate_and_design_of<'a, W: Weights + ?Sized>(
    dtheta: &[f64],
    tau: &[f64],
    w: &W,
    vector: impl Fn() -> Cow<'a, [f64]>,
) -> Result<(f64, f64, f64)> {
    let et = exponent(max_of(tau));
    let w_max = w.max();
    let (fw, ft) = (ldexp(1.0, -exponent(w_max)), ldexp(1.0, -et));
    let pass = design_pass(w, tau, fw, ft, Some(dtheta));
    rate_from_pass(dtheta, tau, w_max, et, pass, vector)
}

/// `rate_and_design` of polynomial estimators' weights, made as they are read, several of
/// one record in one read of it: the record in blocks that stay in cache while each
/// estimator adds its chunks (the same numbers as `rate_and_design` of each weight vector:
/// `analyze`'s estimates of a long record without a weight vector or a pass each).
pub fn rates_and_designs_polynomial(
    dtheta: &[f64],
    tau: &[f64],
    ws: &[Polynomial],
    cancel: &Cancel,
) -> Result<Vec<(f64, f64, f64)>> {
    check_lengths(dtheta, tau)?;
    for w in ws {
        w.check()?;
        if Weights::len(w) != tau.len() {
            return Err(Error::invalid(
                "n",
                format!(
                    "is {} but dtheta has {} samples",
                    Weights::len(w),
                    tau.len()
                ),
            ));
        }
    }
    let et = exponent(check_positive_max("tau", tau)?);
    let ft = ldexp(1.0, -et);
    let maxima: Vec<f64> = ws.iter().map(Weights::max).collect();
    let fws: Vec<f64> = maxima.iter().map(|&m| ldexp(1.0, -exponent(m))).collect();
    let n = tau.len();
    let mut lanes = vec![Lanes::default(); ws.len()];
    add_polynomial_chunks(ws, &fws, &mut lanes, tau, ft, dtheta, cancel)?;
    ws.iter()
        .zip(fws.iter().zip(&maxima))
        .zip(&lanes)
        .map(|((w, (&fw, &w_max)), l)| {
            let pass = l.total(w, tau, fw, ft, Some(dtheta), n);
            rate_from_pass(dtheta, tau, w_max, et, pass, || Cow::Owned(w.to_vec()))
        })
        .collect()
}

/// One estimate's `(rate, a, b)`: its rate and normalised design sums.
pub type RateDesign = (f64, f64, f64);

/// `rates_and_designs_polynomial` of `ws` and, with `blue`, `blue_rate_and_design` at that
/// noise, side by side on two threads (each the same numbers as alone): `analyze`'s
/// estimates, whose BLUE (a tridiagonal solve, sequential) takes as long as the rest;
/// `cancel` polled by the polynomial pass and between the BLUE's steps.
pub fn rates_and_designs(
    dtheta: &[f64],
    tau: &[f64],
    ws: &[Polynomial],
    blue: Option<&Noise>,
    cancel: &Cancel,
) -> Result<(Vec<RateDesign>, Option<RateDesign>)> {
    let (polynomial, blue) = crate::par::join(
        || rates_and_designs_polynomial(dtheta, tau, ws, cancel),
        || blue.map(|noise| blue_rate_and_design(dtheta, tau, noise, cancel)),
    );
    Ok((polynomial?, blue.transpose()?))
}

simd_dispatch! {
    /// Every chunk of four samples of every estimator `ws` (scales `fws`) into its `lanes`,
    /// by blocks of the record that stay in cache (1024 chunks: 32 KiB of dtheta and tau).
    fn add_polynomial_chunks(ws: &[Polynomial], fws: &[f64], lanes: &mut [Lanes], tau: &[f64], ft: f64, dtheta: &[f64], cancel: &Cancel) -> Result<()> {
        const BLOCK: usize = 1024;
        let n = tau.len();
        let chunks = n / 4;
        for start in (0..chunks).step_by(BLOCK) {
            // (a poll every 4096 samples: an interrupted analysis stops here too)
            cancel.check()?;
            let block = start..(start + BLOCK).min(chunks);
            for ((w, &fw), l) in ws.iter().zip(fws).zip(lanes.iter_mut()) {
                let (d, b) = (Some(dtheta), block.clone());
                // (the kind fixed for the block: no match a sample)
                match *w {
                    Polynomial::Mean { n: len } => l.add_chunks(
                        &Fixed {
                            n: len,
                            of: |_| 1.0,
                            flat: plateau_chunks(len, 1),
                        },
                        tau,
                        fw,
                        ft,
                        d,
                        b,
                        n,
                    ),
                    Polynomial::MovingAverage { n: len, m } => {
                        let (n1, top) = ((len + 1) as f64, ma_top(len, m));
                        let of = move |j| ma_weight_of(j, n1, top);
                        let flat = plateau_chunks(len, top as usize);
                        l.add_chunks(&Fixed { n: len, of, flat }, tau, fw, ft, d, b, n)
                    }
                    Polynomial::Parabolic { n: len } => {
                        let n1 = (len + 1) as f64;
                        let of = move |j| parabolic_weight_of(j, n1);
                        l.add_chunks(&Fixed { n: len, of, flat: 0..0 }, tau, fw, ft, d, b, n)
                    }
                }
            }
        }
        Ok(())
    }
}

/// The rate and the normalised design sums from a design pass (`w_max` the largest weight,
/// `et` tau's binary exponent); the rate from `weighted_rates` where the pass's sums are not
/// safe.
fn rate_from_pass<'a>(
    dtheta: &[f64],
    tau: &[f64],
    w_max: f64,
    et: i32,
    pass: ((f64, f64, f64), Option<(f64, f64)>),
    vector: impl Fn() -> Cow<'a, [f64]>,
) -> Result<(f64, f64, f64)> {
    let ((arw, steps, w_tau), rate_sums) = pass;
    let a = ldexp(arw / (w_tau * w_tau), -et);
    let b = ldexp(steps / (w_tau * w_tau), -2 * et);
    let fast = rate_sums.and_then(|(num, den)| {
        let unscaled = crate::scale::shift_for(w_max) == 0;
        let rate = num / den;
        (unscaled
            && crate::estimate::is_safe_sum(num)
            && crate::estimate::is_safe_sum(den)
            && rate.is_finite())
        .then_some(rate)
    });
    let rate = match fast {
        Some(rate) => rate,
        None => {
            let view = ndarray::ArrayView2::from_shape((1, dtheta.len()), dtheta)
                .map_err(|e| Error::invalid("dtheta", e.to_string()))?;
            let tau_view = ndarray::ArrayView1::from(tau);
            crate::estimate::weighted_rates(
                view,
                crate::estimate::Tau::Pattern(tau_view),
                &vector(),
            )?[0]
        }
    };
    if !(a.is_finite() && b.is_finite()) {
        return Err(Error::invalid(
            "tau",
            "the design sums (1/T, 1/T^2) overflow the float range; the interval times span too many decades",
        ));
    }
    Ok((rate, a, b))
}

/// The best linear unbiased estimator's weights `w = Sigma^-1 tau`, with
/// `Sigma = sigma_r2 diag(tau) + sigma_q2 D`, D = tridiag(-1, 2, -1) (docs/theory.md,
/// "Estimators"), scaled to mean 1. The tridiagonal elimination's pivots are ratios of
/// leading minors (below); at `sigma_r2 = 0` (parabolic weights) and `sigma_q2 = 0` (mean
/// weights) it gives them to the last bit at 10^6 samples (`tests/test_theory.py`).
pub fn blue_weights(tau: &[f64], noise: &Noise) -> Result<Vec<f64>> {
    let (mut w, mean, _) = blue_unscaled(tau, noise, &Cancel::new())?;
    for v in w.iter_mut() {
        *v /= mean;
    }
    if !w.iter().all(|v| v.is_finite()) {
        return Err(too_wide_tau());
    }
    // (the solve's buffer held the inverse pivots too: the weights a caller keeps, alone)
    w.shrink_to_fit();
    Ok(w)
}

/// `blue_weights` before they are scaled to mean 1: the weights, their mean and, when all
/// are finite, their largest magnitude and least value.
type Unscaled = (Vec<f64>, f64, Option<(f64, f64)>);

fn blue_unscaled(tau: &[f64], noise: &Noise, cancel: &Cancel) -> Result<Unscaled> {
    let n = tau.len();
    if n == 0 {
        return Err(Error::invalid("n", "must be >= 1"));
    }
    let tau_max = check_positive_max("tau", tau)?;
    if noise.sigma_r2 == 0.0 && noise.sigma_q2 == 0.0 {
        return Err(Error::invalid(
            "noise",
            "the BLUE needs sigma_r2 > 0 or sigma_q2 > 0 (with both zero every estimator is exact)",
        ));
    }
    // tau at unit scale and the variances as relative weights: exact for any unit
    let tau_exp = exponent(tau_max);
    let (r, q) = relative_noise(noise, tau_exp);
    // the elimination and back substitution (`blue_solve`: in blocks side by side on long
    // records, the pivots' form; else the minors', in turn)
    let (w, extremes, _) = crate::blue_solve::solve(tau, tau_exp, r, q, true, cancel)?;
    let mean = crate::estimate::lane_sum(&w) / n as f64;
    Ok((w, mean, extremes))
}

/// Weights divided by their mean as they are read (each `w_i / mean` the value
/// `blue_weights` stores): the BLUE's sums without a pass to scale the vector.
struct Scaled<'a> {
    w: &'a [f64],
    mean: f64,
    /// The largest scaled weight: `max(w) / mean` (division by `mean > 0` keeps the order).
    max: f64,
}

impl Weights for Scaled<'_> {
    #[inline(always)]
    fn len(&self) -> usize {
        self.w.len()
    }
    #[inline(always)]
    fn at(&self, i: usize) -> f64 {
        self.w[i] / self.mean
    }
    #[inline(always)]
    fn four(&self, i: usize) -> [f64; 4] {
        [self.at(i), self.at(i + 1), self.at(i + 2), self.at(i + 3)]
    }
    fn max(&self) -> f64 {
        self.max
    }
}

impl Scaled<'_> {
    /// The scaled weights as a vector (`blue_weights`' values), for the checked paths.
    fn to_vec(&self) -> Vec<f64> {
        self.w.iter().map(|v| v / self.mean).collect()
    }
}

/// `rate_and_design` of the BLUE's weights at `noise` (`blue_weights(tau, noise)`, the same
/// numbers), the weights scaled as they are read: no vector returned, scaled or checked in
/// passes of its own.
pub fn blue_rate_and_design(
    dtheta: &[f64],
    tau: &[f64],
    noise: &Noise,
    cancel: &Cancel,
) -> Result<(f64, f64, f64)> {
    check_lengths(dtheta, tau)?;
    let (w, mean, extremes) = blue_unscaled(tau, noise, cancel)?;
    cancel.check()?;
    // the scaled weights are all finite exactly when the largest is (they are > 0 when finite)
    let (max, least) = match extremes {
        Some((top, least)) if mean.is_finite() && mean > 0.0 && (top / mean).is_finite() => {
            (top / mean, least)
        }
        _ => return Err(too_wide_tau()),
    };
    let scaled = Scaled { w: &w, mean, max };
    if least < 0.0 {
        // (not the BLUE of a valid noise: its weights are positive) the checked path
        return rate_and_design(dtheta, tau, &scaled.to_vec());
    }
    scaled_rate_and_design(dtheta, tau, &scaled)
}

simd_dispatch! {
    /// `rate_and_design_of` the BLUE's scaled weights (a division a weight) on the CPU's
    /// vectors; `tau` checked by `blue_unscaled`.
    fn scaled_rate_and_design(dtheta: &[f64], tau: &[f64], scaled: &Scaled<'_>) -> Result<(f64, f64, f64)> {
        rate_and_design_of(dtheta, tau, scaled, || Cow::Owned(scaled.to_vec()))
    }
}

/// Interval times whose spread (with the noise's ratio) exceeds what floats can resolve.
fn too_wide_tau() -> Error {
    Error::invalid(
        "tau",
        "the interval times (weighed by the noise ratio sigma_r2 tau / sigma_q2) span too many \
         decades for the float range",
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::{mean_weights, moving_average_weights, parabolic_weights};

    /// A rate-table record of `n` intervals (hours) at 7.1 with a small patterned noise.
    fn table_record(n: usize) -> (Vec<f64>, Vec<f64>) {
        let tau: Vec<f64> = (0..n)
            .map(|i| [2.9, 2.4, 2.9, 2.4][i % 4] / 3600.0)
            .collect();
        let d = tau
            .iter()
            .enumerate()
            .map(|(i, t)| 7.1 * t + 1e-6 * ((i * 7919 % 13) as f64 - 6.0))
            .collect();
        (d, tau)
    }

    /// The one pass of the polynomial estimates (the plateaus' chunks skipping their steps of
    /// 0) gives the sums of each one's weight vector.
    #[test]
    fn polynomial_pass_equals_the_weight_vectors() {
        for n in (1..=70usize).chain([257, 1003]) {
            let (d, tau) = table_record(n);
            let mut ws = vec![Polynomial::Mean { n }, Polynomial::Parabolic { n }];
            ws.extend(
                (1..=n)
                    .step_by(n / 20 + 1)
                    .map(|m| Polynomial::MovingAverage { n, m }),
            );
            let got =
                rates_and_designs_polynomial(&d, &tau, &ws, &crate::error::Cancel::new()).unwrap();
            for (w, g) in ws.iter().zip(got) {
                assert_eq!(g, rate_and_design(&d, &tau, &w.to_vec()).unwrap(), "{w:?}");
            }
        }
    }

    /// The BLUE's sums with the weights scaled as they are read are those of its vector.
    #[test]
    fn blue_sums_are_those_of_the_weight_vector() {
        for n in [1usize, 2, 5, 8, 13, 1001] {
            let (d, tau) = table_record(n);
            for (r2, q2) in [(1.7e-8, 4.55e-10), (1.0, 0.0), (0.0, 1.0)] {
                let noise = Noise::new(0.0, r2, q2).unwrap();
                let w = blue_weights(&tau, &noise).unwrap();
                assert_eq!(
                    blue_rate_and_design(&d, &tau, &noise, &crate::error::Cancel::new()).unwrap(),
                    rate_and_design(&d, &tau, &w).unwrap(),
                    "n = {n}, noise ({r2}, {q2})"
                );
            }
        }
    }

    #[test]
    fn polynomial_weights_are_the_weight_vectors() {
        for n in 1..=41usize {
            let mut cases = vec![
                (Polynomial::Mean { n }, mean_weights(n).unwrap()),
                (Polynomial::Parabolic { n }, parabolic_weights(n).unwrap()),
            ];
            for m in 1..=n {
                cases.push((
                    Polynomial::MovingAverage { n, m },
                    moving_average_weights(n, m).unwrap(),
                ));
            }
            for (p, w) in cases {
                assert_eq!(p.to_vec(), w, "{p:?}");
                for i in 0..n.saturating_sub(3) {
                    assert_eq!(p.four(i), w.as_slice().four(i), "{p:?} at {i}");
                }
                assert_eq!(Weights::max(&p), max_of(&w), "{p:?}");
            }
        }
    }

    fn brute_ratios(n: usize, m: usize) -> (f64, f64) {
        let w = moving_average_weights(n, m).unwrap();
        let tau = vec![1.0; n];
        let (arw, steps, wt) = design_sums(&w, &tau);
        // relative to the mean: sigma_r2 / T and 2 sigma_q2 / T^2 with T = n
        let nf = n as f64;
        (
            (arw / (wt * wt) * nf).sqrt(),
            (steps / (wt * wt) * nf * nf / 2.0).sqrt(),
        )
    }

    #[test]
    fn closed_form_matches_brute_force() {
        for n in 1..80 {
            for m in 1..=n {
                let (a, b) = ma_variance_ratios(n as u64, m as u64).unwrap();
                let (c, d) = brute_ratios(n, m);
                assert!(
                    (a - c).abs() < 1e-12 && (b - d).abs() < 1e-12,
                    "n={n} m={m}"
                );
            }
        }
    }

    #[test]
    fn closed_form_is_stable_at_huge_n() {
        let n = 1_000_000_000u64;
        let (a, b) = ma_variance_ratios(n, 1).unwrap();
        assert!((a - 1.0).abs() < 1e-15 && (b - 1.0).abs() < 1e-15);
        let (a, b) = ma_variance_ratios(n, n).unwrap();
        assert!((a - 1.0).abs() < 1e-15 && (b - 1.0).abs() < 1e-15);
        // M = N+1-M symmetry
        assert_eq!(
            ma_variance_ratios(n, 3).unwrap(),
            ma_variance_ratios(n, n - 2).unwrap()
        );
        // the Q ratio at the optimum tends to sqrt(27/4)/... : n^2/(s l^2) -> 27/4 / n
        let m = optimal_m_exact(n, 1).unwrap();
        let (_, q) = ma_variance_ratios(n, m).unwrap();
        assert!((q * q * n as f64 / 6.75 - 1.0).abs() < 1e-6);
    }

    #[test]
    fn exact_optimum_fixes_the_paper_rule() {
        assert_eq!(optimal_m_paper(40).unwrap(), 13);
        assert_eq!(optimal_m_exact(40, 1).unwrap(), 14);
        assert_eq!(optimal_m_exact(100, 1).unwrap(), 34);
        for n in 2..300u64 {
            let best = (1..=n)
                .max_by_key(|&m| (quantization_key(n, m), std::cmp::Reverse(m)))
                .unwrap();
            assert_eq!(optimal_m_exact(n, 1).unwrap(), best, "n={n}");
        }
        assert!(optimal_m_exact(3, 4).is_err());
        assert_eq!(optimal_m_exact(4, 4).unwrap(), 1);
    }

    #[test]
    fn noise_aware_optimum_matches_the_spec_table() {
        let noise = Noise::new(2.1e-8, 1.7e-8, 9.1e-10 / 2.0).unwrap();
        for (n, want) in [(40u64, 9u64), (100, 10), (160, 11)] {
            let tau = vec![2.4 / 3600.0; n as usize];
            assert_eq!(optimal_m_noise(n, 1, &tau, &noise).unwrap(), want);
        }
    }

    #[test]
    fn noise_aware_m_is_the_brute_force_minimiser() {
        // every feasible m's exact variance, and the smallest m among the least
        for (len, period) in [(37usize, 1u64), (40, 4), (41, 2), (160, 4)] {
            let tau: Vec<f64> = (0..len).map(|i| 1.0 + (i % 4) as f64 * 0.25).collect();
            for noise in [
                Noise::new(0.0, 1.0, 0.3).unwrap(),
                Noise::new(0.0, 0.01, 1.0).unwrap(),
                Noise::new(0.0, 1.0, 0.0).unwrap(),
            ] {
                let got = optimal_m_noise(len as u64, period, &tau, &noise).unwrap();
                let mut best: Option<(u64, f64)> = None;
                for m in feasible_m(len as u64, period).unwrap() {
                    let w = moving_average_weights(len, m as usize).unwrap();
                    let v = estimator_variance(&w, &tau, &noise, None).unwrap();
                    if best.is_none_or(|(bm, bv)| {
                        v < bv * (1.0 - 1e-12) || (v <= bv * (1.0 + 1e-12) && m < bm)
                    }) {
                        best = Some((m, v));
                    }
                }
                assert_eq!(got, best.unwrap().0, "n {len}, period {period}, {noise:?}");
            }
        }
    }

    #[test]
    fn blue_limits() {
        let tau = vec![1.0; 50];
        let only_q = Noise::new(0.0, 0.0, 1.0).unwrap();
        let w = blue_weights(&tau, &only_q).unwrap();
        let p = parabolic_weights(50).unwrap();
        let k = w[0] / p[0];
        for (a, b) in w.iter().zip(&p) {
            assert!((a - k * b).abs() < 1e-12 * a);
        }
        let only_r = Noise::new(0.0, 1.0, 0.0).unwrap();
        assert_eq!(
            blue_weights(&tau, &only_r).unwrap(),
            mean_weights(50).unwrap()
        );
        assert!(blue_weights(&tau, &Noise::new(1.0, 0.0, 0.0).unwrap()).is_err());
    }

    #[test]
    fn blue_is_stable_for_a_million_samples() {
        let n = 1_000_000;
        let tau = vec![1.0; n];
        let w = blue_weights(&tau, &Noise::new(0.0, 0.0, 1.0).unwrap()).unwrap();
        let p = parabolic_weights(n).unwrap();
        let mean_p = p.iter().sum::<f64>() / n as f64;
        let worst = w
            .iter()
            .zip(&p)
            .map(|(a, b)| (a - b / mean_p).abs() / a)
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "{worst}");
    }

    #[test]
    fn blue_beats_every_ma() {
        let noise = Noise::new(0.0, 1.7e-8, 4.55e-10).unwrap();
        let tau: Vec<f64> = (0..60)
            .map(|i| [2.9, 2.4, 2.9, 2.4][i % 4] / 3600.0)
            .collect();
        let blue =
            estimator_variance(&blue_weights(&tau, &noise).unwrap(), &tau, &noise, None).unwrap();
        for m in 1..=60 {
            let v = estimator_variance(&moving_average_weights(60, m).unwrap(), &tau, &noise, None)
                .unwrap();
            assert!(blue <= v * (1.0 + 1e-12));
        }
    }

    #[test]
    fn gauss_markov_bias_limits() {
        let tau = vec![1.0; 30];
        let w = moving_average_weights(30, 7).unwrap();
        // very long correlation: the constant bias, b2
        let long = bias_variance(&w, &tau, 2.0, Some(1e12)).unwrap();
        assert!((long - 2.0).abs() < 1e-9);
        // very short: white, b2 sum(u^2) / (sum u)^2
        let short = bias_variance(&w, &tau, 2.0, Some(1e-6)).unwrap();
        let (arw, _, wt) = design_sums(&w, &tau);
        assert!((short - 2.0 * arw / (wt * wt)).abs() < 1e-12);
        // against the dense double sum
        let tc = 5.0;
        let c: Vec<f64> = (0..30).map(|i| i as f64 + 0.5).collect();
        let mut dense = 0.0;
        for i in 0..30 {
            for j in 0..30 {
                dense += w[i] * w[j] * (-(c[i] - c[j]).abs() / tc).exp();
            }
        }
        let want = 2.0 * dense / (wt * wt);
        assert!((bias_variance(&w, &tau, 2.0, Some(tc)).unwrap() - want).abs() < 1e-12 * want);
    }

    #[test]
    fn bad_noise_is_named() {
        assert_eq!(Noise::new(-1.0, 0.0, 0.0).unwrap_err().arg(), "b2");
        assert_eq!(
            Noise::new(0.0, f64::NAN, 0.0).unwrap_err().arg(),
            "sigma_r2"
        );
        assert_eq!(
            Noise::new(0.0, 0.0, f64::INFINITY).unwrap_err().arg(),
            "sigma_q2"
        );
        assert_eq!(
            Noise::new(0.0, 0.0, 0.0)
                .unwrap()
                .variance(0.0)
                .unwrap_err()
                .arg(),
            "T"
        );
    }

    #[test]
    fn rate_and_design_is_one_pass_of_the_two() {
        // every length mod 4, weights with steps everywhere
        for n in 1..=13usize {
            let tau: Vec<f64> = (0..n).map(|i| 1.0 + 0.25 * (i % 3) as f64).collect();
            let d: Vec<f64> = tau
                .iter()
                .enumerate()
                .map(|(i, t)| 7.1 * t + 1e-3 * (i as f64).sin())
                .collect();
            let w: Vec<f64> = (0..n).map(|i| 1.0 + ((i * 7) % 5) as f64).collect();
            let (rate, a, b) = rate_and_design(&d, &tau, &w).unwrap();
            let view = ndarray::ArrayView2::from_shape((1, n), &d[..]).unwrap();
            let pattern = crate::estimate::Tau::Pattern(ndarray::ArrayView1::from(&tau[..]));
            assert_eq!(
                rate,
                crate::estimate::weighted_rates(view, pattern, &w).unwrap()[0]
            );
            assert_eq!((a, b), normalized_design(&w, &tau).unwrap());
            // against the definitions
            let wt: f64 = w.iter().zip(&tau).map(|(x, t)| x * t).sum();
            let arw: f64 = w.iter().zip(&tau).map(|(x, t)| x * x * t).sum();
            let mut steps = w[0] * w[0] + w[n - 1] * w[n - 1];
            for i in 1..n {
                steps += (w[i] - w[i - 1]) * (w[i] - w[i - 1]);
            }
            assert!((a / (arw / (wt * wt)) - 1.0).abs() < 1e-14, "n = {n}");
            assert!((b / (steps / (wt * wt)) - 1.0).abs() < 1e-14, "n = {n}");
        }
        assert!(rate_and_design(&[1.0, f64::NAN], &[1.0, 1.0], &[1.0, 1.0]).is_err());
        assert!(rate_and_design(&[1.0], &[1.0, 1.0], &[1.0, 1.0]).is_err());
    }
}
