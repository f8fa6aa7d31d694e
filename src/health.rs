//! The passes of the record health check over every sample (docs/theory.md, "Record health
//! and repair"), streaming and without temporaries: the interval tests, exact repeats and
//! the candidates of the spike test. The decisions (the test statistics, the messages) are
//! made by the caller from what these return.

use std::borrow::Cow;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::error::{Error, Result};
use crate::scale::{exponent, ldexp};

simd_dispatch! {
    /// Rows (0-based) whose interval exceeds `longest * 1.5` (a missed mark pass merges two) and
    /// rows whose interval differs from the one a period before by more than `tol` relatively.
    /// (on the CPU's vectors)
    pub fn interval_scan(tau: &[f64], period: usize, longest: f64, tol: f64) -> (Vec<usize>, Vec<usize>) {
        // divided: 1.5 x a huge interval overflows
        let missed = |t: f64| t / 1.5 > longest;
        let broken = |t: f64, prev: f64| (t - prev).abs() > tol * t.max(prev);
        let mut missing = Vec::new();
        let mut breaks = Vec::new();
        let periodic = period > 1;
        for start in (0..tau.len()).step_by(FLAG_BLOCK) {
            let end = (start + FLAG_BLOCK).min(tau.len());
            let misses: usize = tau[start..end].iter().map(|&t| missed(t) as usize).sum();
            let from = start.max(if periodic { period } else { end });
            let broke: usize = (from..end)
                .map(|i| broken(tau[i], tau[i - period]) as usize)
                .sum();
            if misses > 0 {
                missing.extend((start..end).filter(|&i| missed(tau[i])));
            }
            if broke > 0 {
                breaks.extend((from..end).filter(|&i| broken(tau[i], tau[i - period])));
            }
        }
        (missing, breaks)
    }
}

/// Rows a block of the health scans takes: a block's flags are counted branch-free (on
/// vectors) and only a block with one is searched row by row.
const FLAG_BLOCK: usize = 512;

simd_dispatch! {
    /// Rows (0-based) equal to the row before in both columns, with a non-zero `dtheta`.
    /// (on the CPU's vectors)
    pub fn repeated_rows(dtheta: &[f64], tau: &[f64]) -> Vec<usize> {
        let n = dtheta.len().min(tau.len());
        let repeated =
            |i: usize| dtheta[i] == dtheta[i - 1] && tau[i] == tau[i - 1] && dtheta[i] != 0.0;
        // (bitwise ands: no branch a row in the counts)
        let flag = |i: usize| {
            ((dtheta[i] == dtheta[i - 1]) & (tau[i] == tau[i - 1]) & (dtheta[i] != 0.0)) as usize
        };
        let mut rows = Vec::new();
        for start in (1..n).step_by(FLAG_BLOCK) {
            let end = (start + FLAG_BLOCK).min(n);
            if (start..end).map(flag).sum::<usize>() > 0 {
                rows.extend((start..end).filter(|&i| repeated(i)));
            }
        }
        rows
    }
}

/// What the spike test needs of a record: the rates at unit scale less their level,
/// their totals, and the `count` rates farthest from the median, with their values.
#[derive(Debug, Clone, PartialEq)]
pub struct SpikeScan {
    /// `(row, x)`, farthest first.
    pub candidates: Vec<(usize, f64)>,
    pub total: f64,
    pub squares: f64,
    pub median: f64,
}

/// The order key of a float: integers that order as `f64::total_cmp` orders the floats (an
/// integer compare a step of the selection instead of two conversions).
fn order_key(v: f64) -> i64 {
    let bits = v.to_bits() as i64;
    bits ^ ((((bits >> 63) as u64) >> 1) as i64)
}

fn from_key(k: i64) -> f64 {
    f64::from_bits((k ^ ((((k >> 63) as u64) >> 1) as i64)) as u64)
}

