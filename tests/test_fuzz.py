"""A fuzzer: nothing a file can say crashes a loader (issue 15).

From every built-in file (scenarios, sweeps, suites, tunes, flights; ``_files.builtin_names``),
plus RotorPy's crazyflie parameters (a vehicle parameter file) and a tuning run's ``best.toml``
(``compare --tuned``), random mutations: a leaf or a table replaced (numbers from ±1e-320 to
1e308, NaN, ±inf, -0.0, huge integers, strings, lists, tables, booleans), deleted, resized (lists
longer or shorter), retyped, or a key added; one to three at a time. Each mutated file goes
through its loader (``scenario.from_dict`` with a ``to_toml`` round trip, ``sweep.spec.from_dict``
with its size check and trial 0's draw, ``compare.suite_from_dict``, ``tune.spec.from_dict`` with
its digest, ``flight.from_dict``, ``flight.check_quad_params`` and the ``.py`` parameter-file
reader, ``tune.tuned.apply_tuned``), and a scenario or a sweep's trial 0 that loads runs a few
steps (its duration cut to 4 log intervals). Flights are loaded, never flown (RotorPy is slow), and
tunes are never run. The ``.py`` reader also meets files built about each of its bounds (whole
numbers about 2**1023, broadcast arrays about its entry limits, lists about its nesting depth)
and must answer within seconds of its own time (an unbounded reader hung for minutes). Every
outcome must be a result or the project's ``InputError``; the package's ``InputWarning`` is
allowed; any other exception fails, with the mutations that caused it.

``report``'s folder readers (issue 25): in a results folder of each kind (run with a CSV or a
Parquet log, reproduction, sweep, comparison, flight; ``tests/_folders``; and a real tiny tuning),
one or two of the files its page reads get random bytes, random JSON, their own bytes cut short,
or (JSON) one to three entries replaced by random JSON or deleted; the page (``html.render``) is
built or refused with a one-line ``InputError``, and each kind reaches both outcomes. The tuning
costs about 10 s (its run) more.

Profiles (environment variables):

- default (CI): ``SO3CONTROL_FUZZ`` unset: a few hundred examples per loader, derandomized (the
  same examples on every run), no example database; the whole file takes under a minute on 2
  cores (measured: 38 s with an empty compile cache, 20-25 s with a warm one). To keep a cold cache cheap,
  the short runs happen only for scenarios
  whose compiled kernel is one the built-in scenarios use (same controller, reference,
  disturbance, actuator, sensor and integrator types); every mutation is still loaded.
- long: ``SO3CONTROL_FUZZ=long pytest tests/test_fuzz.py``: 100,000 examples per loader, random
  (a failure prints the seed to reproduce it: ``@reproduce_failure``), every loaded scenario run.
  ``SO3CONTROL_FUZZ_EXAMPLES=N`` sets the number of examples of either profile.
"""

from __future__ import annotations

import copy
import importlib.util
import json
import math
import os
import tomllib
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, note, settings
from hypothesis import strategies as st

from so3control import _files
from so3control.apps import _paramfile, compare, flight
from so3control.apps.sweep import spec as sweep_spec
from so3control.apps.tune import spec as tune_spec
from so3control.apps.tune import tuned
from so3control.exceptions import InputError, InputWarning
from so3control.loop import scenario as sc

LONG = os.environ.get("SO3CONTROL_FUZZ", "") == "long"
EXAMPLES = int(os.environ.get("SO3CONTROL_FUZZ_EXAMPLES", 100_000 if LONG else 0)) or None
FUZZ = settings(
    deadline=None,
    database=None,
    derandomize=not LONG,
    print_blob=True,
    report_multiple_bugs=True,
    suppress_health_check=list(HealthCheck),
)


def examples(ci: int) -> settings:
    return settings(FUZZ, max_examples=EXAMPLES or ci)


