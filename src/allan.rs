//! Overlapping Allan deviation of a uniformly sampled rate (docs/theory.md, "Allan
//! variance"), the computation of `allantools.oadev(rate, rate=1/tau0, data_type="freq")`: the phase is the cumulative sum
//! of the mean-removed rate times tau0 (with a leading 0), and for each averaging factor m
//! `sigma^2 = sum (x_{i+2m} - 2 x_{i+m} + x_i)^2 / (2 (m tau0)^2 (N - 2m))`, N = len(x).

use crate::error::{check_positive, Cancel, Error, Result};

/// numpy's pairwise sum (`np.add.reduce` of a contiguous float64 run, the order its rows
/// and means are summed in): below 8 terms one running sum from -0, to 128 eight running
/// sums combined in pairs and the rest after them, above that halves at a multiple of 8.
pub(crate) fn numpy_sum(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        return a.iter().fold(-0.0, |r, &v| r + v);
    }
    if n <= 128 {
        let mut r = [0.0f64; 8];
        r.copy_from_slice(&a[..8]);
        let whole = n - n % 8;
        for c in a[8..whole].chunks_exact(8) {
            for j in 0..8 {
                r[j] += c[j];
            }
        }
        let res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        return a[whole..].iter().fold(res, |r, &v| r + v);
    }
    let half = n / 2 - (n / 2) % 8;
    numpy_sum(&a[..half]) + numpy_sum(&a[half..])
}

/// The rate over each whole period of `period` samples, `sum dtheta / sum tau` (the
/// remainder left out), and `tau0`, the mean period time (docs/theory.md, "Allan
/// variance"): the numbers of the numpy reshape-and-sum to the bit, in one pass. Near the
/// float range's top the angle sums are taken at a power of two below (exact).
pub fn rate_series(dtheta: &[f64], tau: &[f64], period: usize) -> Result<(Vec<f64>, f64)> {
    if tau.len() != dtheta.len() {
        return Err(Error::invalid(
            "tau",
            format!("has length {} but dtheta has {}", tau.len(), dtheta.len()),
        ));
    }
    if period == 0 {
        return Err(Error::invalid("period", "must be >= 1"));
    }
    let k = dtheta.len() / period;
    if k < 3 {
        return Err(Error::invalid(
            "dtheta",
            format!(
                "{} samples hold {k} period(s) of {period}; at least 3 are needed",
                dtheta.len()
            ),
        ));
    }
    let top = crate::error::check_finite_max("dtheta", dtheta)?;
    crate::error::check_positive_slice("tau", tau)?;
    let shift = if top > 0.0 {
        let bits = usize::BITS - (period - 1).leading_zeros(); // ceil(log2 period)
        (crate::scale::exponent(top) - 1000 + bits as i32).max(0)
    } else {
        0
    };
    let used = k * period;
    // (a short period with no scaling, the common case: its times and rates in one pass)
    let fused = match (shift, period) {
        (0, 2) => Some(period_rates::<2>(&dtheta[..used], &tau[..used])),
        (0, 3) => Some(period_rates::<3>(&dtheta[..used], &tau[..used])),
        (0, 4) => Some(period_rates::<4>(&dtheta[..used], &tau[..used])),
        (0, 6) => Some(period_rates::<6>(&dtheta[..used], &tau[..used])),
        _ => None,
    };
    let (rate, time) = match fused {
        Some((rate, time)) => (Some(rate), time),
        None => (
            None,
            tau[..used].chunks_exact(period).map(numpy_sum).collect(),
        ),
    };
    let tau0 = numpy_sum(&time) / k as f64;
    if !tau0.is_finite() {
        return Err(Error::invalid(
            "tau",
            "the period times overflow the float range; express tau in a larger unit",
        ));
    }
    let (low, high) = (crate::lanes::min_of(&time), crate::lanes::max_of(&time));
    if high - low > 0.01 * tau0 {
        return Err(Error::invalid(
            "tau",
            format!(
                "the periods of {period} samples differ in time by {:.1}%; the series would not \
                 be uniformly sampled",
                100.0 * (high - low) / tau0
            ),
        ));
    }
    let rate: Vec<f64> = rate.unwrap_or_else(|| {
        dtheta[..used]
            .chunks_exact(period)
            .zip(&time)
            .map(|(angle, &t)| {
                if shift == 0 {
                    numpy_sum(angle) / t
                } else {
                    let scaled: Vec<f64> = angle
                        .iter()
                        .map(|&v| crate::scale::ldexp(v, -shift))
                        .collect();
                    crate::scale::ldexp(numpy_sum(&scaled) / t, shift)
                }
            })
            .collect()
    });
    if !crate::error::all_finite_from(&rate, f64::NEG_INFINITY, false) {
        return Err(Error::invalid(
            "dtheta",
            "the rate (dtheta / tau) leaves the float range; express dtheta and tau in other units",
        ));
    }
    Ok((rate, tau0))
}

/// `rate_series`'s rates and period times for a period of `P < 8` samples (numpy's sum of
/// so few terms is one running sum from -0): the same numbers as its two passes, in one.
fn period_rates<const P: usize>(dtheta: &[f64], tau: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let (angles, _) = dtheta.as_chunks::<P>();
    let (times, _) = tau.as_chunks::<P>();
    let mut rate = Vec::with_capacity(angles.len());
    let mut time = Vec::with_capacity(angles.len());
    for (a, t) in angles.iter().zip(times) {
        let period_time = t.iter().fold(-0.0, |r, &v| r + v);
        rate.push(a.iter().fold(-0.0, |r, &v| r + v) / period_time);
        time.push(period_time);
    }
    (rate, time)
}

