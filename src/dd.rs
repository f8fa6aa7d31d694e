//! Double-double arithmetic (an unevaluated sum `hi + lo` of two f64, ~106 bits), for
//! prefix sums whose differences must stay exact after heavy cancellation.

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Dd {
    pub hi: f64,
    pub lo: f64,
}

#[inline(always)]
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

    #[inline(always)]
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
    #[inline(always)]
    pub fn add_f64(self, x: f64) -> Dd {
        let (s, e) = two_sum(self.hi, x);
        Dd::renorm(s, e + self.lo)
    }
}

impl std::ops::Add for Dd {
    type Output = Dd;
    #[inline(always)]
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

/// Blocks a chunk of `running_sums` is cut into, summed side by side: their chains of
/// double-double adds are independent, so one add's latency (about 35 cycles, the sums in
/// turn) is shared by eight samples and the lanes sit in vector registers.
const LANES: usize = 8;

/// Positions a block takes at the least (below, the chunk is summed in turn).
const BLOCK_MIN: usize = 32;

/// Eight double-doubles, lane by lane the operations of `Dd` (so the same values as eight
/// `Dd`), as arrays that the compiler keeps in vector registers.
#[derive(Clone, Copy, Default)]
struct Dd8 {
    hi: [f64; LANES],
    lo: [f64; LANES],
}

impl Dd8 {
    #[inline(always)]
    fn from(v: [Dd; LANES]) -> Self {
        Dd8 {
            hi: v.map(|d| d.hi),
            lo: v.map(|d| d.lo),
        }
    }

    #[inline(always)]
    fn get(&self, l: usize) -> Dd {
        Dd {
            hi: self.hi[l],
            lo: self.lo[l],
        }
    }

    #[inline(always)]
    fn add_f64(&mut self, x: &[f64; LANES]) {
        for (l, &v) in x.iter().enumerate() {
            let r = self.get(l).add_f64(v);
            (self.hi[l], self.lo[l]) = (r.hi, r.lo);
        }
    }

