//! The rest of the deviation family (docs/theory.md, "The deviation family"): the modified
//! Allan deviation (and TDEV from it), the overlapping Hadamard deviation and the total
//! deviation, each the computation of its `allantools` namesake, on the phase in units of
//! tau0 that `allan::phase_of` gives (tau0 cancels, as in `allan::oadev`).

use crate::allan::Point;
use crate::error::{Cancel, Error, Result};

/// A deviation of the family besides the overlapping Allan deviation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `sigma^2 = sum_j (sum_{i=j}^{j+m-1} x_{i+2m} - 2 x_{i+m} + x_i)^2 / (2 m^4 (N - 3m + 1))`.
    Modified,
    /// `sigma^2 = sum_i (x_{i+3m} - 3 x_{i+2m} + 3 x_{i+m} - x_i)^2 / (6 m^2 (N - 3m))`.
    Hadamard,
    /// The overlapping Allan variance of the phase extended by reflection at both ends,
    /// `sum_{i=2}^{N-1} (x*_{i-m} - 2 x*_i + x*_{i+m})^2 / (2 m^2 (N - 2))` (NIST SP 1065 eq 25).
    Total,
}

impl Kind {
    /// Terms averaged at factor `m` of `n_phase` phase points (allantools' `ns`).
    pub fn terms(self, m: usize, n_phase: usize) -> usize {
        match self {
            Kind::Modified => (n_phase + 1).saturating_sub(3 * m),
            Kind::Hadamard => n_phase.saturating_sub(3 * m),
            Kind::Total => n_phase.saturating_sub(2),
        }
    }

    /// Whether factor `m` is computable and averages more than one term (allantools keeps
    /// n > 1).
    pub fn fits(self, m: usize, n_phase: usize) -> bool {
        m >= 1 && m < n_phase && self.terms(m, n_phase) > 1
    }
}

/// `(deviation, terms)` for every factor of `ms` of the rate samples `rate` (any scale:
/// brought to order one by a power of two and put back), and the phase it was computed
/// from (units of tau0, at unit scale; what the noise identification reads).
pub fn of_rate(
    rate: &[f64],
    kind: Kind,
    ms: &[usize],
    cancel: &Cancel,
) -> Result<(Vec<Point>, Vec<f64>)> {
    let (shift, phase) = crate::allan::shift_and_unit_phase(rate, cancel)?;
    let points = deviation(&phase, kind, ms, cancel)?
        .into_iter()
        .map(|(d, n)| (crate::scale::ldexp(d, shift), n))
        .collect();
    Ok((points, phase))
}

/// `(deviation, terms)` for every factor of `ms`, of the rate whose phase (in units of
/// tau0, any offset) is `phase`, in the unit of the rate times `2^shift`. The phase is
/// `of_rate`'s, from a checked rate brought to order one, so finite: it is not checked
/// again (one pass less over the record).
fn deviation(phase: &[f64], kind: Kind, ms: &[usize], cancel: &Cancel) -> Result<Vec<Point>> {
    let n = phase.len();
    for &m in ms {
        if !kind.fits(m, n) {
            return Err(Error::invalid(
                "taus",
                format!("averaging factor {m} leaves no more than one term in a series of {n} phase points"),
            ));
        }
    }
    let sums: Vec<f64> = match kind {
        Kind::Modified => modified_sums(phase, ms, cancel),
        Kind::Hadamard => crate::allan::blocked_sums(
            ms,
            |m| n - 3 * m,
            |start, end, m| {
                hadamard_block_dispatch(
                    &phase[start..end],
                    &phase[start + m..end + m],
                    &phase[start + 2 * m..end + 2 * m],
                    &phase[start + 3 * m..end + 3 * m],
                )
            },
            cancel,
        ),
        Kind::Total => crate::allan::blocked_sums(
            ms,
            |_| n - 2,
            |start, end, m| total_block_dispatch(phase, m, start + 1, end + 1),
            cancel,
        ),
    };
    cancel.check()?;
    Ok(ms
        .iter()
        .zip(sums)
        .map(|(&m, sum)| {
            let terms = kind.terms(m, n);
            let (mf, t) = (m as f64, terms as f64);
            let dev = match kind {
                Kind::Modified => (sum / (2.0 * t)).sqrt() / (mf * mf),
                Kind::Hadamard => (sum / (6.0 * t)).sqrt() / mf,
                Kind::Total => (sum / (2.0 * t)).sqrt() / mf,
            };
            (dev, terms)
        })
        .collect())
}

