//! Variance-vs-measuring-time curves (docs/theory.md, "Variance curves and fits"): cut one
//! record into consecutive segments of `n` samples, estimate each, take the sample variance. Every estimator whose weights
//! are piecewise polynomial in the sample index (mean, moving average, parabolic) is
//! evaluated in O(1) per segment from double-double prefix moments `sum h^k y_h`; the
//! BLUE, whose weights are not, costs O(n) per segment.

use crate::dd::{int_pow, running_sums, Dd};
use crate::error::{check_finite_max, check_positive_max, Cancel, Error, Result};
use crate::estimate::check_m;
use crate::scale::{ldexp, scaled, shift_for};
use crate::theory::{blue_weights, design_sums, Noise};

/// Which estimator makes the curve.
#[derive(Debug, Clone)]
pub enum CurveMethod {
    Mean,
    /// One `m` per entry of `n_values`.
    MovingAverage(Vec<usize>),
    Parabolic,
    Blue(Noise),
}

/// One point of the curve.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CurvePoint {
    pub n: usize,
    /// Mean measuring time of the segments, `sum tau` per segment.
    pub t: f64,
    /// Unbiased sample variance (ddof = 1) of the segment estimates.
    pub variance: f64,
    pub segments: usize,
    /// Exact regressors (docs/theory.md, "Variance curves and fits"), averaged over the segments:
    /// `sum w^2 tau / (sum w tau)^2` and `sum (w_{i+1} - w_i)^2 / (sum w tau)^2`.
    pub design_a: f64,
    pub design_b: f64,
}

/// A piece of a weight function: local indices `j` in `(start, end]`, weight `sum c_i j^i`.
#[derive(Debug, Clone)]
struct Piece {
    start: usize,
    end: usize,
    coef: Vec<f64>,
}

fn square(c: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; 2 * c.len() - 1];
    for (i, a) in c.iter().enumerate() {
        for (j, b) in c.iter().enumerate() {
            out[i + j] += a * b;
        }
    }
    out
}

/// Weight pieces and the step energy `sum (w_{i+1} - w_i)^2` of a polynomial method.
fn pieces(method: &CurveMethod, n: usize, m: usize) -> (Vec<Piece>, f64) {
    let nf = n as f64;
    match method {
        CurveMethod::Mean => (
            vec![Piece {
                start: 0,
                end: n,
                coef: vec![1.0],
            }],
            2.0,
        ),
        CurveMethod::MovingAverage(_) => {
            let p = n + 1 - m;
            let (s, l) = (m.min(p), m.max(p));
            let sf = s as f64;
            let all = vec![
                Piece {
                    start: 0,
                    end: s,
                    coef: vec![0.0, 1.0],
                },
                Piece {
                    start: s,
                    end: l,
                    coef: vec![sf],
                },
                Piece {
                    start: l,
                    end: n,
                    coef: vec![nf + 1.0, -1.0],
                },
            ];
            (
                all.into_iter().filter(|p| p.end > p.start).collect(),
                2.0 * sf,
            )
        }
        CurveMethod::Parabolic => (
            vec![Piece {
                start: 0,
                end: n,
                coef: vec![0.0, nf + 1.0, -1.0],
            }],
            nf * (nf + 1.0) * (nf + 2.0) / 3.0,
        ),
        CurveMethod::Blue(_) => unreachable!("the BLUE has no polynomial pieces"),
    }
}

/// Samples between two polls of the cancel flag in the O(L) passes.
const CANCEL_EVERY: usize = 1 << 16;

/// Prefix moments `M_k[g] = sum_{h<=g} h^k y_h`, h 1-based, k = 1..=order, in double-double;
/// `M_0` is the running sum the record's `Cumsums` already holds (not stored twice).
struct Moments {
    m: Vec<Vec<Dd>>,
}

impl Moments {
    fn new(y: &[f64], order: usize, cancel: &Cancel) -> Result<Self> {
        let mut m = vec![Vec::new(); order + 1];
        let mut acc = vec![Dd::default(); order + 1];
        for v in m.iter_mut().skip(1) {
            v.reserve_exact(y.len() + 1);
            v.push(Dd::default());
        }
        for (c, chunk) in y.chunks(CANCEL_EVERY).enumerate() {
            cancel.check()?;
            for (j, &v) in chunk.iter().enumerate() {
                let g = (c * CANCEL_EVERY + j + 1) as f64;
                let mut power = Dd::from(v) * g;
                for k in 1..=order {
                    acc[k] = acc[k] + power;
                    m[k].push(acc[k]);
                    power = power * g;
                }
            }
        }
        Ok(Moments { m })
    }

    /// `M_k[hi] - M_k[lo]`, `M_0` from the record's running sums.
    #[inline]
    fn diff(&self, k: usize, hi: usize, lo: usize, zero: &Cumsums) -> Dd {
        if k == 0 {
            zero.s1_at(hi) - zero.s1_at(lo)
        } else {
            self.m[k][hi] - self.m[k][lo]
        }
    }

