"""The campaign manifest (TOML, read with the standard library's ``tomllib``): the units,
each unit's records with the test each belongs to and its conditions, the specification's
limits with their units, and the decision rule. :meth:`Campaign.from_toml` names the line
of any error."""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Campaign", "Limit", "RecordEntry", "Unit", "QUANTITIES", "TESTS", "TEMPLATE", "parse_limit"]

#: The tests a record can belong to, and the condition each one needs.
TESTS = {"static": "position", "noise": None, "scale_factor": "rate", "temperature": "temperature",
         "turn_on": "run"}

#: The quantities a campaign reports: (unit, from which test, what it is).
QUANTITIES = {
    "azimuth": ("deg", "static", "azimuth of the position-0 axis from the static positions"),
    "azimuth_std": ("arcmin", "static", "standard deviation of that azimuth"),
    "bias": ("deg/h", "static", "the gyro bias solved for with the azimuth"),
    "arw": ("deg/sqrt(h)", "noise", "angle random walk N of the long record's Allan deviation"),
    "bias_instability": ("deg/h", "noise", "bias instability B of the long record's Allan deviation"),
    "scale_factor": ("1", "scale_factor", "scale factor k, output per input"),
    "sf_nonlinearity": ("ppm", "scale_factor", "largest residual from the line, of the full-scale output"),
    "sf_asymmetry": ("ppm", "scale_factor", "|k+ - k-| / k"),
    "bias_temperature_coefficient": ("deg/h/degC", "temperature", "|slope| of the bias against temperature"),
    "bias_repeatability": ("deg/h", "turn_on", "run-to-run standard deviation of the bias"),
}

_LIMIT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")

TEMPLATE = '''# rbrlg test campaign (written by `rbrlg campaign init`; see `rbrlg campaign run --help`).
# Paths are relative to this file. Rates in deg/h, angles in deg, temperatures in degC.

[campaign]
name = "gyro acceptance test"
records = "records"            # the folder of the record files
decision_rule = "guard_band"   # or "simple": see the report's "decision rule" section
coverage = 0.95                # of the intervals the guard band uses

[settings]
period = 4                     # samples per bias period of the records
# angle_unit = "deg"           # the records' units when their files do not say
# time_unit = "s"

# The specification: NAME_max (or NAME_min) = "value unit". Quantities: azimuth_std (arcmin),
# bias (deg/h), arw (deg/sqrt(h)), bias_instability (deg/h), scale_factor (1),
# sf_nonlinearity (ppm), sf_asymmetry (ppm), bias_temperature_coefficient (deg/h/degC),
# bias_repeatability (deg/h).
[spec]
bias_repeatability_max = "0.005 deg/h"
arw_max = "0.002 deg/sqrt(h)"
sf_nonlinearity_max = "5 ppm"
azimuth_std_max = "1 arcmin"

# One [[unit]] per gyro; each record names its file, its test and the test's condition:
#   static (position, deg), noise, scale_factor (rate, deg/h), temperature (temperature, degC;
#   input_rate = the known input, default 0), turn_on (run, an integer per turn-on).
[[unit]]
serial = "SN-0001"
latitude = 28.2                # deg, for the static positions
records = [
  { file = "SN-0001/pos000.csv", test = "static", position = 0 },
  { file = "SN-0001/pos090.csv", test = "static", position = 90 },
  { file = "SN-0001/pos180.csv", test = "static", position = 180 },
  { file = "SN-0001/pos270.csv", test = "static", position = 270 },
  { file = "SN-0001/long.csv", test = "noise" },
  { file = "SN-0001/sf_m100.csv", test = "scale_factor", rate = -100.0 },
  { file = "SN-0001/sf_p100.csv", test = "scale_factor", rate = 100.0 },
  { file = "SN-0001/sf_p300.csv", test = "scale_factor", rate = 300.0 },
  { file = "SN-0001/soak_00.csv", test = "temperature", temperature = 0.0 },
  { file = "SN-0001/soak_25.csv", test = "temperature", temperature = 25.0 },
  { file = "SN-0001/soak_50.csv", test = "temperature", temperature = 50.0 },
  { file = "SN-0001/run1_a.csv", test = "turn_on", run = 1 },
  { file = "SN-0001/run1_b.csv", test = "turn_on", run = 1 },
  { file = "SN-0001/run2_a.csv", test = "turn_on", run = 2 },
  { file = "SN-0001/run2_b.csv", test = "turn_on", run = 2 },
]
'''


@dataclass(frozen=True)
class Limit:
    """A specification limit: ``value`` in the quantity's unit (converted from ``text``),
    ``side`` "max" or "min"."""

    quantity: str
    side: str
    value: float
    unit: str
    text: str


