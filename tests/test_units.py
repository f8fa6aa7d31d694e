"""rbrlg.units: unit expressions, conversions against hand-derived factors, the IEEE Std 952
coefficients of a noise model (checked against an Allan fit of simulated data), and junk."""

import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

import rbrlg
from rbrlg import units

HOUR = 3600.0


@pytest.mark.parametrize("value, source, target, expected", [
    (15.041067, "deg/h", "rad/s", 15.041067 * math.pi / 180 / HOUR),  # Earth rate: 7.2921e-5 rad/s
    (1.0, "deg/h/sqrt(Hz)", "deg/sqrt(h)", 1 / 60),  # ARW: (deg/h) sqrt(s) = deg sqrt(h/3600) / h
    (1.0, "deg/sqrt(h)", "deg/h/sqrt(Hz)", 60.0),
    (1.0, "deg/h^2/sqrt(Hz)", "deg/h/sqrt(h)", 1 / 60),  # RRW
    (1.0, "(deg/h)^2/Hz", "(deg/h)^2*h", 1 / HOUR),  # a PSD level to sigma_r2's unit
    (3.6, "arcsec", "deg", 1e-3),
    (1.0, "rad/s", "deg/h", 180 / math.pi * HOUR),
    (2.0, "urad", "mrad", 2e-3),
    (90.0, "min", "h", 1.5),
    (7.0, "ms", "s", 7e-3),
    (1.0, "deg/h", "°/h", 1.0),
    (1.0, "deg·h^-1", "deg/h", 1.0),
    (1.0, "rad/s**1.5", "deg/h^(3/2)", 180 / math.pi * HOUR**1.5),
    (1.0, "√h", "sqrt(s)", 60.0),
])
def test_conversions_equal_hand_derived_factors(value, source, target, expected):
    assert units.convert(value, source, target) == pytest.approx(expected, rel=1e-14)


def test_exact_time_and_arcsec_factors():
    x = np.random.default_rng(1).uniform(0, 1e4, 10_000)
    # bit for bit what one writes by hand: the rational factors are applied exactly
    assert np.array_equal(units.convert(x, "s", "h"), x / 3600)
    assert np.array_equal(units.convert(x, "h", "s"), x * 3600)
    assert np.array_equal(units.convert(x, "arcsec", "deg"), x / 3600)
    assert isinstance(units.convert(2, "min", "s"), float)
    assert units.convert([1, 2], "h", "min").tolist() == [60.0, 120.0]


def test_pulses_need_their_scale_factor():
    assert units.convert(10, "pulse", "arcsec", scale_factor=1.5) == pytest.approx(15.0)
    with pytest.raises(ValueError, match="scale_factor"):
        units.convert(10, "pulse", "arcsec")


def test_dimensions():
    from fractions import Fraction as F

    assert units.dimension("deg/sqrt(h)") == (1, F(-1, 2))
    assert units.dimension("(deg/h)^2/Hz") == (2, -1)
    assert units.dimension("deg/deg") == (0, 0)


@pytest.mark.parametrize("source, target", [("deg/sqrt(h)", "deg/h"), ("deg", "s"), ("deg/h", "deg/h^2")])
def test_different_dimensions_are_refused_by_name(source, target):
    with pytest.raises(ValueError, match=r"to_unit: cannot convert .*angle\^1"):
        units.convert(1.0, source, target)


@pytest.mark.parametrize("bad", ["", "deg/", "foo", "deg/h)", "sqrt(h", "h^", "h^x", "h^9", "h^1.23456",
                                 "(" * 60 + "h" + ")" * 60, "((((ms/s)^8)^8)^8)^8", "deg//h", "deg h", "3/h"])
def test_unreadable_units_are_refused_by_name(bad):
    with pytest.raises(ValueError, match="from_unit"):
        units.convert(1.0, bad, "deg")


def test_overflow_is_refused_not_inf():
    with pytest.raises(ValueError, match="value: .*beyond the float range"):
        units.convert(1e308, "h", "ms")
    assert math.isnan(units.convert(math.nan, "h", "s"))  # NaN in, NaN out (not made up)
    with pytest.raises(TypeError, match="value"):
        units.convert(True, "h", "s")
    with pytest.raises(TypeError, match="from_unit"):
        units.convert(1.0, 3600, "s")


unit_names = st.sampled_from(["deg", "arcsec", "rad", "mrad", "urad", "s", "ms", "min", "h", "Hz", "°", "hour"])


@st.composite
def expressions(draw):
    parts = [draw(unit_names)]
    for _ in range(draw(st.integers(0, 3))):
        op = draw(st.sampled_from(["*", "/"]))
        name = draw(unit_names)
        form = draw(st.sampled_from(["{}", "sqrt({})", "{}^2", "{}^-1", "{}^(1/2)", "({})^1.5"]))
        parts.append(op + form.format(name))
    return "".join(parts)


@given(expressions(), st.floats(1e-100, 1e100))
def test_a_round_trip_through_base_units_is_the_identity(expr, x):
    angle, time = units.dimension(expr)
    base = "*".join(p for p in (f"deg^({angle})" if angle else "", f"h^({time})" if time else "") if p) or "deg/deg"
    y = units.convert(x, expr, base)
    assert units.convert(y, base, expr) == pytest.approx(x, rel=1e-12)


