"""Writes the five notebooks (run from the repository root: python notebooks/make_notebooks.py).
The committed .ipynb files are its output; CI executes them (tests/test_notebooks.py)."""

import nbformat as nbf


def notebook(cells):
    nb = nbf.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.cells = [nbf.v4.new_markdown_cell(c[3:]) if c.startswith("md:") else nbf.v4.new_code_cell(c.strip()) for c in cells]
    return nb


REPRODUCE = [
    """md:# Reproducing Zhan et al. (2009) with rbrlg

The paper (Acta Optica Sinica 29(11):3197) measures the static rate of a rate-biased ring laser
gyro with a moving average of M windows and shows that it reduces the quantization term. We do not
have its 12000-sample record, so we simulate the instrument (a gyro on a reversing rate table,
latched at a reference mark) with the noise of its Table 1 (RBRLG No. 1, experiment 1), and redo
Figs. 2-4 and Tables 1-2 next to the paper's numbers.""",
    """
import numpy as np
import matplotlib.pyplot as plt
import rbrlg
from rbrlg import plot
paper1, paper2 = rbrlg.PAPER_TABLE1[1, 1], rbrlg.PAPER_TABLE2[1, 1]
print("paper Table 1:", paper1.paper_form(), "  Table 2:", paper2.paper_form())
""",
    """md:## Figs. 2 and 3: the variance ratios of eq 13 and 14""",
    """
fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), layout="constrained")
plot.fig2_ratios_vs_m(100, ax=axes[0])
plot.fig3_ratios_vs_n(10, ax=axes[1]);
print("paper's rule net[(N+1)/3] at N = 100:", rbrlg.optimal_m(100, rule="paper"),
      "  exact integer optimum:", rbrlg.optimal_m(100))
""",
    """md:## A record like the paper's: 12000 mark passes of the rate-table instrument""",
    """
rec = rbrlg.simulate_rate_table(12000, bias_corr_time=1.0, seed=2009)
truth = rbrlg.NoiseModel(paper1.b2, paper1.sigma_r2, rec.latch_error_variance)
print("interval pattern (s):", np.round(rec.tau[:4] * 3600, 3), " record length (h):", round(rec.tau.sum(), 3))
print("latch error sigma_Q = %.4f arcsec (pulse %.3f arcsec, jitter %.0f ns)" % (
    np.sqrt(rec.latch_error_variance) * 3600, rec.pulse * 3600, rec.jitter * 1e9))
""",
    """md:## Tables 1 and 2: eq 5 fitted to the mean and to the moving average (M = 13, N = 40..160 step 4)""",
    """
ns = np.arange(40, 161, 4)
mean = rbrlg.variance_curve(rec.dtheta, rec.tau, ns)
ma = rbrlg.variance_curve(rec.dtheta, rec.tau, ns, method="moving_average", m=13)
t1 = rbrlg.fit_variance_model(mean.T, mean.variance, segments=mean.segments)
t2 = rbrlg.fit_variance_model(ma.T, ma.variance, segments=ma.segments)
print(f"{'':10} {'paper':34} {'simulated record':34}")
print(f"{'Table 1':10} {paper1.paper_form():34} {t1.paper_form():34}")
print(f"{'Table 2':10} {paper2.paper_form():34} {t2.paper_form():34}")
print(f"{'truth':10} {'':34} {truth.paper_form():34}")
print("1/T^2 term, Table 2 / Table 1: paper %.3f, simulated %.3f, eq 14 at N = 40: %.3f" % (
    paper2.sigma_q2 / paper1.sigma_q2, t2.sigma_q2 / t1.sigma_q2, rbrlg.ma_variance_ratios(40, 13)[1] ** 2))
""",
    """md:## Fig. 4: standard deviation against measuring time""",
    """
exact = rbrlg.fit_noise(ma)
plot.fig4_std_vs_time(mean, ma, mean_fit=t1, ma_fit=t2, exact_fit=exact, time_unit="s", time_scale=3600);
""",
    """md:## Why 0.3 and not 0.16? The exact design

The paper expected the 1/T² coefficient to fall to about 0.16 of the mean's and saw about 0.3; it
blamed fitting error, not-quite-white quantization and chance. The moving average's variance is
not of eq 5's form: with the exact regressors `a(N) = Σw²τ/(Σwτ)²`, `b(N) = Σ(Δw)²/(Σwτ)²` its
quantization part falls faster than 1/T² over N = 40..160 (0.157 at N = 40, 0.090 at N = 160), so
fitting eq 5 to it gives an *equivalent* coefficient. Fit eq 5 to the noise-free MA curve of the
true noise and the "equivalent" ratio comes out near the paper's observation, with no noise at all:""",
    """
noise_free = truth.b2 + truth.sigma_r2 * ma.design_a + truth.sigma_q2 * ma.design_b
eq = rbrlg.fit_variance_model(ma.T, noise_free)
print("eq 5 fitted to the noise-free MA curve:", eq.paper_form(), " -> 1/T^2 ratio %.3f" % (eq.sigma_q2 / truth.sigma_q2))
print("eq 14 over the range: %.3f .. %.3f" % (rbrlg.ma_variance_ratios(160, 13)[1] ** 2, rbrlg.ma_variance_ratios(40, 13)[1] ** 2))
print()
print("the exact-design fits return the physical noise from either curve:")
for name, c in (("mean", mean), ("moving average", ma)):
    f = rbrlg.fit_noise(c)
    print(f"  {name:15} sigma_r2 = {f.sigma_r2:.3g} ± {f.stderr[1]:.2g}   sigma_q2 = {f.sigma_q2:.3g} ± {f.stderr[2]:.2g}")
print(f"  {'truth':15} sigma_r2 = {truth.sigma_r2:.3g}             sigma_q2 = {truth.sigma_q2:.3g}")
""",
]

