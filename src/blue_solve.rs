//! The BLUE's tridiagonal solve `Sigma w = tau`, `Sigma = r diag(tau) + q D` at unit scale
//! (docs/theory.md, "Estimators"): a forward elimination, then a back substitution, each a
//! chain of dependent operations a sample.
//!
//! In turn, the pivots are ratios of leading minors (no division in the chain). Long
//! records are cut into `LANES` blocks solved side by side in the pivots' own form,
//! `u_i = r t_i + 2 q - q^2 / u_(i-1)`: each block's chains start `WARM` samples early from
//! a fresh start, and a recursion that contracts (the pivots' by `(q / u)^2` a sample, the
//! back substitution's by `q / u`, for any noise with some random walk) forgets its start,
//! so that it meets the state the block before leaves. The blocks are kept when every one
//! meets it bit for bit: then every value is the one the pivots' form makes in turn. Else
//! (latch error alone, whose pivots converge only as `1 + 1 / i`) the record is solved in
//! turn. Either way the weights depend on the record alone.

use crate::error::{Cancel, Result};
use crate::scale::{exponent, ldexp};

/// Samples between two polls of the cancel flag (an interrupted analysis stops within one).
const POLL: usize = 1 << 16;

/// Blocks solved side by side (two vectors of four).
pub(crate) const LANES: usize = 8;
/// Samples a block's chains run before (the back substitution's: after) its block.
pub(crate) const WARM: usize = 2048;
/// Records shorter than this are solved in turn (blocks of at least `4 WARM`).
pub const BLOCKED_MIN: usize = 4 * WARM * LANES;

/// The forward elimination after a sample: the last two leading minors (by a common power
/// of two) and the last `y`.
#[derive(Clone, Copy, Debug)]
struct Forward {
    minor: f64,
    minor_prev: f64,
    prev: f64,
}

impl Forward {
    /// Before the first sample.
    const START: Forward = Forward {
        minor: 1.0,
        minor_prev: 0.0,
        prev: 0.0,
    };

    /// The sample of unit-scale interval `t`: its `y` and inverse pivot. The pivots
    /// `u_i = r t_i + 2 q - q^2 / u_(i-1)` as ratios `D_i / D_(i-1)` of the leading minors
    /// `D_i = (r t_i + 2 q) D_(i-1) - q^2 D_(i-2)`: no division in the chain;
    /// `y_i = (t_i + q y_(i-1)) / u_i`.
    #[inline(always)]
    fn step(&mut self, t: f64, (r, q, q2): (f64, f64, f64)) -> (f64, f64) {
        let next = (r * t + 2.0 * q) * self.minor - q2 * self.minor_prev;
        let inv = self.minor / next;
        self.prev = (t + q * self.prev) * inv;
        self.minor_prev = self.minor;
        self.minor = next;
        (self.prev, inv)
    }

    /// The minors by a power of two (after every 8th sample: pivots of 1e-30 stay inside
    /// the float range).
    #[inline(always)]
    fn rescale(&mut self) {
        let e = exponent(self.minor);
        self.minor = ldexp(self.minor, -e);
        self.minor_prev = ldexp(self.minor_prev, -e);
    }
}

/// The weights' largest magnitude, least value and whether all are finite.
#[derive(Clone, Copy)]
struct Extremes {
    top: f64,
    least: f64,
    finite: bool,
}

impl Extremes {
    const NONE: Extremes = Extremes {
        top: 0.0,
        least: f64::INFINITY,
        finite: true,
    };

    #[inline(always)]
    fn add(&mut self, v: f64) {
        self.top = self.top.max(v.abs());
        self.least = self.least.min(v);
        self.finite &= v.is_finite();
    }

    fn join(self, o: Extremes) -> Extremes {
        Extremes {
            top: self.top.max(o.top),
            least: self.least.min(o.least),
            finite: self.finite && o.finite,
        }
    }
}

