//! The noise of one record, from the record itself (docs/theory.md, "The noise of one
//! record"): restricted maximum likelihood (REML) of `(sigma_r2, sigma_q2)` under eq 1.
//!
//! With a common rate `omega`, the increments are `dtheta = omega tau + e` with
//! `e ~ N(0, V)`, `V = sigma_r2 diag(tau) + sigma_q2 D` (D = tridiag(-1, 2, -1): the latch
//! errors telescope). Written as `V = s V0(rho)`, `V0 = (1 - rho) diag(tau / mean tau) +
//! rho D / 2`, the restricted likelihood with `s` profiled out is
//! `-1/2 [ln|V0| + ln(tau' V0^-1 tau) + (n - 1) ln Q(rho)]`, `Q` the generalised residual sum
//! of squares, and every term comes from one forward pass of the LDL' factorisation of the
//! tridiagonal `V0`: O(n) per `rho`. `rho` is searched as `rho = 1 - e^lambda` (a grid in
//! `lambda`, then golden section), from pure latch error (`rho = 1`) to the diagonally
//! dominant limit below 0: `sigma_q2` may come out negative (the estimate is not truncated
//! at 0, which would bias every uncertainty built from it low when the truth is 0), but `V`
//! stays positive definite. The covariance of the estimate is the inverse expected
//! restricted Fisher information `I_jk = tr(P V_j P V_k) / 2`, computed exactly (O(m^2))
//! over the first `INFO_SAMPLES` samples and scaled to the whole record by the residual
//! degrees of freedom. Records longer than `FIT_SAMPLES` are profiled on evenly spaced
//! chunks of them, and `s` is then taken from the whole record.

use crate::blue_solve::{blocks_of, LANES as BLOCK_LANES, WARM};
use crate::error::{Cancel, Error, Result};
use crate::estimate::lane_sum;
use crate::scale::{exponent, finite_max_abs, ldexp, scale_all, shift_for};

/// Samples the likelihood profile is evaluated on (evenly spaced chunks of longer records).
pub const FIT_SAMPLES: usize = 1 << 16;
/// Chunk length of that subsample.
const FIT_CHUNK: usize = 4096;
/// Samples the exact Fisher information is computed over (then scaled to the record).
pub const INFO_SAMPLES: usize = 512;
/// The search grid in `lambda = ln(1 - rho)`: pure latch error is `rho = 1`, reached as
/// its own end point; `e^-36 = 2e-16` (below it `rho` is 1 in floats). The step makes the
/// grid (with its two ends, `lambda_max <= ln 2`) 16 points: one pass of `LANES` on each of
/// two threads.
const LAMBDA_MIN: f64 = -36.0;
const LAMBDA_STEP: f64 = 2.75;

/// The REML noise of one record, in the record's units.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordNoise {
    /// Angle random walk coefficient squared, rate^2 x time.
    pub sigma_r2: f64,
    /// Latch error variance, angle^2 (may be negative, see the module docs).
    pub sigma_q2: f64,
    /// Covariance of `(sigma_r2, sigma_q2)`, row-major; None where it overflows.
    pub cov: Option<[f64; 4]>,
    /// Residual degrees of freedom, samples - 1.
    pub dof: usize,
    /// Samples the likelihood profile used.
    pub fit_samples: usize,
    /// The generalised least-squares rate (the BLUE at the fitted noise).
    pub rate: f64,
    /// `rho`: the latch error's share of `V0`; 1 is pure latch error.
    pub rho: f64,
}

/// One contiguous run of samples.
#[derive(Clone, Copy)]
struct Block<'a> {
    d: &'a [f64],
    t: &'a [f64],
}

/// Sums of one LDL' pass at one `rho`.
#[derive(Debug, Clone, Copy)]
struct Pass {
    log_det: f64,
    ttv: f64,
    tdv: f64,
    ddv: f64,
    n: usize,
}

impl Pass {
    /// `Q = d' P d`, the generalised residual sum of squares.
    fn q(&self) -> f64 {
        self.ddv - self.tdv * self.tdv / self.ttv
    }

    fn loglik(&self) -> f64 {
        let dof = (self.n - 1) as f64;
        -0.5 * (self.log_det + self.ttv.ln() + dof * self.q().max(f64::MIN_POSITIVE).ln())
    }
}

/// Values of `rho` one pass evaluates together, side by side in two AVX2 vectors (with no
/// division in the minors' chain the pass is bound by throughput: 1.2e5 samples, 4 lanes
/// 11 ms, 8 lanes 9.7 ms).
const LANES: usize = 8;

