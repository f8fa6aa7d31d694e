"""Pure-numpy references, written straight from the paper's equations and SPEC.md, with
no shared code with the package. Slow on purpose: loops where the paper has sums."""

from __future__ import annotations

import numpy as np


def net(x):
    """The paper's net[x]: the largest integer <= x."""
    return int(np.floor(x))


# --- estimators -----------------------------------------------------------------------


def mean_rate(dtheta, tau):
    """Eq 3: sum(dtheta) / T, T = sum(tau)."""
    dtheta = np.asarray(dtheta, float)
    tau = np.broadcast_to(np.asarray(tau, float), dtheta.shape)
    return dtheta.sum(axis=-1) / tau.sum(axis=-1)


def moving_average_rate_eq8(dtheta, tau, m):
    """Eq 7-8 literally (constant tau): F_k = mean of window k, result sum(F) / (M tau)."""
    dtheta = np.asarray(dtheta, float)
    n = dtheta.shape[-1]
    p = n - m + 1
    F = [dtheta[..., k : k + p].sum(axis=-1) / p for k in range(m)]
    return np.sum(F, axis=0) / (m * tau)


def moving_average_rate(dtheta, tau, m):
    """The unequal-tau form: the M windows' angle over the M windows' time."""
    dtheta = np.asarray(dtheta, float)
    tau = np.broadcast_to(np.asarray(tau, float), dtheta.shape)
    n = dtheta.shape[-1]
    p = n - m + 1
    angle = sum(dtheta[..., k : k + p].sum(axis=-1) for k in range(m))
    time = sum(tau[..., k : k + p].sum(axis=-1) for k in range(m))
    return angle / time


def weighted_rate(dtheta, tau, w):
    dtheta = np.asarray(dtheta, float)
    tau = np.broadcast_to(np.asarray(tau, float), dtheta.shape)
    return (dtheta * w).sum(axis=-1) / (tau * w).sum(axis=-1)


# --- weights ------------------------------------------------------------------------


def ma_weights(n, m):
    """Number of the M windows [k, k+P-1] that hold sample i, counted."""
    p = n - m + 1
    w = np.zeros(n)
    for k in range(m):
        w[k : k + p] += 1
    return w


def parabolic_weights(n):
    i = np.arange(1, n + 1)
    return i * (n + 1 - i).astype(float)


def covariance(tau, sigma_r2, sigma_q2):
    """Cov of dtheta under eq 1 without bias: sigma_r2 tau_i on the diagonal, and the
    differenced latch errors Q_i - Q_{i-1}: 2 sigma_q2 on, -sigma_q2 next to the diagonal."""
    tau = np.asarray(tau, float)
    n = tau.size
    D = 2 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
    return sigma_r2 * np.diag(tau) + sigma_q2 * D


def blue_weights(tau, sigma_r2, sigma_q2):
    tau = np.asarray(tau, float)
    return np.linalg.solve(covariance(tau, sigma_r2, sigma_q2), tau)


# --- variances ----------------------------------------------------------------------


def estimator_variance(w, tau, b2, sigma_r2, sigma_q2):
    """w' Sigma w / (w' tau)^2 + b2 with the dense covariance."""
    w = np.asarray(w, float)
    tau = np.broadcast_to(np.asarray(tau, float), w.shape)
    S = covariance(tau, sigma_r2, sigma_q2)
    return float(w @ S @ w / (w @ tau) ** 2 + b2)


def eq13(n, m):
    """Eq 13 as printed: sigma_R'^2 / sigma_R^2."""
    if m <= net((n + 1) / 2):
        return (-4 * m**2 + 3 * m + 1 + 3 * m * n) * n / (3 * m * (n - m + 1) ** 2)
    return (-4 * m**2 + 5 * m - 2 * n + 5 * m * n - n**2) * n / (3 * m**2 * (n - m + 1))


def eq14(n, m):
    """Eq 14 as printed: sigma_Q'^2 / sigma_Q^2."""
    if m <= net((n + 1) / 2):
        return n**2 / (m * (n - m + 1) ** 2)
    return n**2 / (m**2 * (n - m + 1))


