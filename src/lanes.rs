//! The fixed-order totals of the kernels' lane accumulators.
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
