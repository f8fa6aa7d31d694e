"""Static (coarse analytic) alignment from a static IMU log, the paper's first application
of a static rate (docs/theory.md, "Static alignment"): roll and pitch from the mean specific
force, heading from the mean Earth rate levelled by them, each with its standard deviation
propagated from every axis's mean and its uncertainty."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ._serial import Serial
from ._validate import as_float

if TYPE_CHECKING:
    from ._typing import FloatArray
    from .io.logs import RateLog

__all__ = ["Alignment", "static_alignment", "alignment_angles"]


@dataclass(frozen=True)
class Alignment(Serial):
    """Attitude of the body frame (x forward, y right, z down) in the local level frame
    (north, east, down), as Euler angles of the 3-2-1 sequence (heading, pitch, roll).

    Attributes
    ----------
    roll, pitch, heading : float
        deg; heading clockwise from north in [0, 360).
    roll_std, pitch_std, heading_std : float
        Their standard deviations, deg (linearised; heading's infinite at the poles).
    covariance : (3, 3) float array
        Of (roll, pitch, heading), deg^2.
    samples : int
        Samples the means were taken over.
    """

    roll: float
    pitch: float
    heading: float
    roll_std: float
    pitch_std: float
    heading_std: float
    covariance: FloatArray
    samples: int

    def __str__(self) -> str:
        return (f"roll {self.roll:.4f} ± {self.roll_std:.2g} deg, pitch {self.pitch:.4f} ± {self.pitch_std:.2g} deg, "
                f"heading {self.heading:.4f} ± {self.heading_std:.2g} deg (1 sigma, {self.samples} samples)")


def alignment_angles(gyro: FloatArray, accel: FloatArray) -> tuple[float, float, float]:
    """(roll, pitch, heading) in radians from mean body rates (any unit) and mean specific
    force (any unit): ``f_b = C (0, 0, -g)``, ``omega_b = C Omega (cos L, 0, -sin L)`` with
    ``C = R_x(roll) R_y(pitch) R_z(heading)``; the rates levelled by roll and pitch give
    the heading (their ratios only: the units cancel)."""
    fx, fy, fz = (float(v) for v in accel)
    roll = math.atan2(-fy, -fz)
    pitch = math.atan2(fx, math.hypot(fy, fz))
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    wx, wy, wz = (float(v) for v in gyro)
    # level frame: undo roll about x, then pitch about y
    y1 = cr * wy - sr * wz
    z1 = sr * wy + cr * wz
    x2 = cp * wx + sp * z1
    heading = math.atan2(-y1, x2)
    return roll, pitch, heading % (2 * math.pi)


def _mean_and_u(y: FloatArray, tau0: float) -> tuple[float, float]:
    """The mean of one axis and its standard uncertainty: the white noise's ``N / sqrt(T)``
    from the Allan fit where it resolves N (the record's correlated noise left to the
    measurand, as for a rate), else the standard error ``s / sqrt(n)``."""
    from .stability import allan_deviation, allan_noise

    present = y[~np.isnan(y)]
    mean = float(np.mean(present))
    se = float(np.std(present, ddof=1) / math.sqrt(present.size))
    try:
        fit = allan_noise(allan_deviation(y, tau0, missing="gap"))
    except ValueError:
        return mean, se
    if fit.N is None:
        return mean, se
    return mean, float(fit.N / math.sqrt(present.size * tau0))


def static_alignment(log: RateLog, *, latitude: float) -> Alignment:
    """Roll, pitch and heading from a static log of three gyro and three accelerometer axes.

    Parameters
    ----------
    log : RateLog
        From :func:`rbrlg.load_log`: three gyro axes (x, y, z in that order; any rate unit)
        and three accelerometer axes (``RateLog.accel``; any unit, only their ratios count),
        body frame x forward, y right, z down.
    latitude : float
        deg, |latitude| < 90.

    Returns
    -------
    Alignment

    Raises
    ------
    TypeError
        ``log`` not a RateLog.
    ValueError
        Not three gyro and three accelerometer axes, fewer than 3 samples, a latitude out
        of range, no specific force.

    Examples
    --------
    >>> import pandas as pd
    >>> omega = rbrlg.EARTH_RATE / 3600  # deg/s
    >>> lat = np.radians(45.0)
    >>> n = 100  # level, heading 90 deg (east): omega_b = (0, -W cos L, -W sin L), f_b = (0, 0, -g)
    >>> df = pd.DataFrame({"gx [deg/s]": np.zeros(n), "gy [deg/s]": -omega * np.cos(lat),
    ...                    "gz [deg/s]": -omega * np.sin(lat), "ax": 0.0, "ay": 0.0, "az": -9.81})
    >>> a = rbrlg.static_alignment(rbrlg.load_log(df, rate=100.0), latitude=45.0)
    >>> round(a.roll, 6) + 0.0, round(a.pitch, 6) + 0.0, round(a.heading, 6)
    (0.0, 0.0, 90.0)
    """
    from .io.logs import RateLog

    if not isinstance(log, RateLog):
        raise TypeError(f"log must be a RateLog (from rbrlg.load_log), got {type(log).__name__}")
    lat = as_float(latitude, "latitude")
    if not (math.isfinite(lat) and abs(lat) < 90):
        raise ValueError(f"latitude must be within (-90, 90) deg, got {latitude!r}")
    if len(log.axes) != 3 or log.accel is None or log.accel.shape[1] != 3:
        raise ValueError(f"log: static alignment needs three gyro and three accelerometer axes, got gyro "
                         f"{log.axes} and accelerometer {log.accel_axes or 'none'}")
    tau0 = 1.0 / log.rate
    stats = [_mean_and_u(np.asarray(log.data[:, k]), tau0) for k in range(3)]
    stats += [_mean_and_u(np.asarray(log.accel[:, k]), tau0) for k in range(3)]
    x = np.array([m for m, _ in stats])
    u = np.array([s for _, s in stats])
    if not np.hypot(x[4], x[5]) > 0 and not abs(x[3]) > 0:
        raise ValueError("log: the accelerometers show no specific force (all means 0)")
    angles = np.array(alignment_angles(x[:3], x[3:]))
    # the Jacobian of the angles by central differences at each mean's own scale
    jac = np.zeros((3, 6))
    scale = max(float(np.max(np.abs(x[:3]))), 1e-300), max(float(np.max(np.abs(x[3:]))), 1e-300)
    for k in range(6):
        h = 1e-6 * scale[0 if k < 3 else 1]
        up, down = x.copy(), x.copy()
        up[k] += h
        down[k] -= h
        a1 = np.array(alignment_angles(up[:3], up[3:]))
        a0 = np.array(alignment_angles(down[:3], down[3:]))
        diff = (a1 - a0 + math.pi) % (2 * math.pi) - math.pi
        jac[:, k] = diff / (2 * h)
    cov = np.degrees(1.0) ** 2 * (jac * u**2) @ jac.T
    cov.setflags(write=False)
    std = np.sqrt(np.diag(cov))
    deg = np.degrees(angles)
    return Alignment(roll=float(deg[0]), pitch=float(deg[1]), heading=float(deg[2] % 360.0),
                     roll_std=float(std[0]), pitch_std=float(std[1]), heading_std=float(std[2]), covariance=cov,
                     samples=int(log.data.shape[0]))