def parse_limit(quantity: str, side: str, text: Any) -> Limit:
    """``"0.005 deg/h"`` for ``quantity`` as a :class:`Limit` in the quantity's own unit.

    Raises
    ------
    ValueError
        Not "number unit", or a unit of another dimension.
    """
    from ..units import convert

    unit = QUANTITIES[quantity][0]
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        text = f"{text} {unit}"
    if not isinstance(text, str):
        raise ValueError(f"a limit is a string \"value unit\", got {text!r}")
    m = _LIMIT.match(text)
    if not m:
        raise ValueError(f"cannot read {text!r} as \"value unit\" (e.g. \"0.005 deg/h\")")
    value, given = float(m.group(1)), m.group(2) or unit
    if not math.isfinite(value):
        raise ValueError(f"{text!r}: the limit must be finite")
    if unit in ("1", "ppm"):
        factors = {"1": {"1": 1.0, "": 1.0, "ppm": 1e-6}, "ppm": {"ppm": 1.0, "%": 1e4, "1": 1e6, "": 1e6}}[unit]
        if given not in factors:
            raise ValueError(f"{text!r}: {quantity} is in {unit}, not {given!r}")
        return Limit(quantity, side, value * factors[given], unit, text)
    if unit.endswith("/degC"):
        if not given.endswith("/degC"):
            raise ValueError(f"{text!r}: {quantity} is in {unit} (a rate per degC)")
        return Limit(quantity, side, convert(value, given[: -len("/degC")], unit[: -len("/degC")]), unit, text)
    try:
        converted = convert(value, given, unit)
    except ValueError as e:
        raise ValueError(f"{text!r}: {quantity} is in {unit} ({e})") from None
    return Limit(quantity, side, float(converted), unit, text)


@dataclass(frozen=True)
class RecordEntry:
    """One record of a unit: its file (absolute), test, conditions and the manifest line."""

    file: str
    test: str
    conditions: dict[str, Any]
    line: int


@dataclass(frozen=True)
class Unit:
    serial: str
    latitude: float | None
    records: tuple[RecordEntry, ...]
    line: int


