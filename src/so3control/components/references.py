"""Attitude references: R_d(t) with Omega_d, dOmega_d and ddOmega_d, all body-frame, together.

The controller of the paper needs the second derivative of the desired rate (G in (12)-(13)), so
every reference returns the four together, in closed form:

- ``ConstantAttitude(R_d)``: Omega_d = dOmega_d = ddOmega_d = 0.
- ``EulerZYXProfile``: each ZYX Euler angle (yaw, pitch, roll) is
  offset + rate·t + Σ amplitude·sin(2π·frequency·t + phase); the body rate and its two
  derivatives follow from the angles' derivatives by exact Taylor-jet arithmetic. (Both share one
  compiled law, ``attitude_law``, so that their runs share one compiled loop.)
- a user's compiled reference: a ``Reference`` subclass with a compiled ``law(t, p)`` (use
  ``so3control.jit``) returning (R_d, Omega_d, dOmega_d, ddOmega_d) as tuples (a 9-tuple R_d,
  row-major, and 3-tuples), and ``params()`` returning its parameters ``p`` (numbers, tuples or
  arrays). The simulator binds the law into the compiled loop: it runs at full speed.
- any other object with ``evaluate(t) -> (R_d, Omega_d, dOmega_d, ddOmega_d)`` (numpy (3, 3),
  (3,), (3,), (3,)): the slow path. The simulator samples it in Python on the integrator's stage
  times, chunk by chunk, and the compiled loop reads that table (``Tabulated``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from so3control._jit import jit
from so3control.exceptions import InputError
from so3control.geometry import _la
from so3control.geometry.so3 import R_from_euler_zyx_t
from so3control.validate import finite_array, rotation_matrix

AXES = ("yaw", "pitch", "roll")


# -- compiled ---------------------------------------------------------------------------------


@jit
def _jet_mul(a, b):
    """Product of two second-order Taylor jets (value, d/dt, d²/dt²)."""
    return (a[0] * b[0], a[1] * b[0] + a[0] * b[1], a[2] * b[0] + 2.0 * a[1] * b[1] + a[0] * b[2])


@jit
def _jet_sincos(a):
    """Jets of sin(a) and cos(a) for the jet a."""
    s, c = math.sin(a[0]), math.cos(a[0])
    a1sq = a[1] * a[1]
    return (s, c * a[1], -s * a1sq + c * a[2]), (c, -s * a[1], -c * a1sq - s * a[2])


@jit
def _euler_body_rate_jets(ang, dang):
    """Body rate of R = Rz(ψ)Ry(θ)Rx(φ) as jets, from jets of the angles and of their rates.

        p = φ' − ψ' sin θ,   q = θ' cos φ + ψ' sin φ cos θ,   r = −θ' sin φ + ψ' cos φ cos θ
    """
    psi_r, theta_r, phi_r = dang[0], dang[1], dang[2]
    st, ct = _jet_sincos(ang[1])
    sp, cp = _jet_sincos(ang[2])
    p = _jet_mul(psi_r, st)
    p = (phi_r[0] - p[0], phi_r[1] - p[1], phi_r[2] - p[2])
    q1, q2 = _jet_mul(theta_r, cp), _jet_mul(psi_r, _jet_mul(sp, ct))
    r1, r2 = _jet_mul(theta_r, sp), _jet_mul(psi_r, _jet_mul(cp, ct))
    q = (q1[0] + q2[0], q1[1] + q2[1], q1[2] + q2[2])
    r = (r2[0] - r1[0], r2[1] - r1[1], r2[2] - r1[2])
    return p, q, r


@jit
def _angle_derivs(p, o, t, axis):
    """Angle `axis` of an Euler profile packed in p from index o, and its first three time derivatives at t."""
    a0 = p[o + axis] + p[o + 3 + axis] * t
    a1 = p[o + 3 + axis]
    a2 = 0.0
    a3 = 0.0
    n = int(p[o + 6])
    for k in range(n):
        j = o + 7 + 4 * k
        if int(p[j]) != axis:
            continue
        A, w, ph = p[j + 1], 2.0 * math.pi * p[j + 2], p[j + 3]
        s, c = math.sin(w * t + ph), math.cos(w * t + ph)
        a0 += A * s
        a1 += A * w * c
        a2 -= A * w * w * s
        a3 -= A * w * w * w * c
    return a0, a1, a2, a3


@jit
def attitude_law(t, p):
    """The built-in references, one compiled law: p = [still, R_d (9), profile...]. A still
    reference (``ConstantAttitude``) is R_d at rest; otherwise the Euler profile from p[10:]
    (``EulerZYXProfile``). Sharing the law lets runs with either share one compiled loop; the
    branch costs nothing beside the profile's trigonometry, and a still R_d is returned as given."""
    if p[0] > 0.0:
        z = (0.0, 0.0, 0.0)
        return _la.mat_at(p, 1), z, z, z
    return euler_zyx_law(t, p, 10)


