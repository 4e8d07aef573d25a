"""A controller's law as a self-contained C99 library, written by ``translate`` from its Python.

``generate(controller, precision)`` returns the files (name -> text) of the library of one
controller, with its parameters for the vehicle it was built for (the J normalisation applied):

    so3_la.h          the shared tuple algebra (``_la``, translated) and the value types
    <law>.h           the API: params, state, input and output structs; init and step
    <law>.c           the law and the helpers it calls (translated), init, step
    <law>_params.c    the exported parameter values (from the controller's ``Params``)
    example.c         a host program that runs the law on a 10° roll step (uses stdio: host only)
    Makefile, README.md

The API (``<law>`` is the controller's name, e.g. ``continuous_smc``)::

    void so3_<law>_init(so3_<law>_state *state, so3_<law>_params *params, const so3_<law>_input *in0);
    void so3_<law>_step(so3_<law>_state *state, const so3_<law>_params *params,
                        const so3_<law>_input *in, real_t dt, so3_<law>_output *out);

``step`` evaluates the law on the input, returns the torque (and dτ/dt, d̄, the law's s and x1 where
it has them) and advances the state by one explicit Euler step of dt, exactly as the simulator's
sampled mode and ``Controller.update`` do. No malloc, no globals, no I/O; libm: the functions of
``translate.LIBM`` the law uses (sqrt, pow, fabs, copysign for the paper's law).
"""

from __future__ import annotations

import dataclasses
import hashlib
import re

import numpy as np

from so3control.apps.export import emit
from so3control.apps.export.translate import CPTR, PARAMS, PTR, REAL, T, TranslationError, Translator, arr
from so3control.components.controllers.base import AUX_SIZE, Controller
from so3control.exceptions import InputError
from so3control.geometry import _la

N_INPUT = 1 + 9 + 3 + 9 + 3 + 3 + 3 + 3  # t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied
LAW_ARGS = (REAL, arr(9), arr(3), arr(9), arr(3), arr(3), arr(3), arr(3), CPTR, PARAMS, PTR, PTR)
INIT_ARGS = (REAL, arr(9), arr(3), arr(9), arr(3), arr(3), arr(3), PARAMS, PTR)


# law names whose files or prefix ``so3_<law>`` would be the export's own: so3_la.h, example.c, the
# shared algebra's so3_la_*, the Crazyflie glue's so3_cf_* and src/so3_cf_controller.c, bench/
OWN_NAMES = frozenset({"la", "so3_la", "example", "cf", "so3_cf_controller", "so3_cf_host", "host_test", "bench"})
MAX_NAME = 64  # characters of a law's C name (it names files too)


def c_name(controller) -> str:
    """The C identifier of a controller's law: its ``name`` with every character outside ASCII
    letters, digits and '_' as '_'; prefixed ``law_`` when it would start with a digit or take one
    of the export's own names (``OWN_NAMES``); cut to ``MAX_NAME`` characters with a hash of the
    rest. The result is the prefix ``so3_<law>`` of every API name, and the stem of the law's files."""
    raw = str(controller.name)
    name = re.sub(r"[^A-Za-z0-9_]", "_", raw) or "law"
    if name[0].isdigit() or name in OWN_NAMES:
        name = f"law_{name}"
    if len(name) > MAX_NAME:
        name = f"{name[:MAX_NAME - 9]}_{hashlib.sha256(raw.encode('utf-8', 'replace')).hexdigest()[:8]}"
    return name


# the API's names, after the prefix so3_<law>_: none of the translated helpers may take one
API_NAMES = ("init", "step", "eval", "law", "init_law", "params", "state", "input", "output", "params_exported",
             "params_from_array", "R_from_quat_wxyz", "R_from_quat_xyzw", "R_of_quat_wxyz")


def params_fields(params, gains=()) -> dict[str, T]:
    """The C type of each field of a ``Params`` value (a number or a flat tuple of numbers); each
    field's name is checked as a C identifier (``gains``: the names that are gains, for the message)."""
    out = {}
    for name, v in zip(params._fields, params):
        _field_name(name, gains)
        if isinstance(v, tuple) and all(isinstance(x, (int, float)) for x in v):
            out[name] = arr(len(v))
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[name] = REAL
        else:
            raise TranslationError(f"`Params.{name}` = {v!r} is neither a number nor a flat tuple of numbers; "
                                   "a law's parameters must be numbers or tuples of numbers to export")
    if "alpha" in out:
        raise TranslationError("a law's Params field is named `alpha`, the name the export gives the J "
                               "normalisation; rename the field")
    return out