CHOOSING = [
    """md:# Choosing m and the estimator

Every estimator here is `Σ w·Δθ / Σ w·τ`; its exact variance under the paper's model is
`rbrlg.estimator_variance`. We compare the paper's rule for m, the exact optimum of eq 14, the m of
least total variance, the parabolic weights and the best linear unbiased estimator (BLUE), and
check the theory by Monte Carlo.""",
    """
import numpy as np
import matplotlib.pyplot as plt
import rbrlg
from rbrlg import plot
noise = rbrlg.PAPER_TABLE1[1, 1]
tau = 2.4 / 3600  # h
for n in (40, 100, 160):
    print(rbrlg.compare_estimators(n, tau, noise), end="\\n\\n")
""",
    """md:The paper's rule `net[(N+1)/3]` is not always the integer optimum of eq 14 (N ≡ 1 mod 3):""",
    """
print([(n, rbrlg.optimal_m(n, rule="paper"), rbrlg.optimal_m(n)) for n in range(30, 60) if n % 3 == 1])
""",
    """md:The total variance against m: the quantization term wants m near N/3, the random walk wants m small.""",
    """
n = 100
ms = np.arange(1, n + 1)
std = [np.sqrt(rbrlg.estimator_variance(rbrlg.weights(n, "moving_average", m=int(m)), tau, noise)) for m in ms]
blue = np.sqrt(rbrlg.estimator_variance(rbrlg.weights(n, "blue", noise=noise, tau=tau), tau, noise))
fig, ax = plt.subplots(figsize=(6.4, 4), layout="constrained")
ax.plot(ms, std, label="moving average")
ax.axhline(blue, color="C2", ls="--", label="BLUE")
ax.set(xlabel="m", ylabel="standard deviation (°/h)", title=f"N = {n}, τ = 2.4 s, Table 1 noise")
ax.legend();
plot.estimator_comparison(rbrlg.compare_estimators(n, tau, noise));
""",
    """md:## Monte Carlo check: ten thousand simulated records per estimator, every sample drawn""",
    """
res = rbrlg.monte_carlo(100, tau=tau, noise=noise, methods=["mean", "moving_average", "parabolic", "blue"],
                        m=rbrlg.optimal_m(100, noise=noise, tau=tau), reps=200_000, seed=1)
print(res)
assert all(abs(m.z) < 5 for m in res.methods)
""",
]