def _plain(x):
    """numpy arrays of RotorPy's parameters as lists (a parameter file's content)."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


def _builtins(package: str) -> list[tuple[str, dict]]:
    return [(n, tomllib.loads(_files.builtin_text(package, n, "file"))) for n in _files.builtin_names(package)]


SCENARIOS = _builtins("so3control.scenarios")
SWEEPS = _builtins("so3control.sweeps")
SUITES = _builtins("so3control.suites")
TUNES = _builtins("so3control.tunes")
FLIGHTS = _builtins("so3control.flights")
HAVE_ROTORPY = importlib.util.find_spec("rotorpy") is not None
if HAVE_ROTORPY:
    from rotorpy.vehicles.crazyflie_params import quad_params as _crazyflie

    VEHICLES = [("crazyflie", _plain(dict(_crazyflie)))]
BEST = [
    ("one", {"controller": {"type": "continuous_smc", "preset": "levant", "gains": {"k_o": 3.0, "L": 2.0}}}),
    ("several", {"controller": [{"label": "paper (levant)", "type": "continuous_smc", "preset": "levant",
                                 "gains": {"k_o": 3.0}},
                                {"label": "geometric PD", "type": "geometric_pd", "gains": {"k_R": 9.0}}]}),
]

# -- values and mutations -----------------------------------------------------------------------

def _keys(node) -> set:
    if isinstance(node, dict):
        return set(node) | {k for v in node.values() for k in _keys(v)}
    if isinstance(node, list):
        return {k for v in node for k in _keys(v)}
    return set()


KEYS = sorted({k for _, raw in SCENARIOS + SWEEPS + SUITES + TUNES + FLIGHTS for k in _keys(raw)})
WORDS = [
    "", " ", "paper", "levant", "sign", "boundary_layer", "continuous_smc", "geometric_pd", "geometric_pid",
    "sliding_mode", "super_twisting", "px4_cascade", "open_loop", "constant", "sinusoid", "gust", "impulse",
    "ramp", "step", "tracking", "hover", "circle", "lissajous", "none", "ladder", "dryden", "uniform", "normal",
    "choice", "uniform_so3", "bounded_angle", "scale_per_axis", "loguniform", "random_seed", "initial.attitude",
    "initial.Omega", "plant.J", "simulation.dt", "simulation.duration", "controller.gains.k_o",
    "disturbance.0.amplitude", "disturbance.9.onset", "sensors.seed", "initial.angle_deg", "tpe", "cmaes",
    "random", "nsga2", "motpe", "knee", "min:rms_error_deg", "rms_error_deg", "peak_error_after_onset_deg",
    "dhat_error_ratio", "mean", "max", "min", "cvar", "reference", "identity", "rk4", "euler", "sampled",
    "continuous", "flatness", "zero", "difference", "forward", "inertia", "crazyflie", "hummingbird", "k_o",
    "k_a", "k_R", "a", "b", "L", "standard", "paper_large_angles", "nan", "inf", "-1", "1e-3", "true",
    "os:system", "numpy:ndarray", "so3control.apps.flight:Trajectory", "rotorpy.trajectories.hover_traj:HoverTraj",
    "rotorpy.trajectories.hover_traj:Nope", "so3control.components.controllers.base:Controller", "x.py:C", "../x:C",
    "a.toml", "../a.toml", "/dev/null", "/dev/zero", ".", "..", "/", "quad.py", "quad.toml", "é", "\x00",
    "x" * 300, "x" * 300 + ".toml", "a/" * 3000 + "b.py",
]
TINY_AND_HUGE = [0, -0.0, 0.0, 1, -1, 2, 3, 0.5, 1e-3, 1e6, 1e12, 2**31, 2**32, 2**40, 2**53 + 1, 2**63 - 1,
                 -(2**63), 5e-324, 1e-320, -1e-320, 1e-300, 1e300, 1e307, 1e308, -1e308, 1.7976931348623157e308,
                 math.nan, math.inf, -math.inf, 179.0, 180.0, 181.0, 360.0]

numbers = st.one_of(
    st.sampled_from(TINY_AND_HUGE),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e3, max_value=1e3),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.integers(min_value=-20, max_value=20),
)
# random text without ':' or '/' (a "module:Class" or a path it could name is one of WORDS only)
strings = st.one_of(st.sampled_from(WORDS), st.text(alphabet="abcdefghijklmnopqrstuvwxyz_.-0123456789 ", max_size=12))
keys = st.one_of(st.sampled_from(KEYS), st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=8))
scalars = st.one_of(numbers, strings, st.booleans())
values = st.one_of(
    scalars,
    st.lists(numbers, min_size=3, max_size=3),
    st.lists(st.lists(numbers, min_size=3, max_size=3), min_size=3, max_size=3),
    st.lists(scalars, max_size=5),
    st.dictionaries(keys, scalars, max_size=3),
    st.lists(st.dictionaries(keys, scalars, max_size=3), max_size=2),
)


def _paths(node, prefix=()):
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        out.append(prefix + (k,))
        out += _paths(v, prefix + (k,))
    return out


def _at(raw, path):
    for p in path:
        raw = raw[p]
    return raw


def _retyped(v, draw):
    if isinstance(v, bool):
        return draw(st.sampled_from([int(v), str(v).lower(), [v]]))
    if isinstance(v, (int, float)):
        return draw(st.sampled_from([str(v), [v], float(v) if isinstance(v, int) else
                                     (int(v) if math.isfinite(v) else str(v)), {"value": v}, bool(v)]))
    if isinstance(v, str):
        return draw(st.sampled_from([[v], {"type": v}, 1, len(v) > 0]))
    if isinstance(v, list):
        return draw(st.sampled_from([{str(i): x for i, x in enumerate(v)}, str(v), v[0] if v else 0, [v]]))
    if isinstance(v, dict):
        return draw(st.sampled_from([list(v.values()), [v], list(v), str(v), 1]))
    return v


def _same_type(v, draw):
    if isinstance(v, bool):
        return not v
    if isinstance(v, (int, float)):
        return draw(numbers)
    if isinstance(v, str):
        return draw(strings)
    if isinstance(v, list) and v and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        v = list(v)
        v[draw(st.integers(0, len(v) - 1))] = draw(numbers)
        return v
    return draw(values)


@st.composite
def mutated(draw, files):
    """(name of the file, its table after 1-3 random mutations); each mutation is noted."""
    name, raw = draw(st.sampled_from(files))
    raw = copy.deepcopy(raw)
    note(f"file: {name}")
    for _ in range(draw(st.sampled_from([1, 1, 1, 2, 2, 3]))):
        paths = _paths(raw)
        op = draw(st.sampled_from(["same type"] * 4 + ["replace"] * 3 + ["delete", "resize", "retype", "add"]))
        if op == "add" or not paths:
            tables = [()] + [p for p in paths if isinstance(_at(raw, p), dict)]
            where = draw(st.sampled_from(tables))
            k, v = draw(keys), draw(values)
            _at(raw, where)[k] = v
            note(f"add {'.'.join(map(str, where + (k,)))} = {v!r}")
            continue
        path = draw(st.sampled_from(paths))
        parent, last, old = _at(raw, path[:-1]), path[-1], _at(raw, path)
        if op == "same type":  # a value of the same kind: the loader must read further to refuse it
            parent[last] = new = _same_type(old, draw)
        elif op == "replace":
            parent[last] = new = draw(values)
        elif op == "delete":
            del parent[last]
            new = "<deleted>"
        elif op == "retype":
            parent[last] = new = _retyped(old, draw)
        elif isinstance(old, list):  # resize
            n = draw(st.integers(0, 2 * len(old) + 3))
            new = (old * (n // max(1, len(old)) + 1))[:n] if old else draw(st.lists(values, max_size=n))
            parent[last] = new = list(new)
        else:
            parent[last] = new = [old] * draw(st.integers(0, 4))
        note(f"{op} {'.'.join(map(str, path))}: {old!r} -> {new!r}")
    return name, raw


def outcome(fn, *args, **kwargs):
    """``fn(...)``'s result, or None for the project's InputError; the package's InputWarning is
    allowed, and any other exception propagates (and fails the test)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InputWarning)
        try:
            out = fn(*args, **kwargs)
            event(f"{getattr(fn, '__name__', 'call')}: ok")
            return out
        except InputError as e:
            event(f"{getattr(fn, '__name__', 'call')}: InputError")
            msg = str(e)
            assert msg and "\n" not in msg, f"an InputError must be one line: {msg!r}"
            note(f"InputError: {msg}")
            return None


