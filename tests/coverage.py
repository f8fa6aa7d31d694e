"""The coverage matrix: how often the truth lies within +-U, by record length, estimator and
noise source, over simulated records with fixed seeds (tests/test_coverage.py asserts it;
``python tests/coverage.py`` prints it and rewrites the README's table from the same
measurement).

Every cell runs exactly what ``rbrlg.analyze`` runs after its health check
(``rbrlg.analysis.static_rates``) on records of the rate-table instrument
(``simulate_rate_table``, the paper's noise: a bias constant over each record of variance
B² = 2.1e-8 (deg/h)², angle random walk 1.7e-8 (deg/h)² h, latch error 4.55e-10 deg²):

- ``record``: the noise fitted from the record itself. U then covers the rate over the
  record, the gyro's bias during it included (``rec.omega0 + rec.bias``): no record can see a
  bias constant over it.
- ``borrowed``: the noise of another, longer record of the same gyro (4000 intervals, its
  own fit, as ``--noise long/report.json`` passes it). Same truth.
- ``given, with B²``: the true noise model, B² included: U then covers the bias-free rate
  (here records of eq 1 itself, ``rbrlg.simulate`` with the instrument's interval pattern:
  the instrument's dithered pulse counter has lighter tails than a normal latch error, and
  the mean estimator, whose error at n <= 160 is half that of two latches, then covers up to
  97.6 % with U from the nominal model).
- ``repaired``: records with two glitches (a spike of 10 standard deviations of the rate and
  a missed mark pass, at random rows), found by the health check, cut out and the clean
  segments combined (``analyze(..., repair=True)``); the record's own noise.
- ``quantised log``: a rate log turned into angle increments (100 Hz of 0.01 deg/s white
  rate noise about 7.1 deg/h, written with 6 decimals of a degree, constant intervals); the
  record's own noise; truth 7.1 deg/h.

A cell is "at level" when the median effective degrees of freedom of its U is at least
``LOOSE_DOF`` (10): it must then cover at 95 % +- 2 % (4.1 binomial standard deviations of
2000 records). Below, the record does not resolve its own noise (analyze says so: "U is
wide, not narrow") and the cell must cover at least 93 %; it may cover more (conservative).
"""

from __future__ import annotations

import json
import math
import pathlib
import re
import sys

import numpy as np

import rbrlg
from rbrlg.analysis import LOOSE_DOF, static_rates

LENGTHS = (8, 40, 80, 160, 400, 1200, 12000)
SOURCES = ("record", "borrowed", "given, with B²", "repaired", "quantised log")
ESTIMATORS = ("mean", "moving average", "moving average, noise-aware m", "parabolic", "BLUE")
#: Records per cell, and the tolerance: +-2 % is 4.1 binomial standard deviations at 95 %
#: (0.49 % at 2000 records), so that none of the 175 cells at level fails by chance (each
#: would in 1 of 24000 runs).
RECORDS = 2000
TOLERANCE = 0.02
LONG = 4000
SEED = 24_000


_BORROWED: dict[int, rbrlg.NoiseModel] = {}


def _borrowed(seed: int) -> rbrlg.NoiseModel:
    """The noise of a longer record of the same gyro (one per record index, shared by the
    cells of every length)."""
    if seed not in _BORROWED:
        rec = rbrlg.simulate_rate_table(LONG, seed=seed)
        _BORROWED[seed] = rbrlg.record_noise(rec.dtheta, rec.tau).model()
    return _BORROWED[seed]