    /// `sum_{g in (offset+start, offset+end]} p(g - offset) y_g` for one piece.
    fn piece_sum(&self, offset: usize, piece: &Piece, zero: &Cumsums) -> Dd {
        let (lo, hi) = (offset + piece.start, offset + piece.end);
        if let Some(q) = shifted_exact(&piece.coef, offset as f64) {
            return q[..piece.coef.len()]
                .iter()
                .enumerate()
                .fold(Dd::default(), |acc, (k, &qk)| {
                    acc + self.diff(k, hi, lo, zero) * qk
                });
        }
        let shift = -(offset as f64);
        let d = piece.coef.len();
        let mut total = Dd::default();
        // p(g + shift) = sum_k q_k g^k, q_k = sum_{i>=k} c_i C(i, k) shift^(i-k)
        for k in 0..d {
            let mut q = Dd::default();
            let mut binom = 1.0;
            for i in k..d {
                if i > k {
                    binom = binom * i as f64 / (i - k) as f64;
                }
                if piece.coef[i] != 0.0 {
                    q = q + int_pow(shift, i - k) * (piece.coef[i] * binom);
                }
            }
            total = total + q * self.diff(k, hi, lo, zero);
        }
        total
    }

    fn weighted(&self, offset: usize, pieces: &[Piece], zero: &Cumsums) -> f64 {
        pieces
            .iter()
            .fold(Dd::default(), |acc, p| {
                acc + self.piece_sum(offset, p, zero)
            })
            .to_f64()
    }
}

/// Repeated cumulative sums of the record in double-double, for the estimates' numerators
/// without index products: `s1[g] = sum_{h<=g} y_h`, `t[g] = sum_{h<g} s1[h]`,
/// `u[g] = sum_{h<g} t[h]`. Only the highest level the method needs is kept with the one
/// above it: a lower level is the difference of the next (`s1[g] = t[g+1] - t[g]`, exact in
/// double-double), so the moving average holds 16 bytes per sample, not 32.
struct Cumsums {
    s1: Vec<Dd>,
    t: Vec<Dd>,
    u: Vec<Dd>,
}

impl Cumsums {
    fn new(y: &[f64], levels: usize, cancel: &Cancel) -> Result<Self> {
        let (mut s1, mut t, mut u) = (Vec::new(), Vec::new(), Vec::new());
        let len = y.len() + 1;
        match levels {
            1 => s1.reserve_exact(len),
            2 => t.reserve_exact(len + 1),
            _ => {
                t.reserve_exact(len + 1);
                u.reserve_exact(len + 2);
            }
        }
        // s1 at g = 0..=N, t at 0..=N+1, u at 0..=N+2, each carried as a running sum (the
        // state past the last sample pushed as a zero sample's)
        let mut state = [Dd::default(); 3];
        for chunk in y.chunks(CANCEL_EVERY).chain([&[0.0][..]]) {
            cancel.check()?;
            running_sums(levels, chunk, &mut state, &mut s1, &mut t, &mut u);
        }
        let [_, at, au] = state;
        if levels >= 2 {
            t.push(at);
        }
        if levels >= 3 {
            u.push(au);
            u.push(au + at);
        }
        Ok(Cumsums { s1, t, u })
    }

    /// `s1[g]`, stored or as the difference of `t`.
    #[inline]
    fn s1_at(&self, g: usize) -> Dd {
        if self.s1.is_empty() {
            self.t[g + 1] - self.t[g]
        } else {
            self.s1[g]
        }
    }

    /// `sum w y` over the segment after `o` samples, O(1).
    #[inline]
    fn weighted(&self, method: &CurveMethod, o: usize, n: usize, m: usize) -> f64 {
        weighted_from(
            method,
            o,
            n,
            m,
            |g| self.s1_at(g),
            |g| self.t[g],
            |g| self.u[g],
        )
    }
}

/// `sum w y` over the segment after `o` samples from the running sums `s1`, `t`, `u` (as
/// `Cumsums` defines them) at the segment's ends: the one formula of every polynomial
/// method, whether the sums are held for the whole record or for the last positions only.
#[inline(always)]
fn weighted_from(
    method: &CurveMethod,
    o: usize,
    n: usize,
    m: usize,
    s1: impl Fn(usize) -> Dd,
    t: impl Fn(usize) -> Dd,
    u: impl Fn(usize) -> Dd,
) -> f64 {
    match method {
        CurveMethod::Mean => mean_sum(mean_reads(s1, o, n)),
        CurveMethod::MovingAverage(_) => ma_sum(ma_reads(t, o, n, m)),
        CurveMethod::Parabolic => parabolic_sum(parabolic_reads(t, u, o, n), n),
        CurveMethod::Blue(_) => f64::NAN,
    }
}