# -- the short run -------------------------------------------------------------------------------


def _kernel_kind(s: sc.Scenario):
    """What decides a scenario's compiled kernel, as far as the fuzzer needs to know."""
    raw = s.raw
    return (s.controller.name, raw.get("reference", {}).get("type", "constant"),
            tuple(d.get("type") for d in raw.get("disturbance", [])), raw.get("actuators", {}).get("type", "ideal"),
            tuple(sorted(raw.get("sensors", {}))), s.integrator, s.control)


BUILTIN_KERNELS = set()
for _, _raw in SCENARIOS:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InputWarning)
        BUILTIN_KERNELS.add(_kernel_kind(sc.from_dict(copy.deepcopy(_raw))))


def short_run(s: sc.Scenario, **kw):
    """A few steps of ``s`` (4 log intervals or control periods, at most its duration)."""
    if not LONG and _kernel_kind(s) not in BUILTIN_KERNELS:
        return None  # a kernel the built-in scenarios do not compile: loaded only (see the docstring)
    settings_ = s.settings
    duration = min(settings_.duration, 4 * max(settings_.log_interval, settings_.control_period))
    res = outcome(s.run, duration=duration, **kw)
    if res is not None:
        assert res.status, "a run returns a status"
    return res


# -- one test per loader ------------------------------------------------------------------------


