"""Speed of rbrlg against what a user would use instead, in one process on the same data.

    python benchmarks/run.py            # full sizes (minutes)
    python benchmarks/run.py --quick    # small sizes, for CI: checks, no timing claims

Every case first checks that both sides give the same numbers (or, for random draws,
statistically the same ones), then prints the median wall time of each side, the ratio
(peer time / rbrlg time, > 1 means rbrlg is faster) and the peak memory each added.
Each timed call starts from rest: a pause of REST seconds first lets every thread pool idle
(OpenBLAS's threads spin ~0.1 s after a call and would otherwise take the cores of whichever
side runs next), as a call from a notebook does; --back-to-back times the calls in a loop
without the pause instead (pools warm, as inside a user's own loop); in both, each side starts
after the same pause, so that neither runs while the other's threads still spin, and the two
sides alternate in rounds, so that a drift of the machine's speed (tens of per cent within
minutes on a shared VM) does not bias their ratio. Use --only to run some groups.
For a fair numpy, run it without OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE if they are set:
    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python benchmarks/run.py
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import sys
import time

import numpy as np

import rbrlg

REST = 0.15  # s; longer than OpenBLAS's spin after a call (measured ~0.1 s here)
SETTLE = 0.15  # s before each side's warm-up, in both regimes
NOISE = rbrlg.PAPER_TABLE1[1, 1]
PATTERN = np.array([2.4, 2.55, 2.4, 2.55]) / 3600  # interval times, h


def _status(key):
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def _timed(fn):
    """(seconds, peak MB above the resident size before, result) of one call of ``fn``."""
    gc.collect()
    time.sleep(REST)  # 0 with --back-to-back
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")  # reset VmHWM to the current resident size
    except OSError:
        pass
    base = _status("VmRSS")
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, _status("VmHWM") - base, out


def measure(fn, repeat):
    """(median seconds, peak MB above the resident size before), the result of the last run."""
    gc.collect()
    time.sleep(SETTLE)  # whatever ran before (the other side, a check) has gone quiet
    out = fn()  # warm-up (and the result to check)
    times = []
    peak = 0.0
    for _ in range(repeat):
        dt, mb, out = _timed(fn)
        times.append(dt)
        peak = max(peak, mb)
    return statistics.median(times), peak, out


def measure_pair(first, second, repeat, rounds=3):
    """``measure`` of two functions in alternating rounds (each round: either side after a
    pause, a warm-up and its share of the timed calls, in the regime's own rhythm), so that
    both meet the same state of the machine: on a shared VM its speed drifts by tens of per
    cent within minutes, which would bias the ratio of two sides timed one after the other."""
    rounds = max(1, min(rounds, repeat))
    times: list[list[float]] = [[], []]
    peaks = [0.0, 0.0]
    outs: list = [None, None]
    for r in range(rounds):
        for k, fn in enumerate((first, second)):
            gc.collect()
            time.sleep(SETTLE)  # the other side's threads have gone quiet
            outs[k] = fn()  # warm-up (and the result to check)
            for _ in range(repeat * (r + 1) // rounds - repeat * r // rounds):
                dt, mb, outs[k] = _timed(fn)
                times[k].append(dt)
                peaks[k] = max(peaks[k], mb)
    return tuple((statistics.median(times[k]), peaks[k], outs[k]) for k in range(2))


def fresh_peak(setup, call):
    """Peak resident MB that ``call`` adds, in a fresh interpreter after ``setup`` (Python
    source; ``run`` is this module): in this process the allocator keeps pages an earlier
    call freed, which would hide the peak."""
    import subprocess

    script = (f"import sys; sys.path.insert(0, {os.path.dirname(os.path.abspath(__file__))!r})\n"
              "import numpy as np, rbrlg, run\n"
              f"{setup}\n"
              "base = run._status('VmRSS')\n"
              "with open('/proc/self/clear_refs', 'w') as f: f.write('5')\n"
              f"{call}\n"
              "print(run._status('VmHWM') - base)\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    return float(out.stdout.split()[-1])


ROWS = []


def case(name, ours, peers, repeat, check):
    for peer_name, peer, scale in peers:
        (t_ours, m_ours, r_ours), (t_peer, m_peer, r_peer) = measure_pair(ours, peer, repeat)
        check(r_ours, r_peer)
        t_peer *= scale
        label = peer_name + (f" (x{scale:.4g}, extrapolated)" if scale != 1 else "")
        ROWS.append((name, label, t_ours, t_peer, t_peer / t_ours, m_ours, m_peer))
        print(f"{name:<44} {label:<40} {t_ours * 1e3:>10.2f} {t_peer * 1e3:>11.2f} {t_peer / t_ours:>7.2f}x "
              f"{m_ours:>8.1f} {m_peer:>8.1f}", flush=True)


def same(rtol=1e-10):
    def check(a, b):
        a, b = np.asarray(a), np.asarray(b)
        if not np.allclose(a, b, rtol=rtol, atol=0):
            raise AssertionError(f"results differ: max rel {np.max(np.abs(a / b - 1))}")
    return check


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="small sizes, one repetition")
    groups = ("batch", "curve", "simulate", "monte_carlo", "allan", "family", "family_ci", "analyze", "pipeline",
              "load", "limit")
    p.add_argument("--only", nargs="+", choices=groups, default=groups, help="run only these groups")
    p.add_argument("--back-to-back", action="store_true",
                   help="no pause between timed calls (the loop regime) instead of each call from rest")
    args = p.parse_args()
    global REST
    if args.back_to_back:
        REST = 0.0
    q = args.quick
    rep = 1 if q else 5
    rng = np.random.default_rng(1)
    print(f"rbrlg {rbrlg.__version__}, numpy {np.__version__}, {os.cpu_count()} cores, "
          + ("calls back to back" if args.back_to_back else f"each call from rest ({REST} s pause)")
          + ("  [quick mode: sizes cut, times not meaningful]" if q else ""))
    try:
        from threadpoolctl import threadpool_info

        blas = [(i.get("internal_api"), i.get("architecture"), i.get("num_threads")) for i in threadpool_info()]
        print(f"numpy BLAS: {blas}")
    except ImportError:
        pass
    print(f"{'case':<44} {'peer':<40} {'rbrlg ms':>10} {'peer ms':>11} {'ratio':>8} {'MB rbrlg':>8} {'MB peer':>8}")

    if "batch" in args.only:
        batch(q, rep, rng)
    if "curve" in args.only:
        curves(q)
    if "simulate" in args.only or "monte_carlo" in args.only:
        simulations(q, rep, args.only)
    if "allan" in args.only:
        allan(q, rep, rng)
    if "family" in args.only:
        family(q, rep, rng)
    if "family_ci" in args.only:
        family_ci(q, rep, rng)
    if "analyze" in args.only:
        analyze_parts(q)
    if "pipeline" in args.only:
        pipeline(q)
    if "load" in args.only:
        load(q)
    if "limit" in args.only:
        simulation_limit(q)
    return 0


def batch(q, rep, rng):
    noise, pattern = NOISE, PATTERN
    for R, N in ((200, 1600), (20, 10000)) if q else ((20000, 160), (200, 100000)):
        D = rng.normal(7.1, 1.0, size=(R, N)) * 2.4 / 3600
        tau = np.resize(pattern, N)
        ws = {"mean": np.ones(N), "moving average": rbrlg.weights(N, "moving_average", m=rbrlg.optimal_m(N, period=4)),
              "BLUE": rbrlg.weights(N, "blue", noise=noise, tau=tau)}
        for label, w in ws.items():
            den = tau @ w
            case(f"{label} ({R} x {N})", lambda w=w: rbrlg.weighted_rate(D, tau, w),
                 [("numpy D @ w", lambda w=w, den=den: D @ w / den, 1),
                  ("numpy D.sum(axis=1) (floor)", lambda: D.sum(axis=1) / tau.sum(), 1)],
                 3 * rep, same() if label == "mean" else (lambda a, b: None))
            # D.sum is only the same number for the mean; check the weighted ones against D @ w
            if label != "mean":
                same()(rbrlg.weighted_rate(D, tau, w), D @ w / den)


def curves(q):
    noise, pattern = NOISE, PATTERN
    L = 20000 if q else 10**6
    t = np.resize(pattern, L)
    d = rbrlg.simulate(L, tau=t, omega0=7.1, noise=noise, seed=2)
    ns = np.arange(8, L // 4 + 1)
    sub = ns[:: max(1, ns.size // (50 if q else 400))]

    def numpy_curve(nvals, weights_of):
        out = []
        for n in nvals:
            k = L // n
            w = weights_of(int(n))
            X = d[: k * n].reshape(k, n)
            T = t[: k * n].reshape(k, n)
            out.append(np.var(X @ w / (T @ w), ddof=1))
        return np.array(out)

    def ma_w(n):
        m = rbrlg.optimal_m(n, period=4)
        i = np.arange(1, n + 1)
        return np.minimum(np.minimum(i, m), np.minimum(n - m + 1, n + 1 - i)).astype(float)

    for label, method, kw, weights_of in (("mean", "mean", {}, lambda n: np.ones(n)),
                                          ("moving average, m auto", "moving_average", {"m": "auto"}, ma_w)):
        full = rbrlg.variance_curve(d, t, ns, method=method, **kw)
        idx = np.searchsorted(ns, sub)
        # numpy sums in plain f64, whose rounding (~1e-13 of a 7 deg/h rate) is visible at the
        # long-N variances (~1e-7 relative); rbrlg uses double-double sums
        same(1e-6)(full.variance[idx], numpy_curve(sub, weights_of))
        case(f"variance_curve {label}, N = 8..{L // 4}, L = {L}",
             lambda method=method, kw=kw: rbrlg.variance_curve(d, t, ns, method=method, **kw).variance[idx],
             [(f"numpy reshape per N, {sub.size} of {ns.size} N", lambda w=weights_of: numpy_curve(sub, w), ns.size / sub.size)],
             1, same(1e-6))


def simulations(q, rep, only):
    noise, pattern = NOISE, PATTERN
    reps, n = (2000, 160) if q else (10**5, 160)
    tau160 = np.resize(pattern, n)

    def numpy_simulate():
        g = np.random.default_rng(3)
        bias = g.normal(0, np.sqrt(noise.b2), size=(reps, 1))
        xi = g.normal(size=(reps, n)) * np.sqrt(noise.sigma_r2 * tau160)
        qq = g.normal(0, np.sqrt(noise.sigma_q2), size=(reps, n + 1))
        return (7.1 + bias) * tau160 + xi + np.diff(qq, axis=1)

    def same_distribution(a, b):
        va = np.var(a.sum(axis=1)), np.var(b.sum(axis=1))
        if abs(va[0] / va[1] - 1) > 6 * np.sqrt(2 / reps):
            raise AssertionError(f"simulated variances differ: {va}")

    if "simulate" in only:
        case(f"simulate {reps} x {n}", lambda: rbrlg.simulate(n, tau=tau160, omega0=7.1, noise=noise, reps=reps, seed=3),
             [("numpy default_rng, eq 1", numpy_simulate, 1)], rep, same_distribution)
    if "monte_carlo" not in only:
        return
    reps_mc = 20000 if q else 10**6
    W = np.vstack([rbrlg.weights(n, "mean"), rbrlg.weights(n, "moving_average", m=rbrlg.optimal_m(n)),
                   rbrlg.weights(n, "blue", noise=noise, tau=tau160)])
    dens = W @ tau160

    def numpy_mc():
        g = np.random.default_rng(4)
        s1 = np.zeros(3)
        s2 = np.zeros(3)
        chunk = 10000
        for start in range(0, reps_mc, chunk):
            r = min(chunk, reps_mc - start)
            bias = g.normal(0, np.sqrt(noise.b2), size=(r, 1))
            x = bias * tau160 + g.normal(size=(r, n)) * np.sqrt(noise.sigma_r2 * tau160)
            x += np.diff(g.normal(0, np.sqrt(noise.sigma_q2), size=(r, n + 1)), axis=1)
            e = x @ W.T / dens
            s1 += e.sum(axis=0)
            s2 += (e * e).sum(axis=0)
        mean = s1 / reps_mc
        return (s2 - reps_mc * mean**2) / (reps_mc - 1)

    def same_variances(a, b):
        va = np.array([m.variance for m in a.methods])
        if np.any(np.abs(va / b - 1) > 6 * np.sqrt(2 / reps_mc)):
            raise AssertionError(f"Monte Carlo variances differ: {va} vs {b}")

    case(f"monte_carlo {reps_mc} x {n}, 3 methods",
         lambda: rbrlg.monte_carlo(n, tau=tau160, noise=noise, methods=["mean", "moving_average", "blue"],
                                   reps=reps_mc, seed=4, progress=False),
         [("numpy in chunks of 10^4", numpy_mc, 1)], 1, same_variances)


def allan(q, rep, rng):
    import allantools

    Ly = 10**5 if q else 10**7
    y = rng.normal(size=Ly)

    def numpy_oadev(ms):
        x = np.concatenate([[0.0], np.cumsum(y - y.mean())])
        out = []
        for m in ms:
            v = x[2 * m:] - 2 * x[m:-m] + x[: -2 * m]
            out.append(np.sqrt(np.sum(v * v) / (2 * v.size)) / m)
        return np.array(out)

    taus_oct, _ = rbrlg.allan_deviation(y, 1.0, "octave")
    case(f"allan_deviation octave, {Ly} samples", lambda: rbrlg.allan_deviation(y, 1.0, "octave")[1],
         [("allantools.oadev", lambda: allantools.oadev(y, rate=1.0, data_type="freq", taus="octave")[1], 1),
          ("numpy loop", lambda: numpy_oadev(taus_oct.astype(int)), 1)], rep, same(1e-9))
    top = 100 if q else 10**4
    all_taus = np.arange(1.0, top + 1)
    some = all_taus[:: max(1, top // 100)]
    idx = (some - 1).astype(int)
    case(f"allan_deviation all taus 1..{top}, {Ly} samples",
         lambda: rbrlg.allan_deviation(y, 1.0, all_taus)[1][idx],
         [(f"allantools.oadev, {some.size} of {top} taus",
           lambda: allantools.oadev(y, rate=1.0, data_type="freq", taus=some)[1], top / some.size)],
         1, same(1e-9))



def family(q, rep, rng):
    """Every deviation of the family against its allantools namesake, octave taus at 2e6 and
    1e7 samples, and 100 taus of "all" (1..10^4, the peer extrapolated from 10 of them).
    Medians of 9 calls at 2e6, 5 with many taus and 3 at 1e7: on this project's 2-vCPU VM a
    call from rest varies by +-30 % (after a 0.15 s pause two 20-ms halves of parallel work
    took 33 ms, the vCPUs taking turns on one core; a 40-ms call from rest took as long as on
    one thread), so one or five calls would leave the ratio to chance."""
    import allantools

    reps = (1, 1, 1) if q else (9, 3, 5)  # 2e6 octave, 1e7 octave, many taus

    kinds = (("oadev", rbrlg.allan_deviation, allantools.oadev),
             ("mdev", rbrlg.modified_allan_deviation, allantools.mdev),
             ("tdev", rbrlg.time_deviation, allantools.tdev),
             ("ohdev", rbrlg.hadamard_deviation, allantools.ohdev),
             ("totdev", rbrlg.total_deviation, allantools.totdev))
    for size in ((10**5,) if q else (2 * 10**6, 10**7)):
        y = rng.normal(size=size)
        for kind, ours, peer in kinds:
            case(f"{kind} octave, {size} samples", lambda ours=ours, y=y: ours(y, 1.0, "octave").dev,
                 [(f"allantools.{kind}", lambda peer=peer, y=y: peer(y, rate=1.0, data_type="freq", taus="octave")[1],
                   1)], reps[1] if size > 2 * 10**6 else reps[0], same(1e-9))
    y = rng.normal(size=10**5 if q else 2 * 10**6)
    many = np.unique(np.geomspace(1, 100 if q else 10**4, 100).round())
    some = many[:: 10]
    idx = np.searchsorted(many, some)
    for kind, ours, peer in kinds:
        case(f"{kind} {many.size} taus 1..{int(many[-1])}, {y.size} samples",
             lambda ours=ours: ours(y, 1.0, many).dev[idx],
             [(f"allantools.{kind}, {some.size} of {many.size} taus",
               lambda peer=peer: peer(y, rate=1.0, data_type="freq", taus=some)[1], many.size / some.size)],
             reps[2], same(1e-9))


def family_ci(q, rep, rng):
    """Like for like: a deviation with its confidence intervals. rbrlg gives them with every
    deviation (here with ``edf="greenhall"``, the EDF of Stable32 and allantools); with
    allantools they take, per tau, its noise identification (``autocorr_noise_id``, on the
    phase; where too few points are left for it, the noise type of the tau before, as rbrlg
    does), its EDF (``edf_greenhall``, ``edf_totdev``) and ``confidence_interval``."""
    import allantools as at

    kinds = (("oadev", rbrlg.allan_deviation, at.oadev), ("mdev", rbrlg.modified_allan_deviation, at.mdev),
             ("tdev", rbrlg.time_deviation, at.tdev), ("ohdev", rbrlg.hadamard_deviation, at.ohdev),
             ("totdev", rbrlg.total_deviation, at.totdev))

    edf_args = {"oadev": (2, True, False), "mdev": (2, True, True), "tdev": (2, True, True),
                "ohdev": (3, True, False)}

    def theirs(kind, peer, y):
        x = at.frequency2phase(y, 1.0)
        taus, dev, _, _ = peer(y, rate=1.0, data_type="freq", taus="octave")
        bounds, alpha = [], 0
        for t, d in zip(taus, dev):
            try:
                alpha = at.autocorr_noise_id(x, int(t), data_type="phase", dmax=3 if kind == "ohdev" else 2)[0]
            except NotImplementedError:  # fewer than 30 points at this tau: keep the last type
                pass
            if kind == "totdev":
                edf = at.edf_totdev(len(x), t, alpha)
            else:
                dd, overlapping, modified = edf_args[kind]
                try:
                    edf = at.edf_greenhall(alpha=alpha, d=dd, m=int(t), N=len(x), overlapping=overlapping,
                                           modified=modified)
                except NotImplementedError:  # a case allantools lacks (white PM at the longest taus)
                    edf = at.edf_greenhall(alpha=0, d=dd, m=int(t), N=len(x), overlapping=overlapping,
                                           modified=modified)
            bounds.append((*at.confidence_interval(d, edf), alpha))
        lo, hi, alphas = zip(*bounds)
        return np.array([dev, lo, hi, alphas, taus])

    def ours(fn, y):
        d = fn(y, 1.0, "octave", edf="greenhall")
        return np.array([d.dev, d.lo, d.hi, d.alpha, d.taus])

    def close(a, b):
        same(1e-9)(a[0], b[0])  # the deviations: to rounding
        # the noise types and intervals wherever the identification has 1000 points or more
        # (at the longest taus a few dozen points leave either identification to chance)
        sure = y_size[0] / a[4] >= 1000
        if not np.array_equal(a[3, sure], b[3, sure]):
            raise AssertionError(f"noise types differ: {a[3, sure]} vs {b[3, sure]}")
        same(1e-6)(a[1:3, sure], b[1:3, sure])

    y_size = [0]
    for size in ((10**5,) if q else (2 * 10**6, 10**7)):
        y = rng.normal(size=size)
        y_size[0] = size
        for kind, fn, peer in kinds:
            case(f"{kind} octave + intervals, {size} samples", lambda fn=fn, y=y: ours(fn, y),
                 [(f"allantools.{kind} + CI per tau", lambda kind=kind, peer=peer, y=y: theirs(kind, peer, y), 1)],
                 1 if size > 2 * 10**6 else rep, close)


def _record(n, seed=5):
    """An RBRLG record of n intervals: the paper's interval pattern and noise (eq 1)."""
    t = np.resize(PATTERN, n)
    return rbrlg.simulate(n, tau=t, omega0=7.1, noise=NOISE, seed=seed), t


def _parts(d, t):
    """What analyze computes, without any uncertainty: its two variance curves, the rates of
    the estimators that need no noise model, and the Allan deviation with its intervals."""
    from rbrlg.analysis import _ma_m, default_n_values

    ns = default_n_values(d.size, 4)
    mean_curve = rbrlg.variance_curve(d, t, ns)
    ma_curve = rbrlg.variance_curve(d, t, ns, method="moving_average", m=13)
    m = _ma_m(d.size, 4)
    rates = [rbrlg.mean_rate(d, t), rbrlg.moving_average_rate(d, t, m),
             rbrlg.weighted_rate(d, t, rbrlg.weights(d.size, "parabolic"))]
    y, tau0 = rbrlg.rate_series(d, t, 4)
    dev = rbrlg.allan_deviation(y, tau0, "octave")
    return mean_curve, ma_curve, rates, dev


def analyze_parts(q):
    """analyze end to end against its own parts without the uncertainty (target: at most 3x),
    and its peak memory a sample (target at 1.2e7: at most 64 B a sample above the record)."""
    print("\nanalyze against its parts (curves, rates, Allan with intervals), in alternating rounds")
    print(f"{'samples':>10} {'analyze ms':>11} {'parts ms':>10} {'analyze/parts':>14} {'peak B/sample':>14}")
    for n in ((12_000, 120_000) if q else (12_000, 120_000, 1_200_000, 12_000_000)):
        d, t = _record(n)
        # (the short records alternate call by call, 25 each: their medians then hold within
        # a few per cent from run to run, where 9 in 3 rounds read 2.7-3.7x at 12000)
        repeat = 1 if q or n >= 10**7 else (3 if n >= 10**6 else 25)
        (t_an, _, a), (t_pa, _, p) = measure_pair(lambda: rbrlg.analyze(d, t), lambda: _parts(d, t), repeat,
                                                  rounds=repeat)
        # warm: the modules analyze loads on first use are not the record's memory
        m_an = fresh_peak(f"rbrlg.analyze(*run._record(12000)); d, t = run._record({n})", "rbrlg.analyze(d, t)")
        # the same numbers where both compute them
        same(1e-12)(a.mean_curve.variance, p[0].variance)
        same(1e-12)(a.allan_deviation.dev, p[3].dev)
        same(1e-12)(a.estimates[0].rate, p[2][0])
        per = m_an * 2**20 / n
        ROWS.append((f"analyze, {n} samples", "its parts", t_an, t_pa, t_pa / t_an, m_an, 0.0))
        print(f"{n:>10} {t_an * 1e3:>11.1f} {t_pa * 1e3:>10.1f} {t_an / t_pa:>13.2f}x {per:>14.1f}", flush=True)


def pipeline(q):
    """analyze against the pipeline a user would otherwise write for the same report:
    numpy segment variances for the two curves, scipy curve_fit for eq 5 with its covariance,
    numpy rates, allantools' oadev of the period-averaged rate with its noise identification,
    EDF and confidence interval per tau. The numbers both compute are checked equal."""
    import allantools as at
    from scipy.optimize import curve_fit

    from rbrlg.analysis import default_n_values

    n = 120_000 if q else 1_200_000
    d, t = _record(n, seed=6)
    ns = default_n_values(n, 4)

    def ma_w(k, m=13):
        i = np.arange(1, k + 1)
        return np.minimum(np.minimum(i, m), np.minimum(k - m + 1, k + 1 - i)).astype(float)

    def eq5(T, b2, r2, q2):
        return b2 + r2 / T + 2 * q2 / T**2

    def theirs():
        curves = []
        for weights_of in (lambda k: np.ones(k), ma_w):
            v, T, seg = [], [], []
            for k in ns:
                s = n // k
                w = weights_of(int(k))
                X, TT = d[: s * k].reshape(s, k), t[: s * k].reshape(s, k)
                v.append(np.var(X @ w / (TT @ w), ddof=1))
                T.append(TT.sum(axis=1).mean())
                seg.append(s)
            v, T, seg = map(np.array, (v, T, seg))
            fit = curve_fit(eq5, T, v, p0=(v[-1] / 2, v[0] * T[0] / 2, 0.0), sigma=v * np.sqrt(2 / (seg - 1)),
                            bounds=(0, np.inf))
            curves.append((v, fit))
        rates = [d.sum() / t.sum()]
        y = d[: n // 4 * 4].reshape(-1, 4).sum(axis=1) / t[: n // 4 * 4].reshape(-1, 4).sum(axis=1)
        tau0 = t[: n // 4 * 4].reshape(-1, 4).sum(axis=1).mean()
        x = at.frequency2phase(y, 1 / tau0)
        taus, dev, _, _ = at.oadev(y, rate=1 / tau0, data_type="freq", taus="octave")
        bounds, alpha = [], 0
        for tau, dv in zip(taus, dev):
            m = int(round(tau / tau0))
            try:
                alpha = at.autocorr_noise_id(x, m, data_type="phase")[0]
            except NotImplementedError:
                pass
            try:
                edf = at.edf_greenhall(alpha=alpha, d=2, m=m, N=len(x), overlapping=True, modified=False)
            except NotImplementedError:  # a case allantools lacks
                edf = at.edf_greenhall(alpha=0, d=2, m=m, N=len(x), overlapping=True, modified=False)
            bounds.append(at.confidence_interval(dv, edf))
        return curves, rates, dev, bounds

    def check(a, b):
        curves, rates, dev, _ = b
        same(1e-6)(a.mean_curve.variance, curves[0][0])
        same(1e-6)(a.ma_curve.variance, curves[1][0])
        same(1e-9)(a.estimates[0].rate, rates[0])
        same(1e-9)(a.allan_deviation.dev, dev)

    case(f"pipeline: analyze, {n} samples", lambda: rbrlg.analyze(d, t),
         [("numpy curves + curve_fit + allantools CI", theirs, 1)], 1 if q else 3, check)


#: pandas' correctly rounded float parser: the default from pandas 3 (float_precision deprecated)
_ROUND_TRIP: dict = {}


def load(q):
    """load_record of a CSV against pandas.read_csv of the same file (its correctly rounded
    parser, so the numbers can be compared bit for bit); peak memory against the two arrays."""
    import tempfile

    import pandas as pd

    if int(pd.__version__.split(".")[0]) < 3:
        _ROUND_TRIP["float_precision"] = "round_trip"
    n = 200_000 if q else 2_000_000
    rng = np.random.default_rng(7)
    tau = np.resize(PATTERN * 3600, n) * (1 + 1e-7 * rng.normal(size=n))
    dtheta = rng.normal(7.1, 1.0, n) * tau / 3600
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "record.csv")
        with open(path, "w") as f:
            f.write("tau [s],dtheta [deg]\n")
            np.savetxt(f, np.column_stack([tau, dtheta]), fmt="%.17g", delimiter=",")

        def check(rec, df):
            # the library's unit conversion: times the factor (rbrlg.units.TIME_UNITS["s"] = 1 / 3600)
            if not (np.array_equal(rec.tau, df["tau [s]"].to_numpy() * (1.0 / 3600.0))
                    and np.array_equal(rec.dtheta, df["dtheta [deg]"].to_numpy())):
                raise AssertionError("load_record and pandas read different numbers")

        case(f"load_record, CSV of {n} rows", lambda: rbrlg.load_record(path),
             [("pandas.read_csv (round_trip)", lambda: pd.read_csv(path, **_ROUND_TRIP), 1)],
             1 if q else 5, check)
        peak = fresh_peak(f"rbrlg.load_record({path!r})", f"rbrlg.load_record({path!r})")
        print(f"   load_record peak: {peak * 2**20 / (16 * n):.2f}x the two arrays")


def simulation_limit(q):
    """The simulation against its limit: the generator alone (standard normals of one
    stream, per core) and the store bandwidth of the output (a new array written once)."""
    from rbrlg import _rbrlg

    cores = os.cpu_count() or 1
    k = 4_000_000 if q else 32_000_000
    t_gen, _, _ = measure(lambda: _rbrlg.standard_normals(k, 1), 1 if q else 5)
    t_store, _, _ = measure(lambda: np.full(k, 1.0), 1 if q else 5)
    per_core = k / t_gen
    print(f"\nsimulation limit: the generator {per_core / 1e6:.0f}e6 normals/s a core ({cores} cores), "
          f"store {8 * k / t_store / 1e9:.1f} GB/s")
    reps, n = (10_000, 160) if q else (100_000, 160)
    tau160 = np.resize(PATTERN, n)
    long_n = 16_000_000 // (8 if q else 1)
    tau_long = np.tile(PATTERN, long_n // PATTERN.size)  # made once, outside the timed call
    for label, call, normals, samples, threads in (
            (f"simulate({n}, reps={reps})", lambda: rbrlg.simulate(n, tau=tau160, omega0=7.1, noise=NOISE, reps=reps, seed=3),
             2 * reps * n + reps, reps * n, cores),
            (f"simulate({long_n}), one record (in chunks of 2^20 on all cores)",
             lambda: rbrlg.simulate(long_n, tau=tau_long, omega0=7.1, noise=NOISE, seed=3),
             2 * long_n, long_n, cores)):
        t_sim, _, _ = measure(call, 1 if q else 5)
        limit = normals / (per_core * threads) + 8 * samples / (8 * k / t_store)
        ROWS.append((label, "generator + store limit", t_sim, limit, limit / t_sim, 0.0, 0.0))
        print(f"{label:<44} {t_sim * 1e3:>10.1f} ms, limit {limit * 1e3:.1f} ms: {t_sim / limit:.2f}x the limit",
              flush=True)


if __name__ == "__main__":
    sys.exit(main())