/// The keys at sorted positions `ranks` (each below `keys.len()`): a histogram of the key
/// range in `2^BUCKET_BITS` buckets narrows each rank to one bucket, whose keys are gathered
/// and searched the same way, a sort once few are left. Three passes over the keys, where a
/// selection's partitions make several with a mispredicted branch an element (1.2e5 keys:
/// the spike scan's three quantiles and median 2.2 -> 0.6 ms).
fn keys_at_ranks(keys: &[i64], ranks: &[usize]) -> Vec<i64> {
    const SMALL: usize = 1024;
    const BUCKET_BITS: u32 = 12;
    if keys.len() <= SMALL {
        let mut sorted = keys.to_vec();
        sorted.sort_unstable();
        return ranks.iter().map(|&r| sorted[r]).collect();
    }
    let (lo, hi) = keys
        .iter()
        .fold((i64::MAX, i64::MIN), |(a, b), &k| (a.min(k), b.max(k)));
    // offsets from the least key as unsigned integers (the range may exceed i64's)
    let span = (hi as u64).wrapping_sub(lo as u64);
    let shift = (u64::BITS - span.leading_zeros()).saturating_sub(BUCKET_BITS);
    let bucket = |k: i64| ((k as u64).wrapping_sub(lo as u64) >> shift) as usize;
    let mut counts = vec![0usize; bucket(hi) + 1];
    for &k in keys {
        counts[bucket(k)] += 1;
    }
    let mut starts = Vec::with_capacity(counts.len());
    let mut below = 0;
    for &c in &counts {
        starts.push(below);
        below += c;
    }
    // each rank's bucket (the last one starting at or before it: the non-empty one)
    let of: Vec<usize> = ranks
        .iter()
        .map(|&r| starts.partition_point(|&s| s <= r) - 1)
        .collect();
    if shift == 0 {
        // a bucket a key
        return of
            .iter()
            .map(|&b| (lo as u64).wrapping_add(b as u64) as i64)
            .collect();
    }
    // the wanted buckets' keys, gathered in one pass, then each searched alone
    let mut slot = vec![usize::MAX; counts.len()];
    let mut wanted: Vec<usize> = Vec::new();
    for &b in &of {
        if slot[b] == usize::MAX {
            slot[b] = wanted.len();
            wanted.push(b);
        }
    }
    let mut gathered: Vec<Vec<i64>> = wanted
        .iter()
        .map(|&b| Vec::with_capacity(counts[b]))
        .collect();
    for &k in keys {
        let s = slot[bucket(k)];
        if s != usize::MAX {
            gathered[s].push(k);
        }
    }
    let mut out = vec![0i64; ranks.len()];
    for (s, (&b, part)) in wanted.iter().zip(&gathered).enumerate() {
        let members: Vec<usize> = (0..ranks.len()).filter(|&i| slot[of[i]] == s).collect();
        let local: Vec<usize> = members.iter().map(|&i| ranks[i] - starts[b]).collect();
        for (i, k) in members.into_iter().zip(keys_at_ranks(part, &local)) {
            out[i] = k;
        }
    }
    out
}

/// The quantiles of a non-empty sample at the probabilities `probs` (each in `[0, 1]`) by
/// numpy's default rule (`np.quantile`'s "linear"): the virtual index `p (len - 1)`, then
/// the two order statistics around it interpolated as numpy's `_lerp` does (from the upper
/// one when the fraction is at least 1/2), so that the values are numpy's bit for bit.
fn quantiles_at(sample: &[f64], probs: &[f64]) -> Vec<f64> {
    let keys: Vec<i64> = sample.iter().map(|&v| order_key(v)).collect();
    let last = keys.len() - 1;
    let wanted: Vec<(usize, f64)> = probs.iter().map(|&p| virtual_rank(last, p)).collect();
    // each order statistic and the next (for the interpolation)
    let ranks: Vec<usize> = wanted
        .iter()
        .flat_map(|&(r, _)| [r, (r + 1).min(last)])
        .collect();
    let got = keys_at_ranks(&keys, &ranks);
    (0..wanted.len())
        .map(|i| lerp(from_key(got[2 * i]), from_key(got[2 * i + 1]), wanted[i].1))
        .collect()
}

