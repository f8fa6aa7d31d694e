"""Running a campaign: one task per record (its static rate on its own noise; for the long
record also its Allan terms), cached in ``OUT/cache`` by the hash of the record's bytes and
the settings, then per unit the north fix, scale factor, temperature slope and turn-on
repeatability from the cached results, each specified quantity decided against its limit."""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from .decisions import decide
from .manifest import QUANTITIES, Campaign, RecordEntry, Unit

__all__ = ["CampaignResult", "record_result", "run_campaign", "SCHEMA", "CACHE_VERSION"]

#: The layout of campaign.json (docs/theory.md, "Test campaigns").
SCHEMA = "rbrlg.campaign/1"
#: Bumped when a record's result would change for the same bytes and settings.
CACHE_VERSION = 1


def _key(data: bytes, test: str, settings: dict[str, Any]) -> str:
    from .. import __version__

    h = hashlib.sha256(data)
    h.update(json.dumps({"test": test, "settings": settings, "cache": CACHE_VERSION, "rbrlg": __version__},
                        sort_keys=True).encode())
    return h.hexdigest()


def record_result(path: str, test: str, settings: dict[str, Any]) -> dict[str, Any]:
    """The result of one record (a task: a plain function of the file and the settings, so
    that any worker gives the same numbers): its BLUE on its own noise (rate, u, dof, n) and,
    for a ``noise`` record, the Allan terms N and B in data-sheet units with their stderr.
    A record that cannot be analysed gives ``{"error": reason}``."""
    from ..analysis import analyze, best_estimate, own_noise_rate
    from ..io import load_record

    try:
        rec = load_record(path, angle_unit=settings.get("angle_unit"), time_unit=settings.get("time_unit"))
        period = int(settings.get("period", 4))
        d, t = np.ascontiguousarray(rec.dtheta), np.ascontiguousarray(rec.tau)
        out: dict[str, Any] = {"n": int(rec.n)}
        if test == "noise":
            from ..units import allan_coefficients

            a = analyze(rec, period=period)
            best = best_estimate(e for e in a.estimates if e.name == "BLUE")
            if a.allan is None:
                why = next((w for w in a.warnings if "Allan" in w), "no Allan noise fit")
                return {"error": f"the noise record gives no Allan terms ({why})"}
            terms = allan_coefficients(a.allan, rate_unit="deg/h", time_unit="h")
            out["allan"] = {k: terms[k] for k in ("N", "B")}
        else:
            best = own_noise_rate(d, t, period)  # its ValueError is the record's error below
        if best is None or best.std is None:
            return {"error": "the noise record's own noise could not be estimated (no BLUE with an uncertainty)"}
        out.update(rate=best.rate, u=best.std, dof=None if best.dof is None or math.isinf(best.dof) else best.dof)
        return out
    except (OSError, ValueError) as e:
        return {"error": str(e)}


def _task(args: tuple[str, str, dict[str, Any]]) -> dict[str, Any]:
    return record_result(*args)


@dataclass(frozen=True)
class CampaignResult:
    """What :meth:`Campaign.run` found: ``data`` is ``campaign.json``; ``computed`` and
    ``cached`` count the records analysed now and those taken from the cache."""

    data: dict[str, Any]
    out: str
    computed: int
    cached: int

    @property
    def units(self) -> dict[str, Any]:
        return dict(self.data["units"])

    def decisions(self) -> dict[str, dict[str, str]]:
        """``{serial: {quantity: decision}}`` for the specified quantities."""
        return {s: {q: v["decision"] for q, v in u["quantities"].items() if v.get("decision") is not None}
                for s, u in self.data["units"].items()}

    def failing(self) -> dict[str, list[str]]:
        """``{serial: [quantities that fail]}`` for the units with a failure."""
        out = {s: [q for q, d in qs.items() if d == "fail"] for s, qs in self.decisions().items()}
        return {s: q for s, q in out.items() if q}

    def __str__(self) -> str:
        d = self.data
        verdicts = [u["decision"] for u in d["units"].values()]
        return (f"campaign {d['name']!r}: {len(verdicts)} units, {verdicts.count('pass')} pass, "
                f"{verdicts.count('fail')} fail, {verdicts.count('indeterminate')} indeterminate "
                f"({d['decision_rule']['name']}); {self.computed} records analysed, {self.cached} from the cache; "
                f"report {os.path.join(self.out, 'index.html')}")