@examples(400)
@given(case=mutated(SCENARIOS))
def test_fuzz_scenario(case):
    name, raw = case
    s = outcome(sc.from_dict, raw, source=f"{name}.toml")
    if s is None:
        return
    again = outcome(sc.loads, s.to_toml(), source=f"{name} (round trip)")
    assert again == s, "a scenario that loads survives its TOML round trip"
    short_run(s)


@examples(300)
@given(case=mutated(SWEEPS))
def test_fuzz_sweep_spec(case):
    name, raw = case
    sw = outcome(sweep_spec.from_dict, raw, source=f"{name}.toml")
    if sw is None:
        return
    outcome(sw.check_size)  # beyond its [limits]: one line (trial 0 can still be drawn)
    sw.digest  # noqa: B018 - the identity is computed before anything runs
    trial = outcome(sw.prepare, 0)
    if trial is not None:
        _, scen, kw = trial
        short_run(scen, **kw)


@examples(300)
@given(case=mutated(SUITES))
def test_fuzz_suite(case, tmp_path_factory):
    name, raw = case
    folder = tmp_path_factory.getbasetemp() / "fuzz_suite"  # an empty folder: relative paths find nothing
    folder.mkdir(exist_ok=True)
    suite = outcome(compare.suite_from_dict, raw, folder, f"{name}.toml")
    if suite is not None:
        assert list(suite.runs())


@examples(200)
@given(case=mutated(TUNES))
def test_fuzz_tune_spec(case, tmp_path_factory):
    name, raw = case
    folder = tmp_path_factory.getbasetemp() / "fuzz_tune"
    folder.mkdir(exist_ok=True)
    t = outcome(tune_spec.from_dict, raw, f"{name}.toml", folder)
    if t is not None:
        assert len(t.digest) == 64


rotorpy = pytest.mark.skipif(not HAVE_ROTORPY, reason="flights need RotorPy")


@rotorpy
@examples(300)
@given(case=mutated(FLIGHTS))
def test_fuzz_flight(case):
    name, raw = case
    outcome(flight.from_dict, raw, f"{name}.toml")


