//! The covariance of a variance curve's points under a Gaussian noise model (docs/theory.md,
//! "Errors of the noise fits"), from Isserlis' theorem instead of re-simulated records.
//!
//! Point `k` is the sample variance of `K_k` segment estimates `x_kj = sum_i h_kj(i) dtheta_i`
//! (`h` the estimator's weights over its segment divided by `sum w tau`), each linear in the
//! record, so `v_k = x_k' M_k x_k / (K_k - 1)` with `M` the centring matrix and, for normal
//! data, `Cov(v_k, v_l) = 2 tr(M_k S M_l S') / ((K_k - 1)(K_l - 1))`, `S = Cov(x_k, x_l)`.
//! With `F = sum S_jj'^2`, row sums `r_j`, column sums `c_j'` and total `s` of `S`:
//! `tr(M_k S M_l S') = F - sum r_j^2 / K_l - sum c_j'^2 / K_k + s^2 / (K_k K_l)`.
//! `S = S_w + S_b`: the white part (angle random walk `sigma_r2 sum h h tau` over the samples
//! two segments share, latch error `sigma_q2 sum c c` over the latches they share, `c(p) =
//! h(p - 1) - h(p)` the weight step at latch `p`) couples only overlapping or touching
//! segments; the bias, a first-order Gauss-Markov process of variance `b2` and correlation
//! time `corr_time` taken at each segment's middle, couples all of them through
//! `b2 exp(-|t_j - t_j'| / corr_time)`, whose sums over all pairs come from geometric
//! recursions in O(K). Records longer than `reference_samples` are computed on their first
//! part, whose covariance grows with the record as `L / ((K_k - 1)(K_l - 1))`.

use crate::curve::CurveMethod;
use crate::error::{check_positive, Cancel, Error, Result};
use crate::estimate::{dot, ma_weight};
use crate::lanes::{dot2, dot3};
use crate::theory::{blue_weights, Noise};

/// Pairs of points a parallel task takes (`unit_covariance`).
const PAIRS_PER_TASK: usize = 8;

/// Reference length: the covariance is computed over at most this many samples, or 16 of
/// the longest segment if more (scaled to the record beyond).
pub const REFERENCE_SAMPLES: usize = 1 << 15;

/// One curve point's estimator over the reference part: the weights of each segment
/// (shared when every segment has the same) and `1 / sum(w tau)` per segment.
#[derive(Clone)]
struct Point {
    n: usize,
    segments: usize,
    weights: Vec<Vec<f64>>,
    /// The weight steps at the segment's latches 0..=n: `w(i - 1) - w(i)`, `w` 0 outside.
    steps: Vec<Vec<f64>>,
    /// Per weight vector, its plateau `[f0, f1)` of one value `c` (the mean's whole
    /// segment, the moving average's middle; empty when none), over which the sample sums
    /// are `c` times sums of tau and the steps are 0 (`[f0 + 1, f1)`).
    plateaus: Vec<(usize, usize, f64)>,
    /// The one value of weights shared by every segment and equal over all of it (the
    /// mean's), if so.
    boxed: Option<f64>,
    inv_w: Vec<f64>,
    /// Every segment has the same `inv_w` (shared weights over a tau whose exact period
    /// divides `n`: the same sums in the same order).
    uniform: bool,
    /// Where `uniform` (every segment's weights over the same tau): the sums of its weights
    /// off their plateau, for `Entries::white_ramps`.
    ramps: Option<Ramps>,
    /// The middle time of each segment.
    mid: Vec<f64>,
    /// `exp(-a |mid - mid'|)` by products for the bias's two decay rates (`1 / corr_time`
    /// and twice it), when the bias is modelled.
    decay: Option<[Decay; 2]>,
    /// The curve's `RampTables`, where this point's ramps are theirs.
    ramp_tables: Option<std::sync::Arc<RampTables>>,
}

/// `exp(-a (x - y))` for `x >= y` as `ep(x) em(y) F(blk(x) - blk(y))`: time cut in blocks of
/// `span = 100 / rate`, `ep = exp(-a u)`, `em = exp(a u)` of the offset `u` in the block
/// (`a u <= 200`, inside the float range) and `F(k) = exp(-a span k)`; no exponential per
/// pair of segments.
#[derive(Clone)]
struct Decay {
    ep: Vec<f64>,
    em: Vec<f64>,
    blk: Vec<i64>,
    /// `F(k)` for k = 0..8 (with `a span >= 100`, 0 beyond in floats).
    far: [f64; 8],
    a_span: f64,
}

impl Decay {
    fn new(mid: &[f64], a: f64, span: f64) -> Decay {
        let mut ep = Vec::with_capacity(mid.len());
        let mut em = Vec::with_capacity(mid.len());
        let mut blk = Vec::with_capacity(mid.len());
        for &t in mid {
            let b = (t / span).floor();
            let u = a * (t - b * span);
            // (e^u as 1 / e^-u: a division, not a second exponential, within an ulp)
            let e = (-u).exp();
            ep.push(e);
            em.push(1.0 / e);
            blk.push(b as i64);
        }
        let mut far = [0.0; 8];
        for (k, f) in far.iter_mut().enumerate() {
            *f = (-a * span * k as f64).exp();
        }
        Decay {
            ep,
            em,
            blk,
            far,
            a_span: a * span,
        }
    }

    /// The same middles at twice the rate: every factor squared (no exponential).
    fn doubled(&self) -> Decay {
        let sq = |v: &[f64]| v.iter().map(|x| x * x).collect();
        Decay {
            ep: sq(&self.ep),
            em: sq(&self.em),
            blk: self.blk.clone(),
            far: self.far.map(|f| f * f),
            a_span: 2.0 * self.a_span,
        }
    }

    fn far(&self, k: i64) -> f64 {
        match self.far.get(k as usize) {
            Some(&f) => f,
            None => (-self.a_span * k as f64).exp(),
        }
    }

    /// `exp(-a |x_j - y_l|)`, `x` this point's middles, `y` the other's (same `a`, `span`).
    fn between(&self, j: usize, other: &Decay, l: usize, x: f64, y: f64) -> f64 {
        if x >= y {
            self.ep[j] * other.em[l] * self.far(self.blk[j] - other.blk[l])
        } else {
            self.em[j] * other.ep[l] * self.far(other.blk[l] - self.blk[j])
        }
    }
}

/// `exp(-theta k)` for integers `k >= 0`, from two tables of 256 (`exp(-theta 256 h)` and
/// `exp(-theta l)`, within 2 ulp): where every segment lasts `n tbar` its middle is `(j +
/// 1/2) n tbar`, so that every exponent of the bias's sums over the grid is `a` times a whole
/// number of half `tbar`s, `theta = a tbar / 2`. A few hundred exponentials a curve instead
/// of ~40 a pair of points.
struct Powers {
    theta: f64,
    low: Vec<f64>,
    high: Vec<f64>,
    /// `expm1(-theta k)` where `theta k < 1` (k < 4096).
    small: Vec<f64>,
}

impl Powers {
    /// The tables for `k` up to `k_max` (beyond it, `exp` itself).
    fn new(theta: f64, k_max: usize) -> Powers {
        let table = |count: usize, step: usize| {
            let mut out = Vec::with_capacity(count);
            for h in 0..count {
                let x = theta * (h * step) as f64;
                // (0 beyond the float range: no more exponentials)
                out.push(if x > 746.0 { 0.0 } else { (-x).exp() });
            }
            out
        };
        // (k < 1 / theta, at most 4096)
        let small_count = if theta > 0.0 {
            ((1.0 / theta).ceil() as usize).min(4096)
        } else {
            0
        };
        let small = (0..small_count)
            .map(|k| (-theta * k as f64).exp_m1())
            .collect();
        Powers {
            theta,
            low: table(256, 1),
            high: table((k_max >> 8) + 1, 256),
            small,
        }
    }

    #[inline]
    fn exp(&self, k: usize) -> f64 {
        match self.high.get(k >> 8) {
            Some(h) => h * self.low[k & 255],
            None => (-self.theta * k as f64).exp(),
        }
    }

    /// `expm1(-theta k)`: from the tables where `theta k >= 1` (`e - 1` loses nothing there),
    /// below from its own.
    #[inline]
    fn exp_m1(&self, k: usize) -> f64 {
        let x = self.theta * k as f64;
        if x >= 1.0 {
            self.exp(k) - 1.0
        } else if let Some(&v) = self.small.get(k) {
            v
        } else {
            (-x).exp_m1()
        }
    }

    /// `(1 - e^(-theta k T)) / (1 - e^(-theta k))`, the sum of `e^(-theta k i)` over i =
    /// 0..T, without the cancellation of small `theta k`.
    fn geometric(&self, k: usize, count: usize) -> f64 {
        self.exp_m1(k * count) / self.exp_m1(k)
    }
}

/// The exponential tables of a record whose tau repeats every `period` (`cum` its prefix
/// sums) for a bias of `corr_time`, for exponents up to `k_max` half `tbar`s.
fn grid_powers(
    cum: &[f64],
    period: Option<usize>,
    corr_time: Option<f64>,
    k_max: usize,
) -> Option<Powers> {
    let (k, tc) = (period?, corr_time?);
    let tbar = cum[k] / k as f64;
    Some(Powers::new(0.5 * tbar / tc, k_max))
}

