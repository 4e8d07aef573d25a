"""Flights on RotorPy's quadrotor: a flight file, the flight, its log, metrics, figures, comparison.

A flight file (TOML, SI units)::

    name = "circle"
    description = "..."
    [vehicle]
    name = "crazyflie"            # or "hummingbird" (RotorPy's cited parameter files)
    # params = "my_quad.py"       # or a parameter file: a .py defining `quad_params` (RotorPy's
    #                               form, read as data, never run) or a .toml with the same keys
    aero = false                  # RotorPy's aerodynamics (parasitic and rotor drag, inflow, lift)
    [trajectory]
    type = "circle"               # hover, step, circle, lissajous, or "module:Class": a RotorPy
    radius = 1.0                  #   trajectory class (rotorpy.trajectories.*) or a subclass of
                                  #   so3control.apps.flight.Trajectory, its arguments in [trajectory.params]
    freq_hz = 0.2
    [wind]                        # world-frame wind [m/s]; acts only through the aerodynamics
    type = "none"                 # none, constant, sinusoid, ladder, dryden, dryden_lp
    [[disturbance]]               # body torques on the vehicle (a payload), as in scenario files
    type = "constant"             #   constant, sinusoid, ramp, impulse, gust
    value = [0.5, 0.0, 0.0]       #   [N·m]
    onset = 3.0
    scale = "inertia"             #   optional: values are for the paper's body J_REF, times
                                  #   α = tr J / tr J_REF of the vehicle (the same angular acceleration)
    [[controller]]                # one table per attitude law flown (the first is the default)
    type = "continuous_smc"       # a built-in name, or a user's "module:Class" / "file.py:Class"
    preset = "levant"
    gains = { k_o = 8.0 }         # optional
    # from = "runs/tune/best.toml"  # instead of type/preset: the [controller] of a scenario, a tune's
    # from_label = "levant"         #   best.toml or its folder, a suite (from_label picks one of several);
    #                               #   gains given here override the file's
    label = "levant"              # optional (default type/preset)
    rates = "flatness"            # optional: flatness, difference, zero (see so3control.apps.rotorpy)
    filter_tau = 0.005            # optional [s]: the low-pass of rates = "difference"
    lead = true                   # optional: command τ + τ_m dτ/dt where the law gives dτ/dt
    [simulation]
    control_rate_hz = 500         # RotorPy's sim_rate: the controller runs once per step
    duration = 10.0               # [s]
    startup = 2.0                 # [s] metrics are taken after this
    seed = 0                      # numpy's global RNG (RotorPy's wind and sensors draw from it)

Trajectory types and their keys (defaults in ``TRAJECTORY_KEYS``): ``hover`` (position);
``step`` (from, to: the vehicle starts at rest at ``from`` and the reference is ``to``);
``circle`` (center, radius, freq_hz: RotorPy's ThreeDCircularTraj, numbers or per axis);
``lissajous`` (A, B, a, b [rad/s], delta, x_offset, y_offset, height: TwoDLissajous). Every
flight except ``step`` starts on its reference at t = 0: position, velocity, the attitude that
gives the reference acceleration, rotors at the speed that holds that thrust.

``fly(flight, controller)`` returns a ``FlightResult``: the log (``columns``/``data``, ``to_arrow``,
``to_pandas``, ``plot``), ``metrics`` (``METRICS``: entries of ``metrics.REGISTRY``) and a status of
``results.STATUSES`` with its ``message``. ``write(result, out)`` writes ``timeseries.parquet``,
``metrics.json`` and figures; ``compare(flight, out)`` flies SE3 and every listed controller and
writes ``results.csv``, ``report.md`` and overlay figures.

The package's rooms: ``spec`` (the file's keys and checks, read once into a ``Flight``), ``parts``
(RotorPy's trajectory, wind, initial state and the controller flown), ``run`` (``fly`` and
``FlightResult``), ``report`` (files, figures, the comparison).
"""

from so3control.apps.flight.parts import Trajectory, make_controller, make_trajectory, make_wind, trajectory_class
from so3control.apps.flight.report import compare, error_components, figures, report, write
from so3control.apps.flight.run import METRICS, FlightResult, fly, measure
from so3control.apps.flight.spec import (
    LOST_DEG,
    SE3_LABEL,
    ControllerSpec,
    Flight,
    builtin_names,
    builtin_text,
    check_quad_params,
    from_dict,
    load,
    loads,
)

Trajectory.__module__ = __name__  # its public name, so3control.apps.flight.Trajectory (also in messages)

__all__ = [
    "LOST_DEG", "METRICS", "SE3_LABEL", "ControllerSpec", "Flight", "FlightResult", "Trajectory", "builtin_names",
    "builtin_text", "check_quad_params", "compare", "error_components", "figures", "fly", "from_dict", "load",
    "loads", "make_controller", "make_trajectory", "make_wind", "measure", "report", "trajectory_class", "write",
]  # fmt: skip