/// One deviation point: `(adev, number of terms)`.
pub type Point = (f64, usize);

/// `(adev, number of terms)` for every averaging factor of `ms`.
pub fn oadev(rate: &[f64], tau0: f64, ms: &[usize], cancel: &Cancel) -> Result<Vec<Point>> {
    Ok(oadev_with_phase(rate, tau0, ms, cancel)?.0)
}

/// `oadev`, and the phase it was computed from: `[0, cumsum(rate - mean)]` in units of tau0
/// at unit scale (what the noise identification of `stability` reads).
pub fn oadev_with_phase(
    rate: &[f64],
    tau0: f64,
    ms: &[usize],
    cancel: &Cancel,
) -> Result<(Vec<Point>, Vec<f64>)> {
    check_positive("tau0", std::iter::once(&tau0))?;
    if rate.len() < 3 {
        return Err(Error::invalid(
            "y",
            format!("needs at least 3 samples, got {}", rate.len()),
        ));
    }
    let len = rate.len() + 1;
    for &m in ms {
        if m == 0 || len <= 2 * m + 1 {
            return Err(Error::invalid(
                "taus",
                format!(
                    "averaging factor {m} needs at least {} samples, the series has {}",
                    2 * m + 1,
                    rate.len()
                ),
            ));
        }
    }
    let (shift, phase) = shift_and_unit_phase(rate, cancel)?;
    let sums = second_difference_sums(&phase, ms, cancel);
    cancel.check()?;
    let out = ms
        .iter()
        .zip(sums)
        .map(|(&m, s)| {
            let n = len - 2 * m;
            let dev = (s / (2.0 * n as f64)).sqrt() / m as f64;
            (crate::scale::ldexp(dev, shift), n)
        })
        .collect();
    Ok((out, phase))
}

/// The sums of one rate pass: `max |y|` and, per SCAN_BLOCK block, `sum (y - c)` about the
/// first sample `c` (so that a rate's bias costs no digits; see `phase_of`).
struct RateSums {
    reference: f64,
    blocks: Vec<f64>,
}

/// The power of two that brings `rate` (at least 3 finite samples) to order one, and when
/// no scaling is needed the block sums about the first sample (one parallel pass over fixed
/// blocks, so nothing depends on the thread count; the phase's mean and block offsets come
/// from these sums, so the phase pass is the rate's only other read).
fn rate_scale_and_sums(rate: &[f64]) -> Result<(i32, Option<RateSums>)> {
    if rate.len() < 3 {
        return Err(Error::invalid(
            "y",
            format!("needs at least 3 samples, got {}", rate.len()),
        ));
    }
    let reference = rate[0];
    let blocks = block_map(rate, |b| max_abs_and_sum(b, reference));
    let sums_finite = blocks.iter().all(|b| b.0.is_finite() && b.1.is_finite());
    let max_abs = if sums_finite {
        blocks.iter().fold(0.0f64, |m, b| m.max(b.0))
    } else {
        // a NaN or infinity, or sums of finite values beyond f64 (which need a scale)
        crate::error::check_finite_max("y", rate)?
    };
    let shift = crate::scale::shift_for(max_abs);
    Ok((
        shift,
        (shift == 0).then(|| RateSums {
            reference,
            blocks: blocks.into_iter().map(|b| b.1).collect(),
        }),
    ))
}

/// `RateSums` of an already scaled rate.
fn block_sums(rate: &[f64]) -> RateSums {
    let reference = rate[0];
    RateSums {
        reference,
        blocks: block_map(rate, |b| max_abs_and_sum(b, reference).1),
    }
}

/// `f` of every SCAN_BLOCK block of `rate`, in block order (in parallel, the calling thread
/// included: `par::map`).
fn block_map<R: Send>(rate: &[f64], f: impl Fn(&[f64]) -> R + Sync) -> Vec<R> {
    crate::par::map(rate.len().div_ceil(SCAN_BLOCK), |b| {
        f(&rate[b * SCAN_BLOCK..((b + 1) * SCAN_BLOCK).min(rate.len())])
    })
}

simd_dispatch! {
    /// `(max |v|, sum (v - reference))` of one block, in four lanes; a NaN or infinity
    /// makes the sum non-finite (the max alone may miss a NaN).
    fn max_abs_and_sum(values: &[f64], reference: f64) -> (f64, f64) = max_abs_and_sum_generic
}

#[inline(always)]
fn max_abs_and_sum_generic(values: &[f64], reference: f64) -> (f64, f64) {
    let (mut top, mut sum) = ([0.0f64; 4], [0.0f64; 4]);
    let mut chunks = values.chunks_exact(4);
    for c in &mut chunks {
        for l in 0..4 {
            let a = c[l].abs();
            // a select, not f64::max: one vector max instruction (NaN is caught by the sum)
            top[l] = if a > top[l] { a } else { top[l] };
            sum[l] += c[l] - reference;
        }
    }
    let mut top = top.iter().fold(0.0f64, |m, &t| if t > m { t } else { m });
    let mut sum = crate::lanes::total4(sum);
    for &v in chunks.remainder() {
        let a = v.abs();
        top = if a > top { a } else { top };
        sum += v - reference;
    }
    (top, sum)
}