/// The mean's `sum y` over the segment after `o` samples: `s1[o + n] - s1[o]`.
#[inline(always)]
fn mean_reads(s1: impl Fn(usize) -> Dd, o: usize, n: usize) -> [Dd; 2] {
    [s1(o + n), s1(o)]
}

#[inline(always)]
fn mean_sum([end, start]: [Dd; 2]) -> f64 {
    (end - start).to_f64()
}

/// The moving average's: the sum of the m window sums s1[o+k+P-1] - s1[o+k-1], k = 1..m,
/// from `t` at `o + n + 1`, `o + P`, `o + m` and `o`.
#[inline(always)]
fn ma_reads(t: impl Fn(usize) -> Dd, o: usize, n: usize, m: usize) -> [Dd; 4] {
    [t(o + n + 1), t(o + n + 1 - m), t(o + m), t(o)]
}

#[inline(always)]
fn ma_sum([a, b, c, d]: [Dd; 4]) -> f64 {
    ((a - b) - (c - d)).to_f64()
}

/// The parabolic's: sum_{k=0}^{n} (2k - n) s1[o+k], from `t` at `o + n + 1` and `o`, `u`
/// at `o + n + 1` and `o + 1`.
#[inline(always)]
fn parabolic_reads(
    t: impl Fn(usize) -> Dd,
    u: impl Fn(usize) -> Dd,
    o: usize,
    n: usize,
) -> [Dd; 4] {
    [t(o + n + 1), t(o), u(o + n + 1), u(o + 1)]
}

#[inline(always)]
fn parabolic_sum([t_end, t_start, u_end, u_start]: [Dd; 4], n: usize) -> f64 {
    ((t_end + t_start) * n as f64 - (u_end - u_start) * 2.0).to_f64()
}

/// Segments taken side by side in `take_segments`.
const TAKE_LANES: usize = 4;

/// `TAKE_LANES` segments at a time: each lane's `K` running sums read (`load`, its checked
/// reads) into arrays first, then `formula` lane by lane over them, a loop without
/// branches that the compiler keeps in vector registers.
#[inline(always)]
fn take_lanes<const K: usize>(
    o: usize,
    n: usize,
    count: usize,
    out: &mut Vec<f64>,
    load: impl Fn(usize) -> [Dd; K],
    formula: impl Fn([Dd; K]) -> f64,
) {
    let whole = count / TAKE_LANES;
    for g in 0..whole {
        let at = o + g * TAKE_LANES * n;
        let (mut hi, mut lo) = ([[0.0; TAKE_LANES]; K], [[0.0; TAKE_LANES]; K]);
        for l in 0..TAKE_LANES {
            let sums = load(at + l * n);
            for k in 0..K {
                (hi[k][l], lo[k][l]) = (sums[k].hi, sums[k].lo);
            }
        }
        let mut v = [0.0; TAKE_LANES];
        for (l, x) in v.iter_mut().enumerate() {
            let mut sums = [Dd::default(); K];
            for (k, s) in sums.iter_mut().enumerate() {
                *s = Dd {
                    hi: hi[k][l],
                    lo: lo[k][l],
                };
            }
            *x = formula(sums);
        }
        out.extend_from_slice(&v);
    }
    for k in whole * TAKE_LANES..count {
        out.push(formula(load(o + k * n)));
    }
}

simd_dispatch! {
    /// `weighted_from` of the `count` segments `n` apart from offset `o` of the held running
    /// sums, pushed onto `out`, `TAKE_LANES` side by side (`take_lanes`: the same numbers), so
    /// that the double-double differences of neighbouring segments share the vector
    /// registers instead of one latency chain each.
    #[allow(clippy::too_many_arguments)] // the three levels of sums
    fn take_segments(method: &CurveMethod, o: usize, n: usize, m: usize, count: usize, s1: &[Dd], t: &[Dd], u: &[Dd], out: &mut Vec<f64>) -> () {
        let (s1, t, u) = (|p: usize| s1[p], |p: usize| t[p], |p: usize| u[p]);
        match method {
            CurveMethod::Mean => take_lanes(o, n, count, out, |a| mean_reads(s1, a, n), mean_sum),
            CurveMethod::MovingAverage(_) => {
                take_lanes(o, n, count, out, |a| ma_reads(t, a, n, m), ma_sum)
            }
            CurveMethod::Parabolic => take_lanes(
                o,
                n,
                count,
                out,
                |a| parabolic_reads(t, u, a, n),
                |x| parabolic_sum(x, n),
            ),
            CurveMethod::Blue(_) => out.extend(std::iter::repeat_n(f64::NAN, count)),
        }
    }
}

/// The highest running-sum level a polynomial method reads (1: `s1`, 2: `t`, 3: `u`) and
/// how far past a segment's start its last read lies.
fn reach(method: &CurveMethod, n: usize) -> (usize, usize) {
    match method {
        CurveMethod::Mean => (1, n),
        CurveMethod::MovingAverage(_) => (2, n + 1),
        _ => (3, n + 1),
    }
}