def _field_name(name: str, gains) -> str:
    """A field of the law's Params as a C struct field (``params.<name>`` of the API), checked:
    a gain's name is the user's and the Python law reads it (``p.<name>``), so it is refused in
    one line rather than renamed in C, where the API, the README and the TOML would then disagree."""
    if name in gains:
        field, fix = f"controller.gains.{name}", "rename the gain"
    else:
        field, fix = f"controller.params.{name}", "rename that field of the controller's Params (DERIVED)"
    return emit.c_identifier(name, field, fix)


def _flat(params) -> list[float]:
    out = []
    for v in params:
        out.extend(float(x) for x in (v if isinstance(v, tuple) else (v,)))
    return out


def params_array(controller, params=None) -> np.ndarray:
    """The flat parameter array ``so3_<law>_params_from_array`` reads: the fields of Params in
    order (tuples flattened), then α."""
    params = controller.params if params is None else params
    return np.array(_flat(params) + [controller.alpha])


def written_aux(controller) -> set[int]:
    """The entries of aux the law writes (by one evaluation at rest, from NaN)."""
    I = _la.mat(np.eye(3))
    z = (0.0, 0.0, 0.0)
    aux = np.full(AUX_SIZE, np.nan)
    c = np.asarray(controller.initial_state(0.0, np.eye(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3),
                                            np.zeros(3)), dtype=float)
    type(controller).law(0.0, I, z, I, z, z, z, z, c, controller.params, np.zeros(max(controller.state_size, 1)), aux)
    return {i for i in range(AUX_SIZE) if not np.isnan(aux[i])}


def _init_law(controller):
    cls = type(controller)
    init = getattr(cls, "init_law", None)
    if init is None:
        overridden = next((k for k in cls.__mro__ if "initial_state" in k.__dict__), Controller) is not Controller
        if overridden:
            raise TranslationError(f"controller {controller.name!r} overrides `initial_state` but has no compiled "
                                   "`init_law`; give it "
                                   "`init_law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, p, c)` "
                                   "(writing the initial state into c) and call it from initial_state")
    return init


@dataclasses.dataclass
class Library:
    """The generated files and what the export knows about them."""

    name: str  # the law's C identifier
    precision: str
    files: dict[str, str]
    libm: tuple[str, ...]  # the libm functions the law uses
    state_size: int
    aux_written: tuple[int, ...]

    @property
    def digest(self) -> str:
        """Hash of the code (not of the exported values, which a caller may pass at run time)."""
        h = hashlib.sha256()
        for k in sorted(k for k in self.files if k in ("so3_la.h", f"{self.name}.h", f"{self.name}.c")):
            h.update(k.encode() + b"\0" + self.files[k].encode() + b"\0")
        return h.hexdigest()[:16]


def generate(controller, precision: str = "double", rate_hz: float = 500.0, scenario: str = "") -> Library:
    """The C99 library of ``controller``'s law in ``precision`` ('double' or 'float'), its numbers
    taken from ``controller.params`` (the normalised body J/α) and ``controller.alpha``."""
    if not isinstance(controller, Controller):
        raise InputError(f"`controller` must be a so3control Controller, got {type(controller).__name__}")
    controller = getattr(controller, "python_controller", controller)  # a C law in the loop: its Python source
    name = c_name(controller)
    P = f"so3_{name}"
    tr = Translator(precision, params_type=f"{P}_params")
    tr.reserve(f"{P}_{api}" for api in API_NAMES)
    tr.params_fields = params_fields(controller.params, controller.gains.as_dict())
    law = tr.function(type(controller).law, LAW_ARGS, c_name=f"{P}_law")
    if law.ret != arr(3):
        raise TranslationError(f"the law of {controller.name!r} returns a {law.ret!r}, not a 3-tuple torque")
    init = _init_law(controller)
    init_fn = tr.function(init, INIT_ARGS, c_name=f"{P}_init_law") if init is not None else None
    from so3control.geometry.so3 import R_from_quat_t

    quat = tr.function(R_from_quat_t, (arr(4),), c_name=f"{P}_R_of_quat_wxyz")
    n = int(controller.state_size)
    ts = int(controller.torque_state_index)
    aux = sorted(written_aux(controller))
    real = "float" if precision == "float" else "double"
    lit = tr.literal
    ctx = dict(P=P, name=name, n=n, nx=max(n, 1), ts=ts, real=real, lit=lit, precision=precision,
               rate=float(rate_hz), scenario=scenario, controller=controller, aux=aux,
               libm=sorted(tr.libm_used), init=init_fn, quat=quat)
    files = {
        "so3_la.h": _la_h(tr, ctx),
        f"{name}.h": _law_h(tr, ctx),
        f"{name}.c": _law_c(tr, ctx),
        f"{name}_params.c": _params_c(tr, ctx),
    }
    lib = Library(name, precision, files, tuple(sorted(tr.libm_used)), n, tuple(aux))
    from so3control.apps.export import docs

    files["example.c"] = docs.example_c(ctx)
    files["Makefile"] = docs.makefile(ctx)
    files["README.md"] = docs.readme(ctx, lib)
    return lib


