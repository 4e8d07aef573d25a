"""so3control: robust attitude control on SO(3).

The paper's continuous sliding-mode controller (Levant differentiator + terminal sliding mode on
dtau/dt), exactly as corrected in EQUATIONS.md, beside the baselines engineers fly, on a compiled
fixed-step simulator.

The modules are in one folder per layer: ``geometry`` (SO(3) math), ``components`` (what a run is
composed of), ``loop`` (the compiled loop and a run), ``apps`` (comparisons, sweeps, tuning,
flights, export, reports), the CLI and the modules every layer shares at the top. The flat names
they had before (``so3control.scenario``, ``so3control.controllers.base``, ...) stay importable,
each as the very module at its new path (see ``_OldNames`` below).
"""

import importlib
import importlib.machinery
import importlib.util
import sys

from so3control._jit import jit
from so3control._trust import allow_code
from so3control._version import __version__  # noqa: F401 (so3control.__version__)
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
from so3control.loop import results as _results
from so3control.loop.controller_file import controller_from_file
from so3control.loop.results import SimulationResult
from so3control.loop.simulator import simulate


def _plot(result, quantity, ax):
    from so3control.apps import plotting

    return plotting.plot_quantity(result, quantity, ax=ax)


def _result_html(result):
    from so3control.apps.html import result_html

    return result_html(result)


_results.PRESENTATION.update(plot=_plot, html=_result_html)  # a result's figures, from the top floor

__all__ = [
    "CONTROLLERS", "Actuator", "Constant", "ConstantAttitude", "ContinuousSMC", "Controller", "Disturbance",
    "EulerZYXProfile", "Gains", "GeometricPD", "GeometricPID", "Gust", "Impulse", "InputError", "InputWarning",
    "OpenLoop", "PX4Cascade", "QuadXMixer", "Ramp", "Reference", "RigidBody", "Sensors", "SimulationResult",
    "SineTerm", "Sinusoid", "SlidingMode", "SuperTwisting", "TorqueSaturation", "allow_code", "controller_from_file",
    "jit", "make_controller", "simulate",
]  # fmt: skip


# -- the old, flat import paths -----------------------------------------------------------------

# Where each module of the flat package went. A user's file, a TOML ``type = "module:Class"`` and a
# results folder name modules by these paths; they stay supported, so no warning. A subpackage's old
# name covers its submodules (so3control.sweep.runner is so3control.apps.sweep.runner).
_MOVED = {
    **dict.fromkeys(["so3", "la", "_la", "attitude_error"], "geometry"),
    **dict.fromkeys(["controllers", "references", "disturbances", "actuators", "sensors", "plant", "differentiator",
                     "integrators", "monitor", "_component", "_user", "controller_file"], "components"),
    **dict.fromkeys(["_kernel", "_loop", "_loop_parts", "simulator", "settings", "scenario", "results", "metrics"],
                    "loop"),
    **dict.fromkeys(["compare", "sweep", "tune", "flight", "rotorpy", "reproduce", "proof", "export", "html",
                     "plotting", "executors", "progress", "_paramfile"], "apps"),
}


def _new_name(old: str) -> str | None:
    """The module's path now, for an old path (``so3control.controllers.base`` ->
    ``so3control.components.controllers.base``); None for any other name."""
    if not old.startswith("so3control."):
        return None
    head, dot, tail = old[len("so3control."):].partition(".")
    layer = _MOVED.get(head)
    return None if layer is None else f"so3control.{layer}.{head}{dot}{tail}"


class _OldNames:
    """The ``sys.meta_path`` finder and loader of the old paths. Importing an old path imports the
    new one and puts that very module in ``sys.modules`` under the old name too, so both names give
    one module object (one set of globals, one class per class: isinstance and pickle agree) and the
    module keeps its own ``__name__``, ``__spec__`` and ``__file__``. First on ``sys.meta_path``:
    after it, the path finder would load a submodule of an old package name a second time, as a
    copy. Nothing is imported until an old name is, so importing so3control costs nothing more."""

    @staticmethod
    def find_spec(fullname, path=None, target=None):
        new = _new_name(fullname)
        if new is None:
            return None
        real = importlib.util.find_spec(new)
        if real is None:  # no such module at the new path either: the usual ModuleNotFoundError
            return None
        return importlib.machinery.ModuleSpec(fullname, _OldNames, origin=real.origin,
                                              is_package=real.submodule_search_locations is not None)

    @staticmethod
    def create_module(spec):
        return None  # a placeholder module, replaced in sys.modules by exec_module

    @staticmethod
    def exec_module(module):
        # the import system returns what sys.modules holds under the name once this returns
        sys.modules[module.__name__] = importlib.import_module(_new_name(module.__name__))


if not any(getattr(f, "__module__", None) == __name__ for f in sys.meta_path):  # once, reloaded or not
    sys.meta_path.insert(0, _OldNames)


def __getattr__(name: str):
    """``so3control.scenario`` without importing it first, as when the flat package's __init__ had
    imported it: the module at its new path. One that cannot be imported (``rotorpy`` without
    RotorPy) is an AttributeError here, so ``getattr(so3control, name, None)`` stays None; an
    import of it raises the ImportError itself."""
    if name in _MOVED:
        try:
            return importlib.import_module(f"so3control.{name}")
        except ImportError as e:
            raise AttributeError(f"module 'so3control' has no attribute {name!r} ({e})") from e
    raise AttributeError(f"module 'so3control' has no attribute {name!r}")