/// Positions a chunk of the numerators' pass sums before it takes the segments that end in
/// it (three levels of double-double: 96 KiB, in L2).
const CHUNK: usize = 2048;

/// Segment starts a part of the numerators' pass covers (at least; 4 times the longest
/// segment when that is more, so that what a part sums past its end stays below a quarter):
/// the parts run on the threads, each from running sums of zero at its first position, so
/// that a segment's numerator depends on the record and the segment lengths alone, never on
/// the number of threads.
const PART: usize = 1 << 16;

/// The numerators `sum w y` of every segment of every point (`ms`: each point's `m`), by
/// parts of the record, on the threads. The numerator of a segment is a sum over its own
/// samples, so the running sums may start anywhere before it. Where the segments outnumber
/// the samples (a curve at every `n`), the reads of the long segments, far apart, cost more
/// than the sums: there the record-long sums are made once and read by the points on the
/// threads (the same numbers to 1e-15).
fn numerators(
    y: &[f64],
    method: &CurveMethod,
    n_values: &[usize],
    ms: &[usize],
    cancel: &Cancel,
) -> Result<Vec<Vec<f64>>> {
    let len = y.len();
    let segments: usize = n_values.iter().map(|&n| len / n).sum();
    if segments > len {
        let x = Cumsums::new(y, reach(method, 1).0, cancel)?;
        let out = crate::par::map(n_values.len(), |i| {
            let (n, m) = (n_values[i], ms[i]);
            if cancel.is_set() {
                // a placeholder: the whole result is discarded below
                return Vec::new();
            }
            (0..len / n)
                .map(|seg| x.weighted(method, seg * n, n, m))
                .collect()
        });
        cancel.check()?;
        return Ok(out);
    }
    let part = PART.max(4 * n_values.iter().copied().max().unwrap_or(0));
    let starts: Vec<usize> = (0..len).step_by(part).collect();
    let parts: Vec<Vec<Vec<f64>>> = crate::par::map(starts.len(), |i| {
        let lo = starts[i];
        numerators_part(y, method, n_values, ms, lo, lo + part, cancel)
    })
    .into_iter()
    .collect::<Result<_>>()?;
    Ok((0..n_values.len())
        .map(|idx| parts.iter().flat_map(|p| p[idx].iter().copied()).collect())
        .collect())
}

/// The numerators of the segments that start in `lo..hi`, in one pass of the running sums
/// from position `lo` that holds only the last `CHUNK + max(n) + 2` positions: a segment is
/// taken once its last position is summed, by `weighted_from`, without arrays of the
/// record's length and their strided reads (measured on 1.2e6 samples: half the curve).
fn numerators_part(
    y: &[f64],
    method: &CurveMethod,
    n_values: &[usize],
    ms: &[usize],
    lo: usize,
    hi: usize,
    cancel: &Cancel,
) -> Result<Vec<Vec<f64>>> {
    let len = y.len();
    let levels = reach(method, 1).0;
    let lasts: Vec<usize> = n_values.iter().map(|&n| reach(method, n).1).collect();
    // each point's segments seg0..seg1 start in lo..hi
    let ranges: Vec<(usize, usize)> = n_values
        .iter()
        .map(|&n| {
            let seg1 = (len / n).min(hi.div_ceil(n));
            (lo.div_ceil(n).min(seg1), seg1)
        })
        .collect();
    let final_pos = n_values
        .iter()
        .zip(&lasts)
        .zip(&ranges)
        .filter(|(_, &(seg0, seg1))| seg1 > seg0)
        .map(|((&n, &last), &(_, seg1))| (seg1 - 1) * n + last)
        .max();
    let mut out: Vec<Vec<f64>> = ranges
        .iter()
        .map(|&(a, b)| Vec::with_capacity(b - a))
        .collect();
    let Some(final_pos) = final_pos else {
        return Ok(out);
    };
    // a segment not yet taken starts at most max(n) + 1 before the first unsummed position
    let keep = n_values.iter().copied().max().unwrap_or(0) + 2;
    let chunk = CHUNK.max(keep);
    let (mut s1b, mut tb, mut ub) = (Vec::new(), Vec::new(), Vec::new());
    for (level, buf) in [(1, &mut s1b), (2, &mut tb), (3, &mut ub)] {
        if level == levels || (level == 2 && levels == 3) {
            buf.reserve_exact(chunk + keep);
        }
    }
    let mut state = [Dd::default(); 3];
    let (mut base, mut g) = (lo, lo);
    while g <= final_pos {
        cancel.check()?;
        let drop = (g - base).saturating_sub(keep);
        if drop > 0 {
            for buf in [&mut s1b, &mut tb, &mut ub] {
                if !buf.is_empty() {
                    buf.drain(..drop);
                }
            }
            base += drop;
        }
        let stop = (g + chunk).min(final_pos + 1);
        // s1[g] = sum of y_h over lo < h <= g, t[g+1] = t[g] + s1[g], u[g+1] = u[g] + t[g]
        // (h 1-based; past the record's end, whose sums only the last reads take, zeros)
        let inside = &y[g.min(len)..stop.min(len)];
        running_sums(levels, inside, &mut state, &mut s1b, &mut tb, &mut ub);
        let beyond = stop - g - inside.len();
        if beyond > 0 {
            let zeros = vec![0.0; beyond];
            running_sums(levels, &zeros, &mut state, &mut s1b, &mut tb, &mut ub);
        }
        g = stop;
        for (idx, est) in out.iter_mut().enumerate() {
            let (n, m, last, (seg0, seg1)) = (n_values[idx], ms[idx], lasts[idx], ranges[idx]);
            // the segments whose last read is summed: seg n + last < stop
            let seg = seg0 + est.len();
            let ready = if stop > last {
                ((stop - 1 - last) / n + 1).min(seg1)
            } else {
                0
            };
            if ready > seg {
                take_segments(
                    method,
                    seg * n - base,
                    n,
                    m,
                    ready - seg,
                    &s1b,
                    &tb,
                    &ub,
                    est,
                );
            }
        }
    }
    Ok(out)
}