def _banner(ctx, what: str, values: bool = False) -> str:
    """The head comment of a file; only the files that hold values (``values``) name the preset and
    scenario, so that the code files, and the digest of software in the loop, depend on the law alone.
    Every name in it is ``emit.c_comment`` text."""
    c = ctx["controller"]
    where = f" ({emit.c_comment(emit.origin(ctx))})" if values else ""
    return (f"/* {what}\n * Generated by so3control from the Python law of `{emit.c_comment(c.name)}`{where}; "
            f"precision: {ctx['precision']}.\n * Do not edit: change the Python law and export again. */\n")


def _la_h(tr: Translator, ctx) -> str:
    shared = "\n".join(f.text for f in tr.functions(shared=True))
    return (_banner(ctx, "so3_la.h: value types and the tuple algebra (so3control.geometry._la) the law uses.")
            + "#ifndef SO3_LA_H\n#define SO3_LA_H\n\n#include <math.h>\n\n"
            + f"typedef {ctx['real']} real_t;  /* the precision of this export */\n\n"
            + "/* step and init inline the whole law (gcc, clang): one stack frame, about a third smaller on a\n"
            + " * Cortex-M4 than the chain of the law's helpers (measured: 0.98 kB against 1.46 kB) */\n"
            + "#if defined(__GNUC__)\n#define SO3_FLATTEN __attribute__((flatten))\n#else\n#define SO3_FLATTEN\n#endif\n\n"
            + tr.types_c() + "\n\n" + tr.helpers_c() + "\n\n" + shared + "\n#endif /* SO3_LA_H */\n")


def _fields_c(tr, ctx) -> str:
    lines = []
    for name, t in tr.params_fields.items():
        lines.append(f"    {tr.c_type(t)} {name};")
    lines.append("    real_t alpha;  /* J normalisation α = tr J / tr J_ref: torque out = α · law torque */")
    return "\n".join(lines)


