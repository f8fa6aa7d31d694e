//! The rest of the deviation family (docs/theory.md, "The deviation family"): the modified
//! Allan deviation (and TDEV from it), the overlapping Hadamard deviation and the total
//! deviation, each the computation of its `allantools` namesake, on the phase in units of
//! tau0 that `allan::phase_of` gives (tau0 cancels, as in `allan::oadev`).

use rayon::prelude::*;

use crate::allan::Point;
use crate::error::{check_finite, Cancel, Error, Result};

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
    let shift = crate::allan::rate_shift(rate)?;
    let phase = crate::allan::unit_phase(rate, shift, cancel)?;
    let points = deviation(&phase, kind, ms, cancel)?
        .into_iter()
        .map(|(d, n)| (crate::scale::ldexp(d, shift), n))
        .collect();
    Ok((points, phase))
}

/// `(deviation, terms)` for every factor of `ms`, of the rate whose phase (in units of
/// tau0, any offset) is `phase`, in the unit of the rate times `2^shift`.
pub fn deviation(phase: &[f64], kind: Kind, ms: &[usize], cancel: &Cancel) -> Result<Vec<Point>> {
    check_finite("y", phase)?;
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
        Kind::Modified => ms
            .par_iter()
            .map(|&m| {
                if cancel.is_set() {
                    0.0
                } else {
                    modified_sum(phase, m)
                }
            })
            .collect(),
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
        Kind::Total => {
            // the original interior points k = 1..N-2 sit at N - 1.. in the extension
            let ext = reflected(phase);
            let first = n - 1;
            crate::allan::blocked_sums(
                ms,
                |_| n - 2,
                |start, end, m| {
                    crate::allan::second_difference_block(
                        &ext[first - m + start..first - m + end],
                        &ext[first + start..first + end],
                        &ext[first + m + start..first + m + end],
                    )
                },
                cancel,
            )
        }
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

/// Second differences per block of the running sums.
const RUN_BLOCK: usize = 1 << 14;

/// `sum_j W_j^2`, `W_j = sum_{i=j}^{j+m-1} s_i` the window sums of the second differences
/// `s_i = x_{i+2m} - 2 x_{i+m} + x_i`, as differences `C_{j+m} - C_j` of their running sum
/// `C`. `C` grows like the phase times `m`, so `W` keeps all but `log10(sqrt(N / m))` of its
/// digits (1e-13 relative at N = 10^7). `C` is never stored: the block totals first (in
/// parallel), then each block of `j` carries `C_j` and `C_{j+m}` forward from its start (a
/// fixed split, so the result does not depend on the thread count), reading the phase in
/// four streams once.
fn modified_sum(x: &[f64], m: usize) -> f64 {
    let count = x.len() - 2 * m; // second differences
    let windows = count + 1 - m;
    let s = |i: usize| x[i + 2 * m] - 2.0 * x[i + m] + x[i];
    let blocks = count.div_ceil(RUN_BLOCK);
    let totals: Vec<f64> = (0..blocks)
        .into_par_iter()
        .map(|b| {
            let start = b * RUN_BLOCK;
            let end = (start + RUN_BLOCK).min(count);
            crate::allan::second_difference_plain_sum(
                &x[start..end],
                &x[start + m..end + m],
                &x[start + 2 * m..end + 2 * m],
            )
        })
        .collect();
    // C at every block start
    let mut prefix = Vec::with_capacity(blocks + 1);
    let mut running = 0.0;
    prefix.push(0.0);
    for t in &totals {
        running += t;
        prefix.push(running);
    }
    let c_at = |k: usize| {
        let b = k / RUN_BLOCK;
        prefix[b] + (b * RUN_BLOCK..k).map(s).sum::<f64>()
    };
    (0..windows.div_ceil(RUN_BLOCK))
        .into_par_iter()
        .map(|b| {
            let j0 = b * RUN_BLOCK;
            let j1 = (j0 + RUN_BLOCK).min(windows);
            let (mut c0, mut c1) = (prefix[b], c_at(j0 + m));
            let mut acc = 0.0;
            for j in j0..j1 - 1 {
                let w = c1 - c0;
                acc += w * w;
                c0 += s(j);
                c1 += s(j + m);
            }
            let w = c1 - c0; // the block's last window: nothing to carry past it
            acc + w * w
        })
        .collect::<Vec<f64>>()
        .iter()
        .sum()
}

/// `sum (x3 - 3 x2 + 3 x1 - x0)^2` in 4 lanes (equal lengths).
fn hadamard_block(x0: &[f64], x1: &[f64], x2: &[f64], x3: &[f64]) -> f64 {
    let n = x0.len().min(x1.len()).min(x2.len()).min(x3.len());
    let mut lanes = [0.0f64; 4];
    let chunks = n / 4;
    for c in 0..chunks {
        for (l, lane) in lanes.iter_mut().enumerate() {
            let i = 4 * c + l;
            let v = x3[i] - 3.0 * x2[i] + 3.0 * x1[i] - x0[i];
            *lane += v * v;
        }
    }
    let mut s = (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]);
    for i in 4 * chunks..n {
        let v = x3[i] - 3.0 * x2[i] + 3.0 * x1[i] - x0[i];
        s += v * v;
    }
    s
}

avx2_dispatch! {
    /// `hadamard_block` on the widest vectors the CPU has.
    fn hadamard_block_dispatch(x0: &[f64], x1: &[f64], x2: &[f64], x3: &[f64]) -> f64 = hadamard_block
}

/// The phase extended by reflection (allantools' totdev): `2 x_0 - x_{N-1-k}`... in full,
/// `[2 x_0 - x_{N-2}, ..., 2 x_0 - x_1, x_0, ..., x_{N-1}, 2 x_{N-1} - x_{N-2}, ..., 2 x_{N-1} - x_1]`,
/// of length 3N - 4, the original at offset N - 2.
fn reflected(x: &[f64]) -> Vec<f64> {
    let n = x.len();
    let inner = &x[1..n - 1];
    let mut out = Vec::with_capacity(3 * n - 4);
    out.extend(inner.iter().rev().map(|v| 2.0 * x[0] - v));
    out.extend_from_slice(x);
    out.extend(inner.iter().rev().map(|v| 2.0 * x[n - 1] - v));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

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
            let got = modified_sum(&x, m);
            assert!((got / literal - 1.0).abs() < 1e-10, "{m}: {got} {literal}");
        }
    }

    #[test]
    fn reflection_has_the_right_shape() {
        let x = [1.0, 2.0, 4.0, 8.0];
        assert_eq!(
            reflected(&x),
            vec![-2.0, 0.0, 1.0, 2.0, 4.0, 8.0, 12.0, 14.0]
        );
        assert!(!Kind::Total.fits(1, 3) && Kind::Total.fits(3, 4));
        assert!(!Kind::Modified.fits(2, 6) && Kind::Modified.fits(1, 4));
    }
}