/// Where the forward elimination writes a value: a float, or one not yet written.
trait Slot {
    fn put(&mut self, v: f64);
}

impl Slot for f64 {
    #[inline(always)]
    fn put(&mut self, v: f64) {
        *self = v;
    }
}

impl Slot for std::mem::MaybeUninit<f64> {
    #[inline(always)]
    fn put(&mut self, v: f64) {
        self.write(v);
    }
}

/// `solve`'s weights, their largest magnitude and least value (None where one is not
/// finite), and whether the blocks were kept.
pub type Solved = (Vec<f64>, Option<(f64, f64)>, bool);

/// The weights `w` of `Sigma w = tau` (`tau` by `2^-tau_exp` as it is read, `r`, `q` the
/// unit-scale noise) and, when all are finite, their largest magnitude and least value.
/// `blocked`: whether a long record may be cut in blocks; the last value tells whether it
/// was. `cancel` is polled every `POLL` samples of each pass (then `Err(Interrupted)`).
pub fn solve(
    tau: &[f64],
    tau_exp: i32,
    r: f64,
    q: f64,
    blocked: bool,
    cancel: &Cancel,
) -> Result<Solved> {
    let n = tau.len();
    let coef = (r, q, q * q);
    let unit = |t: f64| ldexp(t, -tau_exp);
    // y and the inverse pivots in one buffer, y first (16 bytes a sample), not zeroed first:
    // the forward pass writes every value. (One block of 16 bytes a sample rather than two of
    // 8: glibc then keeps a long record's freed blocks in its threads' heaps instead of
    // returning them to the system at each call, since it trims a heap only when more than
    // twice the largest block it has unmapped is free at its top; two blocks freed together
    // were just that much, and every analysis of 1.2e6 samples faulted 12-22 MB in anew.)
    let mut buf: Vec<f64> = Vec::with_capacity(2 * n);
    // (in blocks only where the scaling is one exact product, as `ldexp` makes it)
    let in_blocks = blocked && n >= BLOCKED_MIN && (-1000..=1000).contains(&tau_exp);
    let f = ldexp(1.0, -tau_exp);
    let (y_out, inv_out) = buf.spare_capacity_mut()[..2 * n].split_at_mut(n);
    let met = in_blocks && forward_blocks(tau, f, coef, y_out, inv_out, cancel)?;
    if !met {
        forward_in_turn(tau, unit, coef, y_out, inv_out, cancel)?;
    }
    // SAFETY: the forward elimination above wrote each of the 2n values.
    unsafe { buf.set_len(2 * n) };
    let (y, inv) = buf.split_at_mut(n);
    let in_lanes = if met {
        back_blocks(q, y, inv, cancel)?
    } else {
        None
    };
    let kept = in_lanes.is_some();
    let extremes = match in_lanes {
        Some(e) => e,
        None => {
            if met {
                // the back substitution's blocks missed: the whole solve in turn (w was over y)
                forward_in_turn(tau, unit, coef, y, inv, cancel)?;
            }
            let mut e = Extremes::NONE;
            e.add(y[n - 1]);
            back_in_turn(q, 0..n - 1, y[n - 1], y, inv, &mut e, cancel)?;
            e
        }
    };
    // the weights: y's half (the buffer's other half stays allocated with it)
    buf.truncate(n);
    let y = buf;
    let extremes = extremes.finite.then_some((extremes.top, extremes.least));
    Ok((y, extremes, kept))
}

/// The forward elimination of the whole record in the minors' form, `y` and the inverse
/// pivots written.
fn forward_in_turn<S: Slot>(
    tau: &[f64],
    unit: impl Fn(f64) -> f64,
    coef: (f64, f64, f64),
    y: &mut [S],
    inv: &mut [S],
    cancel: &Cancel,
) -> Result<()> {
    let mut state = Forward::START;
    for (i, ((&t, yi), ii)) in tau.iter().zip(y.iter_mut()).zip(inv.iter_mut()).enumerate() {
        if i % POLL == 0 {
            cancel.check()?;
        }
        let (yv, iv) = state.step(unit(t), coef);
        yi.put(yv);
        ii.put(iv);
        if i % 8 == 7 {
            state.rescale();
        }
    }
    Ok(())
}