def _quantity(value: float | None, u: float | None, unit: str, interval: tuple[float, float] | None = None,
              **extra: Any) -> dict[str, Any]:
    return {"value": value, "u": u, "unit": unit, "interval": None if interval is None else list(interval), **extra}


def _unit_quantities(unit: Unit, results: dict[str, dict[str, Any]], coverage: float) -> tuple[dict[str, Any],
                                                                                                   list[str]]:
    """The measured quantities of one unit from its records' results, and the notes."""
    from .._stats import t_ppf
    from ..analysis import RateEstimate
    from ..calibration import bias_repeatability, scale_factor, temperature_model
    from ..north import north_finding

    z = t_ppf(0.5 + coverage / 2, math.inf)
    q: dict[str, Any] = {}
    notes: list[str] = []
    by_test: dict[str, list[tuple[RecordEntry, dict[str, Any]]]] = {}
    for e in unit.records:
        r = results[e.file]
        if "error" in r:
            notes.append(f"{os.path.basename(e.file)} ({e.test}): {r['error']}")
            continue
        by_test.setdefault(e.test, []).append((e, r))

    def est(r: dict[str, Any], offset: float = 0.0) -> RateEstimate:
        return RateEstimate("BLUE", None, r["rate"] - offset, r["u"], dof=math.inf if r["dof"] is None else r["dof"])

    def t_k(dof: float) -> float:
        return t_ppf(0.5 + coverage / 2, dof)

    def attempt(test: str, work: Any) -> None:
        try:
            work()
        except ValueError as err:
            notes.append(f"{test}: {err}")

    k_table = 1.0
    table = by_test.get("scale_factor", [])
    if len(table) >= 3:
        def line() -> None:
            nonlocal k_table
            sf = scale_factor([est(r) for _, r in table], [e.conditions["rate"] for e, _ in table], coverage=coverage)
            q["scale_factor"] = _quantity(sf.k, sf.k_u, "1", (sf.k - sf.k_U, sf.k + sf.k_U))
            k_table = sf.k
            nl, nlu = sf.nonlinearity_ppm, sf.nonlinearity_u_ppm
            q["sf_nonlinearity"] = _quantity(nl, nlu, "ppm", (max(0.0, nl - z * nlu), nl + z * nlu))
            if sf.asymmetry_ppm is not None and sf.asymmetry_u_ppm is not None:
                a, au = sf.asymmetry_ppm, sf.asymmetry_u_ppm
                q["sf_asymmetry"] = _quantity(abs(a), au, "ppm", _abs_interval(a - z * au, a + z * au), signed=a)
        attempt("scale_factor", line)
    static = by_test.get("static", [])
    latitude = unit.latitude
    if len(static) >= 2 and latitude is not None:
        def north() -> None:
            import warnings

            # the rates in input units: the unit's own scale factor when its rate-table test
            # gave one (a k error of 2e-5 is 3e-4 deg/h of the Earth rate, above the noise)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the fix's warnings go into the notes
                fix = north_finding([r["rate"] / k_table for _, r in static],
                                    [e.conditions["position"] for e, _ in static], latitude=latitude,
                                    std=[r["u"] / abs(k_table) for _, r in static],
                                    dof=[math.inf if r["dof"] is None else r["dof"] for _, r in static])
            if math.isfinite(fix.azimuth_std):
                k = t_k(fix.azimuth_dof)
                q["azimuth"] = _quantity(fix.azimuth, fix.azimuth_std, "deg",
                                         (fix.azimuth - k * fix.azimuth_std, fix.azimuth + k * fix.azimuth_std))
                s = fix.azimuth_std * 60.0
                nu = fix.azimuth_dof
                # a standard deviation on nu dof: chi-square interval, u = s / sqrt(2 nu)
                if math.isfinite(nu):
                    from .._stats import chi2_ppf

                    a = (1 - coverage) / 2
                    iv = (s * math.sqrt(nu / chi2_ppf(1 - a, nu)), s * math.sqrt(nu / chi2_ppf(a, nu)))
                    q["azimuth_std"] = _quantity(s, s / math.sqrt(2 * nu), "arcmin", iv)
                else:
                    q["azimuth_std"] = _quantity(s, 0.0, "arcmin", (s, s))
            kb = t_k(fix.azimuth_dof)
            q["bias"] = _quantity(fix.bias, fix.bias_std, "deg/h", (fix.bias - kb * fix.bias_std,
                                                                   fix.bias + kb * fix.bias_std))
            notes.extend(f"north: {w}" for w in fix.warnings)
        attempt("static", north)
    noise = by_test.get("noise", [])
    if noise:
        terms = noise[0][1]["allan"]
        for name, key in (("arw", "N"), ("bias_instability", "B")):
            t = terms[key]
            if t["value"] is not None:
                se = t["stderr"] or 0.0
                q[name] = _quantity(t["value"], se, t["unit"], (max(0.0, t["value"] - z * se), t["value"] + z * se))
            elif t["upper"] is not None:
                q[name] = _quantity(None, None, t["unit"], (0.0, t["upper"]),
                                    note="not resolved by the record: its one-sided 95 % upper limit")
    soak = by_test.get("temperature", [])
    if len(soak) >= 3:
        def slope() -> None:
            tm = temperature_model([r["rate"] - float(e.conditions.get("input_rate", 0.0)) for e, r in soak],
                                   [r["u"] for _, r in soak], [e.conditions["temperature"] for e, _ in soak],
                                   bias_dof=[math.inf if r["dof"] is None else r["dof"] for _, r in soak], order=1)
            c, cu = float(tm.coefficients[1]), math.sqrt(float(tm.covariance[1, 1]))
            k = t_k(tm.dof)
            q["bias_temperature_coefficient"] = _quantity(abs(c), cu, "deg/h/degC",
                                                          _abs_interval(c - k * cu, c + k * cu), signed=c)
        attempt("temperature", slope)
    runs: dict[int, list[float]] = {}
    for e, r in by_test.get("turn_on", []):
        runs.setdefault(int(e.conditions["run"]), []).append(r["rate"] - float(e.conditions.get("input_rate", 0.0)))
    if len(runs) >= 2:
        def repeat() -> None:
            rep = bias_repeatability([runs[k] for k in sorted(runs)], confidence=coverage)
            lo, hi = rep.between_interval
            q["bias_repeatability"] = _quantity(rep.between, (hi - lo) / (2 * z), "deg/h", (lo, hi),
                                                runs=rep.runs, within=rep.within)
        attempt("turn_on", repeat)
    return q, notes