/// `np.quantile`'s values at `probs` of every `max(1, len / limit)`-th value when they take
/// at most `DISTINCT` distinct values (the interval times of a periodic pattern), from their
/// counts: the order statistics are those values, interpolated as `quantiles_at` does
/// (numpy's values bit for bit; a zero's sign aside). None when there are more (or a NaN).
pub fn few_value_quantiles(values: &[f64], probs: &[f64], limit: usize) -> Option<Vec<f64>> {
    let step = (values.len() / limit.max(1)).max(1);
    if values.is_empty() || probs.iter().any(|p| !(0.0..=1.0).contains(p)) {
        return None;
    }
    // the distinct values among the first ones; a value beyond them leaves the counts short
    let mut slots = [order_key(f64::NAN); DISTINCT];
    let mut found = 0;
    for &v in values.iter().step_by(step).take(1024) {
        if v.is_nan() {
            return None;
        }
        let key = order_key(v);
        if !slots[..found].contains(&key) {
            if found == DISTINCT {
                return None;
            }
            slots[found] = key;
            found += 1;
        }
    }
    let counts = slot_counts(values, step, &slots);
    let len = values.len().div_ceil(step);
    // (the unused slots' sentinel is a NaN's key: only the found ones count)
    if counts[..found].iter().sum::<u64>() != len as u64 {
        return None;
    }
    let mut distinct: Vec<(i64, u64)> = slots[..found].iter().copied().zip(counts).collect();
    distinct.sort_unstable();
    // the value at sorted position r
    let at = |r: usize| {
        let mut below = 0;
        for &(k, c) in &distinct {
            below += c as usize;
            if r < below {
                return from_key(k);
            }
        }
        from_key(distinct[distinct.len() - 1].0)
    };
    let top = len - 1;
    Some(
        probs
            .iter()
            .map(|&p| {
                let (r, frac) = virtual_rank(top, p);
                lerp(at(r), at((r + 1).min(top)), frac)
            })
            .collect(),
    )
}

/// Distinct values `few_value_quantiles` counts (one vector of keys).
const DISTINCT: usize = 8;

simd_dispatch! {
    /// How many of every `step`-th value have each slot's order key (a compare of every
    /// slot a value, without branches: one vector compare on AVX-512).
    fn slot_counts(values: &[f64], step: usize, slots: &[i64; DISTINCT]) -> [u64; DISTINCT] {
        let mut counts = [0u64; DISTINCT];
        let mut count = |v: f64| {
            let key = order_key(v);
            for i in 0..DISTINCT {
                counts[i] += u64::from(key == slots[i]);
            }
        };
        if step == 1 {
            values.iter().for_each(|&v| count(v));
        } else {
            values.iter().step_by(step).for_each(|&v| count(v));
        }
        counts
    }
}

/// numpy's virtual index `p last` of a quantile (`last` the top sorted position): the order
/// statistic below it and the fraction beyond.
fn virtual_rank(last: usize, p: f64) -> (usize, f64) {
    let pos = last as f64 * p;
    let below = pos.floor();
    ((below as usize).min(last), pos - below)
}

/// numpy's `_lerp(a, b, t)`: from the upper value when `t >= 1/2`.
fn lerp(a: f64, b: f64, frac: f64) -> f64 {
    let diff = b - a;
    if frac >= 0.5 {
        b - diff * (1.0 - frac)
    } else {
        a + diff * frac
    }
}

/// The 2 %, 50 % and 98 % quantiles (`quantiles_at`) of a non-empty sample (`tails` false:
/// the median alone, the others NaN).
fn quantiles(sample: &[f64], tails: bool) -> (f64, f64, f64) {
    if tails {
        let q = quantiles_at(sample, &[0.02, 0.5, 0.98]);
        (q[0], q[1], q[2])
    } else {
        (f64::NAN, quantiles_at(sample, &[0.5])[0], f64::NAN)
    }
}

/// The smallest period `p <= max_period` at which `tau[i + p]` equals `tau[i]` within `tol`
/// (relatively to the larger) for at least 90 % of the pairs, read off the stretches
/// `tau[s..s + chunk]` for `s` in `starts` (the pairs within each stretch), or None. With
/// one stretch of the whole record, None also once the record is shorter than 2 periods.
pub fn detect_period(
    tau: &[f64],
    starts: &[usize],
    chunk: usize,
    max_period: usize,
    tol: f64,
) -> Result<Option<usize>> {
    if starts.iter().any(|&s| s.saturating_add(chunk) > tau.len()) || starts.is_empty() {
        return Err(Error::invalid("starts", "each stretch must lie inside tau"));
    }
    let whole = starts == [0] && chunk == tau.len();
    for p in 1..=max_period {
        if whole && tau.len() < 2 * p {
            return Ok(None);
        }
        let (mut agree, mut pairs) = (0usize, 0usize);
        for &s in starts {
            let t = &tau[s..s + chunk];
            if t.len() > p {
                // (NaN agrees with nothing, as numpy's comparisons)
                agree += t[p..]
                    .iter()
                    .zip(t)
                    .map(|(&a, &b)| usize::from((a - b).abs() <= tol * a.max(b)))
                    .sum::<usize>();
                pairs += t.len() - p;
            }
        }
        if pairs > 0 && agree as f64 / pairs as f64 >= 0.9 {
            return Ok(Some(p));
        }
    }
    Ok(None)
}