/// The phase of `rate / 2^shift` in units of tau0, `[0, cumsum(rate - mean)]`: tau0 cancels
/// in every deviation, and a rate far from order one is brought to it by a power of two,
/// put back at the end (docs/theory.md, "Scale").
pub(crate) fn unit_phase(rate: &[f64], shift: i32, cancel: &Cancel) -> Result<Vec<f64>> {
    let rate = crate::scale::scaled(rate, shift);
    let phase = phase_of(&rate, &block_sums(&rate), cancel);
    cancel.check()?;
    Ok(phase)
}

/// `(shift, unit_phase)`, the shift's pass also giving the block sums.
pub(crate) fn shift_and_unit_phase(rate: &[f64], cancel: &Cancel) -> Result<(i32, Vec<f64>)> {
    match rate_scale_and_sums(rate)? {
        (0, Some(sums)) => {
            let phase = phase_of(rate, &sums, cancel);
            cancel.check()?;
            Ok((0, phase))
        }
        (shift, _) => Ok((shift, unit_phase(rate, shift, cancel)?)),
    }
}

/// Rate samples per block of the parallel prefix sum.
const SCAN_BLOCK: usize = 1 << 16;

/// The phase in units of tau0, `x = [0, cumsum(rate - mean)]`, from the sums
/// `S_b = sum (y - c)` of the SCAN_BLOCK blocks of `rate` about its first sample `c`
/// (`RateSums`): the mean is `c + sum S_b / N`, and block `b` starts from
/// `sum_{c < b} (S_c - len_c d)`, `d = mean - c` taken after the mean is rounded (so that
/// the offsets are the sums of the same `y - mean` the blocks add); sums of deviations from
/// the rate's level, so a large bias costs no digits. Each block's running sum of
/// `rate - mean` is then written once, from its offset, into memory that is not zeroed first
/// (a fixed split, so the result does not depend on the thread count).
fn phase_of(rate: &[f64], sums: &RateSums, cancel: &Cancel) -> Vec<f64> {
    let mean = sums.reference + sums.blocks.iter().sum::<f64>() / rate.len() as f64;
    let excess = mean - sums.reference;
    let mut offsets = Vec::with_capacity(sums.blocks.len());
    let mut running = 0.0;
    for (&s, block) in sums.blocks.iter().zip(rate.chunks(SCAN_BLOCK)) {
        offsets.push(running);
        running += s - block.len() as f64 * excess;
    }
    let len = rate.len() + 1;
    let mut phase: Vec<f64> = Vec::with_capacity(len);
    let out = &mut phase.spare_capacity_mut()[..len];
    out[0].write(0.0);
    crate::par::for_each_chunk(&mut out[1..], SCAN_BLOCK, |b, out| {
        if cancel.is_set() {
            // still written: the caller reads the cancel flag, not the values
            out.iter_mut().for_each(|x| {
                x.write(0.0);
            });
            return;
        }
        let block = &rate[b * SCAN_BLOCK..][..out.len()];
        let mut acc = offsets[b];
        for (x, y) in out.iter_mut().zip(block) {
            acc += y - mean;
            x.write(acc);
        }
    });
    // SAFETY: out[0] and every chunk of out[1..] (which cover it, one rate block each) were
    // written above, so all `len` elements are initialised.
    unsafe { phase.set_len(len) };
    phase
}

/// Samples of `i` per cache block: every averaging factor is summed over one block before
/// the next, so the shifted streams `x[i + m]`, `x[i + 2m]` of all factors are read while
/// the block is in cache (octave factors share them: `2m` of one is `m` of the next; factors
/// up to ~10^4 fit the whole window in L2), instead of three full passes per factor. 1024:
/// one factor's streams (up to 4 x 8 KB) stay in L1 while it is summed, and the next
/// factor's, when close, find theirs there (single-thread, 2e6 samples, 84 factors: OHDEV
/// 57.5 -> 54 ms against 4096; the others unchanged).
pub(crate) const BLOCK: usize = 1024;
/// Blocks per parallel task (131072 samples); a fixed split, so the sums do not depend on
/// the thread count.
pub(crate) const BLOCKS_PER_TASK: usize = 128;

/// Factors summed together by `factor_group_dispatch`: CHAIN factors keep their 2 CHAIN
/// accumulators in vector registers and read `x[i]` once for all; doubling factors `m, 2m,
/// .., 2^(CHAIN - 1) m` read CHAIN + 2 streams (`x[i + 2^k m]` is `x[i + 2m']` of one and
/// `x[i + m']` of the next) instead of 3 CHAIN.
const CHAIN: usize = 4;

