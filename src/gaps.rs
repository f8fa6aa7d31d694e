//! The deviation family over a rate series with missing samples (NaN), docs/theory.md,
//! "Gaps": a term counts only when every sample it uses is present. One pass builds the
//! cumulative sum of the rate (NaN as 0, less the mean of the present samples: the
//! differences do not see a constant) and the cumulative count of missing samples; each
//! averaging factor is then one pass over them (in parallel over the factors).

use crate::error::{Error, Result};

/// The kinds of deviation with a gap form.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GapKind {
    /// Overlapping Allan: second differences of m-averages over 2m samples.
    Allan,
    /// Overlapping Hadamard: third differences over 3m samples.
    Hadamard,
    /// Modified Allan: m consecutive second differences, over 3m - 1 samples.
    Modified,
}

impl GapKind {
    pub fn parse(kind: &str) -> Result<Self> {
        match kind {
            "oadev" => Ok(GapKind::Allan),
            "ohdev" => Ok(GapKind::Hadamard),
            "mdev" | "tdev" => Ok(GapKind::Modified),
            _ => Err(Error::invalid(
                "kind",
                format!("no gap form for {kind:?} (oadev, ohdev, mdev, tdev)"),
            )),
        }
    }

    /// Rate samples one term uses.
    pub fn span(self, m: usize) -> usize {
        match self {
            GapKind::Allan => 2 * m,
            GapKind::Hadamard => 3 * m,
            GapKind::Modified => 3 * m - 1,
        }
    }
}

/// `(variance, terms)` at each averaging factor of `ms`: the mean square of the counted
/// terms in rate units squared (NaN and 0 terms where none counts).
pub fn gap_variances(y: &[f64], kind: GapKind, ms: &[usize]) -> Result<Vec<(f64, usize)>> {
    if y.iter().any(|v| v.is_infinite()) {
        return Err(Error::invalid(
            "y",
            "contains inf (NaN marks a missing sample)",
        ));
    }
    if ms.contains(&0) {
        return Err(Error::invalid("m", "averaging factors must be >= 1"));
    }
    let n = y.len();
    let (mut total, mut present) = (0.0, 0usize);
    for &v in y {
        if !v.is_nan() {
            total += v;
            present += 1;
        }
    }
    let centre = if present > 0 {
        total / present as f64
    } else {
        0.0
    };
    let mut s = Vec::with_capacity(n + 1);
    let mut c = Vec::with_capacity(n + 1);
    let (mut acc, mut bad) = (0.0f64, 0u32);
    s.push(0.0);
    c.push(0u32);
    for &v in y {
        if v.is_nan() {
            bad += 1;
        } else {
            acc += v - centre;
        }
        s.push(acc);
        c.push(bad);
    }
    Ok(crate::par::map(ms.len(), |i| {
        one_factor(&s, &c, kind, ms[i])
    }))
}

fn one_factor(s: &[f64], c: &[u32], kind: GapKind, m: usize) -> (f64, usize) {
    let n = s.len() - 1;
    let width = kind.span(m);
    if n < width {
        return (f64::NAN, 0);
    }
    let (mut sum, mut count) = (0.0f64, 0usize);
    match kind {
        // branch-free over zipped slices (no bounds checks; the compiler vectorises it):
        // a term's square enters times 1 when its window is clean, times 0 when not
        GapKind::Allan => {
            let len = n + 1 - 2 * m;
            let (mut acc, mut k) = (0.0f64, 0u64);
            for ((((&a, &b), &e), &c0), &c1) in s[2 * m..]
                .iter()
                .zip(&s[m..m + len])
                .zip(&s[..len])
                .zip(&c[..len])
                .zip(&c[2 * m..])
            {
                let d = a - 2.0 * b + e;
                let clean = (c0 == c1) as u64;
                acc += d * d * clean as f64;
                k += clean;
            }
            sum = acc;
            count = k as usize;
        }
        GapKind::Hadamard => {
            let len = n + 1 - 3 * m;
            let (mut acc, mut k) = (0.0f64, 0u64);
            for (((((&a, &b), &e), &f), &c0), &c1) in s[3 * m..]
                .iter()
                .zip(&s[2 * m..2 * m + len])
                .zip(&s[m..m + len])
                .zip(&s[..len])
                .zip(&c[..len])
                .zip(&c[3 * m..])
            {
                let d = a - 3.0 * b + 3.0 * e - f;
                let clean = (c0 == c1) as u64;
                acc += d * d * clean as f64;
                k += clean;
            }
            sum = acc;
            count = k as usize;
        }
        GapKind::Modified => {
            // the running sum of m consecutive second differences, each read once
            let second = |i: usize| s[i + 2 * m] - 2.0 * s[i + m] + s[i];
            let mut inner: f64 = (0..m).map(second).sum();
            let last = n + 1 - width; // terms j = 0..last
            for j in 0..last {
                if c[j + width] == c[j] {
                    sum += inner * inner;
                    count += 1;
                }
                if j + 1 < last {
                    inner += second(j + m) - second(j);
                }
            }
        }
    }
    if count == 0 {
        return (f64::NAN, 0);
    }
    let mf = m as f64;
    let (norm, scale) = match kind {
        GapKind::Allan => (2.0, mf * mf),
        GapKind::Hadamard => (6.0, mf * mf),
        GapKind::Modified => (2.0, mf * mf * mf * mf),
    };
    (sum / (norm * scale * count as f64), count)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_gaps_is_the_plain_allan_variance_and_a_gap_drops_its_terms() {
        let y: Vec<f64> = (0..64).map(|i| ((i * 37 % 11) as f64) - 5.0).collect();
        let plain = gap_variances(&y, GapKind::Allan, &[1, 3]).unwrap();
        // m = 1: mean of (y[i+1] - y[i])^2 / 2
        let want: f64 = y.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum::<f64>() / 63.0 / 2.0;
        assert!((plain[0].0 - want).abs() < 1e-12 * want && plain[0].1 == 63);
        let mut g = y.clone();
        g[10] = f64::NAN;
        let gapped = gap_variances(&g, GapKind::Allan, &[1]).unwrap();
        assert_eq!(gapped[0].1, 61);
        let modified = gap_variances(&g, GapKind::Modified, &[2]).unwrap();
        assert_eq!(modified[0].1, 64 - 5 + 1 - 5);
        assert!(gap_variances(&[1.0, f64::INFINITY], GapKind::Allan, &[1]).is_err());
        assert!(GapKind::parse("totdev").is_err());
    }
}