/// The weights `w` of a point's every segment (over the same tau, one period of which
/// divides `n`) as their plateau value `c` less `t = c - w`, which is 0 on the plateau:
/// `sum w_p w_q tau = c_p c_q sum tau - c_p sum t_q tau - c_q sum t_p tau + sum t_p t_q
/// tau`, the first three from prefix sums and the last only where two runs of `t` meet (a
/// segment's ends near the other's). So too the latch steps, 0 inside the plateau.
#[derive(Clone)]
struct Ramps {
    t: Vec<f64>,
    /// `sum tau[..i]` and `sum (t tau)[..i]` over the segment, i = 0..=n.
    tau_sum: Vec<f64>,
    t_sum: Vec<f64>,
    /// The runs `[u0, u1)` of samples where `t` may be nonzero, and of latches where the
    /// steps may be.
    runs: [(usize, usize); 2],
    latch_runs: [(usize, usize); 2],
}

impl Ramps {
    fn new(w: &[f64], (f0, f1, c): (usize, usize, f64), tau: &[f64]) -> Ramps {
        let n = w.len();
        let t: Vec<f64> = w.iter().map(|&x| c - x).collect();
        let prefix = |v: &mut dyn Iterator<Item = f64>| {
            let mut out = Vec::with_capacity(n + 1);
            let mut total = 0.0;
            out.push(0.0);
            for x in v {
                total += x;
                out.push(total);
            }
            out
        };
        let tau_sum = prefix(&mut tau[..n].iter().copied());
        let t_sum = prefix(&mut t.iter().zip(tau).map(|(x, y)| x * y));
        // no plateau (f1 = 0): t = -w everywhere, one run of samples and of latches
        let (runs, latch_runs) = if f1 == 0 {
            ([(0, 0), (0, n)], [(0, 0), (0, n + 1)])
        } else {
            ([(0, f0), (f1, n)], [(0, f0 + 1), (f1, n + 1)])
        };
        Ramps {
            t,
            tau_sum,
            t_sum,
            runs,
            latch_runs,
        }
    }
}

/// The sums of products of two segments' ramp runs by the runs' relative offset, where
/// the points of a curve share their runs (the moving average of one `m`: ramps of `m - 1`
/// samples around a plateau of `m`, for every `n`): an entry's sums over the runs that meet
/// are then read, not summed each time (the same dot products of the same values, so the
/// same bits as `Entries::white_ramps`' sums; docs/theory.md, "Errors of the noise fits":
/// the moving-average curve's covariance 0.84-0.87x).
struct RampTables {
    /// The sample runs' lengths (start, end) and the latch runs'.
    runs: [usize; 2],
    latch_runs: [usize; 2],
    /// `arw[x][y][d + r_y - 1]`: `dot3` of run `x`'s `t`, run `y`'s and tau over their
    /// overlap, run `y` starting `d` samples after run `x` (`-r_y < d < r_x`).
    arw: [[Vec<f64>; 2]; 2],
    /// The same of the latch runs' steps (`dot2`).
    latch: [[Vec<f64>; 2]; 2],
}

impl RampTables {
    /// The tables of `ramps` (with `steps`, its point's latch steps) over `tau`, whose exact
    /// period `period` divides the point's length: a run's samples then meet the same tau
    /// wherever its segment starts (every start a multiple of the period).
    fn new(ramps: &Ramps, steps: &[f64], tau: &[f64], period: usize) -> Option<RampTables> {
        let n = ramps.t.len();
        let [(s0, s1), (e0, e1)] = ramps.runs;
        let [(l0, l1), (m0, m1)] = ramps.latch_runs;
        if s0 != 0 || e1 != n || s1 == 0 || e0 <= s1 || period == 0 {
            return None;
        }
        let values = [&ramps.t[s0..s1], &ramps.t[e0..e1]];
        let latches = [&steps[l0..l1], &steps[m0..m1]];
        // where each sample run starts in tau's period
        let phase = [0, e0 % period];
        let runs = [s1 - s0, e1 - e0];
        let latch_runs = [l1 - l0, m1 - m0];
        if phase[1] + runs[1] > tau.len() || runs[0] > tau.len() {
            return None;
        }
        let table =
            |len: [usize; 2], x: usize, y: usize, sum: &dyn Fn(usize, usize, isize) -> f64| {
                let (rx, ry) = (len[x] as isize, len[y] as isize);
                (-ry + 1..rx)
                    .map(|d| {
                        let (k0, k1) = (d.max(0) as usize, (rx.min(d + ry)) as usize);
                        sum(k0, k1, d)
                    })
                    .collect::<Vec<f64>>()
            };
        let grid = |len: [usize; 2], sum: &dyn Fn(usize, usize, usize, usize, isize) -> f64| {
            [0, 1].map(|x| [0, 1].map(|y| table(len, x, y, &|k0, k1, d| sum(x, y, k0, k1, d))))
        };
        let arw = grid(runs, &|x, y, k0, k1, d| {
            let (j0, j1) = ((k0 as isize - d) as usize, (k1 as isize - d) as usize);
            dot3(
                &values[x][k0..k1],
                &values[y][j0..j1],
                &tau[phase[x] + k0..phase[x] + k1],
            )
        });
        let latch = grid(latch_runs, &|x, y, k0, k1, d| {
            let (j0, j1) = ((k0 as isize - d) as usize, (k1 as isize - d) as usize);
            dot2(&latches[x][k0..k1], &latches[y][j0..j1])
        });
        Some(RampTables {
            runs,
            latch_runs,
            arw,
            latch,
        })
    }

    /// Whether a point's ramps (and latch steps) are those the tables were made of.
    fn fits(&self, ramps: &Ramps, steps: &[f64], of: (&Ramps, &[f64])) -> bool {
        let (base, base_steps) = of;
        let runs = |r: &Ramps| r.runs.map(|(u0, u1)| u1 - u0);
        let latch_runs = |r: &Ramps| r.latch_runs.map(|(u0, u1)| u1 - u0);
        let same = |a: &[f64], b: &[f64]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
        };
        // (a plateau's runs always start at 0 and end at n: `Ramps::new`)
        runs(ramps) == self.runs
            && latch_runs(ramps) == self.latch_runs
            && (0..2).all(|x| {
                let (u0, u1) = ramps.runs[x];
                let (v0, v1) = base.runs[x];
                let (l0, l1) = ramps.latch_runs[x];
                let (m0, m1) = base.latch_runs[x];
                same(&ramps.t[u0..u1], &base.t[v0..v1]) && same(&steps[l0..l1], &base_steps[m0..m1])
            })
    }

    /// The sum of run `x` (starting at `at_x`) and run `y` (at `at_y`) of `table`.
    #[inline]
    fn meet(
        table: &[[Vec<f64>; 2]; 2],
        len: [usize; 2],
        x: usize,
        y: usize,
        at_x: usize,
        at_y: usize,
    ) -> f64 {
        let d = at_y as isize - at_x as isize;
        let (rx, ry) = (len[x] as isize, len[y] as isize);
        if d > -ry && d < rx {
            table[x][y][(d + ry - 1) as usize]
        } else {
            0.0
        }
    }
}

/// The `RampTables` of the longest point's ramps (over `tau` of exact period `period`), given
/// to every point whose ramps are the same.
fn share_ramp_tables(points: &mut [Point], tau: &[f64], period: usize) {
    let Some(base) = points
        .iter()
        .filter(|p| p.ramps.is_some() && p.steps.len() == 1)
        .max_by_key(|p| p.n)
    else {
        return;
    };
    let (Some(ramps), Some(steps)) = (base.ramps.clone(), base.steps.first().cloned()) else {
        return;
    };
    let Some(tables) = RampTables::new(&ramps, &steps, tau, period).map(std::sync::Arc::new) else {
        return;
    };
    for p in points.iter_mut() {
        let fits = match (&p.ramps, p.steps.first()) {
            (Some(r), Some(st)) if p.steps.len() == 1 => tables.fits(r, st, (&ramps, &steps)),
            _ => false,
        };
        if fits {
            p.ramp_tables = Some(std::sync::Arc::clone(&tables));
        }
    }
}

impl Point {
    fn w(&self, j: usize) -> &[f64] {
        &self.weights[if self.weights.len() == 1 { 0 } else { j }]
    }

    fn steps(&self, j: usize) -> &[f64] {
        &self.steps[if self.steps.len() == 1 { 0 } else { j }]
    }

    fn plateau(&self, j: usize) -> (usize, usize, f64) {
        self.plateaus[if self.plateaus.len() == 1 { 0 } else { j }]
    }
}

