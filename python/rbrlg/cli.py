"""The ``rbrlg`` command: ``demo``, ``analyze``, ``simulate`` and ``choose-m``."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np

from .units import convert

#: Figures draw the record's hours as seconds.
H_TO_S = convert(1.0, "h", "s")

if TYPE_CHECKING:
    from ._typing import FloatArray
    from .analysis import Analysis
    from .io import Record
    from .noise import VarianceCurve
    from .online import OnlineRate
    from .theory import EstimatorComparison, NoiseModel

EPILOG = """\
examples:
  rbrlg demo --out rbrlg-demo            simulate the paper's record, analyse it, write a report
  rbrlg analyze record.csv                units from the file (# units: line); else --angle-unit ...
  rbrlg analyze record.npz --json > result.json
  rbrlg analyze long.csv --out long        fit the noise of a long record, then for short ones:
  rbrlg analyze short*.csv --noise long/report.json --out reports    one row per record, summary.csv
  rbrlg analyze glitchy.csv --repair       estimate the clean segments between glitches
  rbrlg plot long/report.json              redraw Fig. 4 and the Allan figure from the report alone
  rbrlg simulate --out record.csv --n 12000 --seed 1
  rbrlg choose-m 160 --period 4 --noise 2.1e-8,1.7e-8,4.55e-10 --tau 2.4

A record file holds the interval times tau and angle increments dtheta of an RBRLG: a CSV
with a header naming the columns tau,dtheta (or t,theta: pass times and cumulative angle),
or .npy (two columns) / .npz (arrays tau and dtheta). Results are in deg/h, times in hours,
as in the paper.

Output files are written whole (a temporary file renamed into place, never through a
symbolic link); a file that rbrlg did not write is not replaced unless --force.

exit status:
  0    success
  1    the command could not be carried out (bad data or values, glitches in a record, a
       file problem, too large a request); stderr says why, nothing else is printed;
       with several records: at least one failed (its row says why, the rest are done)
  2    usage error (unknown option, missing or malformed argument)
  130  interrupted (Ctrl-C)"""


ANGLE_CHOICES = ["deg", "arcsec", "rad", "mrad", "urad", "pulse"]
TIME_CHOICES = ["s", "ms", "min", "h"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rbrlg",
        description="Static angular rate and noise of a rate-biased ring laser gyro record "
        "(Zhan et al. 2009, moving average, and better estimators).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"rbrlg {_version()}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--quiet", action="store_true", default=argparse.SUPPRESS,
                        help="no progress bar (shown on a terminal for work past about 2 s)")
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show the full traceback on errors")
    p.add_argument("--debug", action="store_true", default=False, help="show the full traceback on errors")
    p.add_argument("--quiet", action="store_true", default=False,
                   help="no progress bar (shown on a terminal for work past about 2 s)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    d = sub.add_parser("demo", parents=[common], help="simulate a record like the paper's, analyse it and write a report",
                       description="Simulate a 12000-sample record of the rate-table instrument with the noise of "
                       "the paper's Table 1 (No. 1, exp. 1), run the whole analysis, print Tables 1-2 next to the "
                       "paper's and the true values, and write figures (PNG) and a report (HTML, JSON) to DIR.")
    d.add_argument("--out", default="rbrlg-demo", metavar="DIR", help="output folder (default: ./rbrlg-demo)")
    d.add_argument("--seed", type=int, default=2009, help="random seed (default: 2009)")
    d.add_argument("--n", type=int, default=12000, help="samples to simulate (default: 12000, as the paper)")
    d.add_argument("--force", action="store_true", help="replace files in DIR that rbrlg did not write")

    a = sub.add_parser("analyze", parents=[common], help="analyse a record file",
                       description="Estimate the static rate of a record with every estimator, fit its noise "
                       "(the paper's Tables 1-2 and the exact design) and its Allan deviation.")
    a.add_argument("files", nargs="+", metavar="FILE",
                   help="record(s): .csv (tau,dtheta or t,theta), .npy or .npz; several files or a folder "
                   "analyse each and print one row per record")
    a.add_argument("--out", metavar="DIR", help="also write figures and a report to DIR (one folder per record "
                   "and summary.json/summary.csv for several)")
    a.add_argument("--force", action="store_true", help="replace files in DIR that rbrlg did not write")
    a.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    a.add_argument("--angle-unit", choices=ANGLE_CHOICES, default=None,
                   help="unit of dtheta (default: the file's, else deg); one that contradicts the file is an error")
    a.add_argument("--time-unit", choices=TIME_CHOICES, default=None,
                   help="unit of tau (default: the file's, else s)")
    a.add_argument("--scale-factor", type=float, default=None, metavar="ARCSEC",
                   help="arcsec per pulse, for --angle-unit pulse")
    a.add_argument("--period", type=int, default=None,
                   help="samples per bias period (default: found from tau; one that contradicts it is refused)")
    a.add_argument("--m", type=int, default=13, help="windows of the moving average of Table 2 (default 13)")
    a.add_argument("--noise", default=None, metavar="REPORT.json|B2,SR2,SQ2",
                   help="use this noise instead of the record's own fit: a report.json of a long record, or "
                   "B², σR², σQ² in the record's rate units ((deg/h)², (deg/h)²·h, deg²)")
    a.add_argument("--repair", action="store_true",
                   help="estimate the clean segments between glitches and combine them, instead of stopping")
    a.add_argument("--calibration", default=None, metavar="FILE",
                   help="correct the rate with this calibration file (rbrlg calibrate) and print its uncertainty "
                   "budget")
    a.add_argument("--temperature", type=float, default=None, metavar="T",
                   help="the record's temperature (degC), for the calibration's temperature model")
    a.add_argument("--temperature-rate", type=float, default=None, metavar="DT",
                   help="its rate of change, degC/h, for a temperature model with a gradient term")
    g = a.add_argument_group("rate logs (any gyro: time_s,gx,gy,gz; recognised by a header without tau,dtheta)")
    g.add_argument("--log", action="store_true", help="read FILE as a rate log even if its header looks like a record")
    g.add_argument("--columns", default=None, metavar="GX,GY,...", help="the axes to analyse (default: all but time)")
    g.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="sample rate, Hz (default: from the time column; needed without one)")
    g.add_argument("--unit", default=None, metavar="UNIT",
                   help="the log's rate unit when the header does not say (deg/s, deg/h, rad/s, mrad/s)")
    g.add_argument("--topic", default=None, help="a ROS bag's sensor_msgs/Imu topic (default: its only one)")
    g.add_argument("--increments", action="store_true", help="the samples are angle increments (--unit an angle)")
    g.add_argument("--outliers", type=float, default=None, metavar="K",
                   help="remove outliers beyond K robust standard deviations first (MAD rule; default: none)")
    g.add_argument("--drift", choices=["linear", "quadratic"], default=None, help="remove a drift first")
    g.add_argument("--kalibr", default=None, metavar="IMU.yaml",
                   help="also write the gyroscope block of a Kalibr imu.yaml (the largest axis's N and K)")

    s = sub.add_parser("simulate", parents=[common], help="write a simulated record that analyze reads",
                       description="Simulate the rate-table instrument (default) or eq 1 directly and write the "
                       "record (tau, dtheta) to FILE.")
    s.add_argument("--out", required=True, metavar="FILE", help="output .csv, .npy or .npz")
    s.add_argument("--force", action="store_true", help="replace FILE if it exists")
    s.add_argument("--n", type=int, default=12000, help="samples (default 12000)")
    s.add_argument("--seed", type=int, default=None, help="random seed")
    s.add_argument("--noise", default=None, metavar="B2,SR2,SQ2",
                   help="B², σR², σQ² in (deg/h)², (deg/h)²·h, deg² (default: paper Table 1, No. 1, exp. 1)")
    s.add_argument("--bias-corr-time", type=float, default=1.0, metavar="HOURS",
                   help="correlation time of the bias drift, h (default 1)")
    s.add_argument("--model", choices=["rate-table", "eq1"], default="rate-table", help="what to simulate")
    s.add_argument("--angle-unit", choices=[u for u in ANGLE_CHOICES if u != "pulse"], default="deg",
                   help="unit of dtheta in FILE (default deg; written into the file)")
    s.add_argument("--time-unit", choices=TIME_CHOICES, default="s", help="unit of tau in FILE (default s)")

    pl = sub.add_parser("plot", parents=[common], help="redraw the figures of a report.json",
                        description="Redraw Fig. 4 and the Allan deviation from a report.json written by analyze "
                        "or demo (it holds the curves, fits and deviations; the record is not needed).")
    pl.add_argument("report", metavar="REPORT.json")
    pl.add_argument("--out", metavar="DIR", default=None, help="output folder (default: the report's folder)")
    pl.add_argument("--force", action="store_true", help="replace files in DIR that rbrlg did not write")

    c = sub.add_parser("choose-m", parents=[common], help="the number of moving-average windows for N samples",
                       description="The paper's rule, the exact optimum of eq 14 and, with --noise, the m of least "
                       "total variance, with the comparison of all estimators.")
    c.add_argument("n", type=int, metavar="N", help="samples in the record")
    c.add_argument("--period", type=int, default=1, help="keep windows of whole periods (the paper: 4)")
    c.add_argument("--noise", default=None, metavar="B2,SR2,SQ2", help="B², σR², σQ² ((deg/h)², T in h)")
    c.add_argument("--tau", type=float, default=2.4, help="interval time, s (default 2.4)")
    pn = sub.add_parser("plan", parents=[common], help="how long to measure for a target standard deviation",
                        description="The least samples and measuring time at which each estimator's exact "
                                    "standard deviation reaches --target (rates in deg/h).")
    pn.add_argument("--target", type=float, default=None, metavar="STD", help="target std, deg/h")
    pn.add_argument("--n", type=int, default=None, help="instead of --target: each estimator's std at N samples")
    pn.add_argument("--noise", required=True, metavar="REPORT.json|B2,SR2,SQ2",
                    help="B² ((deg/h)²), σR² ((deg/h)² h), σQ² (deg²), or a report.json")
    pn.add_argument("--tau", default="2.4,2.55,2.4,2.55", metavar="S[,S...]",
                    help="interval time or pattern, s (default 2.4,2.55,2.4,2.55)")
    pn.add_argument("--methods", default="mean,moving_average,moving_average_paper,moving_average_noise,parabolic,blue",
                    help="comma-separated estimators (default: all)")
    pn.add_argument("--period", type=int, default=4, help="windows of whole periods (default 4)")
    pn.add_argument("--no-b2", action="store_true", help="leave the bias floor B² out")
    pn.add_argument("--figure", metavar="FILE.png", default=None, help="also draw std against measuring time")
    pn.add_argument("--force", action="store_true", help="replace the figure if it exists")
    pn.add_argument("--json", action="store_true", help="print JSON instead of text")

    nf = sub.add_parser("north", parents=[common], help="azimuth from records at several case positions",
                        description="Analyse one record per position, then solve for the azimuth of the "
                                    "position-0 axis (deg from north, clockwise) and the bias.")
    nf.add_argument("files", nargs="+", metavar="FILE", help="one record per position, in position order")
    nf.add_argument("--positions", required=True, metavar="DEG[,DEG...]", help="case angles, e.g. 0,90,180,270")
    nf.add_argument("--latitude", required=True, type=float, help="deg")
    nf.add_argument("--tilt", type=float, default=0.0, help="elevation of the sensitive axis, deg (default 0)")
    nf.add_argument("--method", choices=["blue", "moving_average", "mean"], default="blue")
    nf.add_argument("--noise", default=None, metavar="REPORT.json|B2,SR2,SQ2",
                    help="noise of the records (default: fitted to each record)")
    nf.add_argument("--angle-unit", choices=ANGLE_CHOICES, default=None)
    nf.add_argument("--time-unit", choices=TIME_CHOICES, default=None)
    nf.add_argument("--azimuth-unit", choices=["deg", "arcmin", "mil"], default="deg",
                    help="unit of the printed azimuth (default deg; mil: 6400 to a circle)")
    nf.add_argument("--json", action="store_true", help="print JSON instead of text (azimuth in deg)")

    from .calibration.commands import add_parser as add_calibrate

    def record_options(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("--angle-unit", choices=ANGLE_CHOICES, default=None,
                            help="unit of dtheta (default: the file's, else deg)")
        parser.add_argument("--time-unit", choices=TIME_CHOICES, default=None,
                            help="unit of tau (default: the file's, else s)")

    add_calibrate(sub, common, record_options)

    from .campaign.commands import add_parser as add_campaign

    add_campaign(sub, common)

    w = sub.add_parser("watch", parents=[common], help="follow a growing record and print the live rate",
                       description="Follow FILE as it grows (as tail -f), print the live rate, its std and the "
                                   "time left to --target.")
    w.add_argument("file", metavar="FILE", help="a CSV record being written (header tau,dtheta)")
    w.add_argument("--noise", default=None, metavar="REPORT.json|B2,SR2,SQ2", help="for the std and time left")
    w.add_argument("--target", type=float, default=None, metavar="STD", help="stop when the std reaches it, deg/h")
    w.add_argument("--method", choices=["moving_average", "mean", "blue"], default="moving_average")
    w.add_argument("--m", type=int, default=None, help="fixed number of windows (default: the exact m)")
    w.add_argument("--interval", type=float, default=1.0, help="seconds between looks at the file (default 1)")
    w.add_argument("--timeout", type=float, default=None, help="stop after this many seconds without new data")
    w.add_argument("--angle-unit", choices=ANGLE_CHOICES, default=None)
    w.add_argument("--time-unit", choices=TIME_CHOICES, default=None)
    return p


def _version() -> str:
    from . import __version__

    return __version__


def _noise(text: str) -> NoiseModel:
    from .theory import NoiseModel

    try:
        parts = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"--noise must be three numbers B2,SR2,SQ2, got {text!r}") from None
    if len(parts) != 3:
        raise ValueError(f"--noise must be three numbers B2,SR2,SQ2, got {text!r}")
    return NoiseModel(parts[0], parts[1], parts[2])


class _Steps:
    """Whether the work shows progress (a bar on a terminal's stderr for work past ~2 s; never
    with --quiet): the analysis draws it; step texts are for the --debug trace."""

    def __init__(self, quiet: bool = False) -> None:
        from ._progress import terminal

        from ._progress import DELAY

        self.on: bool | float = DELAY if terminal(quiet) else False
        self.t0 = time.perf_counter()

    def __call__(self, text: str) -> None:
        pass


def _figures(analysis: Analysis, out: str, comparison: EstimatorComparison | None, force: bool) -> dict[str, str]:
    try:
        import matplotlib

        matplotlib.use("Agg")
    except ImportError:
        raise RuntimeError("figures need matplotlib: pip install 'rbrlg[plot]'") from None
    from .plot import save_analysis_figures

    return save_analysis_figures(analysis, out, comparison=comparison, force=force)


def _check_out_dir(out: str, force: bool) -> None:
    """Refuse, before any work, an output folder holding files rbrlg did not write."""
    from ._files import OutputDir
    from .plot import FIGURE_NAMES
    from .report import REPORT_NAMES

    OutputDir(out, force=force).check([*REPORT_NAMES, *(f"{n}.png" for n in FIGURE_NAMES)])


def _comparison(analysis: Analysis, tau: FloatArray) -> EstimatorComparison | None:
    """The estimator comparison at the analysis's noise for one measurement of up to 160
    samples; None without a resolved noise model."""
    from .theory import compare_estimators

    noise = analysis.noise
    if noise is None or not (noise.sigma_r2 > 0 or noise.sigma_q2 > 0):
        return None
    n = int(min(analysis.n, 160))
    return compare_estimators(n, tau[:n], noise, period=analysis.period)


def cmd_demo(args: argparse.Namespace) -> int:
    from ._validate import as_count
    from .analysis import analyze
    from .report import format_analysis, write_report
    from .simulate import PAPER_OMEGA0, PAPER_TABLE1, simulate_rate_table
    from .theory import NoiseModel

    as_count(args.n, "--n")
    _check_out_dir(args.out, args.force)
    step = _Steps(quiet=args.quiet)
    step(f"simulating {args.n} mark passes of the rate-table instrument (seed {args.seed})")
    rec = simulate_rate_table(args.n, bias_corr_time=1.0, seed=args.seed)
    paper = PAPER_TABLE1[1, 1]
    truth = NoiseModel(paper.b2, paper.sigma_r2, rec.latch_error_variance)
    step("analysing")
    result = analyze(rec.dtheta, rec.tau, truth=truth, progress=step.on)
    comparison = _comparison(result, rec.tau)
    step(f"writing figures and the report to {args.out}")
    try:
        figs = _figures(result, args.out, comparison, args.force)
        no_figures = None
    except RuntimeError as e:  # no matplotlib: the tables and the report all the same
        figs, no_figures = {}, str(e)
    paths = write_report(result, args.out, figures=figs, title="rbrlg demo: a simulated record like the paper's",
                         omega0=PAPER_OMEGA0, extra={"seed": args.seed, "simulation": "rate-table instrument, "
                                                     "Table 1 No. 1 exp. 1 noise, bias correlation time 1 h"},
                         force=args.force, comparison=comparison)
    # everything is computed and written: only now is anything printed
    table = [] if comparison is None else [
        "", f"Estimators for one measurement of {comparison.n} samples at the fitted noise (B² left out):",
        str(comparison)]
    _print(format_analysis(result, omega0=PAPER_OMEGA0), *table, "", f"report: {paths['html']}",
           f"numbers: {paths['json']}", "figures: " + (", ".join(figs.values()) if figs else f"none ({no_figures})"))
    return 0


def _json_object(path: str, what: str) -> dict[str, Any]:
    """The JSON object in ``path``, or a ValueError naming the file and what is wrong: not
    readable, not JSON, nested too deeply, not an object."""
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except OSError as e:
        raise ValueError(f"{path}: {e.strerror or e}") from None
    except RecursionError:
        raise ValueError(f"{path}: the JSON is nested too deeply to be {what}") from None
    except ValueError as e:
        raise ValueError(f"{path}: not JSON ({e}); {what} is needed") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a JSON {type(data).__name__}, not {what} (a JSON object)")
    return data


def _noise_option(text: str | None) -> NoiseModel | None:
    """--noise: a report.json (its "noise") or three numbers B2,SR2,SQ2."""
    from .theory import NoiseModel

    if text is None:
        return None
    if os.path.exists(text) or text.lower().endswith(".json"):
        report = _json_object(text, "a report.json with a noise model")
        try:
            n = report["noise"]
            if not isinstance(n, dict):
                raise ValueError(f'its "noise" is {json.dumps(n)[:40]}, not a noise model (the record\'s noise '
                                 "was not fitted: use a report of a longer record)")
            stderr = n.get("stderr")
            return NoiseModel(n["b2"], n["sigma_r2"], n["sigma_q2"],
                              stderr=None if stderr is None else (stderr["b2"], stderr["sigma_r2"], stderr["sigma_q2"]))
        except (OSError, ValueError, KeyError, TypeError) as e:
            detail = f"no noise model in it ({e})" if not isinstance(e, OSError) else (e.strerror or str(e))
            raise ValueError(f"--noise {text}: {detail}") from None
    return _noise(text)


def _record_files(paths: Iterable[str]) -> list[str]:
    """The record files of the arguments: files as given, folders expanded to their
    .csv/.npy/.npz files (sorted)."""
    out: list[str] = []
    for p in paths:
        if os.path.isdir(p):
            out += sorted(os.path.join(p, f) for f in os.listdir(p)
                          if os.path.splitext(f)[1].lower() in (".csv", ".npy", ".npz")
                          and os.path.isfile(os.path.join(p, f)))
        else:
            out.append(p)
    return out


def _report_extra(path: str, rec: Record) -> dict[str, Any]:
    """What report.json says about the input: version, file and its sha256, units, date."""
    import datetime
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return {"version": _version(), "input": {"path": os.path.abspath(path), "sha256": h.hexdigest()},
            "units": {"angle": "deg", "time": "h", "rate": "deg/h", "file_angle": rec.angle_unit,
                      "file_time": rec.time_unit, "file_units_from": rec.units_from},
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}


def _analyze_one(path: str, args: argparse.Namespace, noise: NoiseModel | None, step: _Steps
                 ) -> tuple[Record, Analysis]:
    import dataclasses

    from .analysis import analyze
    from .io import load_record

    rec = load_record(path, angle_unit=args.angle_unit, time_unit=args.time_unit, scale_factor=args.scale_factor)
    step(f"loaded {rec.n} samples from {path}")
    calibration = None
    if getattr(args, "calibration", None):
        from .calibration import Calibration

        calibration = Calibration.load(args.calibration)
    result = analyze(rec, period=args.period, m_curve=args.m, noise=noise, repair=args.repair,
                     progress=step.on, calibration=calibration, temperature=getattr(args, "temperature", None),
                     temperature_rate=getattr(args, "temperature_rate", None))
    result = dataclasses.replace(result, warnings=tuple(rec.warnings) + tuple(result.warnings),
                                 extra=_report_extra(path, rec))
    return rec, result


def _write_outputs(result: Analysis, rec: Record, out: str, title: str, force: bool) -> dict[str, str]:
    from .report import write_report

    comparison = _comparison(result, np.asarray(rec.tau))
    figs = _figures(result, out, comparison, force)
    return write_report(result, out, figures=figs, title=title, force=force, comparison=comparison)


def cmd_analyze(args: argparse.Namespace) -> int:
    from .report import format_analysis

    noise = _noise_option(args.noise)
    if len(args.files) == 1 and (args.log or _is_rate_log(args.files[0])):
        return _analyze_log(args.files[0], args)
    files = _record_files(args.files)
    if not files:
        raise ValueError(f"no record files (.csv, .npy, .npz) in {', '.join(args.files)}")
    if len(files) > 1 or os.path.isdir(args.files[0]):
        return _analyze_batch(files, args, noise)
    if args.out:
        _check_out_dir(args.out, args.force)
    step = _Steps(quiet=args.json or args.quiet)
    rec, result = _analyze_one(files[0], args, noise, step)
    text = json.dumps(result.to_dict()) if args.json else format_analysis(result)
    lines = [text]
    if args.out:
        paths = _write_outputs(result, rec, args.out, f"rbrlg report: {files[0]}", args.force)
        if not args.json:
            lines += ["", f"report: {paths['html']}"]
    _print(*lines)
    for w in rec.warnings:
        print(f"rbrlg: warning: {w}", file=sys.stderr)
    return 0


def _is_rate_log(path: str) -> bool:
    """A CSV/TSV whose header names no record columns (tau,dtheta or t,theta) but a time
    column or several columns: a rate log."""
    from .io.logs import _time_column
    from .io.records import split_fields
    from .io.text import TextError, read_head
    from .units import split_header

    if path.lower().endswith((".bag", ".db3", ".mcap")) or os.path.isfile(os.path.join(path, "metadata.yaml")):
        return True  # a ROS bag
    if not path.lower().endswith((".csv", ".tsv", ".txt")):
        return False
    try:
        with open(path, "rb") as f:
            head = read_head(path, f, split_fields)
    except (OSError, TextError):
        return False
    names = [split_header(h)[0] for h in head.header]
    if {"tau", "dtheta"} <= set(names) or {"t", "theta"} <= set(names):
        return False
    try:
        return any(_time_column(n, u)[0] for n, u in (split_header(h) for h in head.header))
    except ValueError:
        return True


def _analyze_log(path: str, args: argparse.Namespace) -> int:
    from .io.logs import load_log
    from .log_analysis import analyze_log

    if args.noise is not None or args.repair or args.calibration is not None:
        raise ValueError("--noise, --repair and --calibration are for RBRLG records (tau,dtheta); a rate log takes "
                         "--outliers, --drift")
    if args.out:
        from ._files import OutputDir

        OutputDir(args.out, force=args.force).check(["report.json", "report.txt", "allan.png"])
    columns = None if args.columns is None else [c for c in args.columns.split(",") if c.strip()]
    if args.columns is not None and not columns:
        raise ValueError("--columns: name at least one axis")
    log = load_log(path, rate=args.rate, columns=columns, unit=args.unit,
                   kind="increment" if args.increments else "rate", topic=args.topic)
    result = analyze_log(log, outliers=args.outliers, drift=args.drift)
    report = result.to_report()
    report["file"] = path
    text = json.dumps(report, allow_nan=False) if args.json else str(result)
    lines = [text]
    if args.out:
        from ._files import OutputDir

        out = OutputDir(args.out, force=args.force)
        out.write("report.json", json.dumps(report, indent=1, allow_nan=False).encode())
        out.write("report.txt", (str(result) + "\n").encode())
        try:
            from .plot import log_deviations

            fig = log_deviations(result)
            import io as _io

            buf = _io.BytesIO()
            fig.savefig(buf, format="png", dpi=110)
            out.write("allan.png", buf.getvalue())
        except ImportError:
            pass
        if not args.json:
            lines += ["", f"report: {os.path.join(args.out, 'report.json')}"]
    if args.kalibr:
        from ._files import check_new_file, write_atomic

        check_new_file(args.kalibr, args.force)
        write_atomic(args.kalibr, _kalibr_yaml(result, args.rate or log.rate).encode())
        if not args.json:
            lines.append(f"kalibr: {args.kalibr}")
    _print(*lines)
    for w in result.warnings:
        print(f"rbrlg: warning: {w}", file=sys.stderr)
    return 0


def _kalibr_yaml(result: Any, rate: float) -> str:
    """A Kalibr imu.yaml gyroscope block: the largest axis's N and K (an unresolved K by its
    95 % upper limit, said in a comment): one number per sensor is what Kalibr takes."""
    from .units import allan_coefficients

    lines = ["# rbrlg: gyroscope noise of the log's axes, the largest of each (Kalibr takes one per sensor)"]
    values = {}
    for key, term, unit in (("gyroscope_noise_density", "N", "rad/s/sqrt(Hz)"),
                            ("gyroscope_random_walk", "K", "rad/s^2/sqrt(Hz)")):
        best, note = None, ""
        for a in result.axes:
            fit = result[a].noise
            c = allan_coefficients(fit, rate_unit=fit.rate_unit, time_unit=fit.time_unit, to={term: unit})[term]
            v, upper = c["value"], c["upper"]
            if v is None and upper is not None:
                v, note = upper, f"  # {term} not resolved on some axis: its 95 % upper limit"
            if v is not None and (best is None or v > best):
                best = v
        values[key] = (best, note)
    for key, (v, note) in values.items():
        lines.append(f"{key}: {'null' if v is None else repr(float(v))}{note}")
    lines.append(f"update_rate: {rate!r}")
    return "\n".join(lines) + "\n"


SUMMARY_COLUMNS = ("file", "status", "n", "T_h", "mean_rate", "ma_rate", "ma_m", "best", "best_rate", "best_U",
                   "warnings")


def _summary_row(path: str, result: Analysis | None = None, error: str | None = None) -> dict[str, Any]:
    if error is not None:
        return {"file": path, "status": f"error: {error}", **{k: None for k in SUMMARY_COLUMNS[2:]}}
    assert result is not None
    names = [e.name for e in result.estimates]
    best = next((n for n in ("BLUE", "moving average, noise-aware m", "moving average") if n in names), names[0])
    b = result.estimate(best)
    ma = result.estimate("moving average")
    return {"file": path, "status": "ok" if result.repair is None else "ok (repaired)", "n": result.n,
            "T_h": result.T, "mean_rate": result.estimate("mean").rate, "ma_rate": ma.rate, "ma_m": ma.m,
            "best": best, "best_rate": b.rate, "best_U": b.U, "warnings": len(result.warnings)}


def _first_reason(message: str) -> str:
    """A message's first line, and when it only announces a list (ends with ':'), the list's
    first item too: a glitch's row is the reason, not the header above it."""
    lines = [line.strip() for line in message.splitlines() if line.strip()]
    if not lines:
        return message
    first = lines[0]
    if first.endswith(":") and len(lines) > 1:
        detail = next((line for line in lines[1:] if "row" in line or "line" in line), lines[1])
        first = f"{first} {detail}"
    return first