/// `sum_i (x[i+2m] - 2 x[i+m] + x[i])^2` over `i < len(x) - 2m`, for every `m` of `ms`
/// (each `2m < len(x)`). Over each full block the factors are summed CHAIN at a time
/// (`factor_group_dispatch`; runs of doubling factors, such as the octave taus, first),
/// the rest one by one; both give a factor the same lanes in the same order, so the sums
/// do not depend on which other factors were asked for.
fn second_difference_sums(x: &[f64], ms: &[usize], cancel: &Cancel) -> Vec<f64> {
    let len = x.len();
    let terms = |m: usize| len - 2 * m;
    let one = |start: usize, end: usize, m: usize| {
        block_sum_dispatch(
            &x[start..end],
            &x[start + m..end + m],
            &x[start + 2 * m..end + 2 * m],
        )
    };
    let (mut groups, single) = doubling_chains(ms);
    let mut single_chunks = single.chunks_exact(CHAIN);
    groups.extend(single_chunks.by_ref().map(|c| {
        let mut group = [0; CHAIN];
        group.copy_from_slice(c);
        group
    }));
    let rest = single_chunks.remainder();
    blocked_sums_with(
        ms.len(),
        longest(ms, terms),
        |start, emit| {
            for group in &groups {
                // a group (ascending) needs a full block of its longest factor
                if start + BLOCK <= terms(ms[group[CHAIN - 1]]) {
                    let sums = factor_group_dispatch(x, start, group.map(|i| ms[i]));
                    group.iter().zip(sums).for_each(|(&i, s)| emit(i, s));
                    continue;
                }
                for &i in group {
                    let end = (start + BLOCK).min(terms(ms[i]));
                    if start < end {
                        emit(i, one(start, end, ms[i]));
                    }
                }
            }
            for &i in rest {
                let end = (start + BLOCK).min(terms(ms[i]));
                if start < end {
                    emit(i, one(start, end, ms[i]));
                }
            }
        },
        cancel,
    )
}

/// The indices of `ms` split into runs of CHAIN factors `m, 2m, 4m, ..` (taken from the
/// smallest factor up) and the rest, ascending.
fn doubling_chains(ms: &[usize]) -> (Vec<[usize; CHAIN]>, Vec<usize>) {
    let index: std::collections::HashMap<usize, usize> =
        ms.iter().enumerate().map(|(i, &m)| (m, i)).collect();
    let mut order: Vec<usize> = (0..ms.len()).collect();
    order.sort_by_key(|&i| ms[i]);
    let mut used = vec![false; ms.len()];
    let (mut chains, mut single) = (Vec::new(), Vec::new());
    for &i in &order {
        if used[i] {
            continue;
        }
        let mut run = vec![i];
        while run.len() < CHAIN {
            let next = ms[*run.last().unwrap_or(&i)].checked_mul(2);
            match next.and_then(|m| index.get(&m)) {
                Some(&j) if !used[j] => run.push(j),
                _ => break,
            }
        }
        if run.len() == CHAIN {
            run.iter().for_each(|&j| used[j] = true);
            let mut chain = [0; CHAIN];
            chain.copy_from_slice(&run);
            chains.push(chain);
        } else {
            used[i] = true;
            single.push(i);
        }
    }
    (chains, single)
}

/// `block_sum` of the full block at `start` for CHAIN factors together, on the fastest
/// kernel this CPU has: factor `k` reads `x[i]`, `x[i + m_k]`, `x[i + 2 m_k]` with the same
/// lanes and operations as `block_sum` (a full block has no tail), so the same values.
/// Doubling factors (`m_{k+1} = 2 m_k`) share their streams. Needs
/// `start + 2 m_k + BLOCK <= len(x)`.
fn factor_group_dispatch(x: &[f64], start: usize, ms: [usize; CHAIN]) -> [f64; CHAIN] {
    let view = |o: usize| &x[o..o + BLOCK];
    let a = view(start);
    let pairs: [[&[f64]; 2]; CHAIN] = ms.map(|m| [view(start + m), view(start + 2 * m)]);
    let doubling = ms.windows(2).all(|w| w[1] == 2 * w[0]);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU supports AVX-512F, checked just above.
        return unsafe { factor_group_avx512(a, &pairs, doubling) };
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { factor_group_avx2(a, &pairs, doubling) };
    }
    let _ = doubling;
    factor_group_generic(a, &pairs)
}

/// `factor_group_dispatch` on any CPU: `pairs[k]` are `x[i + m_k]` and `x[i + 2 m_k]`
/// beside `a = x[i]`, each BLOCK long.
fn factor_group_generic(a: &[f64], pairs: &[[&[f64]; 2]; CHAIN]) -> [f64; CHAIN] {
    let mut lanes = [[0.0f64; SUM_LANES]; CHAIN];
    for base in (0..BLOCK).step_by(SUM_LANES) {
        for (lane, [b, c]) in lanes.iter_mut().zip(pairs) {
            for l in 0..SUM_LANES {
                let v = c[base + l] - 2.0 * b[base + l] + a[base + l];
                lane[l] += v * v;
            }
        }
    }
    lanes.map(crate::lanes::total8)
}