fn point(
    tau: &[f64],
    cum: &[f64],
    period: Option<usize>,
    n: usize,
    segments: usize,
    method: &CurveMethod,
    m: usize,
) -> Result<Point> {
    let one = |len: usize| -> Vec<f64> {
        match method {
            CurveMethod::Mean => vec![1.0; len],
            CurveMethod::MovingAverage(_) => (1..=len).map(|i| ma_weight(i, len, m)).collect(),
            CurveMethod::Parabolic => (1..=len)
                .map(|i| (i as f64) * ((len + 1 - i) as f64))
                .collect(),
            CurveMethod::Blue(_) => Vec::new(),
        }
    };
    let weights: Vec<Vec<f64>> = match method {
        CurveMethod::Blue(noise) => (0..segments)
            .map(|j| blue_weights(&tau[j * n..(j + 1) * n], noise))
            .collect::<Result<_>>()?,
        _ => vec![one(n)],
    };
    let uniform = weights.len() == 1 && period.is_some_and(|k| n.is_multiple_of(k));
    let inv_w: Vec<f64> = if uniform {
        vec![1.0 / dot(&weights[0], &tau[..n]); segments]
    } else {
        (0..segments)
            .map(|j| {
                let w = &weights[if weights.len() == 1 { 0 } else { j }];
                1.0 / dot(w, &tau[j * n..(j + 1) * n])
            })
            .collect()
    };
    let mid = (0..segments)
        .map(|j| 0.5 * (cum[j * n] + cum[(j + 1) * n]))
        .collect();
    let steps = weights
        .iter()
        .map(|w| {
            (0..=w.len())
                .map(|i| (if i > 0 { w[i - 1] } else { 0.0 }) - w.get(i).copied().unwrap_or(0.0))
                .collect()
        })
        .collect();
    let plateaus: Vec<(usize, usize, f64)> = weights.iter().map(|w| plateau(w)).collect();
    let boxed = match plateaus.as_slice() {
        [(0, f1, c)] if *f1 == n => Some(*c),
        _ => None,
    };
    // (a box's entries are in closed form)
    let ramps = if uniform && boxed.is_none() {
        Some(Ramps::new(&weights[0], plateaus[0], tau))
    } else {
        None
    };
    Ok(Point {
        n,
        segments,
        weights,
        steps,
        plateaus,
        boxed,
        inv_w,
        uniform,
        ramps,
        mid,
        decay: None,
        ramp_tables: None,
    })
}

/// The longest run `[f0, f1)` of equal weights around the middle and its value (`(0, 0, 0)`
/// when shorter than 2: no saving).
fn plateau(w: &[f64]) -> (usize, usize, f64) {
    let Some(&c) = w.get(w.len() / 2) else {
        return (0, 0, 0.0);
    };
    let f0 = w[..w.len() / 2]
        .iter()
        .rposition(|&x| x != c)
        .map_or(0, |i| i + 1);
    let f1 = w[w.len() / 2..]
        .iter()
        .position(|&x| x != c)
        .map_or(w.len(), |i| w.len() / 2 + i);
    if f1 - f0 < 2 {
        (0, 0, 0.0)
    } else {
        (f0, f1, c)
    }
}

/// The bias's sums over every pair of segments `(x_j, y_l)` (middles sorted increasing,
/// `dx`, `dy` their `Decay`s at the rate `a`, `dx2`, `dy2` at `2 a`): adds
/// `b2 sum_l exp(-a |x_j - y_l|)` to `rows[j]` and `b2 sum_j exp(-a |x_j - y_l|)` to
/// `cols[l]`, and returns `sum_jl exp(-2 a |x_j - y_l|)`. One pass from the left and one
/// from the right over the merged middles, with decayed running sums kept in the block of
/// the last middle: O(len x + len y), products only, no overflow.
#[allow(clippy::too_many_arguments)] // the two points' middles at the two rates
fn bias_sums(
    x: &[f64],
    dx: &Decay,
    dx2: &Decay,
    y: &[f64],
    dy: &Decay,
    dy2: &Decay,
    b2: f64,
    rows: &mut [f64],
    cols: &mut [f64],
) -> f64 {
    let mut square = 0.0;
    // left: the y at or before each x (ties: y first), the x strictly before each y
    let (mut ay, mut ax, mut ay2, mut at) = (0.0f64, 0.0f64, 0.0f64, i64::MIN);
    let (mut j, mut l) = (0usize, 0usize);
    while j < x.len() || l < y.len() {
        let take_y = l < y.len() && (j == x.len() || y[l] <= x[j]);
        let blk = if take_y { dy.blk[l] } else { dx.blk[j] };
        if blk != at {
            if at != i64::MIN {
                let (f, f2) = (dx.far(blk - at), dx2.far(blk - at));
                ay *= f;
                ax *= f;
                ay2 *= f2;
            }
            at = blk;
        }
        if take_y {
            cols[l] += b2 * dy.ep[l] * ax;
            ay += dy.em[l];
            ay2 += dy2.em[l];
            l += 1;
        } else {
            rows[j] += b2 * dx.ep[j] * ay;
            square += dx2.ep[j] * ay2;
            ax += dx.em[j];
            j += 1;
        }
    }
    // right: the y strictly after each x, the x at or after each y (the reverse order)
    let (mut by, mut bx, mut by2, mut at) = (0.0f64, 0.0f64, 0.0f64, i64::MIN);
    let (mut j, mut l) = (x.len(), y.len());
    while j > 0 || l > 0 {
        let take_x = j > 0 && (l == 0 || x[j - 1] >= y[l - 1]);
        let blk = if take_x { dx.blk[j - 1] } else { dy.blk[l - 1] };
        if blk != at {
            if at != i64::MIN {
                let (f, f2) = (dx.far(at - blk), dx2.far(at - blk));
                by *= f;
                bx *= f;
                by2 *= f2;
            }
            at = blk;
        }
        if take_x {
            j -= 1;
            rows[j] += b2 * dx.em[j] * by;
            square += dx2.em[j] * by2;
            bx += dx.ep[j];
        } else {
            l -= 1;
            cols[l] += b2 * dy.em[l] * bx;
            by += dy.ep[l];
            by2 += dy2.ep[l];
        }
    }
    square
}

/// One pair of points' entries `S_jl` (the white part, which couples only segments that
/// share a sample or a latch), each sum cached by the segments' offset where it depends on
/// nothing else.
struct Entries<'a> {
    p: &'a Point,
    q: &'a Point,
    tau: &'a [f64],
    /// Prefix sums of `tau` (`cum[i] = sum tau[..i]`).
    cum: &'a [f64],
    noise: &'a Noise,
    bias: Option<f64>,
    /// On the grid (every middle at `(j + 1/2) n tbar`): the bias's decay over half `tbar`s.
    grid: Option<&'a Powers>,
    /// Both points `uniform` over a tau whose period divides both lengths: their `Ramps`
    /// hold.
    aligned: bool,
    arw_at: Vec<f64>,
    latch_at: Vec<f64>,
}

