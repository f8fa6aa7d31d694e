//! rbrlg: static angular rate and noise of rate-biased ring laser gyros.
//!
//! The numerical core, free of Python: the estimators (`estimate`), their exact variances,
//! the optimal `m` and the BLUE (`theory`), records with known truth (`simulate`, drawing
//! from `normal`), variance curves (`curve`, on the double-double sums of `dd`), the noise
//! fits (`fit`) and their bootstrap (`bootstrap`), the overlapping Allan deviation and the
//! cache-blocked sums the family shares (`allan`), the modified, Hadamard and total
//! deviations (`family`), the confidence of every deviation (`stability`, with the
//! chi-square quantiles of `quantile`), power-of-two scale normalisation (`scale`), the
//! kernels' fixed-order lane totals (`lanes`),
//! caller-participating parallel loops (`par`), the one error type with the size checks
//! and the cancel flag (`error`), and the record an analysis checked once, whose checks its
//! kernels read (`checked`). `python` (feature "python") is the only binding layer.

/// `fn $name(args) -> ret` that runs `$generic(args)` (or its own body, written in place of
/// `= $generic`) compiled for AVX-512 or else AVX2 when the CPU has it: the same code on
/// wider vectors (the lanes are explicit arrays and no operation is reassociated), so the
/// same results. AVX-512's two 8-wide loads per cycle matter for the kernels bound by their
/// loads (single-thread, 2e6 samples, 84 factors: MDEV 65 -> 60 ms, OHDEV 57 -> 54 ms).
macro_rules! simd_dispatch {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty = $generic:ident) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) -> $ret {
            simd_dispatch!(@run $generic, ($($arg: $ty),*) -> $ret)
        }
    };
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty $body:block) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) -> $ret {
            // (the body, inlined into each compilation below)
            #[inline(always)]
            fn generic($($arg: $ty),*) -> $ret $body
            simd_dispatch!(@run generic, ($($arg: $ty),*) -> $ret)
        }
    };
    (@run $generic:ident, ($($arg:ident: $ty:ty),*) -> $ret:ty) => {{
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx2")]
            unsafe fn avx2($($arg: $ty),*) -> $ret {
                $generic($($arg),*)
            }
            #[target_feature(enable = "avx512f")]
            unsafe fn avx512($($arg: $ty),*) -> $ret {
                $generic($($arg),*)
            }
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU supports AVX-512F, checked just above.
                return unsafe { avx512($($arg),*) };
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2, checked just above.
                return unsafe { avx2($($arg),*) };
            }
        }
        $generic($($arg),*)
    }};
}

pub mod allan;
pub mod allan_fit;
pub mod blue_solve;
pub mod bootstrap;
pub mod checked;
pub mod csvread;
pub mod curve;
pub mod curve_cov;
pub mod dd;
pub mod error;
pub mod estimate;
pub mod family;
pub mod fit;
pub mod fit_errors;
pub mod gaps;
pub mod health;
mod lanes;
pub mod normal;
pub mod par;
pub mod quantile;
pub mod record_noise;
pub mod scale;
pub mod simulate;
pub mod stability;
pub mod theory;

#[cfg(feature = "python")]
mod python;

pub use error::{Error, Result};