/// The back substitution `w_i = y_i + q w_(i+1) / u_i` over `range` (downwards), `above`
/// the weight just past it; `w` over `y` in place.
fn back_in_turn(
    q: f64,
    range: std::ops::Range<usize>,
    mut above: f64,
    y: &mut [f64],
    inv: &[f64],
    e: &mut Extremes,
    cancel: &Cancel,
) -> Result<()> {
    let (lo, hi) = (range.start, range.end);
    for (j, (w, &ii)) in y[lo..hi].iter_mut().zip(&inv[lo..hi]).rev().enumerate() {
        if j % POLL == 0 {
            cancel.check()?;
        }
        above = back_step(*w, ii, q, above);
        *w = above;
        e.add(above);
    }
    Ok(())
}

/// One sample of the pivots' form from `(1 / u_(i-1), y_(i-1))`: its `y` and `1 / u_i`.
#[inline(always)]
fn pivot_step(state: &mut (f64, f64), t: f64, (r, q, q2): (f64, f64, f64)) -> (f64, f64) {
    let inv = 1.0 / ((r * t + 2.0 * q) - q2 * state.0);
    let y = (t + q * state.1) * inv;
    *state = (inv, y);
    (y, inv)
}

/// One back substitution step: `w_i = y_i + q w_(i+1) / u_i`.
#[inline(always)]
fn back_step(y: f64, inv: f64, q: f64, above: f64) -> f64 {
    y + q * inv * above
}

fn same(a: (f64, f64), b: (f64, f64)) -> bool {
    a.0.to_bits() == b.0.to_bits() && a.1.to_bits() == b.1.to_bits()
}

/// The lanes' states of the pivots' form: inverse pivots and `y`.
type States = ([f64; LANES], [f64; LANES]);

/// The forward elimination in the pivots' form of `LANES` lanes side by side, lane `k`
/// over `tau[starts[k] + j]` for j in 0..count (by `unit`), from `state`; with `out`, each
/// sample's `y` and inverse pivot written at its position. `vector`: in AVX registers
/// where the CPU has them (the same values), else lane by lane in turn.
#[allow(clippy::too_many_arguments)] // the lanes' places, their states and outputs
fn forward_lanes<S: Slot>(
    tau: &[f64],
    starts: [usize; LANES],
    count: usize,
    unit: f64,
    coef: (f64, f64, f64),
    state: &mut States,
    mut out: Option<(&mut [S], &mut [S])>,
    vector: bool,
) {
    #[cfg(target_arch = "x86_64")]
    if avx::wanted(vector) {
        // SAFETY: `wanted` checked that the CPU supports AVX2.
        return unsafe { avx::forward(tau, starts, count, unit, coef, state, out) };
    }
    for j in 0..count {
        for k in 0..LANES {
            let mut s = (state.0[k], state.1[k]);
            let (y, inv) = pivot_step(&mut s, tau[starts[k] + j] * unit, coef);
            (state.0[k], state.1[k]) = s;
            if let Some((ys, invs)) = out.as_mut() {
                ys[starts[k] + j].put(y);
                invs[starts[k] + j].put(inv);
            }
        }
    }
}

