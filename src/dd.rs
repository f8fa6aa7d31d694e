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

/// `sum(values)` as a double-double: four lanes of error-free additions (`two_sum`) and
/// their rounding errors, so the result is the exact sum to ~2^-100 relative whatever the
/// values' common offset; no FMA, so it vectorises to the same values on every CPU.
#[inline(always)]
fn sum_generic(values: &[f64]) -> Dd {
    let (mut hi, mut lo) = ([0.0f64; 4], [0.0f64; 4]);
    let mut chunks = values.chunks_exact(4);
    for c in &mut chunks {
        for l in 0..4 {
            let (s, e) = two_sum(hi[l], c[l]);
            hi[l] = s;
            lo[l] += e;
        }
    }
    // black_box: see `lanes` (the lanes' total would otherwise shape the loop)
    let (hi, lo) = std::hint::black_box((hi, lo));
    let mut total = Dd::from(0.0);
    for l in 0..4 {
        total = total
            + Dd {
                hi: hi[l],
                lo: lo[l],
            };
    }
    for &v in chunks.remainder() {
        total = total + Dd::from(v);
    }
    total
}

avx2_dispatch! {
    /// `sum_generic` on the widest vectors the CPU has.
    pub fn sum(values: &[f64]) -> Dd = sum_generic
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
    fn sum_is_exact_under_a_large_offset() {
        // 1e15 + k/8 for k = 0..1001, each exact: their partial sums need up to 63 bits
        let values: Vec<f64> = (0..1001).map(|k| 1e15 + k as f64 / 8.0).collect();
        let exact = Dd::from(1001e15) + Dd::from(1000.0 * 1001.0 / 2.0 / 8.0);
        let s = sum(&values);
        assert_eq!((s - exact).to_f64(), 0.0);
        let plain: f64 = values.iter().sum();
        assert_ne!(
            Dd::from(plain) - exact,
            Dd::from(0.0),
            "a plain sum rounds here"
        );
        assert_eq!(sum(&values[..3]).to_f64(), 3e15 + 3.0 / 8.0);
        assert_eq!(sum(&[]).to_f64(), 0.0);
    }
}