def _analyze_batch(files: list[str], args: argparse.Namespace, noise: NoiseModel | None) -> int:
    """One row per record; a file that fails is reported and the rest go on. Exit 1 if any
    failed."""
    import csv
    import io

    from ._files import OutputDir

    out = OutputDir(args.out, force=args.force) if args.out else None
    if out is not None:
        out.check(["summary.json", "summary.csv"])
    from ._progress import Progress, terminal

    step = _Steps(quiet=True)  # one bar over the files, none per file
    rows = []
    used = set()
    bar = Progress(len(files), "analyze", terminal(args.quiet or args.json), unit="file")
    for path in files:
        bar.advance(0)
        try:
            rec, result = _analyze_one(path, args, noise, step)
            if out is not None:
                stem, ext = os.path.splitext(os.path.basename(path))
                while stem in used:  # a.csv and a.npz, or the same name in two folders
                    stem += "_" + (ext[1:] or "x")
                used.add(stem)
                sub = os.path.join(out.path, stem)
                _check_out_dir(sub, args.force)
                _write_outputs(result, rec, sub, f"rbrlg report: {path}", args.force)
            rows.append(_summary_row(path, result))
        except KeyboardInterrupt:
            raise
        except Exception as e:  # reported in its row; the other files go on
            if args.debug:
                raise
            rows.append(_summary_row(path, error=_first_reason(_message(e))))
        bar.advance(1)
    bar.close()
    if out is not None:
        out.write("summary.json", json.dumps(rows, indent=2).encode("utf-8"))
        text = io.StringIO(newline="")
        w = csv.DictWriter(text, fieldnames=SUMMARY_COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
        out.write("summary.csv", text.getvalue().encode("utf-8"))
    if args.json:
        _print(json.dumps(rows))
    else:
        width = max(len(os.path.basename(r["file"])) for r in rows)
        lines = [f"{'file':<{width}}  {'n':>7}  {'T (h)':>8}  {'mean (°/h)':>12}  {'MA (°/h)':>12}  {'m':>4}  "
                 f"{'best estimate ± U (°/h)':<34}  status"]
        for r in rows:
            name = os.path.basename(r["file"])
            if r["n"] is None:
                lines.append(f"{name:<{width}}  {'':>7}  {'':>8}  {'':>12}  {'':>12}  {'':>4}  {'':<34}  {r['status']}")
                continue
            best = f"{r['best_rate']:.6f}" + ("" if r["best_U"] is None else f" ± {r['best_U']:.2g}") + f" ({r['best']})"
            lines.append(f"{name:<{width}}  {r['n']:>7}  {r['T_h']:>8.4g}  {r['mean_rate']:>12.6f}  "
                         f"{r['ma_rate']:>12.6f}  {r['ma_m']:>4}  {best:<34}  {r['status']}"
                         + (f", {r['warnings']} note(s)" if r["warnings"] else ""))
        _print(*lines)
    return 1 if any(r["n"] is None for r in rows) else 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from ._files import check_new_file
    from ._validate import as_count
    from .io import save_record
    from .simulate import PAPER_OMEGA0, PAPER_TABLE1, simulate, simulate_rate_table

    n = as_count(args.n, "--n")
    if os.path.splitext(args.out)[1].lower() not in (".csv", ".npy", ".npz", ".txt"):
        raise ValueError(f"--out {args.out}: the file must end in .csv, .npy or .npz")
    check_new_file(args.out, args.force)
    noise = PAPER_TABLE1[1, 1] if args.noise is None else _noise(args.noise)
    if args.model == "rate-table":
        rec = simulate_rate_table(n, noise=noise, bias_corr_time=args.bias_corr_time, seed=args.seed)
        tau, dtheta = rec.tau, rec.dtheta
    else:
        from ._validate import check_alloc

        check_alloc("--n", n)
        tau = np.resize(convert(np.array([2.4, 2.55, 2.4, 2.55]), "s", "h"), n)
        dtheta = simulate(n, tau=tau, omega0=PAPER_OMEGA0, noise=noise, seed=args.seed,
                          bias_corr_time=args.bias_corr_time)
    save_record(args.out, dtheta=dtheta, tau=tau, angle_unit=args.angle_unit, time_unit=args.time_unit)
    _print(f"wrote {n} samples to {args.out} (tau in {args.time_unit}, dtheta in {args.angle_unit})")
    return 0


def _curve_from(d: dict[str, Any]) -> VarianceCurve:
    from .noise import VarianceCurve

    def arr(k: str, t: Any = float) -> Any:
        return np.asarray(d[k], dtype=t)

    return VarianceCurve(n=arr("n", np.int64), T=arr("T"), variance=arr("variance"), segments=arr("segments", np.int64),
                         method=d.get("method", "mean"), m=None if d.get("m") is None else arr("m", np.int64),
                         design_a=arr("design_a"), design_b=arr("design_b"), record_length=int(d.get("record_length", 0)))


def _model_from(d: dict[str, Any] | None) -> NoiseModel | None:
    from .theory import NoiseModel

    if d is None:
        return None
    se = d.get("stderr")
    return NoiseModel(d["b2"], d["sigma_r2"], d["sigma_q2"],
                      stderr=None if se is None else (se["b2"], se["sigma_r2"], se["sigma_q2"]))


def cmd_plot(args: argparse.Namespace) -> int:
    """Redraw the record's figures from report.json alone."""
    from ._files import OutputDir
    from .stability import AllanNoise

    report = _json_object(args.report, "a report.json of rbrlg analyze")
    curves = report.get("curves") or {}
    allan_part = report.get("allan")
    if not isinstance(curves, dict) or not (allan_part is None or isinstance(allan_part, dict)):
        raise ValueError(f"{args.report}: not a report.json of rbrlg analyze (its curves or allan part is damaged)")
    out = OutputDir(args.out or os.path.dirname(os.path.abspath(args.report)), force=args.force)
    out.check(["fig4_std_vs_time.png", "allan.png"])
    try:
        import io

        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise RuntimeError("figures need matplotlib: pip install 'rbrlg[plot]'") from None
    from . import plot

    figs = {}
    try:
        if curves.get("mean") and curves.get("moving_average"):
            figs["fig4_std_vs_time"] = plot.fig4_std_vs_time(
                _curve_from(curves["mean"]), _curve_from(curves["moving_average"]),
                mean_fit=_model_from(report.get("table1")), ma_fit=_model_from(report.get("table2")),
                exact_fit=_model_from(report.get("exact_fit_ma")), time_unit="s", time_scale=H_TO_S)
        if allan_part and allan_part.get("taus"):
            fit = None
            if "resolved" in allan_part:
                cov = allan_part.get("covariance")
                fit = AllanNoise(allan_part["Q"], allan_part["N"], allan_part["B"], allan_part["K"], allan_part["R"],
                                 stderr=tuple(allan_part["stderr"]), upper=tuple(allan_part["upper"]),
                                 resolved=tuple(allan_part["resolved"]),
                                 covariance=None if cov is None else np.array(cov, dtype=float))
            figs["allan"] = plot.allan(allan_part["taus"], allan_part["dev"], fit, lo=allan_part.get("lo"),
                                       hi=allan_part.get("hi"), time_unit="s", time_scale=H_TO_S)
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{args.report}: incomplete report ({_message(e)})") from None
    if not figs:
        raise ValueError(f"{args.report}: holds no curves or Allan deviation to draw (the record was too short)")
    paths = []
    for name, fig in figs.items():
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=120)
        plt.close(fig)
        paths.append(out.write(f"{name}.png", buf.getvalue()))
    _print(*(f"wrote {p}" for p in paths))
    return 0