/// The back substitution of `LANES` lanes side by side, lane `k` down from `tops[k] - 1`
/// for `count` samples from the weight `above[k]` just past it, `w` over `y`; each lane's
/// extremes into `ext`. `vector` as for `forward_lanes`.
#[allow(clippy::too_many_arguments)] // the lanes' places, their states and outputs
fn back_lanes(
    y: &mut [f64],
    inv: &[f64],
    tops: [usize; LANES],
    count: usize,
    q: f64,
    above: &mut [f64; LANES],
    ext: &mut [Extremes; LANES],
    vector: bool,
) {
    #[cfg(target_arch = "x86_64")]
    if avx::wanted(vector) {
        // SAFETY: `wanted` checked that the CPU supports AVX2.
        return unsafe { avx::back(y, inv, tops, count, q, above, ext) };
    }
    for j in 0..count {
        for ((w, e), &top) in above.iter_mut().zip(ext.iter_mut()).zip(&tops) {
            let i = top - 1 - j;
            *w = back_step(y[i], inv[i], q, *w);
            e.add(*w);
            y[i] = *w;
        }
    }
}

/// `forward_lanes` and `back_lanes` in AVX registers, four lanes to a register: lane by
/// lane the same operations in the same order (the same values as `pivot_step` and
/// `back_step`).
#[cfg(target_arch = "x86_64")]
mod avx {
    use super::{Extremes, Slot, States, LANES};
    use std::arch::x86_64::*;

    /// Registers of four lanes (the arrays below are written for two).
    const REGS: usize = 2;
    const _: () = assert!(LANES == 4 * REGS);

    /// Whether to take these kernels: asked for, and the CPU has AVX2.
    pub(super) fn wanted(vector: bool) -> bool {
        vector && std::arch::is_x86_feature_detected!("avx2")
    }

    #[target_feature(enable = "avx2")]
    fn load(v: &[f64; LANES], h: usize) -> __m256d {
        _mm256_set_pd(v[4 * h + 3], v[4 * h + 2], v[4 * h + 1], v[4 * h])
    }

    #[target_feature(enable = "avx2")]
    fn store(r: __m256d) -> [f64; 4] {
        let mut out = [0.0; 4];
        // SAFETY: `out` holds the four doubles written.
        unsafe { _mm256_storeu_pd(out.as_mut_ptr(), r) };
        out
    }

    #[target_feature(enable = "avx2")]
    pub(super) fn forward<S: Slot>(
        tau: &[f64],
        starts: [usize; LANES],
        count: usize,
        unit: f64,
        (r, q, q2): (f64, f64, f64),
        state: &mut States,
        mut out: Option<(&mut [S], &mut [S])>,
    ) {
        let (rv, qv, q2v, two_q, one, unit_v) = (
            _mm256_set1_pd(r),
            _mm256_set1_pd(q),
            _mm256_set1_pd(q2),
            _mm256_set1_pd(2.0 * q),
            _mm256_set1_pd(1.0),
            _mm256_set1_pd(unit),
        );
        let mut ip = [load(&state.0, 0), load(&state.0, 1)];
        let mut pv = [load(&state.1, 0), load(&state.1, 1)];
        for j in 0..count {
            for h in 0..REGS {
                let at = |l: usize| tau[starts[4 * h + l] + j];
                let t = _mm256_mul_pd(_mm256_set_pd(at(3), at(2), at(1), at(0)), unit_v);
                // 1 / ((r t + 2 q) - q^2 ip), then (t + q y) / u
                let u = _mm256_sub_pd(
                    _mm256_add_pd(_mm256_mul_pd(rv, t), two_q),
                    _mm256_mul_pd(q2v, ip[h]),
                );
                ip[h] = _mm256_div_pd(one, u);
                pv[h] = _mm256_mul_pd(_mm256_add_pd(t, _mm256_mul_pd(qv, pv[h])), ip[h]);
                if let Some((ys, invs)) = out.as_mut() {
                    let (yv, iv) = (store(pv[h]), store(ip[h]));
                    for l in 0..4 {
                        let i = starts[4 * h + l] + j;
                        ys[i].put(yv[l]);
                        invs[i].put(iv[l]);
                    }
                }
            }
        }
        for h in 0..REGS {
            let (a, b) = (store(ip[h]), store(pv[h]));
            state.0[4 * h..4 * h + 4].copy_from_slice(&a);
            state.1[4 * h..4 * h + 4].copy_from_slice(&b);
        }
    }

