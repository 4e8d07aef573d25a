"""so3control: robust attitude control on SO(3).

The paper's continuous sliding-mode controller (Levant differentiator + terminal sliding mode on
dtau/dt), exactly as corrected in EQUATIONS.md, beside the baselines engineers fly, on a compiled
fixed-step simulator.
"""

from so3control._jit import jit
from so3control.components.actuators import Actuator, QuadXMixer, TorqueSaturation
from so3control.components.controllers import (
                                    CONTROLLERS,
                                    ContinuousSMC,
                                    Controller,
                                    Gains,
                                    GeometricPD,
                                    GeometricPID,
                                    OpenLoop,
                                    PX4Cascade,
                                    SlidingMode,
                                    SuperTwisting,
                                    make_controller,
)
from so3control.components.disturbances import Constant, Disturbance, Gust, Impulse, Ramp, Sinusoid
from so3control.components.plant import RigidBody
from so3control.components.references import ConstantAttitude, EulerZYXProfile, Reference, SineTerm
from so3control.components.sensors import Sensors
from so3control.exceptions import InputError, InputWarning
from so3control.loop.results import SimulationResult
from so3control.loop.simulator import simulate

__version__ = "0.1.0"

__all__ = [
    "CONTROLLERS", "Actuator", "Constant", "ConstantAttitude", "ContinuousSMC", "Controller", "Disturbance",
    "EulerZYXProfile", "Gains", "GeometricPD", "GeometricPID", "Gust", "Impulse", "InputError", "InputWarning",
    "OpenLoop", "PX4Cascade", "QuadXMixer", "Ramp", "Reference", "RigidBody", "Sensors", "SimulationResult",
    "SineTerm", "Sinusoid", "SlidingMode", "SuperTwisting", "TorqueSaturation", "jit", "make_controller",
    "simulate",
]  # fmt: skip