@dataclass(frozen=True)
class Campaign:
    """A test campaign read from its manifest (:meth:`from_toml`); :meth:`run` analyses it.

    Attributes
    ----------
    path : str
        The manifest.
    name : str
    records : str
        The folder the record paths are relative to (absolute).
    rule : str
        ``"guard_band"`` (JCGM 106 / ISO 14253-1: pass only when the whole interval at
        ``coverage`` is within the limit, fail only when it is wholly outside) or
        ``"simple"`` (the value against the limit).
    coverage : float
    settings : dict
        ``period``, ``angle_unit``, ``time_unit``.
    spec : tuple of Limit
    units : tuple of Unit
    """

    path: str
    name: str
    records: str
    rule: str
    coverage: float
    settings: dict[str, Any]
    spec: tuple[Limit, ...]
    units: tuple[Unit, ...] = field(default=())

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> Campaign:
        """Read a campaign manifest.

        Parameters
        ----------
        path : str or path-like

        Returns
        -------
        Campaign

        Raises
        ------
        FileNotFoundError
        ValueError
            Not TOML, or a manifest error; the message names the file and the line.

        Examples
        --------
        >>> import pathlib, tempfile
        >>> p = pathlib.Path(tempfile.mkdtemp()) / "campaign.toml"
        >>> _ = p.write_text(rbrlg.campaign.TEMPLATE)
        >>> c = rbrlg.Campaign.from_toml(p)
        >>> c.units[0].serial, len(c.units[0].records), c.spec[0].quantity
        ('SN-0001', 15, 'bias_repeatability')
        """
        import tomllib

        where = os.fspath(path)
        with open(where, "rb") as f:
            raw = f.read()
        text = raw.decode("utf-8", errors="replace")
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"{where}: not TOML: {e}") from None
        lines = text.splitlines()

        def line_of(needle: str, after: int = 0) -> int:
            for i in range(after, len(lines)):
                if needle in lines[i]:
                    return i + 1
            return after + 1 if after else 1

        def fail(line: int, message: str) -> ValueError:
            return ValueError(f"{where}, line {line}: {message}")

        known = {"campaign", "settings", "spec", "unit"}
        for key in data:
            if key not in known:
                raise fail(line_of(key), f"unknown table {key!r} (known: {', '.join(sorted(known))})")
        head = data.get("campaign", {})
        if not isinstance(head, dict):
            raise fail(line_of("campaign"), "[campaign] must be a table")
        for key in head:
            if key not in ("name", "records", "decision_rule", "coverage"):
                raise fail(line_of(key), f"[campaign]: unknown key {key!r}")
        base = os.path.dirname(os.path.abspath(where))
        folder = head.get("records", ".")
        if not isinstance(folder, str):
            raise fail(line_of("records"), "[campaign] records must be a folder path (a string)")
        rule = head.get("decision_rule", "guard_band")
        if rule not in ("guard_band", "simple"):
            raise fail(line_of("decision_rule"), f"decision_rule must be \"guard_band\" or \"simple\", got {rule!r}")
        coverage = head.get("coverage", 0.95)
        if isinstance(coverage, bool) or not isinstance(coverage, (int, float)) or not 0 < coverage < 1:
            raise fail(line_of("coverage"), f"coverage must be a number in (0, 1), got {coverage!r}")
        settings = data.get("settings", {})
        if not isinstance(settings, dict):
            raise fail(line_of("settings"), "[settings] must be a table")
        for key, value in settings.items():
            if key == "period":
                if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                    raise fail(line_of("period"), f"period must be an integer >= 1, got {value!r}")
            elif key in ("angle_unit", "time_unit"):
                if not isinstance(value, str):
                    raise fail(line_of(key), f"{key} must be a unit name")
            else:
                raise fail(line_of(key), f"[settings]: unknown key {key!r} (period, angle_unit, time_unit)")
        spec = []
        spec_line = line_of("[spec]")
        for key, value in data.get("spec", {}).items():
            name, _, side = key.rpartition("_")
            if side not in ("max", "min") or name not in QUANTITIES:
                raise fail(line_of(key, spec_line - 1), f"[spec]: {key!r} is not QUANTITY_max or QUANTITY_min "
                           f"(quantities: {', '.join(QUANTITIES)})")
            try:
                spec.append(parse_limit(name, side, value))
            except ValueError as e:
                raise fail(line_of(key, spec_line - 1), f"[spec] {key}: {e}") from None
        units = []
        raw_units = data.get("unit", [])
        if not isinstance(raw_units, list) or not raw_units:
            raise fail(len(lines), "no [[unit]]: the campaign needs at least one unit")
        starts = [i + 1 for i, t in enumerate(lines) if t.strip().startswith("[[unit]]")]
        seen: set[str] = set()
        for i, u in enumerate(raw_units):
            at = starts[i] if i < len(starts) else line_of("serial")
            for key in u:
                if key not in ("serial", "latitude", "records"):
                    raise fail(line_of(key, at - 1), f"[[unit]]: unknown key {key!r} (serial, latitude, records)")
            serial = u.get("serial")
            if not isinstance(serial, str) or not serial.strip():
                raise fail(at, "[[unit]] needs a serial (a string)")
            if serial in seen:
                raise fail(line_of(serial, at - 1), f"serial {serial!r} is listed twice")
            seen.add(serial)
            lat = u.get("latitude")
            if lat is not None and (isinstance(lat, bool) or not isinstance(lat, (int, float))
                                    or not -90 < lat < 90):
                raise fail(line_of("latitude", at - 1), f"latitude must be in (-90, 90) deg, got {lat!r}")
            entries = []
            recs = u.get("records", [])
            if not isinstance(recs, list):
                raise fail(line_of("records", at - 1), "records must be a list of {file, test, ...} tables")
            for j, r in enumerate(recs):
                if not isinstance(r, dict) or not isinstance(r.get("file"), str):
                    raise fail(line_of("file", at - 1), f"unit {serial}: record {j + 1} needs a file (a string)")
                line = line_of(r["file"], at - 1)
                test = r.get("test")
                if test not in TESTS:
                    raise fail(line, f"unit {serial}: record {r['file']!r}: test must be one of {', '.join(TESTS)}, "
                               f"got {test!r}")
                need = TESTS[test]
                allowed = {"file", "test", "date", "note", "input_rate", *(() if need is None else (need,))}
                for key in r:
                    if key not in allowed:
                        raise fail(line, f"unit {serial}: record {r['file']!r}: {key!r} is not a condition of a "
                                   f"{test} record ({', '.join(sorted(allowed - {'file', 'test'}))})")
                if need is not None:
                    v = r.get(need)
                    if need == "run":
                        ok = isinstance(v, int) and not isinstance(v, bool)
                    else:
                        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    if not ok:
                        raise fail(line, f"unit {serial}: record {r['file']!r}: a {test} record needs {need} = "
                                   f"{'an integer' if need == 'run' else 'a number'}")
                if test == "static" and lat is None:
                    raise fail(line, f"unit {serial}: static records need the unit's latitude")
                path = os.path.normpath(os.path.join(base, folder, r["file"]))
                conditions = {k: v for k, v in r.items() if k not in ("file", "test")}
                entries.append(RecordEntry(path, test, conditions, line))
            units.append(Unit(serial, None if lat is None else float(lat), tuple(entries), at))
        return cls(path=os.path.abspath(where), name=str(head.get("name", os.path.basename(where))),
                   records=os.path.normpath(os.path.join(base, folder)), rule=rule, coverage=float(coverage),
                   settings=dict(settings), spec=tuple(spec), units=tuple(units))

    def run(self, out: str | os.PathLike[str], *, client: Any = None, progress: bool | float = False) -> Any:
        """Analyse every record (cached), decide each specified quantity, write the reports.

        Parameters
        ----------
        out : str or path-like
            The output folder: ``campaign.json``, ``index.html``, one ``unit-SERIAL.html``
            per unit, ``cache/`` (one file per record result).
        client : dask.distributed.Client, optional
            Run the records as tasks on its cluster (results identical to the serial run).
        progress : bool or float
            A progress bar on stderr (a number: seconds to wait before showing it).

        Returns
        -------
        CampaignResult
        """
        from .run import run_campaign

        return run_campaign(self, out, client=client, progress=progress)