    #[target_feature(enable = "avx2")]
    pub(super) fn back(
        y: &mut [f64],
        inv: &[f64],
        tops: [usize; LANES],
        count: usize,
        q: f64,
        above: &mut [f64; LANES],
        ext: &mut [Extremes; LANES],
    ) {
        let qv = _mm256_set1_pd(q);
        let sign = _mm256_set1_pd(-0.0);
        let inf = _mm256_set1_pd(f64::INFINITY);
        let mut w = [load(above, 0), load(above, 1)];
        let mut top = [_mm256_set1_pd(0.0); REGS];
        let mut least = [_mm256_set1_pd(f64::INFINITY); REGS];
        let mut finite = [_mm256_castsi256_pd(_mm256_set1_epi64x(-1)); REGS];
        for j in 0..count {
            for h in 0..REGS {
                let at = |l: usize| tops[4 * h + l] - 1 - j;
                let yv = _mm256_set_pd(y[at(3)], y[at(2)], y[at(1)], y[at(0)]);
                let iv = _mm256_set_pd(inv[at(3)], inv[at(2)], inv[at(1)], inv[at(0)]);
                // y + q inv w
                w[h] = _mm256_add_pd(yv, _mm256_mul_pd(_mm256_mul_pd(qv, iv), w[h]));
                let abs = _mm256_andnot_pd(sign, w[h]);
                // (as f64::max and f64::min: a NaN leaves the other; it is counted below)
                top[h] = _mm256_max_pd(abs, top[h]);
                least[h] = _mm256_min_pd(w[h], least[h]);
                finite[h] = _mm256_and_pd(finite[h], _mm256_cmp_pd::<_CMP_LT_OQ>(abs, inf));
                let out = store(w[h]);
                for (l, &v) in out.iter().enumerate() {
                    y[at(l)] = v;
                }
            }
        }
        for h in 0..REGS {
            above[4 * h..4 * h + 4].copy_from_slice(&store(w[h]));
            let (t, m) = (store(top[h]), store(least[h]));
            let ok = _mm256_movemask_pd(finite[h]);
            for l in 0..4 {
                let e = &mut ext[4 * h + l];
                *e = e.join(Extremes {
                    top: t[l],
                    least: m[l],
                    finite: ok & (1 << l) != 0,
                });
            }
        }
    }
}

/// The blocks' size for a record of `n` samples, `(n - 1) / LANES`, and their starts (the
/// samples past the last block are solved in turn).
pub(crate) fn blocks_of(n: usize) -> (usize, [usize; LANES]) {
    let size = (n - 1) / LANES;
    (size, std::array::from_fn(|k| k * size))
}

/// The forward elimination in the pivots' form, in `LANES` blocks of `(n - 1) / LANES`
/// samples (the rest in turn), side by side, every `y` and inverse pivot written; false
/// (not all written) where a block's warmed start is not to the bit the state the block
/// before leaves (see the module docs).
fn forward_blocks<S: Slot>(
    tau: &[f64],
    unit: f64,
    coef: (f64, f64, f64),
    y: &mut [S],
    inv: &mut [S],
    cancel: &Cancel,
) -> Result<bool> {
    let n = tau.len();
    let (size, blocks) = blocks_of(n);
    // lanes 1.. warmed over the WARM samples before their blocks (lane 0 on lane 1's,
    // discarded), then every lane over its block, lane 0 from the record's start
    let mut state: States = ([0.0; LANES], [0.0; LANES]);
    let warm_starts = blocks.map(|b| b.max(size) - WARM);
    forward_lanes::<S>(tau, warm_starts, WARM, unit, coef, &mut state, None, true);
    let warmed = state;
    (state.0[0], state.1[0]) = (0.0, 0.0);
    // (in pieces of POLL samples a lane, the cancel flag polled between them)
    for done in (0..size).step_by(POLL) {
        cancel.check()?;
        forward_lanes(
            tau,
            blocks.map(|b| b + done),
            POLL.min(size - done),
            unit,
            coef,
            &mut state,
            Some((&mut *y, &mut *inv)),
            true,
        );
    }
    if (1..LANES).any(|k| !same((warmed.0[k], warmed.1[k]), (state.0[k - 1], state.1[k - 1]))) {
        return Ok(false);
    }
    let mut end = (state.0[LANES - 1], state.1[LANES - 1]);
    for i in LANES * size..n {
        let (yv, iv) = pivot_step(&mut end, tau[i] * unit, coef);
        y[i].put(yv);
        inv[i].put(iv);
    }
    Ok(true)
}