def _law_h(tr, ctx) -> str:
    P, n = ctx["P"], ctx["n"]
    c = ctx["controller"]
    guard = f"{P.upper()}_H"
    return _banner(ctx, f"{ctx['name']}.h: the API of the law `{emit.c_comment(c.name)}`.") + f"""#ifndef {guard}
#define {guard}

#include "so3_la.h"

#define {P.upper()}_STATE_SIZE {n}  /* entries of the law's state */
#define {P.upper()}_TORQUE_STATE {ctx['ts']}  /* >= 0: the torque is state[i..i+2] (told tau_applied) */
#define {P.upper()}_RATE_HZ {ctx['rate']:.17g}  /* the control rate it was exported for [Hz] */
#define {P.upper()}_N_PARAMS {len(params_array(c))}  /* entries of the flat parameter array */

/* The law's parameters: the normalised body J/alpha, J^-1 (row-major), the gains, the constants
 * derived from them, and alpha. so3_{ctx['name']}_init fills them with the exported values. */
typedef struct {{
{_fields_c(tr, ctx)}
}} {P}_params;

/* The law's state (integrated torque, differentiator, integrals, filters: see README.md). */
typedef struct {{
    real_t x[{ctx['nx']}];
}} {P}_state;

/* What the law reads. R maps body to inertial (row-major, R[3*i + j] = R_ij); rates in the body
 * frame. The reference: R_d, Omega_d [rad/s], dOmega_d [rad/s^2], ddOmega_d [rad/s^3] (zeros for
 * a constant attitude). */
typedef struct {{
    real_t t;             /* time [s] */
    real_t R[9];          /* attitude, body to inertial */
    real_t Omega[3];      /* body rate [rad/s] */
    real_t R_d[9];        /* desired attitude, body to inertial */
    real_t Omega_d[3];    /* desired body rate [rad/s] */
    real_t dOmega_d[3];   /* its derivative [rad/s^2] */
    real_t ddOmega_d[3];  /* its second derivative [rad/s^3] */
    real_t tau_applied[3];  /* torque the actuators deliver [N m], body frame, if known */
    int tau_applied_known;  /* 0: the law assumes its commanded torque is delivered */
}} {P}_input;

/* What the law gives. Entries a law does not have are NaN. */
typedef struct {{
    real_t tau[3];     /* commanded torque [N m], body frame */
    real_t dtau[3];    /* its time derivative [N m/s] */
    real_t dhat[3];    /* disturbance estimate [N m] */
    real_t aux[6];     /* law-specific: s (16) and x1 (9) of the paper's law */
    real_t dstate[{ctx['nx']}];  /* d(state)/dt */
}} {P}_output;

/* Fill params with the exported values and set the state for a start from in0 (attitude, rate,
 * reference at the first sample). */
void {P}_init({P}_state *state, {P}_params *params, const {P}_input *in0);

/* One control period: the outputs at in, then state += dt * dstate (explicit Euler) [dt in s]. */
void {P}_step({P}_state *state, const {P}_params *params, const {P}_input *in, real_t dt, {P}_output *out);

/* The exported parameter values (also what init writes). */
void {P}_params_exported({P}_params *params);

/* Parameters from a flat array of {P.upper()}_N_PARAMS numbers (the Params fields in order, then alpha). */
void {P}_params_from_array({P}_params *params, const real_t *a);

/* R (row-major, body to inertial) from a unit quaternion stored w, x, y, z (normalised first). */
void {P}_R_from_quat_wxyz(const real_t q_wxyz[4], real_t R[9]);

/* R from a unit quaternion stored x, y, z, w (the order of the Crazyflie and of Eigen's coeffs()). */
void {P}_R_from_quat_xyzw(const real_t q_xyzw[4], real_t R[9]);

/* The law itself, as the Python law: on the normalised body (no alpha), reading a flat input of
 * t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied ({N_INPUT} numbers) and the state c;
 * writes d(state)/dt into dc, the 12 aux entries (unwritten ones untouched) and the torque. For
 * tests and software in the loop. */
void {P}_eval(const {P}_params *params, const real_t *in, const real_t *c, real_t *dc, real_t *aux, real_t *tau);

#endif /* {guard} */
"""