def cmd_choose_m(args: argparse.Namespace) -> int:
    from ._validate import as_count
    from .theory import compare_estimators, ma_variance_ratios, optimal_m

    n = as_count(args.n, "N")
    if not (np.isfinite(args.tau) and args.tau > 0):
        raise ValueError(f"--tau must be finite and > 0 (s), got {args.tau} s")
    noise = _noise(args.noise) if args.noise else None
    # everything is computed before anything is printed
    paper = optimal_m(n, rule="paper")
    exact = optimal_m(n, period=args.period)
    lines = [f"N = {n}, period {args.period}",
             f"  paper's rule net[(N+1)/3]:       m = {paper}   σQ'/σQ = {ma_variance_ratios(n, paper)[1]:.4f}",
             f"  exact optimum of eq 14:          m = {exact}   σQ'/σQ = {ma_variance_ratios(n, exact)[1]:.4f}"]
    if noise is not None:
        tau = convert(args.tau, "s", "h")
        best = optimal_m(n, period=args.period, noise=noise, tau=tau)
        small = min(best, n + 1 - best)  # m and N+1-m are the same estimator
        lines += [f"  least total variance (noise):    m = {small} (windows of {n + 1 - small})", "",
                  str(compare_estimators(n, tau, noise, period=args.period))]
    _print(*lines)
    return 0


