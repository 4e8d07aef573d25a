"""Attitude controllers on SO(3), one module each, all on the interface of ``base.Controller``.

The registry ``CONTROLLERS`` (name -> class) holds every ``Controller`` subclass defined in a
module of this package: adding a built-in controller is adding one file. A user's own controller
needs no registration: give its class, ``"package.module:Class"`` or ``"path/to/file.py:Class"``.
"""

from __future__ import annotations

import importlib
import pkgutil

from so3control._text import suggest
from so3control.components.controller_file import controller_table
from so3control.components.controllers.ablation_estimator_pd import EstimatorPD
from so3control.components.controllers.ablation_sliding_only import SlidingOnly
from so3control.components.controllers.base import Controller, Gains
from so3control.components.controllers.continuous_smc import ContinuousSMC
from so3control.components.controllers.eso_geometric import ESOGeometric
from so3control.components.controllers.geometric_pd import GeometricPD
from so3control.components.controllers.geometric_pid import GeometricPID
from so3control.components.controllers.indi import INDI
from so3control.components.controllers.open_loop import OpenLoop
from so3control.components.controllers.px4_cascade import PX4Cascade
from so3control.components.controllers.sliding_mode import SlidingMode
from so3control.components.controllers.super_twisting import SuperTwisting
from so3control.exceptions import InputError


def _discover() -> dict[str, type[Controller]]:
    found = {}
    for info in pkgutil.iter_modules(__path__):
        module = importlib.import_module(f"{__name__}.{info.name}")
        for obj in vars(module).values():
            if (isinstance(obj, type) and issubclass(obj, Controller) and obj.__module__ == module.__name__
                    and "name" in obj.__dict__):
                found[obj.name] = obj
    return dict(sorted(found.items()))


CONTROLLERS: dict[str, type[Controller]] = _discover()


def controller_class(name) -> type[Controller]:
    """The controller class for a registry name (``CONTROLLERS``), a class, ``"package.module:Class"``
    or ``"path/to/file.py:Class"`` (a user's own controller, in the form of the built-in ones)."""
    if isinstance(name, type):
        if issubclass(name, Controller):
            return name
        raise InputError(f"controller class {name.__name__} does not subclass "
                         "so3control.components.controllers.Controller")
    if not isinstance(name, str):
        raise InputError(f"`controller.type` must be a name or 'module:Class', got {name!r}")
    if name in CONTROLLERS:
        return CONTROLLERS[name]
    if ":" not in name:
        raise InputError(f"unknown controller {name!r}" + suggest(name, CONTROLLERS)
                         + "; or give your own as 'package.module:Class' or 'path/to/file.py:Class'")
    from so3control.components._user import load_class

    return load_class(name, Controller, "controller")


def make_controller(name, J, preset: str | None = None, **gains) -> Controller:
    """A controller by its registry name (see ``CONTROLLERS``), class or 'module:Class'."""
    return controller_class(name)(J, preset, **gains)


__all__ = [
    "CONTROLLERS", "Controller", "ContinuousSMC", "ESOGeometric", "EstimatorPD", "Gains", "GeometricPD",
    "GeometricPID", "INDI", "OpenLoop", "PX4Cascade", "SlidingMode", "SlidingOnly", "SuperTwisting",
    "controller_class", "controller_table", "make_controller",
]  # fmt: skip
