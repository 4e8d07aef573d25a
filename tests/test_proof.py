"""Theorem 1's proof checked in the loop (``so3control.components.monitor``) and across runs
(``so3control.apps.proof``).

The paper's scenario (EQUATIONS.md): with Levant's differentiator gains the three steps hold before
and after the disturbance onset, with the printed gains step 1 fails once d = 0.1 sin(πt) starts.
Each test can fail: the derivative checks against finite differences of a full-rate log, the
monitor's times against those recomputed from that log, the bound (34) against the logged Ψ, the
measured orders against Levant's."""

import math
import warnings

import numpy as np
import pytest

from so3control.apps import proof
from so3control.components import monitor
from so3control.exceptions import InputError
from so3control.loop import scenario as sc
from so3control.loop.simulator import METRIC_NAMES

DT = 1e-4


@pytest.fixture(scope="module")
def paper():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sc.load("paper")


@pytest.fixture(scope="module")
def levant(paper):
    return paper.with_overrides({"controller.preset": "levant"})


@pytest.fixture(scope="module")
def levant_run(levant):
    """20 s, logged at every step."""
    return levant.run(log_interval=DT)


@pytest.fixture(scope="module")
def paper_run(paper):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return paper.run()


def _z(res, g):
    """z = x2 + d̄ of (16) from the logged s and x1: sig(z, a/b) = s − k_o x1."""
    w = res.s - g.k_o * res.x1
    return np.sign(w) * np.abs(w) ** (g.b / g.a)


# -- derivatives of the Lyapunov functions, against finite differences -------------------------


def test_V_o_derivative_is_27_after_t1(levant_run, levant):
    """(26)-(27): with d̃ = 0, d/dt ½ s_i² = −k_o ρ_i |s_i|^(ξ+1), ρ_i = (a/b)|z_i|^(a/b − 1); checked per
    axis by central differences of the logged s over the reaching phase (d̃ ≤ 1e-7 there)."""
    g = levant.controller.gains
    r = levant_run
    m = (r.t > 0.02) & (r.t < levant_run.loop_metrics["proof_t2"] - 0.02)
    i = np.nonzero(m)[0]
    half_s2 = 0.5 * r.s**2
    fd = (half_s2[i + 1] - half_s2[i - 1]) / (r.t[i + 1] - r.t[i - 1])[:, None]
    rho = (g.a / g.b) * np.abs(_z(r, g)[i]) ** (g.a / g.b - 1.0)
    claimed = -g.k_o * rho * np.abs(r.s[i]) ** (g.xi + 1.0)
    big = np.abs(claimed) > 1e-3 * np.abs(claimed).max()  # away from z = 0 (ρ = 0, a cusp)
    rel = np.abs(fd[big] - claimed[big]) / np.abs(claimed[big])
    assert np.median(rel) < 1e-4
    assert np.quantile(rel, 0.95) < 1e-2
    assert (fd[big] <= 0.0).mean() > 0.99  # V_o decreases (29)


def test_psi_derivative_8_and_34(levant_run, levant):
    """(8): dΨ/dt = e_R · e_Omega; (33) with the residual x1: = −k1 e_Rᵀ J⁻¹ e_R + e_Rᵀ J⁻¹ x1, both against
    central differences of the logged Ψ over the convergence (Ψ > 1e-6)."""
    r = levant_run
    k1 = levant.controller.gains.k1
    Jinv = np.linalg.inv(levant.controller.J_law)
    i = np.nonzero((r.psi > 1e-6) & (r.t > 0.01) & (r.t < 9.0))[0]
    fd = (r.psi[i + 1] - r.psi[i - 1]) / (r.t[i + 1] - r.t[i - 1])
    eq8 = np.sum(r.e_R[i] * r.e_Omega[i], axis=1)
    eq33 = np.einsum("ni,ij,nj->n", r.e_R[i], Jinv, r.x1[i] - k1 * r.e_R[i])
    scale = np.abs(fd).max()
    assert np.abs(fd - eq8).max() < 1e-5 * scale
    assert np.abs(fd - eq33).max() < 1e-5 * scale


# -- the steps on the paper's scenario -----------------------------------------------------------