def _print(*lines: str) -> None:
    sys.stdout.write("\n".join(lines) + "\n")
    sys.stdout.flush()


def _floats(text: str, option: str) -> FloatArray:
    items = text.split(",")
    if len(items) > 1 and any(not v.strip() for v in items):
        raise ValueError(f"{option}: an empty item in {text!r} (a doubled or trailing comma?)")
    try:
        values = [float(v) for v in items if v.strip()]
    except ValueError:
        raise ValueError(f"{option} must be comma-separated numbers, got {text!r}") from None
    if not values:
        raise ValueError(f"{option} must hold at least one number, got {text!r}")
    return np.array(values)


def _duration(hours: float) -> str:
    s = convert(hours, "h", "s")
    return (f"{s:.1f} s" if s < 120 else f"{convert(s, 's', 'min'):.1f} min" if s < 7200
            else f"{hours:.2f} h")


def cmd_plan(args: argparse.Namespace) -> int:
    from .plan import plan

    noise = _noise_option(args.noise)
    if noise is None:
        raise ValueError("--noise is required (B2,SR2,SQ2 or a report.json)")
    tau = convert(_floats(args.tau, "--tau"), "s", "h")
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    if args.figure is not None:
        from ._files import check_new_file

        check_new_file(args.figure, args.force)
    p = plan(args.target, noise=noise, tau=tau, methods=methods, period=args.period, include_b2=not args.no_b2,
             n=args.n)
    if args.json:
        rows = [{"method": r.method, "n": r.n, "T_s": None if r.T is None else convert(r.T, "h", "s"), "std": r.std, "m": r.m,
                 "floor": r.floor} for r in p.rows]
        _print(json.dumps({"target_std": p.target_std, "include_b2": p.include_b2, "rows": rows}, indent=1))
    else:
        head = f"target std {args.target:g} deg/h" if args.target is not None else f"std at n = {args.n}"
        lines = [head + ("" if p.include_b2 else " (B² left out)"),
                 f"{'estimator':<22} {'n':>9} {'time':>10} {'std (deg/h)':>12} {'m':>6}"]
        for r in p.rows:
            if r.n is None or r.T is None or r.std is None:
                lines.append(f"{r.method:<22} {'-':>9} {'-':>10} {'-':>12} {'':>6}  {r.floor}")
            else:
                lines.append(f"{r.method:<22} {r.n:>9} {_duration(r.T):>10} {r.std:>12.4g} "
                             f"{'' if r.m is None else r.m:>6}")
        _print("\n".join(lines))
    if args.figure is not None:
        import io as _io

        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from ._files import write_atomic
        from .plot import plan as plan_figure

        fig = plan_figure(p, tau=tau)
        buf = _io.BytesIO()
        fig.savefig(buf, format="png", dpi=120)
        plt.close(fig)
        write_atomic(args.figure, buf.getvalue())
        _print(f"wrote {args.figure}")
    return 0


