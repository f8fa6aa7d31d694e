//! Records with known truth: eq 1 sampled directly (`simulate`), the rate-table instrument
//! whose output eq 1 describes (`simulate_rate_table`), and a Monte Carlo of the
//! estimators that never stores the records (`monte_carlo_blocks`).
//!
//! Randomness: repetitions are grouped in blocks of `BLOCK_REPS`; block `b` draws from its
//! own xoshiro256++ stream seeded from `(seed, b)`. Blocks, not threads, own the streams,
//! so a seed gives the same numbers on any number of threads, and `simulate` and
//! `monte_carlo_blocks` with the same seed draw the same records.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::error::{
    check_alloc, check_positive, check_positive_slice, zeros, Cancel, Error, Result,
};
use crate::estimate::{check_weights, dot};
use crate::normal::standard_normal;
use crate::theory::Noise;

/// Repetitions per random stream.
pub const BLOCK_REPS: usize = 256;

/// Records longer than this are drawn in chunks of it, in parallel (`Sampler::record_long`);
/// shorter ones sample by sample from their block's stream.
pub const LONG_CHUNK: usize = 1 << 20;

/// How the latch error `Q_i` is distributed (both with variance `sigma_q2`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantization {
    /// Normal.
    Gauss,
    /// Uniform of width `sqrt(12) sigma_Q`: the error of a pulse counter.
    Uniform,
}

/// What `simulate` samples: eq 1 with a first-order Gauss-Markov bias.
#[derive(Debug, Clone)]
pub struct Model {
    /// Interval times, one per sample.
    pub tau: Vec<f64>,
    /// The static rate.
    pub omega0: f64,
    pub noise: Noise,
    /// Correlation time of the bias (time unit of tau); `None`: a constant bias per record.
    pub bias_corr_time: Option<f64>,
    pub quantization: Quantization,
}

impl Model {
    pub fn new(
        tau: Vec<f64>,
        omega0: f64,
        noise: Noise,
        bias_corr_time: Option<f64>,
        quantization: Quantization,
    ) -> Result<Self> {
        if tau.is_empty() {
            return Err(Error::invalid("n", "must be >= 1"));
        }
        check_positive_slice("tau", &tau)?;
        if !omega0.is_finite() {
            return Err(Error::NonFinite {
                arg: "omega0",
                index: 0,
            });
        }
        if let Some(tc) = bias_corr_time {
            check_positive("bias_corr_time", std::iter::once(&tc))?;
        }
        Ok(Model {
            tau,
            omega0,
            noise,
            bias_corr_time,
            quantization,
        })
    }

    pub fn n(&self) -> usize {
        self.tau.len()
    }
}

/// The per-sample constants of a model, computed once.
pub(crate) struct Sampler<'a> {
    model: &'a Model,
    /// Gauss-Markov step `b_i = phi_i b_{i-1} + innov_i z`, between interval midpoints
    /// (empty for a constant bias: no per-sample tables to allocate and fill).
    phi: Vec<f64>,
    innov: Vec<f64>,
    bias_sd: f64,
    q_scale: f64,
}

impl<'a> Sampler<'a> {
    pub(crate) fn new(model: &'a Model) -> Self {
        let tau = &model.tau;
        let noise = model.noise;
        let bias_sd = noise.b2.sqrt();
        let (phi, innov) = match model.bias_corr_time {
            Some(tc) if bias_sd > 0.0 => {
                let phi: Vec<f64> = (0..tau.len())
                    .map(|i| {
                        let gap = if i == 0 {
                            0.0
                        } else {
                            0.5 * (tau[i - 1] + tau[i])
                        };
                        (-gap / tc).exp()
                    })
                    .collect();
                let innov = phi
                    .iter()
                    .map(|p| bias_sd * (1.0 - p * p).max(0.0).sqrt())
                    .collect();
                (phi, innov)
            }
            _ => (Vec::new(), Vec::new()),
        };
        let q_scale = match model.quantization {
            Quantization::Gauss => noise.sigma_q2.sqrt(),
            Quantization::Uniform => (3.0 * noise.sigma_q2).sqrt(),
        };
        Sampler {
            model,
            phi,
            innov,
            bias_sd,
            q_scale,
        }
    }