ANALYSE = [
    """md:# Analyse your record

Point `PATH` at your file: a CSV with a header naming the columns `tau,dtheta` (interval times and
RBRLG angle increments) or `t,theta` (mark pass times and cumulative angle), or a `.npy` (two
columns) / `.npz` (arrays `tau`, `dtheta`). Here we write a simulated record in arcseconds and
seconds first, so that the notebook runs anywhere.""",
    """
import os, tempfile
import numpy as np
import rbrlg
from rbrlg import plot
from rbrlg.report import format_analysis

PATH = os.path.join(tempfile.mkdtemp(), "my_record.csv")
sim = rbrlg.simulate_rate_table(12000, bias_corr_time=1.0, seed=7)
rbrlg.save_record(PATH, dtheta=sim.dtheta, tau=sim.tau, angle_unit="arcsec", time_unit="s")
print(open(PATH).read()[:200])
""",
    """
rec = rbrlg.load_record(PATH, angle_unit="arcsec", time_unit="s")   # -> degrees and hours
result = rbrlg.analyze(rec.dtheta, rec.tau)
print(format_analysis(result))
""",
    """
plot.fig4_std_vs_time(result.mean_curve, result.ma_curve, mean_fit=result.table1, ma_fit=result.table2,
                      exact_fit=result.noise, time_unit="s", time_scale=3600);
plot.allan(result.allan_taus, result.allan_adev, result.allan, time_unit="s", time_scale=3600);
""",
    """
best = result.estimate("BLUE")
print(f"static rate: {best.rate:.6f} ± {best.std:.1g} °/h  (simulated truth {rbrlg.PAPER_OMEGA0:.6f})")
""",
]

NORTH = [
    """md:# North finding with one RBRLG

The paper's motivation includes RBRLG north finders: the static rate of a horizontal sensitive
axis is the north component of the Earth rate, `Ωe cos(lat) cos(A)` plus the gyro bias. Turning
the case to several positions separates the two. Here: a dwell plan from a noise model, two- and
four-position fixes from simulated rate-table records, the azimuth error against dwell time for
the mean, the moving average and the BLUE, and what the better estimators save in minutes.""",
    """
import warnings
import numpy as np
import matplotlib.pyplot as plt
import rbrlg
LAT = 28.2                                   # the paper's site
noise = rbrlg.PAPER_TABLE1[1, 1]             # RBRLG No. 1, experiment 1
tau = np.array([2.4, 2.55, 2.4, 2.55]) / 3600  # the rate table's interval pattern, h
""",
    """md:## A dwell plan: 20 minutes, four positions, 30 s to turn the case""",
    """
for row in rbrlg.plan_north(20 / 60, positions=[0, 90, 180, 270], noise=noise, tau=tau, latitude=LAT,
                            transpose_time=30 / 3600):
    print(f"{row['method']:16} dwell {row['dwell'] * 60:5.2f} min  n {row['n']:4d}  "
          f"rate std {row['rate_std']:.2e} °/h  azimuth std {row['azimuth_std'] * 60:.3f} arcmin")
""",
    """md:## Two- and four-position fixes from simulated records

Two opposite positions see only `cos A`: the fix says which mirror azimuth fits as well.""",
    """
truth = 123.4
for positions in ([0, 180], [0, 90, 180, 270]):
    recs = rbrlg.simulate_north(truth, positions, latitude=LAT, n=480, noise=noise, seed=1, bias=0.8)
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        fix = rbrlg.north_from_records(recs, positions, latitude=LAT, noise=noise, method="blue")
    print(f"positions {positions}:  truth {truth} deg")
    print(fix)
    print()
""",
    """md:## Azimuth error against dwell time (four positions, 200 fixes per point)""",
    """
dwells = np.array([40, 80, 160, 320, 640])        # intervals per position
fig, ax = plt.subplots(figsize=(6.4, 4.4))
for method in ("mean", "moving_average", "blue"):
    rms, stated = [], []
    for n in dwells:
        err, std = [], []
        for k in range(200):
            az = (37.0 * k) % 360
            recs = rbrlg.simulate_north(az, [0, 90, 180, 270], latitude=LAT, n=int(n), noise=noise, seed=k)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                fix = rbrlg.north_from_records(recs, [0, 90, 180, 270], latitude=LAT, noise=noise, method=method)
            err.append((fix.azimuth - az + 180) % 360 - 180)
            std.append(fix.azimuth_std)
        rms.append(np.sqrt(np.mean(np.square(err))))
        stated.append(np.mean(std))
    t = dwells * tau.mean() * 60 * 4
    line, = ax.loglog(t, np.array(rms) * 60, "o-", label=f"{method}: simulated rms")
    ax.loglog(t, np.array(stated) * 60, "--", color=line.get_color(), label=f"{method}: stated std")
ax.set_xlabel("measuring time, four positions (min)")
ax.set_ylabel("azimuth error (arcmin)")
ax.legend(fontsize=8);
""",
    """md:## Minutes saved at a given accuracy

The least dwell per position at which each estimator's azimuth std reaches 1 arcmin (B² left
out: the fix solves for a common bias), from the exact variances.""",
    """
c = rbrlg.EARTH_RATE * np.cos(np.radians(LAT))
target_rate_std = np.radians(1 / 60) * c * np.sqrt(2)   # four positions: std(A) = s / (c sqrt 2)
p = rbrlg.plan(target_rate_std, noise=noise, tau=tau, include_b2=False,
               methods=["mean", "moving_average_paper", "moving_average", "blue"])
mean_time = p.row("mean").T
for r in p.rows:
    print(f"{r.method:22} {4 * r.T * 60:6.2f} min of measuring  ({4 * (mean_time - r.T) * 60:5.2f} min saved)")
""",
]