/// Windows advanced together in `window_squares` (independent chains, one vector wide
/// twice).
const LANES: usize = 8;

/// `sum_j W_j^2` for every factor of `ms`, `W_j = sum_{i=j}^{j+m-1} s_i` the window sums of
/// the second differences `s_i = x_{i+2m} - 2 x_{i+m} + x_i`. Consecutive windows differ by
/// a third difference, `W_{j+1} = W_j + d_j`, `d_j = x_{j+3m} - 3 x_{j+2m} + 3 x_{j+m} - x_j`:
/// each cache block (shared by all factors, `allan::task_blocks`) carries `W` forward eight
/// windows at a time and hands its last window, plus one step, to the next block of its
/// task. Factors with `3m` up to a task's span read the steps of eight from the task's
/// eight-sums of the phase (`window_squares_eight`: four loads per window, nothing stored;
/// single-thread at 2e6 samples, octave 36 -> 28 ms, 84 factors 120 -> 60 ms), longer ones
/// from their own third differences (`window_squares`, whose eight-sums would cost more
/// than they save). A task's first `W` is summed directly (`3m` loads) when that is cheaper
/// than a first pass of block totals of `d` (4 loads per term of the task), which otherwise
/// carries `W_0` to it. `W` stays the size of a window sum, so it keeps its digits (no
/// running sum of the phase).
fn modified_sums(x: &[f64], ms: &[usize], cancel: &Cancel) -> Vec<f64> {
    use crate::allan::{blocked_map, task_blocks, BLOCK, BLOCKS_PER_TASK};
    let n = x.len();
    let terms = |m: usize| n + 1 - 3 * m;
    let window_at = |j: usize, m: usize| {
        crate::allan::second_difference_plain_sum(
            &x[j..j + m],
            &x[j + m..j + 2 * m],
            &x[j + 2 * m..j + 3 * m],
        )
    };
    let carried: Vec<usize> = ms
        .iter()
        .copied()
        .filter(|&m| 3 * m > 4 * BLOCK * BLOCKS_PER_TASK)
        .collect();
    let totals = blocked_map(
        &carried,
        |m| n - 3 * m,
        |a, b, m| {
            third_difference_plain_dispatch(
                &x[a..b],
                &x[a + m..b + m],
                &x[a + 2 * m..b + 2 * m],
                &x[a + 3 * m..b + 3 * m],
            )
        },
        cancel,
    );
    let w_start: Vec<Vec<f64>> = carried
        .iter()
        .zip(&totals)
        .map(|(&m, d)| {
            let mut w = window_at(0, m);
            let mut starts = Vec::with_capacity(d.len() + 1);
            starts.push(w);
            for t in d {
                w += t;
                starts.push(w);
            }
            starts
        })
        .collect();
    let index: std::collections::HashMap<usize, usize> =
        carried.iter().enumerate().map(|(k, &m)| (m, k)).collect();
    let span = BLOCK * BLOCKS_PER_TASK;
    let eight_reach = ms.iter().map(|&m| 3 * m).filter(|&r| r <= span).max();
    let longest = crate::allan::longest(ms, terms);
    let states = task_blocks(
        longest,
        || (vec![0.0; ms.len()], vec![None; ms.len()], Vec::new()),
        |(sums, next, eight): &mut (Vec<f64>, Vec<Option<f64>>, Vec<f64>), block| {
            let task_start = block - block % span;
            if let (true, Some(reach)) = (block == task_start, eight_reach) {
                // the eight-sums this task's short factors read (`window_squares_eight`)
                let end = (block + span + reach).min(n.saturating_sub(7));
                if block < end {
                    *eight = eight_sums(&x[block..end + 7]);
                }
            }
            let a = block;
            for (i, &m) in ms.iter().enumerate() {
                let b = (a + BLOCK).min(terms(m));
                if a >= b {
                    continue;
                }
                let w0 = next[i].unwrap_or_else(|| match index.get(&m) {
                    Some(&k) => w_start[k][a / BLOCK],
                    None => window_at(a, m),
                });
                let (squares, last) = if 3 * m <= span {
                    window_squares_eight(x, eight, a - task_start, m, a, b - a, w0)
                } else {
                    window_squares(x, m, a, b, w0)
                };
                sums[i] += squares;
                // the next block's first window: one more third difference (if b < terms)
                next[i] = (b < terms(m)).then(|| {
                    let j = b - 1;
                    last + third_difference(x[j], x[j + m], x[j + 2 * m], x[j + 3 * m])
                });
            }
            if block + BLOCK >= (task_start + span).min(longest) {
                *eight = Vec::new(); // freed with its task: one per thread at a time
            }
        },
        cancel,
    );
    (0..ms.len())
        .map(|i| states.iter().map(|s| s.0[i]).sum())
        .collect()
}

