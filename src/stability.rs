//! Confidence of the deviation family (docs/theory.md, "Confidence of a deviation"): the
//! equivalent degrees of freedom of a variance built on `d`-th differences of the phase
//! (Greenhall & Riley, "Uncertainty of stability variances based on finite differences",
//! PTTI 2003), and the power-law noise type at each averaging factor from the lag-1
//! autocorrelation (Riley & Greenhall, "Power law noise identification using the lag 1
//! autocorrelation", EFTF 2004), the two steps Stable32 takes before its chi-square
//! interval.

use crate::error::{Error, Result};
use crate::lanes::dot3;

/// Terms summed exactly before Greenhall's large-J approximations take over.
const J_MAX: f64 = 100.0;

/// The generalised autocovariance kernel of phase noise `S_x ~ f^alpha - 2`, eq 7.
fn sw(t: f64, alpha: i32) -> f64 {
    let a = t.abs();
    let log_term = |p: i32| if a == 0.0 { 0.0 } else { a.powi(p) * a.ln() };
    match alpha {
        2 => -a,
        1 => log_term(2),
        0 => a.powi(3),
        -1 => log_term(4),
        -2 => a.powi(5),
        -3 => log_term(6),
        _ => a.powi(7), // -4, the only value left after `check_alpha`
    }
}

/// Eq 8: the kernel after the averaging filter of factor `f` (`f = inf`: no averaging).
fn sx(t: f64, f: f64, alpha: i32) -> f64 {
    if f.is_infinite() {
        return sw(t, alpha + 2);
    }
    f * f * (2.0 * sw(t, alpha) - sw(t - 1.0 / f, alpha) - sw(t + 1.0 / f, alpha))
}

/// Eq 9: after the `d`-th difference, `sum_k (-1)^k C(2d, d+k) sx(t + k)`.
fn sz(t: f64, f: f64, alpha: i32, d: i32) -> f64 {
    const ROWS: [[f64; 4]; 3] = [
        [2.0, -1.0, 0.0, 0.0],
        [6.0, -4.0, 1.0, 0.0],
        [20.0, -15.0, 6.0, -1.0],
    ];
    let row = &ROWS[(d - 1) as usize];
    let mut s = row[0] * sx(t, f, alpha);
    for (k, c) in row.iter().enumerate().skip(1) {
        if *c != 0.0 {
            let k = k as f64;
            s += c * (sx(t - k, f, alpha) + sx(t + k, f, alpha));
        }
    }
    s
}

/// Eq 10: `sz(0)^2 + (1 - J/M) sz(J/S)^2 + 2 sum_{j<J} (1 - j/M) sz(j/S)^2`.
fn basic_sum(j: f64, m_terms: f64, s: f64, f: f64, alpha: i32, d: i32) -> f64 {
    let sq = |t: f64| {
        let z = sz(t, f, alpha, d);
        z * z
    };
    let mut total = sq(0.0) + (1.0 - j / m_terms) * sq(j / s);
    let mut i = 1.0;
    while i < j {
        total += 2.0 * (1.0 - i / m_terms) * sq(i / s);
        i += 1.0;
    }
    total
}

/// Eq 13's reciprocal, `basic_sum / (sz(0)^2 M)`.
fn inverse_edf_sum(j: f64, m_terms: f64, s: f64, f: f64, alpha: i32, d: i32) -> f64 {
    let z0 = sz(0.0, f, alpha, d);
    basic_sum(j, m_terms, s, f, alpha, d) / (z0 * z0 * m_terms)
}

/// Table 1 (modified variances): `(a0, a1)` of `1/edf ~ (a0 - a1/r)/r`.
fn table1(alpha: i32, d: i32) -> Option<(f64, f64)> {
    const T: [[(f64, f64); 3]; 7] = [
        [
            (2.0 / 3.0, 1.0 / 3.0),
            (7.0 / 9.0, 1.0 / 2.0),
            (22.0 / 25.0, 2.0 / 3.0),
        ],
        [(0.840, 0.345), (0.997, 0.616), (1.141, 0.843)],
        [(1.079, 0.368), (1.033, 0.607), (1.184, 0.848)],
        [(f64::NAN, 0.0), (1.048, 0.534), (1.180, 0.816)],
        [(f64::NAN, 0.0), (1.302, 0.535), (1.175, 0.777)],
        [(f64::NAN, 0.0), (f64::NAN, 0.0), (1.194, 0.703)],
        [(f64::NAN, 0.0), (f64::NAN, 0.0), (1.489, 0.702)],
    ];
    let v = T[(2 - alpha) as usize][(d - 1) as usize];
    (!v.0.is_nan()).then_some(v)
}

/// Table 2 (unmodified variances, alpha <= 0; the alpha = 1 row with Table 3).
fn table2(alpha: i32, d: i32) -> Option<(f64, f64)> {
    const T: [[(f64, f64); 3]; 7] = [
        [
            (3.0 / 2.0, 1.0 / 2.0),
            (35.0 / 18.0, 1.0),
            (231.0 / 100.0, 3.0 / 2.0),
        ],
        [(78.6, 25.2), (790.0, 410.0), (9950.0, 6520.0)],
        [
            (2.0 / 3.0, 1.0 / 6.0),
            (2.0 / 3.0, 1.0 / 3.0),
            (7.0 / 9.0, 1.0 / 2.0),
        ],
        [(f64::NAN, 0.0), (0.852, 0.375), (0.997, 0.617)],
        [(f64::NAN, 0.0), (1.079, 0.368), (1.033, 0.607)],
        [(f64::NAN, 0.0), (f64::NAN, 0.0), (1.053, 0.553)],
        [(f64::NAN, 0.0), (f64::NAN, 0.0), (1.302, 0.535)],
    ];
    let row = (2 - alpha) as usize;
    let v = *T.get(row)?.get((d - 1) as usize)?;
    (!v.0.is_nan()).then_some(v)
}

/// Table 3 (alpha = 1, unmodified): `(b0, b1)` of the normaliser `b0 + b1 ln m`.
fn table3(d: i32) -> (f64, f64) {
    [(6.0, 4.0), (15.23, 12.0), (47.8, 40.0)][(d - 1) as usize]
}