def eq11(n, m, tau):
    """Eq 11: the ARW part of the MA variance over sigma_R^2."""
    if m <= net((n + 1) / 2):
        return (-4 * m**2 + 3 * m + 1 + 3 * m * n) / (3 * m * (n - m + 1) ** 2 * tau)
    return (-4 * m**2 + 5 * m - 2 * n + 5 * m * n - n**2) / (3 * m**2 * (n - m + 1) * tau)


def eq12(n, m, tau):
    """Eq 12: the quantization part of the MA variance over sigma_Q^2."""
    if m <= net((n + 1) / 2):
        return 2 / (m * (n - m + 1) ** 2 * tau**2)
    return 2 / (m**2 * (n - m + 1) * tau**2)


def ma_ratios_brute(n, m):
    """(sigma_R'/sigma_R, sigma_Q'/sigma_Q) from the window coefficients: the sum of squared
    window counts and the energy of their steps, against the mean estimator."""
    w = ma_weights(n, m)
    steps = np.diff(np.concatenate([[0.0], w, [0.0]]))
    total = w.sum()
    arw = (w**2).sum() / total**2 * n
    quant = (steps**2).sum() / total**2 * n**2 / 2
    return np.sqrt(arw), np.sqrt(quant)


def optimal_m(n, period=1, noise=None, tau=None):
    """Brute force over every feasible m; smaller m on ties. Without noise: maximise
    m P max(m, P) (eq 14 is n^2 over it) in exact integers. With noise (sigma_r2, sigma_q2):
    the least dense-covariance variance, ties within 1e-12 relative."""
    feasible = [m for m in range(1, n + 1) if (n - m + 1) % period == 0]
    if noise is None:
        keys = [m * (n - m + 1) * max(m, n - m + 1) for m in feasible]
        return feasible[keys.index(max(keys))]
    best, best_v = None, np.inf
    for m in feasible:
        v = estimator_variance(ma_weights(n, m), tau, 0.0, *noise)
        if v < best_v * (1 - 1e-12):
            best, best_v = m, v
    return best


# --- variance curves (docs/theory.md, "Variance curves and fits") ---------------------


def variance_curve(dtheta, tau, n, weights_of_segment):
    """The literal definition: consecutive segments from the first sample, remainder dropped, each
    estimated with the weights ``weights_of_segment(segment_tau)``, ddof = 1, T = mean
    segment time; plus the exact regressors a, b averaged over the segments."""
    dtheta = np.asarray(dtheta, float)
    tau = np.broadcast_to(np.asarray(tau, float), dtheta.shape)
    k = dtheta.size // n
    est, times, a, b = [], [], [], []
    for s in range(k):
        d, t = dtheta[s * n : (s + 1) * n], tau[s * n : (s + 1) * n]
        w = weights_of_segment(t)
        est.append(np.sum(w * d) / np.sum(w * t))
        times.append(t.sum())
        steps = np.diff(np.concatenate([[0.0], w, [0.0]]))
        a.append(np.sum(w * w * t) / np.sum(w * t) ** 2)
        b.append(np.sum(steps**2) / np.sum(w * t) ** 2)
    return np.mean(times), np.var(est, ddof=1), k, np.mean(a), np.mean(b)


def ieee952_rate(n, tau0, rng, *, Q=0.0, N=0.0, B=0.0, K=0.0):
    """A rate series of IEEE Std 952's noise terms, each with its textbook Allan variance:
    quantization (white phase of sd Q, 3 Q^2 / tau^2), angle random walk (white rate,
    N^2 / tau), bias instability (flicker rate of one-sided PSD B^2 / (pi f), (2 ln 2 / pi)
    B^2; drawn by FFT on 4 n points and cut, so the record is not periodic) and rate random
    walk (cumulative white rate, K^2 tau / 3)."""
    y = np.zeros(n)
    if Q:
        y += np.diff(rng.normal(size=n + 1) * Q) / tau0
    if N:
        y += rng.normal(size=n) * N / np.sqrt(tau0)
    if B:
        length = 4 * n
        f = np.fft.rfftfreq(length, tau0)
        amp = np.zeros(f.size)
        amp[1:] = np.sqrt(B * B / (np.pi * f[1:]) * length / (2 * tau0))
        z = (rng.normal(size=f.size) + 1j * rng.normal(size=f.size)) / np.sqrt(2)
        z[-1] = rng.normal()  # the Nyquist bin of an even length is real
        y += np.fft.irfft(amp * z, n=length)[:n]
    if K:
        y += np.cumsum(rng.normal(size=n)) * K * np.sqrt(tau0)
    return y