    #[inline(always)]
    fn add(&mut self, o: &Dd8) {
        for l in 0..LANES {
            let r = self.get(l) + o.get(l);
            (self.hi[l], self.lo[l]) = (r.hi, r.lo);
        }
    }
}

/// The running sums `(s1, t, u)` of a record, stepped at each sample `y` as `u += t; t +=
/// s1; s1 += y`: from `state` at `y`'s first position, each position's state is pushed before
/// its sample is added (`s1` into `s1b` at `levels` 1; `t` into `tb` at 2; `t` and `u` at
/// 3), and `state` ends past the last. The chunk is cut in `LANES` blocks, summed side by side
/// first from zero for their totals (a block moves `s1` by its sum, `t` by `q s1` and its own
/// `t`, `u` by `q t + q (q - 1) / 2 s1` and its own `u`), which give each block's starting
/// state, then from those with the pushes: the values of the sums in turn to the
/// double-double's precision (~1e-32 of the sums, not bit for bit).
pub(crate) fn running_sums(
    levels: usize,
    y: &[f64],
    state: &mut [Dd; 3],
    s1b: &mut Vec<Dd>,
    tb: &mut Vec<Dd>,
    ub: &mut Vec<Dd>,
) {
    let q = y.len() / LANES;
    let blocked = if q < BLOCK_MIN {
        0
    } else {
        let totals = block_totals(levels, &y[..LANES * q], q);
        let (qf, pairs) = (q as f64, (q * (q - 1) / 2) as f64);
        let mut starts = [*state; LANES];
        for k in 1..LANES {
            let [s, t, u] = starts[k - 1];
            let (e1, e2, e3) = (
                totals[0].get(k - 1),
                totals[1].get(k - 1),
                totals[2].get(k - 1),
            );
            starts[k] = [s + e1, t + s * qf + e2, u + t * qf + s * pairs + e3];
        }
        let grow = |buf: &mut Vec<Dd>, wanted: bool| {
            let at = buf.len();
            if wanted {
                buf.resize(at + LANES * q, Dd::default());
            }
            at
        };
        let (a1, at, au) = (
            grow(s1b, levels == 1),
            grow(tb, levels >= 2),
            grow(ub, levels >= 3),
        );
        *state = block_pushes(
            levels,
            &y[..LANES * q],
            q,
            &starts,
            &mut s1b[a1..],
            &mut tb[at..],
            &mut ub[au..],
        );
        LANES * q
    };
    let [mut a1, mut at, mut au] = *state;
    for &v in &y[blocked..] {
        match levels {
            1 => s1b.push(a1),
            2 => {
                tb.push(at);
                at = at + a1;
            }
            _ => {
                tb.push(at);
                ub.push(au);
                au = au + at;
                at = at + a1;
            }
        }
        a1 = a1.add_f64(v);
    }
    *state = [a1, at, au];
}

/// The next sample of each of the `LANES` blocks of `q` samples of `y`.
#[inline(always)]
fn lane_samples(y: &[f64], q: usize, i: usize) -> [f64; LANES] {
    std::array::from_fn(|k| y[k * q + i])
}

simd_dispatch! {
    /// `running_sums`' block totals `(s1, t, u)`, each block from zero.
    fn block_totals(levels: usize, y: &[f64], q: usize) -> [Dd8; 3] {
        #[inline(always)]
        fn run<const L: usize>(y: &[f64], q: usize) -> [Dd8; 3] {
            let (mut e1, mut e2, mut e3) = (Dd8::default(), Dd8::default(), Dd8::default());
            for i in 0..q {
                if L >= 3 {
                    e3.add(&e2);
                }
                if L >= 2 {
                    e2.add(&e1);
                }
                e1.add_f64(&lane_samples(y, q, i));
            }
            [e1, e2, e3]
        }
        match levels {
            1 => run::<1>(y, q),
            2 => run::<2>(y, q),
            _ => run::<3>(y, q),
        }
    }
}

simd_dispatch! {
    /// `running_sums`' blocks from their starting states, with the pushes (into slices of
    /// the blocks' positions); the state past the last block.
    fn block_pushes(levels: usize, y: &[f64], q: usize, starts: &[[Dd; 3]; LANES], s1: &mut [Dd], t: &mut [Dd], u: &mut [Dd]) -> [Dd; 3] {
        #[inline(always)]
        fn run<const L: usize>(
            y: &[f64],
            q: usize,
            starts: &[[Dd; 3]; LANES],
            s1_out: &mut [Dd],
            t_out: &mut [Dd],
            u_out: &mut [Dd],
        ) -> [Dd; 3] {
            let level = |j: usize| Dd8::from(starts.map(|s| s[j]));
            let (mut s1, mut t, mut u) = (level(0), level(1), level(2));
            for i in 0..q {
                for k in 0..LANES {
                    if L == 1 {
                        s1_out[k * q + i] = s1.get(k);
                    } else {
                        t_out[k * q + i] = t.get(k);
                        if L >= 3 {
                            u_out[k * q + i] = u.get(k);
                        }
                    }
                }
                if L >= 3 {
                    u.add(&t);
                }
                if L >= 2 {
                    t.add(&s1);
                }
                s1.add_f64(&lane_samples(y, q, i));
            }
            let last = LANES - 1;
            [s1.get(last), t.get(last), u.get(last)]
        }
        match levels {
            1 => run::<1>(y, q, starts, s1, t, u),
            2 => run::<2>(y, q, starts, s1, t, u),
            _ => run::<3>(y, q, starts, s1, t, u),
        }
    }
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

    #[test]
    fn running_sums_in_blocks_equal_the_sums_in_turn() {
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            // a large rate under small noise: the running sums' cancellation
            1e3 + ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 1e-6
        };
        for len in [0, 1, 7, 255, 256, 257, 2048, 2053, 5000] {
            let y: Vec<f64> = (0..len).map(|_| next()).collect();
            for levels in 1..=3 {
                // in turn, as `running_sums` defines the steps
                let (mut a1, mut at, mut au) = (Dd::from(0.25), Dd::from(-3.0), Dd::from(7.5));
                let (mut s1r, mut tr, mut ur) = (Vec::new(), Vec::new(), Vec::new());
                for &v in &y {
                    match levels {
                        1 => s1r.push(a1),
                        _ => {
                            tr.push(at);
                            if levels == 3 {
                                ur.push(au);
                                au = au + at;
                            }
                            at = at + a1;
                        }
                    }
                    a1 = a1.add_f64(v);
                }
                let mut blocked = [Dd::from(0.25), Dd::from(-3.0), Dd::from(7.5)];
                let (mut s1b, mut tb, mut ub) = (vec![Dd::from(9.0)], Vec::new(), Vec::new());
                running_sums(levels, &y, &mut blocked, &mut s1b, &mut tb, &mut ub);
                let close = |a: Dd, b: Dd| {
                    let d = (a - b).to_f64().abs();
                    assert!(
                        d <= 1e-28 * a.to_f64().abs().max(1.0),
                        "{len} {levels}: {a:?} {b:?}"
                    );
                };
                if levels == 1 {
                    assert_eq!(s1b.len(), len + 1, "appended after what the buffer held");
                    assert_eq!(s1b[0], Dd::from(9.0));
                    s1r.iter().zip(&s1b[1..]).for_each(|(a, b)| close(*a, *b));
                } else {
                    assert_eq!(tb.len(), len);
                    assert_eq!(ub.len(), if levels == 3 { len } else { 0 });
                    tr.iter().zip(&tb).for_each(|(a, b)| close(*a, *b));
                    ur.iter().zip(&ub).for_each(|(a, b)| close(*a, *b));
                }
                close(a1, blocked[0]);
                if levels >= 2 {
                    close(at, blocked[1]);
                }
                if levels == 3 {
                    close(au, blocked[2]);
                }
            }
        }
    }
}
