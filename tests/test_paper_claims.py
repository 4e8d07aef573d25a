"""The paper's four claims, judged by the criteria ``so3control reproduce`` uses (imported from
``reproduce.CRITERIA``, so the tests and the report cannot disagree): with the printed gains 1 and 3
hold and 2 and 4 do not; with Levant's differentiator gains all four hold (EQUATIONS.md). After the
transient the results depend on round-off through the sign function, so every check is a band,
never a digit."""

import numpy as np
import pytest

from so3control.apps.reproduce import CRITERIA, ONSET, PRESETS, evaluate_claims
from so3control.loop import metrics as M
from so3control.loop import scenario as sc

C = CRITERIA
HOLDS = {"paper": {1: True, 2: False, 3: True, 4: False}, "levant": {1: True, 2: True, 3: True, 4: True}}


@pytest.fixture(scope="module")
def runs():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        base = sc.load("paper")
        out = {}
        for preset in PRESETS:
            s = base.with_overrides({"controller.preset": preset})
            out[preset] = (s.run(), s.run(dt=s.dt / 4))  # reproduce's 4x step refinement
    return out


def eR(res):
    return np.linalg.norm(res.e_R, axis=1)


@pytest.mark.parametrize("preset", PRESETS)
def test_claims_hold_as_the_readme_says(runs, preset):
    res, fine = runs[preset]
    claims = evaluate_claims(res, [res, fine], res.info["dt"])
    assert {c.number: bool(c.holds) for c in claims} == HOLDS[preset], [c.value for c in claims]


@pytest.mark.parametrize("preset", PRESETS)
def test_claim1_exponential_convergence_before_the_disturbance(runs, preset):
    res = runs[preset][0]
    e, t = eR(res), res.t
    assert e[0] == pytest.approx(np.sin(np.radians(38.2)), abs=2e-3)
    assert M.max_abs(t, e, C.late_window) < C.late_ratio * e[0]
    # decays (positive rate) from the first time below half the initial error
    start = t[np.argmax(e < C.fit_start_ratio * e[0])]
    assert M.exponential_rate(t, e, (start, start + 1.0)) > 0


def test_claim2_degradation_only_with_levant_gains(runs):
    peak = {p: M.max_abs(r.t, eR(r), (ONSET, None)) / eR(r)[0] for p, (r, _) in runs.items()}
    assert peak["levant"] <= C.peak_ratio  # hardly any degradation
    assert peak["paper"] > C.peak_ratio  # visible: 2° against 38° in the paper's own Fig. 1 scale


@pytest.mark.parametrize("preset", PRESETS)
def test_claim3_tau_and_dtau_continuous(runs, preset):
    coarse, fine = (r.loop_metrics for r in runs[preset])
    # tau is Lipschitz: its largest per-step change scales with dt (4x smaller step)
    assert fine["max_tau_jump"] / coarse["max_tau_jump"] <= C.tau_jump_ratio
    # dtau/dt has cusps (sig(z, 3/7)) but no jumps: its largest per-step change shrinks, ~4^(-3/7)
    assert fine["max_dtau_jump"] / coarse["max_dtau_jump"] <= C.dtau_jump_ratio
    # reproduce measures it after the onset, where the start-up transient no longer sets it
    assert fine["max_tau_jump_after_onset"] / coarse["max_tau_jump_after_onset"] <= C.tau_jump_ratio
    assert fine["max_dtau_jump_after_onset"] / coarse["max_dtau_jump_after_onset"] <= C.dtau_jump_ratio


def test_claim3_after_the_onset_tells_the_presets_apart_where_the_whole_run_cannot(runs):
    """Over the whole run the largest dτ/dt step is the start-up transient's, the same for either
    preset (the differentiator's gains do not act there); after the onset the printed gains' is
    about twice Levant's (their estimate lags d, so the law works harder)."""
    whole = {p: r.loop_metrics["max_dtau_jump"] for p, (r, _) in runs.items()}
    after = {p: r.loop_metrics["max_dtau_jump_after_onset"] for p, (r, _) in runs.items()}
    assert whole["paper"] == pytest.approx(whole["levant"], rel=1e-3)
    assert 1.5 < after["paper"] / after["levant"] < 2.5


def test_the_jumps_after_the_onset_are_those_of_a_full_rate_log():
    """max_tau_jump_after_onset and max_dtau_jump_after_onset, accumulated in the compiled loop,
    against the step-to-step changes of a log written at every step (a short run: onset at 0.3 s)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = sc.load("paper").with_overrides({"controller.preset": "levant", "disturbance.0.onset": 0.3,
                                             "simulation.duration": 0.6, "simulation.dt": 1e-3})
        r = s.run(log_interval=1e-3)
    t, after = r.t, r.t >= 0.3
    k = np.nonzero(after)[0]
    k = k[k > 0]  # the change into each step at or after the onset
    jt = np.max(np.abs(r.tau[k] - r.tau[k - 1]))
    jd = np.max(np.abs(r.dtau[k] - r.dtau[k - 1]))
    lm = r.loop_metrics
    assert lm["max_tau_jump_after_onset"] == pytest.approx(jt, rel=1e-9)
    assert lm["max_dtau_jump_after_onset"] == pytest.approx(jd, rel=1e-9)
    assert lm["max_tau_jump_after_onset"] < lm["max_tau_jump"] and len(t) == 601


def test_claim4_estimate_tracks_only_with_levant_gains(runs):
    w = (C.estimate_from, None)
    err = {p: M.estimation_error_rms(r.t, r.d, r.dhat, w) / M.rms(r.t, r.d, w) for p, (r, _) in runs.items()}
    assert err["levant"] <= C.estimate_ratio
    assert err["paper"] > C.estimate_ratio  # the printed k_b = k_c = 0.01 cannot follow d = 0.1 sin(πt)


def test_printed_differentiator_is_rate_limited_as_the_errata_say(runs):
    # e moves at most k_c·L = 0.01 per second, so d̄ stays far below the amplitude 0.1 for a while
    r = runs["paper"][0]
    m = (r.t > 10.0) & (r.t < 12.0)
    assert np.max(np.abs(r.dhat[m])) < 0.05


def test_raw_printed_matrix_converges_to_its_nearest_rotation(quiet):
    """Errata (35): a controller fed the raw (non-rotation) matrix converges to its polar factor."""
    from so3control import ContinuousSMC, simulate
    from so3control.geometry import so3
    from tests.conftest import J_PAPER, RD_PRINTED

    class Raw:
        def evaluate(self, t):
            z = np.zeros(3)
            return RD_PRINTED, z, z, z

    r = simulate(ContinuousSMC(J_PAPER, "levant"), Raw(), J=J_PAPER, dt=1e-4, duration=8.0, log_interval=8.0)
    assert so3.rotation_angle(r.final_R.T @ so3.nearest_rotation(RD_PRINTED)) < 1e-5