    #[inline]
    fn latch(&self, rng: &mut Xoshiro256PlusPlus) -> f64 {
        match self.model.quantization {
            Quantization::Gauss => self.q_scale * standard_normal(rng),
            Quantization::Uniform => self.q_scale * (2.0 * rng.random::<f64>() - 1.0),
        }
    }

    /// Fills `out` (length n) with one record of eq 1. A record longer than `LONG_CHUNK`
    /// takes one number from `rng` as its key and is drawn in chunks on all cores
    /// (`record_long`).
    pub(crate) fn record(&self, rng: &mut Xoshiro256PlusPlus, out: &mut [f64]) {
        if out.len() > LONG_CHUNK {
            return self.record_long(rng.random::<u64>(), out);
        }
        self.record_from(rng, out);
    }

    /// A long record in chunks of `LONG_CHUNK` samples, chunk `c` from the stream
    /// `block_rng(key, c)` and the record's start (its bias, its first latch) from
    /// `block_rng(key, u64::MAX)`, so the same numbers on any number of threads. Each chunk
    /// is drawn from a bias and a previous latch of 0; then the latches are joined (the
    /// chunk's first difference less the previous chunk's last latch) and the Gauss-Markov
    /// bias, linear in its start, gets each chunk's true start carried in:
    /// `b_i = b_local_i + prod_{s<=k<=i} phi_k b_{s-1}`.
    fn record_long(&self, key: u64, out: &mut [f64]) {
        let m = self.model;
        let n = out.len();
        let mut head = block_rng(key, u64::MAX);
        let bias0 = if self.bias_sd > 0.0 {
            self.bias_sd * standard_normal(&mut head)
        } else {
            0.0
        };
        let q_init = if self.q_scale > 0.0 {
            self.latch(&mut head)
        } else {
            0.0
        };
        let drifting = !self.phi.is_empty();
        let chunks = n.div_ceil(LONG_CHUNK);
        // per chunk: (local bias at its end, product of its phi, its last latch)
        let ends = std::sync::Mutex::new(vec![(0.0f64, 1.0f64, 0.0f64); chunks]);
        crate::par::for_each_chunk(out, LONG_CHUNK, |c, slot| {
            let mut rng = block_rng(key, c as u64);
            let start = c * LONG_CHUNK;
            let end = self.chunk(
                &mut rng,
                start,
                slot,
                if drifting { 0.0 } else { bias0 },
                0.0,
            );
            ends.lock().unwrap_or_else(|e| e.into_inner())[c] = end;
        });
        let ends = ends.into_inner().unwrap_or_else(|e| e.into_inner());
        let (mut carry, mut q_prev) = (bias0, q_init);
        let mut starts = Vec::with_capacity(chunks);
        for (c, &(b_end, prod, q_last)) in ends.iter().enumerate() {
            starts.push(carry);
            out[c * LONG_CHUNK] -= q_prev;
            q_prev = q_last;
            carry = b_end + prod * carry;
        }
        if drifting {
            crate::par::for_each_chunk(out, LONG_CHUNK, |c, slot| {
                let start = c * LONG_CHUNK;
                let mut prod = 1.0;
                for (j, d) in slot.iter_mut().enumerate() {
                    prod *= self.phi[start + j];
                    *d += m.tau[start + j] * prod * starts[c];
                }
            });
        }
    }