@rotorpy
@examples(300)
@given(case=mutated(VEHICLES if HAVE_ROTORPY else [("none", {})]), as_py_file=st.booleans())
def test_fuzz_vehicle_parameters(case, as_py_file, tmp_path_factory):
    _, qp = case
    if outcome(flight.check_quad_params, qp) is not None:
        assert flight.check_quad_params(qp)["mass"] > 0
    if as_py_file:  # the same parameters as a RotorPy-style .py file, read as data
        path = tmp_path_factory.getbasetemp() / "fuzz_quad.py"
        path.write_text(f"import numpy as np\nquad_params = {qp!r}\n")
        read = outcome(_paramfile.read_quad_params, path)
        if read is not None:
            outcome(flight.check_quad_params, read)


SUITE = None


@examples(200)
@given(case=mutated(BEST))
def test_fuzz_tuned_best_toml(case, tmp_path_factory):
    import tomli_w

    global SUITE
    if SUITE is None:
        SUITE = compare.load_suite("standard")
    _, raw = case
    folder = tmp_path_factory.getbasetemp() / "fuzz_tuned"
    folder.mkdir(exist_ok=True)
    try:
        text = tomli_w.dumps(raw)
    except (TypeError, ValueError):
        return  # not writable as TOML (e.g. an integer beyond 64 bits): no best.toml can say it
    (folder / "best.toml").write_text(text)
    out = outcome(tuned.apply_tuned, SUITE, folder)
    if out is not None:
        suite, labels = out
        assert labels and all(isinstance(c.gains, dict) for c in suite.controllers)


# -- the parameter reader on random expressions ---------------------------------------------------

_PY_NAMES = [f"x{i}" for i in range(6)]
_py_atoms = st.one_of(
    st.integers(-(2**70), 2**70).map(str),
    st.integers(0, 2**80).map(hex),
    st.sampled_from(["0x10", "0xffffff", "10", "64", "100", "1000", "2", "-1", "0", "1e308", "5e-324", "0.5", "True",
                     "None", "1j", "'a'", "''", "(100,)", "np.pi", "x", "quad_params"]),
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.sampled_from(_PY_NAMES),
)


def _py_exprs(inner):
    op = st.sampled_from(["+", "-", "*", "/", "**", "<<", "//", "%", "@"])
    seq = st.lists(inner, max_size=4).map(", ".join)
    return st.one_of(
        st.tuples(inner, op, inner).map(lambda t: f"({t[0]} {t[1]} {t[2]})"),
        st.tuples(st.sampled_from(["-", "+", "~", "not "]), inner).map(lambda t: f"({t[0]}{t[1]})"),
        seq.map(lambda s: f"[{s}]"),
        seq.map(lambda s: f"({s},)"),
        st.lists(st.tuples(inner, inner), max_size=3).map(lambda kv: "{" + ", ".join(f"{k}: {v}" for k, v in kv) + "}"),
        st.tuples(st.sampled_from(["np.array", "numpy.array", "np.ones", "np.zeros", "np.full", "len", "open"]),
                  inner).map(lambda t: f"{t[0]}({t[1]})"),
        st.tuples(st.sampled_from(_PY_NAMES), st.integers(1, 4)).map(lambda t: "[" + ", ".join([t[0]] * t[1]) + "]"),
    )


py_exprs = st.recursive(_py_atoms, _py_exprs, max_leaves=12)


@examples(300)
@given(assigned=st.lists(st.tuples(st.sampled_from(_PY_NAMES), py_exprs), min_size=1, max_size=10),
       params=py_exprs, header=st.sampled_from(["import numpy as np\n", "import numpy\n", ""]))
