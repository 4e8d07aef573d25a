"""A controller of your own, in your own file, on the compiled loop at full speed.

Lee's geometric PD on SO(3), written as a user would: a compiled law, a gains dataclass, a class.

    so3control run my_scenario.toml --out runs/mine     with  [controller] type = "examples/my_pd.py:MyPD"
    python examples/my_pd.py                            the paper's scenario, this PD against the built-in one

The law reads its gains by name (p.k_R), and the simulator compiles it into the closed loop.
R maps body to inertial, Omega is the body rate [rad/s], the torque is in N·m, body frame.
"""

import dataclasses

from so3control import jit
from so3control.components.controllers import Controller, Gains
from so3control.geometry import la


@jit
def my_pd_law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    """tau = −k_R e_R − k_Omega e_Omega + Omega × J Omega − J (hat(Omega) R_c Omega_d − R_c dOmega_d)."""
    R_c = la.matTmul(R, R_d)  # Rᵀ R_d
    e_R = la.scale(0.5, la.vee(la.msub(la.transpose(R_c), R_c)))  # ½ vee(R_dᵀR − RᵀR_d)
    W_c = la.matvec(R_c, Omega_d)
    e_Omega = la.sub(Omega, W_c)
    gyro = la.cross(Omega, la.matvec(p.J, Omega))
    ff = la.sub(gyro, la.matvec(p.J, la.sub(la.cross(Omega, W_c), la.matvec(R_c, dOmega_d))))
    return la.add(la.add(la.scale(-p.k_R, e_R), la.scale(-p.k_Omega, e_Omega)), ff)


@dataclasses.dataclass(frozen=True)
class MyPDGains(Gains):
    k_R: float  # [N·m/rad]
    k_Omega: float  # [N·m·s/rad]

    def __post_init__(self):
        self._validate(positive=("k_R", "k_Omega"))


class MyPD(Controller):
    name = "my_pd"
    law = my_pd_law
    GainsType = MyPDGains
    PRESETS = {"default": {"k_R": 8.81, "k_Omega": 2.54}}
    DEFAULT_PRESET = "default"


if __name__ == "__main__":
    import time
    import warnings

    from so3control.loop import scenario as sc

    warnings.simplefilter("ignore")
    base = sc.load("paper")
    for kind in ("geometric_pd", f"{__file__}:MyPD"):
        s = base.with_overrides({"controller.type": kind, "controller.preset": None})
        s.run(duration=0.01)  # compile or load
        t0 = time.perf_counter()
        r = s.run()
        dt = time.perf_counter() - t0
        print(f"{kind:40s} peak after onset {r.loop_metrics['peak_error_after_onset_deg']:.4f} deg, "
              f"{r.info['steps'] / dt:,.0f} steps/s")