def cmd_north(args: argparse.Namespace) -> int:
    from .io import load_record
    from .north import north_from_records, north_finding

    positions = _floats(args.positions, "--positions")
    if positions.size != len(args.files):
        raise ValueError(f"--positions: {positions.size} angles for {len(args.files)} files")
    noise = _noise_option(args.noise)
    records = [load_record(f, angle_unit=args.angle_unit, time_unit=args.time_unit) for f in args.files]
    import warnings as _warnings

    with _warnings.catch_warnings(record=True) as caught:
        _warnings.simplefilter("always")
        if noise is not None:
            fix = north_from_records([(r.dtheta, r.tau) for r in records], positions, latitude=args.latitude,
                                     method=args.method, noise=noise, tilt=args.tilt)
        else:
            # the gyro's own noise, pooled over its records (REML on each, from 3 samples up);
            # records that show none leave equal weights with the covariance scaled by the
            # residuals (needs 3 positions or more)
            try:
                fix = north_from_records([(r.dtheta, r.tau) for r in records], positions, latitude=args.latitude,
                                         method=args.method, tilt=args.tilt)
            except ValueError as e:
                if positions.size < 3:
                    raise ValueError(f"{e}; and 2 positions leave no residuals to scale by: pass --noise") from None
                print(f"rbrlg: note: {e}: equal weights, the std from the residuals", file=sys.stderr)
                from .north import _record_rate

                rates = [_record_rate(args.method, r.dtheta, r.tau) for r in records]
                fix = north_finding(rates, positions, latitude=args.latitude, tilt=args.tilt)
    if args.json:
        finite = math.isfinite(fix.azimuth_dof)
        _print(json.dumps({"azimuth": fix.azimuth, "azimuth_std": fix.azimuth_std,
                           "azimuth_dof": fix.azimuth_dof if finite else None,
                           "azimuth_U95": fix.azimuth_U(0.95) if math.isfinite(fix.azimuth_std) else None,
                           "bias": fix.bias,
                           "bias_std": fix.bias_std, "residuals": fix.residuals.tolist(), "chi2": fix.chi2,
                           "dof": fix.dof, "p_value": fix.p_value, "mirror": fix.mirror,
                           "warnings": list(fix.warnings)}, indent=1))
    else:
        _print(fix.text(args.azimuth_unit))
    for w in caught:
        if str(w.message) not in fix.warnings:
            print(f"rbrlg: warning: {w.message}", file=sys.stderr)
    return 0