def test_fuzz_python_parameter_file(assigned, params, header, tmp_path_factory):
    """Random files of assignments (numbers up to 2**80, powers, shifts, lists of a name repeated so
    they double, np.array and calls that are refused): read within seconds, or one InputError line."""
    import ast
    import time

    path = tmp_path_factory.getbasetemp() / "fuzz_expr_params.py"
    text = header + "".join(f"{name} = {e}\n" for name, e in assigned) + f"quad_params = {params}\n"
    try:
        ast.parse(text)
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        return  # not a Python file: the reader's syntax error is tested elsewhere
    path.write_text(text)
    note(text)
    t = time.process_time()  # this process's time, as below: a hang (the unbounded reader's) is minutes
    out = outcome(_paramfile.read_quad_params, path)
    assert time.process_time() - t < 5.0
    if out is not None:
        assert isinstance(out, dict)


# -- the parameter reader's sizes: near and beyond each of its bounds ------------------------------


def _axis(i: int, n: int, ndim: int = 5) -> str:
    """np.array of n ones along axis i of ``ndim`` (1 on the others), written out."""
    inner = "1.0"
    for d in reversed(range(ndim)):
        inner = "[" + ", ".join([inner] * (n if d == i else 1)) + "]"
    return f"np.array({inner})"


_bits = st.one_of(st.integers(1015, 1030), st.integers(1, 4000))  # about MAX_INT = 2**1023, and anywhere
_whole_exprs = st.one_of(
    _bits.map(lambda e: f"2 ** {e}"),
    _bits.map(lambda e: f"(2 ** {e} - 1)"),
    _bits.map(lambda e: f"(-(2 ** {e}))"),
    _bits.map(lambda e: hex(2**e - 1)),  # a literal of e bits
    st.tuples(_bits, _bits).map(lambda t: f"(2 ** {t[0]}) * (2 ** {t[1]} - 1)"),
    st.tuples(st.integers(2, 64), st.integers(-2, 2)).map(  # (2**k + 1) ** n just below and above 2**1023
        lambda t: f"{2**t[0] + 1} ** {1023 // t[0] + t[1]}"),
    st.integers(300, 320).map(lambda e: f"10 ** {e}"),
    st.sampled_from(["2 ** 1023 + 2 ** 1023", "2 ** 1023 * 2.0", "2 ** 1023 / 3", "2 ** -1100", "(-2) ** 1023",
                     "(-2) ** 1024", "2 ** 1023 - 2 ** 1023", "2.0 ** 1024", "1e308 * 10"]),
)
_dims = st.sampled_from([1, 2, 10, 99, 100, 101, 999, 1000, 1001])


@st.composite
def _sized_files(draw):
    """A parameter file whose values sit about the reader's bounds: whole numbers about 2**1023,
    broadcast arrays about MAX_ELEMENTS entries (and their sum about MAX_TOTAL_ELEMENTS), lists
    nested about MAX_DEPTH deep or doubled by sharing to about MAX_ELEMENTS; (text, key)."""
    kind = draw(st.sampled_from(["whole", "broadcast", "depth", "doubling"]))
    lines = ["import numpy as np"]
    if kind == "whole":
        lines.append(f"v = {draw(_whole_exprs)}")
    elif kind == "broadcast":
        dims = draw(st.lists(_dims, min_size=1, max_size=5))
        ops = [draw(st.sampled_from(["*", "+", "-", "/"])) for _ in dims[1:]]
        lines.append("v = " + _axis(0, dims[0]) + "".join(f" {o} {_axis(i + 1, n)}"
                                                          for i, (o, n) in enumerate(zip(ops, dims[1:]))))
        for i in range(draw(st.sampled_from([0, 1, 5, 9, 10, 11]))):  # the same again: the file's total
            lines.append(f"w{i} = -v")
        if draw(st.booleans()):
            lines.append("v = np.array([v, v])")
    elif kind == "depth":
        d = draw(st.integers(28, 36))
        lines.append("v = " + "[" * d + draw(st.sampled_from(["", "1.0", "2 ** 1023"])) + "]" * d)
        if draw(st.booleans()):
            lines.append("v = np.array(v)")
    else:
        n = draw(st.integers(15, 25))  # x_n holds 2**(n + 1) - 1 entries: MAX_ELEMENTS is about 2**20
        lines.append(f"x0 = {draw(st.sampled_from(['1.0', '[]', '{}']))}")
        lines += [f"x{i + 1} = [x{i}, x{i}]" for i in range(n)]
        lines.append(f"v = {draw(st.sampled_from([f'x{n}', f'np.array(x{n})', f'{{1: x{n}, 2: x{n}}}']))}")
    key = draw(st.sampled_from(["mass", "Ixx", "num_rotors", "rotor_pos", "rotor_directions", "rI", "c_Dx",
                                "rotor_speed_max", "extra"]))
    return "\n".join(lines) + "\n", key


