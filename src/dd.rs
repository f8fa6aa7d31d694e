//! Double-double arithmetic (an unevaluated sum `hi + lo` of two f64, ~106 bits), for
//! prefix sums whose differences must stay exact after heavy cancellation.

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Dd {
    pub hi: f64,
    pub lo: f64,
}

#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

#[inline]
fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    (p, a.mul_add(b, -p))
}

impl Dd {
    #[inline]
    pub fn from(x: f64) -> Self {
        Dd { hi: x, lo: 0.0 }
    }

    #[inline]
    fn renorm(hi: f64, lo: f64) -> Self {
        let s = hi + lo;
        Dd {
            hi: s,
            lo: lo - (s - hi),
        }
    }

    #[inline]
    pub fn to_f64(self) -> f64 {
        self.hi + self.lo
    }

    /// `self + Dd::from(x)` with the steps of a zero low part left out (the same value: the
    /// low parts' two-sum is `(lo, 0)` and the second renormalisation a no-op), so that a
    /// running sum's chain is one two-sum and one renormalisation long, not two of each.
    #[inline]
    pub fn add_f64(self, x: f64) -> Dd {
        let (s, e) = two_sum(self.hi, x);
        Dd::renorm(s, e + self.lo)
    }
}

impl std::ops::Add for Dd {
    type Output = Dd;
    #[inline]
    fn add(self, o: Dd) -> Dd {
        let (s, e) = two_sum(self.hi, o.hi);
        let (t, f) = two_sum(self.lo, o.lo);
        let r = Dd::renorm(s, e + t);
        Dd::renorm(r.hi, r.lo + f)
    }
}

impl std::ops::Neg for Dd {
    type Output = Dd;
    #[inline]
    fn neg(self) -> Dd {
        Dd {
            hi: -self.hi,
            lo: -self.lo,
        }
    }
}

impl std::ops::Sub for Dd {
    type Output = Dd;
    #[inline]
    fn sub(self, o: Dd) -> Dd {
        self + (-o)
    }
}

impl std::ops::Mul for Dd {
    type Output = Dd;
    #[inline]
    fn mul(self, o: Dd) -> Dd {
        let (p, e) = two_prod(self.hi, o.hi);
        Dd::renorm(p, e + (self.hi * o.lo + self.lo * o.hi))
    }
}

impl std::ops::Mul<f64> for Dd {
    type Output = Dd;
    #[inline]
    fn mul(self, x: f64) -> Dd {
        let (p, e) = two_prod(self.hi, x);
        Dd::renorm(p, e + self.lo * x)
    }
}

/// `g^k` as a double-double (exact for the integers used here).
#[inline]
pub fn int_pow(g: f64, k: usize) -> Dd {
    let mut r = Dd::from(1.0);
    for _ in 0..k {
        r = r * g;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cancellation_survives() {
        let big = Dd::from(1e16) + Dd::from(1.0);
        assert_eq!((big - Dd::from(1e16)).to_f64(), 1.0);
        let p = int_pow(123_456_789.0, 3); // 1.88e24, not exact in f64
        let q = p - int_pow(123_456_789.0, 2) * 123_456_788.0;
        assert_eq!(q.to_f64(), 123_456_789.0f64 * 123_456_789.0);
    }

    #[test]
    fn add_f64_is_the_full_add_of_a_zero_low_part() {
        // running sums through cancellation, large and tiny terms, both signs
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let mantissa = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            let scale = [1.0, 1e-9, 1e9, 1e16, 3e-300][(state % 5) as usize];
            mantissa * scale
        };
        let (mut fast, mut full) = (Dd::default(), Dd::default());
        for i in 0..200_000 {
            let x = if i % 1000 == 0 { -full.hi } else { next() };
            fast = fast.add_f64(x);
            full = full + Dd::from(x);
            assert_eq!(fast.hi, full.hi, "{i}");
            assert!(fast.lo == full.lo, "{i}: {} vs {}", fast.lo, full.lo);
        }
    }
}