def cmd_watch(args: argparse.Namespace) -> int:
    import tempfile

    from .io import RecordError, load_record
    from .online import OnlineRate

    import stat

    from .io.text import MAX_LINE

    noise = _noise_option(args.noise)
    if args.target is not None and noise is None:
        raise ValueError("--target needs --noise (the std comes from the noise model)")
    if not (math.isfinite(args.interval) and 0 < args.interval <= 3600):
        raise ValueError(f"--interval must be a time in (0, 3600] s, got {args.interval}")
    if args.timeout is not None and not (math.isfinite(args.timeout) and args.timeout >= 0):
        raise ValueError(f"--timeout must be a finite time >= 0 s, got {args.timeout}")
    live = OnlineRate(args.method, m=args.m, noise=noise)
    seen, idle = 0, 0.0
    suffix = os.path.splitext(args.file)[1] or ".csv"
    binary = suffix.lower() in (".npy", ".npz")
    with tempfile.TemporaryDirectory(prefix="rbrlg-watch-") as scratch:
        copy = os.path.join(scratch, "record" + suffix)
        while True:
            try:
                info = os.stat(args.file)
                if not stat.S_ISREG(info.st_mode):
                    raise ValueError(f"{args.file}: not a regular file (a device, pipe or folder); watch follows a "
                                     "record file as it grows")
                with open(args.file, "rb") as f:
                    data = f.read()
            except FileNotFoundError:
                data = b""
            # a last line still being written waits; a binary record is read whole
            complete = data if binary else data[: data.rfind(b"\n") + 1]
            if not binary and len(data) - len(complete) > MAX_LINE:
                lineno = complete.count(b"\n") + 1
                raise ValueError(f"{args.file}: line {lineno} is longer than {MAX_LINE} bytes without a newline; "
                                 "not a CSV record (a binary file?)")
            grown = False
            if len(complete) > seen:
                seen = len(complete)
                with open(copy, "wb") as f:
                    f.write(complete)
                try:
                    rec = load_record(copy, angle_unit=args.angle_unit, time_unit=args.time_unit)
                except RecordError as e:
                    message = str(e).replace(copy, args.file)
                    waiting = "at least" in message or "is empty" in message or (binary and "truncated" in message)
                    if not waiting:
                        raise RecordError(message) from None
                    rec = None  # too short (or, binary, still being written) yet: wait
                if rec is not None and rec.n > live.n:
                    live.update(rec.dtheta[live.n:], rec.tau[live.n:])
                    grown, tau = True, rec.tau
            if grown:
                idle = 0.0
                rate = live.rate
                line = f"n {live.n:>8}  rate {'-' if rate is None else f'{rate:.6f}'} deg/h"
                if noise is not None and rate is not None:
                    std = live.std
                    line += f"  std {std:.3g}"
                    if args.target is not None:
                        if std <= args.target:
                            _print(line + "  target reached")
                            return 0
                        line += f"  left {_time_left(live, noise, args.target, tau)}"
                _print(line)
            else:
                idle += args.interval
                if args.timeout is not None and idle >= args.timeout:
                    _print(f"no new data for {args.timeout:g} s: stopped at n = {live.n}")
                    return 0
            time.sleep(args.interval)