/// The same with AVX2 intrinsics: lanes 0..4 and 4..8 of each factor in two registers,
/// and the generic kernel's operations in its order (no FMA), so bit-identical results;
/// for doubling factors `x[i + 2 m_k]` is loaded once, as the next factor's `x[i + m]`.
/// LLVM vectorises the generic loop across the factors instead of along the data (3x
/// slower than one factor at a time), hence the intrinsics.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn factor_group_avx2(
    a: &[f64],
    pairs: &[[&[f64]; 2]; CHAIN],
    doubling: bool,
) -> [f64; CHAIN] {
    use std::arch::x86_64::*;
    let (ap, ptr) = block_pointers(a, pairs);
    let two = _mm256_set1_pd(2.0);
    let mut acc = [[_mm256_setzero_pd(); 2]; CHAIN];
    for base in (0..BLOCK).step_by(SUM_LANES) {
        // SAFETY: base + SUM_LANES <= BLOCK <= every stream's length (`block_pointers`).
        let load = |p: *const f64| unsafe {
            [
                _mm256_loadu_pd(p.add(base)),
                _mm256_loadu_pd(p.add(base + 4)),
            ]
        };
        let a = load(ap);
        let mut b = load(ptr[0][0]);
        for (k, acc) in acc.iter_mut().enumerate() {
            let c = load(ptr[k][1]);
            for h in 0..2 {
                let v = _mm256_add_pd(_mm256_sub_pd(c[h], _mm256_mul_pd(two, b[h])), a[h]);
                acc[h] = _mm256_add_pd(acc[h], _mm256_mul_pd(v, v));
            }
            if k + 1 < CHAIN {
                b = if doubling { c } else { load(ptr[k + 1][0]) };
            }
        }
    }
    acc.map(|[lo, hi]| {
        let mut lanes = [0.0f64; SUM_LANES];
        // SAFETY: lanes holds 2 x 4 f64.
        unsafe {
            _mm256_storeu_pd(lanes.as_mut_ptr(), lo);
            _mm256_storeu_pd(lanes.as_mut_ptr().add(4), hi);
        }
        crate::lanes::total8(lanes)
    })
}

/// The start pointers of the group kernels' streams, each checked to hold a block (so
/// that their loads at `base + lane < BLOCK` stay inside).
#[cfg(target_arch = "x86_64")]
fn block_pointers(
    a: &[f64],
    pairs: &[[&[f64]; 2]; CHAIN],
) -> (*const f64, [[*const f64; 2]; CHAIN]) {
    assert!(
        a.len() >= BLOCK && pairs.iter().flatten().all(|s| s.len() >= BLOCK),
        "streams shorter than a block"
    );
    (a.as_ptr(), pairs.map(|p| p.map(|s| s.as_ptr())))
}

/// `factor_group_avx2` on AVX-512: the eight lanes of a factor in one register (lane `l`
/// takes the terms `l mod 8`, as there), so half the loads and the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn factor_group_avx512(
    a: &[f64],
    pairs: &[[&[f64]; 2]; CHAIN],
    doubling: bool,
) -> [f64; CHAIN] {
    use std::arch::x86_64::*;
    let (ap, ptr) = block_pointers(a, pairs);
    let two = _mm512_set1_pd(2.0);
    let mut acc = [_mm512_setzero_pd(); CHAIN];
    for base in (0..BLOCK).step_by(SUM_LANES) {
        // SAFETY: base + SUM_LANES <= BLOCK <= every stream's length (`block_pointers`).
        let load = |p: *const f64| unsafe { _mm512_loadu_pd(p.add(base)) };
        let a = load(ap);
        let mut b = load(ptr[0][0]);
        for (k, acc) in acc.iter_mut().enumerate() {
            let c = load(ptr[k][1]);
            let v = _mm512_add_pd(_mm512_sub_pd(c, _mm512_mul_pd(two, b)), a);
            *acc = _mm512_add_pd(*acc, _mm512_mul_pd(v, v));
            if k + 1 < CHAIN {
                b = if doubling { c } else { load(ptr[k + 1][0]) };
            }
        }
    }
    acc.map(|lanes_register| {
        let mut lanes = [0.0f64; SUM_LANES];
        // SAFETY: lanes holds 8 f64.
        unsafe { _mm512_storeu_pd(lanes.as_mut_ptr(), lanes_register) };
        crate::lanes::total8(lanes)
    })
}

/// The traversal both `blocked_sums` and `blocked_map` make: the blocks `[start, end)` of
/// `0..terms(m)` (`start = b BLOCK`) in tasks of BLOCKS_PER_TASK blocks, every factor
/// evaluated on one cache block before the next, so the shifted streams of all factors are
/// read while the block is in cache; a fixed split, so nothing depends on the thread count.
/// `block(start, emit)` emits `(i, value)` for the factors `ms[i]` of the block at `start`
/// (`each_factor`: `kernel(start, end, ms[i])`); `visit(state, i, value)` gets them in
/// block order. Returns each task's state, in task order.
fn blocked_tasks<B, S, V>(
    longest: usize,
    block: B,
    new: impl Fn() -> S + Sync,
    visit: V,
    cancel: &Cancel,
) -> Vec<S>
where
    B: Fn(usize, &mut dyn FnMut(usize, f64)) + Sync,
    S: Send,
    V: Fn(&mut S, usize, f64) + Sync,
{
    task_blocks(
        longest,
        new,
        |state, start| block(start, &mut |i, v| visit(state, i, v)),
        cancel,
    )
}

/// The tasks of `blocked_tasks`: `step(state, start)` for the block starts of
/// `0..longest` in BLOCKS_PER_TASK-block tasks, in order within a task, each task with its
/// own `new()` state (which may carry a value from one block to the next); the states in
/// task order. The calling thread takes tasks at once and pool threads join as they wake
/// (`par::map`; a record of one task never wakes the pool).
pub(crate) fn task_blocks<S, F>(
    longest: usize,
    new: impl Fn() -> S + Sync,
    step: F,
    cancel: &Cancel,
) -> Vec<S>
where
    S: Send,
    F: Fn(&mut S, usize) + Sync,
{
    let tasks = longest.div_ceil(BLOCK * BLOCKS_PER_TASK);
    crate::par::map(tasks, |task| {
        let mut state = new();
        if !cancel.is_set() {
            let first = task * BLOCKS_PER_TASK * BLOCK;
            let last = (first + BLOCKS_PER_TASK * BLOCK).min(longest);
            for start in (first..last).step_by(BLOCK) {
                step(&mut state, start);
            }
        }
        state
    })
}