def block_skew_factor(coeffs, m, n_samples):
    """The skewness factor g = skewness / sqrt(8 / edf) of an overlapping block variance
    of white FM (``n_samples`` unit rate samples, blocks ``coeffs`` of ``m``), from the
    eigenvalues of the terms' Gram matrix: the estimate is sum_i lambda_i chi2_1."""
    h = np.concatenate([np.full(m, float(c)) for c in coeffs])
    terms = n_samples - len(coeffs) * m + 1
    r = np.array([h[: h.size - k] @ h[k:] if k < h.size else 0.0 for k in range(terms)])
    gram = r[np.abs(np.subtract.outer(np.arange(terms), np.arange(terms)))]
    lam = np.linalg.eigvalsh(gram)
    k1, k2, k3 = lam.sum(), 2 * (lam**2).sum(), 8 * (lam**3).sum()
    edf = 2 * k1**2 / k2
    return k3 / k2**1.5 * np.sqrt(edf / 8)


def gapped_deviation(y, m, kind):
    """(variance, terms) of a rate series with NaN gaps by the definitions, term by term:
    overlapping Allan (second differences of m-averages), Hadamard (third), modified Allan
    (m consecutive second differences of the phase averaged, then squared); a term counts
    only when every sample it uses is present."""
    y = np.asarray(y, float)
    n = y.size
    x = np.concatenate(([0.0], np.cumsum(np.nan_to_num(y))))  # phase in tau0 = 1 units
    bad = np.concatenate(([0], np.cumsum(np.isnan(y))))
    terms = []
    if kind == "oadev":
        for i in range(n - 2 * m + 1):
            if bad[i + 2 * m] - bad[i] == 0:
                terms.append(((x[i + 2 * m] - 2 * x[i + m] + x[i]) / m) ** 2 / 2)
    elif kind == "ohdev":
        for i in range(n - 3 * m + 1):
            if bad[i + 3 * m] - bad[i] == 0:
                terms.append(((x[i + 3 * m] - 3 * x[i + 2 * m] + 3 * x[i + m] - x[i]) / m) ** 2 / 6)
    else:
        for j in range(n - 3 * m + 2):
            if bad[j + 3 * m - 1] - bad[j] == 0:
                inner = sum(x[i + 2 * m] - 2 * x[i + m] + x[i] for i in range(j, j + m))
                terms.append(inner**2 / (2 * m**4))
    return (float(np.mean(terms)) if terms else float("nan")), len(terms)


def point_correlation(taus, alphas, table):
    """The Allan points' correlation matrix, pair by pair: the geometric mean of the two
    points' noise types' correlation at their distance in octaves, each type's table of
    correlations at 1..5 octaves interpolated linearly, geometric beyond 5."""
    import math

    def corr(alpha, delta):
        row = np.array((1.0,) + table[int(alpha)])
        if delta <= 5:
            return float(np.interp(delta, np.arange(6), row))
        return float(row[5] * (row[5] / row[4]) ** (delta - 5))

    k = len(taus)
    out = np.eye(k)
    for i in range(k):
        for j in range(i + 1, k):
            d = abs(math.log2(taus[i]) - math.log2(taus[j]))
            out[i, j] = out[j, i] = math.sqrt(corr(alphas[i], d) * corr(alphas[j], d))
    return out