    /// Samples `start..start + out.len()` of a record whose bias at sample `start - 1` is
    /// `bias` (sample 0: its own bias) and whose latch before them is `q_prev`. Returns (the
    /// bias at the end, the product of phi over the chunk, the last latch).
    fn chunk(
        &self,
        rng: &mut Xoshiro256PlusPlus,
        start: usize,
        out: &mut [f64],
        bias: f64,
        q_prev: f64,
    ) -> (f64, f64, f64) {
        let m = self.model;
        let has_q = self.q_scale > 0.0;
        let has_arw = m.noise.sigma_r2 > 0.0;
        let drifting = !self.phi.is_empty();
        let sigma_r2 = m.noise.sigma_r2;
        let (mut bias, mut prod, mut q_prev) = (bias, 1.0, q_prev);
        for (j, slot) in out.iter_mut().enumerate() {
            let i = start + j;
            if drifting && i > 0 {
                bias = self.phi[i] * bias + self.innov[i] * standard_normal(rng);
                prod *= self.phi[i];
            }
            let t = m.tau[i];
            let mut d = (m.omega0 + bias) * t;
            if has_arw {
                // sigma_R sqrt(tau_i)
                d += (sigma_r2 * t).sqrt() * standard_normal(rng);
            }
            if has_q {
                let q = self.latch(rng);
                d += q - q_prev;
                q_prev = q;
            }
            *slot = d;
        }
        (bias, prod, q_prev)
    }

    /// `record` drawn sample by sample from `rng`: the bias, the first latch, then the
    /// samples.
    fn record_from(&self, rng: &mut Xoshiro256PlusPlus, out: &mut [f64]) {
        let bias = if self.bias_sd > 0.0 {
            self.bias_sd * standard_normal(rng)
        } else {
            0.0
        };
        let q_prev = if self.q_scale > 0.0 {
            self.latch(rng)
        } else {
            0.0
        };
        self.chunk(rng, 0, out, bias, q_prev);
    }
}

/// The stream of block `block` for `seed` (SplitMix64-mixed, so nearby seeds and blocks
/// give unrelated streams).
pub fn block_rng(seed: u64, block: u64) -> Xoshiro256PlusPlus {
    let mut z = seed ^ block.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    Xoshiro256PlusPlus::seed_from_u64(z ^ (z >> 31))
}

/// `n` standard normals of one stream (`block_rng(seed, 0)`): the generator alone, the
/// limit a simulation is measured against (benchmarks/run.py).
pub fn standard_normals(n: usize, seed: u64) -> Result<Vec<f64>> {
    let mut out = zeros("n", n)?;
    let mut rng = block_rng(seed, 0);
    for slot in out.iter_mut() {
        *slot = standard_normal(&mut rng);
    }
    Ok(out)
}

fn check_reps(reps: usize) -> Result<()> {
    if reps == 0 {
        return Err(Error::invalid("reps", "must be >= 1"));
    }
    Ok(())
}

/// `reps` records of eq 1, row-major `(reps, n)`; blocks run in parallel.
pub fn simulate(model: &Model, reps: usize, seed: u64, cancel: &Cancel) -> Result<Vec<f64>> {
    check_reps(reps)?;
    let n = model.n();
    let len = reps
        .checked_mul(n)
        .ok_or_else(|| Error::invalid("reps", "reps x n overflows"))?;
    let sampler = Sampler::new(model);
    let mut out = zeros("reps", len)?;
    crate::par::for_each_chunk(&mut out, BLOCK_REPS * n, |b, chunk| {
        if cancel.is_set() {
            return;
        }
        let mut rng = block_rng(seed, b as u64);
        for rec in chunk.chunks_exact_mut(n) {
            sampler.record(&mut rng, rec);
        }
    });
    cancel.check()?;
    Ok(out)
}

/// Count, mean and sum of squared deviations of one method's estimates in one block.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Moments {
    pub count: f64,
    pub mean: f64,
    pub m2: f64,
}

impl Moments {
    fn of(values: &[f64]) -> Self {
        let count = values.len() as f64;
        let mean = values.iter().sum::<f64>() / count;
        let m2 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
        Moments { count, mean, m2 }
    }

    /// Merges blocks in the order given: the pooled mean and sum of squared deviations
    /// (exact decomposition, so the result depends only on the blocks, not on how they
    /// were computed or chunked).
    pub fn merge(blocks: &[Moments]) -> Moments {
        let count: f64 = blocks.iter().map(|b| b.count).sum();
        if count == 0.0 {
            return Moments::default();
        }
        let mean = blocks.iter().map(|b| b.count * b.mean).sum::<f64>() / count;
        let m2 = blocks
            .iter()
            .map(|b| b.m2 + b.count * (b.mean - mean) * (b.mean - mean))
            .sum();
        Moments { count, mean, m2 }
    }
}