/// The median alone (`quantiles` without its tails).
fn median(sample: &[f64]) -> f64 {
    quantiles(sample, false).1
}

/// The median and the standard deviation of the central 96 % of `sample` (the quantiles
/// numpy's default, linear; found by selection, O(len), not by a sort).
fn centre(sample: &[f64]) -> (f64, f64) {
    if sample.is_empty() {
        return (0.0, 0.0);
    }
    let (lo, mid, hi) = quantiles(sample, true);
    let (mut count, mut sum) = (0usize, 0.0);
    for &v in sample.iter().filter(|&&v| v >= lo && v <= hi) {
        count += 1;
        sum += v;
    }
    let mean = sum / count as f64;
    let var = sample
        .iter()
        .filter(|&&v| v >= lo && v <= hi)
        .map(|v| (v - mean) * (v - mean))
        .sum::<f64>()
        / count as f64;
    (mid, var.sqrt())
}

/// Every `step`-th value, `step = max(1, len / limit)` (so fewer than `2 limit` are taken),
/// borrowed when that is every value.
fn every(values: &[f64], limit: usize) -> Cow<'_, [f64]> {
    match (values.len() / limit).max(1) {
        1 => Cow::Borrowed(values),
        step => values.iter().step_by(step).copied().collect(),
    }
}