fn check_alpha(alpha: i32, d: i32) -> Result<()> {
    if !(1..=3).contains(&d) {
        return Err(Error::invalid("d", format!("must be 1, 2 or 3, got {d}")));
    }
    if !(-4..=2).contains(&alpha) || alpha + 2 * d <= 1 {
        return Err(Error::invalid(
            "alpha",
            format!("must be an integer in -4..=2 with alpha + 2 d > 1 (d = {d}), got {alpha}"),
        ));
    }
    Ok(())
}

/// Equivalent degrees of freedom of a `d`-th difference variance of `n_phase` phase
/// points at averaging factor `m` under power-law noise `alpha` (Greenhall & Riley 2003,
/// sections 4-5): `modified` for MVAR/TVAR (filter factor 1, else `m`), `overlapping` for
/// stride 1 (else `m`). Exact sums up to 100 terms, their tables beyond.
pub fn edf_greenhall(
    alpha: i32,
    d: i32,
    m: usize,
    n_phase: usize,
    overlapping: bool,
    modified: bool,
) -> Result<f64> {
    check_alpha(alpha, d)?;
    if m == 0 {
        return Err(Error::invalid("m", "must be >= 1"));
    }
    let mf = m as f64;
    let df = d as f64;
    let f = if modified { 1.0 } else { mf };
    let s = if overlapping { mf } else { 1.0 };
    let filter_len = mf / f + mf * df;
    let n = n_phase as f64;
    if n < filter_len {
        return Err(Error::invalid(
            "m",
            format!(
                "averaging factor {m} needs more than {filter_len} phase points, got {n_phase}"
            ),
        ));
    }
    let m_terms = 1.0 + (s * (n - filter_len) / mf).floor();
    let j = m_terms.min((df + 1.0) * s);
    let r = m_terms / s;
    let inv = if modified {
        // case 1, every alpha
        if j <= J_MAX {
            inverse_edf_sum(j, m_terms, s, 1.0, alpha, d)
        } else if r > df + 1.0 {
            let (a0, a1) = table1(alpha, d).ok_or_else(|| table_gap(alpha, d))?;
            (a0 - a1 / r) / r
        } else {
            inverse_edf_sum(J_MAX, J_MAX, J_MAX / r, 1.0, alpha, d)
        }
    } else if alpha <= 0 {
        // case 2: the filter factor m may be replaced by infinity when m (d+1) > J_MAX
        let f2 = if mf * (df + 1.0) <= J_MAX {
            mf
        } else {
            f64::INFINITY
        };
        if j <= J_MAX {
            inverse_edf_sum(j, m_terms, s, f2, alpha, d)
        } else if r > df + 1.0 {
            let (a0, a1) = table2(alpha, d).ok_or_else(|| table_gap(alpha, d))?;
            (a0 - a1 / r) / r
        } else {
            inverse_edf_sum(J_MAX, J_MAX, J_MAX / r, f64::INFINITY, alpha, d)
        }
    } else if alpha == 1 {
        // case 3: flicker PM, normalised by b0 + b1 ln m
        let (b0, b1) = table3(d);
        let norm = b0 + b1 * mf.ln();
        if j <= J_MAX {
            inverse_edf_sum(j, m_terms, s, mf, 1, d)
        } else if r > df + 1.0 {
            let (a0, a1) = table2(1, d).ok_or_else(|| table_gap(alpha, d))?;
            (a0 - a1 / r) / (norm * norm * r)
        } else {
            let mp = J_MAX / r;
            basic_sum(J_MAX, J_MAX, mp, mp, 1, d) / (norm * norm * J_MAX)
        }
    } else {
        // case 4: white PM; for r > d the closed form, else the exact sum (its terms
        // vanish beyond one filter length, so it is cheap)
        if r.ceil() > df {
            let a0 = binomial(4 * d, 2 * d) / binomial(2 * d, d).powi(2);
            (a0 - df / 2.0 / r) / m_terms
        } else {
            inverse_edf_sum(m_terms, m_terms, s, mf, 2, d)
        }
    };
    if !(inv.is_finite() && inv > 0.0) {
        return Err(Error::invalid(
            "m",
            format!(
                "no positive degrees of freedom for alpha {alpha}, d {d}, m {m}, {n_phase} points"
            ),
        ));
    }
    Ok(1.0 / inv)
}

fn table_gap(alpha: i32, d: i32) -> Error {
    Error::invalid(
        "alpha",
        format!("no Greenhall table entry for alpha {alpha}, d {d}"),
    )
}

fn binomial(n: i32, k: i32) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * f64::from(n - i) / f64::from(i + 1))
}

