//! Scale normalisation by powers of two (docs/theory.md, "Scale"): a result must not
//! depend on the unit the user picked, from 1e-300 to 1e300. Data are brought to order one
//! by an exact power of two before sums that could overflow or lose digits to subnormals,
//! and the scale is put back at the end. Multiplying by a power of two is exact (away from
//! the subnormal range), so where no scaling is needed the results are bit for bit those
//! of the unscaled arithmetic.

/// `x * 2^k`, exact unless the result leaves the normal range (then rounded once), for any
/// `k` (applied in steps that keep the intermediate values representable).
pub fn ldexp(x: f64, k: i32) -> f64 {
    let mut x = x;
    let mut k = k;
    while k > 1000 {
        x *= pow2(1000);
        k -= 1000;
    }
    while k < -1000 {
        x *= pow2(-1000);
        k += 1000;
    }
    x * pow2(k)
}

/// `2^k` for `-1022 <= k <= 1023` (a normal number, built from its bits).
fn pow2(k: i32) -> f64 {
    debug_assert!((-1022..=1023).contains(&k));
    f64::from_bits(((k + 1023) as u64) << 52)
}

/// The binary exponent `e` of a finite `x != 0`: `|x| = f 2^e` with `0.5 <= f < 1`
/// (C's frexp); 0 for 0 and non-finite values.
pub fn exponent(x: f64) -> i32 {
    if x == 0.0 || !x.is_finite() {
        return 0;
    }
    let bits = x.abs().to_bits();
    let biased = (bits >> 52) as i32;
    if biased == 0 {
        // subnormal: bits x 2^-1074, with as many significant bits as the integer has
        64 - bits.leading_zeros() as i32 - 1074
    } else {
        biased - 1022
    }
}

/// `(mantissa, exponent)` with `x = mantissa 2^exponent`, `0.5 <= |mantissa| < 1`.
pub fn frexp(x: f64) -> (f64, i32) {
    let e = exponent(x);
    (ldexp(x, -e), e)
}

/// The largest `|v|` of finite values, or `None` if any value is NaN or infinite: read
/// from the facts of a registered slice (`checked`), else `finite_max_abs_scan`.
pub fn finite_max_abs(values: &[f64]) -> Option<f64> {
    match crate::checked::known(values) {
        Some(facts) => Some(facts.max_abs()),
        None => finite_max_abs_scan(values),
    }
}

simd_dispatch! {
    /// `finite_max_abs` by a pass over the values: block-wise compares and counts, which
    /// LLVM vectorises (AVX2 where the CPU has it).
    pub fn finite_max_abs_scan(values: &[f64]) -> Option<f64> = finite_max_abs_generic
}

#[inline(always)]
fn finite_max_abs_generic(values: &[f64]) -> Option<f64> {
    // |v| as bits is monotonic in |v| and NaN/inf are the largest patterns, so one integer
    // max reduction (which LLVM vectorises, unlike a float max) finds both
    const MAGNITUDE: u64 = !(1u64 << 63);
    const INF_BITS: u64 = 0x7ff0_0000_0000_0000;
    let top = values
        .iter()
        .fold(0u64, |m, v| m.max(v.to_bits() & MAGNITUDE));
    (top < INF_BITS).then(|| f64::from_bits(top))
}

/// Values whose magnitude is inside `2^-SAFE_EXP .. 2^SAFE_EXP` need no scaling: sums of up
/// to 2^40 products of two of them neither overflow nor reach the subnormals.
pub const SAFE_EXP: i32 = 400;

/// The power of two that brings `max_abs` to `[0.5, 1)` when it lies outside the safe
/// range, else 0 (no scaling). Divide by `2^shift` (`ldexp(v, -shift)`).
pub fn shift_for(max_abs: f64) -> i32 {
    let e = exponent(max_abs);
    if max_abs == 0.0 || (-SAFE_EXP..=SAFE_EXP).contains(&e) {
        0
    } else {
        e
    }
}

/// `values / 2^shift`, a copy (the input itself when `shift == 0`).
pub fn scaled(values: &[f64], shift: i32) -> std::borrow::Cow<'_, [f64]> {
    if shift == 0 {
        std::borrow::Cow::Borrowed(values)
    } else {
        std::borrow::Cow::Owned(scale_all(values, -shift))
    }
}

/// `ldexp(v, k)` of every value: one multiplication by `2^k` when that is a normal number
/// (then the same as `ldexp`, and the loop vectorises), else `ldexp`'s steps.
pub fn scale_all(values: &[f64], k: i32) -> Vec<f64> {
    if (-1000..=1000).contains(&k) {
        let f = pow2(k);
        values.iter().map(|&v| v * f).collect()
    } else {
        values.iter().map(|&v| ldexp(v, k)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ldexp_and_exponent_are_exact() {
        for &x in &[
            1.0,
            0.75,
            3.0,
            1e-300,
            1e300,
            5e-324,
            f64::MAX,
            f64::MIN_POSITIVE,
        ] {
            let (f, e) = frexp(x);
            assert!((0.5..1.0).contains(&f), "{x}: {f}");
            assert_eq!(ldexp(f, e), x, "{x}");
        }
        assert_eq!(exponent(1.0), 1);
        assert_eq!(exponent(0.5), 0);
        assert_eq!(exponent(5e-324), -1073);
        assert_eq!(ldexp(1.0, -1074), 5e-324);
        assert_eq!(ldexp(5e-324, 2000), 2f64.powi(926));
        assert_eq!(ldexp(3.0, 0), 3.0);
        assert_eq!(ldexp(1.0, 1023), 2f64.powi(1023));
        assert_eq!(ldexp(1.0, 1024), f64::INFINITY);
    }

    #[test]
    fn max_abs_finds_non_finite() {
        assert_eq!(finite_max_abs(&[1.0, -3.0, 2.0]), Some(3.0));
        assert_eq!(finite_max_abs(&[1.0, f64::NAN]), None);
        let mut v = vec![1.0; 2000];
        v[1500] = f64::NEG_INFINITY;
        assert_eq!(finite_max_abs(&v), None);
        assert_eq!(finite_max_abs(&[]), Some(0.0));
        assert_eq!(shift_for(1.0), 0);
        assert_eq!(shift_for(1e300), exponent(1e300));
    }
}
