"""The ``rbrlg`` command: ``demo``, ``analyze``, ``simulate`` and ``choose-m``."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

EPILOG = """\
examples:
  rbrlg demo --out rbrlg-demo            simulate the paper's record, analyse it, write a report
  rbrlg analyze record.csv --angle-unit arcsec --time-unit s
  rbrlg analyze record.npz --json > result.json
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
  1    the command could not be carried out (bad data or values, a file problem, too
       large a request); one line on stderr says why, nothing else is printed
  2    usage error (unknown option, missing or malformed argument)
  130  interrupted (Ctrl-C)"""


ANGLE_CHOICES = ["deg", "arcsec", "rad", "mrad", "urad", "pulse"]
TIME_CHOICES = ["s", "ms", "min", "h"]


def _parser():
    p = argparse.ArgumentParser(
        prog="rbrlg",
        description="Static angular rate and noise of a rate-biased ring laser gyro record "
        "(Zhan et al. 2009, moving average, and better estimators).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"rbrlg {_version()}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show the full traceback on errors")
    p.add_argument("--debug", action="store_true", default=False, help="show the full traceback on errors")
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
    a.add_argument("file", metavar="FILE", help="record: .csv (tau,dtheta or t,theta), .npy or .npz")
    a.add_argument("--out", metavar="DIR", help="also write figures and a report to DIR")
    a.add_argument("--force", action="store_true", help="replace files in DIR that rbrlg did not write")
    a.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    a.add_argument("--angle-unit", choices=ANGLE_CHOICES, default=None,
                   help="unit of dtheta (default: the file's, else deg); one that contradicts the file is an error")
    a.add_argument("--time-unit", choices=TIME_CHOICES, default=None,
                   help="unit of tau (default: the file's, else s)")
    a.add_argument("--scale-factor", type=float, default=None, metavar="ARCSEC",
                   help="arcsec per pulse, for --angle-unit pulse")
    a.add_argument("--period", type=int, default=4, help="samples per bias period (default 4)")
    a.add_argument("--m", type=int, default=13, help="windows of the moving average of Table 2 (default 13)")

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

    c = sub.add_parser("choose-m", parents=[common], help="the number of moving-average windows for N samples",
                       description="The paper's rule, the exact optimum of eq 14 and, with --noise, the m of least "
                       "total variance, with the comparison of all estimators.")
    c.add_argument("n", type=int, metavar="N", help="samples in the record")
    c.add_argument("--period", type=int, default=1, help="keep windows of whole periods (the paper: 4)")
    c.add_argument("--noise", default=None, metavar="B2,SR2,SQ2", help="B², σR², σQ² ((deg/h)², T in h)")
    c.add_argument("--tau", type=float, default=2.4, help="interval time, s (default 2.4)")
    return p


def _version():
    from . import __version__

    return __version__


def _noise(text):
    from .theory import NoiseModel

    try:
        parts = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"--noise must be three numbers B2,SR2,SQ2, got {text!r}") from None
    if len(parts) != 3:
        raise ValueError(f"--noise must be three numbers B2,SR2,SQ2, got {text!r}")
    return NoiseModel(*parts)


class _Steps:
    """Progress lines on a terminal's stderr."""

    def __init__(self, quiet=False):
        self.on = sys.stderr.isatty() and not quiet
        self.t0 = time.perf_counter()

    def __call__(self, text):
        if self.on:
            print(f"[{time.perf_counter() - self.t0:5.1f} s] {text}", file=sys.stderr, flush=True)


def _figures(analysis, out, comparison, force):
    try:
        import matplotlib

        matplotlib.use("Agg")
    except ImportError:
        raise RuntimeError("figures need matplotlib: pip install 'rbrlg[plot]'") from None
    from .plot import save_analysis_figures

    return save_analysis_figures(analysis, out, comparison=comparison, force=force)


def _check_out_dir(out, force):
    """Refuse, before any work, an output folder holding files rbrlg did not write."""
    from ._files import OutputDir
    from .plot import FIGURE_NAMES
    from .report import REPORT_NAMES

    OutputDir(out, force=force).check([*REPORT_NAMES, *(f"{n}.png" for n in FIGURE_NAMES)])


def _comparison(analysis, tau):
    """The estimator comparison at the analysis's noise for one measurement of up to 160
    samples; None without a resolved noise model."""
    from .theory import compare_estimators

    noise = analysis.noise
    if noise is None or not (noise.sigma_r2 > 0 or noise.sigma_q2 > 0):
        return None
    n = int(min(analysis.n, 160))
    return compare_estimators(n, tau[:n], noise, period=analysis.period)