def _law_c(tr, ctx) -> str:
    P, ts = ctx["P"], ctx["ts"]
    own = "\n".join(f.text for f in tr.functions(shared=False))
    init_call = ""
    if ctx["init"] is not None:
        init_call = (f"    {ctx['init'].name}(in0->t, load9(in0->R), load3(in0->Omega), load9(in0->R_d), "
                     "load3(in0->Omega_d), load3(in0->dOmega_d), load3(in0->ddOmega_d), params, state->x);\n")
    fields = []
    for name, t in tr.params_fields.items():
        if t == REAL:
            fields.append(f"    params->{name} = a[k++];")
        else:
            fields.append(f"    for (i = 0; i < {t.n}; ++i) params->{name}.v[i] = a[k++];")
    fields.append("    params->alpha = a[k++];")
    applied = ""
    if ts >= 0:
        applied = f"""    for (i = 0; i < 3; ++i) {{
        tau_a.v[i] = in->tau_applied_known ? in->tau_applied[i] / params->alpha : state->x[{ts} + i];
    }}
"""
    return _banner(ctx, f"{ctx['name']}.c: the law, translated from Python, and its API.") + f"""#include "{ctx['name']}.h"

{own}
static so3_a3 load3(const real_t *a)
{{
    so3_a3 v;
    int i;
    for (i = 0; i < 3; ++i) v.v[i] = a[i];
    return v;
}}

static so3_a9 load9(const real_t *a)
{{
    so3_a9 m;
    int i;
    for (i = 0; i < 9; ++i) m.v[i] = a[i];
    return m;
}}

SO3_FLATTEN void {P}_init({P}_state *state, {P}_params *params, const {P}_input *in0)
{{
    int i;
    {P}_params_exported(params);
    for (i = 0; i < {ctx['nx']}; ++i) state->x[i] = 0;
{init_call or '    (void)in0;' + chr(10)}}}

void {P}_params_from_array({P}_params *params, const real_t *a)
{{
    int i, k = 0;
    (void)i;
{chr(10).join(fields)}
}}

void {P}_R_from_quat_wxyz(const real_t q_wxyz[4], real_t R[9])
{{
    so3_a4 q;
    so3_a9 m;
    int i;
    for (i = 0; i < 4; ++i) q.v[i] = q_wxyz[i];
    m = {ctx['quat'].name}(q);
    for (i = 0; i < 9; ++i) R[i] = m.v[i];
}}

void {P}_R_from_quat_xyzw(const real_t q_xyzw[4], real_t R[9])
{{
    real_t q_wxyz[4];
    q_wxyz[0] = q_xyzw[3];
    q_wxyz[1] = q_xyzw[0];
    q_wxyz[2] = q_xyzw[1];
    q_wxyz[3] = q_xyzw[2];
    {P}_R_from_quat_wxyz(q_wxyz, R);
}}

void {P}_eval(const {P}_params *params, const real_t *in, const real_t *c, real_t *dc, real_t *aux, real_t *tau)
{{
    so3_a3 t3 = {P}_law(in[0], load9(in + 1), load3(in + 10), load9(in + 13), load3(in + 22), load3(in + 25),
                        load3(in + 28), load3(in + 31), c, params, dc, aux);
    int i;
    for (i = 0; i < 3; ++i) tau[i] = t3.v[i];
}}

SO3_FLATTEN void {P}_step({P}_state *state, const {P}_params *params, const {P}_input *in, real_t dt,
                         {P}_output *out)
{{
    real_t aux[{AUX_SIZE}];
    real_t dc[{ctx['nx']}];
    so3_a3 tau_a = {{{{0, 0, 0}}}};
    so3_a3 tau;
    int i;
    for (i = 0; i < {AUX_SIZE}; ++i) aux[i] = NAN;
    for (i = 0; i < {ctx['nx']}; ++i) dc[i] = 0;
{applied}    tau = {P}_law(in->t, load9(in->R), load3(in->Omega), load9(in->R_d), load3(in->Omega_d),
                     load3(in->dOmega_d), load3(in->ddOmega_d), tau_a, state->x, params, dc, aux);
    for (i = 0; i < 3; ++i) {{
        out->tau[i] = params->alpha * tau.v[i];
        out->dtau[i] = params->alpha * aux[i];
        out->dhat[i] = params->alpha * aux[3 + i];
    }}
    for (i = 0; i < 6; ++i) out->aux[i] = aux[6 + i];
    for (i = 0; i < {ctx['nx']}; ++i) {{
        out->dstate[i] = dc[i];
        state->x[i] += dt * dc[i];
    }}
}}
"""


def _params_c(tr, ctx) -> str:
    P = ctx["P"]
    c = ctx["controller"]
    lit = ctx["lit"]
    lines = []
    for (name, t), v in zip(tr.params_fields.items(), c.params):
        if t == REAL:
            lines.append(f"    params->{name} = {lit(float(v))};")
        else:
            for i, x in enumerate(v):
                lines.append(f"    params->{name}.v[{i}] = {lit(float(x))};")
    lines.append(f"    params->alpha = {lit(float(c.alpha))};")
    gains = emit.c_comment(", ".join(f"{k} = {v:.17g}" for k, v in c.gains.as_dict().items()), limit=1 << 16)
    return _banner(ctx, f"{ctx['name']}_params.c: the exported parameters.", values=True) + f"""/* Gains ({emit.c_comment(repr(c.preset))}): {gains}.
 * J/alpha and its inverse: the controller's model of the vehicle, normalised (alpha = {c.alpha:.17g}). */
#include "{ctx['name']}.h"

void {P}_params_exported({P}_params *params)
{{
{chr(10).join(lines)}
}}
"""
