//! Quantiles of the chi-square distribution for the confidence intervals (docs/theory.md,
//! "Confidence of a deviation"): the regularised incomplete gamma function (series and
//! continued fraction, Numerical Recipes 6.2) inverted by a safeguarded Newton iteration.

use crate::error::{Error, Result};

/// `ln Gamma(x)` for `x > 0` (Lanczos, g = 7, 9 terms; relative error near 1e-15).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // reflection
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularised lower incomplete gamma `P(a, x)`.
pub fn gamma_p(a: f64, x: f64) -> f64 {
    match incomplete_gamma(a, x) {
        Tail::Lower(p) => p,
        Tail::Upper(q) => 1.0 - q,
    }
}

/// Regularised upper incomplete gamma `Q(a, x) = 1 - P(a, x)`, accurate where it is small.
pub fn gamma_q(a: f64, x: f64) -> f64 {
    match incomplete_gamma(a, x) {
        Tail::Lower(p) => 1.0 - p,
        Tail::Upper(q) => q,
    }
}

/// The tail that the series (`x < a + 1`) or the continued fraction computes directly.
enum Tail {
    Lower(f64),
    Upper(f64),
}

fn incomplete_gamma(a: f64, x: f64) -> Tail {
    if x <= 0.0 {
        return Tail::Lower(0.0);
    }
    let log_front = -x + a * x.ln() - ln_gamma(a);
    if x < a + 1.0 {
        let (mut term, mut total, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..100_000 {
            ap += 1.0;
            term *= x / ap;
            total += term;
            if term.abs() < total.abs() * 1e-16 {
                break;
            }
        }
        return Tail::Lower(total * log_front.exp());
    }
    let tiny = 1e-300;
    let mut b = x + 1.0 - a;
    let (mut c, mut d) = (1.0 / tiny, 1.0 / b);
    let mut h = d;
    for i in 1..100_000 {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        if d.abs() < tiny {
            d = tiny;
        }
        c = b + an / c;
        if c.abs() < tiny {
            c = tiny;
        }
        d = 1.0 / d;
        let delta = d * c;
        h *= delta;
        if (delta - 1.0).abs() < 1e-16 {
            break;
        }
    }
    Tail::Upper(log_front.exp() * h)
}

/// The chi-square survival function `P(X > x)` with `df` degrees of freedom: the p-value of
/// a goodness-of-fit sum.
pub fn chi2_sf(x: f64, df: f64) -> Result<f64> {
    if !(df.is_finite() && df > 0.0) {
        return Err(Error::invalid(
            "df",
            format!("must be finite and > 0, got {df}"),
        ));
    }
    if x.is_nan() {
        return Err(Error::invalid("x", "is NaN"));
    }
    Ok(if x <= 0.0 {
        1.0
    } else {
        gamma_q(0.5 * df, 0.5 * x)
    })
}

/// The F survival function `P(F > x)` with `(d1, d2)` degrees of freedom (`d2` may be
/// infinite: then `chi2_sf(d1 x, d1)`): the p-value of a residual sum whose scale was itself
/// estimated on `d2` degrees of freedom.
pub fn f_sf(x: f64, d1: f64, d2: f64) -> Result<f64> {
    if !(d1.is_finite() && d1 > 0.0) {
        return Err(Error::invalid(
            "d1",
            format!("must be finite and > 0, got {d1}"),
        ));
    }
    if d2.is_nan() || d2 <= 0.0 {
        return Err(Error::invalid("d2", format!("must be > 0, got {d2}")));
    }
    if x.is_nan() {
        return Err(Error::invalid("x", "is NaN"));
    }
    if d2.is_infinite() {
        return chi2_sf(d1 * x, d1);
    }
    Ok(if x <= 0.0 {
        1.0
    } else {
        beta_inc(0.5 * d2, 0.5 * d1, d2 / (d2 + d1 * x))
    })
}

/// The standard normal quantile (Acklam's rational approximation, relative 1e-9): only the
/// starting point of the chi-square iteration.
fn normal_ppf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let tail = |q: f64| {
        let q = (-2.0 * q.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail(p)
    } else if p > 1.0 - 0.02425 {
        -tail(1.0 - p)
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// The `p` quantile of the chi-square distribution with `df` degrees of freedom, to
/// relative 1e-12: Wilson-Hilferty (or the lower-tail power law) to start, then Newton on
/// `P(df/2, x/2) = p` kept inside a shrinking bracket (bisection in log space otherwise).
pub fn chi2_ppf(p: f64, df: f64) -> Result<f64> {
    if !(p > 0.0 && p < 1.0) {
        return Err(Error::invalid("p", format!("must be in (0, 1), got {p}")));
    }
    if !(df > 0.0 && df.is_finite()) {
        return Err(Error::invalid(
            "df",
            format!("must be finite and > 0, got {df}"),
        ));
    }
    let a = df / 2.0;
    let z = normal_ppf(p);
    let h = 2.0 / (9.0 * df);
    let wilson_hilferty = df * (1.0 - h + z * h.sqrt()).powi(3);
    // far in the lower tail P(a, x/2) ~ (x/2)^a / Gamma(a + 1)
    let small = 2.0 * ((p.ln() + ln_gamma(a + 1.0)) / a).exp();
    let mut x = if wilson_hilferty > small {
        wilson_hilferty
    } else {
        small
    };
    let (mut lo, mut hi) = (0.0f64, f64::INFINITY);
    for _ in 0..300 {
        let f = gamma_p(a, x / 2.0) - p;
        if f > 0.0 {
            hi = hi.min(x);
        } else {
            lo = lo.max(x);
        }
        let density = ((a - 1.0) * (x / 2.0).ln() - x / 2.0 - ln_gamma(a)).exp() / 2.0;
        let mut next = if density > 0.0 {
            x - f / density
        } else {
            f64::NAN
        };
        if !(next > lo && next < hi && next.is_finite()) {
            next = if lo > 0.0 && hi.is_finite() {
                (lo * hi).sqrt()
            } else if hi.is_finite() {
                hi / 2.0
            } else {
                2.0 * x
            };
        }
        if (next - x).abs() <= 1e-12 * x {
            return Ok(next);
        }
        x = next;
    }
    Ok(x)
}

/// Regularised incomplete beta `I_x(a, b)` (continued fraction, modified Lentz; Numerical
/// Recipes 6.4), for `a, b > 0` and `0 <= x <= 1`.
pub fn beta_inc(a: f64, b: f64, x: f64) -> f64 {
    beta_inc_pair(a, b, (x, x.ln()), (1.0 - x, (1.0 - x).ln()))
}

/// `beta_inc` with `x` and `y = 1 - x` given apart, each with its logarithm, for an `x` near
/// 1 whose complement was computed without the cancellation of `1 - x`.
fn beta_inc_pair(a: f64, b: f64, (x, ln_x): (f64, f64), (y, ln_y): (f64, f64)) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if y <= 0.0 {
        return 1.0;
    }
    let front = (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * ln_x + b * ln_y).exp();
    // the continued fraction converges fast for x < (a + 1) / (a + b + 2); else by symmetry
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_fraction(a, b, x) / a
    } else {
        1.0 - front * beta_fraction(b, a, y) / b
    }
}

/// `P(T > t)` for `t >= 0`: `I_w(nu / 2, 1 / 2) / 2` with `w = nu / (nu + t^2)` and its
/// complement both from `z = t^2 / nu` (`1 - w` taken by subtraction lost its digits where
/// `t^2` is small against `nu`: the quantiles near the median were off by up to 1 %).
fn t_tail(t: f64, nu: f64) -> f64 {
    let z = t * t / nu;
    if z == f64::INFINITY {
        return 0.0;
    }
    let lz = z.ln_1p();
    0.5 * beta_inc_pair(
        0.5 * nu,
        0.5,
        (1.0 / (1.0 + z), -lz),
        (z / (1.0 + z), z.ln() - lz),
    )
}

fn beta_fraction(a: f64, b: f64, x: f64) -> f64 {
    let tiny = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < tiny {
        d = tiny;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..100_000 {
        let m = m as f64;
        let m2 = 2.0 * m;
        for aa in [
            m * (b - m) * x / ((qam + m2) * (a + m2)),
            -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2)),
        ] {
            d = 1.0 + aa * d;
            if d.abs() < tiny {
                d = tiny;
            }
            c = 1.0 + aa / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            h *= d * c;
        }
        if (d * c - 1.0).abs() < 1e-16 {
            break;
        }
    }
    h
}