impl Entries<'_> {
    /// The two segments' samples `[a, b)` (this point's `j`) and `[c, d)` (the other's `jl`).
    fn spans(&self, j: usize, jl: usize) -> ((usize, usize), (usize, usize)) {
        let (n_p, n_q) = (self.p.n, self.q.n);
        ((j * n_p, (j + 1) * n_p), (jl * n_q, (jl + 1) * n_q))
    }

    /// The white entry `s = S_w(j, jl)` and its share of `F`: `s^2 + 2 s S_b(j, jl)` (the
    /// bias's own square is summed in closed form).
    fn at(&mut self, j: usize, jl: usize) -> (f64, f64) {
        let (p, q, noise) = (self.p, self.q, self.noise);
        let ((a, b), (c, d)) = self.spans(j, jl);
        let offset = a + p.n - c; // (a - c) + n_p, in 0..=n_p + n_q
        let mut white = 0.0;
        let (i0, i1) = (a.max(c), b.min(d));
        if let (Some(cp), Some(cq)) = (p.boxed, q.boxed) {
            // two boxes (the mean's): a sum of tau over the shared samples, and the steps
            // (-c at a segment's first latch, +c at its last) meet only at shared ends
            if i0 < i1 && noise.sigma_r2 > 0.0 {
                white += noise.sigma_r2 * (cp * cq * (self.cum[i1] - self.cum[i0]));
            }
            if i0 <= i1 && noise.sigma_q2 > 0.0 {
                let meet = |x: usize, y: usize| f64::from(u8::from(x == y));
                let shared = (meet(a, c) + meet(b, d)) - (meet(a, d) + meet(b, c));
                white += noise.sigma_q2 * (cp * cq * shared);
            }
        } else if let (true, Some(rp), Some(rq)) = (self.aligned, &p.ramps, &q.ramps) {
            white = self.white_ramps(j, jl, rp, rq);
        } else {
            white = self.white(j, jl, offset);
        }
        self.with_bias(j, jl, white)
    }

    /// The curve's `RampTables` where both points' ramps are theirs.
    fn tables(&self) -> Option<&RampTables> {
        match (&self.p.ramp_tables, &self.q.ramp_tables) {
            (Some(a), Some(b)) if std::sync::Arc::ptr_eq(a, b) => Some(a),
            _ => None,
        }
    }

    /// The white entry of two aligned segments by their `Ramps` (the same sums as `white`'s,
    /// the latches' to the bit: sums of whole numbers of the steps' products).
    fn white_ramps(&self, j: usize, jl: usize, rp: &Ramps, rq: &Ramps) -> f64 {
        let (p, q, noise) = (self.p, self.q, self.noise);
        let ((a, b), (c, d)) = self.spans(j, jl);
        let mut white = 0.0;
        let (i0, i1) = (a.max(c), b.min(d));
        if i0 < i1 && noise.sigma_r2 > 0.0 {
            let ((_, _, cp), (_, _, cq)) = (p.plateau(j), q.plateau(jl));
            let shared_tau = rp.tau_sum[i1 - a] - rp.tau_sum[i0 - a];
            let tp = rp.t_sum[i1 - a] - rp.t_sum[i0 - a];
            let tq = rq.t_sum[i1 - c] - rq.t_sum[i0 - c];
            let mut both = 0.0;
            if let Some(tables) = self.tables() {
                for (x, (u0, _)) in rp.runs.iter().enumerate() {
                    for (y, (v0, _)) in rq.runs.iter().enumerate() {
                        both += RampTables::meet(&tables.arw, tables.runs, x, y, a + u0, c + v0);
                    }
                }
            } else {
                for (u0, u1) in rp.runs {
                    for (v0, v1) in rq.runs {
                        let (lo, hi) = ((a + u0).max(c + v0), (a + u1).min(c + v1));
                        if lo < hi {
                            both += dot3(
                                &rp.t[lo - a..hi - a],
                                &rq.t[lo - c..hi - c],
                                &self.tau[lo..hi],
                            );
                        }
                    }
                }
            }
            white += noise.sigma_r2 * ((cp * cq * shared_tau - cp * tq) - cq * tp + both);
        }
        if i0 <= i1 && noise.sigma_q2 > 0.0 {
            let mut sum = 0.0;
            if let Some(tables) = self.tables() {
                for (x, (u0, _)) in rp.latch_runs.iter().enumerate() {
                    for (y, (v0, _)) in rq.latch_runs.iter().enumerate() {
                        let at = (a + u0, c + v0);
                        sum += RampTables::meet(&tables.latch, tables.latch_runs, x, y, at.0, at.1);
                    }
                }
            } else {
                let (sp, sq) = (p.steps(j), q.steps(jl));
                for (u0, u1) in rp.latch_runs {
                    for (v0, v1) in rq.latch_runs {
                        let (lo, hi) = ((a + u0).max(c + v0), (a + u1).min(c + v1));
                        if lo < hi {
                            sum += dot2(&sp[lo - a..hi - a], &sq[lo - c..hi - c]);
                        }
                    }
                }
            }
            white += noise.sigma_q2 * sum;
        }
        white
    }

    /// The white entry of segments that are not both boxes (by sums of their weights).
    fn white(&mut self, j: usize, jl: usize, offset: usize) -> f64 {
        let (p, q, noise) = (self.p, self.q, self.noise);
        let ((a, b), (c, d)) = self.spans(j, jl);
        let mut white = 0.0;
        // angle random walk over the shared samples
        let (i0, i1) = (a.max(c), b.min(d));
        if i0 < i1 && noise.sigma_r2 > 0.0 {
            let (tau, cum) = (self.tau, self.cum);
            let sum = || {
                let (wp, wq) = (p.w(j), q.w(jl));
                let ((fp0, fp1, cp), (fq0, fq1, cq)) = (p.plateau(j), q.plateau(jl));
                let part = |lo: usize, hi: usize| {
                    dot3(&wp[lo - a..hi - a], &wq[lo - c..hi - c], &tau[lo..hi])
                };
                // where both weights are on their plateaus: c_p c_q times a sum of tau
                let lo = i0.max(a + fp0).max(c + fq0);
                let hi = i1.min(a + fp1).min(c + fq1);
                let total = if lo == i0 && hi == i1 {
                    // (the whole overlap on both plateaus, the mean's case: the two empty
                    // parts add nothing)
                    cp * cq * (cum[hi] - cum[lo])
                } else if lo < hi {
                    part(i0, lo) + cp * cq * (cum[hi] - cum[lo]) + part(hi, i1)
                } else {
                    part(i0, i1)
                };
                noise.sigma_r2 * total
            };
            white += match self.arw_at.get_mut(offset) {
                Some(v) if v.is_nan() => {
                    *v = sum();
                    *v
                }
                Some(v) => *v,
                None => sum(),
            };
        }
        // latch errors at the shared latches max(a, c) ..= min(b, d)
        let (l0, l1) = (a.max(c), b.min(d));
        if l0 <= l1 && noise.sigma_q2 > 0.0 {
            let sum = || {
                let (sp, sq) = (p.steps(j), q.steps(jl));
                let part = |lo: usize, hi: usize| {
                    if lo < hi {
                        dot2(&sp[lo - a..hi - a], &sq[lo - c..hi - c])
                    } else {
                        0.0
                    }
                };
                // the longer of the two zero runs of steps inside the shared latches is skipped
                let zero = |start: usize, (f0, f1, _): (usize, usize, f64)| {
                    let z0 = (start + f0 + 1).clamp(l0, l1 + 1);
                    (z0, (start + f1).clamp(z0, l1 + 1))
                };
                let (zp, zq) = (zero(a, p.plateau(j)), zero(c, q.plateau(jl)));
                let (z0, z1) = if zp.1 - zp.0 >= zq.1 - zq.0 { zp } else { zq };
                noise.sigma_q2 * (part(l0, z0) + part(z1, l1 + 1))
            };
            white += match self.latch_at.get_mut(offset) {
                Some(v) if v.is_nan() => {
                    *v = sum();
                    *v
                }
                Some(v) => *v,
                None => sum(),
            };
        }
        white
    }

    /// The entry `s` of a white entry and its share of `F` with the bias's cross term.
    fn with_bias(&self, j: usize, jl: usize, white: f64) -> (f64, f64) {
        let (p, q) = (self.p, self.q);
        let s = white * p.inv_w[j] * q.inv_w[jl];
        if let (Some(b2), Some(pw)) = (self.bias, self.grid) {
            let (x2, y2) = ((2 * j + 1) * p.n, (2 * jl + 1) * q.n);
            return (s, s * s + 2.0 * s * (b2 * pw.exp(x2.abs_diff(y2))));
        }
        match (self.bias, &p.decay, &q.decay) {
            (Some(b2), Some([dp, _]), Some([dq, _])) => {
                let sb = b2 * dp.between(j, dq, jl, p.mid[j], q.mid[jl]);
                (s, s * s + 2.0 * s * sb)
            }
            _ => (s, s * s),
        }
    }
}

/// For each segment `j` of a point (length `n_p`, `k_p` segments): the segments `lo..=hi`
/// of the other (`n_q`, `k_q`) that share a sample or a latch with `[j n_p, (j + 1) n_p]`,
/// whether none of them falls outside `0..k_q` (an interior one), and `j n_p mod n_q`, by
/// steps (no division per segment).
fn touching(
    n_p: usize,
    k_p: usize,
    n_q: usize,
    k_q: usize,
) -> impl Iterator<Item = (usize, usize, bool, usize)> {
    let (mut lo, mut hi, mut r) = (0usize, 0usize, 0usize);
    (0..k_p).map(move |j| {
        let (a, b) = (j * n_p, (j + 1) * n_p);
        if j > 0 {
            r += n_p;
            while r >= n_q {
                r -= n_q;
            }
        }
        while (lo + 1) * n_q < a {
            lo += 1;
        }
        while (hi + 1) * n_q <= b {
            hi += 1;
        }
        (lo, hi.min(k_q - 1), a > 0 && hi < k_q, r)
    })
}

/// `touching`'s values for one segment `j`, by quotients.
fn touch_at(j: usize, n_p: usize, n_q: usize, k_q: usize) -> (usize, usize, bool, usize) {
    let (a, b) = (j * n_p, (j + 1) * n_p);
    let lo = if a == 0 { 0 } else { (a - 1) / n_q };
    let hi = b / n_q;
    (lo, hi.min(k_q - 1), a > 0 && hi < k_q, a % n_q)
}

