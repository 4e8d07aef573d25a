"""The checks of bad input: each returns the checked value or raises ``InputError`` with a message
that names the field, says what was expected and what arrived, and suggests the fix.
"""

from __future__ import annotations

import difflib
import reprlib

import numpy as np

from so3control.exceptions import InputError
from so3control.geometry.so3 import nearest_rotation, rotation_residuals


def check_keys(where: str, table: dict, allowed) -> None:
    """An InputError naming the first key of ``table`` not in ``allowed`` and the closest valid one."""
    if not isinstance(table, dict):
        raise InputError(f"`{where.rstrip('.')}` must be a table, got {type(table).__name__}")
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(key, sorted(allowed), n=1, cutoff=0.5)
            hint = f"; did you mean `{close[0]}`?" if close else f"; valid keys: {', '.join(sorted(allowed))}"
            raise InputError(f"unknown key `{where}{key}`{hint}")


def finite_array(name: str, value, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``value`` as a float array of ``shape``, finite, or an InputError naming ``name``.

    Strings and booleans are refused (numpy would read "1e-4" and true as numbers)."""
    bad = _not_a_number(value)
    if bad is not None:
        raise InputError(f"`{name}` must be {'a number' if shape == () else 'numeric'}, got {bad}")
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"`{name}` must be numeric, got {_one_line(value)}") from None
    if shape is not None and a.shape != shape:
        want = "a number" if shape == () else f"shape {shape}"
        raise InputError(f"`{name}` must have {want}, got shape {a.shape}: {_one_line(value)}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"`{name}` contains NaN or Inf: {_one_line(value)}; give finite numbers")
    return a


# A value in a message: a few entries of each list, a few levels deep, so that showing a value of a
# million entries (a parameter file may hold one) costs no more than the line it makes.
_SHORT = reprlib.Repr()
_SHORT.maxlist = _SHORT.maxtuple = _SHORT.maxdict = 12
_SHORT.maxlevel = 4
_SHORT.maxother = 80


def _one_line(value) -> str:
    """``value`` for a one-line message (an array's repr spans lines; a large value is cut: numpy's
    own summary of a large array still prints every entry of an array of many short axes)."""
    if isinstance(value, np.ndarray):
        if value.size > 100:
            return f"an array of shape {value.shape}, flat: {_SHORT.repr(value.ravel()[:_SHORT.maxlist + 1].tolist())}"
        value = value.tolist()
    return " ".join(_SHORT.repr(value).split())


def _not_a_number(value) -> str | None:
    """How a string or boolean in ``value`` (nested lists too) reads in a message, else None."""
    if isinstance(value, (str, bytes)):
        return f"the string {value!r}; write the number without quotes"
    if isinstance(value, (bool, np.bool_)):
        return f"{str(bool(value)).lower()}; give a number (true/false are not numbers)"
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "bUS":
            return f"an array of {value.dtype}; give numbers"
        if value.dtype.kind == "O":
            return _not_a_number(value.tolist())
        return None
    if isinstance(value, (list, tuple)):
        for x in value:
            bad = _not_a_number(x)
            if bad is not None:
                return bad
    return None


def positive(name: str, value) -> float:
    v = float(finite_array(name, value, ()))
    if v <= 0.0:
        raise InputError(f"`{name}` must be positive, got {v}")
    return v


MAX_INERTIA = 1e30  # [kg·m²] far beyond any vehicle whose attitude is controlled (the ISS: about 1e8)
# A rigid body's principal moments meet the triangle inequality: J_x + J_y = ∫(x² + y² + 2z²) dm ≥ J_z,
# with equality for a flat body. A quadrotor is nearly flat, so its measured moments fall on either side
# of the equality by the measurement's error: RotorPy's Crazyflie lists Izz = 2.89e-5 > Ixx + Iyy =
# 2.86e-5 kg·m² (1.05 % over). Beyond this relative excess the numbers are no body (a typo, a slipped unit).
TRIANGLE_TOL = 0.02


def is_rigid_body(eig) -> bool:
    """Whether ascending principal moments ``eig`` [kg·m²] meet the triangle inequality (to ``TRIANGLE_TOL``)."""
    return bool(eig[2] <= (1.0 + TRIANGLE_TOL) * (eig[0] + eig[1]))


def spd_matrix(name: str, value) -> np.ndarray:
    """An inertia matrix: symmetric, positive definite, 3x3 (a 3-vector is read as its diagonal),
    and a rigid body's: no principal moment exceeds the sum of the other two (by more than
    ``TRIANGLE_TOL``, relative)."""
    a = finite_array(name, value)
    if a.shape == (3,):
        a = np.diag(a)
    if a.shape != (3, 3):
        raise InputError(f"`{name}` must be a 3x3 matrix or its 3 diagonal entries, got shape {a.shape}")
    asym = float(np.max(np.abs(a - a.T)))
    if asym > 1e-9 * max(1.0, float(np.max(np.abs(a)))):
        raise InputError(f"`{name}` is not symmetric (max |J − Jᵀ| = {asym:.3g}); give a symmetric inertia matrix")
    big = float(np.max(np.abs(a)))
    if big > MAX_INERTIA:
        raise InputError(f"`{name}` has an entry of {big:.3g} kg·m², beyond any body (at most {MAX_INERTIA:g}); "
                         "give the inertia in kg·m²")
    sym = 0.5 * (a + a.T)
    eig = np.linalg.eigvalsh(sym / big) * big if big > 0 else np.zeros(3)  # scaled: no overflow inside LAPACK
    if eig[0] <= 0.0:
        raise InputError(
            f"`{name}` is not positive definite (eigenvalues {np.array2string(eig, precision=4)}); "
            "an inertia matrix needs all eigenvalues > 0"
        )
    if eig[0] < 1e-12 * eig[-1]:
        raise InputError(f"`{name}` is near singular (eigenvalues {np.array2string(eig, precision=4)}, ratio "
                         f"{eig[0] / eig[-1]:.3g} < 1e-12); give the inertia of a rigid body")
    if not is_rigid_body(eig):
        raise InputError(f"`{name}` is not a rigid body's inertia: its principal moments "
                         f"{eig[0]:.4g}, {eig[1]:.4g}, {eig[2]:.4g} kg·m² have {eig[2]:.4g} > {eig[0]:.4g} + "
                         f"{eig[1]:.4g} ({100.0 * (eig[2] / (eig[0] + eig[1]) - 1.0):.3g} % over); in a rigid body "
                         "no principal moment exceeds the sum of the other two: check the entries and their units")
    return sym


def rotation_matrix(name: str, value, project: bool = False, tol: float = 1e-6) -> np.ndarray:
    """A rotation matrix; with ``project`` the nearest rotation to ``value``, silently: the caller
    asked for it (the paper's (35), det 0.75, is a 38.2° rotation once projected)."""
    a = finite_array(name, value, (3, 3))
    det, orth = rotation_residuals(a)
    if abs(det - 1.0) <= tol and orth <= tol:
        return nearest_rotation(a)  # remove the last round-off
    if not project:
        raise InputError(
            f"`{name}` is not a rotation (det = {det:.4g}, max |RᵀR − I| = {orth:.3g}); "
            "fix the matrix or set `project = true` to use the nearest rotation"
        )
    if det <= 0.0:
        raise InputError(f"`{name}` has det = {det:.4g} ≤ 0: no nearest rotation is meaningful; fix the matrix")
    return nearest_rotation(a)


def table(where: str, value, example: str = "") -> dict:
    """``value`` if it is a table (a dict), else an InputError naming ``where`` (``example``: its form)."""
    if not isinstance(value, dict):
        hint = f", e.g. {example}" if example else f" ([{where}] key = value)"
        raise InputError(f"`{where}` must be a table{hint}, got {shown(value)}")
    return value


def tables(where: str, value, example: str = "") -> list:
    """A list of tables (``[[where]]``; one table alone is a list of one), else an InputError."""
    if isinstance(value, dict):
        return [value]
    if not isinstance(value, list) or not all(isinstance(x, dict) for x in value):
        hint = f", e.g. {example}" if example else f" ([[{where}]] tables)"
        raise InputError(f"`{where}` must be a list of tables{hint}, got {shown(value)}")
    return value


def string(where: str, value, optional: bool = False) -> str | None:
    """``value`` if it is a string (or None when ``optional``), else an InputError naming ``where``."""
    if value is None and optional:
        return None
    if not isinstance(value, str):
        raise InputError(f"`{where}` must be a string, got {shown(value)}; write it in quotes, "
                         f"e.g. {where.split('.')[-1]} = \"...\"")
    return value


def whole(where: str, value, low: int | None = None, high: int | None = None) -> int:
    """``value`` if it is a whole number in [low, high] (an integer, not a float or a boolean)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise InputError(f"`{where}` must be a whole number, got {shown(value)}")
    if (low is not None and value < low) or (high is not None and value > high):
        span = f"in [{low}, {high}]" if low is not None and high is not None else (
            f"≥ {low}" if low is not None else f"≤ {high}")
        raise InputError(f"`{where}` must be a whole number {span}, got {value}")
    return value


def shown(value) -> str:
    """A value as a message shows it: its type, and the value itself unless it is long."""
    if isinstance(value, bool):
        return str(value).lower()
    text = repr(value) if isinstance(value, (int, float, str)) else _one_line(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{type(value).__name__} {text}" if not isinstance(value, (int, float, str)) else text