simd_dispatch! {
    /// The spike test's scan (see `health._spikes` for the test): the rates `dtheta / tau` at
    /// unit scale; less a moving mean over `window` samples (of the rates clipped at 4 central
    /// spreads from the median) when the record holds 4 windows, else less their mean; each
    /// interval time (classes of `tol` in log) scaled by its rates' central spread when the
    /// intervals differ by more than 25 %; then the `count` farthest from the median. Robust
    /// centres and spreads come from at most `sample` evenly spaced values.
    /// (compiled for the CPU's vectors, no operation reassociated: the same values)
    pub fn spike_scan(dtheta: &[f64], tau: &[f64], window: usize, tol: f64, count: usize, sample: usize) -> Result<SpikeScan> {
        let n = dtheta.len();
        if tau.len() != n || n == 0 {
            return Err(Error::invalid("tau", "needs one interval per dtheta"));
        }
        // the rates at unit scale, one division a sample, in the one array that becomes x (no
        // others: at 1e7 samples every array costs its page faults)
        // (by blocks, each block's largest magnitude taken while it is in cache: no pass of
        // its own over the record)
        let mut x: Vec<f64> = Vec::with_capacity(n);
        let mut top = Some(0.0f64);
        for (d, t) in dtheta.chunks(SCAN_RUN).zip(tau.chunks(SCAN_RUN)) {
            let at = x.len();
            x.extend(d.iter().zip(t).map(|(d, t)| d / t));
            top = top.zip(crate::scale::finite_max_abs(&x[at..])).map(|(a, b)| a.max(b));
        }
        let Some(top) = top else {
            return Err(Error::invalid("dtheta", "rates beyond the float range"));
        };
        let mut unit = if top > 0.0 { ldexp(1.0, -exponent(top)) } else { 1.0 };
        if n >= 4 * window {
            // (a record longer than its sample: the unit scale taken as the level reads the
            // rates, exact, not in a pass of its own; else the rates are their own sample)
            let (mid, spread) = match every(&x, sample) {
                Cow::Owned(mut sampled) => {
                    sampled.iter_mut().for_each(|v| *v *= unit);
                    centre(&sampled)
                }
                Cow::Borrowed(_) => {
                    x.iter_mut().for_each(|r| *r *= unit);
                    unit = 1.0;
                    centre(&x)
                }
            };
            // (the bounds once, compares in place of clamp's check of them)
            let (lo, hi) = if spread > 0.0 {
                (mid - 4.0 * spread, mid + 4.0 * spread)
            } else {
                (f64::NEG_INFINITY, f64::INFINITY)
            };
            let clip = |v: f64| {
                if v < lo {
                    lo
                } else if v > hi {
                    hi
                } else {
                    v
                }
            };
            less_moving_level(&mut x, window, unit, clip);
        } else {
            x.iter_mut().for_each(|r| *r *= unit);
            let mean = x.iter().sum::<f64>() / n as f64;
            x.iter_mut().for_each(|v| *v -= mean);
        }
        // (a registered record's extremes are known: `checked`)
        let (t_min, t_max) = match crate::checked::known(tau) {
            Some(facts) if facts.min > 0.0 => (facts.min, facts.max),
            _ => crate::lanes::min_max_of(tau),
        };
        if t_max > 1.25 * t_min {
            let class: Vec<i64> = tau.iter().map(|t| (t.ln() / tol).round() as i64).collect();
            let mut kinds: Vec<i64> = class.clone();
            kinds.sort_unstable();
            kinds.dedup();
            for k in kinds {
                let members: Vec<usize> = (0..n).filter(|&i| class[i] == k).collect();
                if members.len() < 50 {
                    continue;
                }
                let values: Vec<f64> = members.iter().map(|&i| x[i]).collect();
                let (_, spread) = centre(&every(&values, sample));
                if spread > 0.0 {
                    for &i in &members {
                        x[i] /= spread;
                    }
                }
            }
        }
        let median = median(&every(&x, sample));
        // the totals in their own pass, in four lanes (one running sum is a chain of
        // additions a sample: 1.2e6 samples, about 2 ms), so that they stay in registers
        // instead of beside the heap's state in memory
        let (mut total4, mut squares4) = ([0.0f64; 4], [0.0f64; 4]);
        let quads = x.chunks_exact(4);
        let rest = quads.remainder();
        for q in quads {
            for k in 0..4 {
                total4[k] += q[k];
                squares4[k] += q[k] * q[k];
            }
        }
        let total = rest.iter().fold(crate::lanes::total4(total4), |a, &v| a + v);
        let squares = rest
            .iter()
            .fold(crate::lanes::total4(squares4), |a, &v| a + v * v);
        // the `count` largest |x - median|: a min-heap of the best so far
        let mut heap: BinaryHeap<Reverse<(u64, usize)>> = BinaryHeap::with_capacity(count + 1);
        let key = |v: f64| (v - median).abs().to_bits(); // non-negative floats order as their bits
        for (run, values) in x.chunks(SCAN_RUN).enumerate() {
            // a full heap takes none of a run whose largest key does not pass its least
            if heap.len() == count {
                let top = values.iter().fold(0u64, |m, &v| m.max(key(v)));
                if heap.peek().is_some_and(|Reverse((k, _))| top <= *k) {
                    continue;
                }
            }
            for (j, &v) in values.iter().enumerate() {
                let (key, i) = (key(v), run * SCAN_RUN + j);
                if heap.len() < count {
                    heap.push(Reverse((key, i)));
                } else if heap.peek().is_some_and(|Reverse((k, _))| key > *k) {
                    heap.pop();
                    heap.push(Reverse((key, i)));
                }
            }
        }
        let mut candidates: Vec<(usize, f64)> =
            heap.into_iter().map(|Reverse((_, i))| (i, x[i])).collect();
        candidates.sort_by(|a, b| (b.1 - median).abs().total_cmp(&(a.1 - median).abs()));
        Ok(SpikeScan {
            candidates,
            total,
            squares,
            median,
        })
    }
}

