"""A simulated campaign (docs/theory.md, "Test campaigns"): record files and a manifest for
units of known truth (:class:`rbrlg.GyroModel`), some made to fail one limit, so that the
campaign's decisions are tested against what was built in."""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

__all__ = ["simulate_campaign", "SPEC"]

#: The limits of the simulated campaign's manifest.
SPEC = {"arw_max": "0.0003 deg/sqrt(h)", "sf_nonlinearity_max": "5 ppm", "bias_repeatability_max": "0.005 deg/h",
        "azimuth_std_max": "1 arcmin"}

_PATTERN = np.array([2.4, 2.55, 2.4, 2.55]) / 3600  # h


def simulate_campaign(folder: str | os.PathLike[str], *, units: int = 20, seed: int = 0,
                      faults: dict[int, str] | None = None, latitude: float = 28.2) -> str:
    """Write the records of ``units`` gyros and their campaign manifest into ``folder``.

    Each unit: 4 static positions (1000 intervals each, its axis at a random azimuth), a
    4000-interval long record, 5 table rates (-300..300 deg/h), a 3-step temperature soak and
    3 turn-ons of 2 records. ``faults`` makes unit ``i`` (0-based) fail one limit:
    ``"arw"`` (a random walk 25 times the others' in variance) or ``"sf_nonlinearity"`` (a
    quadratic scale-factor term of 2e-7 per deg/h, about 20 ppm).

    Parameters
    ----------
    folder : str or path-like
        Where the records (``folder/records/SERIAL/``) and the manifest go.
    units : int, default 20
    seed : int, default 0
        Of every unit's truth and noise (the same files each time).
    faults : dict of int to str, optional
        Unit index -> ``"arw"`` or ``"sf_nonlinearity"``.
    latitude : float, default 28.2
        Deg, of the static positions.

    Returns
    -------
    str
        The manifest's path, ``folder/campaign.toml``.
    """
    from ..calibration import GyroModel, simulate_test
    from ..io import save_record
    from ..simulate import EARTH_RATE
    from ..theory import NoiseModel

    root = os.fspath(folder)
    faults = dict(faults or {})
    rng = np.random.default_rng(seed)
    lines = ['[campaign]', 'name = "simulated campaign"', 'records = "records"', 'decision_rule = "guard_band"',
             'coverage = 0.95', '', '[settings]', 'period = 4', '', '[spec]',
             *(f'{k} = "{v}"' for k, v in SPEC.items()), '']
    for i in range(units):
        serial = f"SN-{i + 1:04d}"
        fault = faults.get(i)
        noise = NoiseModel(0.0, 1.7e-8 * (25.0 if fault == "arw" else 1.0), 4.55e-10)
        gyro = GyroModel(k=1.0 + float(rng.normal(0, 2e-5)), bias=float(rng.normal(0.3, 0.05)),
                         quadratic=2e-7 if fault == "sf_nonlinearity" else 0.0,
                         temperature_coefficients=(float(rng.normal(2e-3, 5e-4)),), turn_on_std=2e-4, noise=noise,
                         seed=int(rng.integers(2**62)))
        os.makedirs(os.path.join(root, "records", serial), exist_ok=True)
        records: list[str] = []

        def write(name: str, n: int, entry: str, **kw: Any) -> None:
            tau = np.resize(_PATTERN, n)
            d = simulate_test(gyro, n, tau=tau, seed=int(rng.integers(2**62)), **kw)
            save_record(os.path.join(root, "records", serial, name), dtheta=d, tau=tau)
            records.append(f'  {{ file = "{serial}/{name}", {entry} }},')

        azimuth = float(rng.uniform(0, 360))
        for pos in (0, 90, 180, 270):
            seen = EARTH_RATE * math.cos(math.radians(latitude)) * math.cos(math.radians(azimuth + pos))
            write(f"pos{pos:03d}.csv", 1000, f'test = "static", position = {pos}', input_rate=seen)
        write("long.csv", 4000, 'test = "noise"')
        for rate in (-300.0, -100.0, 30.0, 100.0, 300.0):
            write(f"sf_{rate:+.0f}.csv", 1000, f'test = "scale_factor", rate = {rate}', input_rate=rate)
        for temp in (0.0, 25.0, 50.0):
            write(f"soak_{temp:02.0f}.csv", 600, f'test = "temperature", temperature = {temp}', temperature=temp)
        for run in (1, 2, 3):
            for part in "ab":
                write(f"run{run}_{part}.csv", 600, f'test = "turn_on", run = {run}', run=run)
        lines += ["[[unit]]", f'serial = "{serial}"', f"latitude = {latitude}", "records = [", *records, "]", ""]
    path = os.path.join(root, "campaign.toml")
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(lines))
    return path