/// The back substitution after `forward_blocks`, in its blocks side by side (the rest in
/// turn, from the last weight), each block but the last warmed over the WARM samples above
/// it from w = y there; None where a warmed weight is not to the bit the one the block
/// above leaves. `w` over `y`.
fn back_blocks(q: f64, y: &mut [f64], inv: &[f64], cancel: &Cancel) -> Result<Option<Extremes>> {
    let n = y.len();
    let (size, blocks) = blocks_of(n);
    let mut total = Extremes::NONE;
    total.add(y[n - 1]);
    back_in_turn(q, LANES * size..n - 1, y[n - 1], y, inv, &mut total, cancel)?;
    let mut above = [y[LANES * size]; LANES];
    for (k, a) in above.iter_mut().enumerate().take(LANES - 1) {
        let top = (k + 1) * size + WARM;
        *a = ((k + 1) * size..top)
            .rev()
            .fold(y[top], |w, i| back_step(y[i], inv[i], q, w));
    }
    let warmed_back = above;
    let mut ext = [Extremes::NONE; LANES];
    // (in pieces of POLL samples a lane, downwards, the cancel flag polled between them)
    for done in (0..size).step_by(POLL) {
        cancel.check()?;
        let tops = blocks.map(|b| b + size - done);
        back_lanes(
            y,
            inv,
            tops,
            POLL.min(size - done),
            q,
            &mut above,
            &mut ext,
            true,
        );
    }
    // (lane k's weight at its block's start is what lane k - 1's warm-up had to meet)
    if (0..LANES - 1).any(|k| warmed_back[k].to_bits() != above[k + 1].to_bits()) {
        return Ok(None);
    }
    Ok(Some(ext.iter().fold(total, |t, &e| t.join(e))))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(n: usize, seed: u64) -> Vec<f64> {
        let mut state = seed;
        (0..n)
            .map(|i| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                [2.9, 2.4, 2.9, 2.4][i % 4] * (1.0 + 1e-3 * ((state >> 11) as f64 / 2f64.powi(53)))
            })
            .collect()
    }

    /// The pivots' form in turn, as the blocks make it.
    fn pivots_in_turn(tau: &[f64], unit: f64, r: f64, q: f64) -> (Vec<f64>, Option<(f64, f64)>) {
        let n = tau.len();
        let (mut y, mut inv) = (vec![0.0; n], vec![0.0; n]);
        let mut state = (0.0, 0.0);
        for i in 0..n {
            (y[i], inv[i]) = pivot_step(&mut state, tau[i] * unit, (r, q, q * q));
        }
        let mut e = Extremes::NONE;
        e.add(y[n - 1]);
        back_in_turn(q, 0..n - 1, y[n - 1], &mut y, &inv, &mut e, &Cancel::new()).unwrap();
        (y, e.finite.then_some((e.top, e.least)))
    }

    /// In blocks, the values of the pivots' form in turn to the bit; where a block does not
    /// meet the one before, the solve in turn.
    #[test]
    fn blocks_equal_the_pivots_in_turn() {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for n in [
            BLOCKED_MIN - 1,
            BLOCKED_MIN,
            BLOCKED_MIN + 1,
            BLOCKED_MIN + 13,
            100_003,
        ] {
            let tau = record(n, 0x9E37_79B9_7F4A_7C15 ^ n as u64);
            // random walk beside latch error, random walk alone (kept in blocks); latch
            // error alone or nearly (solved in turn)
            for (r, q, in_blocks) in [
                (0.1, 1.0, true),
                (1.0, 0.05, true),
                (1.0, 0.0, true),
                (1e-9, 1.0, false),
                (0.0, 1.0, false),
            ] {
                let turn = solve(&tau, 2, r, q, false, &Cancel::new()).unwrap();
                let blocks = solve(&tau, 2, r, q, true, &Cancel::new()).unwrap();
                assert!(!turn.2);
                assert_eq!(blocks.2, in_blocks && n >= BLOCKED_MIN, "n {n} r {r} q {q}");
                let want = if blocks.2 {
                    pivots_in_turn(&tau, 0.25, r, q)
                } else {
                    (turn.0, turn.1)
                };
                assert_eq!(bits(&blocks.0), bits(&want.0), "n {n} r {r} q {q}");
                assert_eq!(blocks.1, want.1, "n {n} r {r} q {q}");
                // the two forms agree to rounding
                let ref_turn = solve(&tau, 2, r, q, false, &Cancel::new()).unwrap().0;
                let worst = blocks
                    .0
                    .iter()
                    .zip(&ref_turn)
                    .map(|(a, b)| ((a - b) / b).abs())
                    .fold(0.0, f64::max);
                assert!(worst < 1e-12, "n {n} r {r} q {q}: {worst}");
            }
        }
    }

    /// The vector lanes make the values of the lanes in turn, bit for bit.
    #[test]
    fn vector_lanes_equal_the_lanes_in_turn() {
        let n = 4000;
        let tau = record(n, 7);
        let starts: [usize; LANES] = std::array::from_fn(|k| k * 400 + k % 3);
        let w: Vec<f64> = record(n, 11).iter().map(|t| t - 2.5).collect();
        for (r, q) in [(0.1, 1.0), (1.0, 0.05), (0.0, 1.0), (1.0, 0.0)] {
            let coef = (r, q, q * q);
            let mut s1: States = (std::array::from_fn(|k| 0.1 * k as f64), [0.5; LANES]);
            let mut s2 = s1;
            let (mut y1, mut i1, mut y2, mut i2) = (w.clone(), w.clone(), w.clone(), w.clone());
            let (o1, o2) = (
                Some((&mut y1[..], &mut i1[..])),
                Some((&mut y2[..], &mut i2[..])),
            );
            forward_lanes(&tau, starts, 390, 0.25, coef, &mut s1, o1, true);
            forward_lanes(&tau, starts, 390, 0.25, coef, &mut s2, o2, false);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                (bits(&y1), bits(&i1)),
                (bits(&y2), bits(&i2)),
                "r {r} q {q}"
            );
            assert_eq!((bits(&s1.0), bits(&s1.1)), (bits(&s2.0), bits(&s2.1)));
            let tops = starts.map(|s| s + 390);
            let (mut a1, mut a2) = ([1.5; LANES], [1.5; LANES]);
            let (mut e1, mut e2) = ([Extremes::NONE; LANES], [Extremes::NONE; LANES]);
            back_lanes(&mut y1, &i1, tops, 390, q, &mut a1, &mut e1, true);
            back_lanes(&mut y2, &i2, tops, 390, q, &mut a2, &mut e2, false);
            assert_eq!(bits(&y1), bits(&y2), "r {r} q {q}");
            assert_eq!(bits(&a1), bits(&a2));
            for (x, z) in e1.iter().zip(&e2) {
                assert_eq!(
                    (x.top.to_bits(), x.least.to_bits(), x.finite),
                    (z.top.to_bits(), z.least.to_bits(), z.finite)
                );
            }
        }
    }
}