def _abs_interval(lo: float, hi: float) -> tuple[float, float]:
    """The interval of ``|x|`` for ``x`` in ``[lo, hi]``."""
    if lo <= 0.0 <= hi:
        return 0.0, max(-lo, hi)
    return (min(abs(lo), abs(hi)), max(abs(lo), abs(hi)))


def run_campaign(campaign: Campaign, out: str | os.PathLike[str], *, client: Any = None,
                 progress: bool | float = False) -> CampaignResult:
    """:meth:`Campaign.run`."""
    from .._files import write_atomic
    from .._progress import Progress
    from .report import write_reports

    folder = os.fspath(out)
    cache = os.path.join(folder, "cache")
    os.makedirs(cache, exist_ok=True)
    for name in os.listdir(cache):  # a run killed while writing leaves its temporary file
        if name.startswith(".rbrlg-") and name.endswith(".tmp"):
            try:
                os.unlink(os.path.join(cache, name))
            except OSError:
                pass
    settings = {"period": int(campaign.settings.get("period", 4)), "angle_unit": campaign.settings.get("angle_unit"),
                "time_unit": campaign.settings.get("time_unit")}
    entries = {e.file: e for u in campaign.units for e in u.records}
    results: dict[str, dict[str, Any]] = {}
    todo: list[tuple[str, str]] = []
    for path, e in entries.items():
        try:
            with open(path, "rb") as f:
                raw = f.read()
        except OSError as err:
            results[path] = {"error": f"cannot read the record ({err.strerror or err})"}
            continue
        key = _key(raw, e.test, settings)
        cached = os.path.join(cache, key + ".json")
        try:
            with open(cached, encoding="utf-8") as text:
                results[path] = json.load(text)
        except (OSError, ValueError):
            todo.append((path, key))
    n_cached = len(entries) - len(todo)
    delay = 0.0 if progress is True else float(progress or 0.0)
    with Progress(len(todo), "campaign", progress is not False and progress is not None, unit="record",
                  delay=delay) as bar:
        def keep(path: str, key: str, result: dict[str, Any]) -> None:
            # one file per record, written whole (a temporary file renamed): a run killed at
            # any point leaves each record either done or not started
            text = json.dumps(result, sort_keys=True)
            write_atomic(os.path.join(cache, key + ".json"), text.encode())
            results[path] = json.loads(text)  # as a later run reads it back
            bar.advance()

        if client is None:
            for path, key in todo:
                keep(path, key, record_result(path, entries[path].test, settings))
        else:
            from distributed import as_completed

            futures = {client.submit(_task, (path, entries[path].test, settings), key=f"rbrlg-record-{key}",
                                     pure=False): (path, key) for path, key in todo}
            for future in as_completed(list(futures)):  # type: ignore[no-untyped-call]
                path, key = futures[future]
                keep(path, key, future.result())
    units: dict[str, Any] = {}
    limits = {lim.quantity: lim for lim in campaign.spec}
    for unit in campaign.units:
        quantities, notes = _unit_quantities(unit, results, campaign.coverage)
        for name, spec in limits.items():
            if name not in quantities:
                quantities[name] = _quantity(None, None, spec.unit, note="not measured: no records of its test "
                                             f"({QUANTITIES[name][1]}) could give it")
        for name, value in quantities.items():
            lim = limits.get(name)
            value["limit"] = None if lim is None else {"value": lim.value, "side": lim.side, "text": lim.text}
            value["decision"] = None if lim is None else decide(value, lim, campaign.rule)
        decisions = [v["decision"] for v in quantities.values() if v["decision"] is not None]
        verdict = ("fail" if "fail" in decisions else "indeterminate" if "indeterminate" in decisions else "pass")
        units[unit.serial] = {"quantities": dict(sorted(quantities.items())), "decision": verdict,
                              "records": len(unit.records), "notes": notes}
    from .decisions import RULES

    data: dict[str, Any] = {"schema": SCHEMA, "name": campaign.name,
            "decision_rule": {"name": campaign.rule, "coverage": campaign.coverage,
                              "text": RULES[campaign.rule].format(coverage=campaign.coverage,
                                                                  risk=(1 - campaign.coverage) / 2)},
            "spec": {lim.quantity + "_" + lim.side: {"value": lim.value, "unit": lim.unit, "text": lim.text}
                     for lim in campaign.spec},
            "quantities": {k: {"unit": v[0], "test": v[1], "what": v[2]} for k, v in QUANTITIES.items()},
            "units": units}
    write_reports(data, folder)
    return CampaignResult(data=data, out=folder, computed=len(todo), cached=n_cached)