CALIBRATE = [
    """md:# Calibrating the gyro: scale factor, temperature model, turn-on repeatability, budget

The paper names three error sources of a static rate: the constant bias (from a position change
or a temperature model), the scale-factor error, and the random drift it treats. Here a gyro of
known truth (`rbrlg.GyroModel`) is calibrated the way a lab does it (IEEE Std 647): a rate-table
test, a temperature soak and repeated turn-ons. The calibration then corrects a new measurement,
with its GUM uncertainty budget.""",
    """
import numpy as np
import matplotlib.pyplot as plt
import rbrlg
from rbrlg import plot
from rbrlg.calibration import simulate_test

gyro = rbrlg.GyroModel(k=1.00002, bias=0.3, asymmetry_ppm=0.0, temperature_coefficients=(2e-3, 1e-5),
                       turn_on_std=2e-4, noise=rbrlg.NoiseModel(0, 1.7e-8, 4.55e-10), seed=7)
pattern = np.array([2.4, 2.55, 2.4, 2.55]) / 3600          # h: the rate table's mark passes
tau = np.resize(pattern, 2000)                                # 2000 intervals, 83 min a record
gyro
""",
    """md:## 1. Scale factor from a rate-table test

One static record per table rate; each record's rate is the BLUE on its own noise, with its U.
The line `output = k input + bias` is weighted by those uncertainties; nonlinearity and
asymmetry are in ppm of the full-scale output.""",
    """
rates = np.array([-300.0, -100.0, -30.0, 30.0, 100.0, 300.0])         # deg/h
records = [(simulate_test(gyro, 2000, tau=tau, input_rate=w, seed=i), tau) for i, w in enumerate(rates)]
sf = rbrlg.scale_factor(records, rates)
print(sf)
plot.scale_factor_residuals(sf);
""",
    """md:## 2. The bias against temperature

A soak: the temperature steps from -10 to 50 degC, one 600-interval record per step (the gyro
static, no input). `temperature_model` picks the polynomial order by an F test.""",
    """
temps = np.linspace(-10.0, 50.0, 7)
ts = np.resize(pattern, 600)
est = [rbrlg.analyze(simulate_test(gyro, 600, tau=ts, temperature=T, seed=100 + j), ts).estimate("BLUE")
       for j, T in enumerate(temps)]
tm = rbrlg.temperature_model([e.rate for e in est], [e.u for e in est], temps, bias_dof=[e.dof for e in est])
print(tm)
print("true coefficients about 20 degC (this turn-on's bias included):",
      round(0.3 + gyro.turn_on(0) + 2e-3 * (20 - 25) + 1e-5 * 25, 6), 2e-3 + 2e-5 * (20 - 25), 1e-5)
plot.temperature_model(tm);
""",
    """md:A long record with a temperature column is cut into segments by
`rbrlg.temperature_segments`, which gives each segment's bias, its uncertainty and its dT/dt:""",
    """
ramp = np.linspace(0.0, 50.0, 8000)
long = simulate_test(gyro, 8000, tau=np.resize(pattern, 8000), temperature=ramp, seed=5)
seg = rbrlg.temperature_segments(long, np.resize(pattern, 8000), ramp, segments=8)
print(np.round(seg.temperature, 2), np.round(seg.bias, 5))
print(seg.model())
""",
    """md:## 3. Turn-on repeatability

Five turn-ons, three bias estimates each: the run-to-run spread is the B² one record never sees.""",
    """
ts = np.resize(pattern, 800)
runs = [[rbrlg.analyze(simulate_test(gyro, 800, tau=ts, run=r, seed=1000 * r + j), ts).estimate("BLUE").rate
         for j in range(3)] for r in range(1, 6)]
rep = rbrlg.bias_repeatability(runs)
print(rep)
print("true run-to-run sd:", gyro.turn_on_std)
""",
    """md:## 4. The calibration file, and a corrected rate with its budget

The measurement: a new turn-on, 150 deg/h on the table, at 33 degC.""",
    """
cal = rbrlg.Calibration(scale_factor=sf, temperature=tm, repeatability=rep, serial="SN-0007")
import os, tempfile
path = os.path.join(tempfile.mkdtemp(), "calibration.json")   # your lab's folder, in practice
cal.save(path)
cal = rbrlg.Calibration.load(path)
d = simulate_test(gyro, 2000, tau=tau, input_rate=150.0, temperature=33.0, run=42, seed=99)
a = rbrlg.analyze(d, tau, calibration=cal, temperature=33.0)
print(a.budget)
print(f"error {a.budget.value - 150.0:+.2e} deg/h against U {a.budget.U:.2e} deg/h")
""",
    """
a.budget   # the same table as HTML
""",
    """md:## 5. Does the budget's U cover?

Forty more calibrations of gyros of this kind, each with its own turn-ons and noise (the test
suite does 1000: 95.2 %). Each point is a corrected rate's error with its U.""",
    """
errors, Us = [], []
for i in range(40):
    g = rbrlg.GyroModel(k=1.00002, bias=0.3, temperature_coefficients=(2e-3, 1e-5), turn_on_std=2e-4,
                        noise=gyro.noise, seed=500 + i)
    sf_i = rbrlg.scale_factor([(simulate_test(g, 2000, tau=tau, input_rate=w, seed=10 * i + j), tau)
                               for j, w in enumerate(rates)], rates)
    ts = np.resize(pattern, 600)
    e = [rbrlg.analyze(simulate_test(g, 600, tau=ts, temperature=T, seed=7000 + 10 * i + j), ts).estimate("BLUE")
         for j, T in enumerate(temps)]
    tm_i = rbrlg.temperature_model([x.rate for x in e], [x.u for x in e], temps, bias_dof=[x.dof for x in e])
    rng = np.random.default_rng(i)
    rep_i = rbrlg.bias_repeatability([rng.normal(g.bias + g.turn_on(r), e[4].u, 3) for r in range(1, 6)])
    cal_i = rbrlg.Calibration(scale_factor=sf_i, temperature=tm_i, repeatability=rep_i)
    m = simulate_test(g, 2000, tau=tau, input_rate=150.0, temperature=20.0, run=99, seed=9000 + i)
    b = rbrlg.analyze(m, tau, calibration=cal_i, temperature=20.0).budget
    errors.append(b.value - 150.0)
    Us.append(b.U)
errors, Us = np.array(errors), np.array(Us)
fig, ax = plt.subplots(figsize=(7, 3.6), layout="constrained")
ax.errorbar(np.arange(40), errors * 1e3, yerr=Us * 1e3, fmt="o", capsize=2)
ax.axhline(0, color="k", lw=0.8)
ax.set_xlabel("calibration")
ax.set_ylabel("corrected rate - truth (mdeg/h), ± U")
print(f"inside U: {np.mean(np.abs(errors) <= Us):.0%} of 40")
""",
]

if __name__ == "__main__":
    import sys

    wanted = sys.argv[1:]  # names to write (default all; nbformat gives new cell ids each time)
    for name, cells in (("01_reproduce_the_paper", REPRODUCE), ("02_choosing_m_and_the_estimator", CHOOSING),
                        ("03_analyse_your_record", ANALYSE), ("04_north_finding", NORTH),
                        ("05_calibration", CALIBRATE)):
        if wanted and name not in wanted:
            continue
        nbf.write(notebook(cells), f"notebooks/{name}.ipynb")
