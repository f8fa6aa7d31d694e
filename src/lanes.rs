//! The fixed-order totals of the kernels' lane accumulators, and lane-wise extremes.
//!
//! The lanes pass through `std::hint::black_box` before they are added: it changes no value,
//! but without it LLVM's SLP vectoriser fits the whole loop to this reduction's pairs
//! `(l0 + l1), (l2 + l3)` and runs it on 2-wide vectors with shuffles instead of full AVX2
//! vectors (measured on the second-difference kernel: 3.4x slower, 1.18 against 0.35 ms for
//! 2*10^6 terms held in L1).

/// `(l0 + l1) + (l2 + l3)`.
#[inline(always)]
pub(crate) fn total4(lanes: [f64; 4]) -> f64 {
    let l = std::hint::black_box(lanes);
    (l[0] + l[1]) + (l[2] + l[3])
}

/// `((l0 + l1) + (l2 + l3)) + ((l4 + l5) + (l6 + l7))`.
#[inline(always)]
pub(crate) fn total8(lanes: [f64; 8]) -> f64 {
    let l = std::hint::black_box(lanes);
    ((l[0] + l[1]) + (l[2] + l[3])) + ((l[4] + l[5]) + (l[6] + l[7]))
}

/// The largest value, or 0 (in four running maxima: one chain of compares would bound the
/// pass; the maximum of finite values does not depend on the order).
pub(crate) fn max_of(values: &[f64]) -> f64 {
    let mut top = [0.0f64; 4];
    let chunks = values.chunks_exact(4);
    let rest = chunks.remainder().iter().fold(0.0, |m: f64, &v| m.max(v));
    for c in chunks {
        for k in 0..4 {
            top[k] = top[k].max(c[k]);
        }
    }
    top.iter().fold(rest, |m, &v| m.max(v))
}

/// The least value, or infinity (as `max_of`, in four running minima).
pub(crate) fn min_of(values: &[f64]) -> f64 {
    let mut low = [f64::INFINITY; 4];
    let chunks = values.chunks_exact(4);
    let rest = chunks
        .remainder()
        .iter()
        .fold(f64::INFINITY, |m: f64, &v| m.min(v));
    for c in chunks {
        for k in 0..4 {
            low[k] = low[k].min(c[k]);
        }
    }
    low.iter().fold(rest, |m, &v| m.min(v))
}

/// `(min_of, max_of)` in one pass.
pub(crate) fn min_max_of(values: &[f64]) -> (f64, f64) {
    let (mut low, mut top) = ([f64::INFINITY; 4], [0.0f64; 4]);
    let chunks = values.chunks_exact(4);
    let rest = chunks
        .remainder()
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(l, t), &v| (l.min(v), t.max(v)));
    for c in chunks {
        for k in 0..4 {
            low[k] = low[k].min(c[k]);
            top[k] = top[k].max(c[k]);
        }
    }
    (
        low.iter().fold(rest.0, |m, &v| m.min(v)),
        top.iter().fold(rest.1, |m, &v| m.max(v)),
    )
}

/// `sum a_i b_i c_i` with four running sums (the loop vectorises; the order differs from
/// a plain sum by rounding only).
pub(crate) fn dot3(a: &[f64], b: &[f64], c: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (ca, cb, cc) = (a.chunks_exact(4), b.chunks_exact(4), c.chunks_exact(4));
    let (ra, rb, rc) = (ca.remainder(), cb.remainder(), cc.remainder());
    for ((x, y), z) in ca.zip(cb).zip(cc) {
        for i in 0..4 {
            acc[i] += x[i] * y[i] * z[i];
        }
    }
    let tail: f64 = ra.iter().zip(rb).zip(rc).map(|((x, y), z)| x * y * z).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// `sum a_i b_i` as `dot3` sums (most latch sums are of a few steps: no dispatch, no
/// prefetch).
pub(crate) fn dot2(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..4 {
            acc[i] += x[i] * y[i];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

#[cfg(test)]
mod tests {
    #[test]
    fn max_of_min_of_and_min_max_of_equal_the_folds() {
        for len in 0..23usize {
            let v: Vec<f64> = (0..len).map(|i| ((i * 7919) % 31) as f64 * 0.25).collect();
            let want = v.iter().fold(0.0, |m: f64, &x| m.max(x));
            assert_eq!(super::max_of(&v).to_bits(), want.to_bits(), "{len}");
            let low = v.iter().fold(f64::INFINITY, |m: f64, &x| m.min(x));
            assert_eq!(super::min_of(&v).to_bits(), low.to_bits(), "{len}");
            let (l, t) = super::min_max_of(&v);
            assert_eq!(
                (l.to_bits(), t.to_bits()),
                (low.to_bits(), want.to_bits()),
                "{len}"
            );
        }
    }
}
