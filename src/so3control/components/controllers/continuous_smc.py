"""The paper's continuous sliding-mode attitude controller, as corrected in EQUATIONS.md.

Symbols, with the paper's equation numbers:

=============  =====  ==================================================================
symbol         eq.    meaning
=============  =====  ==================================================================
R_c, Ξ         (13)   R_c = Rᵀ R_d,  Ξ = tr(R_c) I − R_c
e_R, e_Omega   (2)    attitude and rate errors (``attitude_error``)
x1             (9)    J e_Omega + k1 e_R, the first-order sliding variable
f_s, x2        (11)   x2 = dx1/dt − d = tau + f_s
G, H           (12)   d f_s/dt = G + H dOmega/dt  (the paper's f_o, f_tau, f_d regrouped)
x̄1, d̄, e       (15)   the Levant differentiator's states (``differentiator``)
z, s           (16)   z = x2 + d̄,  s = sig(z, a/b) + k_o x1
U              (18)   the sliding-mode term
dtau/dt        (17)   U − G − H J⁻¹ (tau + d̄ − Omega × J Omega)   [(17) with (19) corrected]
=============  =====  ==================================================================

The controller's state is c = (tau, x̄1, d̄, e), 12 entries; tau is a state, the law gives its
derivative. Initial state: tau = 0, x̄1 = x1(0), d̄ = e = 0. Where the actuators cannot deliver
tau (saturation, a mixer, motor lag), x2 and (17) use the torque actually applied
(``tau_applied``): the differentiator then estimates the disturbance alone, as (14) assumes. The
paper has no anti-windup for the integrated torque; ``k_aw`` (default 0, the paper's law) adds one.

The law writes s (16) and x1 (9) into ``aux[6:12]`` for its monitor, ``monitor.theorem1_monitor``,
which checks the steps of Theorem 1's proof in the loop (results ``proof_*`` in ``loop_metrics``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from so3control._jit import jit, jit_inline
from so3control.components import monitor
from so3control.components.controllers.base import Controller, Gains
from so3control.components.differentiator import levant, levant_constants
from so3control.exceptions import InputError, warn
from so3control.geometry import _la
from so3control.geometry.attitude_error import e_Omega_t, e_R_t


@jit
def f_s_t(R, Omega, R_d, Omega_d, dOmega_d, J, k1):
    """f_s = (k1/2) Ξ e_Omega − Omega × J Omega + J (hat(Omega) R_c Omega_d − R_c dOmega_d) (11)."""
    R_c = _la.matTmul(R, R_d)
    W_c = _la.matvec(R_c, Omega_d)
    e_Omega = _la.sub(Omega, W_c)
    term1 = _la.scale(0.5 * k1, _la.matvec(_la.trace_minus(R_c), e_Omega))
    term2 = _la.cross(Omega, _la.matvec(J, Omega))
    term3 = _la.matvec(J, _la.sub(_la.cross(Omega, W_c), _la.matvec(R_c, dOmega_d)))
    return _la.add(_la.sub(term1, term2), term3)


@jit_inline  # numba inlines G_H_t, estimator_t and sliding_rate_t: at LLVM's threshold (_jit) they stay
# calls, and the paper's loop is 8-10 % slower (bench_core: 1.00x C against 1.08-1.10x)
def G_H_t(R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, J, k1):
    """G (3-vector) and H (3x3) with d f_s/dt = G + H dOmega/dt (12)-(13), corrected:

    H = (k1/2) Ξ − hat(Omega) J + hat(J Omega) − J hat(R_c Omega_d)
    G = (k1/2) [dΞ e_Omega + Ξ (Omega × R_c Omega_d − R_c dOmega_d)]
        + J (Omega × (dR_c Omega_d + R_c dOmega_d)) − J (dR_c dOmega_d + R_c ddOmega_d)
    with dR_c = −hat(Omega) R_c + R_c hat(Omega_d), dΞ = tr(dR_c) I − dR_c.
    """
    R_c = _la.matTmul(R, R_d)
    Xi = _la.trace_minus(R_c)
    W_c = _la.matvec(R_c, Omega_d)
    dW_c = _la.matvec(R_c, dOmega_d)
    e_Omega = _la.sub(Omega, W_c)
    hatW = _la.hat(Omega)
    dR_c = _la.msub(_la.matmul(R_c, _la.hat(Omega_d)), _la.matmul(hatW, R_c))
    dXi = _la.trace_minus(dR_c)
    H = _la.madd(
        _la.msub(_la.mscale(0.5 * k1, Xi), _la.matmul(hatW, J)),
        _la.msub(_la.hat(_la.matvec(J, Omega)), _la.matmul(J, _la.hat(W_c))),
    )
    g1 = _la.scale(0.5 * k1, _la.add(_la.matvec(dXi, e_Omega),
                                     _la.matvec(Xi, _la.sub(_la.cross(Omega, W_c), dW_c))))
    g2 = _la.matvec(J, _la.cross(Omega, _la.add(_la.matvec(dR_c, Omega_d), dW_c)))
    g3 = _la.matvec(J, _la.add(_la.matvec(dR_c, dOmega_d), _la.matvec(R_c, ddOmega_d)))
    return _la.sub(_la.add(g1, g2), g3), H


@jit
def x1_t(R, Omega, R_d, Omega_d, J, k1):
    """x1 = J e_Omega + k1 e_R (9)."""
    return _la.add(_la.matvec(J, e_Omega_t(R, R_d, Omega, Omega_d)), _la.scale(k1, e_R_t(R, R_d)))


@jit
def init_law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, p, c):
    """The initial state into c (12 entries): tau = 0, x̄1 = x1(0), d̄ = e = 0."""
    for i in range(12):
        c[i] = 0.0
    _la.store(c, 3, x1_t(R, Omega, R_d, Omega_d, p.J, p.k1))


@jit_inline
def estimator_t(R, Omega, R_d, Omega_d, dOmega_d, tau_a, xbar1, dbar, e, p):
    """The estimator half of the law: x1 (9), x2 = tau_a + f_s (11) and the differentiator (15) on them.
    Returns (x1, x2, dx̄1/dt, v1 = dd̄/dt, de/dt); p needs J, k1, kaL, kbL, kcL. The ablation
    ``ablation_estimator_pd`` runs this half alone."""
    x1 = x1_t(R, Omega, R_d, Omega_d, p.J, p.k1)
    x2 = _la.add(tau_a, f_s_t(R, Omega, R_d, Omega_d, dOmega_d, p.J, p.k1))  # (11)
    dxbar1, v1, de = levant(x1, x2, xbar1, dbar, e, p.kaL, p.kbL, p.kcL)  # (15)
    return x1, x2, dxbar1, v1, de


@jit_inline
def sliding_rate_t(R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau, tau_a, x1, x2, dbar, v1, p):
    """The terminal-sliding-mode half of the law: dtau/dt (16)-(19) for the estimate d̄ and its rate
    v1, and s (16). Returns (dtau/dt, s); p needs J, Jinv, k1, k_o, ab, xi, k_aw. The ablation
    ``ablation_sliding_only`` runs it with d̄ = v1 = 0."""
    J, k1, k_o = p.J, p.k1, p.k_o
    z = _la.add(x2, dbar)
    sig_z, sig_z_rest = _la.sig_pair3(z, p.ab)  # sig(z, a/b) and sig(z, 2 − a/b)
    s = _la.axpy(k_o, x1, sig_z)  # (16)
    U = _la.sub(
        _la.scale(-k_o / p.ab, sig_z_rest),  # (18)
        _la.add(_la.scale(k_o, _la.sig3(s, p.xi)), v1),
    )
    G, H = G_H_t(R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, J, k1)
    gyro = _la.cross(Omega, _la.matvec(J, Omega))
    # (17) with f_o + f_tau + f̄_d = G + H J⁻¹ (tau + d̄ − Omega × J Omega)
    dtau = _la.sub(U, _la.add(G, _la.matvec(H, _la.matvec(p.Jinv, _la.sub(_la.add(tau_a, dbar), gyro)))))
    # anti-windup (not in the paper; zero unless the actuators cannot deliver tau): pull the
    # integrated torque back to what is applied, so it cannot wind up while saturated
    dtau = _la.axpy(p.k_aw, _la.sub(tau_a, tau), dtau)
    return dtau, s


@jit
def law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    """Torque tau (the state), and d/dt of (tau, x̄1, d̄, e) into dc, by (15)-(19): the estimator
    half (``estimator_t``) feeding the sliding-mode half (``sliding_rate_t``)."""
    tau = _la.vec_at(c, 0)  # the commanded torque, a state
    tau_a = tau_applied  # the torque the body receives (= tau without actuator limits)
    dbar = _la.vec_at(c, 6)
    x1, x2, dxbar1, v1, de = estimator_t(R, Omega, R_d, Omega_d, dOmega_d, tau_a, _la.vec_at(c, 3), dbar,
                                         _la.vec_at(c, 9), p)
    dtau, s = sliding_rate_t(R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau, tau_a, x1, x2, dbar, v1, p)

    _la.store(dc, 0, dtau)
    _la.store(dc, 3, dxbar1)
    _la.store(dc, 6, v1)
    _la.store(dc, 9, de)
    _la.store(aux, 0, dtau)
    _la.store(aux, 3, dbar)
    _la.store(aux, 6, s)  # for the monitor of Theorem 1 (``monitor``)
    _la.store(aux, 9, x1)
    return tau


def check_sliding_gains(g) -> None:
    """The rules on a, b, ξ of (16), (18), for the gains of this law and of its ablation."""
    for name in ("a", "b"):
        v = getattr(g, name)
        if v != int(v) or v <= 0 or int(v) % 2 == 0:
            raise InputError(f"`gains.{name}` must be a positive odd integer, got {v:g} "
                             "(e.g. a = 11, b = 7 as in the paper)")
    if not 1.0 < g.a / g.b < 2.0:
        raise InputError(f"`gains.a`/`gains.b` must lie in (1, 2), got {g.a:g}/{g.b:g} = "
                         f"{g.a / g.b:.3g}; e.g. a = 11, b = 7")
    if not 0.0 < g.xi < 1.0:
        raise InputError(f"`gains.xi` must lie in (0, 1), got {g.xi:g}; the paper uses 0.5")


def check_levant_gains(g) -> None:
    if g.k_c <= 1.0:
        warn(f"`gains.k_c` = {g.k_c:g} ≤ 1: Levant's differentiator needs k_c > 1 to converge "
             "(the paper's printed preset has 0.01; Levant's standard value is 1.1)")


@dataclasses.dataclass(frozen=True)
class ContinuousSMCGains(Gains):
    """Gains of (9), (15), (16), (18); a, b are odd integers with 1 < a/b < 2, 0 < ξ < 1."""

    k1: float  # (9) weight of e_R in x1 [N·m·s/rad... per unit e_R]
    k_o: float  # (16), (18)
    a: float  # (16) numerator of the power a/b
    b: float  # (16) denominator
    xi: float  # (18) power ξ of s
    k_a: float  # (15) differentiator gains
    k_b: float
    k_c: float
    L: float  # (15) bound on |d²d/dt²| [N·m/s²]
    k_aw: float = 0.0  # anti-windup rate [1/s] (not in the paper; acts only when tau_applied ≠ tau)

    def __post_init__(self):
        self._validate(positive=("k1", "k_o", "k_a", "k_b", "k_c", "L"), nonnegative=("k_aw",))
        check_sliding_gains(self)
        check_levant_gains(self)

_PAPER = dict(k1=1.2, k_o=8.0, a=11, b=7, xi=0.5, k_a=2.5, k_b=0.01, k_c=0.01, L=1.0)


class ContinuousSMC(Controller):
    """The paper's controller: Levant differentiator (15) + terminal sliding mode on dtau/dt (17).

    Presets: ``paper``, the gains printed in (36); ``levant``, the same with Levant's standard
    differentiator gains k_a = 2, k_b = 1.5, k_c = 1.1, which let d̄ track d.
    """

    name = "continuous_smc"
    law = law
    init_law = init_law  # the initial state, compiled (and exported to C with the law)
    state_size = 12
    torque_state_index = 0
    GainsType = ContinuousSMCGains
    DERIVED = ("ab", "kaL", "kbL", "kcL")
    PRESETS = {"paper": _PAPER, "levant": {**_PAPER, "k_a": 2.0, "k_b": 1.5, "k_c": 1.1}}
    DEFAULT_PRESET = "levant"
    GAINS_SOURCE = {"paper": "every gain as printed in the paper's (36)",
                    "levant": "k1, k_o, a, b, ξ, L from the paper's (36); the differentiator's k_a, k_b, k_c Levant's "
                              "standard (2, 1.5, 1.1) instead of (36)'s (2.5, 0.01, 0.01)"}

    monitor_law = monitor.theorem1_monitor
    MONITOR = monitor.RESULTS

    def monitor_settings(self, tolerances, onset: float, dt: float):
        """Tolerances (those not given: ``monitor.default_tolerances`` at step dt with this L) and the rate bound's
        gain k1 λmin(J⁻¹) = k1 / λmax(J) of the law's J, for ``monitor.theorem1_monitor``."""
        tol = (tolerances or monitor.Tolerances()).resolved(dt, self.gains.L)
        lam = np.linalg.eigvalsh(self.J_law)  # J⁻¹ has eigenvalues 1/λ
        k2_gain = self.gains.k1 / float(lam.max())
        x1_gain = monitor.RESIDUAL_RATIO * float(lam.max() / lam.min()) / self.gains.k1
        return monitor.MonitorSettings(alpha=self.alpha, tol_d=tol.tol_d, tol_s=tol.tol_s, tol_x1=tol.tol_x1,
                                       psi_floor=tol.psi_floor, k2_gain=k2_gain, x1_gain=x1_gain, onset=float(onset))

    def monitor_state(self) -> np.ndarray:
        return monitor.initial_state()

    def monitor_results(self, m, onset: float, t_end: float, dt: float, diverged: bool) -> dict[str, float]:
        return monitor.results(m, onset, t_end, dt, diverged)

    def derived_params(self) -> dict[str, float]:
        g = self.gains
        return {"ab": g.a / g.b, **levant_constants(g.k_a, g.k_b, g.k_c, g.L)}