/// Monte Carlo of the estimators `weights[k]` on records of `model`, for the blocks
/// `first_block .. first_block + n_blocks` of a run of `reps` repetitions. Each record is
/// drawn sample by sample into a buffer, estimated with every method, and dropped.
/// Returns `moments[block][method]`.
pub fn monte_carlo_blocks(
    model: &Model,
    weights: &[Vec<f64>],
    reps: usize,
    seed: u64,
    first_block: usize,
    n_blocks: usize,
) -> Result<Vec<Vec<Moments>>> {
    check_reps(reps)?;
    let n = model.n();
    if weights.is_empty() {
        return Err(Error::invalid(
            "methods",
            "must name at least one estimator",
        ));
    }
    for w in weights {
        check_weights(w, n)?;
    }
    let total_blocks = reps.div_ceil(BLOCK_REPS);
    if first_block + n_blocks > total_blocks {
        return Err(Error::invalid(
            "blocks",
            format!("{first_block}+{n_blocks} exceeds the {total_blocks} blocks of {reps} reps"),
        ));
    }
    let sampler = Sampler::new(model);
    let denominators: Vec<f64> = weights.iter().map(|w| dot(w, &model.tau)).collect();
    let mut stats = vec![Vec::new(); n_blocks];
    crate::par::for_each_chunk(&mut stats, 1, |k, slot| {
        let b = first_block + k;
        slot[0] = {
            let mut rng = block_rng(seed, b as u64);
            let in_block = BLOCK_REPS.min(reps - b * BLOCK_REPS);
            let mut record = vec![0.0; n];
            let mut estimates = vec![Vec::with_capacity(in_block); weights.len()];
            for _ in 0..in_block {
                sampler.record(&mut rng, &mut record);
                for ((est, w), den) in estimates.iter_mut().zip(weights).zip(&denominators) {
                    est.push(dot(w, &record) / den);
                }
            }
            estimates.iter().map(|e| Moments::of(e)).collect()
        };
    });
    Ok(stats)
}

/// The rate-table instrument (docs/theory.md, "The instrument"): settings, in the units of
/// each field's name.
#[derive(Debug, Clone)]
pub struct RateTable {
    /// Intervals (mark passes minus one) to record.
    pub n: usize,
    /// Static rate, deg/h.
    pub omega0_dph: f64,
    /// Bias-instability variance b2 ((deg/h)^2) and ARW sigma_r2 ((deg/h)^2 h).
    pub b2: f64,
    pub sigma_r2: f64,
    /// Bias correlation time, h; None: constant.
    pub bias_corr_time_h: Option<f64>,
    /// Table cruise rate, deg/s, and acceleration, deg/s^2.
    pub table_rate_dps: f64,
    pub accel_dps2: f64,
    /// Weight of one gyro pulse, deg.
    pub pulse_deg: f64,
    /// Standard deviation of the latch time relative to the true mark pass, s.
    pub jitter_s: f64,
}

/// What the instrument records: the `n + 1` mark passes and what follows from them.
#[derive(Debug, Clone, PartialEq)]
pub struct RateTableRecord {
    /// Mark pass times, h (n + 1).
    pub pass_times_h: Vec<f64>,
    /// Latched gyro counter, whole pulses (n + 1).
    pub counts: Vec<i64>,
    /// Direction of the table at each pass, +1 or -1 (n + 1).
    pub direction: Vec<i64>,
    /// Whole table turns between consecutive passes: +1, 0 or -1 (n).
    pub turns: Vec<i64>,
    /// Interval times, h (n).
    pub tau_h: Vec<f64>,
    /// RBRLG output of eq 1, deg (n): pulses x weight minus the turns.
    pub dtheta_deg: Vec<f64>,
    /// The bias averaged over the record's time, deg/h: the record measures
    /// `omega0 + bias` (a bias constant over the record is this one draw).
    pub bias_dph: f64,
}