/// Student's t distribution function `P(T <= t)` with `nu > 0` degrees of freedom.
pub fn t_cdf(t: f64, nu: f64) -> f64 {
    if t.is_nan() {
        return f64::NAN;
    }
    if nu.is_infinite() {
        return 0.5 * erfc(-t / std::f64::consts::SQRT_2);
    }
    let tail = t_tail(t.abs(), nu);
    if t > 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// `erfc(x)` to relative 1e-13 (Numerical Recipes' Chebyshev fit, erfccheb, from the
/// incomplete gamma identity where that is more accurate).
fn erfc(x: f64) -> f64 {
    if x < 0.0 {
        return 2.0 - erfc(-x);
    }
    if x == 0.0 {
        return 1.0;
    }
    gamma_q(0.5, x * x)
}

/// The `p` quantile of Student's t with `nu > 0` degrees of freedom (infinite: the normal),
/// to relative 1e-12: bisection on a bracket from the normal quantile, then Newton.
pub fn t_ppf(p: f64, nu: f64) -> Result<f64> {
    if !(p > 0.0 && p < 1.0) {
        return Err(Error::invalid("p", format!("must be in (0, 1), got {p}")));
    }
    if nu.is_nan() || nu <= 0.0 {
        return Err(Error::invalid("nu", format!("must be > 0, got {nu}")));
    }
    if p < 0.5 {
        return t_ppf(1.0 - p, nu).map(|t| -t);
    }
    if p == 0.5 {
        return Ok(0.0);
    }
    let z = normal_ppf(p);
    if nu.is_infinite() || nu > 1e12 {
        // Newton on the normal itself
        let mut x = z;
        for _ in 0..8 {
            let f = t_cdf(x, f64::INFINITY) - p;
            let dens = (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
            x -= f / dens;
        }
        return Ok(x);
    }
    let ln_norm =
        ln_gamma(0.5 * (nu + 1.0)) - ln_gamma(0.5 * nu) - 0.5 * (nu * std::f64::consts::PI).ln();
    // Newton from the Cornish-Fisher expansion (Abramowitz & Stegun 26.7.5; within 1e-6 of
    // the quantile for large nu, so one or two steps), safeguarded by the bracket the steps
    // leave: the t quantile lies above the normal one
    let (mut lo, mut hi) = (z.max(0.0) * 0.999, f64::INFINITY);
    let z2 = z * z;
    let g = [
        z * (z2 + 1.0) / 4.0,
        z * ((5.0 * z2 + 16.0) * z2 + 3.0) / 96.0,
        z * (((3.0 * z2 + 19.0) * z2 + 17.0) * z2 - 15.0) / 384.0,
        z * ((((79.0 * z2 + 776.0) * z2 + 1482.0) * z2 - 1920.0) * z2 - 945.0) / 92160.0,
    ];
    let expansion = z + g[0] / nu + g[1] / (nu * nu) + g[2] / nu.powi(3) + g[3] / nu.powi(4);
    let mut x = if expansion.is_finite() && expansion > lo {
        expansion
    } else {
        z.max(1.0)
    };
    // P(T <= x) - p as q - P(T > x), q = 1 - p exact: no cancellation of two numbers near 1
    // (for p near 1 that left the Newton steps wandering in the rounding of t_cdf)
    let q = 1.0 - p;
    for _ in 0..400 {
        let f = q - t_tail(x, nu);
        if f > 0.0 {
            hi = x;
        } else {
            lo = x;
        }
        let dens = (ln_norm - 0.5 * (nu + 1.0) * (x * x / nu).ln_1p()).exp();
        let mut next = x - f / dens;
        // a small Newton step inside the bracket leaves an error of about
        // |d ln(density)/dx| step^2 / 2 (= |(nu + 1) x / (nu + x^2)| step^2 / 2; the cubic
        // term's is below 1e-15 |x| where the step is below 1e-5 |x|): within the
        // tolerance, no further evaluation is needed (two instead of three from the
        // expansion's start)
        let step = next - x;
        let curvature = (nu + 1.0) * x.abs() / (nu + x * x);
        let tol = next.abs().max(1e-300);
        if next > lo
            && next < hi
            && step.abs() <= 1e-5 * tol
            && 0.5 * curvature * step * step <= 1e-15 * tol
        {
            return Ok(next);
        }
        if !(next > lo && next < hi) {
            // outside the bracket: halve it, or while it has no upper end, double
            next = if hi.is_finite() {
                0.5 * (lo + hi)
            } else {
                2.0 * x.max(1.0)
            };
            if next > 1e300 {
                return Ok(f64::INFINITY);
            }
        }
        if (next - x).abs() <= 1e-13 * x.abs().max(1e-300) {
            return Ok(next);
        }
        x = next;
    }
    Ok(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f_survival_at_known_values() {
        // F_{0.95}(2, 10) = 4.102821015130399, F_{0.99}(3, 20) = 4.938193382310538
        assert!((f_sf(4.102_821_015_130_399, 2.0, 10.0).unwrap() - 0.05).abs() < 1e-10);
        assert!((f_sf(4.938_193_382_310_538, 3.0, 20.0).unwrap() - 0.01).abs() < 1e-10);
        // d2 -> inf: chi2 / d1
        let chi = chi2_sf(6.0, 2.0).unwrap();
        assert_eq!(f_sf(3.0, 2.0, f64::INFINITY).unwrap(), chi);
        assert!((f_sf(3.0, 2.0, 1e9).unwrap() - chi).abs() < 1e-6);
        assert!(
            f_sf(1.0, 0.0, 3.0).is_err()
                && f_sf(1.0, 2.0, -1.0).is_err()
                && f_sf(f64::NAN, 2.0, 3.0).is_err()
        );
    }

    #[test]
    fn chi2_quantiles_at_known_values() {
        // textbook values: chi2_{0.95}(1) = 3.841458820694124, chi2_{0.05}(10) = 3.9402991361190605
        assert!((chi2_ppf(0.95, 1.0).unwrap() / 3.841_458_820_694_124 - 1.0).abs() < 1e-11);
        assert!((chi2_ppf(0.05, 10.0).unwrap() / 3.940_299_136_119_060_5 - 1.0).abs() < 1e-10);
        // df = 2 is exponential: x = -2 ln(1 - p)
        for p in [1e-10f64, 0.1, 0.5, 0.9, 0.999] {
            let want = -2.0 * (-p).ln_1p();
            assert!(
                (chi2_ppf(p, 2.0).unwrap() / want - 1.0).abs() < 1e-10,
                "{p}"
            );
        }
        assert!(chi2_ppf(0.0, 1.0).is_err() && chi2_ppf(0.5, 0.0).is_err());
    }

    #[test]
    fn t_quantiles_at_known_values() {
        // t_{0.975}(1) = tan(0.475 pi), t_{0.975}(2) = 4.302652729911275, t_{0.975}(10) =
        // 2.2281388519649385 (scipy.stats.t.ppf), the normal 1.959963984540054
        let cases = [
            (1.0, (0.475 * std::f64::consts::PI).tan()),
            (2.0, 4.302_652_729_911_275),
            (10.0, 2.228_138_851_964_938_5),
            (f64::INFINITY, 1.959_963_984_540_054),
        ];
        for (nu, want) in cases {
            let got = t_ppf(0.975, nu).unwrap();
            assert!((got / want - 1.0).abs() < 1e-9, "nu {nu}: {got} vs {want}");
            assert!((t_cdf(want, nu) - 0.975).abs() < 1e-11);
        }
        assert!((t_ppf(0.025, 10.0).unwrap() + 2.228_138_851_964_938_5).abs() < 1e-9);
        assert!(t_ppf(1.0, 3.0).is_err() && t_ppf(0.5, 0.0).is_err());
    }
}