/// The `block` of `blocked_tasks` that evaluates `kernel(start, end, m)` for every factor
/// `m` of `ms` whose range `0..terms(m)` reaches the block.
fn each_factor<'a, T, K>(
    ms: &'a [usize],
    terms: &'a T,
    kernel: &'a K,
) -> impl Fn(usize, &mut dyn FnMut(usize, f64)) + Sync + 'a
where
    T: Fn(usize) -> usize + Sync,
    K: Fn(usize, usize, usize) -> f64 + Sync,
{
    move |start: usize, emit: &mut dyn FnMut(usize, f64)| {
        for (i, &m) in ms.iter().enumerate() {
            let end = (start + BLOCK).min(terms(m));
            if start < end {
                emit(i, kernel(start, end, m));
            }
        }
    }
}

/// The longest range `0..terms(m)` of the factors of `ms`.
pub(crate) fn longest(ms: &[usize], terms: impl Fn(usize) -> usize) -> usize {
    ms.iter().map(|&m| terms(m)).max().unwrap_or(0)
}

/// For every `m` of `ms`, `sum` of `kernel(start, end, m)` over the blocks of `0..terms(m)`
/// (see `blocked_tasks`), added in block order within each task and the tasks in order:
/// `tasks x len(ms)` partial sums held, not one per block (which for 10^4 factors of 10^7
/// samples was 200 MB).
pub(crate) fn blocked_sums<T, K>(ms: &[usize], terms: T, kernel: K, cancel: &Cancel) -> Vec<f64>
where
    T: Fn(usize) -> usize + Sync,
    K: Fn(usize, usize, usize) -> f64 + Sync,
{
    let block = each_factor(ms, &terms, &kernel);
    blocked_sums_with(ms.len(), longest(ms, &terms), block, cancel)
}

/// `blocked_sums` of any `block` over `factors` factors (see `blocked_tasks`).
fn blocked_sums_with<B>(factors: usize, longest: usize, block: B, cancel: &Cancel) -> Vec<f64>
where
    B: Fn(usize, &mut dyn FnMut(usize, f64)) + Sync,
{
    let partials = blocked_tasks(
        longest,
        block,
        || vec![0.0; factors],
        |sums: &mut Vec<f64>, i, v| sums[i] += v,
        cancel,
    );
    (0..factors)
        .map(|i| partials.iter().map(|p| p[i]).sum())
        .collect()
}

/// For every `m` of `ms`, `kernel(start, end, m)` of every block of `0..terms(m)` (see
/// `blocked_tasks`), in block order.
pub(crate) fn blocked_map<T, K>(ms: &[usize], terms: T, kernel: K, cancel: &Cancel) -> Vec<Vec<f64>>
where
    T: Fn(usize) -> usize + Sync,
    K: Fn(usize, usize, usize) -> f64 + Sync,
{
    let partials = blocked_tasks(
        longest(ms, &terms),
        each_factor(ms, &terms, &kernel),
        || vec![Vec::with_capacity(BLOCKS_PER_TASK); ms.len()],
        |values: &mut Vec<Vec<f64>>, i, v| values[i].push(v),
        cancel,
    );
    let mut values: Vec<Vec<f64>> = ms
        .iter()
        .map(|&m| Vec::with_capacity(terms(m).div_ceil(BLOCK)))
        .collect();
    for p in partials {
        values
            .iter_mut()
            .zip(p)
            .for_each(|(v, part)| v.extend(part));
    }
    values
}

/// `sum (x2 - 2 x1 + x0)` of three equal-length views, in 4 lanes (for `family`).
pub(crate) fn second_difference_plain_sum(x0: &[f64], x1: &[f64], x2: &[f64]) -> f64 {
    second_difference_lanes(x0, x1, x2, |v| v)
}

/// Independent partial sums of the difference kernels.
pub(crate) const SUM_LANES: usize = 8;

/// `sum f(x2 - 2 x1 + x0)` in SUM_LANES lanes over the common length (`chunks_exact`, so that the
/// loop has no bounds checks and vectorises).
#[inline(always)]
fn second_difference_lanes(x0: &[f64], x1: &[f64], x2: &[f64], f: impl Fn(f64) -> f64) -> f64 {
    let n = x0.len().min(x1.len()).min(x2.len());
    let (x0, x1, x2) = (&x0[..n], &x1[..n], &x2[..n]);
    // 8 lanes: two vector accumulators, so that the adds do not wait on one another
    let mut lanes = [0.0f64; SUM_LANES];
    for ((a, b), c) in x0
        .chunks_exact(SUM_LANES)
        .zip(x1.chunks_exact(SUM_LANES))
        .zip(x2.chunks_exact(SUM_LANES))
    {
        for l in 0..SUM_LANES {
            lanes[l] += f(c[l] - 2.0 * b[l] + a[l]);
        }
    }
    let mut s = crate::lanes::total8(lanes);
    for i in n - n % SUM_LANES..n {
        s += f(x2[i] - 2.0 * x1[i] + x0[i]);
    }
    s
}