@jit
def euler_zyx_law(t, p, o):
    """The Euler-angle profile packed by ``EulerZYXProfile.profile`` in p from index o, with exact rate jets."""
    y = _angle_derivs(p, o, t, 0)
    th = _angle_derivs(p, o, t, 1)
    ph = _angle_derivs(p, o, t, 2)
    ang = ((y[0], y[1], y[2]), (th[0], th[1], th[2]), (ph[0], ph[1], ph[2]))
    dang = ((y[1], y[2], y[3]), (th[1], th[2], th[3]), (ph[1], ph[2], ph[3]))
    jp, jq, jr = _euler_body_rate_jets(ang, dang)
    R_d = R_from_euler_zyx_t(y[0], th[0], ph[0])
    return R_d, (jp[0], jq[0], jr[0]), (jp[1], jq[1], jr[1]), (jp[2], jq[2], jr[2])


@jit
def table_law(t, p):
    """A tabulated reference, p = [t0, spacing, n, then n rows of 18 values]; nearest tabulated time."""
    i = int(round((t - p[0]) / p[1]))
    n = int(p[2])
    if i < 0:
        i = 0
    if i > n - 1:
        i = n - 1
    j = 3 + 18 * i
    return _la.mat_at(p, j), _la.vec_at(p, j + 9), _la.vec_at(p, j + 12), _la.vec_at(p, j + 15)


# -- Python objects ---------------------------------------------------------------------------


class Reference:
    """Base class of compiled references: subclasses give ``law`` (compiled) and ``params()``."""

    SLOT = "references"  # a plugin's entry-point group: so3control.references

    law = None

    def params(self):
        raise NotImplementedError

    def evaluate(self, t: float):
        """(R_d (3, 3), Omega_d (3,) [rad/s], dOmega_d (3,) [rad/s²], ddOmega_d (3,) [rad/s³])."""
        R_d, W, dW, ddW = type(self).law(float(t), self.params())
        return _la.as_array(R_d), _la.as_array(W), _la.as_array(dW), _la.as_array(ddW)


PACKED_TERMS = 4  # sine terms a built-in reference's parameters hold as a tuple
PARAMS_SIZE = 10 + 7 + 4 * PACKED_TERMS


def _packed(values):
    """A built-in reference's parameters: a PARAMS_SIZE-tuple of floats (passed by value, read by
    the loop as invariants, and one type for every built-in reference: one compiled loop); an array
    for a profile of more than PACKED_TERMS sine terms (a loop of its own)."""
    v = [float(x) for x in np.ravel(values)]
    if len(v) > PARAMS_SIZE:
        return np.array(v)
    return tuple(v + [0.0] * (PARAMS_SIZE - len(v)))


