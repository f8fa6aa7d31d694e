"""Every printed physical number carries its unit: the terminal report and the str() of
each result are scanned line by line. A number passes when its line, or the header line of
its table, names a unit, or when it is dimensionless by what it is (a count, k, dof, a p
value, a ratio, a coverage); anything else is a bare number and fails the test."""

import re

import numpy as np
import pytest

import rbrlg
from rbrlg.analysis import RateEstimate
from rbrlg.report import format_analysis

UNIT = re.compile(r"deg|°|arcsec|arcmin|/h\b|/s\b|\(h\)|\bh\b|\bs\b|ppm|%|degC|rad|Hz|\bmin\b|rate unit|"
                  r"tau unit|bias's unit|time unit|\(1\)|angle²")
# dimensionless by what they are: removed before the check
DIMENSIONLESS = [r"\bk = [\d.]+", r"[\d.]+ dof", r"dof [\d.]+", r"\bp = [\d.e+-]+", r"σQ'/σQ = [\d.]+",
                 r"ratio: [\d.]+", r"Table 2 / Table 1: [\d.]+", r"paper: [\d.]+", r"M = \d+", r"N = \d+",
                 r"n = [\d.]+", r"\d+\.\.\d+", r"chi2(?: =|\s+)[\d.e+-]+", r"\d+ (?:samples|segments|runs|estimates|"
                 r"table rates|records|units|points|draws)", r"order \d", r"\^\d", r"[\d.]+ %", r"1e-6"]
NUMBER = re.compile(r"(?<![\w.^])[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:e[-+]?\d+)?(?![\w.])")


def bare_numbers(text):
    """Lines with a float that neither they nor their table's header give a unit to."""
    bad, header, columns = [], "", ""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if not line.strip():
            columns = ""
        if re.fullmatch(r"[\s-]+", line) and "-" in line and i > 0:
            columns = lines[i - 1]  # a table's column heads, above its rule
            continue
        if not line.startswith(" ") and line.strip() and not columns:
            header = line  # a table's rows are indented under it
        probe = line
        for pattern in DIMENSIONLESS:
            probe = re.sub(pattern, " ", probe)
        floats = [m for m in NUMBER.findall(probe) if re.search(r"[.e]", m)]
        if floats and not UNIT.search(line) and not (line.startswith(" ") and UNIT.search(header)) \
                and not (columns and UNIT.search(columns)):
            bad.append(line)
    return bad


@pytest.fixture(scope="module")
def texts():
    rec = rbrlg.simulate_rate_table(4000, seed=1)
    noise = rbrlg.NoiseModel(2.1e-8, 1.7e-8, 4.55e-10)
    a = rbrlg.analyze(rec.dtheta, rec.tau, truth=noise)
    x = np.array([-300.0, -100.0, 100.0, 300.0])
    sf = rbrlg.scale_factor([RateEstimate("given", None, float(1.00002 * v + 0.3 + 1e-4 * i), 1e-4, dof=30.0)
                             for i, v in enumerate(x)], x)
    t = np.linspace(0.0, 50.0, 6)
    tm = rbrlg.temperature_model(0.3 + 2e-3 * t + np.array([1, -1, 1, -1, 1, -1]) * 1e-4, np.full(6, 1e-4), t)
    rng = np.random.default_rng(1)
    rep = rbrlg.bias_repeatability([rng.normal(m, 1e-4, 3) for m in rng.normal(0.3, 2e-4, 5)])
    cal = rbrlg.Calibration(scale_factor=sf, temperature=tm, repeatability=rep)
    b = rbrlg.analyze(rec.dtheta, rec.tau, calibration=cal, temperature=20.0)
    north = rbrlg.simulate_north(30.0, [0, 90, 180, 270], latitude=28.2, n=400, noise=noise, seed=2)
    fix = rbrlg.north_from_records([(r.dtheta, r.tau) for r in north], [0, 90, 180, 270], latitude=28.2)
    return {"analysis": format_analysis(a), "calibrated analysis": format_analysis(b),
            "allan": str(a.allan), "plan": str(rbrlg.plan(1e-4, noise=noise, tau=rec.tau[:4])),
            "plan with a floor": str(rbrlg.plan(1e-5, noise=noise, tau=rec.tau[:4])),
            "north": fix.text(), "north arcmin": fix.text("arcmin"), "scale factor": str(sf),
            "temperature model": str(tm), "repeatability": str(rep), "budget": str(b.budget),
            "calibration": str(cal), "health": str(a.health)}


@pytest.mark.parametrize("name", ["analysis", "calibrated analysis", "allan", "plan", "plan with a floor", "north",
                                  "north arcmin", "scale factor", "temperature model", "repeatability", "budget",
                                  "calibration", "health"])
def test_every_printed_number_has_its_unit(texts, name):
    assert bare_numbers(texts[name]) == []


def test_the_scan_finds_a_bare_number():
    assert bare_numbers("rate 7.1075 ± 0.0001") == ["rate 7.1075 ± 0.0001"]
    assert bare_numbers("rate 7.1075 deg/h") == []
    assert bare_numbers("Static rate (°/h):\n  mean 7.1075") == []
    assert bare_numbers("k = 1.97, 30.5 dof") == []


