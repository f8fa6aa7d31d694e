"""A user's typed script. ``mypy --strict`` and ``pyright --strict`` must accept it: the
``assert_type`` lines pin what each call returns. Every line marked ``# type: ignore[code]``
is a deliberate misuse that both checkers must reject: an ignore that suppresses nothing is
itself an error (mypy ``warn_unused_ignores``, pyright ``reportUnnecessaryTypeIgnoreComment``),
so a misuse that a checker stopped catching fails the test. Never run, only checked."""

from typing import Any, assert_type

import numpy as np
import numpy.typing as npt

import rbrlg

F = npt.NDArray[np.float64]
Vector = np.ndarray[tuple[int], np.dtype[np.float64]]

tau = 2.4 / 3600
noise = rbrlg.NoiseModel(2.1e-8, 1.7e-8, 4.5e-10)

# one record is a float, a batch an array
d = rbrlg.simulate(40, tau=tau, omega0=7.1, noise=noise, seed=1)
assert_type(d, Vector)
batch = rbrlg.simulate(40, tau=tau, omega0=7.1, noise=noise, reps=8, seed=1)
assert_type(batch, F)
x: float = rbrlg.mean_rate(d, tau)
assert_type(rbrlg.mean_rate(d, tau), float)
assert_type(rbrlg.moving_average_rate([1.0, 3.0, 2.0, 5.0, 4.0], 0.5, 2), float)
assert_type(rbrlg.mean_rate([[1.0, 2.0], [3.0, 4.0]], 0.5), F)
records = np.zeros((3, 4))  # (mypy infers a call's type inline in each overload's context: name it first)
assert_type(rbrlg.mean_rate(records, 1.0), F)
assert_type(rbrlg.weighted_rate(np.ones(5), 1.0, [1, 2, 2, 2, 1]), float)


def either(unknown: F) -> None:
    """An array whose shape the checker cannot know may be one record or many: Any, so both
    annotations pass."""
    one: float = rbrlg.mean_rate(unknown, tau)
    many: F = rbrlg.mean_rate(unknown, tau)
    print(one, many)


w = rbrlg.weights(40, "moving_average", m=13)
assert_type(w, F)

# theory
assert_type(rbrlg.optimal_m(40), int)
assert_type(rbrlg.optimal_m(40, period=4, rule="noise", noise=noise, tau=tau), int)
assert_type(rbrlg.estimator_variance(w, tau, noise), float)
assert_type(rbrlg.rate_uncertainty(w, tau, noise), tuple[float, float])
assert_type(rbrlg.ma_variance_ratios(40, 13), tuple[float, float])
assert_type(noise.variance(1.0), float)
table = rbrlg.compare_estimators(40, tau, noise)
assert_type(table.row("mean").std, float)
assert_type(noise.to_dict(), dict[str, Any])
assert_type(rbrlg.NoiseModel.from_dict(noise.to_dict()), rbrlg.NoiseModel)

# the deviation family
y = np.random.default_rng(0).normal(size=4096)
dev = rbrlg.allan_deviation(y, 1.0)
assert_type(dev, rbrlg.Deviation)
assert_type(rbrlg.modified_allan_deviation(y, rate=1.0, taus="decade"), rbrlg.Deviation)
assert_type(rbrlg.time_deviation(y, 1.0, [1.0, 2.0, 4.0], data_type="phase"), rbrlg.Deviation)
assert_type(rbrlg.hadamard_deviation(y, 1.0, confidence=0.95, alpha=0), rbrlg.Deviation)
assert_type(rbrlg.total_deviation(y, 1.0, edf="greenhall"), rbrlg.Deviation)
taus: F = dev.taus
fit = rbrlg.allan_noise(dev)
assert_type(fit, rbrlg.AllanNoise)
assert_type(fit.N, float | None)
assert_type(fit.adev([1.0, 10.0]), F)

# noise curves, planning, streaming, records
curve = rbrlg.variance_curve(d, tau, range(4, 21, 4), method="moving_average", m="auto")
assert_type(curve, rbrlg.VarianceCurve)
assert_type(rbrlg.fit_variance_model(curve, errors="independent"), rbrlg.NoiseModel)
p = rbrlg.plan(0.01, noise=noise, tau=[tau] * 4)
assert_type(p.best(), rbrlg.PlanRow | None)
live = rbrlg.OnlineRate("mean")
assert_type(live.update(d, tau).rate, float | None)
mc = rbrlg.monte_carlo(40, tau=tau, noise=noise, reps=100, seed=0)
assert_type(mc["mean"].z, float)
analysis = rbrlg.analyze(d, tau)
assert_type(analysis, rbrlg.Analysis)
assert_type(rbrlg.summary(analysis), str)
assert_type(rbrlg.load_record("record.csv", angle_unit="arcsec"), rbrlg.Record)
assert_type(rbrlg.units.angle_factor("arcsec"), float)

# deliberate misuse: each must be rejected by both checkers
rbrlg.moving_average_rate(d, tau, "thirteen")  # type: ignore[call-overload]
rbrlg.weights(40, "median")  # type: ignore[arg-type]
rbrlg.allan_deviation(y, 1.0, data_type="frequency")  # type: ignore[arg-type]
rbrlg.total_deviation(y, 1.0, edf="fast")  # type: ignore[arg-type]
bad_rate: str = rbrlg.mean_rate(d, tau)  # type: ignore[assignment]
bad_batch: float = rbrlg.mean_rate(records, 1.0)  # type: ignore[assignment]
rbrlg.NoiseModel("2e-8", 1.7e-8, 4.5e-10)  # type: ignore[arg-type]
rbrlg.simulate(40, tau=tau, omega0=7.1)  # type: ignore[call-overload]
rbrlg.optimal_m(40, rule="best")  # type: ignore[arg-type]
rbrlg.variance_curve(d, tau, [4, 8], method="median")  # type: ignore[arg-type]
rbrlg.plan(0.01, noise=(2.1e-8, 1.7e-8, 4.5e-10), tau=tau)  # type: ignore[arg-type]
rbrlg.OnlineRate("parabolic")  # type: ignore[arg-type]
dev.kind = "mdev"  # type: ignore[misc]