/// The coefficients in `g` of `p(g - offset)` when they are exact in f64 (degree <= 2 and
/// every term below 2^53, true for records of up to ~10^7.8 samples): the fast path.
#[inline]
fn shifted_exact(c: &[f64], offset: f64) -> Option<[f64; 3]> {
    const EXACT: f64 = 9.0e15;
    let o = -offset;
    match *c {
        [c0] => Some([c0, 0.0, 0.0]),
        [c0, c1] => {
            let t = c1 * o;
            (t.abs() < EXACT).then_some([c0 + t, c1, 0.0])
        }
        [c0, c1, c2] => {
            let (t1, t2, t3) = (c1 * o, c2 * o * o, 2.0 * c2 * o);
            (t1.abs().max(t2.abs()).max(t3.abs()) < EXACT).then_some([c0 + t1 + t2, c1 + t3, c2])
        }
        _ => None,
    }
}

/// The shortest period `p <= 64` with `tau[i] == tau[i + p]` for all i, if any.
pub(crate) fn exact_period(tau: &[f64]) -> Option<usize> {
    (1..=64.min(tau.len())).find(|&p| tau.iter().zip(&tau[p..]).all(|(a, b)| a == b))
}

fn sample_variance(e: &[f64]) -> f64 {
    let k = e.len() as f64;
    let mean = e.iter().sum::<f64>() / k;
    e.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (k - 1.0)
}

/// The checks of `variance_curve`'s inputs; the largest `|dtheta|` and `tau` (their scales)
/// from the same passes.
fn check_inputs(dtheta: &[f64], tau: &[f64], n_values: &[usize]) -> Result<(f64, f64)> {
    if dtheta.is_empty() {
        return Err(Error::invalid("dtheta", "is empty"));
    }
    if tau.len() != dtheta.len() {
        return Err(Error::invalid(
            "tau",
            format!("has length {} but dtheta has {}", tau.len(), dtheta.len()),
        ));
    }
    let d_max = check_finite_max("dtheta", dtheta)?;
    let t_max = check_positive_max("tau", tau)?;
    if n_values.is_empty() {
        return Err(Error::invalid("n_values", "is empty"));
    }
    let len = dtheta.len();
    for &n in n_values {
        if n == 0 {
            return Err(Error::invalid("n_values", "must be >= 1"));
        }
        if len / n < 2 {
            return Err(Error::invalid(
                "n_values",
                format!(
                    "n = {n} leaves {} segment(s) of a {len}-sample record; at least 2 are needed",
                    len / n
                ),
            ));
        }
    }
    Ok((d_max, t_max))
}

/// The BLUE's noise in the scaled units (angle by `2^a`, time by `2^b`), divided by a power
/// of two that brings its larger term to order one: the weights depend only on the ratio
/// `sigma_q2 / (sigma_r2 tau)`, and a noise given in units far from the data's would
/// otherwise leave the float range.
fn unit_blue_noise(noise: &Noise, a: i32, b: i32) -> Result<Noise> {
    use crate::scale::exponent;
    let er = (noise.sigma_r2 > 0.0).then(|| exponent(noise.sigma_r2) + b - 2 * a);
    let eq = (noise.sigma_q2 > 0.0).then(|| exponent(noise.sigma_q2) - 2 * a);
    let common = er.into_iter().chain(eq).max().unwrap_or(0);
    Noise::new(
        0.0,
        ldexp(noise.sigma_r2, b - 2 * a - common),
        ldexp(noise.sigma_q2, -2 * a - common),
    )
}