def _time_left(live: OnlineRate, noise: NoiseModel, target: float, tau: FloatArray) -> str:
    """Measuring time still needed: the plan's least n for this method, minus n."""
    from .plan import plan

    pattern = np.asarray(tau[-4:])
    row = plan(target, noise=noise, tau=pattern, methods=[live.method]).rows[0]
    if row.n is None:
        return row.floor or "unreachable"
    return _duration(max(0, row.n - live.n) * float(pattern.mean()))


def _message(e: BaseException) -> str:
    """One line naming what went wrong, never empty."""
    text = str(e).strip()
    if isinstance(e, MemoryError):
        return text or "not enough memory for this request (MemoryError)"
    if isinstance(e, OSError) and e.filename is not None and e.strerror:
        return f"{e.filename}: {e.strerror}"
    return text or type(e).__name__


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from .calibration.commands import cmd_calibrate

    return cmd_calibrate(args)


def _cmd_campaign(args: argparse.Namespace) -> int:
    from .campaign.commands import cmd_campaign

    return cmd_campaign(args)


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    handler = {"demo": cmd_demo, "analyze": cmd_analyze, "simulate": cmd_simulate, "choose-m": cmd_choose_m,
               "plot": cmd_plot, "plan": cmd_plan, "north": cmd_north, "watch": cmd_watch,
               "calibrate": _cmd_calibrate, "campaign": _cmd_campaign}[args.command]
    try:
        return handler(args)
    except KeyboardInterrupt:
        print("rbrlg: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (e.g. `rbrlg analyze x | head`): exit quietly
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 1
    except Exception as e:  # one clear line; --debug shows the traceback
        if args.debug:
            raise
        print(f"rbrlg: error: {_message(e)}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