fn gcd(mut a: usize, mut b: usize) -> usize {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

/// A side's sums for `pair_trace`: of the row (or column) sums `v_j` of `S`, of their
/// squares, of the white entries' share of `F` (rows only) and of
/// `sum_l exp(-2 a |x_j - y_l|)` (the bias's own square, rows only).
#[derive(Debug, Default, PartialEq)]
struct SideSums {
    sum: f64,
    squares: f64,
    frob: f64,
    square: f64,
}

/// Below this `a L` (the bias's decay over the shorter point's segments) the bias is nearly
/// constant over the record, and its closed-form sums become small differences of large
/// terms (measured: 5e-13 of the trace at `a L = 0.7`, 2e-9 at 0.07).
const GRID_MIN_DECAY: f64 = 1.0;

/// The sums of one side (segments `j` of length `n`, `k` of them, against the other
/// point's `n_o`, `k_o`) of a pair of points whose segments all have the same estimator
/// over a tau of one period (`tbar` its mean): the middles are then `x_j = (j + 1/2) n
/// tbar`, and an interior segment's white row and its bias depend on `j` only through its
/// class `j mod n_o / gcd(n, n_o)`, so that the sums over the interior come from one
/// segment a class and geometric series (docs/theory.md, "Errors of the noise fits"): O(n_o
/// / gcd), not O(k). `white(j, lo, hi)`: `(share of F, white row sum)` of segment `j`, which
/// touches the other's `lo..=hi`; `bias`: `b2` of the Gauss-Markov bias and the powers of
/// its decay over half a `tbar` (every exponent below is a whole number `e` of them: `e` at
/// the rate `a`, `2 e` at `2 a`); `square_wanted`: whether to sum the bias's own square (the
/// rows' side only; 0 if not).
fn grid_side(
    (n, k): (usize, usize),
    (n_o, k_o): (usize, usize),
    bias: Option<(f64, &Powers)>,
    square_wanted: bool,
    white: &mut impl FnMut(usize, usize, usize) -> (f64, f64),
) -> SideSums {
    // y_l <= x_j: (2 l + 1) n_o <= (2 j + 1) n
    let count = |j: usize| (((2 * j + 1) * n + n_o) / (2 * n_o)).min(k_o);
    let regular = |j: usize| {
        let c = count(j);
        touch_at(j, n, n_o, k_o).2 && c >= 1 && c < k_o
    };
    // regular j (monotone conditions, so a range): j >= 1 (a > 0), (2 j + 1) n >= n_o (c >=
    // 1), (j + 1) n < k_o n_o (every touched segment exists) and (2 j + 1) n + n_o < 2 k_o
    // n_o (c < k_o)
    let lo = 1usize.max(n_o.saturating_sub(n).div_ceil(2 * n)).min(k);
    // the last regular j + 1 under each of the two upper conditions, by a quotient each
    let last_touch = (k_o * n_o).saturating_sub(1) / n; // (j + 1) n <= k_o n_o - 1
    let last_count = (2 * k_o * n_o).saturating_sub(n_o + n + 1) / (2 * n); // (2j+1) n + n_o <= 2 k_o n_o - 1
    let hi = last_touch.min(last_count + 1).min(k).max(lo);
    debug_assert!((lo..hi).all(regular) && (0..lo).chain(hi..k).all(|j| !regular(j)));
    // x_j - y_(c-1) and y_c - x_j, in tbar / 2, exact in integers (each used only where its
    // y exists, and then >= 0)
    let gaps = |j: usize| {
        let c = count(j) as i64;
        let x2 = ((2 * j + 1) * n) as i64;
        (x2 - (2 * c - 1) * n_o as i64, (2 * c + 1) * n_o as i64 - x2)
    };
    // sum_l exp(-s a |x_j - y_l|) by the two finite geometric series (their denominator
    // `ratio` = expm1(-s a d_o), d_o = n_o tbar, taken once a rate), s = 1 or 2
    let direct = |j: usize, s: usize, ratio: f64, pw: &Powers| {
        let (c, (left, right)) = (count(j), gaps(j));
        let mut total = 0.0;
        if c > 0 {
            total += pw.exp(s * left as usize) * (pw.exp_m1(s * 2 * n_o * c) / ratio);
        }
        if c < k_o {
            total += pw.exp(s * right as usize) * (pw.exp_m1(s * 2 * n_o * (k_o - c)) / ratio);
        }
        total
    };
    // (the bias's own square, at twice the rate, only where it is wanted: the rows' side)
    let ratios = bias.map(|(_, pw)| {
        let doubled = if square_wanted {
            pw.exp_m1(4 * n_o)
        } else {
            0.0
        };
        (pw.exp_m1(2 * n_o), doubled)
    });
    let mut out = SideSums::default();
    for j in (0..lo).chain(hi..k) {
        let (l0, l1, _, _) = touch_at(j, n, n_o, k_o);
        let (f, w) = white(j, l0, l1);
        let (v, square) = match (bias, ratios) {
            (Some((b2, pw)), Some((r1, r2))) => (
                w + b2 * direct(j, 1, r1, pw),
                if square_wanted {
                    direct(j, 2, r2, pw)
                } else {
                    0.0
                },
            ),
            _ => (w, 0.0),
        };
        out.sum += v;
        out.squares += v * v;
        out.frob += f;
        out.square += square;
    }
    let regulars = hi - lo;
    if regulars == 0 {
        return out;
    }
    // the bias at a regular x_j: G(class) - (u_j + v_j) / (1 - rho), with
    // u_j = exp(-a (x_j - y_-1)) = u_lo mu^(j - lo), v_j = exp(-a (y_K - x_j)) = v_hi
    // mu^(hi - 1 - j), mu = exp(-a d), d = n tbar, rho = exp(-a d_o)
    let period = n_o / gcd(n, n_o);
    // (`ratio` = expm1(-s a d_o), taken above)
    let ends = |s: usize, ratio: f64, pw: &Powers| {
        let x = |j: usize| (2 * j + 1) * n;
        let u = pw.exp(s * (x(lo) + n_o));
        let v = pw.exp(s * ((2 * k_o + 1) * n_o - x(hi - 1)));
        (u, v, 1.0 / -ratio)
    };
    let terms = bias.zip(ratios).map(|((b2, pw), (r1, r2))| {
        let doubled = if square_wanted {
            ends(2, r2, pw)
        } else {
            (0.0, 0.0, 0.0)
        };
        (b2, pw, ends(1, r1, pw), doubled)
    });
    // the gaps m of a regular middle are r0 + 2 g i (i = 0..=n_o / g, g = gcd: x2 = (2 j +
    // 1) n runs through r0 mod 2 g)
    let g = n_o / period;
    let r0 = (n + n_o) % (2 * g);
    let (mut class_sum, mut class_squares, mut edge_terms) = (0.0, 0.0, 0.0);
    let (mut ends_sum, mut square) = (0.0, 0.0);
    // the two class sizes' geometric series, each computed once
    let mut series_of: [Option<(usize, f64)>; 2] = [None; 2];
    // the classes' first segments in turn, their touching ranges and counts by steps
    let c = count(lo);
    let mut beyond = ((2 * lo + 1) * n + n_o) % (2 * n_o);
    // no division a class: a class's members are q or q + 1 (the first r classes), and
    // the gaps' indices (x_j - y_(c-1) - r0) / 2g and (y_c - x_j - r0) / 2g move by n / g a
    // class and by n_o / g where c moves on
    let (q, r) = ((hi - lo) / period, (hi - lo) % period);
    let lo_members = q + usize::from(r > 0);
    let (step, wrap) = ((n / g) as isize, (n_o / g) as isize);
    let (mut gap_left, mut gap_right) = {
        let x2 = (2 * lo + 1) * n;
        let (left, right) = (x2 + n_o - 2 * c * n_o, (2 * c + 1) * n_o - x2);
        (
            ((left - r0) / (2 * g)) as isize,
            ((right - r0) / (2 * g)) as isize,
        )
    };
    let classes = touching(n, k, n_o, k_o).enumerate().skip(lo);
    for (first, (l0, l1, _, _)) in classes.take(period.min(hi - lo)) {
        if first > lo {
            beyond += 2 * n;
            gap_left += step;
            gap_right -= step;
            while beyond >= 2 * n_o {
                beyond -= 2 * n_o;
                gap_left -= wrap;
                gap_right += wrap;
            }
        }
        let members = q + usize::from(first - lo < r);
        let (f, w) = white(first, l0, l1);
        out.frob += members as f64 * f;
        let Some((b2, pw, (u, v, inv), (_, _, inv2))) = terms else {
            class_sum += members as f64 * w;
            class_squares += members as f64 * w * w;
            continue;
        };
        // exp(-a (x_j - y_(c-1))) and exp(-a (y_c - x_j)) (the regular c < k_o)
        let gap = |i: isize| pw.exp(r0 + 2 * g * i as usize);
        let (el, er) = (gap(gap_left), gap(gap_right));
        // the class's row: its white sum and b2 G (the bias less its edge terms)
        let row = w + b2 * inv * (el + er);
        // the class's sums of u_j and v_j
        let last = first + (members - 1) * period;
        let slot = usize::from(members != lo_members);
        let series = match series_of[slot] {
            Some((m, value)) if m == members => value,
            _ => {
                let value = pw.geometric(2 * n * period, members);
                series_of[slot] = Some((members, value));
                value
            }
        };
        let cu = u * pw.exp(2 * n * (first - lo)) * series;
        let cv = v * pw.exp(2 * n * (hi - 1 - last)) * series;
        class_sum += members as f64 * row;
        class_squares += members as f64 * row * row;
        edge_terms += row * (cu + cv);
        ends_sum += cu + cv;
        square += members as f64 * inv2 * (el * el + er * er);
    }
    out.sum += class_sum;
    out.squares += class_squares;
    if let Some((b2, pw, (u, v, inv), (u2, v2, inv2))) = terms {
        // sum (u_j + v_j)^2: u_j v_j = u v mu^(regulars - 1) for every j
        let doubled = pw.geometric(4 * n, regulars);
        let squares_uv = (u * u + v * v) * doubled
            + 2.0 * regulars as f64 * u * v * pw.exp(2 * n * (regulars - 1));
        out.sum -= b2 * inv * ends_sum;
        out.squares += b2 * inv * (b2 * inv * squares_uv - 2.0 * edge_terms);
        out.square += square - inv2 * (u2 + v2) * doubled;
    }
    out
}

/// A pair's entries by offset, in a buffer each thread keeps across pairs: a slot holds
/// an entry of this pair only when stamped with the pair's number, so that no pair clears
/// or allocates one (the covariance of a curve of 31 points: 0.96-0.98x, measured).
struct OffsetCache {
    stamp: u64,
    slots: Vec<(u64, f64, f64)>,
}

impl OffsetCache {
    /// A new pair of `len` offsets: its stamp.
    fn begin(&mut self, len: usize) -> u64 {
        self.stamp += 1;
        if self.slots.len() < len {
            self.slots.resize(len, (0, 0.0, 0.0));
        }
        self.stamp
    }
}

thread_local! {
    static OFFSETS: std::cell::RefCell<OffsetCache> = const {
        std::cell::RefCell::new(OffsetCache { stamp: 0, slots: Vec::new() })
    };
}

/// `tr(M_k S M_l S')` of one pair of points (`powers`: `grid_powers` of the record, where
/// there is a bias and tau repeats).
#[allow(clippy::too_many_arguments)] // the pair, its record and its noise
fn pair_trace(
    p: &Point,
    q: &Point,
    tau: &[f64],
    cum: &[f64],
    period: Option<usize>,
    noise: &Noise,
    corr_time: Option<f64>,
    powers: Option<&Powers>,
) -> f64 {
    let (kk, kl) = (p.segments, q.segments);
    // With weights shared by every segment, an entry's latch sum depends only on the offset
    // `a - c` of the two segments (the steps do not involve tau), and so does its sample sum
    // when tau repeats with a period that divides both lengths.
    let shared = p.weights.len() == 1 && q.weights.len() == 1;
    let tau_aligned = period.is_some_and(|k| p.n.is_multiple_of(k) && q.n.is_multiple_of(k));
    let bias = match corr_time {
        Some(_) if noise.b2 > 0.0 => Some(noise.b2),
        _ => None,
    };
    // where whole entries are kept by offset (below), the sums' own caches are not needed
    let by_offset_path = shared && tau_aligned && p.uniform && q.uniform;
    // Then every segment's estimator and middle repeat too, so that a whole entry (with the
    // bias) depends on the offset alone, and an interior segment's row of entries only on
    // where it starts in the other point's segments, `a mod n_q`: each such class is summed
    // once; the columns likewise, by `c mod n_p` (unless the bias hardly decays over the
    // record, or its powers are not given).
    let on_grid = match (by_offset_path, period) {
        (true, Some(k)) => match (bias, corr_time) {
            (Some(_), Some(tc)) => {
                let span = (kk * p.n).min(kl * q.n) as f64 * (cum[k] / k as f64);
                powers.is_some() && span / tc >= GRID_MIN_DECAY
            }
            _ => true,
        },
        _ => false,
    };
    let cache = |wanted: bool| {
        vec![
            f64::NAN;
            if wanted && !by_offset_path {
                p.n + q.n + 1
            } else {
                0
            }
        ]
    };
    let mut entries = Entries {
        p,
        q,
        tau,
        cum,
        noise,
        bias,
        grid: if on_grid { powers } else { None },
        aligned: by_offset_path,
        arw_at: cache(shared && tau_aligned),
        latch_at: cache(shared),
    };
    let (kkf, klf) = (kk as f64, kl as f64);
    if on_grid {
        let bias_powers = bias.zip(powers);
        return OFFSETS.with_borrow_mut(|cache| {
            let stamp = cache.begin(p.n + q.n + 1);
            let mut at = |j: usize, jl: usize| {
                let slot = &mut cache.slots[j * p.n + p.n - jl * q.n];
                if slot.0 != stamp {
                    let (s, fs) = entries.at(j, jl);
                    *slot = (stamp, s, fs);
                }
                (slot.1, slot.2)
            };
            let rows = grid_side((p.n, kk), (q.n, kl), bias_powers, true, &mut |j, lo, hi| {
                (lo..=hi).fold((0.0, 0.0), |(f, rs), jl| {
                    let (s, fs) = at(j, jl);
                    (f + fs, rs + s)
                })
            });
            // (a point with itself: S is symmetric, its columns are its rows)
            let col_squares = if std::ptr::eq(p, q) {
                rows.squares
            } else {
                grid_side(
                    (q.n, kl),
                    (p.n, kk),
                    bias_powers,
                    false,
                    &mut |l, lo, hi| (0.0, (lo..=hi).map(|j| at(j, l).0).sum()),
                )
                .squares
            };
            let frob = rows.frob + bias.map_or(0.0, |b2| b2 * b2 * rows.square);
            frob - rows.squares / klf - col_squares / kkf + rows.sum * rows.sum / (kkf * klf)
        });
    }
    let mut rows = vec![0.0; kk];
    let mut cols = vec![0.0; kl];
    let mut frob = 0.0;
    if by_offset_path {
        let mut by_offset: Vec<Option<(f64, f64)>> = vec![None; p.n + q.n + 1];
        let mut at = |j: usize, jl: usize| {
            *by_offset[j * p.n + p.n - jl * q.n].get_or_insert_with(|| entries.at(j, jl))
        };
        let mut row_class: Vec<Option<(f64, f64)>> = vec![None; q.n];
        for (j, (lo, hi, interior, r)) in touching(p.n, kk, q.n, kl).enumerate() {
            let mut sum = || {
                (lo..=hi).fold((0.0, 0.0), |(f, rs), jl| {
                    let (s, fs) = at(j, jl);
                    (f + fs, rs + s)
                })
            };
            let (f, rs) = if interior {
                *row_class[r].get_or_insert_with(sum)
            } else {
                sum()
            };
            frob += f;
            rows[j] = rs;
        }
        let mut col_class: Vec<Option<f64>> = vec![None; p.n];
        for (jl, (lo, hi, interior, r)) in touching(q.n, kl, p.n, kk).enumerate() {
            let mut sum = || (lo..=hi).map(|j| at(j, jl).0).sum::<f64>();
            cols[jl] = if interior {
                *col_class[r].get_or_insert_with(sum)
            } else {
                sum()
            };
        }
    } else {
        for (j, (lo, hi, _, _)) in touching(p.n, kk, q.n, kl).enumerate() {
            for (i, col) in cols[lo..=hi].iter_mut().enumerate() {
                let (s, fs) = entries.at(j, lo + i);
                frob += fs;
                rows[j] += s;
                *col += s;
            }
        }
    }
    if let (Some(b2), Some([p1, p2]), Some([q1, q2])) = (bias, &p.decay, &q.decay) {
        // the bias couples every pair: its sums over all of them in closed form
        let square = bias_sums(&p.mid, p1, p2, &q.mid, q1, q2, b2, &mut rows, &mut cols);
        frob += b2 * b2 * square;
    }
    let (row_squares, total) = rows.iter().fold((0.0, 0.0), |(q, t), r| (q + r * r, t + r));
    let col_squares: f64 = cols.iter().map(|c| c * c).sum();
    frob - row_squares / klf - col_squares / kkf + total * total / (kkf * klf)
}

/// The covariance (row-major `P x P`) of the points of the variance curve of a record with
/// interval times `tau`, at `n_values`, by `method`, under `noise` (its `b2` a Gauss-Markov
/// bias of `corr_time`, ignored when None).
pub fn curve_covariance(
    tau: &[f64],
    n_values: &[usize],
    method: &CurveMethod,
    noise: &Noise,
    corr_time: Option<f64>,
    cancel: &Cancel,
) -> Result<Vec<f64>> {
    let tau_max = crate::error::check_positive_max("tau", tau)?;
    if let Some(tc) = corr_time {
        check_positive("corr_time", std::iter::once(&tc))?;
    }
    // at unit scale (powers of two, exact): time by 2^b, angle by 2^a, so that the largest
    // noise term is of order one; the covariance (rate^4) then carries 2^(4a - 4b)
    let b = crate::scale::exponent(tau_max);
    let r2 = crate::scale::ldexp(noise.sigma_r2, b);
    let b2 = crate::scale::ldexp(noise.b2, 2 * b);
    let top = r2.max(noise.sigma_q2).max(b2);
    if top == 0.0 {
        return Ok(vec![0.0; n_values.len() * n_values.len()]);
    }
    let a2 = crate::scale::exponent(top);
    let unit = Noise::new(
        crate::scale::ldexp(b2, -a2),
        crate::scale::ldexp(r2, -a2),
        crate::scale::ldexp(noise.sigma_q2, -a2),
    )?;
    // only the reference part is read (the covariance grows from it to the whole record)
    let n_max = n_values.iter().copied().max().unwrap_or(0);
    let reference = tau.len().min(REFERENCE_SAMPLES.max(16 * n_max));
    let tau_s = crate::scale::scale_all(&tau[..reference], -b);
    let method = match method {
        CurveMethod::Blue(nm) => CurveMethod::Blue(Noise::new(
            0.0,
            crate::scale::ldexp(nm.sigma_r2, b),
            nm.sigma_q2,
        )?),
        other => other.clone(),
    };
    let cov = unit_covariance(
        &tau_s,
        tau.len(),
        n_values,
        &method,
        &unit,
        corr_time.map(|tc| crate::scale::ldexp(tc, -b)),
        cancel,
    )?;
    let out: Vec<f64> = cov
        .iter()
        .map(|&c| crate::scale::ldexp(c, 2 * a2 - 4 * b))
        .collect();
    if out.iter().any(|v| !v.is_finite()) {
        return Err(Error::invalid(
            "noise",
            "the covariance of the curve's points (rate^4) overflows the float range",
        ));
    }
    Ok(out)
}

/// `curve_covariance` at unit scale, over the reference part `tau` of a record of `len`
/// samples.
fn unit_covariance(
    tau: &[f64],
    len: usize,
    n_values: &[usize],
    method: &CurveMethod,
    noise: &Noise,
    corr_time: Option<f64>,
    cancel: &Cancel,
) -> Result<Vec<f64>> {
    let ms: Vec<usize> = match method {
        CurveMethod::MovingAverage(ms) => {
            if ms.len() != n_values.len() {
                return Err(Error::invalid("m", "needs one value per entry of n_values"));
            }
            ms.clone()
        }
        _ => vec![1; n_values.len()],
    };
    for &n in n_values {
        if n == 0 || len / n < 2 {
            return Err(Error::invalid(
                "n_values",
                format!("n = {n} leaves fewer than 2 segments of a {len}-sample record"),
            ));
        }
    }
    let reference = tau.len();
    let tau_ref = tau;
    // prefix sums in a register (a push a sample kept the running sum in memory)
    let mut cum = vec![0.0; reference + 1];
    let mut total = 0.0;
    for (c, &t) in cum[1..].iter_mut().zip(tau_ref) {
        total += t;
        *c = total;
    }
    let period = crate::curve::exact_period(tau_ref);
    // the points (and their bias factors, two exponentials a segment) spread over the threads
    let bias_time = corr_time.filter(|_| noise.b2 > 0.0);
    // (`par::map`: the calling thread starts at once, the pool's join as they wake)
    let mut points: Vec<Point> = crate::par::map(n_values.len(), |i| {
        let n = n_values[i];
        point(tau_ref, &cum, period, n, reference / n, method, ms[i])
    })
    .into_iter()
    .collect::<Result<_>>()?;
    // the moving average's ramps, shared by its points, summed once for every pair
    if let Some(k) = period {
        share_ramp_tables(&mut points, tau_ref, k);
    }
    // every exponent of a pair on the grid is a whole number of half tbars, the largest
    // under 4 (reference + n) (the doubled rate's sums over every segment)
    let n_max = n_values.iter().copied().max().unwrap_or(0);
    let powers = grid_powers(&cum, period, bias_time, 4 * (reference + n_max) + 8);
    // the middles' decay factors are for pairs off the grid only (two exponentials a segment)
    let off_grid = |p: &Point| {
        let span = (p.segments * p.n) as f64 * period.map_or(0.0, |k| cum[k] / k as f64);
        !p.uniform || bias_time.is_some_and(|tc| span / tc < GRID_MIN_DECAY)
    };
    if let Some(tc) = bias_time.filter(|_| points.iter().any(off_grid)) {
        let decays = crate::par::map(points.len(), |i| {
            let decay = Decay::new(&points[i].mid, 1.0 / tc, 100.0 * tc);
            let doubled = decay.doubled();
            [decay, doubled]
        });
        for (p, d) in points.iter_mut().zip(decays) {
            p.decay = Some(d);
        }
    }
    let count = points.len();
    let pairs: Vec<(usize, usize)> = (0..count)
        .flat_map(|k| (k..count).map(move |l| (k, l)))
        .collect();
    // (pairs a task: a pair takes ~1-2 us, and each task costs its shared counter's and
    // lock's cache lines)
    let mut traces = vec![0.0; pairs.len()];
    crate::par::for_each_chunk(&mut traces, PAIRS_PER_TASK, |task, out| {
        if cancel.is_set() {
            return;
        }
        for (slot, &(k, l)) in out.iter_mut().zip(&pairs[task * PAIRS_PER_TASK..]) {
            *slot = pair_trace(
                &points[k],
                &points[l],
                tau_ref,
                &cum,
                period,
                noise,
                corr_time,
                powers.as_ref(),
            );
        }
    });
    cancel.check()?;
    let mut cov = vec![0.0; count * count];
    for (&(k, l), &tr) in pairs.iter().zip(&traces) {
        let (kr, lr) = (points[k].segments as f64, points[l].segments as f64);
        let mut c = 2.0 * tr / ((kr - 1.0) * (lr - 1.0));
        if reference < len {
            // the sums grow with the record; the segments with it
            let (kf, lf) = ((len / n_values[k]) as f64, (len / n_values[l]) as f64);
            c *= (len as f64 / reference as f64) * (kr - 1.0) * (lr - 1.0)
                / ((kf - 1.0) * (lf - 1.0));
        }
        cov[k * count + l] = c;
        cov[l * count + k] = c;
    }
    Ok(cov)
}

#[cfg(test)]
mod tests {
    use super::*;
    /// `Cov(v_k, v_l) = 2 tr(A_k V A_l V)` by dense matrices.
    fn dense(
        tau: &[f64],
        ns: &[usize],
        w: impl Fn(usize) -> Vec<f64>,
        noise: &Noise,
        tc: Option<f64>,
    ) -> Vec<f64> {
        let len = tau.len();
        let mut v = vec![0.0; len * len];
        let mut mid = vec![0.0; len];
        let mut t = 0.0;
        for i in 0..len {
            mid[i] = t + 0.5 * tau[i];
            t += tau[i];
        }
        for i in 0..len {
            v[i * len + i] += noise.sigma_r2 * tau[i] + 2.0 * noise.sigma_q2;
            if i + 1 < len {
                v[i * len + i + 1] -= noise.sigma_q2;
                v[(i + 1) * len + i] -= noise.sigma_q2;
            }
        }
        // per-point estimate operators C (K x len) and A = C' M C / (K - 1)
        let a_of = |n: usize| {
            let k = len / n;
            let wv = w(n);
            let mut c = vec![0.0; k * len];
            let mut mids = vec![0.0; k];
            for j in 0..k {
                let wt: f64 = (0..n).map(|i| wv[i] * tau[j * n + i]).sum();
                for i in 0..n {
                    c[j * len + j * n + i] = wv[i] / wt;
                }
                let start: f64 = tau[..j * n].iter().sum();
                let seg: f64 = tau[j * n..(j + 1) * n].iter().sum();
                mids[j] = start + 0.5 * seg;
            }
            (k, c, mids)
        };
        let ops: Vec<_> = ns.iter().map(|&n| a_of(n)).collect();
        let p = ns.len();
        let mut out = vec![0.0; p * p];
        for (a, (ka, ca, ma)) in ops.iter().enumerate() {
            for (b, (kb, cb, mb)) in ops.iter().enumerate() {
                // S = Ca V Cb' (+ the bias at the segments' middles)
                let mut s = vec![0.0; ka * kb];
                for j in 0..*ka {
                    for jl in 0..*kb {
                        let mut acc = 0.0;
                        for i in 0..len {
                            if ca[j * len + i] == 0.0 {
                                continue;
                            }
                            for i2 in 0..len {
                                acc += ca[j * len + i] * v[i * len + i2] * cb[jl * len + i2];
                            }
                        }
                        if let Some(tc) = tc {
                            acc += noise.b2 * (-(ma[j] - mb[jl]).abs() / tc).exp();
                        }
                        s[j * kb + jl] = acc;
                    }
                }
                let frob: f64 = s.iter().map(|x| x * x).sum();
                let rows: f64 = (0..*ka)
                    .map(|j| (0..*kb).map(|l| s[j * kb + l]).sum::<f64>().powi(2))
                    .sum();
                let cols: f64 = (0..*kb)
                    .map(|l| (0..*ka).map(|j| s[j * kb + l]).sum::<f64>().powi(2))
                    .sum();
                let tot: f64 = s.iter().sum();
                let (kaf, kbf) = (*ka as f64, *kb as f64);
                let tr = frob - rows / kbf - cols / kaf + tot * tot / (kaf * kbf);
                out[a * p + b] = 2.0 * tr / ((kaf - 1.0) * (kbf - 1.0));
            }
        }
        out
    }

    type Weights = Box<dyn Fn(usize) -> Vec<f64>>;

    #[test]
    fn equals_dense_isserlis() {
        let len = 97;
        for tau in [
            (0..len)
                .map(|i| [2.4, 2.55, 2.4, 2.55][i % 4])
                .collect::<Vec<f64>>(),
            (0..len)
                .map(|i| 1.0 + ((i * 31) % 17) as f64 * 0.05)
                .collect(),
        ] {
            // (the second set: lengths of whole periods of the first tau, so that its sample
            // sums are cached by offset; the second tau repeats every 17, none is)
            for (ns, tc) in [&[3usize, 4, 7, 10, 24][..], &[4, 8, 12, 20][..]]
                .into_iter()
                .flat_map(|ns| [(ns, None), (ns, Some(9.0))])
            {
                let noise = Noise::new(if tc.is_some() { 0.7 } else { 0.0 }, 0.3, 1.9).unwrap();
                let cases: Vec<(CurveMethod, Weights)> = vec![
                    (CurveMethod::Mean, Box::new(|n| vec![1.0; n])),
                    (
                        CurveMethod::MovingAverage(ns.iter().map(|&n| n.div_ceil(3)).collect()),
                        Box::new(|n| (1..=n).map(|i| ma_weight(i, n, n.div_ceil(3))).collect()),
                    ),
                    (
                        CurveMethod::Parabolic,
                        Box::new(|n| (1..=n).map(|i| (i * (n + 1 - i)) as f64).collect()),
                    ),
                ];
                for (method, w) in cases {
                    let got =
                        curve_covariance(&tau, ns, &method, &noise, tc, &Cancel::new()).unwrap();
                    let want = dense(&tau, ns, w, &noise, tc);
                    for (g, x) in got.iter().zip(&want) {
                        assert!(
                            (g - x).abs() <= 1e-10 * x.abs().max(1e-300),
                            "{method:?}: {g} vs {x}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn touch_at_equals_the_stepping() {
        for (n_p, n_q) in [(6usize, 10usize), (10, 6), (4, 4), (7, 3), (3, 7), (40, 44)] {
            let (k_p, k_q) = (300 / n_p, 300 / n_q);
            for (j, got) in touching(n_p, k_p, n_q, k_q).enumerate() {
                assert_eq!(touch_at(j, n_p, n_q, k_q), got, "{n_p} {n_q} {j}");
            }
        }
    }

    /// The paper's interval pattern over 3001 samples (an exact period of 2), its prefix
    /// sums and a noise with every term: the aligned tests' record.
    fn aligned_record() -> (Vec<f64>, Vec<f64>, Noise) {
        let tau: Vec<f64> = (0..3001).map(|i| [2.4, 2.55, 2.4, 2.55][i % 4]).collect();
        let mut cum = vec![0.0];
        for t in &tau {
            cum.push(cum[cum.len() - 1] + t);
        }
        (tau, cum, Noise::new(0.7, 0.3, 1.9).unwrap())
    }

    /// Summing an aligned record's rows and columns by class (a long record, so that most
    /// segments are interior), or in closed form, gives the entry by entry sums.
    #[test]
    fn classes_equal_entry_sums() {
        let (tau, cum, noise) = aligned_record();
        let all_ns = [6usize, 10, 14, 40, 44, 62, 200];
        // short and long ramps (m = 13: ends that meet inside each other's ramps), and no
        // plateau (parabolic)
        for (method, m) in [
            (CurveMethod::Mean, 1),
            (CurveMethod::MovingAverage(vec![3; all_ns.len()]), 3),
            (CurveMethod::MovingAverage(vec![13; all_ns.len()]), 13),
            (CurveMethod::Parabolic, 1),
        ] {
            let ns: Vec<usize> = all_ns.iter().copied().filter(|&n| n >= m).collect();
            // no bias, a bias decaying within a segment, over many, over about the record
            // and over none (the last by classes, the others in closed form)
            for tc in [None, Some(3.0), Some(300.0), Some(5000.0), Some(1e5)] {
                let mut points: Vec<Point> = ns
                    .iter()
                    .map(|&n| point(&tau, &cum, Some(2), n, tau.len() / n, &method, m).unwrap())
                    .collect();
                if let Some(tc) = tc {
                    for p in &mut points {
                        let decay = Decay::new(&p.mid, 1.0 / tc, 100.0 * tc);
                        let doubled = decay.doubled();
                        p.decay = Some([decay, doubled]);
                    }
                }
                for p in &points {
                    for q in &points {
                        let powers = grid_powers(&cum, Some(2), tc, 4 * (tau.len() + 200) + 8);
                        let fast =
                            pair_trace(p, q, &tau, &cum, Some(2), &noise, tc, powers.as_ref());
                        let slow = pair_trace(p, q, &tau, &cum, None, &noise, tc, None);
                        assert!(
                            (fast - slow).abs() <= 1e-11 * slow.abs(),
                            "{method:?} {} {}: {fast} vs {slow}",
                            p.n,
                            q.n
                        );
                        // without plateaus: every sum over the weights themselves
                        let flat = |p: &Point| {
                            let mut f = p.clone();
                            f.plateaus = vec![(0, 0, 0.0); p.plateaus.len()];
                            f
                        };
                        let plain =
                            pair_trace(&flat(p), &flat(q), &tau, &cum, None, &noise, tc, None);
                        assert!(
                            (plain - slow).abs() <= 1e-11 * plain.abs(),
                            "{method:?} {} {}: {slow} vs {plain} without plateaus",
                            p.n,
                            q.n
                        );
                    }
                }
            }
        }
    }

    /// A curve's shared ramp tables give each pair's trace to the bit of the sums over the
    /// runs themselves; the points they fit are those of the longest point's ramps.
    #[test]
    fn ramp_tables_are_the_run_sums() {
        let (tau, cum, noise) = aligned_record();
        for (m, ns, fitting) in [
            (3usize, vec![6usize, 10, 14, 40, 44, 62, 200], 7usize),
            // (n = 14 has a plateau of 2 between ramps of 1, not the others' 12 of 13)
            (13, vec![14, 40, 44, 62, 200], 4),
        ] {
            let method = CurveMethod::MovingAverage(vec![m; ns.len()]);
            for tc in [None, Some(300.0)] {
                let mut points: Vec<Point> = ns
                    .iter()
                    .map(|&n| point(&tau, &cum, Some(2), n, tau.len() / n, &method, m).unwrap())
                    .collect();
                let plain = points.clone();
                share_ramp_tables(&mut points, &tau, 2);
                assert_eq!(
                    points.iter().filter(|p| p.ramp_tables.is_some()).count(),
                    fitting
                );
                let powers = grid_powers(&cum, Some(2), tc, 4 * (tau.len() + 200) + 8);
                for (p, p0) in points.iter().zip(&plain) {
                    for (q, q0) in points.iter().zip(&plain) {
                        let with =
                            pair_trace(p, q, &tau, &cum, Some(2), &noise, tc, powers.as_ref());
                        let without =
                            pair_trace(p0, q0, &tau, &cum, Some(2), &noise, tc, powers.as_ref());
                        assert_eq!(with.to_bits(), without.to_bits(), "m {m}: {} {}", p.n, q.n);
                    }
                }
            }
        }
    }

    #[test]
    fn bias_sums_equal_direct_sums() {
        let x = [0.5, 1.5, 4.0, 9.0];
        let y = [0.0, 1.0, 1.5, 7.0, 20.0]; // one tie with x
        let b2 = 0.3;
        // blocks shorter than, about and longer than the gaps; one far beyond the float range
        for span in [0.3, 2.0, 100.0 / 0.7] {
            let (dx, dy) = (Decay::new(&x, 0.7, span), Decay::new(&y, 0.7, span));
            let (dx2, dy2) = (dx.doubled(), dy.doubled());
            let (mut rows, mut cols) = (vec![1.0; x.len()], vec![2.0; y.len()]);
            let square = bias_sums(&x, &dx, &dx2, &y, &dy, &dy2, b2, &mut rows, &mut cols);
            let e = |a: f64, u: f64, v: f64| (-a * (u - v).abs()).exp();
            for (j, got) in rows.iter().enumerate() {
                let want = 1.0 + b2 * y.iter().map(|&v| e(0.7, x[j], v)).sum::<f64>();
                assert!((got - want).abs() < 1e-12 * want, "{got} vs {want}");
            }
            for (l, got) in cols.iter().enumerate() {
                let want = 2.0 + b2 * x.iter().map(|&u| e(0.7, u, y[l])).sum::<f64>();
                assert!((got - want).abs() < 1e-12 * want, "{got} vs {want}");
            }
            let want: f64 = x
                .iter()
                .flat_map(|&u| y.iter().map(move |&v| e(1.4, u, v)))
                .sum();
            assert!((square - want).abs() < 1e-12 * want, "{square} vs {want}");
            for (j, &xj) in x.iter().enumerate() {
                for (l, &yl) in y.iter().enumerate() {
                    let want = e(0.7, xj, yl);
                    let got = dx.between(j, &dy, l, xj, yl);
                    assert!((got - want).abs() <= 1e-13 * want, "{got} vs {want}");
                }
            }
        }
        let (x, y) = ([0.0, 5000.0], [1.0, 4999.0]);
        let (dx, dy) = (Decay::new(&x, 1.0, 100.0), Decay::new(&y, 1.0, 100.0));
        let (dx2, dy2) = (Decay::new(&x, 2.0, 100.0), Decay::new(&y, 2.0, 100.0));
        let (mut rows, mut cols) = (vec![0.0; 2], vec![0.0; 2]);
        let square = bias_sums(&x, &dx, &dx2, &y, &dy, &dy2, 1.0, &mut rows, &mut cols);
        for g in rows.iter().chain(&cols) {
            assert!((g - (-1.0f64).exp()).abs() < 1e-13, "{g}");
        }
        assert!((square - 2.0 * (-2.0f64).exp()).abs() < 1e-13, "{square}");
    }

    /// The tables' powers are the exponentials within a few ulp, inside the tables and
    /// beyond them, and their `expm1` without cancellation on either side of 1.
    #[test]
    fn powers_equal_the_exponentials() {
        for theta in [1e-4, 0.0137, 0.7] {
            let powers = Powers::new(theta, 5000);
            for k in (0..20_000usize)
                .step_by(7)
                .chain([255, 256, 257, 5000, 5120, 1 << 20])
            {
                let x = theta * k as f64;
                let (e, m) = ((-x).exp(), (-x).exp_m1());
                // (either side rounds theta k: an error of x ulp in the exponential)
                let ulps = (4.0 + 2.0 * x) * f64::EPSILON;
                assert!((powers.exp(k) - e).abs() <= ulps * e, "{theta} {k}");
                assert!(
                    (powers.exp_m1(k) - m).abs() <= ulps * m.abs(),
                    "{theta} {k}"
                );
            }
            let g = powers.geometric(3, 40);
            let want: f64 = (0..40).map(|i| (-theta * (3 * i) as f64).exp()).sum();
            assert!((g - want).abs() <= 1e-13 * want, "{theta}: {g} vs {want}");
        }
    }
}