/// `E_k = x_k + .. + x_{k+7}` (in a fixed order) for `k < len(x) - 7`, written once into
/// memory that is not zeroed first.
fn eight_sums(x: &[f64]) -> Vec<f64> {
    let len = x.len() - 7;
    let mut eight = Vec::with_capacity(len);
    eight_sums_dispatch(x, &mut eight.spare_capacity_mut()[..len]);
    // SAFETY: eight_sums_in writes every one of the `len` elements.
    unsafe { eight.set_len(len) };
    eight
}

simd_dispatch! {
    /// `eight_sums_in` on the widest vectors the CPU has.
    fn eight_sums_dispatch(x: &[f64], out: &mut [std::mem::MaybeUninit<f64>]) -> () = eight_sums_in
}

#[inline(always)]
fn eight_sums_in(x: &[f64], out: &mut [std::mem::MaybeUninit<f64>]) {
    let n = out.len();
    let at = |t: usize| &x[t..t + n];
    let (x0, x1, x2, x3, x4, x5, x6, x7) = (at(0), at(1), at(2), at(3), at(4), at(5), at(6), at(7));
    for (k, e) in out.iter_mut().enumerate() {
        e.write(((x0[k] + x1[k]) + (x2[k] + x3[k])) + ((x4[k] + x5[k]) + (x6[k] + x7[k])));
    }
}

simd_dispatch! {
    /// `window_squares_eight_in` on the widest vectors the CPU has.
    fn window_squares_eight(x: &[f64], eight: &[f64], local: usize, m: usize, a: usize, count: usize, w0: f64) -> (f64, f64) = window_squares_eight_in
}

/// `window_squares` of the windows `a .. a + count` read from the eight-sums
/// `E_k = x_k + .. + x_{k+7}` (`eight[local + k - a]`): eight consecutive third differences
/// add up to the third difference of `E`, `d_j + .. + d_{j+7} = E_{j+3m} - 3 E_{j+2m} +
/// 3 E_{j+m} - E_j`, so the chains `W_{j+8} = W_j + ..` read four streams and nothing is
/// stored (the d and four-sum passes of `window_squares` cost twice the loads).
#[inline(always)]
fn window_squares_eight_in(
    x: &[f64],
    eight: &[f64],
    local: usize,
    m: usize,
    a: usize,
    count: usize,
    w0: f64,
) -> (f64, f64) {
    let d = |j: usize| third_difference(x[j], x[j + m], x[j + 2 * m], x[j + 3 * m]);
    let (mut sum, mut w) = (0.0, w0);
    if count < 2 * LANES {
        for j in a..a + count {
            if j > a {
                w += d(j - 1);
            }
            sum += w * w;
        }
        return (sum, w);
    }
    let groups = count / LANES;
    let mut v = [0.0f64; LANES];
    v[0] = w0;
    for l in 1..LANES {
        v[l] = v[l - 1] + d(a + l - 1);
    }
    let steps = (groups - 1) * LANES;
    let at = |c: usize| &eight[local + c * m..local + c * m + steps];
    let (e0, e1, e2, e3) = (at(0), at(1), at(2), at(3));
    let mut acc = [0.0f64; LANES];
    let quads = e0
        .chunks_exact(LANES)
        .zip(e1.chunks_exact(LANES))
        .zip(e2.chunks_exact(LANES))
        .zip(e3.chunks_exact(LANES));
    for (((p, q), r), s) in quads {
        for l in 0..LANES {
            acc[l] += v[l] * v[l];
            v[l] += third_difference(p[l], q[l], r[l], s[l]);
        }
    }
    for l in 0..LANES {
        acc[l] += v[l] * v[l];
    }
    // black_box: see `lanes` (the sum in lane order would make the chains 2-wide)
    sum = std::hint::black_box(acc).iter().sum::<f64>();
    w = v[LANES - 1];
    for j in a + groups * LANES..a + count {
        w += d(j - 1);
        sum += w * w;
    }
    (sum, w)
}

