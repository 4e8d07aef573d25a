"""Open loop: a constant commanded torque, zero by default (the torque-free body).

    tau = (tau_x, tau_y, tau_z)   [N·m], body frame

For checking the plant and integrators against conservation laws, and for identification runs.
"""

from __future__ import annotations

import dataclasses

from so3control._jit import jit
from so3control.components.controllers.base import Controller, Gains


@jit
def law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    return (p.tau_x, p.tau_y, p.tau_z)


@dataclasses.dataclass(frozen=True)
class OpenLoopGains(Gains):
    tau_x: float = 0.0  # [N·m]
    tau_y: float = 0.0
    tau_z: float = 0.0

    def __post_init__(self):
        self._validate()


class OpenLoop(Controller):
    """A constant torque, whatever the state (zero: the torque-free rigid body)."""

    name = "open_loop"
    law = law
    GainsType = OpenLoopGains
    PRESETS = {"zero": {}}
    DEFAULT_PRESET = "zero"
    GAINS_SOURCE = "no feedback: the commanded torque is the gains tau_x, tau_y, tau_z"