def test_step1_levant_reconverges_paper_does_not(levant_run, paper_run):
    lv, pp = levant_run.loop_metrics, paper_run.loop_metrics
    for lm in (lv, pp):  # d = 0 before the onset: d̄ stays within tolerance from the start
        assert lm["proof_t1"] == 0.0
        assert 0.0 < lm["proof_t2"] < lm["proof_t3"] < 2.0
    assert 0.0 < lv["proof_t1_after_onset"] < 2.0
    assert lv["proof_t1_after_onset"] < lv["proof_t2_after_onset"] <= lv["proof_t3_after_onset"] < 5.0
    assert lv["proof_max_d_error_after_onset"] < 0.05
    # the printed gains: |d̄ − d| leaves its tolerance at the onset and never comes back
    assert math.isnan(pp["proof_t1_after_onset"])
    assert pp["proof_first_d_exceed_after_onset"] < 0.01
    assert pp["proof_max_d_error_after_onset"] > 0.1  # the size of d itself (0.1 per axis)
    assert math.isnan(pp["proof_t2_after_onset"]) and math.isnan(pp["proof_t3_after_onset"])


def test_V_o_and_psi_decrease_after_t1_levant(levant_run):
    lm = levant_run.loop_metrics
    for sfx in ("", "_after_onset"):
        assert lm[f"proof_V_o_increase_fraction{sfx}"] < 0.01
        assert lm[f"proof_psi_increase_fraction_after_t3{sfx}"] < 0.01


def test_rate_bound_holds_after_t3_levant(levant_run, levant):
    """(34): Ψ(t) ≤ Ψ(t₃) exp(−∫k2), from the monitor and again from the logged Ψ."""
    lm, r = levant_run.loop_metrics, levant_run
    assert lm["proof_psi_bound_excess"] <= monitor.BOUND_SLACK
    assert lm["proof_psi_rate"] >= lm["proof_psi_rate_bound"]
    k2_gain = levant.controller.gains.k1 / np.linalg.eigvalsh(levant.controller.J_law).max()
    assert lm["proof_k2_min"] == pytest.approx(2.0 * k2_gain, rel=1e-3)  # Ψ(t₃) ≪ 1
    t3 = lm["proof_t3"]
    m = (r.t >= t3) & (r.psi > 1e-10) & (r.t < 10.0)
    t, psi = r.t[m], r.psi[m]
    assert len(t) > 100
    k2 = k2_gain * (2.0 - psi)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (k2[1:] + k2[:-1]) * np.diff(t))])
    assert np.all(np.log(psi) - np.log(psi[0]) + integral <= monitor.BOUND_SLACK)
    # the measured rate is the log's too
    rate = -np.polyfit(t, np.log(psi), 1)[0]
    assert rate == pytest.approx(lm["proof_psi_rate"], rel=0.1)


def test_monitor_times_match_the_log(levant):
    """The monitor's t₁, t₂, t₃ against those recomputed from a log of the same run, within one log
    interval, before and after the onset."""
    res = levant.run(duration=14.0, log_interval=10 * DT)
    lm = res.loop_metrics
    for window, sfx in (("before", ""), ("after", "_after_onset")):
        from_log = proof.times_from_log(res, window)
        for name, v in zip(("t1", "t2", "t3"), from_log):
            mine = lm[f"proof_{name}{sfx}"]
            assert math.isfinite(mine) == math.isfinite(v), (window, name, mine, v)
            if math.isfinite(v):
                assert abs(mine - v) <= 10 * DT + 1e-9, (window, name, mine, v)
    assert math.isfinite(lm["proof_t3_after_onset"])


def test_default_tolerances_have_their_margin(levant_run):
    """monitor.default_tolerances claims 20× or more over the steady errors at the step."""
    r = levant_run
    tol = r.info["monitor"]
    m = r.t >= proof.STEADY_FROM
    assert np.linalg.norm(r.dhat[m] - r.d[m], axis=1).max() * 20 <= tol["tol_d"]
    assert np.linalg.norm(r.s[m], axis=1).max() * 20 <= tol["tol_s"]
    assert np.linalg.norm(r.x1[m], axis=1).max() * 20 <= tol["tol_x1"]
    assert tol["tol_d"] == pytest.approx(monitor.TOL_D_GAIN * DT**2)


# -- Levant's accuracy and the reaching times ---------------------------------------------------


def test_levant_order(levant):
    """Levant (2003): |d̄ − d| = O(τ²). Sampled, against d at mid-period, and in continuous time with the
    RK4 step as τ; against d at the sample the Euler step's half-period lead makes it first order."""
    a = proof.levant_accuracy(levant)
    assert len(a.periods) >= 3 and len(a.steps) >= 3
    assert abs(a.sampled_order_mid - proof.LEVANT_ORDER) < 0.3
    assert abs(a.continuous_order - proof.LEVANT_ORDER) < 0.2
    assert abs(a.sampled_order - 1.0) < 0.2
    # the lead: ½ T max|ḋ| per axis, |ḋ| ≤ 0.1π, three axes
    for T, e in zip(a.periods, a.sampled_error):
        assert e == pytest.approx(0.5 * T * 0.1 * math.pi * math.sqrt(3.0), rel=0.2)