def _glitched(d: np.ndarray, t: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A spike of 10 standard deviations of the rate and a missed mark pass (two intervals
    merged), at random rows."""
    rng = np.random.default_rng(seed)
    d, t = d.copy(), t.copy()
    i = int(rng.integers(len(d)))
    d[i] += rng.choice([-1, 1]) * 10 * float(np.std(d / t)) * t[i]
    j = int(rng.integers(1, len(d) - 1))
    d = np.concatenate([d[:j], [d[j] + d[j + 1]], d[j + 2:]])
    t = np.concatenate([t[:j], [t[j] + t[j + 1]], t[j + 2:]])
    return d, t


def cell(n: int, source: str, records: int = RECORDS, seed: int = SEED) -> dict[str, dict[str, float]]:
    """``{estimator: {"inside", "total", "dof"}}`` over ``records`` records of ``n`` samples."""
    from health_rates import quantised_log

    from rbrlg.health import check_record, split_at_glitches

    inside: dict[str, int] = {}
    total: dict[str, int] = {}
    dofs: dict[str, list[float]] = {}
    for r in range(records):
        segments = None
        if source == "quantised log":
            d, t = quantised_log(n, seed + 7919 * n + r)
            noise, truth = None, 7.1
        else:
            rec = rbrlg.simulate_rate_table(n, seed=seed + 7919 * n + r)
            d, t = np.asarray(rec.dtheta), np.asarray(rec.tau)
            noise, truth = None, rec.omega0 + rec.bias
            if source == "borrowed":
                noise = _borrowed(seed + 10**7 + r)
            elif source == "given, with B²":
                noise, truth = rbrlg.PAPER_TABLE1[1, 1], 7.1
                d = rbrlg.simulate(n, tau=t, omega0=truth, noise=noise, seed=seed + 7919 * n + r)
            elif source == "repaired":
                d, t = _glitched(d, t, seed + r)
                health = check_record(d, t)
                if not health.ok:
                    segments = split_at_glitches(d.size, health)
        estimates = static_rates(d, t, 4, noise, segments=segments)[0]
        for e in estimates:
            if e.U is None:
                continue
            total[e.name] = total.get(e.name, 0) + 1
            inside[e.name] = inside.get(e.name, 0) + int(abs(e.rate - truth) <= e.U)
            dofs.setdefault(e.name, []).append(min(e.dof if e.dof is not None else math.inf, 1e9))
    return {k: {"inside": inside[k], "total": total[k], "dof": float(np.median(dofs[k]))} for k in total}


def _cell_job(args: tuple[int, str, int]) -> tuple[str, str, dict[str, dict[str, float]]]:
    n, source, records = args
    return source, str(n), cell(n, source, records)


def matrix(records: int = RECORDS, workers: int = 2) -> dict[str, dict[str, dict[str, dict[str, float]]]]:
    """Every cell, in ``workers`` fresh processes (spawned: the parent's thread pools are not
    copied)."""
    import concurrent.futures
    import multiprocessing

    jobs = [(n, source, records) for source in SOURCES for n in sorted(LENGTHS, reverse=True)]
    out: dict[str, dict[str, dict[str, dict[str, float]]]] = {source: {} for source in SOURCES}
    with concurrent.futures.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                                initializer=_path) as pool:
        for source, n, c in pool.map(_cell_job, jobs):
            out[source][n] = c
    return {source: {str(n): out[source][str(n)] for n in LENGTHS} for source in SOURCES}


def _path() -> None:
    sys.path.insert(0, str(pathlib.Path(__file__).parent))


def verdicts(m: dict) -> list[str]:
    """Every cell that breaks its rule (empty: all hold)."""
    bad = []
    for source, by_n in m.items():
        for n, by_est in by_n.items():
            for name, c in by_est.items():
                rate = c["inside"] / c["total"]
                if c["total"] < RECORDS:
                    bad.append(f"{source}, n = {n}, {name}: U given for {c['total']} of {RECORDS} records")
                if c["dof"] >= LOOSE_DOF and abs(rate - 0.95) > TOLERANCE:
                    bad.append(f"{source}, n = {n}, {name}: {rate:.3f} (at level: 0.95 +- {TOLERANCE:.3f})")
                if c["dof"] < LOOSE_DOF and rate < 0.95 - TOLERANCE:
                    bad.append(f"{source}, n = {n}, {name}: {rate:.3f} (wide U: at least {0.95 - TOLERANCE:.3f})")
    return bad


def table(m: dict) -> str:
    """The README's coverage matrix (markdown)."""
    short = {"mean": "mean", "moving average": "MA", "moving average, noise-aware m": "MA noise-aware",
             "parabolic": "parabolic", "BLUE": "BLUE"}
    head = "| noise | n | " + " | ".join(short[e] for e in ESTIMATORS) + " |"
    lines = [head, "|" + "---|" * (2 + len(ESTIMATORS))]
    for source in SOURCES:
        for n in LENGTHS:
            row = m[source][str(n)]
            cells = []
            for e in ESTIMATORS:
                c = row.get(e)
                if c is None or not c["total"]:
                    cells.append("no U")
                    continue
                mark = "" if c["dof"] >= LOOSE_DOF else " (wide)"
                cells.append(f"{100 * c['inside'] / c['total']:.1f} %{mark}")
            lines.append(f"| {source} | {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


README = pathlib.Path(__file__).parent.parent / "README.md"
BEGIN, END = "<!-- coverage matrix: begin -->", "<!-- coverage matrix: end -->"


def readme_table() -> str | None:
    text = README.read_text(encoding="utf-8")
    found = re.search(re.escape(BEGIN) + r"\n(.*?)\n" + re.escape(END), text, re.S)
    return None if found is None else found.group(1)


def write_readme(m: dict) -> None:
    text = README.read_text(encoding="utf-8")
    new = f"{BEGIN}\n{table(m)}\n{END}"
    if BEGIN in text:
        text = re.sub(re.escape(BEGIN) + r".*?" + re.escape(END), lambda _: new, text, flags=re.S)
    else:
        raise SystemExit(f"README.md has no {BEGIN} marker")
    README.write_text(text, encoding="utf-8")


if __name__ == "__main__":
    measured = matrix()
    print(table(measured))
    print("\n".join(verdicts(measured)) or "every cell holds")
    if "--readme" in sys.argv:
        write_readme(measured)
    if "--json" in sys.argv:
        print(json.dumps(measured))