/// `x_i` less the mean of the clipped `x` over `[i - h, i + h]` (`window = 2 h + 1`), every
/// `x` by `unit` (a power of two) first, the window held inside the record at its ends
/// (`x.len() >= window`): a running sum over a window sliding by one. The window's clipped
/// values are kept in order in `buf` (its first `window`), each run's entering ones written
/// after them, so that every step's difference `entering - leaving` is made off the sum's
/// chain (they vectorise) and only the additions stay in turn; `x` is overwritten behind
/// the window. The same operations in the same
/// order as one step at a time (`tests::level_in_steps`).
#[inline(always)]
fn less_moving_level(x: &mut [f64], window: usize, unit: f64, clip: impl Fn(f64) -> f64) {
    let n = x.len();
    let h = window / 2;
    let wf = window as f64;
    let mut buf = vec![0.0f64; window + SCAN_RUN];
    for (b, &v) in buf.iter_mut().zip(&x[..window]) {
        *b = clip(v * unit);
    }
    let mut sum: f64 = buf[..window].iter().sum();
    let mut start = 0usize;
    let mut sums = [0.0f64; SCAN_RUN];
    let mut delta = [0.0f64; SCAN_RUN];
    for run in (0..n).step_by(SCAN_RUN) {
        let end = (run + SCAN_RUN).min(n);
        // the run's steps: the window moves to start at min(i - h, n - window) by its last i
        let steps = (end - 1).saturating_sub(h).min(n - window) - start;
        // (every x they read lies past the run: not yet overwritten)
        for (b, &v) in buf[window..window + steps]
            .iter_mut()
            .zip(&x[start + window..start + window + steps])
        {
            *b = clip(v * unit);
        }
        for (k, dk) in delta[..steps].iter_mut().enumerate() {
            *dk = buf[window + k] - buf[k];
        }
        if run >= h && end - 1 - h <= n - window && run - h == start + 1 {
            // (inside the record the window moves by one a sample: one addition each, in a
            // loop without the bounds of the general one below, the same additions)
            for (s, &dk) in sums.iter_mut().zip(&delta[..end - run]) {
                sum += dk;
                *s = sum;
            }
        } else {
            let mut k = 0;
            for (i, s) in (run..end).zip(sums.iter_mut()) {
                let want = i.saturating_sub(h).min(n - window) - start;
                while k < want {
                    sum += delta[k];
                    k += 1;
                }
                *s = sum;
            }
        }
        start += steps;
        buf.copy_within(steps..steps + window, 0);
        for (v, s) in x[run..end].iter_mut().zip(&sums) {
            *v = *v * unit - s / wf;
        }
    }
}

/// Positions of `spike_scan`'s moving mean whose window sums are made before their
/// divisions and subtractions (which then vectorise, off the sum's chain), and of its
/// search for the farthest values whose largest distance is compared with the kept ones
/// before any is taken one by one.
const SCAN_RUN: usize = 256;

#[cfg(test)]
mod tests {
    use super::*;

    /// The quantiles by selection equal those of a sort (numpy's linear rule), ties and
    /// signed zeros included, at every small size.
    #[test]
    fn quantiles_equal_the_sorted_ones() {
        let mut state = 7u64;
        // every small size (sorted directly), then sizes the buckets split (mixed signs and
        // ties; a spike far out; heavy ties of few values; one value; both float ends)
        let sizes = (1..200usize).map(|n| (n, 0)).chain(
            [1025usize, 4096, 20_001, 120_000]
                .into_iter()
                .flat_map(|n| (0..5).map(move |kind| (n, kind))),
        );
        for (n, kind) in sizes {
            let v: Vec<f64> = (0..n)
                .map(|i| {
                    state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
                    let u = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                    match (kind, state >> 61) {
                        (0, 0) => 0.0,
                        (0, 1) => -0.0,
                        (0, 2) => 1.5,
                        (0, _) => u,
                        (1, _) if i == n / 3 => 1e300,
                        (1, _) => 7.1 + 1e-9 * u,
                        (2, s) => (s % 3) as f64,
                        (3, _) => 2.5,
                        (_, s) if s < 2 => f64::MAX * if s == 0 { 1.0 } else { -1.0 },
                        _ => u * 1e-300,
                    }
                })
                .collect();
            let mut sorted = v.clone();
            sorted.sort_by(|a, b| a.total_cmp(b));
            let q = |p: f64| {
                let pos = p * (n - 1) as f64;
                let lo = pos.floor() as usize;
                let hi = (lo + 1).min(n - 1);
                let (frac, diff) = (pos - pos.floor(), sorted[hi] - sorted[lo]);
                if frac >= 0.5 {
                    sorted[hi] - diff * (1.0 - frac)
                } else {
                    sorted[lo] + frac * diff
                }
            };
            let (lo, mid, hi) = quantiles(&v, true);
            let bits = |x: f64| x.to_bits();
            assert_eq!(
                (bits(lo), bits(mid), bits(hi)),
                (bits(q(0.02)), bits(q(0.5)), bits(q(0.98))),
                "n = {n}, kind {kind}"
            );
            assert_eq!(median(&v).to_bits(), q(0.5).to_bits(), "n = {n}");
        }
    }

