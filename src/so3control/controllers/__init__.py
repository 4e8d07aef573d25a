"""Attitude controllers on SO(3), one module each, all on the interface of ``base.Controller``."""

from __future__ import annotations

from so3control.controllers.base import Controller, Gains
from so3control.controllers.continuous_smc import ContinuousSMC
from so3control.controllers.geometric_pd import GeometricPD
from so3control.controllers.geometric_pid import GeometricPID
from so3control.controllers.open_loop import OpenLoop
from so3control.controllers.px4_cascade import PX4Cascade
from so3control.controllers.sliding_mode import SlidingMode
from so3control.controllers.super_twisting import SuperTwisting
from so3control.exceptions import InputError, suggest

CONTROLLERS: dict[str, type[Controller]] = {
    c.name: c for c in (ContinuousSMC, GeometricPD, GeometricPID, PX4Cascade, SlidingMode, SuperTwisting, OpenLoop)
}


def controller_class(name) -> type[Controller]:
    """The controller class for a registry name (``CONTROLLERS``), a class, ``"package.module:Class"``
    or ``"path/to/file.py:Class"`` (a user's own controller, in the form of the built-in ones)."""
    if isinstance(name, type):
        if issubclass(name, Controller):
            return name
        raise InputError(f"controller class {name.__name__} does not subclass so3control.controllers.Controller")
    if not isinstance(name, str):
        raise InputError(f"`controller.type` must be a name or 'module:Class', got {name!r}")
    if name in CONTROLLERS:
        return CONTROLLERS[name]
    if ":" not in name:
        raise InputError(f"unknown controller {name!r}" + suggest(name, CONTROLLERS)
                         + "; or give your own as 'package.module:Class' or 'path/to/file.py:Class'")
    from so3control._user import load_class

    return load_class(name, Controller, "controller")


def make_controller(name, J, preset: str | None = None, **gains) -> Controller:
    """A controller by its registry name (see ``CONTROLLERS``), class or 'module:Class'."""
    return controller_class(name)(J, preset, **gains)


__all__ = [
    "CONTROLLERS", "Controller", "ContinuousSMC", "Gains", "GeometricPD", "GeometricPID", "OpenLoop", "PX4Cascade",
    "SlidingMode", "SuperTwisting", "controller_class", "make_controller",
]  # fmt: skip