def attitude_from_table(where: str, sec: dict, default_identity: bool) -> np.ndarray:
    """The attitude (3, 3) a table gives as one of ``R``, ``quat_wxyz`` (w, x, y, z) or
    ``euler_zyx_deg`` (yaw, pitch, roll [deg]); ``project = true`` takes a non-rotation R's nearest
    rotation. The identity when none is given and ``default_identity``."""
    from so3control.geometry.so3 import R_from_euler_zyx, R_from_quat_wxyz

    given = [k for k in ("R", "quat_wxyz", "euler_zyx_deg") if k in sec]
    if len(given) > 1:
        raise InputError(f"`{where}` gives {' and '.join(given)}: give only one attitude")
    if not given:
        if default_identity:
            return np.eye(3)
        raise InputError(f"`{where}` needs an attitude: one of R, quat_wxyz, euler_zyx_deg")
    key = given[0]
    project = sec.get("project", False)
    if not isinstance(project, bool):
        raise InputError(f"`{where}.project` must be true or false, got {project!r}")
    if key == "R":
        return rotation_matrix(f"{where}.R", sec["R"], project=project)
    if key == "quat_wxyz":
        q = finite_array(f"{where}.quat_wxyz", sec[key], (4,))
        if np.linalg.norm(q) == 0:
            raise InputError(f"`{where}.quat_wxyz` is zero; give a unit quaternion (w, x, y, z)")
        return R_from_quat_wxyz(q)
    return R_from_euler_zyx(np.radians(finite_array(f"{where}.euler_zyx_deg", sec[key], (3,))))


@dataclass(frozen=True)
class ConstantAttitude(Reference):
    """A fixed desired attitude ``R_d`` (3, 3). ``project=True`` accepts a non-rotation and uses
    its nearest rotation (silently: it was asked for)."""

    R_d: np.ndarray
    project: bool = False
    law = attitude_law
    TYPE = "constant"
    KEYS = frozenset({"type", "R", "quat_wxyz", "euler_zyx_deg", "project"})

    @classmethod
    def from_table(cls, sec: dict, where: str) -> ConstantAttitude:
        """A ``[reference]`` table's R_d: one of R, quat_wxyz, euler_zyx_deg (identity without)."""
        return cls(attitude_from_table(where, sec, default_identity=True))

    def __post_init__(self):
        object.__setattr__(self, "R_d", rotation_matrix("reference.R", self.R_d, self.project))

    def params(self) -> tuple:
        return _packed(np.concatenate([[1.0], self.R_d.ravel(), np.zeros(7)]))


@dataclass(frozen=True)
class SineTerm:
    """amplitude [rad] · sin(2π · frequency [Hz] · t + phase [rad]) on one Euler angle."""

    axis: str
    amplitude: float
    frequency: float
    phase: float = 0.0

    def __post_init__(self):
        if self.axis not in AXES:
            raise InputError(f"`axis` must be one of {', '.join(AXES)}, got {self.axis!r}")
        for name in ("amplitude", "frequency", "phase"):
            object.__setattr__(self, name, float(finite_array(name, getattr(self, name), ())))


@dataclass(frozen=True)
class EulerZYXProfile(Reference):
    """Each ZYX angle (yaw, pitch, roll) [rad] = offset + rate·t + Σ sine terms on that angle.

    Pitch should stay away from ±90°, where ZYX angles are singular (the body rate stays exact).
    """

    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rate: np.ndarray = field(default_factory=lambda: np.zeros(3))
    terms: tuple[SineTerm, ...] = ()
    law = attitude_law
    TYPE = "euler_zyx"
    KEYS = frozenset({"type", "offset_deg", "rate_deg_s", "terms"})
    TERM_KEYS = frozenset({"axis", "amplitude_deg", "frequency_hz", "phase_deg"})

    @classmethod
    def from_table(cls, sec: dict, where: str) -> EulerZYXProfile:
        """A ``[reference]`` table in degrees: offset_deg, rate_deg_s, and ``[[reference.terms]]``
        (axis, amplitude_deg, frequency_hz, phase_deg)."""
        from so3control.validate import check_keys, positive

        terms = []
        for i, term in enumerate(sec.get("terms", [])):
            at = f"{where}.terms[{i}]"
            check_keys(f"{at}.", term, cls.TERM_KEYS)
            for req in ("axis", "amplitude_deg", "frequency_hz"):
                if req not in term:
                    raise InputError(f"`{at}` needs `{req}`")
            terms.append(SineTerm(term["axis"],
                                  np.radians(float(finite_array(f"{at}.amplitude_deg", term["amplitude_deg"], ()))),
                                  positive(f"{at}.frequency_hz", term["frequency_hz"]),
                                  np.radians(float(finite_array(f"{at}.phase_deg", term.get("phase_deg", 0.0), ())))))
        return cls(np.radians(finite_array(f"{where}.offset_deg", sec.get("offset_deg", [0, 0, 0]), (3,))),
                   np.radians(finite_array(f"{where}.rate_deg_s", sec.get("rate_deg_s", [0, 0, 0]), (3,))),
                   tuple(terms))

    def __post_init__(self):
        object.__setattr__(self, "offset", finite_array("offset", self.offset, (3,)))
        object.__setattr__(self, "rate", finite_array("rate", self.rate, (3,)))
        object.__setattr__(self, "terms", tuple(self.terms))

    def profile(self) -> np.ndarray:
        """The profile's numbers as ``euler_zyx_law`` reads them: offset, rate, n, n × (axis, A, f, phase)."""
        rows = [[AXES.index(s.axis), s.amplitude, s.frequency, s.phase] for s in self.terms]
        return np.concatenate([self.offset, self.rate, [len(rows)], np.ravel(rows)]).astype(float)

    def params(self):
        return _packed(np.concatenate([[0.0], np.zeros(9), self.profile()]))