    /// The moving level one step at a time (a ring of the window's clipped values), as
    /// `spike_scan` made it before its runs.
    fn level_in_steps(x: &mut [f64], window: usize, clip: impl Fn(f64) -> f64) {
        let n = x.len();
        let h = window / 2;
        let mut ring: Vec<f64> = x[..window].iter().map(|&v| clip(v)).collect();
        let mut sum: f64 = ring.iter().sum();
        let (mut start, mut slot) = (0usize, 0usize);
        let mut sums = vec![0.0; n];
        for (i, s) in sums.iter_mut().enumerate() {
            let want = i.saturating_sub(h).min(n - window);
            while start < want {
                let entering = clip(x[start + window]);
                sum += entering - ring[slot];
                ring[slot] = entering;
                start += 1;
                slot += 1;
                if slot == window {
                    slot = 0;
                }
            }
            *s = sum;
        }
        for (v, s) in x.iter_mut().zip(&sums) {
            *v -= s / window as f64;
        }
    }

    /// The moving level by runs is the one made a step at a time, bit for bit: windows
    /// shorter and longer than a run, records of one window up to several runs, clipped
    /// values among them.
    #[test]
    fn moving_level_by_runs_equals_the_steps() {
        let mut state = 11u64;
        for window in [1usize, 3, 5, 201, 255, 257, 601] {
            for n in [
                window,
                window + 1,
                4 * window,
                SCAN_RUN - 1,
                SCAN_RUN,
                3 * SCAN_RUN + 17,
                5000,
            ] {
                if n < window {
                    continue;
                }
                let x: Vec<f64> = (0..n)
                    .map(|_| {
                        state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
                        ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 3.0 + 0.1
                    })
                    .collect();
                let clip = |v: f64| v.clamp(-0.3, 0.3);
                // (the unit scale applied first, as spike_scan did in a pass of its own)
                let (mut a, mut b) = (x.clone(), crate::scale::scale_all(&x, -2));
                less_moving_level(&mut a, window, 0.25, clip);
                level_in_steps(&mut b, window, clip);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&a), bits(&b), "window {window}, n {n}");
            }
        }
    }

    #[test]
    fn the_moving_level_is_the_window_mean() {
        // a ramp: the level at i is the mean of the window held inside the record
        let n = 50;
        let d: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let t = vec![1.0; n];
        let scan = spike_scan(&d, &t, 5, 0.02, n, 1 << 16).unwrap();
        // x_i = rate - level: 0 in the interior of a ramp, and (i - 2) - i at the first two
        let e = exponent(49.0);
        for &(i, v) in &scan.candidates {
            let want = if i < 2 {
                ldexp(i as f64 - 2.0, -e)
            } else if i > n - 3 {
                ldexp(i as f64 - (n - 3) as f64, -e)
            } else {
                0.0
            };
            assert!((v - want).abs() < 1e-12, "row {i}: {v} vs {want}");
        }
    }

    #[test]
    fn scans_find_what_they_are_for() {
        let t = vec![2.0, 2.5, 2.0, 2.5, 5.0, 2.0, 2.5, 2.5, 2.0];
        let (missing, breaks) = interval_scan(&t, 2, 2.5, 0.02);
        assert_eq!(missing, vec![4]);
        assert!(breaks.contains(&4) && breaks.contains(&7));
        assert_eq!(
            repeated_rows(&[1.0, 1.0, 0.0, 0.0, 2.0], &[1.0; 5]),
            vec![1]
        );
    }

    /// The scans by blocks find every row the row-by-row rules find, at and across the
    /// blocks' edges and with periods that reach into the block before.
    #[test]
    fn block_scans_equal_the_row_rules() {
        let n = 3 * FLAG_BLOCK + 7;
        let mut t: Vec<f64> = (0..n).map(|i| [2.0, 2.5, 2.0, 2.5][i % 4]).collect();
        let mut d: Vec<f64> = (0..n).map(|i| 1.0 + i as f64).collect();
        for &i in &[
            0,
            1,
            FLAG_BLOCK - 1,
            FLAG_BLOCK,
            FLAG_BLOCK + 1,
            2 * FLAG_BLOCK + 3,
            n - 1,
        ] {
            t[i] = 9.0;
            d[i] = d[i - usize::from(i > 0)];
            if i > 0 {
                t[i] = t[i - 1];
            }
        }
        t[FLAG_BLOCK + 2] = 9.0;
        d[5] = 0.0;
        d[6] = 0.0;
        t[6] = t[5];
        for period in [1, 2, 4, 5, FLAG_BLOCK + 3, n + 1] {
            for longest in [2.5, 5.0, 0.0] {
                let (missing, breaks) = interval_scan(&t, period, longest, 0.02);
                let want_missing: Vec<usize> = (0..n).filter(|&i| t[i] / 1.5 > longest).collect();
                let want_breaks: Vec<usize> = (period.max(1)..n)
                    .filter(|&i| {
                        period > 1 && (t[i] - t[i - period]).abs() > 0.02 * t[i].max(t[i - period])
                    })
                    .collect();
                assert_eq!(missing, want_missing, "{period} {longest}");
                assert_eq!(breaks, want_breaks, "{period} {longest}");
            }
        }
        let want: Vec<usize> = (1..n)
            .filter(|&i| d[i] == d[i - 1] && t[i] == t[i - 1] && d[i] != 0.0)
            .collect();
        assert!(want.len() >= 5);
        assert_eq!(repeated_rows(&d, &t), want);
        assert_eq!(repeated_rows(&d[..1], &t[..1]), Vec::<usize>::new());
    }
}

