"""First-order sliding mode on SO(3), with the sign function or a boundary layer.

    s   = e_Omega + lam e_R                                   sliding variable [rad/s]
    tau = Omega × J Omega − J (hat(Omega) R_c Omega_d − R_c dOmega_d)    feed-forward (as geometric PD)
          − J lam de_R/dt − K sat(s / phi)                   per axis; sat = sign when phi = 0

with e_R, e_Omega of (2), de_R/dt = ½ Ξ e_Omega, R_c = Rᵀ R_d (R maps body to inertial, Omega
body frame, SI units). Then J ds/dt = d − K sat(s/phi): with V = ½ sᵀ J s, dV/dt ≤ Σ|s_i|(|d_i| − K)
outside the layer, so K > max |d_i| makes s reach zero in finite time, after which e_R decays as
e^(−lam t). With phi = 0 the torque switches between ±K at every crossing of s = 0, the chattering
the paper argues against; phi > 0 replaces sign by the saturation sat(s/phi) (Slotine and Li,
"Applied Nonlinear Control", 1991, §7.2), trading chattering for a residual |s| ≤ phi. Stateless.

Default gains (chosen here, no published set exists for this inertia): lam = 6 1/s, so that the
sliding phase alone settles in ln(50)/lam ≈ 0.65 s; K = 1 N·m, ten times the paper's disturbance
amplitude 0.1 N·m; phi = 0.05 rad/s in ``boundary_layer``, so the layer costs at most phi·|d|/(K·lam)
≈ 0.05° of steady error under the paper's disturbance. Both presets settle in 0.84 s on the paper
scenario (paper's controller: 0.73 s).

Simulating the sign preset: with ``control="continuous"`` and RK4, a stage pattern (−K, +K, −K, +K)
weighted (1, 2, 2, 1)/6 sums to zero, so s can sit at a small offset while the logged first-stage
torque does not switch; the chattering index is then underestimated (≈ 1.8e3 N·m/s on the paper
scenario with dt = 1e-4 s, against ≈ 3.4e4 with Euler or a zero-order hold at every step). Sampled
control shows it as a flight controller would.
"""

from __future__ import annotations

import dataclasses

from so3control._jit import jit
from so3control.components.controllers.base import Controller, Gains
from so3control.exceptions import InputError
from so3control.geometry import _la
from so3control.geometry.attitude_error import de_R_t, e_Omega_t, e_R_t, feedforward_t


@jit
def sliding_variable_t(R, Omega, R_d, Omega_d, lam):
    """s = e_Omega + lam e_R [rad/s], and e_Omega (needed for de_R/dt)."""
    e_Omega = e_Omega_t(R, R_d, Omega, Omega_d)
    return _la.axpy(lam, e_R_t(R, R_d), e_Omega), e_Omega


@jit
def equivalent_torque_t(R, Omega, R_d, Omega_d, dOmega_d, J, lam, e_Omega):
    """Feed-forward − J lam de_R/dt: the torque that gives J ds/dt = (tau − it) + d."""
    ff = feedforward_t(R, Omega, R_d, Omega_d, dOmega_d, J)
    return _la.sub(ff, _la.matvec(J, _la.scale(lam, de_R_t(R, R_d, e_Omega))))


@jit
def switch(x, phi):
    """sign(x) when phi = 0, else sat(x / phi) = clip(x / phi, −1, 1)."""
    if phi > 0.0:
        return min(max(x / phi, -1.0), 1.0)
    return _la.sign(x)


@jit
def law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    """Torque [N·m] of the first-order sliding mode; stateless (dc untouched; tau jumps: no dtau/dt)."""
    lam, K, phi = p.lam, p.K, p.phi
    s, e_Omega = sliding_variable_t(R, Omega, R_d, Omega_d, lam)
    tau_eq = equivalent_torque_t(R, Omega, R_d, Omega_d, dOmega_d, p.J, lam, e_Omega)
    return _la.sub(tau_eq, _la.scale(K, (switch(s[0], phi), switch(s[1], phi), switch(s[2], phi))))


@dataclasses.dataclass(frozen=True)
class SlidingModeGains(Gains):
    lam: float  # [1/s] slope of the sliding surface s = e_Omega + lam e_R
    K: float  # [N·m] switching gain, must exceed the disturbance bound per axis
    phi: float  # [rad/s] boundary-layer width; 0 = pure sign function

    def __post_init__(self):
        self._validate(positive=("lam", "K"), defaults=_SIGN)
        if self.phi < 0.0:
            raise InputError(f"`gains.phi` must be ≥ 0, got {self.phi:g}; use 0 for the sign function "
                             f"or a boundary-layer width > 0 (preset 'boundary_layer': {_LAYER['phi']:g})")


_SIGN = dict(lam=6.0, K=1.0, phi=0.0)
_LAYER = {**_SIGN, "phi": 0.05}


class SlidingMode(Controller):
    """First-order sliding mode on SO(3); presets ``sign`` (phi = 0) and ``boundary_layer``."""

    name = "sliding_mode"
    law = law
    state_size = 0
    GainsType = SlidingModeGains
    PRESETS = {"sign": _SIGN, "boundary_layer": _LAYER}
    DEFAULT_PRESET = "sign"
    GAINS_SOURCE = "chosen here: λ for the settling time, K ten times the paper's disturbance amplitude"