def test_reprs_are_one_line_with_significant_digits(tmp_path):
    rec = rbrlg.simulate_rate_table(2000, seed=3)
    path = tmp_path / "r.csv"
    rbrlg.save_record(path, dtheta=rec.dtheta, tau=rec.tau)
    r = rbrlg.load_record(path)
    a = rbrlg.analyze(r)
    objects = [r, a, a.table1, a.allan, a.health, a.record_noise, *a.estimates, rec,
               rbrlg.NoiseModel(2.1e-8, 1.7e-8, 4.55e-10)]
    for obj in objects:
        text = repr(obj)
        assert "\n" not in text and len(text) < 400, text
        assert bare_numbers(text) == [], text  # a unit, or the record's unit named
        # no 16-digit floats: a fitted number is shown to its uncertainty's digits
        assert not re.search(r"\d\.\d{9,}", text), text
    est = a.estimate("moving_average")
    assert f"m={est.m} (windows of {est.window})" in repr(est)


def test_frames_keep_ints_as_ints():
    rec = rbrlg.simulate_rate_table(400, seed=1)
    frame = rbrlg.analyze(rec.dtheta, rec.tau).to_frame()
    assert str(frame["m"].dtype) == "Int64" and str(frame["window"].dtype) == "Int64"


def test_one_vocabulary_of_methods_m_and_period():
    from rbrlg.estimators import METHOD_NAMES

    rec = rbrlg.simulate_rate_table(160, seed=1)
    noise = rbrlg.NoiseModel(2.1e-8, 1.7e-8, 4.55e-10)
    a = rbrlg.analyze(rec.dtheta, rec.tau, noise=noise)
    p = rbrlg.plan(noise=noise, tau=rec.tau[:4], n=160)
    assert [r.method for r in p.rows] == list(METHOD_NAMES)  # the CLI's six, also by default
    for e in a.estimates:
        assert e.method in METHOD_NAMES and a.estimate(e.method) is e
    # m is the paper's M as optimal_m gives it, the same in analyze and plan, windows of whole periods
    assert a.estimate("moving_average").m == rbrlg.optimal_m(160, period=4) == p.row("moving_average").m
    noise_m = rbrlg.optimal_m(160, period=4, noise=noise, tau=rec.tau)
    assert a.estimate("moving_average_noise").m == noise_m == p.row("moving_average_noise").m
    assert (160 + 1 - noise_m) % 4 == 0
    # one bias period per record: the health check says the analysis's
    assert a.period == a.health.period == 4 and a.health.pattern == 2
    assert "bias period 4 (interval times repeat every 2)" in str(a.health)
    with pytest.raises(ValueError, match="contradicts"):
        rbrlg.analyze(rec.dtheta, rec.tau, period=3)
    with pytest.raises(KeyError):
        a.estimate("triangle")


def html_lines(page):
    """A page as the scan reads text: each table's head row a header line, its rows indented
    under it; other text a line per block."""
    from html.parser import HTMLParser

    class Lines(HTMLParser):
        def __init__(self):
            super().__init__()
            self.out, self.cell, self.row, self.head, self.skip = [], [], [], False, 0

        def handle_starttag(self, tag, attrs):
            if tag in ("style", "script", "pre"):
                self.skip += 1
            if tag == "tr":
                self.row, self.head = [], False
            if tag == "th":
                self.head = True

        def handle_endtag(self, tag):
            if tag in ("style", "script", "pre"):
                self.skip -= 1
            elif tag in ("td", "th"):
                self.row.append(" ".join(self.cell).strip())
                self.cell = []
            elif tag == "tr":
                self.out.append(("" if self.head else "  ") + "  ".join(self.row))
            elif tag in ("p", "h1", "h2", "h3", "li", "figcaption", "table"):
                text = " ".join(self.cell).strip()
                if text:
                    self.out.append(text)
                self.cell = []

        def handle_data(self, data):
            if not self.skip and data.strip():
                self.cell.append(data.strip())

    parser = Lines()
    parser.feed(page)
    return "\n".join(parser.out)


def test_html_reports_carry_units(tmp_path):
    from rbrlg.cli import main

    rec = rbrlg.simulate_rate_table(4000, seed=5)
    path = tmp_path / "rec.csv"
    rbrlg.save_record(path, dtheta=rec.dtheta, tau=rec.tau)
    assert main(["analyze", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    text = html_lines((tmp_path / "out" / "report.html").read_text())
    assert "Static rate" in text and bare_numbers(text) == []
    manifest = rbrlg.simulate_campaign(tmp_path / "c", units=3, seed=1)
    rbrlg.Campaign.from_toml(manifest).run(tmp_path / "c" / "out")
    for page in ("index.html", "unit-SN-0001.html"):
        text = html_lines((tmp_path / "c" / "out" / page).read_text())
        assert bare_numbers(text) == [], page