def detect_period(tau, max_period=16, tol=0.02, centre=1 << 16):
    """The bias period as the health check read it in numpy (evenly spaced stretches of 4096
    intervals in a record longer than ``centre``, else the whole record)."""
    t = np.asarray(tau, dtype=float).ravel()
    if t.size > centre:
        chunk = 4096
        starts = np.linspace(0, t.size - chunk, centre // chunk).astype(np.int64)
        stretches = [t[a:a + chunk] for a in starts]
        for p in range(1, max_period + 1):
            agree = [np.abs(s[p:] - s[:-p]) <= tol * np.maximum(s[p:], s[:-p]) for s in stretches]
            if float(np.mean(np.concatenate(agree))) >= 0.9:
                return p
        return None
    for p in range(1, max_period + 1):
        if t.size < 2 * p:
            return None
        same = np.abs(t[p:] - t[:-p]) <= tol * np.maximum(t[p:], t[:-p])
        if same.mean() >= 0.9:
            return p
    return None


def unit_fit(design, v, segments, extra_powers, points_cov=None, points_cov_unit=False):
    """The noise fits' unit-scale fit and its sandwich in numpy (as rbrlg computed them in
    Python before the Rust ``unit_fit``): the columns and values divided by their powers of
    two, ``fit_variances`` (the solve, tested on its own), then ``A^-1 X' W C W X A^-1`` by
    ``numpy.linalg.pinv``, the free coefficients' block from their own columns.
    Returns (coef, stderr, cov or None)."""
    from rbrlg import _rbrlg

    design = np.asarray(design, dtype=float)
    v = np.asarray(v, dtype=float)
    col_exp = np.frexp(np.abs(design).max(axis=0))[1]
    v_exp = int(np.frexp(np.max(v))[1])
    xs = np.ascontiguousarray(np.ldexp(design, -col_exp))
    vs = np.ldexp(v, -v_exp)
    coef, cov, _, _ = _rbrlg.fit_variances(xs, vs, segments)
    if points_cov is not None:
        c = np.asarray(points_cov) if points_cov_unit else np.ldexp(np.asarray(points_cov), -2 * v_exp)
        model = xs @ np.maximum(coef, 0.0)
        rel = np.ones_like(vs) if segments is None else np.sqrt(2.0 / (np.asarray(segments) - 1.0))
        sigma = np.maximum(model, 1e-3 * vs) * rel

        def on(cols):
            xc = xs[:, cols]
            xw = xc / sigma[:, None] ** 2
            a_inv = np.linalg.pinv(xc.T @ xw)
            out = a_inv @ (xw.T @ c @ xw) @ a_inv
            return 0.5 * (out + out.T)

        full = on(np.arange(xs.shape[1]))
        free = np.flatnonzero(coef > 0)
        if free.size in (0, xs.shape[1]):
            cov = full
        else:
            cov = np.diag(np.diag(full))
            cov[np.ix_(free, free)] = on(free)
    powers = v_exp - col_exp + np.asarray(extra_powers)
    unit = np.asarray(cov)
    with np.errstate(over="ignore", under="ignore"):
        stderr = np.ldexp(np.sqrt(np.maximum(np.diag(unit), 0.0)), powers)
        coef = np.ldexp(np.maximum(coef, 0.0), powers)
        cov = np.ldexp(unit, powers[:, None] + powers[None, :])
    if not (np.all(np.isfinite(coef)) and np.all(np.isfinite(stderr))):
        raise ValueError("variance: a fitted coefficient overflows the float range")
    kept = np.all(np.isfinite(cov)) and not np.any((unit != 0) & (np.abs(cov) < np.finfo(float).tiny))
    return coef, stderr, (cov if kept else None)


def allan_squares(design, v, edf, corr=None):
    """The Allan fit's weighted non-negative solve and its correlation sandwich in numpy
    (as rbrlg computed them in Python before the Rust ``allan_squares``): (coef, cov, chi2)."""
    from rbrlg import _rbrlg

    design = np.ascontiguousarray(design, dtype=float)
    coef, cov, chi2, _ = _rbrlg.fit_variances(design, np.ascontiguousarray(v),
                                               None if edf is None else np.ascontiguousarray(edf + 1.0))
    coef = np.maximum(coef, 0.0)
    if corr is not None and edf is not None:
        with np.errstate(all="ignore"):
            model = np.maximum(design @ coef, 1e-3 * v)
            g = design / (model * np.sqrt(2.0 / edf))[:, None]
            cov = cov @ (g.T @ corr @ g) @ cov
        if not np.all(np.isfinite(cov)):
            raise ValueError("adev: the covariance of the fit overflows the float range")
    return coef, cov, chi2


def allan_fit(design, v, edf, taus, alphas, table, mixed, term_alphas, q_n, markov):
    """The Allan fit's loop in numpy (as rbrlg ran it in Python before the Rust
    ``allan_fit``): the mixed white PM + white FM EDF and the dominant term's correlation
    where Q and N make the model, then the terms at their bound dropped until none is left.
    Returns (names kept, markov kept, coef, cov, first fit's (coef, se) per term, last column's)."""
    from rbrlg import _rbrlg

    terms = len(term_alphas)
    k = None if edf is None else np.array(edf, dtype=float)
    corr = None if alphas is None else point_correlation(taus, alphas, table)

    def solve(names, markov_on):
        cols = list(names) + ([terms] if markov_on else [])
        return allan_squares(design[:, cols], v, k, corr)

    names = list(range(terms))
    coef, cov, _ = solve(names, markov)
    if mixed is not None and k is not None and q_n is not None:
        parts = [design[:, n] * c for n, c in zip(names, coef)]
        total = sum(parts)
        q, n = parts[q_n[0]], parts[q_n[1]]
        for point in np.flatnonzero((q + n >= 0.9 * total) & (n > 0)):
            m_i = int(mixed[0][point])
            k[point] = _rbrlg.edf_white_pm_fm(m_i, int(mixed[1][point]) + 2 * m_i,
                                              float(q[point] / n[point]) * m_i / 3.0)
        dominant = [term_alphas[names[j]] for j in np.argmax(np.vstack(parts), axis=0)]
        corr = point_correlation(taus, dominant, table)
        coef, cov, _ = solve(names, markov)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    first = [(float(c), float(s)) for c, s in zip(coef[:terms], se[:terms])]
    last = (float(coef[-1]), float(se[-1]))
    markov_on = markov
    while True:
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
        bad = [i for i in range(len(coef)) if not (coef[i] > 0 and np.isfinite(se[i]))]
        if not bad:
            break
        if markov_on and bad[0] == len(coef) - 1:
            markov_on = False
        else:
            del names[bad[0]]
        if not names and not markov_on:
            coef, cov = np.zeros(0), np.zeros((0, 0))
            break
        coef, cov, _ = solve(names, markov_on)
    return names, markov_on, coef, cov, first, last


def esd_test(x, rows, total, squares, n, limits):
    """Rosner's generalised ESD test over the spike scan's candidates in Python (as the
    health check ran it before the Rust ``esd_test``): (rows removed, ratios, count)."""
    import math

    xs_all = np.asarray(x, dtype=float)
    order = np.argsort(xs_all, kind="stable")
    rows = np.asarray(rows, dtype=np.int64)[order].tolist()
    xs = xs_all[order].tolist()
    lo, hi = 0, len(xs) - 1
    left = n
    removed, ratios, count = [], [], 0
    for i in range(min(len(limits), len(xs))):
        if left < 3:
            break
        mean = total / left
        var = (squares - total * total / left) / (left - 1)
        if not var > 0:
            break
        if abs(xs[hi] - mean) >= abs(xs[lo] - mean):
            value, row, hi = xs[hi], rows[hi], hi - 1
        else:
            value, row, lo = xs[lo], rows[lo], lo + 1
        ratio = abs(value - mean) / math.sqrt(var)
        removed.append(int(row))
        ratios.append(ratio)
        if ratio > limits[i]:
            count = i + 1
        total -= value
        squares -= value * value
        left -= 1
    return removed, ratios, count