/// Lag-1 autocorrelation `sum (x_i - mean)(x_{i+1} - mean) / sum (x_i - mean)^2`.
fn lag1(x: &[f64]) -> f64 {
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    let den: f64 = x.iter().map(|v| (v - mean) * (v - mean)).sum();
    let num: f64 = x.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum();
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// The least-squares polynomial of degree 1 or 2 in the index of `k x` (`k` a power of
/// two that keeps the sums in range), on the orthogonal basis `1, t, t^2 - mean(t^2)` of the
/// centred, unit-scaled index `t`, whose norms have closed forms.
struct Trend {
    coef: [f64; 3],
    centre: f64,
    inv_half: f64,
    t2_mean: f64,
    k: f64,
}

impl Trend {
    fn of(x: &[f64], deg: usize, k: f64) -> Self {
        let n = x.len() as f64;
        let centre = (n - 1.0) / 2.0;
        let inv_half = 1.0 / centre.max(1.0);
        // sum (i - c)^2 = n (n^2 - 1) / 12, sum (i - c)^4 = n (n^2 - 1) (3 n^2 - 7) / 240
        let s2 = n * (n * n - 1.0) / 12.0 * inv_half.powi(2);
        let s4 = n * (n * n - 1.0) * (3.0 * n * n - 7.0) / 240.0 * inv_half.powi(4);
        let t2_mean = s2 / n;
        let [sx, sxt, sxt2] = trend_sums_dispatch(x, centre, inv_half, k);
        let mut coef = [sx / n, 0.0, 0.0];
        if s2 > 0.0 {
            coef[1] = sxt / s2;
        }
        let norm2 = s4 - n * t2_mean * t2_mean;
        if deg >= 2 && norm2 > 0.0 {
            coef[2] = (sxt2 - t2_mean * sx) / norm2;
        }
        Trend {
            coef,
            centre,
            inv_half,
            t2_mean,
            k,
        }
    }

    /// The scaled residual at index `i` (an integer held in a float, which vectorises).
    #[inline(always)]
    fn residual(&self, i: f64, v: f64) -> f64 {
        let t = (i - self.centre) * self.inv_half;
        v * self.k - self.coef[0] - self.coef[1] * t - self.coef[2] * (t * t - self.t2_mean)
    }
}

/// `sum k x`, `sum k x t`, `sum k x t^2` over the centred index `t`, in four lanes so the
/// sums do not wait on each other's additions.
#[inline(always)]
fn trend_sums(x: &[f64], centre: f64, inv_half: f64, k: f64) -> [f64; 3] {
    let (mut sx, mut sxt, mut sxt2) = ([0.0f64; 4], [0.0f64; 4], [0.0f64; 4]);
    let mut chunks = x.chunks_exact(4);
    let mut base = -centre;
    for c in &mut chunks {
        for l in 0..4 {
            let t = (base + l as f64) * inv_half;
            let v = c[l] * k;
            sx[l] += v;
            sxt[l] += v * t;
            sxt2[l] += v * t * t;
        }
        base += 4.0;
    }
    let lanes = crate::lanes::total4;
    let mut out = [lanes(sx), lanes(sxt), lanes(sxt2)];
    for (l, &v) in chunks.remainder().iter().enumerate() {
        let t = (base + l as f64) * inv_half;
        let v = v * k;
        out[0] += v;
        out[1] += v * t;
        out[2] += v * t * t;
    }
    out
}

simd_dispatch! {
    /// `trend_sums` on the widest vectors the CPU has.
    fn trend_sums_dispatch(x: &[f64], centre: f64, inv_half: f64, k: f64) -> [f64; 3] = trend_sums
}

/// `(sum e, sum e^2, sum e_i e_{i+1}, e_last)` of the residuals `e` from `x[1..]` on, given
/// the first residual.
#[inline(always)]
fn lag1_sums(x: &[f64], trend: &Trend, first: f64) -> [f64; 4] {
    let (mut sum, mut sq, mut cross) = ([0.0f64; 4], [0.0f64; 4], [0.0f64; 4]);
    let mut prev = first;
    let rest = &x[1..];
    let mut chunks = rest.chunks_exact(4);
    let mut i = 1.0;
    for c in &mut chunks {
        let mut e = [0.0f64; 4];
        for l in 0..4 {
            e[l] = trend.residual(i + l as f64, c[l]);
        }
        let before = [prev, e[0], e[1], e[2]];
        for l in 0..4 {
            sum[l] += e[l];
            sq[l] += e[l] * e[l];
            cross[l] += before[l] * e[l];
        }
        prev = e[3];
        i += 4.0;
    }
    let lanes = crate::lanes::total4;
    let (mut sum, mut sq, mut cross) =
        (lanes(sum) + first, lanes(sq) + first * first, lanes(cross));
    for &v in chunks.remainder() {
        let e = trend.residual(i, v);
        sum += e;
        sq += e * e;
        cross += prev * e;
        prev = e;
        i += 1.0;
    }
    [sum, sq, cross, prev]
}

simd_dispatch! {
    /// `lag1_sums` on the widest vectors the CPU has.
    fn lag1_sums_dispatch(x: &[f64], trend: &Trend, first: f64) -> [f64; 4] = lag1_sums
}

/// Lag-1 autocorrelation of the detrended series, in one pass without storing it.
fn lag1_detrended(x: &[f64], trend: &Trend) -> f64 {
    let first = trend.residual(0.0, x[0]);
    let [sum, sq, cross, last] = lag1_sums_dispatch(x, trend, first);
    let nf = x.len() as f64;
    let mean = sum / nf;
    let den = sq - nf * mean * mean;
    let num = cross - mean * ((sum - last) + (sum - first)) + (nf - 1.0) * mean * mean;
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// Fewest points the lag-1 method identifies from (Riley & Greenhall).
pub const NOISE_ID_MIN_POINTS: usize = 30;

/// Most points the lag-1 method uses (the first ones): the estimate's standard error is then
/// 0.004, against noise classes 0.5 wide in rho, and a long record is not read twice more
/// for each short averaging time (at 2^18 points the identification took a fifth of an
/// octave Allan deviation of 2e6 samples).
pub const NOISE_ID_MAX_POINTS: usize = 1 << 16;

/// The power-law exponent at averaging factor `af` by the lag-1 autocorrelation: frequency
/// data averaged in blocks of `af` and detrended (degree 1), or phase data decimated by `af`
/// and detrended (degree 2), at most the first `NOISE_ID_MAX_POINTS` of them; then
/// differenced until `rho = r1 / (1 + r1) < 0.25` (at least
/// `dmin`, at most `dmax` times), `alpha = -round(2 rho) - 2 d` (+ 2 for phase). `None`
/// when fewer than 30 points remain. Returns `(alpha rounded, alpha, d, rho)`.
pub fn noise_id(
    x: &[f64],
    af: usize,
    phase: bool,
    dmin: usize,
    dmax: usize,
) -> Option<(i32, f64, usize, f64)> {
    if af == 0 {
        return None;
    }
    let x = &x[..x.len().min(NOISE_ID_MAX_POINTS.saturating_mul(af))];
    let v: std::borrow::Cow<[f64]> = if af == 1 {
        std::borrow::Cow::Borrowed(x)
    } else if phase {
        x.iter().step_by(af).copied().collect()
    } else {
        x.chunks_exact(af)
            .map(|c| c.iter().sum::<f64>() / af as f64)
            .collect()
    };
    identify(&v, phase, dmin, dmax)
}

/// `noise_id` read from the phase `ph` (length N + 1, any offset or linear trend, as
/// `allan::oadev_with_phase` gives it) in O(N / af): for frequency data the block sums
/// `ph[(j+1) af] - ph[j af]` (the averages times `af`: the identification is a ratio of
/// sums, so the scale does not matter and no division is spent per point), for phase data
/// the decimated `ph[j af]` (a linear trend is removed by the degree-2 detrend).
pub fn noise_id_from_phase(
    ph: &[f64],
    af: usize,
    phase: bool,
    dmin: usize,
    dmax: usize,
) -> Option<(i32, f64, usize, f64)> {
    if af == 0 || ph.is_empty() {
        return None;
    }
    let points = phase_id_points(ph.len(), af, phase);
    let v: Vec<f64> = if phase {
        (0..points).map(|j| ph[j * af]).collect()
    } else {
        (0..points).map(|j| ph[(j + 1) * af] - ph[j * af]).collect()
    };
    identify(&v, phase, dmin, dmax)
}

/// Points `noise_id_from_phase` identifies from.
fn phase_id_points(len: usize, af: usize, phase: bool) -> usize {
    let points = if phase {
        len.div_ceil(af)
    } else {
        (len - 1) / af
    };
    points.min(NOISE_ID_MAX_POINTS)
}

/// The lag-1 identification of one series (already averaged or decimated).
fn identify(v: &[f64], phase: bool, dmin: usize, dmax: usize) -> Option<(i32, f64, usize, f64)> {
    if v.len() < NOISE_ID_MIN_POINTS {
        return None;
    }
    let shift = crate::scale::finite_max_abs(v).map_or(0, crate::scale::shift_for);
    let trend = Trend::of(
        v,
        if phase { 2 } else { 1 },
        crate::scale::ldexp(1.0, -shift),
    );
    let shift_alpha = if phase { 2.0 } else { 0.0 };
    let result = |rho: f64, d: usize| {
        let alpha = -2.0 * (rho + d as f64) + shift_alpha;
        let alpha_int = (-(2.0 * rho).round_ties_even() - 2.0 * d as f64 + shift_alpha) as i32;
        (alpha_int, alpha, d, rho)
    };
    let r1 = lag1_detrended(v, &trend);
    let rho = r1 / (1.0 + r1);
    if dmin == 0 && (rho < 0.25 || dmax == 0) {
        return Some(result(rho, 0));
    }
    // differencing needed: the detrended series, then its differences
    let mut e: Vec<f64> = v
        .iter()
        .enumerate()
        .map(|(i, &val)| trend.residual(i as f64, val))
        .collect();
    let mut d = 0usize;
    loop {
        e = e.windows(2).map(|w| w[1] - w[0]).collect();
        d += 1;
        let r1 = lag1(&e);
        let rho = r1 / (1.0 + r1);
        if d >= dmin && (rho < 0.25 || d >= dmax || e.len() < 3) {
            return Some(result(rho, d));
        }
    }
}

/// The exact equivalent degrees of freedom of the overlapping Allan variance at factor `m`
/// of `n_phase` point-sampled phases under discrete white FM (independent rate samples,
/// such as angle increments over their intervals): the second differences `s_i` have
/// autocovariance `2m - 3k` for `k <= m` and `k - 2m` for `m <= k <= 2m`, so
/// `edf = 2 (sum E s^2)^2 / var(sum s^2) = M^2 r_0^2 / sum_{|k|<M} (M - |k|) r_k^2`.
/// Greenhall's kernel assumes phase averaged over each sample interval and differs from
/// this by up to 17 % at m < 64 (docs/theory.md, "Confidence of a deviation").
pub fn edf_white_fm_overlapping(m: usize, n_phase: usize) -> Result<f64> {
    edf_white_fm_blocks(&[-1.0, 1.0], m, n_phase)
}

/// The EDF of the overlapping Allan variance of white FM mixed with white PM (docs/theory.md,
/// "Allan variance"): the second differences' autocovariance at lag `k` is `w_k + ratio p_k`
/// in units of the white FM's `N^2 tau0` (`w` that of white FM; `p = 6, -4, 1` at
/// `|k| = 0, m, 2m`; `ratio = Q^2 / (N^2 tau0)`), so the sum over lags is white FM's
/// (`edf_white_fm_overlapping`) plus two terms at three lags: O(1) beyond white FM's.
pub fn edf_white_pm_fm(m: usize, n_phase: usize, ratio: f64) -> Result<f64> {
    if !(ratio.is_finite() && ratio >= 0.0) {
        return Err(Error::invalid(
            "ratio",
            format!("must be finite and >= 0, got {ratio}"),
        ));
    }
    let edf_fm = edf_white_fm_overlapping(m, n_phase)?;
    let (mf, terms) = (m as f64, (n_phase - 2 * m) as f64);
    let r0 = 2.0 * mf;
    let white_fm = terms * terms * r0 * r0 / edf_fm;
    // the lags 0, +-m, +-2m that exist (|k| < M)
    let at = |k: f64| if k < terms { terms - k } else { 0.0 };
    let cross = at(0.0) * r0 * 6.0 + 2.0 * at(mf) * (-mf) * (-4.0);
    let pm = at(0.0) * 36.0 + 2.0 * at(mf) * 16.0 + 2.0 * at(2.0 * mf);
    let total = white_fm + 2.0 * ratio * cross + ratio * ratio * pm;
    Ok(terms * terms * (r0 + 6.0 * ratio).powi(2) / total)
}

/// The exact white-FM EDF of an overlapping variance whose terms are `sum_b c_b` times the
/// sum of the rate over block `b` (blocks of `m` samples; `[-1, 1]` for the Allan variance,
/// `[1, -2, 1]` for the Hadamard variance), with `n_phase - B m` terms. The terms'
/// autocovariance at lag `k = q m + t` is `(m - t) A_q + t A_{q+1}`, `A_q = sum_b c_b c_{b+q}`,
/// so the sum over lags costs O(B m).
pub fn edf_white_fm_blocks(coeffs: &[f64], m: usize, n_phase: usize) -> Result<f64> {
    let blocks = coeffs.len();
    if m == 0 || n_phase < blocks * m + 2 {
        return Err(Error::invalid(
            "m",
            format!(
                "averaging factor {m} needs at least {} phase points, got {n_phase}",
                blocks * m + 2
            ),
        ));
    }
    let a: Vec<f64> = (0..=blocks)
        .map(|q| {
            (0..blocks.saturating_sub(q))
                .map(|b| coeffs[b] * coeffs[b + q])
                .sum()
        })
        .collect();
    let terms = n_phase - blocks * m;
    let mf = m as f64;
    let tf = terms as f64;
    let r0 = mf * a[0];
    // den = T r_0^2 + 2 sum_{k=1}^{K-1} (T - k) r_k^2, K = min(blocks m, T), where the lag-k
    // covariance r_k = (m - t) a_q + t a_{q+1} (k = q m + t) is linear in t over each q: the
    // sum over a q is a cubic in t, summed in closed form (O(blocks), not O(m))
    let lags = (blocks * m).min(terms);
    let mut den = tf * r0 * r0;
    for q in 0..blocks {
        let first = if q == 0 { 1 } else { 0 };
        let last = m.min(lags.saturating_sub(q * m));
        if first >= last {
            continue;
        }
        den += 2.0 * cubic_sum(tf - (q * m) as f64, mf * a[q], a[q + 1] - a[q], first, last);
    }
    Ok(tf * tf * r0 * r0 / den)
}

/// `sum_{t = t0}^{t1 - 1} (c - t) (alpha + beta t)^2` from the power sums of t.
fn cubic_sum(c: f64, alpha: f64, beta: f64, t0: usize, t1: usize) -> f64 {
    // P_p(n) = sum_{t < n} t^p
    let p = |n: usize| {
        let n = n as f64;
        let s1 = n * (n - 1.0) / 2.0;
        [n, s1, (n - 1.0) * n * (2.0 * n - 1.0) / 6.0, s1 * s1]
    };
    let (hi, lo) = (p(t1), p(t0));
    let s: [f64; 4] = std::array::from_fn(|i| hi[i] - lo[i]);
    c * alpha * alpha * s[0]
        + (2.0 * c * alpha * beta - alpha * alpha) * s[1]
        + (c * beta * beta - 2.0 * alpha * beta) * s[2]
        - beta * beta * s[3]
}

/// The noise exponent at each averaging factor from the lag-1 estimates `(alpha, points)`
/// (None: too few points): the first identified one rounded; after it, a change only when
/// the estimate lies beyond the class boundary by its standard error (about
/// `2 / sqrt(points)`), else the previous exponent is kept: one noisy estimate from 30-100
/// points would otherwise flip the exponent and with it the EDF (white FM taken for white
/// PM has 5 times the EDF). Where no estimate exists the last exponent is carried, but a
/// phase-noise one (> 0) becomes white FM, the conservative choice (fewer degrees of
/// freedom) and the likely one, as phase noise fades faster. White FM (0) until something
/// is identified. Returns `(alpha, identified)`.
fn settle_alphas(ids: &[Option<(f64, usize)>], lowest: i32) -> Vec<(i32, bool)> {
    let mut current: Option<i32> = None;
    ids.iter()
        .map(|id| match (*id, current) {
            (Some((a, _)), None) => {
                let v = (a.round_ties_even() as i32).clamp(lowest, 2);
                current = Some(v);
                (v, true)
            }
            (Some((a, points)), Some(prev)) => {
                let se = 2.0 / (points as f64).sqrt();
                if (a - f64::from(prev)).abs() > 0.5 + se {
                    current = Some((a.round_ties_even() as i32).clamp(lowest, 2));
                }
                (current.unwrap_or(prev), true)
            }
            // phase noise fades as 1/tau^2 against 1/tau for white FM, so it is not carried
            (None, c) => (c.unwrap_or(0).min(0), false),
        })
        .collect()
}

/// What a deviation's confidence needs to know of its estimator.
#[derive(Debug, Clone, Copy)]
pub struct Estimator {
    /// Order of the phase difference: 2 for the Allan family, 3 for Hadamard.
    pub d: i32,
    pub overlapping: bool,
    pub modified: bool,
    /// Greenhall's EDF for every noise type; else the exact discrete value for white FM
    /// of the overlapping Allan variance.
    pub greenhall_only: bool,
    /// The total variance: NIST SP 1065 Table 7's EDF for white, flicker and random-walk
    /// FM, the overlapping Allan variance's (fewer) for the phase noises.
    pub total: bool,
}

/// NIST SP 1065 Table 7: the total variance's EDF, `b N / m - c`, for alpha 0, -1, -2.
fn edf_total(alpha: i32, m: usize, n_phase: usize) -> Option<f64> {
    let (b, c) = match alpha {
        0 => (1.50, 0.0),
        -1 => (1.17, 0.22),
        -2 => (0.93, 0.36),
        _ => return None,
    };
    Some(b * n_phase as f64 / m as f64 - c)
}

/// NIST SP 1065 Table 5: the simple EDF of the overlapping Allan variance for white
/// (alpha 2) and flicker (alpha 1) phase noise, `N` phase points.
fn edf_simple_phase_noise(alpha: i32, m: usize, n_phase: usize) -> Option<f64> {
    let (n, m) = (n_phase as f64, m as f64);
    match alpha {
        2 => Some((n + 1.0) * (n - 2.0 * m) / (2.0 * (n - m))),
        1 => {
            let a = (n - 1.0) / (2.0 * m);
            let b = (2.0 * m + 1.0) * (n - 1.0) / 4.0;
            Some((a.ln() * b.ln()).sqrt().exp())
        }
        _ => None,
    }
}

/// The confidence of one deviation point: the noise exponent used (and whether the data
/// identified it), the equivalent degrees of freedom, and the factors that multiply the
/// deviation to give the chi-square interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Confidence {
    pub alpha: i32,
    pub identified: bool,
    pub edf: f64,
    pub lo: f64,
    pub hi: f64,
}

/// `(lo, hi)` factors of a deviation with `edf` degrees of freedom at two-sided `level`:
/// `sqrt(edf / chi2_{(1+level)/2})` and `sqrt(edf / chi2_{(1-level)/2})` (NIST SP 1065
/// eq 45).
pub fn interval_factors(edf: f64, level: f64) -> Result<(f64, f64)> {
    interval_factors_skewed(edf, 1.0, level)
}

/// Largest averaging factor at which `skew_white_fm_blocks` sums exactly; beyond it the
/// factor is computed at this `m` with the terms scaled to the same span ratio (the
/// autocovariance is piecewise linear in `k / m`, so the sums are Riemann sums that have
/// converged: 0.3 % between m = 64 and 256 at equal span ratio).
const SKEW_EXACT_M: usize = 64;

/// The skewness factor `g = skewness / sqrt(8 / edf)` of an overlapping variance of
/// discrete white FM (blocks `coeffs`, as `edf_white_fm_blocks`): 1 for a chi-square,
/// 1.1-1.36 for these sums of correlated squares. With the terms' autocovariance `r_k` and
/// `T` terms, `kappa_2 = 2 sum_a (T - |a|) r_a^2` and `kappa_3 = 8 sum_{a,b} r_a r_b
/// r_{a+b} (T - span(0, a, a + b))` (docs/theory.md, "Confidence of a deviation"): O((B m)^2)
/// up to `SKEW_EXACT_M`.
pub fn skew_white_fm_blocks(coeffs: &[f64], m: usize, n_phase: usize) -> Result<f64> {
    let blocks = coeffs.len();
    if m == 0 || n_phase < blocks * m + 2 {
        return Err(Error::invalid(
            "m",
            format!(
                "averaging factor {m} needs at least {} phase points, got {n_phase}",
                blocks * m + 2
            ),
        ));
    }
    let terms = n_phase - blocks * m;
    let (m, terms) = if m > SKEW_EXACT_M {
        let t = (terms as f64 * SKEW_EXACT_M as f64 / m as f64).round() as usize;
        (SKEW_EXACT_M, t.max(1))
    } else {
        (m, terms)
    };
    let a: Vec<f64> = (0..=blocks)
        .map(|q| {
            (0..blocks.saturating_sub(q))
                .map(|b| coeffs[b] * coeffs[b + q])
                .sum()
        })
        .collect();
    let lags = blocks * m;
    // r_k for |k| < lags: (m - t) a_q + t a_{q+1}, k = q m + t
    let r: Vec<f64> = (0..lags)
        .map(|k| {
            let (q, t) = (k / m, (k % m) as f64);
            (m as f64 - t) * a[q] + t * a[q + 1]
        })
        .collect();
    let tf = terms as f64;
    // the lags that meet a span below T (span_count > 0): 0..=top
    let top = (lags - 1).min(terms - 1);
    // (T - v) for v = 0..=top, the weight of a span v
    let weight: Vec<f64> = (0..=top).map(|v| tf - v as f64).collect();
    let k2 = r[0] * r[0] * tf + 2.0 * dot3(&r[1..=top], &r[1..=top], &weight[1..]);
    // kappa_3's sum over (x, y) is even under (x, y) -> (-x, -y), so twice its x > 0 half
    // plus x = 0; at x >= 0 the span of (0, x, x + y) is -y, x or x + y as y < -x,
    // -x <= y < 0 or y >= 0, whose two outer pieces are one sum over v = |y| or x + y:
    // r_x [2 sum_(v = x+1..=top) r_v r_(v-x) (T - v) + (T - x) (r_x r_0 + sum_(u=1..=x) r_u r_(x-u))]
    let mut k3 = 0.0;
    for x in 0..=top {
        let rx = r[x];
        if rx == 0.0 {
            continue;
        }
        let outer = dot3(&r[x + 1..=top], &r[1..=top - x], &weight[x + 1..]);
        let inner: f64 = (1..=x).map(|u| r[u] * r[x - u]).sum();
        let term = rx * (2.0 * outer + weight[x] * (rx * r[0] + inner));
        k3 += if x == 0 { term } else { 2.0 * term };
    }
    let k1 = tf * r[0];
    let edf = 2.0 * k1 * k1 / (2.0 * k2);
    let skew = 8.0 * k3 / (2.0 * k2).powf(1.5);
    Ok(skew * (edf / 8.0).sqrt())
}

/// `(lo, hi)` factors of a deviation whose variance estimate has `edf` degrees of freedom
/// and skewness factor `skew` (`g` of `skew_white_fm_blocks`; 1 gives `interval_factors`):
/// the three-moment (Pearson) approximation `s^2 / sigma^2 ~ (1 - 1/g) + (g / edf)
/// chi2_{edf / g^2}`, which holds the level where the chi-square of the same two moments
/// covers 70-73 % for 68.3 % at EDF 4-10.
pub fn interval_factors_skewed(edf: f64, skew: f64, level: f64) -> Result<(f64, f64)> {
    if !(level > 0.0 && level < 1.0) {
        return Err(Error::invalid(
            "confidence",
            format!("must be in (0, 1), got {level}"),
        ));
    }
    if !(skew.is_finite() && skew > 0.0) {
        return Err(Error::invalid(
            "skew",
            format!("must be finite and > 0, got {skew}"),
        ));
    }
    let nu = edf / (skew * skew);
    let (shift, scale) = (1.0 - 1.0 / skew, skew / edf);
    let q_hi = shift + scale * crate::quantile::chi2_ppf(0.5 + level / 2.0, nu)?;
    let q_lo = shift + scale * crate::quantile::chi2_ppf(0.5 - level / 2.0, nu)?;
    let hi = if q_lo > 0.0 {
        (1.0 / q_lo).sqrt()
    } else {
        f64::INFINITY
    };
    Ok(((1.0 / q_hi).sqrt(), hi))
}

/// The confidence at every averaging factor of `ms` (ascending) of a deviation of the
/// phase `ph` (of phase or of frequency data, as `allan::oadev_with_phase` gives it): the noise exponent from `alpha`
/// when given, else identified by the lag-1 autocorrelation where at least 30 averaged
/// points remain (kept steady by `settle_alphas`) and carried beyond, clamped to the range the estimator's EDF covers; then Greenhall's EDF and
/// the chi-square factors.
pub fn confidence(
    ph: &[f64],
    phase: bool,
    ms: &[usize],
    estimator: Estimator,
    alpha: Option<&[i32]>,
    level: f64,
) -> Result<Vec<Confidence>> {
    let n_phase = ph.len();
    let lowest = 2 - 2 * estimator.d;
    let alphas: Vec<(i32, bool)> = match alpha {
        Some(a) => {
            if a.len() != ms.len() {
                return Err(Error::invalid(
                    "alpha",
                    "needs one value per averaging time",
                ));
            }
            for &v in a {
                check_alpha(v, estimator.d)?;
            }
            a.iter().map(|&v| (v, false)).collect()
        }
        None => {
            let ids: Vec<Option<(f64, usize)>> = crate::par::map(ms.len(), |i| {
                let points = phase_id_points(ph.len(), ms[i], phase);
                noise_id_from_phase(ph, ms[i], phase, 0, estimator.d as usize)
                    .map(|(_, a, ..)| (a, points))
            });
            settle_alphas(&ids, lowest)
        }
    };
    crate::par::map(ms.len(), |i| {
        let (m, (alpha, identified)) = (ms[i], alphas[i]);
        // white FM: the exact EDF of independent rate samples for the Allan and
        // Hadamard variances, and for the total variance at m < 4, where it is the Allan
        // variance's (Table 7 overstates it there: 1537 against 682 at m = 1)
        let blocks: Option<&[f64]> = match (estimator.d, estimator.modified) {
            (2, false) => Some(&[-1.0, 1.0]),
            (3, false) => Some(&[1.0, -2.0, 1.0]),
            _ => None,
        };
        let exact_blocks = blocks.filter(|c| {
            !estimator.greenhall_only
                && alpha == 0
                && estimator.overlapping
                && (!estimator.total || (m < 4 && n_phase >= c.len() * m + 2))
        });
        let total = if estimator.total {
            edf_total(alpha, m, n_phase).or_else(|| {
                // phase noise: Stable32 and allantools take Table 5's simple EDF; ours
                // keeps the Allan variance's Greenhall EDF, which is smaller (wider)
                estimator
                    .greenhall_only
                    .then(|| edf_simple_phase_noise(alpha, m, n_phase))
                    .flatten()
                    .filter(|e| e.is_finite() && *e > 0.0)
            })
        } else {
            None
        };
        let edf = if let Some(c) = exact_blocks {
            edf_white_fm_blocks(c, m, n_phase)?
        } else if let Some(e) = total {
            e
        } else {
            edf_greenhall(
                alpha,
                estimator.d,
                m,
                n_phase,
                estimator.overlapping,
                estimator.modified,
            )?
        };
        // white FM outside Greenhall's mode: the exact skewness of the estimate (the
        // total variance's terms are the Allan variance's on the reflected series, and
        // share its factor: 1.29 in both at N = 1024, m = 16-256)
        let skew = match blocks {
            Some(c)
                if !estimator.greenhall_only
                    && alpha == 0
                    && estimator.overlapping
                    && n_phase >= c.len() * m + 2 =>
            {
                skew_white_fm_blocks(c, m, n_phase)?
            }
            _ => 1.0,
        };
        let (lo, hi) = interval_factors_skewed(edf, skew, level)?;
        Ok(Confidence {
            alpha,
            identified,
            edf,
            lo,
            hi,
        })
    })
    .into_iter()
    .collect()
}

#[cfg(test)]
mod mixture_tests {
    use super::*;

    /// tr(G^3) and tr(G^2) of the terms' Gram matrix by the plain triple sum.
    fn skew_brute(coeffs: &[f64], m: usize, n_phase: usize) -> f64 {
        let blocks = coeffs.len();
        let terms = n_phase - blocks * m;
        let h: Vec<f64> = coeffs
            .iter()
            .flat_map(|&c| std::iter::repeat_n(c, m))
            .collect();
        let r = |k: usize| -> f64 {
            if k >= h.len() {
                0.0
            } else {
                (0..h.len() - k).map(|i| h[i] * h[i + k]).sum()
            }
        };
        let g = |i: usize, j: usize| r(i.abs_diff(j));
        let (mut t1, mut t2, mut t3) = (0.0, 0.0, 0.0);
        for i in 0..terms {
            t1 += g(i, i);
            for j in 0..terms {
                t2 += g(i, j) * g(j, i);
                for k in 0..terms {
                    t3 += g(i, j) * g(j, k) * g(k, i);
                }
            }
        }
        let (k2, k3) = (2.0 * t2, 8.0 * t3);
        let edf = 2.0 * t1 * t1 / k2;
        k3 / k2.powf(1.5) * (edf / 8.0).sqrt()
    }

    #[test]
    fn skew_factor_equals_the_triple_sum() {
        for coeffs in [&[-1.0, 1.0][..], &[1.0, -2.0, 1.0][..]] {
            for (m, n_phase) in [(1usize, 30usize), (3, 40), (5, 17), (8, 60), (10, 33)] {
                if n_phase < coeffs.len() * m + 2 {
                    continue;
                }
                let got = skew_white_fm_blocks(coeffs, m, n_phase).unwrap();
                let want = skew_brute(coeffs, m, n_phase);
                assert!(
                    (got / want - 1.0).abs() < 1e-10,
                    "{coeffs:?} m {m}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn skewed_factors_reduce_to_chi_square_ones() {
        for edf in [1.5, 4.0, 30.0, 700.0] {
            let (a, b) = interval_factors_skewed(edf, 1.0, 0.683).unwrap();
            let lo = (edf / crate::quantile::chi2_ppf(0.5 + 0.683 / 2.0, edf).unwrap()).sqrt();
            let hi = (edf / crate::quantile::chi2_ppf(0.5 - 0.683 / 2.0, edf).unwrap()).sqrt();
            assert!((a / lo - 1.0).abs() < 1e-12 && (b / hi - 1.0).abs() < 1e-12);
            // the skewed estimate's lower tail is bounded (by 1 - 1/g): the chi-square of
            // the same two moments is too wide at both ends
            let (c, d) = interval_factors_skewed(edf, 1.3, 0.683).unwrap();
            assert!(c > a && d < b, "{edf}: {c} {d} vs {a} {b}");
        }
        assert!(interval_factors_skewed(4.0, f64::NAN, 0.683).is_err());
    }

    #[test]
    fn white_pm_fm_edf_equals_the_sum_over_lags() {
        for (m, n_phase) in [(1usize, 50usize), (4, 41), (7, 300), (20, 45), (16, 2000)] {
            for ratio in [0.0, 0.3, 5.0] {
                let terms = n_phase - 2 * m;
                let top = (2 * m).min(terms - 1) as i64;
                let (mut sum, mi) = (0.0, m as i64);
                for k in -top..=top {
                    let a = k.abs();
                    let w = if a <= mi {
                        (2 * mi - 3 * a) as f64
                    } else {
                        (a - 2 * mi) as f64
                    };
                    let p = match a {
                        0 => 6.0,
                        x if x == mi => -4.0,
                        x if x == 2 * mi => 1.0,
                        _ => 0.0,
                    };
                    let r = w + ratio * p;
                    sum += (terms as f64 - a as f64) * r * r;
                }
                let want = (terms * terms) as f64 * (2.0 * m as f64 + 6.0 * ratio).powi(2) / sum;
                let got = edf_white_pm_fm(m, n_phase, ratio).unwrap();
                assert!(
                    (got / want - 1.0).abs() < 1e-10,
                    "m {m} N {n_phase} r {ratio}: {got} vs {want}"
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    /// The closed form of `edf_white_fm_blocks` against its defining O(m) sum.
    #[test]
    fn white_fm_edf_equals_its_lag_sum() {
        fn by_lags(coeffs: &[f64], m: usize, n_phase: usize) -> f64 {
            let blocks = coeffs.len();
            let a: Vec<f64> = (0..=blocks)
                .map(|q| {
                    (0..blocks.saturating_sub(q))
                        .map(|b| coeffs[b] * coeffs[b + q])
                        .sum()
                })
                .collect();
            let terms = n_phase - blocks * m;
            let (mf, tf) = (m as f64, terms as f64);
            let r0 = mf * a[0];
            let mut den = tf * r0 * r0;
            for k in 1..(blocks * m).min(terms) {
                let (q, t) = (k / m, (k % m) as f64);
                let r = (mf - t) * a[q] + t * a[q + 1];
                den += 2.0 * (tf - k as f64) * r * r;
            }
            tf * tf * r0 * r0 / den
        }
        for coeffs in [&[-1.0, 1.0][..], &[1.0, -2.0, 1.0][..]] {
            for &(m, n_phase) in &[
                (1, 10),
                (1, 1000),
                (2, 7),
                (3, 100),
                (7, 16),
                (7, 17),
                (7, 23),
                (64, 200),
                (1000, 2100),
                (1000, 2999),
                (1000, 3001),
                (4096, 1 << 20),
                (1 << 19, 1 << 21),
            ] {
                if n_phase < coeffs.len() * m + 2 {
                    continue;
                }
                let exact = edf_white_fm_blocks(coeffs, m, n_phase).unwrap();
                let direct = by_lags(coeffs, m, n_phase);
                assert!(
                    (exact / direct - 1.0).abs() < 1e-10,
                    "{coeffs:?} m={m} N={n_phase}: {exact} vs {direct}"
                );
            }
        }
    }

    use super::*;

    #[test]
    fn edf_properties() {
        // at m = 1 the overlapped and the plain estimator are one estimator
        for alpha in -2..=2 {
            let a = edf_greenhall(alpha, 2, 1, 1001, true, false).unwrap();
            let b = edf_greenhall(alpha, 2, 1, 1001, false, false).unwrap();
            assert!((a - b).abs() <= 1e-9 * a, "{alpha}: {a} {b}");
        }
        // fewer degrees of freedom at longer averaging, more with overlap
        for alpha in -2..=2 {
            let mut last = f64::INFINITY;
            for m in [1usize, 2, 4, 8, 16, 32, 64, 128, 256] {
                let e = edf_greenhall(alpha, 2, m, 4097, true, false).unwrap();
                assert!(e < last && e > 0.0, "{alpha} {m}: {e}");
                assert!(e >= edf_greenhall(alpha, 2, m, 4097, false, false).unwrap() * 0.97);
                last = e;
            }
        }
    }

    #[test]
    fn bad_alpha_and_sizes_are_errors() {
        assert!(edf_greenhall(-3, 2, 1, 100, true, false).is_err());
        assert!(edf_greenhall(3, 2, 1, 100, true, false).is_err());
        assert!(edf_greenhall(0, 4, 1, 100, true, false).is_err());
        assert!(edf_greenhall(0, 2, 0, 100, true, false).is_err());
        assert!(edf_greenhall(0, 2, 50, 100, true, false).is_err());
    }

    #[test]
    fn noise_id_of_white_and_differenced_white() {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let white: Vec<f64> = (0..4000)
            .map(|_| {
                // a cheap uniform generator; its sums are close enough to normal here
                let mut s = 0.0;
                for _ in 0..4 {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    s += (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                }
                s
            })
            .collect();
        assert_eq!(noise_id(&white, 1, false, 0, 2).unwrap().0, 0);
        let diff: Vec<f64> = white.windows(2).map(|w| w[1] - w[0]).collect();
        assert_eq!(noise_id(&diff, 1, false, 0, 2).unwrap().0, 2);
        let walk: Vec<f64> = white
            .iter()
            .scan(0.0, |acc, v| {
                *acc += v;
                Some(*acc)
            })
            .collect();
        assert_eq!(noise_id(&walk, 1, false, 0, 2).unwrap().0, -2);
        // the same white series read as phase is white PM
        assert_eq!(noise_id(&white, 1, true, 0, 2).unwrap().0, 2);
        assert!(noise_id(&white, 200, false, 0, 2).is_none());
    }
}