/// The variance curve of `dtheta` for each `n` of `n_values` (docs/theory.md, "Variance
/// curves and fits"): consecutive segments from the first sample, the remainder left out,
/// ddof = 1, T = mean segment time.
///
/// Data far from order one are brought to it by powers of two first (angle by `2^a`, time
/// by `2^b`, the BLUE's noise with them) and the scale put back on T, the variance and the
/// design sums, so the curve is the same in any unit (docs/theory.md, "Scale").
pub fn variance_curve(
    dtheta: &[f64],
    tau: &[f64],
    n_values: &[usize],
    method: &CurveMethod,
    cancel: &Cancel,
) -> Result<Vec<CurvePoint>> {
    let (d_max, t_max) = check_inputs(dtheta, tau, n_values)?;
    // within 2^-400..2^400 rates (angle / time) and the design sums (1/T^2) fit as they are
    let (a, b) = (shift_for(d_max), shift_for(t_max));
    if a == 0 && b == 0 {
        return check_points(unit_variance_curve(dtheta, tau, n_values, method, cancel)?);
    }
    let method = match method {
        CurveMethod::Blue(noise) => CurveMethod::Blue(unit_blue_noise(noise, a, b)?),
        other => other.clone(),
    };
    let mut points = unit_variance_curve(
        &scaled(dtheta, a),
        &scaled(tau, b),
        n_values,
        &method,
        cancel,
    )?;
    for p in points.iter_mut() {
        p.t = ldexp(p.t, b);
        let unit_variance = p.variance;
        p.variance = ldexp(p.variance, 2 * (a - b));
        if unit_variance > 0.0 && p.variance < f64::MIN_POSITIVE {
            return Err(Error::invalid(
                "dtheta",
                format!(
                    "n = {}: the variance of the estimates (rate^2) is below the float range \
                     (2.2e-308); express dtheta in a smaller angle unit",
                    p.n
                ),
            ));
        }
        p.design_a = ldexp(p.design_a, -b);
        p.design_b = ldexp(p.design_b, -2 * b);
    }
    check_points(points)
}

/// Every number of every point finite, or an error that says which overflowed.
fn check_points(points: Vec<CurvePoint>) -> Result<Vec<CurvePoint>> {
    for p in &points {
        if !p.variance.is_finite() {
            return Err(Error::invalid(
                "dtheta",
                format!(
                    "n = {}: the variance of the estimates overflows the float range",
                    p.n
                ),
            ));
        }
        if !(p.t.is_finite() && p.design_a.is_finite() && p.design_b.is_finite()) {
            return Err(Error::invalid(
                "tau",
                format!(
                    "n = {}: the design sums (1/T, 1/T^2) overflow the float range; the interval \
                     times span too many decades",
                    p.n
                ),
            ));
        }
    }
    Ok(points)
}

fn unit_variance_curve(
    dtheta: &[f64],
    tau: &[f64],
    n_values: &[usize],
    method: &CurveMethod,
    cancel: &Cancel,
) -> Result<Vec<CurvePoint>> {
    if let CurveMethod::MovingAverage(ms) = method {
        if ms.len() != n_values.len() {
            return Err(Error::invalid("m", "needs one value per entry of n_values"));
        }
        for (&n, &m) in n_values.iter().zip(ms) {
            check_m(n, m)?;
        }
    }
    if let CurveMethod::Blue(noise) = method {
        return crate::par::map(n_values.len(), |i| {
            cancel.check()?;
            blue_point(dtheta, tau, n_values[i], noise)
        })
        .into_iter()
        .collect();
    }
    let degree = match method {
        CurveMethod::Mean => 0,
        CurveMethod::MovingAverage(_) => 1,
        _ => 2,
    };
    let ms: Vec<usize> = match method {
        CurveMethod::MovingAverage(ms) => ms.clone(),
        _ => vec![1; n_values.len()],
    };
    let numerators = numerators(dtheta, method, n_values, &ms, cancel)?;
    // tau: cumulative sums for sum(w tau) and the segment time, moments for sum(w^2 tau).
    // With an exact period p every segment's sums are those of the segment at its offset
    // modulo p, so they are built over the first p + max(n) intervals only.
    let period = exact_period(tau);
    let tau_span = match period {
        Some(p) => tau
            .len()
            .min(p + n_values.iter().copied().max().unwrap_or(0) + 1),
        None => tau.len(),
    };
    let tau = &tau[..tau_span];
    let tau_cs = Cumsums::new(tau, degree + 1, cancel)?;
    let tau_moments = match degree {
        0 => None,
        _ => Some(Moments::new(tau, 2 * degree, cancel)?),
    };
    let points = crate::par::map(n_values.len(), |i| {
        let (n, m, numerator) = (n_values[i], ms[i], &numerators[i]);
        if cancel.is_set() {
            // a placeholder: the whole result is discarded below
            return CurvePoint::default();
        }
        let (w, steps) = pieces(method, n, m);
        let w2: Vec<Piece> = w
            .iter()
            .map(|p| Piece {
                start: p.start,
                end: p.end,
                coef: square(&p.coef),
            })
            .collect();
        let k = dtheta.len() / n;
        // (sum w tau, sum w^2 tau, sum tau) of the segment at `offset`
        let tau_sums = |offset: usize| {
            let time = tau_cs.weighted(&CurveMethod::Mean, offset, n, 1);
            let w_tau = tau_cs.weighted(method, offset, n, m);
            let w2_tau = tau_moments
                .as_ref()
                .map_or(time, |t| t.weighted(offset, &w2, &tau_cs));
            (w_tau, w2_tau, time)
        };
        // a segment's terms: (sum w tau, sum w^2 tau / (sum w tau)^2, steps / (sum w tau)^2,
        // sum tau)
        let terms = |offset: usize| {
            let (w_tau, w2_tau, seg_time) = tau_sums(offset);
            let square = w_tau * w_tau;
            (w_tau, w2_tau / square, steps / square, seg_time)
        };
        // with a period, once per phase (only phases that start a whole segment are read)
        let cache: Vec<(f64, f64, f64, f64)> = period.map_or_else(Vec::new, |p| {
            (0..p)
                .map(|o| {
                    if o + n <= dtheta.len() {
                        terms(o)
                    } else {
                        (f64::NAN, f64::NAN, f64::NAN, f64::NAN)
                    }
                })
                .collect()
        });
        // the phase `offset mod p` by steps, no division a segment
        let (step, p) = period.map_or((0, 1), |p| (n % p, p));
        let mut phase = 0;
        let (mut time, mut a, mut b) = (0.0, 0.0, 0.0);
        let estimates: Vec<f64> = numerator
            .iter()
            .enumerate()
            .map(|(seg, &x)| {
                let (w_tau, a_term, b_term, seg_time) = if cache.is_empty() {
                    terms(seg * n)
                } else {
                    let t = cache[phase];
                    phase += step;
                    if phase >= p {
                        phase -= p;
                    }
                    t
                };
                time += seg_time;
                a += a_term;
                b += b_term;
                x / w_tau
            })
            .collect();
        let kf = k as f64;
        CurvePoint {
            n,
            t: time / kf,
            variance: sample_variance(&estimates),
            segments: k,
            design_a: a / kf,
            design_b: b / kf,
        }
    });
    cancel.check()?;
    Ok(points)
}