def test_reaching_times_shrink_with_k_o(levant):
    g = proof.reaching_grid(levant, k_o=(4.0, 8.0, 16.0), dt=2e-4, duration=4.0)
    assert all(math.isfinite(x) for x in g.t2 + g.t3)
    assert list(g.t2) == sorted(g.t2, reverse=True)
    assert list(g.t3) == sorted(g.t3, reverse=True)
    assert abs(g.manifold_exponent - g.theory_manifold_exponent) < 0.15


# -- the hook and its settings ----------------------------------------------------------------------


def test_controllers_without_a_monitor_give_nan(paper):
    res = paper.with_overrides({"controller.type": "geometric_pd", "controller.preset": None}).run(duration=1.0)
    proof_keys = [k for k in METRIC_NAMES if k.startswith("proof_")]
    assert proof_keys == list(monitor.METRIC_NAMES)
    assert all(math.isnan(res.loop_metrics[k]) for k in proof_keys)
    assert np.all(np.isnan(res.s)) and np.all(np.isnan(res.x1))
    assert "monitor" not in res.info


def test_sampled_monitor_runs_at_the_samples(levant):
    res = levant.with_overrides({"simulation.control": "sampled", "simulation.control_rate_hz": 500.0}).run()
    lm = res.loop_metrics
    assert res.info["monitor"]["tol_d"] == pytest.approx(monitor.TOL_D_GAIN * 2e-3**2)
    assert 0.0 < lm["proof_t1_after_onset"] < 2.0 and math.isfinite(lm["proof_t3_after_onset"])


def test_proof_section(paper):
    s = paper.with_overrides({"proof": {"tol_d": 1.0}})
    assert sc.loads(s.to_toml()) == s
    assert s.proof.tol_d == 1.0 and s.proof.tol_s is None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = s.run(duration=12.0)
    # a tolerance above the size of d: even the printed gains "hold" step 1 after the onset
    assert res.loop_metrics["proof_t1_after_onset"] == 0.0
    assert res.info["monitor"]["tol_s"] == pytest.approx(monitor.TOL_S_GAIN * DT**2)
    with pytest.raises(InputError, match="proof.tol_q.*tol_"):
        paper.with_overrides({"proof": {"tol_q": 1.0}})
    with pytest.raises(InputError, match="proof.tol_x1"):
        paper.with_overrides({"proof": {"tol_x1": -1.0}})


def test_sweep_report_counts_the_steps():
    """The sweep report's Theorem 1 section counts, per initial-angle bin, the trials whose t_i are finite
    and whose Ψ stays under the bound (34)."""
    import pyarrow as pa

    from so3control.apps.sweep.report import _theorem_section, angle_bins, theorem_counts

    n = 6
    nan = math.nan
    cols = {name: [nan] * n for name in METRIC_NAMES}
    cols["initial_error_deg"] = [10.0, 10.0, 10.0, 170.0, 170.0, 170.0]
    cols["proof_max_s"] = [1.0] * n
    cols["proof_t1"] = [0.0, 0.0, nan, 0.0, 0.0, 0.0]
    cols["proof_t2"] = [0.3, nan, nan, 0.3, 0.3, 0.3]
    cols["proof_t3"] = [0.7, nan, nan, 0.7, 0.7, nan]
    cols["proof_psi_rate"] = [20.0, nan, nan, 16.0, 15.0, nan]
    cols["proof_psi_rate_bound"] = [16.0, nan, nan, 16.0, 16.0, nan]
    cols["proof_psi_bound_excess"] = [0.0, nan, nan, 0.001, 0.5, nan]
    table = pa.table(cols)
    lo = np.array(cols["initial_error_deg"]) < 90
    assert theorem_counts(table, lo) == {"step 1: d̄ → d": 2, "step 2: s → 0": 1, "step 3: x1 → 0": 1,
                                          "rate ≥ k2": 1, "rate measured": 1}
    assert theorem_counts(table, ~lo) == {"step 1: d̄ → d": 3, "step 2: s → 0": 3, "step 3: x1 → 0": 2,
                                           "rate ≥ k2": 1, "rate measured": 2}
    text = "\n".join(_theorem_section(table, angle_bins(np.array(cols["initial_error_deg"])), has_onset=False))
    assert "| all | 6 | 5 (83.3 %) | 4 (66.7 %) | 3 (50.0 %) | 2 of 3 |" in text
    cols["proof_max_s"] = [nan] * n  # a controller without the monitor: no section
    assert _theorem_section(pa.table(cols), [], has_onset=False) == []