/// `sum (x2 - 2 x1 + x0)^2` of three equal-length views (for `family`).
pub(crate) fn second_difference_block(x0: &[f64], x1: &[f64], x2: &[f64]) -> f64 {
    block_sum_dispatch(x0, x1, x2)
}

simd_dispatch! {
    /// `block_sum` on the widest vectors the CPU has.
    fn block_sum_dispatch(x0: &[f64], x1: &[f64], x2: &[f64]) -> f64 = block_sum
}

/// `sum (x2 - 2 x1 + x0)^2` in 4 lanes (equal lengths).
#[inline(always)]
fn block_sum(x0: &[f64], x1: &[f64], x2: &[f64]) -> f64 {
    second_difference_lanes(x0, x1, x2, |v| v * v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn period_rates_are_the_two_pass_sums() {
        let n = 4099;
        let d: Vec<f64> = (0..n)
            .map(|i| ((i * 7919) % 1009) as f64 * 1e-3 - 0.37)
            .collect();
        let t: Vec<f64> = (0..n).map(|i| 2.4 + 0.15 * (i % 2) as f64).collect();
        let check = |p: usize, (rate, time): (Vec<f64>, Vec<f64>)| {
            let used = (n / p) * p;
            let want_time: Vec<f64> = t[..used].chunks_exact(p).map(numpy_sum).collect();
            let want_rate: Vec<f64> = d[..used]
                .chunks_exact(p)
                .zip(&want_time)
                .map(|(a, &w)| numpy_sum(a) / w)
                .collect();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&time), bits(&want_time), "period {p}");
            assert_eq!(bits(&rate), bits(&want_rate), "period {p}");
        };
        let cut = |p: usize| (n / p) * p;
        check(2, period_rates::<2>(&d[..cut(2)], &t[..cut(2)]));
        check(3, period_rates::<3>(&d[..cut(3)], &t[..cut(3)]));
        check(4, period_rates::<4>(&d[..cut(4)], &t[..cut(4)]));
        check(6, period_rates::<6>(&d[..cut(6)], &t[..cut(6)]));
    }

    #[test]
    fn white_rate_noise_falls_as_one_over_sqrt_tau() {
        // a deterministic +-1 pseudo-random sequence
        let mut state = 12345u64;
        let y: Vec<f64> = (0..100_000)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                if state & 1 == 0 {
                    1.0
                } else {
                    -1.0
                }
            })
            .collect();
        let dev = oadev(&y, 1.0, &[1, 16, 256], &Cancel::new()).unwrap();
        for (m, (d, _)) in [1.0f64, 16.0, 256.0].iter().zip(&dev) {
            assert!((d * m.sqrt() - 1.0).abs() < 0.1, "m={m} dev={d}");
        }
        assert_eq!(
            oadev(&y[..10], 1.0, &[5], &Cancel::new())
                .unwrap_err()
                .arg(),
            "taus"
        );
    }

    #[test]
    fn blocked_phase_is_the_running_sum_on_any_thread_count() {
        let rate: Vec<f64> = (0..3 * SCAN_BLOCK + 11)
            .map(|i| ((i * 31) % 17) as f64 - 8.0)
            .collect();
        let mean = rate.iter().sum::<f64>() / rate.len() as f64;
        let phase = phase_of(&rate, &block_sums(&rate), &Cancel::new());
        let mut acc = 0.0;
        assert_eq!(phase[0], 0.0);
        for (i, y) in rate.iter().enumerate() {
            acc += y - mean;
            assert!((phase[i + 1] - acc).abs() < 1e-9, "i = {i}");
        }
        let one_thread =
            crate::par::on_one_thread(|| phase_of(&rate, &block_sums(&rate), &Cancel::new()));
        assert_eq!(one_thread, phase);
    }

    #[test]
    fn phase_under_a_large_bias_is_the_exact_running_sum() {
        // a rate-biased record: 1e8 plus milli-units; every y - mean is exact (Sterbenz), so
        // the phase must be the running sum of those differences to the rounding of its own
        // size, block offsets included
        let rate: Vec<f64> = (0..3 * SCAN_BLOCK + 11)
            .map(|i| 1e8 + (((i * 31) % 17) as f64 - 8.0) * 1e-3)
            .collect();
        let phase = phase_of(&rate, &block_sums(&rate), &Cancel::new());
        let c = rate[0];
        let mean = c + rate.iter().map(|y| y - c).sum::<f64>() / rate.len() as f64;
        let mut exact = crate::dd::Dd::from(0.0);
        for (i, y) in rate.iter().enumerate() {
            exact = exact + crate::dd::Dd::from(y - mean);
            let want = exact.to_f64();
            assert!(
                (phase[i + 1] - want).abs() <= 1e-12 * (1.0 + want.abs()),
                "i = {i}: {} against {want}",
                phase[i + 1]
            );
        }
    }

    #[test]
    fn the_rate_pass_finds_non_finite_values_and_overflowing_sums() {
        let cancel = Cancel::new();
        let mut rate: Vec<f64> = (0..SCAN_BLOCK + 100).map(|i| (i % 7) as f64).collect();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let index = SCAN_BLOCK + 50;
            let saved = std::mem::replace(&mut rate[index], bad);
            match oadev(&rate, 1.0, &[1, 2], &cancel) {
                Err(Error::NonFinite { arg: "y", index: i }) => assert_eq!(i, index),
                other => panic!("{bad}: {other:?}"),
            }
            rate[index] = saved;
        }
        // finite values whose sums overflow f64: the pass must take the scaled path
        let huge: Vec<f64> = rate.iter().map(|v| (v - 3.0) * 1.5e307).collect();
        let small: Vec<f64> = rate
            .iter()
            .map(|v| (v - 3.0) * 1.5e307 / 2f64.powi(1000))
            .collect();
        let (a, b) = (
            oadev(&huge, 1.0, &[1, 4], &cancel).unwrap(),
            oadev(&small, 1.0, &[1, 4], &cancel).unwrap(),
        );
        for (x, y) in a.iter().zip(&b) {
            assert!(x.0.is_finite() && x.0 > 0.0);
            assert!(
                (x.0 / (y.0 * 2f64.powi(1000)) - 1.0).abs() < 1e-12,
                "{x:?} {y:?}"
            );
        }
    }

    #[test]
    fn blocked_sums_match_one_pass_per_factor_on_any_thread_count() {
        let len = 3 * BLOCK * BLOCKS_PER_TASK + 777;
        let x: Vec<f64> = (0..len)
            .map(|i| ((i * 7919) % 1009) as f64 * 0.01 + (i as f64).sqrt())
            .collect();
        let ms = [
            1usize,
            2,
            3,
            64,
            BLOCK - 1,
            BLOCK,
            BLOCK + 5,
            40_000,
            (len - 1) / 2,
        ];
        let blocked = second_difference_sums(&x, &ms, &Cancel::new());
        for (&m, b) in ms.iter().zip(&blocked) {
            let direct: f64 = (0..len - 2 * m)
                .map(|i| (x[i + 2 * m] - 2.0 * x[i + m] + x[i]).powi(2))
                .sum();
            assert!(
                (b - direct).abs() <= 1e-12 * direct.max(1e-300),
                "m = {m}: {b} vs {direct}"
            );
        }
        let one_thread =
            crate::par::on_one_thread(|| second_difference_sums(&x, &ms, &Cancel::new()));
        assert_eq!(one_thread, blocked);
    }

    #[test]
    fn doubling_chains_give_each_factor_its_own_sum() {
        let len = 2 * BLOCK * BLOCKS_PER_TASK + 3 * BLOCK + 321;
        let x: Vec<f64> = (0..len)
            .map(|i| ((i * 7919) % 1009) as f64 * 0.01 + (i as f64).sqrt())
            .collect();
        // two chains of CHAIN (1..128), near misses (3, 6, 12 and 9000.. one short) that go
        // into groups of any factors, factors near the end of the data (only partial
        // blocks), and one out of order
        let ms: Vec<usize> = [
            256, 1, 2, 4, 8, 16, 32, 64, 128, 3, 6, 12, 9000, 18000, 36000,
        ]
        .into_iter()
        .chain([(len - 1) / 8, (len - 1) / 4, (len - 1) / 2])
        .collect();
        let (chains, single) = doubling_chains(&ms);
        assert_eq!(chains.len(), 2, "{chains:?}");
        assert_eq!(chains[0].map(|i| ms[i]), [1, 2, 4, 8]);
        assert_eq!(single.len(), ms.len() - 2 * CHAIN);
        let together = second_difference_sums(&x, &ms, &Cancel::new());
        for (&m, t) in ms.iter().zip(&together) {
            let alone = second_difference_sums(&x, &[m], &Cancel::new())[0];
            assert_eq!(t.to_bits(), alone.to_bits(), "m = {m}");
        }
        let one_thread =
            crate::par::on_one_thread(|| second_difference_sums(&x, &ms, &Cancel::new()));
        assert_eq!(one_thread, together);
        // the generic kernel (CPUs without AVX2) gives the same bits as the one dispatched
        // here, for doubling factors and any others
        for (start, group) in [
            (0, [1, 2, 4, 8]),
            (BLOCK, [3, 6, 12, 24]),
            (5 * BLOCK, [700, 1400, 2800, 5600]),
            (2 * BLOCK, [5, 7, 1000, 9000]),
        ] {
            let pairs = group.map(|m| [&x[start + m..][..BLOCK], &x[start + 2 * m..][..BLOCK]]);
            let a = &x[start..start + BLOCK];
            let generic = factor_group_generic(a, &pairs).map(f64::to_bits);
            let dispatched = factor_group_dispatch(&x, start, group).map(f64::to_bits);
            assert_eq!(generic, dispatched, "{group:?}");
            // each vector kernel this CPU can run, not only the one dispatched
            let doubling = group.windows(2).all(|w| w[1] == 2 * w[0]);
            #[cfg(target_arch = "x86_64")]
            for (has, kernel) in [
                (
                    std::arch::is_x86_feature_detected!("avx2"),
                    factor_group_avx2 as unsafe fn(&[f64], &[[&[f64]; 2]; CHAIN], bool) -> _,
                ),
                (
                    std::arch::is_x86_feature_detected!("avx512f"),
                    factor_group_avx512,
                ),
            ] {
                if has {
                    // SAFETY: the CPU has the kernel's features, checked in `has`.
                    let bits = unsafe { kernel(a, &pairs, doubling) }.map(f64::to_bits);
                    assert_eq!(generic, bits, "{group:?}");
                }
            }
        }
    }
}