/// The outcome of the generalised ESD test (`esd_test`): the candidates removed in turn
/// (their rows), each one's distance from the mean of the rest in standard deviations of
/// the rest, and how many of the first removed are spikes.
#[derive(Debug, Clone, PartialEq)]
pub struct Esd {
    pub removed: Vec<usize>,
    pub ratios: Vec<f64>,
    pub count: usize,
}

/// Rosner's generalised ESD test over `spike_scan`'s candidates (`x` at `rows`, the sum
/// and the sum of squares of all `n` values): the point farthest from the mean of the rest
/// (always the least or the greatest of them) is removed, up to `limits.len()` times, and
/// the spikes are the points up to the last whose distance exceeds its limit `lambda_i`
/// (docs/theory.md, "Health checks"). O(r) after one stable sort of the candidates.
pub fn esd_test(
    x: &[f64],
    rows: &[usize],
    total: f64,
    squares: f64,
    n: usize,
    limits: &[f64],
) -> Result<Esd> {
    if rows.len() != x.len() {
        return Err(Error::invalid("rows", "needs one row per candidate"));
    }
    // numpy's stable argsort: NaN last, equal values in their order
    let mut order: Vec<usize> = (0..x.len()).collect();
    order.sort_by(|&i, &j| match (x[i].is_nan(), x[j].is_nan()) {
        (false, false) => x[i].partial_cmp(&x[j]).unwrap_or(std::cmp::Ordering::Equal),
        (a, b) => a.cmp(&b),
    });
    let xs: Vec<f64> = order.iter().map(|&i| x[i]).collect();
    let mut out = Esd {
        removed: Vec::new(),
        ratios: Vec::new(),
        count: 0,
    };
    if xs.is_empty() {
        return Ok(out);
    }
    let (mut lo, mut hi) = (0usize, xs.len() - 1);
    let (mut total, mut squares, mut left) = (total, squares, n);
    for (i, &limit) in limits.iter().enumerate().take(xs.len()) {
        if left < 3 {
            break;
        }
        let count = left as f64;
        let mean = total / count;
        let var = (squares - total * total / count) / (count - 1.0);
        if var.is_nan() || var <= 0.0 {
            break;
        }
        // (at most one pick a candidate: hi passes lo only after the last)
        let pick = if (xs[hi] - mean).abs() >= (xs[lo] - mean).abs() {
            let at = hi;
            hi = hi.saturating_sub(1);
            at
        } else {
            lo += 1;
            lo - 1
        };
        let value = xs[pick];
        let ratio = (value - mean).abs() / var.sqrt();
        out.removed.push(rows[order[pick]]);
        out.ratios.push(ratio);
        if ratio > limit {
            out.count = i + 1;
        }
        total -= value;
        squares -= value * value;
        left -= 1;
    }
    Ok(out)
}