/// BLUE weights of one segment and their design sums.
struct Solved {
    w: Vec<f64>,
    arw: f64,
    steps: f64,
    w_tau: f64,
}

fn solve(seg_tau: &[f64], noise: &Noise) -> Result<Solved> {
    let w = blue_weights(seg_tau, noise)?;
    let (arw, steps, w_tau) = design_sums(&w, seg_tau);
    Ok(Solved {
        w,
        arw,
        steps,
        w_tau,
    })
}

/// The BLUE point: weights solved per segment (once per phase when tau is periodic).
fn blue_point(dtheta: &[f64], tau: &[f64], n: usize, noise: &Noise) -> Result<CurvePoint> {
    let k = dtheta.len() / n;
    let period = exact_period(tau);
    let mut cache: Vec<Option<Solved>> = (0..period.unwrap_or(0)).map(|_| None).collect();
    let (mut time, mut a, mut b) = (0.0, 0.0, 0.0);
    let mut estimates = Vec::with_capacity(k);
    for seg in 0..k {
        let range = seg * n..(seg + 1) * n;
        let seg_tau = &tau[range.clone()];
        let fresh;
        let s: &Solved = match period {
            Some(p) => {
                let slot = &mut cache[range.start % p];
                if slot.is_none() {
                    *slot = Some(solve(seg_tau, noise)?);
                }
                slot.as_ref()
                    .ok_or_else(|| Error::invalid("tau", "BLUE cache miss"))?
            }
            None => {
                fresh = solve(seg_tau, noise)?;
                &fresh
            }
        };
        time += seg_tau.iter().sum::<f64>();
        a += s.arw / (s.w_tau * s.w_tau);
        b += s.steps / (s.w_tau * s.w_tau);
        estimates.push(crate::estimate::dot(&s.w, &dtheta[range]) / s.w_tau);
    }
    let kf = k as f64;
    Ok(CurvePoint {
        n,
        t: time / kf,
        variance: sample_variance(&estimates),
        segments: k,
        design_a: a / kf,
        design_b: b / kf,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimate::{mean_weights, moving_average_weights, parabolic_weights};

    fn direct(d: &[f64], tau: &[f64], n: usize, w: &[f64]) -> (f64, f64, f64) {
        let k = d.len() / n;
        let e: Vec<f64> = (0..k)
            .map(|s| {
                crate::estimate::dot(w, &d[s * n..(s + 1) * n])
                    / crate::estimate::dot(w, &tau[s * n..(s + 1) * n])
            })
            .collect();
        let a: f64 = (0..k)
            .map(|s| {
                let (arw, _, wt) = design_sums(w, &tau[s * n..(s + 1) * n]);
                arw / (wt * wt)
            })
            .sum::<f64>()
            / k as f64;
        (sample_variance(&e), a, k as f64)
    }

    #[test]
    fn segments_side_by_side_equal_the_segments_in_turn() {
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            Dd::from(1e6 + (state >> 11) as f64 / (1u64 << 53) as f64) + Dd::from(1e-12)
        };
        let sums: [Vec<Dd>; 3] = std::array::from_fn(|_| (0..400).map(|_| next()).collect());
        let [s1, t, u] = &sums;
        for method in [
            CurveMethod::Mean,
            CurveMethod::MovingAverage(vec![3]),
            CurveMethod::Parabolic,
        ] {
            for (n, m, o) in [(7, 3, 0), (10, 1, 5), (10, 10, 2), (13, 6, 1)] {
                for count in 0..=9 {
                    let mut got = vec![-1.0];
                    take_segments(&method, o, n, m, count, s1, t, u, &mut got);
                    let want: Vec<f64> = std::iter::once(-1.0)
                        .chain((0..count).map(|k| {
                            weighted_from(&method, o + k * n, n, m, |p| s1[p], |p| t[p], |p| u[p])
                        }))
                        .collect();
                    assert_eq!(got, want, "{method:?} n {n} m {m} count {count}");
                }
            }
        }
    }

    #[test]
    fn matches_direct_computation() {
        let len = 1003;
        let d: Vec<f64> = (0..len)
            .map(|i| 7.0 + ((i * 7919) % 101) as f64 * 0.01)
            .collect();
        for tau in [
            (0..len)
                .map(|i| [2.9, 2.4, 2.9, 2.4][i % 4])
                .collect::<Vec<f64>>(),
            (0..len)
                .map(|i| 1.0 + ((i * 31) % 17) as f64 * 0.05)
                .collect(),
        ] {
            for n in [1usize, 2, 7, 40, 41, 500] {
                let cases: Vec<(CurveMethod, Vec<f64>)> = vec![
                    (CurveMethod::Mean, mean_weights(n).unwrap()),
                    (
                        CurveMethod::MovingAverage(vec![n.div_ceil(3)]),
                        moving_average_weights(n, n.div_ceil(3)).unwrap(),
                    ),
                    (CurveMethod::Parabolic, parabolic_weights(n).unwrap()),
                ];
                for (method, w) in cases {
                    let p = variance_curve(&d, &tau, &[n], &method, &Cancel::new()).unwrap()[0];
                    let (v, a, k) = direct(&d, &tau, n, &w);
                    assert_eq!(p.segments as f64, k);
                    assert!(
                        (p.variance - v).abs() <= 1e-9 * v,
                        "{method:?} n={n}: {} vs {v}",
                        p.variance
                    );
                    assert!((p.design_a - a).abs() <= 1e-9 * a);
                }
            }
        }
    }

    #[test]
    fn numerators_by_parts_equal_the_whole_record_sums() {
        // a record over three parts, segments straddling the part boundaries, data far from
        // zero; and a set of n whose segments outnumber the samples (the record-long sums)
        let len = 2 * PART + 3001;
        let y: Vec<f64> = (0..len)
            .map(|i| 1e3 + ((i * 7919) % 1013) as f64 * 1e-3)
            .collect();
        for (method, n_values) in [
            (CurveMethod::Mean, vec![7usize, 41, 1000, 5000]),
            (CurveMethod::MovingAverage(vec![]), vec![7, 41, 1000, 5000]),
            (CurveMethod::Parabolic, vec![7, 41, 1000, 5000]),
            (CurveMethod::MovingAverage(vec![]), vec![1, 2, 3, len / 2]),
        ] {
            let ms: Vec<usize> = n_values.iter().map(|&n| n.div_ceil(3)).collect();
            let whole = Cumsums::new(&y, reach(&method, 1).0, &Cancel::new()).unwrap();
            let parts = numerators(&y, &method, &n_values, &ms, &Cancel::new()).unwrap();
            let segments: usize = n_values.iter().map(|&n| len / n).sum();
            assert_eq!(segments > len, n_values[0] == 1);
            for ((&n, &m), got) in n_values.iter().zip(&ms).zip(&parts) {
                assert_eq!(got.len(), len / n);
                for (seg, &x) in got.iter().enumerate() {
                    let want = whole.weighted(&method, seg * n, n, m);
                    assert!(
                        (x - want).abs() <= 1e-15 * want.abs(),
                        "{method:?} n={n} seg={seg}: {x} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn too_few_segments_is_an_error() {
        let d = vec![1.0; 10];
        let t = vec![1.0; 10];
        assert_eq!(
            variance_curve(&d, &t, &[6], &CurveMethod::Mean, &Cancel::new())
                .unwrap_err()
                .arg(),
            "n_values"
        );
        assert_eq!(
            variance_curve(&d, &t, &[0], &CurveMethod::Mean, &Cancel::new())
                .unwrap_err()
                .arg(),
            "n_values"
        );
        assert!(variance_curve(&d, &t, &[5], &CurveMethod::Mean, &Cancel::new()).is_ok());
    }
}