/// One forward pass of the LDL' factorisation of `V0(rho)` over every block (blocks are
/// independent: a left-out row between them means they share no latch), or None where
/// `V0` is not positive definite, over the increments `x unit - level t` of the blocks'
/// samples (the record read as its level-subtracted values, without a copy of them; `unit`
/// a power of two; `(1, 0)`: as they are).
/// One lane: bound by the latency of its recursions (about 8 cycles a sample), not by the
/// throughput of eight divisions a sample (1.2e6 samples: 17 -> 4 ms); the numbers are
/// those of any lane of `passes` at the same `rho` (the same operations in the same order).
fn pass_of(
    blocks: &[Block<'_>],
    tbar: f64,
    rho: f64,
    cancel: &Cancel,
    (unit, level): (f64, f64),
) -> Result<Option<Pass>> {
    let [out] = lanes_pass(blocks, tbar, [rho], cancel, |x, t| x * unit - level * t)?;
    Ok(out)
}

/// `pass_of` of the blocks' samples as they are.
#[cfg(test)]
fn pass(blocks: &[Block<'_>], tbar: f64, rho: f64, cancel: &Cancel) -> Result<Option<Pass>> {
    pass_of(blocks, tbar, rho, cancel, (1.0, 0.0))
}

/// The whole record's pass at the fitted `rho` over the increments `x unit - level t`: a
/// record of one block of at least `BLOCKED_MIN` samples in blocks side by side in the
/// pivots' form (`pass_in_blocks`), where their warmed starts meet; else `pass_of`.
fn whole_pass(
    blocks: &[Block<'_>],
    tbar: f64,
    rho: f64,
    cancel: &Cancel,
    value: (f64, f64),
) -> Result<Option<Pass>> {
    if let [block] = blocks {
        if block.d.len() >= BLOCKED_MIN {
            if let Some(pass) = pass_in_blocks(block, tbar, rho, cancel, value)? {
                return Ok(pass);
            }
        }
    }
    pass_of(blocks, tbar, rho, cancel, value)
}

/// The lanes of the pivots' form: the last inverse pivot, the two forward substitutions,
/// their three sums, the product of the pivots (`det`, by a power of two) with the binary
/// exponents taken out of it so far, and whether every pivot was > 0 (1) or not (0).
#[derive(Clone, Copy)]
struct PivotLanes {
    inv: [f64; BLOCK_LANES],
    zt: [f64; BLOCK_LANES],
    zd: [f64; BLOCK_LANES],
    ttv: [f64; BLOCK_LANES],
    tdv: [f64; BLOCK_LANES],
    ddv: [f64; BLOCK_LANES],
    det: [f64; BLOCK_LANES],
    log2_det: [f64; BLOCK_LANES],
    ok: [f64; BLOCK_LANES],
}

impl PivotLanes {
    /// Before a record's first sample (and a block's warm-up).
    const START: PivotLanes = PivotLanes {
        inv: [0.0; BLOCK_LANES],
        zt: [0.0; BLOCK_LANES],
        zd: [0.0; BLOCK_LANES],
        ttv: [0.0; BLOCK_LANES],
        tdv: [0.0; BLOCK_LANES],
        ddv: [0.0; BLOCK_LANES],
        det: [1.0; BLOCK_LANES],
        log2_det: [0.0; BLOCK_LANES],
        ok: [1.0; BLOCK_LANES],
    };

    /// Lane `k`'s chains (the state a warmed start must meet to the bit).
    fn chains(&self, k: usize) -> [u64; 3] {
        [self.inv[k], self.zt[k], self.zd[k]].map(f64::to_bits)
    }
}

/// Records whose whole pass may run in blocks (blocks of at least `4 WARM`).
const BLOCKED_MIN: usize = crate::blue_solve::BLOCKED_MIN;

simd_dispatch! {
    /// `count` samples of each lane `k` from `starts[k]` in the pivots' form
    /// `p_i = diag_i - off^2 / p_(i-1)`, `z_i = x_i - (off / p_(i-1)) z_(i-1)`, from
    /// `state`; with `summed`, their sums, determinant and pivot test too (a warm-up runs
    /// the chains alone). The pivot's division is in the chain, so the lanes side by side
    /// are what makes it fast, one vector of them (the minors' form in turn takes ~8
    /// cycles a sample; `record_noise` at 1.2e6 samples 5.2 -> 3.3 ms).
    #[allow(clippy::too_many_arguments)] // the lanes' places, the form's constants and the value's
    fn pivot_lanes(d: &[f64], t: &[f64], starts: [usize; BLOCK_LANES], count: usize, form: (f64, f64, f64, f64), value: (f64, f64), summed: bool, state: &mut PivotLanes) -> () {
        let (scale, rho, off, off2) = form;
        let (unit, level) = value;
        let mut s = *state;
        for j in 0..count {
            let mut x = [0.0; BLOCK_LANES];
            let mut ts = [0.0; BLOCK_LANES];
            for k in 0..BLOCK_LANES {
                ts[k] = t[starts[k] + j];
                x[k] = d[starts[k] + j] * unit - level * ts[k];
            }
            for k in 0..BLOCK_LANES {
                let l = off * s.inv[k];
                let pivot = (scale * ts[k] + rho) - off2 * s.inv[k];
                let inv = 1.0 / pivot;
                s.zt[k] = ts[k] - l * s.zt[k];
                s.zd[k] = x[k] - l * s.zd[k];
                if summed {
                    s.ok[k] = if pivot > 0.0 { s.ok[k] } else { 0.0 };
                    s.ttv[k] += s.zt[k] * s.zt[k] * inv;
                    s.tdv[k] += s.zt[k] * s.zd[k] * inv;
                    s.ddv[k] += s.zd[k] * s.zd[k] * inv;
                    s.det[k] *= pivot;
                }
                s.inv[k] = inv;
            }
            if summed && j % 32 == 31 {
                for k in 0..BLOCK_LANES {
                    let e = exponent(s.det[k]);
                    s.log2_det[k] += e as f64;
                    s.det[k] = ldexp(s.det[k], -e);
                }
            }
        }
        *state = s;
    }
}

/// `whole_pass` of one block in `BLOCK_LANES` blocks side by side (`blocks_of`; the samples
/// past the last in turn after it), each block's chains started `WARM` samples early from
/// the record's start state: the pivots' chain contracts by `(off / p)^2` a sample and the
/// substitutions' by `off / p`, so that a warmed start meets the state the block before
/// leaves, to the bit, for any noise with some random walk; then every sample's terms are
/// those of the pivots' form in turn, and the sums are taken block by block. None where a
/// warmed start does not meet it (latch error alone, whose pivots converge only as
/// `1 + 1 / i`): the pass is then made in turn.
fn pass_in_blocks(
    block: &Block<'_>,
    tbar: f64,
    rho: f64,
    cancel: &Cancel,
    value: (f64, f64),
) -> Result<Option<Option<Pass>>> {
    cancel.check()?;
    let (d, t) = (block.d, block.t);
    let n = d.len();
    let off = -0.5 * rho;
    let form = ((1.0 - rho) / tbar, rho, off, off * off);
    let (size, starts) = blocks_of(n);
    // lanes 1.. warmed over the WARM samples before their blocks (lane 0 on lane 1's,
    // discarded), then every lane over its block, lane 0 from the record's start
    let mut state = PivotLanes::START;
    let warm_starts = starts.map(|b| b.max(size) - WARM);
    pivot_lanes(d, t, warm_starts, WARM, form, value, false, &mut state);
    let warmed = state;
    let mut state = PivotLanes::START;
    for k in 1..BLOCK_LANES {
        (state.inv[k], state.zt[k], state.zd[k]) = (warmed.inv[k], warmed.zt[k], warmed.zd[k]);
    }
    cancel.check()?;
    pivot_lanes(d, t, starts, size, form, value, true, &mut state);
    if (1..BLOCK_LANES).any(|k| warmed.chains(k) != state.chains(k - 1)) {
        return Ok(None);
    }
    // the samples past the last block, in turn after it: every lane over them, lane 0 from
    // the last block's end (the others' values are not used)
    let last = BLOCK_LANES - 1;
    let mut tail = PivotLanes::START;
    (tail.inv[0], tail.zt[0], tail.zd[0]) = (state.inv[last], state.zt[last], state.zd[last]);
    let rest = n - BLOCK_LANES * size;
    pivot_lanes(
        d,
        t,
        [BLOCK_LANES * size; BLOCK_LANES],
        rest,
        form,
        value,
        true,
        &mut tail,
    );
    let mut total = Pass {
        log_det: 0.0,
        ttv: 0.0,
        tdv: 0.0,
        ddv: 0.0,
        n,
    };
    let lanes = (0..BLOCK_LANES)
        .map(|k| (&state, k))
        .chain((rest > 0).then_some((&tail, 0)));
    for (s, k) in lanes {
        if s.ok[k] != 1.0 {
            return Ok(Some(None));
        }
        total.log_det += s.log2_det[k] * std::f64::consts::LN_2 + s.det[k].ln();
        total.ttv += s.ttv[k];
        total.tdv += s.tdv[k];
        total.ddv += s.ddv[k];
    }
    Ok(Some(Some(total)))
}

simd_dispatch! {
    /// `pass` at `LANES` values of `rho` at once (each lane's numbers exactly those of its
    /// own pass), on the widest vectors the CPU has.
    fn passes(blocks: &[Block<'_>], tbar: f64, rho: [f64; LANES], cancel: &Cancel) -> Result<[Option<Pass>; LANES]> = passes_generic
}

#[inline(always)]
fn passes_generic(
    blocks: &[Block<'_>],
    tbar: f64,
    rho: [f64; LANES],
    cancel: &Cancel,
) -> Result<[Option<Pass>; LANES]> {
    lanes_pass(blocks, tbar, rho, cancel, |d, _| d)
}

/// `L` passes side by side, one `rho` a lane.
#[inline(always)]
fn lanes_pass<const L: usize>(
    blocks: &[Block<'_>],
    tbar: f64,
    rho: [f64; L],
    cancel: &Cancel,
    value: impl Fn(f64, f64) -> f64,
) -> Result<[Option<Pass>; L]> {
    let off = rho.map(|r| -0.5 * r);
    let off2 = off.map(|o| o * o);
    let scale = rho.map(|r| (1.0 - r) / tbar);
    let (mut ttv, mut tdv, mut ddv) = ([0.0; L], [0.0; L], [0.0; L]);
    let mut log_det = [0.0; L];
    // 1 while every pivot of the lane was > 0 (a select, not a branch: the lanes stay one
    // vector)
    let mut ok = [1.0f64; L];
    let mut n = 0;
    for b in blocks {
        cancel.check()?;
        // The pivots p_i = diag_i - off^2 / p_(i-1) as ratios D_i / D_(i-1) of the leading
        // minors, D_i = diag_i D_(i-1) - off^2 D_(i-2): the minors' recursion has no
        // division in its latency chain (the pivots' had one a sample), and ln|V0| is
        // ln D_n, its exponent taken out every 32 samples. Multipliers l_i = off / p_(i-1).
        let (mut inv_prev, mut zt, mut zd) = ([0.0f64; L], [0.0f64; L], [0.0f64; L]);
        let (mut minor, mut minor_prev) = ([1.0f64; L], [0.0f64; L]);
        for (d32, t32) in b.d.chunks(32).zip(b.t.chunks(32)) {
            for (&d, &t) in d32.iter().zip(t32) {
                let d = value(d, t);
                for k in 0..L {
                    let l = off[k] * inv_prev[k];
                    let next = (scale[k] * t + rho[k]) * minor[k] - off2[k] * minor_prev[k];
                    // a minor <= 0 (or NaN) ends the lane: not positive definite
                    ok[k] = if next > 0.0 { ok[k] } else { 0.0 };
                    let inv = minor[k] / next;
                    zt[k] = t - l * zt[k];
                    zd[k] = d - l * zd[k];
                    ttv[k] += zt[k] * zt[k] * inv;
                    tdv[k] += zt[k] * zd[k] * inv;
                    ddv[k] += zd[k] * zd[k] * inv;
                    minor_prev[k] = minor[k];
                    minor[k] = next;
                    inv_prev[k] = inv;
                }
            }
            for k in 0..L {
                let e = exponent(minor[k]);
                log_det[k] += e as f64 * std::f64::consts::LN_2;
                minor[k] = ldexp(minor[k], -e);
                minor_prev[k] = ldexp(minor_prev[k], -e);
            }
            if ok.iter().all(|&x| x == 0.0) {
                return Ok([None; L]);
            }
        }
        for k in 0..L {
            log_det[k] += minor[k].ln();
        }
        n += b.d.len();
    }
    let mut out = [None; L];
    for k in 0..L {
        if ok[k] == 1.0 {
            out[k] = Some(Pass {
                log_det: log_det[k],
                ttv: ttv[k],
                tdv: tdv[k],
                ddv: ddv[k],
                n,
            });
        }
    }
    Ok(out)
}

fn rho_of(lambda: f64) -> f64 {
    if lambda == f64::NEG_INFINITY {
        1.0
    } else {
        -lambda.exp_m1()
    }
}

/// The restricted log likelihood at each `lambda`, `LANES` to a pass, the passes spread
/// over the threads (the same numbers on any number of them).
fn profile(blocks: &[Block<'_>], tbar: f64, lambdas: &[f64], cancel: &Cancel) -> Result<Vec<f64>> {
    let chunks = lambdas.len().div_ceil(LANES);
    let per: Vec<[Option<Pass>; LANES]> = crate::par::map(chunks, |c| {
        let mut rho = [1.0; LANES];
        for (k, r) in rho.iter_mut().enumerate() {
            // short last chunk: its spare lanes repeat the chunk's first value
            *r = rho_of(
                lambdas
                    .get(c * LANES + k)
                    .copied()
                    .unwrap_or(lambdas[c * LANES]),
            );
        }
        passes(blocks, tbar, rho, cancel)
    })
    .into_iter()
    .collect::<Result<_>>()?;
    Ok(per
        .iter()
        .flatten()
        .take(lambdas.len())
        .map(|p| p.map_or(f64::NEG_INFINITY, |p| p.loglik()))
        .collect())
}

/// Interior points of each step of the section search: one pass of `LANES`, so that the
/// bracket shrinks to 2 / 9 a step (the passes are bound by their divisions, which the two
/// vCPUs here do not run side by side: passes, not rounds, are the cost).
const SECTION_POINTS: usize = LANES;

/// Point spacing (in `lambda`) below which the section search ends on the vertex of the
/// parabola through its best point and their neighbours: the profile is smooth there, so
/// that the vertex is within about `h^2` of the maximum. From the grid's bracket of 5.5 the
/// fourth step's points are 6.7e-3 apart: 2 + 4 passes.
const PARABOLA_STEP: f64 = 7e-3;

/// The `rho` of the largest restricted likelihood: a grid in `lambda`, then a section
/// search between the best point's neighbours (`SECTION_POINTS` evenly spaced points a
/// step, the bracket kept around the best), finished on a parabola (`PARABOLA_STEP`).
fn search(blocks: &[Block<'_>], tbar: f64, lambda_max: f64, cancel: &Cancel) -> Result<f64> {
    let mut grid: Vec<f64> = vec![f64::NEG_INFINITY];
    let mut l = LAMBDA_MIN;
    while l < lambda_max {
        grid.push(l);
        l += LAMBDA_STEP;
    }
    grid.push(lambda_max);
    let values = profile(blocks, tbar, &grid, cancel)?;
    let best = values
        .iter()
        .enumerate()
        .fold(0, |b, (i, &v)| if v > values[b] { i } else { b });
    if !values[best].is_finite() {
        return Err(Error::invalid(
            "dtheta",
            "the noise likelihood could not be evaluated (interval times too uneven?)",
        ));
    }
    if best == 0 {
        // pure latch error beats every grid point: refine between it and the first one
        let (v_end, v_first) = (values[0], values[1]);
        return Ok(if v_end >= v_first {
            1.0
        } else {
            rho_of(grid[1])
        });
    }
    let (mut a, mut b) = (
        grid[best - 1].max(LAMBDA_MIN - LAMBDA_STEP),
        grid[(best + 1).min(grid.len() - 1)],
    );
    let (mut l_best, mut f_best) = (grid[best], values[best]);
    while (b - a).abs() >= 1e-5 {
        let h = (b - a) / (SECTION_POINTS + 1) as f64;
        let xs: Vec<f64> = (1..=SECTION_POINTS).map(|i| a + h * i as f64).collect();
        let fs = profile(blocks, tbar, &xs, cancel)?;
        let i = fs
            .iter()
            .enumerate()
            .fold(0, |b, (i, &v)| if v > fs[b] { i } else { b });
        if fs[i] > f_best {
            (l_best, f_best) = (xs[i], fs[i]);
            if h < PARABOLA_STEP && i > 0 && i + 1 < fs.len() {
                // the vertex of the parabola through the best point and its neighbours
                let (fl, fr) = (fs[i - 1], fs[i + 1]);
                let curvature = fl - 2.0 * fs[i] + fr;
                if curvature < 0.0 && fl.is_finite() && fr.is_finite() {
                    let shift = (0.5 * (fl - fr) / curvature).clamp(-1.0, 1.0);
                    return Ok(rho_of(xs[i] + h * shift));
                }
            }
        }
        // the best point seen and a step either side (a unimodal profile's maximum lies
        // between the best point's neighbours)
        (a, b) = ((l_best - h).max(a), (l_best + h).min(b));
    }
    Ok(rho_of(l_best))
}

/// Evenly spaced chunks of at most `FIT_SAMPLES` samples in all (the blocks themselves when
/// they are shorter).
fn fit_subset<'a>(blocks: &[Block<'a>]) -> Vec<Block<'a>> {
    let total: usize = blocks.iter().map(|b| b.d.len()).sum();
    if total <= FIT_SAMPLES {
        return blocks.to_vec();
    }
    let chunks: Vec<Block<'a>> = blocks
        .iter()
        .flat_map(|b| {
            b.d.chunks(FIT_CHUNK)
                .zip(b.t.chunks(FIT_CHUNK))
                .map(|(d, t)| Block { d, t })
        })
        .collect();
    let want = FIT_SAMPLES / FIT_CHUNK;
    (0..want)
        .map(|k| chunks[k * (chunks.len() - 1) / (want - 1)])
        .collect()
}

/// The LDL' factors of one block of `V = alpha A + beta B`: pivots and multipliers.
struct Factor {
    start: usize,
    piv: Vec<f64>,
    inv: Vec<f64>,
    l: Vec<f64>,
}

impl Factor {
    fn new(start: usize, a: &[f64], alpha: f64, beta: f64) -> Self {
        let off = -0.5 * beta;
        let mut piv = vec![0.0; a.len()];
        let mut l = vec![0.0; a.len()];
        for i in 0..a.len() {
            let diag = alpha * a[i] + beta;
            if i == 0 {
                piv[0] = diag;
            } else {
                l[i] = off / piv[i - 1];
                piv[i] = diag - l[i] * off;
            }
        }
        let inv = piv.iter().map(|p| 1.0 / p).collect();
        Factor { start, piv, inv, l }
    }

    /// `x = V^-1 b` in place over the block.
    fn solve(&self, x: &mut [f64]) {
        let len = x.len();
        for i in 1..len {
            x[i] -= self.l[i] * x[i - 1];
        }
        for (v, p) in x.iter_mut().zip(&self.inv) {
            *v *= p;
        }
        for i in (0..len.saturating_sub(1)).rev() {
            x[i] -= self.l[i + 1] * x[i + 1];
        }
    }
}

/// The inverse of the restricted Fisher information of `(alpha, beta)` over `blocks`, as
/// `[C_aa, C_ab, C_bb]`, or None where it is singular. In O(m) (docs/theory.md, "The noise
/// of one record"): `P V P = P` gives `tr(PAPB)` and `tr(PBPB)` from `x = tr(PAPA)`,
/// `y = tr(PA)` and `r = tr(PV) = m - 1`, so that
/// `C = 2 / (x r - y^2) [r - 2 alpha y + alpha^2 x, -beta (y - alpha x), beta^2 x]`, and `x`,
/// `y` come from the LDL' factors (`G = V^-1` is `G_ij = G_jj prod_{i<k<=j} (-l_k)`
/// above its diagonal). Where `x r - y^2` or the first entry cancel to below 1e-4 of their
/// terms (`beta` near 0: `A` nearly proportional to `V`), the exact O(m^2) sums instead.
fn inverse_information(blocks: &[Block<'_>], tbar: f64, alpha: f64, beta: f64) -> Option<[f64; 3]> {
    let fast = fast_traces(blocks, tbar, alpha, beta).and_then(|(x, y, r)| {
        let det = x * r - y * y;
        let first = r - 2.0 * alpha * y + alpha * alpha * x;
        let well =
            det > 1e-4 * x * r && first > 1e-4 * (r + 2.0 * (alpha * y).abs() + alpha * alpha * x);
        well.then(|| {
            [
                2.0 * first / det,
                -2.0 * beta * (y - alpha * x) / det,
                2.0 * beta * beta * x / det,
            ]
        })
    });
    let out = fast.or_else(|| {
        let [iaa, iab, ibb] = information(blocks, tbar, alpha, beta);
        let det = iaa * ibb - iab * iab;
        (det > 0.0 && det.is_finite()).then(|| [ibb / det, -iab / det, iaa / det])
    })?;
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// `(tr(PAPA), tr(PA), m - 1)` in O(m), `P = G - g g' / c`, `g = G t`, `c = t' g`; None
/// where a pivot is not positive.
fn fast_traces(blocks: &[Block<'_>], tbar: f64, alpha: f64, beta: f64) -> Option<(f64, f64, f64)> {
    let (mut gaga, mut ga, mut c, mut gag, mut gagag) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut m = 0;
    for b in blocks {
        let a: Vec<f64> = b.t.iter().map(|t| t / tbar).collect();
        let f = Factor::new(0, &a, alpha, beta);
        if f.piv.iter().any(|&p| p.is_nan() || p <= 0.0) {
            return None;
        }
        let len = a.len();
        // the diagonal of G, backwards: G_jj = 1 / D_j + l_{j+1}^2 G_{j+1,j+1}
        let mut diag = vec![0.0; len];
        let mut next = 0.0;
        for j in (0..len).rev() {
            let l_next = if j + 1 < len { f.l[j + 1] } else { 0.0 };
            next = f.inv[j] + l_next * l_next * next;
            diag[j] = next;
        }
        // tr(GAGA) = 2 sum_j a_j G_jj^2 S_j - sum_j a_j^2 G_jj^2, S_j = l_j^2 S_{j-1} + a_j
        let mut s_j = 0.0;
        for j in 0..len {
            s_j = f.l[j] * f.l[j] * s_j + a[j];
            let g2 = diag[j] * diag[j];
            gaga += 2.0 * a[j] * g2 * s_j - a[j] * a[j] * g2;
            ga += a[j] * diag[j];
        }
        let mut g = b.t.to_vec();
        f.solve(&mut g);
        let mut z: Vec<f64> = g.iter().zip(&a).map(|(g, a)| g * a).collect();
        c += g.iter().zip(b.t).map(|(g, t)| g * t).sum::<f64>();
        gag += z.iter().zip(&g).map(|(z, g)| z * g).sum::<f64>();
        let az = z.clone();
        f.solve(&mut z);
        gagag += az.iter().zip(&z).map(|(x, y)| x * y).sum::<f64>();
        m += len;
    }
    let x = gaga - 2.0 * gagag / c + gag * gag / (c * c);
    let y = ga - gag / c;
    Some((x, y, (m - 1) as f64))
}

/// The restricted Fisher information of `(alpha, beta)` in
/// `V = alpha A + beta B` (A = diag(tau / mean tau), B = D / 2), exactly over `blocks`
/// (at most `INFO_SAMPLES` samples), as `[I_aa, I_ab, I_bb]`. O(m^2) time and O(m) memory:
/// the rows of `P = G - (G t)(G t)' / (t' G t)` (G = V^-1, block-diagonal) are made one at
/// a time from a solve each and kept three at a time.
fn information(blocks: &[Block<'_>], tbar: f64, alpha: f64, beta: f64) -> [f64; 3] {
    let m: usize = blocks.iter().map(|b| b.d.len()).sum();
    let a: Vec<f64> = blocks
        .iter()
        .flat_map(|b| b.t.iter().map(|t| t / tbar))
        .collect();
    let t: Vec<f64> = blocks.iter().flat_map(|b| b.t.iter().copied()).collect();
    let mut factors = Vec::with_capacity(blocks.len());
    let mut block_of = Vec::with_capacity(m);
    let mut start = 0;
    for (k, b) in blocks.iter().enumerate() {
        let len = b.d.len();
        factors.push(Factor::new(start, &a[start..start + len], alpha, beta));
        block_of.extend(std::iter::repeat_n(k, len));
        start += len;
    }
    let mut gt = t.clone();
    for f in &factors {
        f.solve(&mut gt[f.start..f.start + f.piv.len()]);
    }
    let c: f64 = gt.iter().zip(&t).map(|(x, y)| x * y).sum();
    // B couples neighbours within a block only: half weights 0 across block edges
    let mut left = vec![0.5; m];
    let mut right = vec![0.5; m];
    for f in &factors {
        left[f.start] = 0.0;
        right[f.start + f.piv.len() - 1] = 0.0;
    }
    // padded row i of P (index j + 1 holds P_ij; 0 and m + 1 hold zeros)
    let row_of = |i: usize, out: &mut Vec<f64>| {
        out.iter_mut().for_each(|v| *v = 0.0);
        if i >= m {
            return;
        }
        let f = &factors[block_of[i]];
        let len = f.piv.len();
        let seg = &mut out[1 + f.start..1 + f.start + len];
        seg[i - f.start] = 1.0;
        f.solve(seg);
        let gi = gt[i] / c;
        for (v, &gj) in out[1..=m].iter_mut().zip(&gt) {
            *v -= gi * gj;
        }
    };
    let w = m + 2;
    let (mut up, mut row, mut down) = (vec![0.0; w], vec![0.0; w], vec![0.0; w]);
    row_of(0, &mut row);
    // P and B are symmetric, so (P B)' = B P: with (P B)_ij = P_ij - (P_{i,j-1} + P_{i,j+1}) / 2
    // and (B P)_ij = P_ij - (P_{i-1,j} + P_{i+1,j}) / 2, tr(PAPA) = sum P_ij^2 a_i a_j,
    // tr(PAPB) = sum P_ij a_j (BP)_ij and tr(PBPB) = sum (PB)_ij (BP)_ij, row by row
    let (mut iaa, mut iab, mut ibb) = (0.0, 0.0, 0.0);
    for i in 0..m {
        row_of(i + 1, &mut down);
        let (saa, sab, sbb) = row_sums(&up, &row, &down, &a, &left, &right, left[i], right[i]);
        iaa += saa * a[i];
        iab += sab;
        ibb += sbb;
        std::mem::swap(&mut up, &mut row);
        std::mem::swap(&mut row, &mut down);
    }
    [0.5 * iaa, 0.5 * iab, 0.5 * ibb]
}

simd_dispatch! {
    /// One row's terms of the information sums, in four lanes each.
    #[allow(clippy::too_many_arguments)]
    fn row_sums(up: &[f64], row: &[f64], down: &[f64], a: &[f64], left: &[f64], right: &[f64], cu: f64, cd: f64) -> (f64, f64, f64) = row_sums_generic
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn row_sums_generic(
    up: &[f64],
    row: &[f64],
    down: &[f64],
    a: &[f64],
    left: &[f64],
    right: &[f64],
    cu: f64,
    cd: f64,
) -> (f64, f64, f64) {
    let m = a.len();
    let (mut saa, mut sab, mut sbb) = ([0.0f64; 4], [0.0f64; 4], [0.0f64; 4]);
    let full = m / 4 * 4;
    let mut term = |j: usize, lane: usize| {
        let pij = row[j + 1];
        let pb = pij - left[j] * row[j] - right[j] * row[j + 2];
        let bp = pij - cu * up[j + 1] - cd * down[j + 1];
        saa[lane] += pij * pij * a[j];
        sab[lane] += pij * a[j] * bp;
        sbb[lane] += pb * bp;
    };
    for j0 in (0..full).step_by(4) {
        for lane in 0..4 {
            term(j0 + lane, lane);
        }
    }
    for j in full..m {
        term(j, 0);
    }
    (
        crate::lanes::total4(saa),
        crate::lanes::total4(sab),
        crate::lanes::total4(sbb),
    )
}

/// The first `INFO_SAMPLES` samples of `blocks`, in order.
fn info_subset<'a>(blocks: &[Block<'a>]) -> Vec<Block<'a>> {
    let mut left = INFO_SAMPLES;
    let mut out = Vec::new();
    for b in blocks {
        if left == 0 {
            break;
        }
        let k = b.d.len().min(left);
        out.push(Block {
            d: &b.d[..k],
            t: &b.t[..k],
        });
        left -= k;
    }
    out
}

/// The REML noise of a record made of the clean `segments` (half-open sample ranges) of
/// `dtheta`/`tau`, which share one rate. Fails on fewer than 3 samples in all, overlapping
/// or out-of-range segments, NaN/inf or `tau <= 0`, and on a record without noise.
pub fn record_noise(
    dtheta: &[f64],
    tau: &[f64],
    segments: &[(usize, usize)],
    cancel: &Cancel,
) -> Result<RecordNoise> {
    if tau.len() != dtheta.len() {
        return Err(Error::invalid(
            "tau",
            format!("has length {} but dtheta has {}", tau.len(), dtheta.len()),
        ));
    }
    let mut last = 0;
    for &(a, b) in segments {
        if a < last || b <= a || b > dtheta.len() {
            return Err(Error::invalid(
                "segments",
                "must be increasing, non-empty, disjoint ranges inside the record",
            ));
        }
        last = b;
    }
    let n: usize = segments.iter().map(|(a, b)| b - a).sum();
    if n < 3 {
        return Err(Error::invalid(
            "dtheta",
            format!(
                "{n} sample(s) cannot tell angle random walk from latch error (at least 3 are needed)"
            ),
        ));
    }
    // (tau's check and its largest value in one pass; the errors as the two passes gave)
    let (d_max, t_max) = match (
        finite_max_abs(dtheta),
        crate::error::check_positive_max("tau", tau),
    ) {
        (Some(d), Ok(t)) => (d, t),
        (None, _) => return Err(Error::invalid("dtheta", "contains NaN or inf")),
        _ if finite_max_abs(tau).is_none() => {
            return Err(Error::invalid("tau", "contains NaN or inf"))
        }
        _ => return Err(Error::invalid("tau", "must be > 0")),
    };
    // everything at unit scale (powers of two, exact): the forms below are sums of squares
    let (sa, sb) = (
        exponent(d_max).max(-1000),
        shift_for(t_max).max(exponent(t_max)),
    );
    // (read as it is when already at unit scale: no copy of the record's length to fault in)
    let t = crate::scale::scaled(tau, sb);
    // less the mean rate of the segments (the restricted likelihood does not change: `P tau
    // = 0`), so that `Q = d' P d` is not the small difference of two large sums (in a
    // record whose rate dwarfs its noise, their rounding made the profile jitter)
    // (a whole record: its scaling and its sums in the passes that read it, tau's least
    // value beside its sum; the same values as in passes of their own)
    // (a whole record at a scale in range is read as `x unit - level tau` where it is used:
    // its sums in the passes that read it, tau's least value beside its sum, and no
    // level-subtracted copy of its length; the same values as the copy's)
    let whole_record = segments == [(0, dtheta.len())];
    let unit = ldexp(1.0, -sa);
    let fused = whole_record && (-1000..=1000).contains(&-sa);
    let (copy, sum_d, sum_t, t_least) = if fused {
        let sum_d = crate::estimate::scaled_lane_sum(dtheta, unit);
        let (sum_t, least) = crate::estimate::lane_sum_min(&t);
        (None, sum_d, sum_t, Some(least))
    } else {
        let d = scale_all(dtheta, -sa);
        let (sum_d, sum_t) = segments.iter().fold((0.0, 0.0), |(sd, st), &(a, b)| {
            (sd + lane_sum(&d[a..b]), st + lane_sum(&t[a..b]))
        });
        (Some(d), sum_d, sum_t, None)
    };
    let level = sum_d / sum_t;
    let level_value = |x: f64, ts: f64| x * unit - level * ts;
    let copy = copy.map(|mut d| {
        d.iter_mut()
            .zip(t.iter())
            .for_each(|(v, &ts)| *v -= level * ts);
        d
    });
    let source: &[f64] = copy.as_deref().unwrap_or(dtheta);
    let blocks: Vec<Block<'_>> = segments
        .iter()
        .map(|&(a, b)| Block {
            d: &source[a..b],
            t: &t[a..b],
        })
        .collect();
    let tbar = sum_t / n as f64;
    // (dividing by tbar > 0 keeps the order: the least ratio is the least value's)
    let a_min = t_least.unwrap_or_else(|| {
        blocks
            .iter()
            .map(|b| crate::lanes::min_of(b.t))
            .fold(f64::INFINITY, f64::min)
    }) / tbar;
    // rho below 0 down to diagonal dominance, (1 + |rho|) a_min > 2 |rho|
    let lambda_max = (0.999 * a_min / (2.0 - a_min.min(1.999))).ln_1p();
    let fit = fit_subset(&blocks);
    // (the fused record's subset made level-subtracted, as the copy's would be)
    let fit_values: Vec<Vec<f64>> = if fused {
        fit.iter()
            .map(|b| {
                b.d.iter()
                    .zip(b.t)
                    .map(|(&x, &ts)| level_value(x, ts))
                    .collect()
            })
            .collect()
    } else {
        Vec::new()
    };
    let fit: Vec<Block<'_>> = if fused {
        fit.iter()
            .zip(&fit_values)
            .map(|(b, d)| Block { d, t: b.t })
            .collect()
    } else {
        fit
    };
    let rho = search(&fit, tbar, lambda_max, cancel)?;
    // (the copy already less its level: read as it is)
    let whole = whole_pass(
        &blocks,
        tbar,
        rho,
        cancel,
        if fused { (unit, level) } else { (1.0, 0.0) },
    )?;
    let whole = whole.ok_or_else(|| {
        Error::invalid("dtheta", "the fitted noise model is not positive definite")
    })?;
    let dof = n - 1;
    let q = whole.q();
    // against `d' V0^-1 d` of the increments before the mean rate came off
    let ddv_raw = whole.ddv + level * (2.0 * whole.tdv + level * whole.ttv);
    if q.is_nan() || q <= 1e-26 * ddv_raw {
        return Err(Error::invalid(
            "dtheta",
            "the record has no noise: its increments are exactly proportional to tau, so no \
             uncertainty can be estimated from it",
        ));
    }
    let s = q / dof as f64;
    let (alpha, beta) = (s * (1.0 - rho), s * rho);
    let info_blocks = info_subset(&fit);
    let m: usize = info_blocks.iter().map(|b| b.d.len()).sum();
    // the information grows with the residual degrees of freedom, its inverse shrinks
    let grow = dof as f64 / (m - 1) as f64;
    let inverse = inverse_information(&info_blocks, tbar, alpha, beta);
    // unit-scale sigma_r2 = alpha / tbar (time unit 2^sb), sigma_q2 = beta / 2; angle 2^sa
    let (er, eq) = (2 * sa - sb, 2 * sa);
    let sigma_r2 = ldexp(alpha / tbar, er);
    let sigma_q2 = ldexp(beta / 2.0, eq);
    let cov = if let Some([caa, cab, cbb]) = inverse {
        let (caa, cab, cbb) = (caa / grow, cab / grow, cbb / grow);
        let c = [
            ldexp(caa / (tbar * tbar), 2 * er),
            ldexp(cab / (2.0 * tbar), er + eq),
            ldexp(cab / (2.0 * tbar), er + eq),
            ldexp(cbb / 4.0, 2 * eq),
        ];
        c.iter().all(|v| v.is_finite()).then_some(c)
    } else {
        None
    };
    if !(sigma_r2.is_finite() && sigma_q2.is_finite()) {
        return Err(Error::invalid(
            "dtheta",
            "the noise of the record (rate^2 x time, angle^2) overflows the float range",
        ));
    }
    Ok(RecordNoise {
        sigma_r2,
        sigma_q2,
        cov,
        dof,
        fit_samples: fit.iter().map(|b| b.d.len()).sum(),
        rate: ldexp(level + whole.tdv / whole.ttv, sa - sb),
        rho,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `ln|V0|`, `t'V0^-1 t`, `t'V0^-1 d`, `d'V0^-1 d` by dense Cholesky.
    fn dense(d: &[f64], t: &[f64], tbar: f64, rho: f64) -> (f64, f64, f64, f64) {
        let n = d.len();
        let mut v = vec![0.0; n * n];
        for i in 0..n {
            v[i * n + i] = (1.0 - rho) * t[i] / tbar + rho;
            if i + 1 < n {
                v[i * n + i + 1] = -rho / 2.0;
                v[(i + 1) * n + i] = -rho / 2.0;
            }
        }
        let mut l = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..=i {
                let s: f64 =
                    v[i * n + j] - (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum::<f64>();
                l[i * n + j] = if i == j { s.sqrt() } else { s / l[j * n + j] };
            }
        }
        let solve = |b: &[f64]| {
            let mut z = vec![0.0; n];
            for i in 0..n {
                z[i] = (b[i] - (0..i).map(|k| l[i * n + k] * z[k]).sum::<f64>()) / l[i * n + i];
            }
            z
        };
        let (zt, zd) = (solve(t), solve(d));
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let ld = 2.0 * (0..n).map(|i| l[i * n + i].ln()).sum::<f64>();
        (ld, dot(&zt, &zt), dot(&zt, &zd), dot(&zd, &zd))
    }

    #[test]
    fn the_pass_equals_dense_algebra() {
        let n = 77;
        let t: Vec<f64> = (0..n).map(|i| [2.4, 2.55, 2.4, 2.55][i % 4]).collect();
        let d: Vec<f64> = (0..n)
            .map(|i| 7.0 * t[i] + ((i * 7919) % 101) as f64 * 0.01)
            .collect();
        let tbar = t.iter().sum::<f64>() / n as f64;
        for rho in [-0.5, 0.0, 0.3, 0.99, 1.0] {
            let p = pass(&[Block { d: &d, t: &t }], tbar, rho, &Cancel::new())
                .unwrap()
                .unwrap();
            let (ld, ttv, tdv, ddv) = dense(&d, &t, tbar, rho);
            for (a, b) in [(p.log_det, ld), (p.ttv, ttv), (p.tdv, tdv), (p.ddv, ddv)] {
                assert!(
                    (a - b).abs() <= 1e-10 * b.abs().max(1.0),
                    "rho {rho}: {a} vs {b}"
                );
            }
        }
    }

    /// A record of `n` increments of the paper's interval pattern: a rate, angle random walk
    /// and latch error in the ratio `rho` (uniform stand-ins for normals: the pass is algebra).
    fn record(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
        let mut u = uniforms(seed);
        let t: Vec<f64> = (0..n).map(|i| [2.4, 2.55, 2.4, 2.55][i % 4]).collect();
        let latch: Vec<f64> = (0..=n).map(|_| u()).collect();
        let d = (0..n)
            .map(|i| 7.1 * t[i] + 0.3 * t[i].sqrt() * u() + 0.2 * (latch[i + 1] - latch[i]))
            .collect();
        (d, t)
    }

    /// The pivots' form in turn over the whole record, its sums taken in `blocks_of`'s
    /// blocks (the last with the samples past it) and added in order: what `pass_in_blocks`
    /// must give bit for bit when its warmed starts meet.
    fn pivots_in_turn(d: &[f64], t: &[f64], tbar: f64, rho: f64, value: (f64, f64)) -> Pass {
        let (off, scale) = (-0.5 * rho, (1.0 - rho) / tbar);
        let (size, _) = blocks_of(d.len());
        let (mut inv, mut zt, mut zd) = (0.0f64, 0.0f64, 0.0f64);
        let mut sums = vec![[0.0f64; 3]; BLOCK_LANES + 1];
        let mut log_det = 0.0;
        for i in 0..d.len() {
            let x = d[i] * value.0 - value.1 * t[i];
            let l = off * inv;
            let pivot = (scale * t[i] + rho) - off * off * inv;
            inv = 1.0 / pivot;
            zt = t[i] - l * zt;
            zd = x - l * zd;
            let s = &mut sums[(i / size).min(BLOCK_LANES)];
            s[0] += zt * zt * inv;
            s[1] += zt * zd * inv;
            s[2] += zd * zd * inv;
            log_det += pivot.ln();
        }
        let total = sums
            .iter()
            .fold([0.0; 3], |a, s| [a[0] + s[0], a[1] + s[1], a[2] + s[2]]);
        Pass {
            log_det,
            ttv: total[0],
            tdv: total[1],
            ddv: total[2],
            n: d.len(),
        }
    }

    /// Long records in blocks side by side: the pivots' form in turn bit for bit (its sums
    /// block by block), the minors' form in turn to rounding, at noises from nearly pure
    /// random walk to mostly latch error, read as they are or less a level; pure latch
    /// error (whose warmed starts cannot meet) left to the pass in turn.
    #[test]
    fn blocks_side_by_side_are_the_pivots_in_turn() {
        for (n, seed) in [(BLOCKED_MIN, 1u64), (70_001, 2), (200_003, 3)] {
            let (d, t) = record(n, seed);
            let tbar = t.iter().sum::<f64>() / n as f64;
            let block = Block { d: &d, t: &t };
            for rho in [-0.3, 0.05, 0.5, 0.9] {
                for value in [(1.0, 0.0), (0.25, 7.1 * 0.25)] {
                    let got = pass_in_blocks(&block, tbar, rho, &Cancel::new(), value)
                        .unwrap()
                        .expect("the warmed starts meet")
                        .expect("positive definite");
                    let want = pivots_in_turn(&d, &t, tbar, rho, value);
                    let bits = |p: &Pass| [p.ttv, p.tdv, p.ddv].map(f64::to_bits);
                    assert_eq!(bits(&got), bits(&want), "n {n} rho {rho}");
                    assert!(
                        (got.log_det - want.log_det).abs() <= 1e-9 * want.log_det.abs().max(1.0)
                    );
                    let minors = pass_of(&[block], tbar, rho, &Cancel::new(), value)
                        .unwrap()
                        .unwrap();
                    for (a, b) in [
                        (got.ttv, minors.ttv),
                        (got.tdv, minors.tdv),
                        (got.ddv, minors.ddv),
                    ] {
                        assert!(
                            (a - b).abs() <= 1e-11 * b.abs(),
                            "n {n} rho {rho}: {a} vs {b}"
                        );
                    }
                    let whole = whole_pass(&[block], tbar, rho, &Cancel::new(), value)
                        .unwrap()
                        .unwrap();
                    assert_eq!(bits(&whole), bits(&got));
                }
            }
            // latch error alone: the blocks do not meet, and the whole pass is made in turn
            assert!(
                pass_in_blocks(&block, tbar, 1.0, &Cancel::new(), (1.0, 0.0))
                    .unwrap()
                    .is_none()
            );
            let whole = whole_pass(&[block], tbar, 1.0, &Cancel::new(), (1.0, 0.0))
                .unwrap()
                .unwrap();
            let turn = pass(&[block], tbar, 1.0, &Cancel::new()).unwrap().unwrap();
            assert_eq!(whole.ddv.to_bits(), turn.ddv.to_bits());
        }
    }

    /// A fixed pseudo-random stream of uniforms on [-1/2, 1/2) (a 64-bit LCG's top bits).
    fn uniforms(seed: u64) -> impl FnMut() -> f64 {
        let mut state = seed;
        move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        }
    }

    /// The search (ended on a parabola) lands on the profile's maximum: no `lambda` within
    /// 2e-3 of it, in steps of 1e-5, is more likely by more than a miss of 2e-5 would lose
    /// (`|curvature| (2e-5)^2 / 2`); the best grid point alone fails this.
    #[test]
    fn the_search_ends_at_the_profiles_maximum() {
        let mut u = uniforms(99);
        for (n, white, latch) in [(400, 0.01, 0.02), (3000, 0.03, 0.005), (20000, 0.01, 0.01)] {
            let t: Vec<f64> = (0..n).map(|i| [2.4, 2.55][i % 2]).collect();
            let q: Vec<f64> = (0..=n).map(|_| latch * u()).collect();
            let d: Vec<f64> = (0..n)
                .map(|i| white * u() * t[i].sqrt() + q[i + 1] - q[i])
                .collect();
            let blocks = [Block { d: &d, t: &t }];
            let tbar = t.iter().sum::<f64>() / n as f64;
            let c = Cancel::new();
            let rho = search(&blocks, tbar, 0.5, &c).unwrap();
            let lambda = (1.0 - rho).ln();
            let around: Vec<f64> = (-200..=200).map(|k| lambda + 1e-5 * k as f64).collect();
            let f = profile(&blocks, tbar, &around, &c).unwrap();
            let at = f[200];
            let curvature = (f[0] - 2.0 * at + f[400]) / (2e-3f64).powi(2);
            let best = f.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            assert!(curvature < 0.0, "{n}: not a maximum");
            // a maximum missed by dl loses |curvature| dl^2 / 2: within 2e-5 of it
            assert!(
                best - at <= -curvature * 2e-10,
                "{n}: {at} vs {best} ({curvature})"
            );
        }
    }

    /// A rate that dwarfs the noise changes neither the noise nor anything but the rate (the
    /// pass runs on the increments less their mean rate; before, the rounding of the large
    /// sums moved sigma_r2 by 0.3 % in the paper's record).
    #[test]
    fn a_large_rate_leaves_the_noise_unchanged() {
        let n = 6000;
        let t: Vec<f64> = (0..n).map(|i| [2.4, 2.55][i % 2]).collect();
        // a fixed pseudo-random walk: white rate noise and latch errors that telescope
        let mut u = uniforms(12345);
        let latch: Vec<f64> = (0..=n).map(|_| 0.02 * u()).collect();
        let e: Vec<f64> = (0..n)
            .map(|i| 0.01 * u() * t[i].sqrt() + latch[i + 1] - latch[i])
            .collect();
        let c = Cancel::new();
        let fit = |rate: f64| {
            let d: Vec<f64> = e.iter().zip(&t).map(|(e, t)| rate * t + e).collect();
            record_noise(&d, &t, &[(0, n)], &c).unwrap()
        };
        let (small, large) = (fit(0.0), fit(1e4));
        for (a, b) in [
            (small.sigma_r2, large.sigma_r2),
            (small.sigma_q2, large.sigma_q2),
        ] {
            assert!((a - b).abs() <= 1e-6 * a.abs(), "{a} vs {b}");
        }
        assert!(
            (large.rate - 1e4 - small.rate).abs() <= 1e-9,
            "{}",
            large.rate
        );
    }

    #[test]
    fn bad_input_is_refused() {
        let d = vec![1.0; 10];
        let t = vec![1.0; 10];
        let c = Cancel::new();
        assert_eq!(
            record_noise(&d[..2], &t[..2], &[(0, 2)], &c)
                .unwrap_err()
                .arg(),
            "dtheta"
        );
        assert_eq!(
            record_noise(&d, &t, &[(5, 3)], &c).unwrap_err().arg(),
            "segments"
        );
        assert_eq!(
            record_noise(&d, &t, &[(0, 11)], &c).unwrap_err().arg(),
            "segments"
        );
        // noise-free: exactly proportional to tau
        assert_eq!(
            record_noise(&d, &t, &[(0, 10)], &c).unwrap_err().arg(),
            "dtheta"
        );
    }

    #[test]
    fn the_fast_inverse_information_equals_the_exact_one() {
        let t: Vec<f64> = (0..300)
            .map(|i| [2.4, 2.55, 2.4, 2.55][i % 4] * (1.0 + 0.01 * ((i * 7) % 5) as f64))
            .collect();
        let d = vec![0.0; t.len()];
        let tbar = t.iter().sum::<f64>() / t.len() as f64;
        let one = [Block { d: &d, t: &t }];
        let two = [
            Block {
                d: &d[..120],
                t: &t[..120],
            },
            Block {
                d: &d[121..],
                t: &t[121..],
            },
        ];
        for blocks in [&one[..], &two[..]] {
            for rho in [1.0, 0.999, 0.98, 0.7, 0.5, 0.2, 0.05, 0.01, -0.1] {
                let (alpha, beta) = (1.3 * (1.0 - rho), 1.3 * rho);
                let (x, y, r) = fast_traces(blocks, tbar, alpha, beta).unwrap();
                let fast = [
                    2.0 * (r - 2.0 * alpha * y + alpha * alpha * x) / (x * r - y * y),
                    -2.0 * beta * (y - alpha * x) / (x * r - y * y),
                    2.0 * beta * beta * x / (x * r - y * y),
                ];
                let [iaa, iab, ibb] = information(blocks, tbar, alpha, beta);
                let det = iaa * ibb - iab * iab;
                let exact = [ibb / det, -iab / det, iaa / det];
                for (f, e) in fast.iter().zip(&exact) {
                    let scale = (exact[0] * exact[2]).sqrt();
                    assert!(
                        (f - e).abs() <= 1e-8 * scale,
                        "rho {rho}: {fast:?} vs {exact:?}"
                    );
                }
                let got = inverse_information(blocks, tbar, alpha, beta).unwrap();
                for (g, e) in got.iter().zip(&exact) {
                    assert!(
                        (g - e).abs() <= 1e-8 * (exact[0] * exact[2]).sqrt(),
                        "rho {rho}"
                    );
                }
            }
        }
        // beta 0: A proportional to V, the fast sums cancel; the exact ones are used
        let got = inverse_information(&one, tbar, 1.0, 0.0).unwrap();
        let [iaa, iab, ibb] = information(&one, tbar, 1.0, 0.0);
        let det = iaa * ibb - iab * iab;
        assert_eq!(got, [ibb / det, -iab / det, iaa / det]);
    }
}
