"""Records of a gyro whose calibration is known (docs/theory.md, "Calibration"), so that the
scale factor, the temperature model, the repeatability and the budget are each tested against
a truth: :class:`GyroModel` holds that truth, :func:`simulate_test` records it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .._serial import Serial
from .._validate import as_float, as_float_array, as_int
from ..theory import NoiseModel

if TYPE_CHECKING:
    from .._typing import ArrayLike, FloatArray, TauLike

__all__ = ["GyroModel", "simulate_test"]


@dataclass(frozen=True)
class GyroModel(Serial):
    """The true output rate of a gyro (the records' rate unit, deg/h in the paper's):

        output = k_pm input + quadratic input^2 + bias + sum_j c_j (T - reference)^j
                 + gradient dT/dt + turn_on(run)

    with ``k_pm = k (1 + asymmetry_ppm / 2e6)`` for positive inputs and ``k (1 -
    asymmetry_ppm / 2e6)`` for negative ones, and the turn-on bias of each run one normal
    draw of standard deviation ``turn_on_std`` from the stream ``(seed, run)``. Random drift
    on top is ``noise`` (:func:`rbrlg.simulate`).

    Attributes
    ----------
    k : float
    bias : float
    quadratic : float
        Output per input squared (a nonlinearity).
    asymmetry_ppm : float
    temperature_coefficients : tuple of float
        ``c_1, c_2, ...`` (output unit per temperature unit^j).
    gradient : float
        Output unit per (temperature unit per time unit).
    reference : float
        Temperature of ``bias``.
    turn_on_std : float
    noise : NoiseModel
    seed : int
    """

    k: float = 1.0
    bias: float = 0.0
    quadratic: float = 0.0
    asymmetry_ppm: float = 0.0
    temperature_coefficients: tuple[float, ...] = ()
    gradient: float = 0.0
    reference: float = 25.0
    turn_on_std: float = 0.0
    noise: NoiseModel = field(default_factory=lambda: NoiseModel(0.0, 1.7e-8, 4.55e-10))
    seed: int = 0

    def turn_on(self, run: int) -> float:
        """The turn-on bias of ``run`` (the same on every call).

        Parameters
        ----------
        run : int
            The turn-on, >= 0.

        Returns
        -------
        float
        """
        r = as_int(run, "run", minimum=0)
        return float(self.turn_on_std * np.random.default_rng([self.seed, r]).standard_normal())

    def thermal(self, temperature: ArrayLike, temperature_rate: ArrayLike = 0.0) -> Any:
        """The temperature part of the bias, ``sum_j c_j (T - reference)^j + gradient dT/dt``.

        Parameters
        ----------
        temperature : float or array_like
        temperature_rate : float or array_like, default 0

        Returns
        -------
        float or array
        """
        x = np.asarray(temperature, dtype=float) - self.reference
        out = self.gradient * np.asarray(temperature_rate, dtype=float) + 0.0 * x
        for j, c in enumerate(self.temperature_coefficients, start=1):
            out = out + c * x**j
        return out

    def output(self, input_rate: ArrayLike, temperature: ArrayLike | None = None, temperature_rate: ArrayLike = 0.0,
               run: int = 0) -> Any:
        """The true output rate at ``input_rate`` (and temperature, its rate, the run).

        Parameters
        ----------
        input_rate : float or array_like
        temperature : float or array_like, optional
            Default ``reference``.
        temperature_rate : float or array_like, default 0
        run : int, default 0

        Returns
        -------
        float or array
        """
        w = np.asarray(input_rate, dtype=float)
        slope = self.k * (1.0 + np.sign(w) * self.asymmetry_ppm / 2e6)
        t = self.reference if temperature is None else temperature
        return slope * w + self.quadratic * w**2 + self.bias + self.thermal(t, temperature_rate) + self.turn_on(run)


def simulate_test(model: GyroModel, n: int, *, tau: TauLike, input_rate: float = 0.0,
                  temperature: ArrayLike | None = None, run: int = 0, seed: Any = None) -> FloatArray:
    """One static record of ``model``: the record of :func:`rbrlg.simulate` (its noise,
    period pattern of ``tau``) whose rate follows ``model.output`` sample by sample.

    Parameters
    ----------
    model : GyroModel
    n : int
        Samples.
    tau : float or array_like
        Interval times (the time unit of the rates).
    input_rate : float
        The table's (or the Earth's) input rate, in the rate unit.
    temperature : float or array_like (n,), optional
        Temperature per sample (default ``model.reference``); its ``dT/dt`` from the time
        axis drives the gradient term.
    run : int
        The turn-on.
    seed : int, optional
        Of the noise.

    Returns
    -------
    dtheta : (n,) float array

    Examples
    --------
    >>> gyro = rbrlg.GyroModel(k=1.00002, bias=0.3, temperature_coefficients=(2e-3,))
    >>> tau = np.resize(np.array([2.4, 2.55]) / 3600, 2000)
    >>> d = rbrlg.simulate_test(gyro, 2000, tau=tau, input_rate=100.0, temperature=35.0, seed=1)
    >>> round(float(d.sum() / tau.sum()), 2)
    100.32
    """
    from ..simulate import simulate

    if not isinstance(model, GyroModel):
        raise TypeError(f"model must be a GyroModel, got {type(model).__name__}")
    count = as_int(n, "n", minimum=1)
    t = np.ascontiguousarray(np.resize(as_float_array(tau, "tau"), count), dtype=float)
    w = as_float(input_rate, "input_rate")
    if temperature is None:
        temp = np.full(count, model.reference)
    else:
        temp = np.broadcast_to(as_float_array(temperature, "temperature"), (count,)).astype(float)
    if not np.all(np.isfinite(temp)):
        raise ValueError("temperature must be finite")
    mid = np.cumsum(t) - t / 2
    rate_t = np.gradient(temp, mid) if count > 1 else np.zeros(1)
    d = np.array(simulate(count, tau=t, omega0=0.0, noise=model.noise, seed=seed), dtype=float)
    d += model.output(w, temp, rate_t, run) * t
    if not math.isfinite(float(d.sum())):
        raise ValueError("the simulated record is not finite (rates beyond the float range)")
    d.setflags(write=False)
    return d
