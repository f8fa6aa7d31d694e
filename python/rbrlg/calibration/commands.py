"""``rbrlg calibrate scale-factor | temperature | repeatability``: each adds its part to a
calibration file (created when missing, the other parts kept), which ``rbrlg analyze
--calibration`` applies."""

from __future__ import annotations

import argparse
import json
import os
from typing import Any

import numpy as np

from .budget import Calibration

__all__ = ["add_parser", "cmd_calibrate"]


def add_parser(sub: Any, common: argparse.ArgumentParser, record_options: Any) -> None:
    """The ``calibrate`` command and its three subcommands, on ``sub``."""
    c = sub.add_parser("calibrate", parents=[common], help="calibrate a gyro: scale factor, temperature model, "
                       "turn-on repeatability (written to a calibration file)",
                       description="Each subcommand estimates one part of the calibration from records and writes "
                       "it into the calibration file (--calibration, default ./calibration.json), keeping the "
                       "parts already there. `rbrlg analyze FILE --calibration FILE --temperature T` applies it "
                       "and prints the corrected rate with its uncertainty budget.")
    cs = c.add_subparsers(dest="calibrate_command", metavar="PART", required=True)

    def shared(p: argparse.ArgumentParser) -> None:
        p.add_argument("--calibration", default="calibration.json", metavar="FILE",
                       help="the calibration file to write or update (default: ./calibration.json)")
        p.add_argument("--serial", default=None, help="the unit's serial number, stored in the file")
        p.add_argument("--json", action="store_true", help="print the part as JSON instead of text")
        p.add_argument("--period", type=int, default=4, help="samples per bias period (default 4)")
        record_options(p)

    sf = cs.add_parser("scale-factor", parents=[common], help="the scale factor from one record per table rate",
                       description="Fit output = k input + bias to the static rates of one record per table rate "
                       "(each with its own noise), with the nonlinearity and asymmetry (IEEE Std 647).")
    sf.add_argument("files", nargs="+", metavar="FILE", help="one record per table rate")
    sf.add_argument("--rates", nargs="+", type=float, required=True, metavar="RATE",
                    help="the table rates, in the records' rate unit (deg/h), one per FILE")
    sf.add_argument("--figure", default=None, metavar="PNG", help="also draw the residuals against the input rate")
    shared(sf)
    tm = cs.add_parser("temperature", parents=[common], help="the bias's temperature model from records at "
                       "several temperatures",
                       description="Fit the bias against temperature (a polynomial, its order by an F test unless "
                       "--order) to one static record per temperature.")
    tm.add_argument("files", nargs="+", metavar="FILE", help="one static record per temperature")
    tm.add_argument("--temperatures", nargs="+", type=float, required=True, metavar="T",
                    help="the temperature of each record (degC), one per FILE")
    tm.add_argument("--input-rate", type=float, default=0.0, metavar="RATE",
                    help="the known input rate of the records (e.g. the Earth rate on the axis), deg/h; "
                    "subtracted so that each rate is a bias (default 0)")
    tm.add_argument("--order", default="auto", help="polynomial order, or auto (default)")
    shared(tm)
    rp = cs.add_parser("repeatability", parents=[common], help="the bias's turn-on repeatability from runs",
                       description="Within-run and run-to-run standard deviations of the bias (one-way random "
                       "effects, ANOVA) from several turn-ons, each with several static records.")
    rp.add_argument("--run", action="append", nargs="+", required=True, metavar="FILE", dest="runs",
                    help="the records of one turn-on; repeat --run for each turn-on")
    rp.add_argument("--input-rate", type=float, default=0.0, metavar="RATE",
                    help="the known input rate of the records, deg/h (default 0)")
    shared(rp)


def _rates(files: list[str], args: argparse.Namespace) -> list[Any]:
    """Each record's BLUE on its own noise (RateEstimate), the file named on failure."""
    from ..analysis import own_noise_rate
    from ..io import load_record

    out = []
    for path in files:
        rec = load_record(path, angle_unit=args.angle_unit, time_unit=args.time_unit)
        try:
            out.append(own_noise_rate(rec.dtheta, rec.tau, args.period))
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None
    return out


def _update(path: str, serial: str | None, **part: Any) -> Calibration:
    cal = Calibration.load(path) if os.path.exists(path) else Calibration()
    if serial is not None:
        part["serial"] = serial
    cal = cal.replace(**part)
    cal.save(path)
    return cal


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Run one ``calibrate`` subcommand."""
    from ..cli import _print
    from .rate_table import scale_factor
    from .temperature import temperature_model
    from .turn_on import bias_repeatability

    kind = args.calibrate_command
    if kind == "scale-factor":
        if len(args.rates) != len(args.files):
            raise ValueError(f"--rates: {len(args.rates)} rates for {len(args.files)} files (one per file)")
        part: Any = scale_factor(_rates(args.files, args), np.array(args.rates), period=args.period)
        _update(args.calibration, args.serial, scale_factor=part)
        if args.figure:
            from ..plot import scale_factor_residuals

            fig = scale_factor_residuals(part)
            fig.savefig(args.figure, dpi=120)
    elif kind == "temperature":
        if len(args.temperatures) != len(args.files):
            raise ValueError(f"--temperatures: {len(args.temperatures)} temperatures for {len(args.files)} files "
                             "(one per file)")
        order: int | str = args.order
        if order != "auto":
            try:
                order = int(order)
            except ValueError:
                raise ValueError(f"--order must be an integer or auto, got {args.order!r}") from None
        est = _rates(args.files, args)
        part = temperature_model(np.array([e.rate for e in est]) - args.input_rate, np.array([e.std for e in est]),
                                 np.array(args.temperatures), order=order,
                                 bias_dof=np.array([np.inf if e.dof is None else e.dof for e in est]))
        _update(args.calibration, args.serial, temperature=part)
    else:
        runs = [[e.rate - args.input_rate for e in _rates(files, args)] for files in args.runs]
        part = bias_repeatability(runs)
        _update(args.calibration, args.serial, repeatability=part)
    _print(json.dumps(part.to_dict(), indent=1) if args.json else f"{part}\nwritten to {args.calibration}")
    return 0