def _largest(v, seen=None):
    """(largest whole number, largest array, deepest nesting) in a value the reader returned (a
    list shared at several places is walked once)."""
    seen = {} if seen is None else seen
    if isinstance(v, (list, dict)):
        if id(v) not in seen:
            parts = [_largest(x, seen) for x in (v.values() if isinstance(v, dict) else v)]
            seen[id(v)] = (max((p[0] for p in parts), default=0), max((p[1] for p in parts), default=0),
                           1 + max((p[2] for p in parts), default=0))
        return seen[id(v)]
    if isinstance(v, np.ndarray):
        return 0, v.size, 0
    return (abs(v) if isinstance(v, int) else 0), 0, 0


@rotorpy
@examples(150)
@given(case=_sized_files())
def test_fuzz_parameter_reader_sizes(case, tmp_path_factory):
    """Files near and beyond each bound of the parameter reader, as one parameter of RotorPy's
    crazyflie: read within seconds (not minutes) with every value within the bounds, or one InputError line; a
    file that is read goes on to ``check_quad_params``, which also answers only in InputError."""
    import time

    text, key = case
    others = ", ".join(f"{k!r}: {v!r}" for k, v in VEHICLES[0][1].items() if k != key)
    text += f"quad_params = {{{others}, {key!r}: v}}\n"
    note(f"{key}: {text[:300]} ...")
    path = tmp_path_factory.getbasetemp() / "fuzz_sized_params.py"
    path.write_text(text)
    # this process's time (other work on the machine does not count), with room for a busy machine's
    # slower caches: what it guards against is the unbounded reader, which took minutes
    t = time.process_time()
    qp = outcome(_paramfile.read_quad_params, path)
    assert time.process_time() - t < 5.0
    if qp is None:
        return
    whole, entries, depth = _largest(qp["v"] if "v" in qp else qp[key])
    assert whole <= _paramfile.MAX_INT and entries <= _paramfile.MAX_ELEMENTS and depth <= _paramfile.MAX_DEPTH
    t = time.process_time()
    outcome(flight.check_quad_params, qp)
    assert time.process_time() - t < 5.0


# -- report's folder readers (issue 25) ----------------------------------------------------------

# the files the page of each kind of results folder reads (tests/_folders builds the folders as the
# commands write them; the tuning's is a real tiny run, its study.db Optuna's own)
FOLDER_FILES = {
    "run": ["manifest.json", "metrics.json", "timeseries.csv"],
    "run-parquet": ["manifest.json", "metrics.json", "timeseries.parquet"],
    "reproduce": ["manifest.json", "claims.json", "paper/metrics.json", "paper/timeseries.csv"],
    "sweep": ["sweep.json", "trials.parquet"],
    "compare": ["manifest.json", "results.csv", "report.md", "runs.parquet"],
    "fly": ["manifest.json", "metrics.json", "timeseries.parquet"],
    "tune": ["manifest.json", "tune.json", "validation.json", "study.db"],
}
json_values = st.recursive(st.one_of(st.none(), st.booleans(), numbers, strings),
                           lambda inner: st.lists(inner, max_size=4) | st.dictionaries(keys, inner, max_size=4),
                           max_leaves=12)