impl RateTable {
    /// Cruise time between the marks (one turn) and turnaround time (out past the mark,
    /// stop, back), s. The reversal points are half a turn beyond the marks, so each
    /// period (two turns forward, two back) has four passes, all at cruise speed.
    pub fn interval_times_s(&self) -> Result<(f64, f64)> {
        check_positive("table_rate", std::iter::once(&self.table_rate_dps))?;
        check_positive("acceleration", std::iter::once(&self.accel_dps2))?;
        let (w, a) = (self.table_rate_dps, self.accel_dps2);
        let braking_deg = w * w / (2.0 * a);
        if braking_deg >= 180.0 {
            return Err(Error::invalid(
                "acceleration",
                format!("too low: braking from {w} deg/s takes {braking_deg:.1} deg, more than the 180 deg before reversal"),
            ));
        }
        Ok((360.0 / w, 360.0 / w + w / a))
    }

    pub fn run(&self, seed: u64, cancel: &Cancel) -> Result<RateTableRecord> {
        if self.n == 0 {
            return Err(Error::invalid("n", "must be >= 1"));
        }
        // six arrays of n + 1 values
        check_alloc("n", (self.n as u128 + 1) * 6, 8)?;
        if !self.omega0_dph.is_finite() {
            return Err(Error::NonFinite {
                arg: "omega0",
                index: 0,
            });
        }
        Noise::new(self.b2, self.sigma_r2, 0.0)?;
        check_positive("pulse", std::iter::once(&self.pulse_deg))?;
        if !(self.jitter_s.is_finite() && self.jitter_s >= 0.0) {
            return Err(Error::invalid(
                "jitter",
                format!("must be finite and >= 0, got {}", self.jitter_s),
            ));
        }
        if let Some(tc) = self.bias_corr_time_h {
            check_positive("bias_corr_time", std::iter::once(&tc))?;
        }
        let (cruise_s, turn_s) = self.interval_times_s()?;
        let n = self.n;
        // Period: 0 fwd -> 360 fwd (+1 turn), -> 360 back (turnaround at 540), -> 0 back
        // (-1 turn), -> 0 fwd (turnaround at -180).
        let pattern_s = [cruise_s, turn_s, cruise_s, turn_s];
        let pattern_turns = [1i64, 0, -1, 0];
        let pass_dir = [1i64, 1, -1, -1];
        let mark_deg = [0.0, 360.0, 360.0, 0.0];
        let mut rng = block_rng(seed, u64::MAX);
        let bias_sd = self.b2.sqrt();
        let mut bias = bias_sd * standard_normal(&mut rng);
        let mut rec = RateTableRecord {
            pass_times_h: Vec::with_capacity(n + 1),
            counts: Vec::with_capacity(n + 1),
            direction: Vec::with_capacity(n + 1),
            turns: Vec::with_capacity(n),
            tau_h: Vec::with_capacity(n),
            dtheta_deg: Vec::with_capacity(n),
            bias_dph: 0.0,
        };
        let (mut bias_time, mut time_h) = (0.0, 0.0);
        let mut inertial_deg = 0.0; // integral of (omega0 + bias) + ARW at the pass
        let mut prev_tau_h = 0.0;
        let rate_dps = self.table_rate_dps;
        for k in 0..=n {
            if k % (1 << 16) == 0 {
                cancel.check()?;
            }
            let phase = k % 4;
            if k > 0 {
                let tau_h = pattern_s[(k - 1) % 4] / 3600.0;
                // Gauss-Markov step between interval midpoints, as in `Sampler`.
                if let (Some(tc), true) = (self.bias_corr_time_h, k > 1) {
                    let phi = (-(0.5 * (prev_tau_h + tau_h)) / tc).exp();
                    let z = standard_normal(&mut rng);
                    bias = phi * bias + bias_sd * (1.0 - phi * phi).sqrt() * z;
                }
                let arw = standard_normal(&mut rng);
                inertial_deg +=
                    (self.omega0_dph + bias) * tau_h + (self.sigma_r2 * tau_h).sqrt() * arw;
                bias_time += bias * tau_h;
                time_h += tau_h;
                prev_tau_h = tau_h;
            }
            // The counter latches at the pass plus jitter: the table has moved dir * rate * dt
            // past the mark and the gyro has turned (omega0 + bias) dt more.
            let dt_s = self.jitter_s * standard_normal(&mut rng);
            let gyro_deg = mark_deg[phase]
                + pass_dir[phase] as f64 * rate_dps * dt_s
                + inertial_deg
                + (self.omega0_dph + bias) * dt_s / 3600.0;
            let count = (gyro_deg / self.pulse_deg).floor();
            if !count.is_finite() || count.abs() > 9.0e15 {
                return Err(Error::invalid(
                    "pulse",
                    "the counter overflows: pulse weight too small for the record",
                ));
            }
            let count = count as i64;
            let t_h = if k == 0 {
                0.0
            } else {
                rec.pass_times_h[k - 1] + pattern_s[(k - 1) % 4] / 3600.0
            };
            if k > 0 {
                let turns = pattern_turns[(k - 1) % 4];
                rec.turns.push(turns);
                rec.tau_h.push(pattern_s[(k - 1) % 4] / 3600.0);
                rec.dtheta_deg.push(
                    (count - rec.counts[k - 1]) as f64 * self.pulse_deg - 360.0 * turns as f64,
                );
            }
            rec.pass_times_h.push(t_h);
            rec.counts.push(count);
            rec.direction.push(pass_dir[phase]);
        }
        rec.bias_dph = bias_time / time_h;
        Ok(rec)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(n: usize, noise: Noise, tc: Option<f64>) -> Model {
        let tau = (0..n).map(|i| [2.9, 2.4, 2.9, 2.4][i % 4]).collect();
        Model::new(tau, 7.1, noise, tc, Quantization::Gauss).unwrap()
    }

    #[test]
    fn same_seed_same_numbers_across_thread_counts() {
        let m = model(40, Noise::new(0.3, 1.0, 0.5).unwrap(), Some(50.0));
        let a = simulate(&m, 1000, 42, &Cancel::new()).unwrap();
        let b = crate::par::on_one_thread(|| simulate(&m, 1000, 42, &Cancel::new()).unwrap());
        assert_eq!(a, b);
        assert_ne!(a, simulate(&m, 1000, 43, &Cancel::new()).unwrap());
        // the first records do not depend on how many are drawn
        assert_eq!(
            &a[..40 * 300],
            &simulate(&m, 300, 42, &Cancel::new()).unwrap()[..]
        );
    }

    #[test]
    fn noise_free_is_omega0_tau() {
        let m = model(12, Noise::new(0.0, 0.0, 0.0).unwrap(), None);
        let d = simulate(&m, 3, 1, &Cancel::new()).unwrap();
        for (i, v) in d.iter().enumerate() {
            assert!((v - 7.1 * m.tau[i % 12]).abs() < 1e-12);
        }
    }

    #[test]
    fn monte_carlo_sees_the_same_records_as_simulate() {
        let m = model(16, Noise::new(0.1, 1.0, 0.5).unwrap(), None);
        let w = vec![vec![1.0; 16]];
        let reps = 600; // three blocks, the last partial
        let stats = monte_carlo_blocks(&m, &w, reps, 9, 0, 3).unwrap();
        let d = simulate(&m, reps, 9, &Cancel::new()).unwrap();
        let t: f64 = m.tau.iter().sum();
        let est: Vec<f64> = d
            .chunks_exact(16)
            .map(|r| r.iter().sum::<f64>() / t)
            .collect();
        let direct = Moments::of(&est);
        let merged = Moments::merge(&stats.iter().map(|b| b[0]).collect::<Vec<_>>());
        assert_eq!(merged.count, 600.0);
        assert!((merged.mean - direct.mean).abs() < 1e-12 * direct.mean.abs());
        assert!((merged.m2 - direct.m2).abs() < 1e-10 * direct.m2);
        assert!(monte_carlo_blocks(&m, &w, reps, 9, 2, 2).is_err());
    }

    #[test]
    fn rate_table_pattern() {
        let table = RateTable {
            n: 41,
            omega0_dph: 7.1,
            b2: 0.0,
            sigma_r2: 0.0,
            bias_corr_time_h: None,
            table_rate_dps: 150.0,
            accel_dps2: 1000.0,
            pulse_deg: 1e-5,
            jitter_s: 0.0,
        };
        let r = table.run(3, &Cancel::new()).unwrap();
        assert_eq!(r.tau_h.len(), 41);
        assert_eq!(r.counts.len(), 42);
        for i in 4..41 {
            assert_eq!(r.tau_h[i], r.tau_h[i - 4]);
        }
        assert!((r.tau_h[0] * 3600.0 - 2.4).abs() < 1e-12);
        assert!((r.tau_h[1] * 3600.0 - 2.55).abs() < 1e-12);
        // with no noise the only error is the pulse quantization
        for (d, t) in r.dtheta_deg.iter().zip(&r.tau_h) {
            assert!((d - 7.1 * t).abs() <= 1e-5 + 1e-12);
        }
        let slow = RateTable {
            accel_dps2: 50.0,
            ..table
        };
        assert_eq!(
            slow.run(1, &Cancel::new()).unwrap_err().arg(),
            "acceleration"
        );
    }

    /// A record of more than one `LONG_CHUNK`, drawn on all threads and on one.
    fn long(noise: Noise, tc: Option<f64>, q: Quantization) -> (Model, Vec<f64>) {
        let n = 2 * LONG_CHUNK + 12345;
        let tau: Vec<f64> = (0..n)
            .map(|i| [2.4, 2.55, 2.4, 2.55][i % 4] / 3600.0)
            .collect();
        let model = Model::new(tau, 7.1, noise, tc, q).unwrap();
        let many = simulate(&model, 1, 11, &Cancel::new()).unwrap();
        let one = crate::par::on_one_thread(|| simulate(&model, 1, 11, &Cancel::new()).unwrap());
        assert_eq!(many, one, "a long record depends on the thread count");
        (model, many)
    }

    #[test]
    fn long_records_join_their_chunks_latch_to_latch() {
        // latch error alone: the running sum less omega tau telescopes to q_i - q_init, which
        // stays within one uniform latch's width (2 sqrt 3 sigma_q) unless a join is wrong
        let (model, d) = long(
            Noise::new(0.0, 0.0, 1e-8).unwrap(),
            None,
            Quantization::Uniform,
        );
        let (mut acc, mut lo, mut hi) = (0.0f64, 0.0f64, 0.0f64);
        for (x, t) in d.iter().zip(&model.tau) {
            acc += x - model.omega0 * t;
            lo = lo.min(acc);
            hi = hi.max(acc);
        }
        let width = 2.0 * (3.0f64 * 1e-8).sqrt();
        assert!(hi - lo <= width * (1.0 + 1e-6), "{} > {width}", hi - lo);
        assert!(hi - lo > 0.9 * width);
    }

    #[test]
    fn long_records_carry_the_drifting_bias_across_chunks() {
        // the bias alone, correlated over far longer than a sample: every step's innovation
        // b_i - phi_i b_(i-1), the chunks' first samples included, has its own sd; at
        // tc = 1000 h a chunk (688 h) keeps half its start, so the carry spans chunks
        for tc in [0.5, 1000.0] {
            let (model, d) = long(
                Noise::new(1e-2, 0.0, 0.0).unwrap(),
                Some(tc),
                Quantization::Gauss,
            );
            let sampler = Sampler::new(&model);
            let b: Vec<f64> = d
                .iter()
                .zip(&model.tau)
                .map(|(x, t)| x / t - model.omega0)
                .collect();
            let mut worst = 0.0f64;
            for i in 1..b.len() {
                let z = (b[i] - sampler.phi[i] * b[i - 1]) / sampler.innov[i];
                worst = worst.max(z.abs());
            }
            assert!(
                worst < 6.5,
                "tc {tc}: an innovation of {worst} sd: a chunk's bias was not carried"
            );
            if tc < 1.0 {
                // over 1400 correlation times the bias keeps its stationary spread
                let var = b.iter().map(|x| x * x).sum::<f64>() / b.len() as f64;
                assert!(var > 0.7e-2 && var < 1.3e-2, "{var}");
            }
        }
    }
}
