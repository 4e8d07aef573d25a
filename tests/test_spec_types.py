"""Every spec loader checks types and ranges before use: a value of the wrong type or out of range
is one InputError naming the field (issue 15), never a TypeError, AttributeError, a hang or a
failure mid-run. And the file reader refuses what is not a small regular text file."""

import copy
import importlib.util
import os
import sys
import threading
import tomllib
from pathlib import Path

import pytest

from so3control import _files
from so3control.apps import compare, flight
from so3control.apps.sweep import spec as sweep_spec
from so3control.apps.tune import spec as tune_spec
from so3control.apps.tune import tuned
from so3control.cli import main
from so3control.exceptions import InputError

pytestmark = pytest.mark.filterwarnings("ignore::so3control.exceptions.InputWarning")


def builtin(package, name):
    return tomllib.loads(_files.builtin_text(package, name, "file"))


def changed(raw, path, value):
    """``raw`` with the value at ``path`` (keys and indices) set, or deleted when value is ...."""
    raw = copy.deepcopy(raw)
    node = raw
    for p in path[:-1]:
        node = node[p]
    if value is ...:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return raw


def refused(load, raw, *words):
    with pytest.raises(InputError) as e:
        load(raw)
    msg = str(e.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg
    return msg


# -- flight files -------------------------------------------------------------------------------

needs_rotorpy = pytest.mark.skipif(importlib.util.find_spec("rotorpy") is None, reason="needs RotorPy")


@needs_rotorpy
@pytest.mark.parametrize("path, value, words", [
    (("controller", 0, "type"), [], ["controller[0].type", "string"]),
    (("controller", 0, "type"), ..., ["controller[0]", "needs `type`"]),
    (("controller", 0, "rates"), {}, ["controller[0].rates", "string"]),
    (("controller", 0, "preset"), 3, ["controller[0].preset", "string"]),
    (("controller", 0, "label"), 3, ["controller[0].label", "string"]),
    (("controller", 0, "gains"), [1], ["controller[0].gains", "table"]),
    (("controller",), 1, ["`controller`", "list of tables"]),
    (("controller",), [1, 2], ["`controller`", "list of tables"]),
    (("trajectory",), True, ["`trajectory`", "table"]),
    (("wind",), [], ["`wind`", "table"]),
    (("wind", "type"), [], ["wind.type", "string"]),
    (("simulation",), 1.5, ["`simulation`", "table"]),
    (("vehicle",), "crazyflie", ["`vehicle`", "table"]),
    (("vehicle", "name"), [], ["vehicle.name", "string"]),
    (("disturbance",), [1], ["`disturbance`", "list of tables"]),
    (("disturbance",), "x", ["`disturbance`", "list of tables"]),
    (("name",), {}, ["`name`", "string"]),
    (("description",), 1, ["`description`", "string"]),
    (("disturbance",), [{"type": []}], ["disturbance[0].type", "string"]),  # the fuzzer: a TypeError
    (("disturbance",), [{"type": "gust", "std": 0.1, "seed": "1"}], ["disturbance[0].seed", "whole"]),
])
def test_flight_file_wrong_types(path, value, words):
    refused(flight.from_dict, changed(builtin("so3control.flights", "circle"), path, value), *words)


@needs_rotorpy
@pytest.mark.parametrize("seed", [2**40, 2**32, -1, 1.0, True, "0"])
def test_flight_seed_is_bounded_by_what_numpy_accepts(seed):
    refused(flight.from_dict, changed(builtin("so3control.flights", "circle"), ("simulation", "seed"), seed),
            "simulation.seed")


@needs_rotorpy
def test_flight_seed_at_numpys_limit_loads():
    assert flight.from_dict(changed(builtin("so3control.flights", "circle"), ("simulation", "seed"),
                                    2**32 - 1)).seed == 2**32 - 1


@needs_rotorpy
@pytest.mark.parametrize("key, value, words", [
    ("steps", [5, 5, 1e12], ["wind.steps", "whole numbers"]),
    ("steps", [5, 5, 0], ["wind.steps"]),
    ("steps", [5, 5, 2.5], ["wind.steps"]),
    ("duration", [1, 0, 1], ["wind.duration", "positive"]),
    ("min", [2, 2, 2], ["wind.min", "wind.max"]),
])
def test_flight_ladder_wind_ranges(key, value, words):
    raw = changed(builtin("so3control.flights", "circle"), ("wind",), {"type": "ladder", key: value})
    raw["vehicle"]["aero"] = True
    refused(flight.from_dict, raw, *words)


def _crazyflie():
    import numpy as np
    from rotorpy.vehicles.crazyflie_params import quad_params

    return {k: ({r: v.tolist() for r, v in x.items()} if isinstance(x, dict) else
                x.tolist() if isinstance(x, np.ndarray) else x) for k, x in quad_params.items()}


@needs_rotorpy
@pytest.mark.parametrize("key, value, words", [
    ("num_rotors", "4", ["vehicle.num_rotors", "whole number"]),
    ("num_rotors", 10**30, ["vehicle.num_rotors"]),
    ("rotor_directions", [1, -1, 1], ["vehicle.rotor_directions", "shape"]),
    ("rotor_directions", [1, -1, 1, 2], ["vehicle.rotor_directions", "1 or -1"]),
    ("rotor_directions", "up", ["vehicle.rotor_directions"]),
    ("mass", "0.03", ["vehicle.mass", "number"]),
    ("Ixy", [1, 2], ["vehicle.Ixy"]),
    ("Ixy", 1.0, ["vehicle inertia", "positive definite"]),
    ("c_Dx", ..., ["c_Dx", "lack"]),
    ("k_d", -1.0, ["vehicle.k_d", "≥ 0"]),
    ("rotor_speed_min", 1e6, ["rotor_speed_min", "below"]),
    ("motor_noise_std", {}, ["vehicle.motor_noise_std"]),
    ("rI", [0, 0], ["vehicle.rI"]),
    ("Iyy", 1e308, ["vehicle.Iyy", "beyond"]),  # found by the fuzzer: a LinAlgError
    ("rotor_pos", {"r1": [1e300, 0, 0], "r2": [0, 0, 0], "r3": [0, 0, 0], "r4": [0, 0, 0]},
     ["vehicle.rotor_pos", "beyond"]),
])
def test_vehicle_parameter_file_types_and_ranges(tmp_path, key, value, words):
    import tomli_w

    qp = _crazyflie()
    if value is ...:
        del qp[key]
    else:
        qp[key] = value
    p = tmp_path / "quad.toml"
    p.write_text(tomli_w.dumps(qp))
    raw = changed(builtin("so3control.flights", "circle"), ("vehicle",), {"params": str(p)})
    refused(flight.from_dict, raw, *words)
    # and the same as a RotorPy-style .py file
    py = tmp_path / "quad.py"
    py.write_text(f"quad_params = {qp!r}\n")
    refused(flight.from_dict, changed(raw, ("vehicle", "params"), str(py)), *words)


@needs_rotorpy
def test_vehicle_parameter_files_as_toml_and_py_load(tmp_path):
    import tomli_w

    qp = _crazyflie()
    (tmp_path / "quad.toml").write_text(tomli_w.dumps(qp))
    (tmp_path / "quad.py").write_text(f"import numpy as np\nquad_params = {qp!r}\n")
    for name in ("quad.toml", "quad.py"):
        raw = changed(builtin("so3control.flights", "circle"), ("vehicle",), {"params": str(tmp_path / name)})
        assert flight.from_dict(raw).quad_params["mass"] == 0.03


@needs_rotorpy
def test_vehicle_parameter_file_that_is_not_text(tmp_path):
    p = tmp_path / "quad.toml"
    p.write_bytes(b"\xff\xfe\x00binary")
    raw = changed(builtin("so3control.flights", "circle"), ("vehicle",), {"params": str(p)})
    refused(flight.from_dict, raw, "vehicle.params", "UTF-8")
    refused(flight.from_dict, changed(raw, ("vehicle", "params"), []), "vehicle.params", "string")


def test_python_parameter_file_cannot_grow_a_huge_number(tmp_path):
    from so3control.apps import _paramfile

    p = tmp_path / "q.py"
    p.write_text("a = 10 ** 64\nb = a ** 64\nc = b ** 64\nd = c ** 64\nquad_params = {}\n")
    with pytest.raises(InputError, match="bits"):
        _paramfile.read_quad_params(p)


# -- suite files --------------------------------------------------------------------------------


def load_suite_dict(raw):
    return compare.suite_from_dict(raw, Path("."), "suite.toml")


@pytest.mark.parametrize("path, value, words", [
    (("controller",), 1, ["`controller`", "list of tables"]),
    (("scenario",), "paper", ["`scenario`", "list of tables"]),
    (("controller", 0, "label"), 1, ["controller[0].label", "string"]),
    (("controller", 0, "type"), ..., ["controller[0]", "needs `type`"]),
    (("controller", 0, "preset"), [], ["controller[0].preset", "string"]),
    (("controller", 0, "gains"), 2.0, ["controller[0].gains", "table"]),
    (("controller", 1, "only"), "saturation_mismatch", ["controller[1].only", "list"]),
    (("controller", 1, "only"), [1], ["controller[1].only", "list"]),
    (("controller", 1, "only"), [], ["controller[1].only", "empty"]),
    (("scenario", 0, "overrides"), [1], ["scenario[0].overrides", "table"]),
    (("scenario", 0, "name"), 1, ["scenario[0].name", "string"]),
    (("scenario", 0, "label"), True, ["scenario[0].label", "string"]),
    (("name",), 1, ["`name`", "string"]),
])
def test_suite_file_wrong_types(path, value, words):
    refused(load_suite_dict, changed(builtin("so3control.suites", "standard"), path, value), *words)


# -- tuning specs -------------------------------------------------------------------------------


@pytest.mark.parametrize("path, value, words", [
    (("controller", "preset"), [], ["controller.preset", "string"]),
    (("controller", "label"), 3, ["controller.label", "string"]),
    (("samples",), 10**12, ["samples", "limits.max_samples", "[limits]"]),
    (("validation", "samples"), 10**6, ["validation.samples", "limits.max_samples"]),
    (("search", "trials"), 10**9, ["search.trials", "limits.max_trials"]),
    (("gain",), [{"name": ["a", "b"], "max": 10**9}], ["gain[0].max", "limits.max_pair"]),
    (("limits",), 1, ["`limits`", "table"]),
    (("limits",), {"max_sample": 1}, ["limits.max_sample", "max_samples"]),
    (("limits",), {"max_samples": 0}, ["limits.max_samples"]),
    (("name",), [], ["`name`", "string"]),
    (("constraint",), 1, ["`constraint`", "list of tables"]),  # found by the fuzzer: a TypeError
])
def test_tune_spec_types_and_limits(path, value, words):
    refused(tune_spec.from_dict, changed(builtin("so3control.tunes", "paper_differentiator"), path, value), *words)


def test_tune_limits_can_be_raised_and_are_not_the_identity():
    raw = builtin("so3control.tunes", "paper_differentiator")
    base = tune_spec.from_dict(raw)
    big = changed(raw, ("samples",), 20_000)
    big["limits"] = {"max_samples": 200_000, "max_trials": 10**6}
    t = tune_spec.from_dict(big)
    assert t.samples == 20_000 and t.max_trials == 10**6
    assert tune_spec.from_dict(changed(raw, ("limits",), {"max_samples": 99_999})).digest == base.digest
    assert tune_spec.from_normalized(t.normalized()).samples == 20_000  # a worker does not check again
    with pytest.raises(InputError, match="limits.max_trials"):
        base.with_trials(10**9)


def test_tune_pair_bound_within_the_limit_loads():
    raw = builtin("so3control.tunes", "paper_differentiator")
    raw["gain"].append({"name": ["a", "b"], "max": 21})
    space = tune_spec.from_dict(raw).studies[0].space
    assert any(g.pairs for g in space.gains)


# -- compare --tuned DIR ------------------------------------------------------------------------


@pytest.mark.parametrize("content, words", [
    (b"\x89PNG\r\n\x1a\n\x00\x00binary", ["best.toml", "UTF-8"]),
    (b"[controller]\npreset = \"levant\"\n", ["needs `type`"]),
    (b"[controller]\ntype = 1\n", ["needs `type`"]),
    (b"[[controller]]\ntype = \"continuous_smc\"\nlabel = 2\n", ["label", "string"]),
    (b"[controller]\ntype = \"continuous_smc\"\ngains = { k_o = \"x\" }\n", ["gains", "numbers"]),
    (b"controller = 3\n", ["no [controller] table"]),
    (b"controller = []\n", ["no [controller] table"]),
    (b"controller = [1]\n", ["must be a table"]),
    (b"[controller\n", ["not valid TOML"]),
])
def test_compare_tuned_with_a_bad_best_toml(tmp_path, content, words):
    (tmp_path / "best.toml").write_bytes(content)
    with pytest.raises(InputError) as e:
        tuned.apply_tuned(compare.load_suite("standard"), tmp_path)
    for w in words:
        assert w in str(e.value), str(e.value)


def test_compare_tuned_binary_best_toml_from_the_cli(tmp_path, capsys):
    (tmp_path / "t").mkdir()
    (tmp_path / "t" / "best.toml").write_bytes(bytes(range(256)))
    assert main(["compare", "standard", "--out", str(tmp_path / "o"), "--tuned", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "UTF-8" in err[0]


# -- sweep specs --------------------------------------------------------------------------------


@pytest.mark.parametrize("path, value, words", [
    (("limits",), [], ["`limits`", "table"]),
    (("scenario",), 3, ["`scenario`"]),
    (("param",), 3, ["`param`"]),
    (("param", 0), [], ["param[0]", "table"]),
    (("param", 0, "key"), [], ["param[0].key"]),
    (("param", 0, "dist"), {}, ["param[0].dist"]),
    (("grid",), "x", ["`grid`"]),
    (("success",), 1, ["`success`"]),
    (("seed",), "0", ["`seed`", "number"]),
    (("repeats",), 2.5, ["`repeats`", "whole"]),
])
def test_sweep_spec_wrong_types(path, value, words):
    refused(sweep_spec.from_dict, changed(builtin("so3control.sweeps", "robustness_grid"), path, value), *words)


# -- the file reader ----------------------------------------------------------------------------


def test_a_spec_file_is_capped_in_size_and_the_error_says_so(tmp_path):
    p = tmp_path / "big.toml"
    p.write_text("# " + "x" * (_files.MAX_BYTES + 10) + "\n")
    with pytest.raises(InputError, match="1 MiB"):
        _files.read(p, "so3control.scenarios", "scenario")
    with pytest.raises(InputError, match="1 MiB"):
        _files.parse_toml("# " + "x" * (_files.MAX_BYTES + 10), "<text>")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_a_fifo_named_toml_is_refused_without_hanging(tmp_path, capsys):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    result = {}

    def run():
        result["code"] = main(["run", str(fifo), "--out", str(tmp_path / "o"), "--no-plots"])

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(20)
    if t.is_alive():  # unblock the reader so the test process can end, then fail
        with open(fifo, "w"):
            pass
        pytest.fail("reading a FIFO named *.toml hangs")
    assert result["code"] == 2
    err = capsys.readouterr().err
    assert "not a regular file" in err


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
@pytest.mark.parametrize("cmd", ["run", "sweep", "compare"])
def test_a_device_is_refused_not_read(tmp_path, capsys, cmd):
    assert main([cmd, "/dev/zero", "--out", str(tmp_path / "o")]) == 2
    assert "not a regular file" in capsys.readouterr().err


def test_a_directory_is_refused(tmp_path):
    d = tmp_path / "dir.toml"
    d.mkdir()
    with pytest.raises(InputError, match="directory"):
        _files.read(d, "so3control.scenarios", "scenario")


@pytest.mark.parametrize("text", [
    "a = " + "[" * 5000 + "]" * 5000 + "\n",
    "a = " + "{ b = " * 2000 + "1" + " }" * 2000 + "\n",
    "[" + ".".join(["t"] * 2000) + "]\n",
], ids=["arrays", "inline tables", "dotted header"])
def test_deep_nesting_is_one_line_not_a_recursion_error(tmp_path, capsys, text):
    if sys.getrecursionlimit() > 100_000:
        pytest.skip("the recursion limit is raised: the parser does not fail")
    p = tmp_path / "deep.toml"
    p.write_text(text)
    with pytest.raises(InputError, match="nests"):
        _files.parse_toml(text, "deep.toml")
    assert main(["run", str(p), "--out", str(tmp_path / "o"), "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err


def test_deep_arrays_name_the_nesting():
    with pytest.raises(InputError, match="nests"):
        _files.parse_toml("a = " + "[" * 5000 + "]" * 5000, "deep.toml")


def test_a_built_in_name_that_is_not_a_string_is_refused():
    with pytest.raises(InputError, match="file path or the name"):
        _files.read(["paper"], "so3control.scenarios", "scenario")


@pytest.mark.parametrize("param, words", [
    # found by the fuzzer: max_deg = -0.0 passed 0 ≤ min ≤ max, then numpy's uniform failed mid-sweep
    ({"key": "initial.attitude", "dist": "bounded_angle", "max_deg": -0.0}, None),
    ({"key": "disturbance.0.onset", "dist": "uniform", "low": -1e308, "high": 1e308}, ["overflows"]),
    ({"key": "initial.Omega", "dist": "uniform", "low": -1e308, "high": 1e308}, ["overflows"]),
    ({"key": "initial.Omega", "dist": "normal", "std": 1e308}, ["std", "beyond a float"]),
    ({"key": "disturbance.0.amplitude", "dist": "normal", "std": 1e307, "mean": 0.1}, ["std", "beyond a float"]),
])
def test_sweep_draws_that_numpy_cannot_make_are_refused_at_load(param, words):
    raw = builtin("so3control.sweeps", "paper_large_angles")
    raw["param"] = [param]
    if words is None:  # -0.0 is 0.0: loads, and trial 0 draws
        _, scen, kw = sweep_spec.from_dict(raw).prepare(0)
        assert kw["R0"].shape == (3, 3)
    else:
        refused(sweep_spec.from_dict, raw, "param[0]", *words)


def test_an_input_error_about_an_array_is_one_line():
    import numpy as np

    from so3control.validate import finite_array

    with pytest.raises(InputError) as e:
        finite_array("plant.J", np.diag([np.inf, 0.1, 0.15]))
    assert "\n" not in str(e.value) and "inf" in str(e.value)


@pytest.mark.parametrize("name", ["x" * 5000, "a/" * 3000 + "b.toml", "x" * 300 + ".toml", "bad\x00name"])
def test_a_name_the_system_refuses_is_an_input_error(tmp_path, name):
    """Found by the fuzzer: a tune's scenario naming a 5,000-character path gave OSError (name too long)."""
    raw = builtin("so3control.tunes", "paper_differentiator")
    raw["scenario"] = name
    with pytest.raises(InputError):
        tune_spec.from_dict(raw, base_dir=tmp_path)
    sw = builtin("so3control.sweeps", "paper_large_angles")
    sw["scenario"] = name
    with pytest.raises(InputError):
        sweep_spec.from_dict(sw, base_dir=tmp_path)
    with pytest.raises(InputError):
        load_suite_dict(changed(builtin("so3control.suites", "standard"), ("scenario", 0, "name"), name))
    if importlib.util.find_spec("rotorpy") is not None:
        with pytest.raises(InputError):
            flight.from_dict(changed(builtin("so3control.flights", "circle"), ("vehicle",),
                                     {"params": name + ".toml"}))


@pytest.mark.parametrize("kind, where", [
    ("so3control.components.controllers.base:Controller", "controller"),
    ("so3control.apps.flight:Trajectory", "trajectory"),
])
def test_the_base_class_itself_is_not_a_component(kind, where):
    """Found by the fuzzer: a suite controller `type = "so3control.components.controllers.base:Controller"` passed
    the subclass check and then failed with AttributeError (no GainsType)."""
    from so3control.loop import scenario as sc

    if where == "controller":
        with pytest.raises(InputError, match="base class itself"):
            sc.from_dict({"plant": {"J": [0.1, 0.1, 0.15]}, "controller": {"type": kind}})
        refused(load_suite_dict, changed(builtin("so3control.suites", "standard"), ("controller", 0, "type"), kind),
                "base class itself")
    elif importlib.util.find_spec("rotorpy") is not None:
        refused(flight.from_dict, changed(builtin("so3control.flights", "circle"), ("trajectory",), {"type": kind}),
                "base class itself")