def cmd_demo(args):
    from ._validate import as_count
    from .analysis import analyze
    from .report import format_analysis, write_report
    from .simulate import PAPER_OMEGA0, PAPER_TABLE1, simulate_rate_table
    from .theory import NoiseModel

    as_count(args.n, "--n")
    _check_out_dir(args.out, args.force)
    step = _Steps()
    step(f"simulating {args.n} mark passes of the rate-table instrument (seed {args.seed})")
    rec = simulate_rate_table(args.n, bias_corr_time=1.0, seed=args.seed)
    paper = PAPER_TABLE1[1, 1]
    truth = NoiseModel(paper.b2, paper.sigma_r2, rec.latch_error_variance)
    step("analysing")
    result = analyze(rec.dtheta, rec.tau, truth=truth, progress=step.on)
    comparison = _comparison(result, rec.tau)
    step(f"writing figures and the report to {args.out}")
    figs = _figures(result, args.out, comparison, args.force)
    paths = write_report(result, args.out, figures=figs, title="rbrlg demo: a simulated record like the paper's",
                         omega0=PAPER_OMEGA0, extra={"seed": args.seed, "simulation": "rate-table instrument, "
                                                     "Table 1 No. 1 exp. 1 noise, bias correlation time 1 h"},
                         force=args.force)
    # everything is computed and written: only now is anything printed
    table = [] if comparison is None else [
        "", f"Estimators for one measurement of {comparison.n} samples at the fitted noise (B² left out):",
        str(comparison)]
    _print(format_analysis(result, omega0=PAPER_OMEGA0), *table, "", f"report: {paths['html']}",
           f"numbers: {paths['json']}", "figures: " + ", ".join(figs.values()))
    return 0


def cmd_analyze(args):
    from .analysis import analyze
    from .io import load_record
    from .report import format_analysis, write_report

    if args.out:
        _check_out_dir(args.out, args.force)
    step = _Steps(quiet=args.json)
    rec = load_record(args.file, angle_unit=args.angle_unit, time_unit=args.time_unit,
                      scale_factor=args.scale_factor)
    step(f"loaded {rec.n} samples from {args.file}")
    result = analyze(rec.dtheta, rec.tau, period=args.period, m_curve=args.m, progress=step.on)
    text = json.dumps(result.to_dict()) if args.json else format_analysis(result)
    lines = [text]
    if args.out:
        comparison = _comparison(result, np.asarray(rec.tau))
        figs = _figures(result, args.out, comparison, args.force)
        paths = write_report(result, args.out, figures=figs, title=f"rbrlg report: {args.file}", force=args.force)
        if not args.json:
            lines += ["", f"report: {paths['html']}"]
    _print(*lines)
    return 0


def cmd_simulate(args):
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
        tau = np.resize(np.array([2.4, 2.55, 2.4, 2.55]) / 3600, n)
        dtheta = simulate(n, tau=tau, omega0=PAPER_OMEGA0, noise=noise, seed=args.seed,
                          bias_corr_time=args.bias_corr_time)
    save_record(args.out, tau, dtheta, angle_unit=args.angle_unit, time_unit=args.time_unit)
    _print(f"wrote {n} samples to {args.out} (tau in {args.time_unit}, dtheta in {args.angle_unit})")
    return 0


def cmd_choose_m(args):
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
        tau = args.tau / 3600
        best = optimal_m(n, period=args.period, noise=noise, tau=tau)
        lines += [f"  least total variance (noise):    m = {best}", "",
                  str(compare_estimators(n, tau, noise, period=args.period))]
    _print(*lines)
    return 0


def _print(*lines):
    sys.stdout.write("\n".join(lines) + "\n")
    sys.stdout.flush()


def _message(e: BaseException) -> str:
    """One line naming what went wrong, never empty."""
    text = str(e).strip()
    if isinstance(e, MemoryError):
        return text or "not enough memory for this request (MemoryError)"
    if isinstance(e, OSError) and e.filename is not None and e.strerror:
        return f"{e.filename}: {e.strerror}"
    return text or type(e).__name__


def main(argv=None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    handler = {"demo": cmd_demo, "analyze": cmd_analyze, "simulate": cmd_simulate, "choose-m": cmd_choose_m}[args.command]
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