@given(st.text(max_size=40), st.text(max_size=12))
def test_any_text_is_a_unit_or_a_named_refusal(a, b):
    try:
        out = units.convert(1.5, a, b)
    except ValueError as e:
        assert "from_unit" in str(e) or "to_unit" in str(e) or "value" in str(e)
    else:
        assert math.isfinite(out) and out > 0


def test_ieee_coefficients_round_trip():
    noise = rbrlg.NoiseModel(2.1e-8, 1.7e-8, 9.1e-10 / 2)  # the paper's Table 1, deg/h and h
    c = units.ieee_coefficients(noise)
    assert c["N"] == pytest.approx(math.sqrt(1.7e-8))  # deg/sqrt(h)
    assert c["Q"] == pytest.approx(math.sqrt(9.1e-10 / 2) * 3600)  # arcsec
    back = units.noise_from_ieee(c["N"], c["Q"], b2=noise.b2)
    assert (back.b2, back.sigma_r2, back.sigma_q2) == pytest.approx((noise.b2, noise.sigma_r2, noise.sigma_q2))
    # the same model asked for in other units
    c2 = units.ieee_coefficients(noise, N_unit="deg/h/sqrt(Hz)", Q_unit="urad")
    assert c2["N"] == pytest.approx(60 * c["N"])
    assert c2["Q"] == pytest.approx(c["Q"] / 3600 * math.pi / 180 * 1e6)
    with pytest.raises(ValueError, match="N_unit"):
        units.ieee_coefficients(noise, N_unit="deg/h")
    with pytest.raises(ValueError, match="N must be"):
        units.noise_from_ieee(-1.0)
    with pytest.raises(TypeError, match="noise"):
        units.ieee_coefficients((1.0, 2.0, 3.0))


def test_ieee_N_and_Q_are_what_an_allan_fit_of_the_record_measures():
    """N = sqrt(sigma_r2) and Q = sigma_Q: the Allan variance of eq 1's noise is N^2/tau +
    3 Q^2/tau^2. A long record (2^17 intervals of 2.4 s, white angle noise 50x the paper's
    so that Q is resolved) fitted by allan_noise recovers both within 3 of its standard
    errors."""
    noise = rbrlg.NoiseModel(0.0, 1.7e-8, 50**2 * 9.1e-10 / 2)
    tau = 2.4 / 3600
    d = rbrlg.simulate(2**17, tau=tau, omega0=7.1, noise=noise, seed=952)
    y, tau0 = rbrlg.rate_series(d, tau, period=1)
    fit = rbrlg.allan_noise(rbrlg.allan_deviation(y, tau0, "octave"), terms=("Q", "N"))
    expected = units.ieee_coefficients(noise, Q_unit="deg")
    assert fit.resolved == ("Q", "N")
    for name, se in zip(("Q", "N"), (fit.stderr[0], fit.stderr[1])):
        assert abs(getattr(fit, name) - expected[name]) < 3 * se, (name, getattr(fit, name), expected[name], se)


def test_a_unit_is_read_once_and_an_error_names_its_argument_every_time():
    """The parsed-unit cache returns what a fresh parse gives, keyed by the scale factor too,
    and keeps no failure: a bad unit is refused with the name of each argument it is given as."""
    units._PARSED.clear()
    first = units.convert(1.0, "deg/sqrt(h)", "rad/sqrt(s)")
    assert any(k[0] == "deg/sqrt(h)" for k in units._PARSED)
    assert units.convert(1.0, "deg/sqrt(h)", "rad/sqrt(s)") == first
    assert units.dimension("deg/sqrt(h)") == (1, -0.5)
    assert units.convert(2.0, "pulse/s", "arcsec/s", scale_factor=2.0) != units.convert(
        2.0, "pulse/s", "arcsec/s", scale_factor=4.0)
    for name in ("rate_unit", "time_unit"):
        with pytest.raises(ValueError, match=name):
            units.dimension("furlong/fortnight", name)
    assert not any(k[0] == "furlong/fortnight" for k in units._PARSED)


def test_an_allan_fit_checks_its_units_dimension_every_time():
    # a unit checked once for a rate (or a time) is not taken for the other afterwards
    y = np.random.default_rng(3).normal(size=4096)
    dev = rbrlg.allan_deviation(y, 1.0)
    fit = rbrlg.allan_noise(dev, rate_unit="deg/h", time_unit="h")
    assert (fit.rate_unit, fit.time_unit) == ("deg/h", "h")
    for _ in range(2):
        with pytest.raises(ValueError, match="rate_unit: 'h' is not a rate unit"):
            rbrlg.allan_noise(dev, rate_unit="h", time_unit="h")
        with pytest.raises(ValueError, match="time_unit: 'deg/h' is not a time unit"):
            rbrlg.allan_noise(dev, rate_unit="deg/h", time_unit="deg/h")
    assert rbrlg.allan_noise(dev, rate_unit="deg/h", time_unit="h").rate_unit == "deg/h"


def test_pulses_without_a_scale_factor_are_refused_by_the_argument_that_names_them():
    for source, target, name in (("PULSE", "deg", "from_unit"), ("deg/s", "pulse/s", "to_unit")):
        with pytest.raises(ValueError, match=f"{name}: .*pulses, which need scale_factor"):
            units.convert(1.5, source, target)
    for bad in ([1.0], "x", 0.0, float("nan")):
        with pytest.raises(ValueError, match="scale_factor must be"):
            units.convert(1.5, "pulse", "deg", scale_factor=bad)
