//! Overlapping Allan deviation of a uniformly sampled rate (SPEC 3.2), the computation of
//! `allantools.oadev(rate, rate=1/tau0, data_type="freq")`: the phase is the cumulative sum
//! of the mean-removed rate times tau0 (with a leading 0), and for each averaging factor m
//! `sigma^2 = sum (x_{i+2m} - 2 x_{i+m} + x_i)^2 / (2 (m tau0)^2 (N - 2m))`, N = len(x).

use rayon::prelude::*;

use crate::error::{check_finite, check_positive, Error, Result};

/// `(adev, number of terms)` for every averaging factor of `ms`.
pub fn oadev(rate: &[f64], tau0: f64, ms: &[usize]) -> Result<Vec<(f64, usize)>> {
    if rate.len() < 3 {
        return Err(Error::invalid(
            "rate",
            format!("needs at least 3 samples, got {}", rate.len()),
        ));
    }
    check_finite("rate", rate)?;
    check_positive("tau0", std::iter::once(&tau0))?;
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
    let mean = rate.iter().sum::<f64>() / rate.len() as f64;
    let mut phase = Vec::with_capacity(len);
    phase.push(0.0);
    let mut acc = 0.0;
    for &y in rate {
        acc += y - mean;
        phase.push(acc * tau0);
    }
    let inv_tau0 = 1.0 / tau0;
    Ok(ms
        .par_iter()
        .map(|&m| {
            let n = len - 2 * m;
            let (x0, x1, x2) = (&phase[..n], &phase[m..m + n], &phase[2 * m..2 * m + n]);
            let mut lanes = [0.0f64; 4];
            let chunks = n / 4;
            for c in 0..chunks {
                for (l, lane) in lanes.iter_mut().enumerate() {
                    let i = 4 * c + l;
                    let v = x2[i] - 2.0 * x1[i] + x0[i];
                    *lane += v * v;
                }
            }
            let mut s = (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]);
            for i in 4 * chunks..n {
                let v = x2[i] - 2.0 * x1[i] + x0[i];
                s += v * v;
            }
            ((s / (2.0 * n as f64)).sqrt() / m as f64 * inv_tau0, n)
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let dev = oadev(&y, 1.0, &[1, 16, 256]).unwrap();
        for (m, (d, _)) in [1.0f64, 16.0, 256.0].iter().zip(&dev) {
            assert!((d * m.sqrt() - 1.0).abs() < 0.1, "m={m} dev={d}");
        }
        assert_eq!(oadev(&y[..10], 1.0, &[5]).unwrap_err().arg(), "taus");
    }
}
