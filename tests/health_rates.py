"""The health check's error rates, measured over simulated records with fixed seeds
(tests/test_health_rates.py asserts them; ``python tests/health_rates.py`` prints the table
that README.md and docs/theory.md hold).

- false stops: clean records of the rate-table instrument (40..12000 intervals, the paper's
  noise and 4-interval pattern), and clean quantised constant-interval logs (100 Hz angle
  increments of white rate noise written with 6 decimals, as a logger converts a rate
  log: the case where exact repeats of a row are normal);
- detection: one spike of 10 standard deviations of the rate at a random row; one interval deleted
  from, or one interval repeated in, the periodic pattern.
"""

from __future__ import annotations

import math
import sys

import numpy as np

import rbrlg
from rbrlg.health import check_record

RECORDS = 1000
LENGTHS = (40, 160, 1200, 12000)
SEED = 31_000


def quantised_log(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` angle increments (deg) at 100 Hz of a 0.01 deg/s white rate noise about 7.1
    deg/h, rounded to 6 decimals; tau in hours."""
    rng = np.random.default_rng(seed)
    dt = 0.01
    rate = 7.1 / 3600 + 0.01 * rng.standard_normal(n)  # deg/s
    return np.round(rate * dt, 6), np.full(n, dt / 3600)




def rates(records: int = RECORDS) -> dict[str, dict[str, int]]:
    """``{case: {"stopped": k, "records": n}}``."""
    out: dict[str, dict[str, int]] = {}

    def count(case: str, stopped: bool) -> None:
        c = out.setdefault(case, {"stopped": 0, "records": 0})
        c["stopped"] += int(stopped)
        c["records"] += 1

    for n in LENGTHS:
        for r in range(records):
            seed = SEED + 7919 * n + r
            rec = rbrlg.simulate_rate_table(n, seed=seed)
            d, t = np.array(rec.dtheta), np.array(rec.tau)
            count(f"clean rate-table record, n = {n}", not check_record(d, t).ok)
            rng = np.random.default_rng(seed)
            # one spike of 10 standard deviations of the rate (of the clean record: the rates
            # lie on a grid of whole pulses, where a MAD can be 0), at a random row
            i = int(rng.integers(n))
            spiked = d.copy()
            spiked[i] += rng.choice([-1, 1]) * 10 * float(np.std(d / t)) * t[i]
            h = check_record(spiked, t)
            count(f"10-sigma spike, n = {n}", any(g.row == i + 1 and g.kind == "spike" for g in h.glitches))
            # one interval deleted / repeated (not at the very ends)
            j = int(rng.integers(2, n - 2))
            h = check_record(np.delete(d, j), np.delete(t, j))
            count(f"interval deleted, n = {n}", not h.ok)
            h = check_record(np.insert(d, j, d[j]), np.insert(t, j, t[j]))
            count(f"interval repeated, n = {n}", not h.ok)
    for r in range(records // 10):
        # a bias drifting over hours (Gauss-Markov, 1 h, B² = 2.1e-8) in 8 h of record
        rec = rbrlg.simulate_rate_table(12000, seed=SEED + 17 + r, bias_corr_time=1.0)
        count("clean rate-table record with a drifting bias, n = 12000", not check_record(rec.dtheta, rec.tau).ok)
    for n in (1000, 180_000):
        for r in range(records if n <= 1000 else records // 10):
            d, t = quantised_log(n, SEED + 13 * n + r)
            count(f"clean quantised 100 Hz log, n = {n}", not check_record(d, t).ok)
    for r in range(records):
        # a full-precision constant-interval log with one row written twice
        rng = np.random.default_rng(SEED + 5 + r)
        d = (7.1 / 3600 + 0.01 * rng.standard_normal(1000)) * 0.01
        j = int(rng.integers(1, 999))
        h = check_record(np.insert(d, j, d[j]), 0.01 / 3600)
        count("row written twice, full-precision 100 Hz log, n = 1000",
              any(g.kind == "duplicate" and g.row == j + 2 for g in h.glitches))
    return out


def table(m: dict[str, dict[str, int]]) -> str:
    lines = ["| case | records | stopped |", "|---|---|---|"]
    for case, c in m.items():
        lines.append(f"| {case} | {c['records']} | {c['stopped']} ({100 * c['stopped'] / c['records']:.1f} %) |")
    return "\n".join(lines)


README = __import__("pathlib").Path(__file__).parent.parent / "README.md"
BEGIN, END = "<!-- health check rates: begin -->", "<!-- health check rates: end -->"


def readme_table() -> str | None:
    import re

    found = re.search(re.escape(BEGIN) + r"\n(.*?)\n" + re.escape(END), README.read_text(encoding="utf-8"), re.S)
    return None if found is None else found.group(1)


def write_readme(m: dict[str, dict[str, int]]) -> None:
    import re

    text = README.read_text(encoding="utf-8")
    if BEGIN not in text:
        raise SystemExit(f"README.md has no {BEGIN} marker")
    text = re.sub(re.escape(BEGIN) + r".*?" + re.escape(END), lambda _: f"{BEGIN}\n{table(m)}\n{END}", text,
                  flags=re.S)
    README.write_text(text, encoding="utf-8")


if __name__ == "__main__":
    measured = rates()
    print(table(measured))
    if "--readme" in sys.argv:
        write_readme(measured)