simd_dispatch! {
    /// `window_squares_in` on the widest vectors the CPU has.
    fn window_squares_dispatch(x: &[f64], m: usize, j0: usize, count: usize, w0: f64, d: &mut [f64], four: &mut [f64]) -> (f64, f64) = window_squares_in
}

thread_local! {
    /// `window_squares`' scratch, kept per thread (zeroing a fresh one per block would cost
    /// as much as the block's arithmetic).
    static WINDOW_SCRATCH: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// `(sum_{j0 <= j < j1} W_j^2, W_{j1 - 1})` from `W_{j0} = w0` (see `modified_sums`): the third
/// differences `d` of the block, their sums of four, then eight chains `W_{j+8} = W_j + d_j
/// + ... + d_{j+7}` side by side.
fn window_squares(x: &[f64], m: usize, j0: usize, j1: usize, w0: f64) -> (f64, f64) {
    WINDOW_SCRATCH.with_borrow_mut(|buf| {
        let count = j1 - j0;
        if buf.len() < 2 * count {
            buf.resize(2 * count, 0.0);
        }
        let (d, four) = buf.split_at_mut(count);
        // the dispatch inside the closure: code the closure calls is not compiled for AVX2
        // by a `target_feature` function around `with_borrow_mut` (that ran at SSE2 speed)
        window_squares_dispatch(x, m, j0, count, w0, d, four)
    })
}

#[inline(always)]
fn window_squares_in(
    x: &[f64],
    m: usize,
    j0: usize,
    count: usize,
    w0: f64,
    d: &mut [f64],
    four: &mut [f64],
) -> (f64, f64) {
    let nd = count - 1;
    let (x0, x1, x2, x3) = (
        &x[j0..j0 + nd],
        &x[j0 + m..j0 + m + nd],
        &x[j0 + 2 * m..j0 + 2 * m + nd],
        &x[j0 + 3 * m..j0 + 3 * m + nd],
    );
    for ((((out, a), b), c), e) in d[..nd].iter_mut().zip(x0).zip(x1).zip(x2).zip(x3) {
        *out = e - 3.0 * c + 3.0 * b - a;
    }
    let groups = if count >= 2 * LANES { count / LANES } else { 0 };
    let mut acc = [0.0f64; LANES];
    let mut tail_start = 0;
    let mut w = w0;
    if groups > 0 {
        // four[k] = d[k] + ... + d[k+3], for k + 3 < nd
        for k in 0..nd - 3 {
            four[k] = (d[k] + d[k + 1]) + (d[k + 2] + d[k + 3]);
        }
        let mut v = [0.0f64; LANES];
        v[0] = w0;
        for l in 1..LANES {
            v[l] = v[l - 1] + d[l - 1];
        }
        // one slice per step (one bounds check), so that the chains stay in vector registers
        for k in (0..(groups - 1) * LANES).step_by(LANES) {
            let q = &four[k..k + LANES + 4];
            for l in 0..LANES {
                acc[l] += v[l] * v[l];
                v[l] += q[l] + q[l + 4];
            }
        }
        for l in 0..LANES {
            acc[l] += v[l] * v[l];
        }
        tail_start = groups * LANES;
        w = v[LANES - 1];
        if tail_start < count {
            w += d[tail_start - 1];
        }
    }
    // black_box: see `lanes` (the sum in lane order would make the chains 2-wide)
    let mut sum = std::hint::black_box(acc).iter().sum::<f64>();
    if tail_start < count {
        for &step in &d[tail_start..nd] {
            sum += w * w;
            w += step;
        }
        sum += w * w; // the last window
    }
    (sum, w)
}

/// `sum (x3 - 3 x2 + 3 x1 - x0)` in 8 lanes (equal lengths).
#[inline(always)]
fn third_difference_plain(x0: &[f64], x1: &[f64], x2: &[f64], x3: &[f64]) -> f64 {
    third_difference_lanes(x0, x1, x2, x3, |v| v)
}

/// The third difference `x3 - 3 x2 + 3 x1 - x0`, as `(x3 - x0) - 3 (x2 - x1)`: four
/// operations, not five (the kernels are bound by their arithmetic).
#[inline(always)]
fn third_difference(x0: f64, x1: f64, x2: f64, x3: f64) -> f64 {
    (x3 - x0) - 3.0 * (x2 - x1)
}

/// `sum f(third_difference)` in SUM_LANES lanes over the common length (`chunks_exact`, so
/// that the loop has no bounds checks and vectorises; two vector accumulators, so that the
/// adds do not wait on one another).
#[inline(always)]
fn third_difference_lanes(
    x0: &[f64],
    x1: &[f64],
    x2: &[f64],
    x3: &[f64],
    f: impl Fn(f64) -> f64,
) -> f64 {
    use crate::allan::SUM_LANES;
    let n = x0.len().min(x1.len()).min(x2.len()).min(x3.len());
    let (x0, x1, x2, x3) = (&x0[..n], &x1[..n], &x2[..n], &x3[..n]);
    let mut lanes = [0.0f64; SUM_LANES];
    let groups = x0
        .chunks_exact(SUM_LANES)
        .zip(x1.chunks_exact(SUM_LANES))
        .zip(x2.chunks_exact(SUM_LANES))
        .zip(x3.chunks_exact(SUM_LANES));
    for (((a, b), c), d) in groups {
        for l in 0..SUM_LANES {
            lanes[l] += f(third_difference(a[l], b[l], c[l], d[l]));
        }
    }
    let mut s = crate::lanes::total8(lanes);
    for i in n - n % SUM_LANES..n {
        s += f(third_difference(x0[i], x1[i], x2[i], x3[i]));
    }
    s
}

simd_dispatch! {
    /// `third_difference_plain` on the widest vectors the CPU has.
    fn third_difference_plain_dispatch(x0: &[f64], x1: &[f64], x2: &[f64], x3: &[f64]) -> f64 = third_difference_plain
}

/// `sum (x3 - 3 x2 + 3 x1 - x0)^2` in 8 lanes (equal lengths).
#[inline(always)]
fn hadamard_block(x0: &[f64], x1: &[f64], x2: &[f64], x3: &[f64]) -> f64 {
    third_difference_lanes(x0, x1, x2, x3, |v| v * v)
}

simd_dispatch! {
    /// `hadamard_block` on the widest vectors the CPU has.
    fn hadamard_block_dispatch(x0: &[f64], x1: &[f64], x2: &[f64], x3: &[f64]) -> f64 = hadamard_block
}

simd_dispatch! {
    /// `total_block` on the widest vectors the CPU has.
    fn total_block_dispatch(x: &[f64], m: usize, lo: usize, hi: usize) -> f64 = total_block
}

/// `sum_{lo <= i < hi} (x*_{i-m} - 2 x_i + x*_{i+m})^2` (`1 <= lo`, `hi <= N - 1`) over the
/// phase extended by reflection at both ends, as allantools' totdev builds it:
/// `x*_k = 2 x_0 - x_{-k}` for `k < 0`, `2 x_{N-1} - x_{2(N-1)-k}` for `k > N - 1`. The
/// extension is never stored: the range is split where `i - m` and `i + m` leave the record, and the reflected
/// ends are read backwards.
#[inline(always)]
fn total_block(x: &[f64], m: usize, lo: usize, hi: usize) -> f64 {
    let last = x.len() - 1;
    let (first, end) = (x[0], x[last]);
    let mut cuts = [
        lo,
        m.clamp(lo, hi),
        (last + 1).saturating_sub(m).clamp(lo, hi),
        hi,
    ];
    cuts[1..3].sort_unstable();
    let mut sum = 0.0;
    for w in cuts.windows(2) {
        let (a, b) = (w[0], w[1]);
        if a >= b {
            continue;
        }
        let centre = &x[a..b];
        // i - m < 0 for the whole piece iff b <= m; i + m > last iff a + m > last
        sum += match (b <= m, a + m > last) {
            (false, false) => {
                crate::allan::second_difference_block(&x[a - m..b - m], centre, &x[a + m..b + m])
            }
            (true, false) => reflected_sum(
                x[m + 1 - b..=m - a].iter().rev().map(|v| 2.0 * first - v),
                centre,
                x[a + m..b + m].iter().copied(),
            ),
            (false, true) => reflected_sum(
                x[a - m..b - m].iter().copied(),
                centre,
                x[2 * last + 1 - m - b..=2 * last - m - a]
                    .iter()
                    .rev()
                    .map(|v| 2.0 * end - v),
            ),
            (true, true) => reflected_sum(
                x[m + 1 - b..=m - a].iter().rev().map(|v| 2.0 * first - v),
                centre,
                x[2 * last + 1 - m - b..=2 * last - m - a]
                    .iter()
                    .rev()
                    .map(|v| 2.0 * end - v),
            ),
        };
    }
    sum
}

/// `sum (before - 2 centre + after)^2` in 4 lanes.
#[inline(always)]
fn reflected_sum(
    before: impl Iterator<Item = f64>,
    centre: &[f64],
    after: impl Iterator<Item = f64>,
) -> f64 {
    let mut lanes = [0.0f64; 4];
    for (k, ((b, c), a)) in before.zip(centre).zip(after).enumerate() {
        let v = b - 2.0 * c + a;
        lanes[k % 4] += v * v;
    }
    crate::lanes::total4(lanes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eight_sums_give_the_windows_of_the_third_differences() {
        let x: Vec<f64> = (0..6000)
            .map(|i| ((i * 7919) % 1009) as f64 * 0.01 + (i as f64 * 1e-2).sin() * 50.0)
            .collect();
        let eight = eight_sums(&x);
        assert_eq!(eight.len(), x.len() - 7);
        for m in [1usize, 2, 7, 100, 1000] {
            for (a, count) in [
                (0, 1),
                (3, 15),
                (5, 16),
                (9, 17),
                (0, 40),
                (123, 1024),
                (1, 999),
            ] {
                let w0 = (a..a + m)
                    .map(|i| x[i + 2 * m] - 2.0 * x[i + m] + x[i])
                    .sum::<f64>();
                let (mut want, mut w) = (0.0, w0);
                for j in a..a + count {
                    if j > a {
                        let k = j - 1;
                        w += x[k + 3 * m] - 3.0 * x[k + 2 * m] + 3.0 * x[k + m] - x[k];
                    }
                    want += w * w;
                }
                let (got, last) = window_squares_eight(&x, &eight, a, m, a, count, w0);
                let (old, old_last) = window_squares(&x, m, a, a + count, w0);
                for (g, label) in [(got, "eight"), (old, "third differences")] {
                    assert!(
                        (g / want - 1.0).abs() < 1e-12,
                        "{label} m={m} a={a} n={count}"
                    );
                }
                assert!((last - w).abs() <= 1e-9 * w.abs().max(1.0), "m={m} a={a}");
                assert!(
                    (old_last - w).abs() <= 1e-9 * w.abs().max(1.0),
                    "m={m} a={a}"
                );
                // read from an offset copy of the eight-sums, as a task does
                let shifted = window_squares_eight(&x, &eight[a..], 0, m, a, count, w0);
                assert_eq!(shifted.0.to_bits(), got.to_bits());
            }
        }
    }

    #[test]
    fn modified_sum_equals_the_literal_double_sum() {
        let x: Vec<f64> = (0..200)
            .map(|i| ((i * 37 % 101) as f64).sin() * 3.0 + i as f64)
            .collect();
        for m in [1usize, 2, 5, 17, 50, 66] {
            let literal: f64 = (0..x.len() + 1 - 3 * m)
                .map(|j| {
                    let w: f64 = (j..j + m)
                        .map(|i| x[i + 2 * m] - 2.0 * x[i + m] + x[i])
                        .sum();
                    w * w
                })
                .sum();
            let got = modified_sums(&x, &[m], &Cancel::new())[0];
            assert!((got / literal - 1.0).abs() < 1e-10, "{m}: {got} {literal}");
        }
    }

    #[test]
    fn modified_sums_carry_the_windows_across_blocks_and_tasks() {
        use crate::allan::{BLOCK, BLOCKS_PER_TASK};
        // several parallel tasks of blocks, a partial last block, windows shorter and longer
        // than a block, summed directly at each task's start or (the last two: 3m over 4
        // tasks) carried from W_0 by block totals; the windows from prefix sums of the
        // second differences
        let len = 6 * BLOCK * BLOCKS_PER_TASK + 1234;
        let x: Vec<f64> = (0..len)
            .map(|i| ((i * 7919) % 1009) as f64 * 0.01 + (i as f64 * 1e-3).sin() * 50.0)
            .collect();
        let ms = [
            1usize,
            3,
            8,
            64,
            BLOCK - 1,
            BLOCK,
            BLOCK + 5,
            50_000,
            200_000,
            len / 3 - 1,
        ];
        assert!(ms[ms.len() - 2] * 3 > 4 * BLOCK * BLOCKS_PER_TASK);
        let got = modified_sums(&x, &ms, &Cancel::new());
        for (&m, got) in ms.iter().zip(&got) {
            let mut prefix = vec![0.0f64; len - 2 * m + 1];
            for i in 0..len - 2 * m {
                prefix[i + 1] = prefix[i] + (x[i + 2 * m] - 2.0 * x[i + m] + x[i]);
            }
            let want: f64 = (0..len + 1 - 3 * m)
                .map(|j| (prefix[j + m] - prefix[j]).powi(2))
                .sum();
            assert!((got / want - 1.0).abs() < 1e-9, "m = {m}: {got} {want}");
            let alone = modified_sums(&x, &[m], &Cancel::new())[0];
            assert_eq!(alone.to_bits(), got.to_bits(), "m = {m} alone");
        }
        let one_thread = crate::par::on_one_thread(|| modified_sums(&x, &ms, &Cancel::new()));
        assert_eq!(one_thread, got);
    }

    #[test]
    fn total_block_equals_the_stored_reflection() {
        let x: Vec<f64> = (0..23)
            .map(|i| ((i * 37 % 101) as f64).sin() * 3.0 + 0.1 * i as f64)
            .collect();
        let n = x.len();
        let reflected = |k: isize| {
            let last = (n - 1) as isize;
            if k < 0 {
                2.0 * x[0] - x[(-k) as usize]
            } else if k > last {
                2.0 * x[n - 1] - x[(2 * last - k) as usize]
            } else {
                x[k as usize]
            }
        };
        for m in 1..n {
            let literal: f64 = (1..n - 1)
                .map(|i| {
                    let (i, m) = (i as isize, m as isize);
                    (reflected(i - m) - 2.0 * reflected(i) + reflected(i + m)).powi(2)
                })
                .sum();
            for split in [1usize, 5, n / 2, n - 2] {
                let got = total_block(&x, m, 1, split) + total_block(&x, m, split, n - 1);
                assert!(
                    (got - literal).abs() <= 1e-12 * literal,
                    "m = {m}: {got} {literal}"
                );
            }
        }
        assert!(!Kind::Total.fits(1, 3) && Kind::Total.fits(3, 4));
        assert!(!Kind::Modified.fits(2, 6) && Kind::Modified.fits(1, 4));
    }
}