@st.composite
def file_content(draw, original: bytes, name: str):
    """New bytes for a file of a results folder: random bytes, random JSON, the original cut short,
    or (a JSON file) the original with 1-3 entries replaced by random JSON or deleted."""
    try:
        raw = json.loads(original) if name.endswith(".json") else None
    except ValueError:
        raw = None
    how = draw(st.sampled_from(["bytes", "json", "cut"] + ["entries"] * 3 * isinstance(raw, dict)))
    note(f"{name}: {how}")
    if how == "bytes":
        return draw(st.binary(max_size=3000))
    if how == "json":
        return json.dumps(draw(json_values)).encode()
    if how == "cut":
        return original[:draw(st.integers(0, max(0, len(original) - 1)))]
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(raw)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = _at(raw, path[:-1])
        if draw(st.booleans()):
            del parent[path[-1]]
            note(f"delete {'.'.join(map(str, path))}")
        else:
            parent[path[-1]] = new = draw(json_values)
            note(f"set {'.'.join(map(str, path))} = {new!r}")
    return json.dumps(raw).encode()


@pytest.fixture(scope="module")
def report_folders(tmp_path_factory):
    from tests import _folders

    root = tmp_path_factory.mktemp("fuzz_report")
    out = {"run": _folders.make_run(root / "run"), "run-parquet": _folders.make_run(root / "run-parquet", "parquet"),
           "reproduce": _folders.make_reproduce(root / "reproduce"), "sweep": _folders.make_sweep(root / "sweep"),
           "compare": _folders.make_compare(root / "compare")}
    if HAVE_ROTORPY:
        out["fly"] = _folders.make_fly(root / "fly")
    return out


REPORT_EXAMPLES = {"run": 150, "run-parquet": 60, "reproduce": 80, "sweep": 100, "compare": 100, "fly": 80,
                   "tune": 40}


def _fuzz_folder(base, kind, data, tmp_path_factory):
    import shutil

    from so3control.apps import html

    work = tmp_path_factory.getbasetemp() / f"fuzz_report_{kind}"
    shutil.rmtree(work, ignore_errors=True)
    shutil.copytree(base, work, ignore=shutil.ignore_patterns("*.png", "report.html"))
    # none to two files changed: hypothesis tries the simplest example first (no change: the page), so
    # every version of it reaches both outcomes, whatever examples its derandomized search draws
    for name in data.draw(st.lists(st.sampled_from(FOLDER_FILES[kind]), min_size=0, max_size=2, unique=True)):
        p = work / name
        p.write_bytes(data.draw(file_content(p.read_bytes() if p.exists() else b"", name)))
    page = outcome(html.render, work)
    assert page is None or page.startswith("<!DOCTYPE html>")
    return "refused" if page is None else "page"


@pytest.mark.parametrize("kind", ["run", "run-parquet", "reproduce", "sweep", "compare", "fly"])
def test_fuzz_report_folder(kind, report_folders, tmp_path_factory):
    """Random bytes, random JSON, a file cut short or a JSON entry replaced in one or two files of a
    results folder: its page is built, or ``report`` answers in one line (``InputError``)."""
    if kind not in report_folders:
        pytest.skip("a flight's page needs RotorPy")

    seen = set()

    @examples(REPORT_EXAMPLES[kind])
    @given(data=st.data())
    def fuzz(data):
        seen.add(_fuzz_folder(report_folders[kind], kind, data, tmp_path_factory))

    fuzz()
    assert seen == {"page", "refused"}, f"the examples reach both a page and a refusal: {seen}"


def test_fuzz_report_tune_folder(tmp_path_factory):
    """The same for a tuning's folder (tune.json's spec, validation.json, Optuna's study.db), from a
    real tiny tuning (about 10 s)."""
    from tests import _tiny_results

    base = _tiny_results.make(tmp_path_factory.mktemp("fuzz_tune_run"), kinds=("tune",))["tune"]

    seen = set()

    @examples(REPORT_EXAMPLES["tune"])
    @given(data=st.data())
    def fuzz(data):
        seen.add(_fuzz_folder(base, "tune", data, tmp_path_factory))

    fuzz()
    assert seen == {"page", "refused"}, f"the examples reach both a page and a refusal: {seen}"