class Tabulated(Reference):
    """A user reference without a compiled law, sampled in Python (see ``tabulate``): the slow path."""

    law = table_law

    def __init__(self, table: np.ndarray):
        self.table = table

    def params(self) -> np.ndarray:
        return self.table


def tabulate(reference, times: np.ndarray) -> np.ndarray:
    """Pack a user reference (any ``evaluate(t)``) sampled at evenly spaced ``times`` as a table."""
    rows = np.empty((len(times), 18))
    try:
        for i, t in enumerate(times):
            R_d, W, dW, ddW = reference.evaluate(float(t))
            rows[i, :9] = np.asarray(R_d, float).reshape(9)
            rows[i, 9:12], rows[i, 12:15], rows[i, 15:18] = W, dW, ddW
    except (TypeError, ValueError) as e:
        raise InputError("the reference's `evaluate(t)` must return (R_d (3, 3), Omega_d (3,), dOmega_d (3,), "
                         f"ddOmega_d (3,)) of numbers: {e}") from None
    if not np.all(np.isfinite(rows)):
        raise InputError("the reference's `evaluate(t)` returned NaN or Inf; it must return finite values")
    check_rotations("the reference's R_d", rows[:, :9].reshape(-1, 3, 3), times)
    spacing = float(times[1] - times[0]) if len(times) > 1 else 1.0
    return np.concatenate([[float(times[0]), spacing, len(times)], rows.ravel()])


def check_rotations(what: str, R: np.ndarray, times, tol: float = 1e-6) -> None:
    """Matrices R (n, 3, 3) at ``times`` that should be rotations: refused when det ≤ 0 (no rotation
    is near: zeros, a reflection), a warning when merely not orthogonal (|RᵀR − I| > tol: the law
    runs on the matrix as given, e.g. the paper's printed (35), and the attitude goes to its
    nearest rotation)."""
    orth = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    fix = "return a rotation matrix (so3.nearest_rotation projects one)"
    bad = np.flatnonzero(det <= 0.0)
    if bad.size:
        i = int(bad[0])
        raise InputError(f"{what} at t = {float(times[i]):g} s is not a rotation (det = {det[i]:.4g}, max "
                         f"|RᵀR − I| = {orth[i]:.3g}); {fix}")
    odd = np.flatnonzero(orth > tol)
    if odd.size:
        from so3control.exceptions import warn

        i = int(odd[0])
        warn(f"{what} at t = {float(times[i]):g} s is not a rotation (max |RᵀR − I| = {orth[i]:.3g}, det = "
             f"{det[i]:.4g}): the law runs on it as given; {fix}")


def is_compiled(reference) -> bool:
    """True for a reference with a compiled law (built-in or a user's ``Reference`` subclass); False
    for any other object with ``evaluate(t)`` (tabulated per chunk); an error otherwise."""
    if isinstance(reference, Reference) and type(reference).law is not None:
        return True
    if not callable(getattr(reference, "evaluate", None)):
        raise InputError("`reference` must have a method evaluate(t) -> (R_d, Omega_d, dOmega_d, ddOmega_d)")
    return False
