"""The compile cache is code: it is private, and nothing in it runs unless this package wrote it.

Issue 25: a planted ``.pyc`` beside a kernel ran, numba's index (a pickle) ran code at load, a
full disk under the cache read as if ``--out`` were full, and a user's law numba cannot type gave
51 lines and exit 1."""

import os
import stat

import pytest

from so3control import _jit
from so3control.loop import _kernel


def mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh compile cache for kernel(): SO3CONTROL_CACHE_DIR and no kernel memoised."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("SO3CONTROL_CACHE_DIR", str(folder))
    monkeypatch.setattr(_kernel, "_KERNELS", {})
    return folder


def a_kernel():
    """The generated module of a loop of built-in components (written and imported, not compiled)."""
    from so3control.components import disturbances, references
    from so3control.loop import scenario as sc

    s = sc.load("paper").with_overrides({"controller.type": "geometric_pd", "controller.preset": None,
                                         "disturbance": []})
    return _kernel.kernel(type(s.controller).law, references.table_law, [disturbances.table_law],
                          type(s.actuator).applied_law, type(s.actuator).rates_law)


# -- 1. private -----------------------------------------------------------------------------------

def test_the_cache_and_its_folders_are_created_private(cache, quiet):
    a_kernel()
    for folder in (cache, cache / "kernels", cache / "kernels" / "__pycache__"):
        assert mode(folder) == 0o700, folder


def test_the_default_cache_and_its_parent_are_created_private(tmp_path, monkeypatch):
    monkeypatch.delenv("SO3CONTROL_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    root = _jit.cache_dir()
    _jit.private_dir(root / "kernels")
    assert [mode(p) for p in (root.parent, root, root / "kernels")] == [0o700] * 3


@pytest.mark.parametrize("how", ["writable by others", "another user's"])
def test_a_cache_folder_others_can_write_is_refused_before_anything_is_loaded(cache, how, quiet):
    cache.mkdir()
    if how == "writable by others":
        cache.chmod(0o777)
        said = "can be written by other users (mode 777)"
    else:
        os.chown(cache, 12345, 12345)
        said = "belongs to another user (uid 12345)"
    marker = cache.parent / "ran"
    (cache / "kernels").mkdir()
    for name in ("so3control_kernel_planted.py", "sitecustomize.py"):
        (cache / "kernels" / name).write_text(f"open({str(marker)!r}, 'w').close()\n")
    with pytest.raises(_jit.CacheError) as e:
        a_kernel()
    message = str(e.value)
    assert said in message and str(cache) in message and "SO3CONTROL_CACHE_DIR" in message
    assert "\n" not in message and isinstance(e.value, OSError)
    assert not marker.exists()
    assert not any(p.name.startswith("so3control_kernel_") and "planted" not in p.name
                   for p in (cache / "kernels").iterdir())  # nothing written into it either


def test_a_folder_of_the_cache_an_older_release_left_open_is_made_private(cache, quiet):
    (cache / "kernels").mkdir(parents=True)
    cache.chmod(0o700)
    (cache / "kernels").chmod(0o775)
    a_kernel()
    assert mode(cache / "kernels") == 0o700


# -- 2. kernels' byte code ------------------------------------------------------------------------

def test_a_planted_pyc_beside_a_kernel_is_not_run(cache, monkeypatch, quiet):
    """Byte code in kernels/__pycache__ that matches the kernel file's mtime and size (all the
    import system checks) but is not its text: the kernel is run from its text."""
    import importlib._bootstrap_external as bootstrap
    import importlib.util
    import sys

    first = a_kernel()
    path = first.__file__
    marker = cache.parent / "ran"
    text = open(path).read().replace("from __future__ import annotations\n", "")
    planted = compile(f"open({str(marker)!r}, 'w').close()\n" + text, path, "exec")
    st = os.stat(path)
    pyc = importlib.util.cache_from_source(path)
    os.makedirs(os.path.dirname(pyc), exist_ok=True)
    with open(pyc, "wb") as f:
        f.write(bootstrap._code_to_timestamp_pyc(planted, int(st.st_mtime), st.st_size))
    monkeypatch.setattr(_kernel, "_KERNELS", {})  # as a new process: nothing memoised, nothing imported
    monkeypatch.delitem(sys.modules, first.__name__)
    importlib.invalidate_caches()
    again = a_kernel()
    assert not marker.exists()
    assert again.__name__ == first.__name__ and again is not first and callable(again.run_chunk)


# -- 3. numba's index and data, signed --------------------------------------------------------------

class Plant:
    """A pickle whose loading writes ``marker`` (the whole of a planted numba cache file)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return exec, (f"open({self.marker!r}, 'w').close()",)


def a_users_function(folder, name="law_a"):
    """A user's compiled function in a file of ``folder``: numba caches it in folder/__pycache__."""
    import importlib.util

    path = folder / f"{name}.py"
    path.write_text("import so3control\n\n\n@so3control.jit\ndef twice(x):\n    return 2.0 * x\n")
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.twice


def test_a_planted_numba_index_beside_a_users_law_is_not_unpickled(tmp_path, cache, recwarn):
    """A scenario's folder shared with its __pycache__: the index numba would read for the law holds
    a pickle that runs code. It is refused unread (one warning) and the law compiled again."""
    import pickle

    marker = tmp_path / "ran"
    twice = a_users_function(tmp_path)
    index = twice._cache._cache_file._index_path
    os.makedirs(os.path.dirname(index), exist_ok=True)
    with open(index, "wb") as f:
        pickle.dump(Plant(marker), f)
    assert twice(1.5) == 3.0
    assert not marker.exists()
    ours = [str(w.message) for w in recwarn if "compile cache" in str(w.message)]
    assert len(ours) == 1 and "not signed by this cache" in ours[0], ours
    # what it wrote instead is signed, and read back by a fresh dispatcher (a new process)
    again = a_users_function(tmp_path)
    assert again(2.0) == 4.0 and again.stats.cache_hits and not again.stats.cache_misses


def test_the_signing_key_is_private_and_a_tampered_one_replaced(cache):
    key = _jit.signing_key()
    path = cache / "signing.key"
    assert len(key) == 32 and mode(path) == 0o600 and _jit.signing_key() == key
    path.chmod(0o644)  # readable by others: whoever read it could sign
    _jit._KEYS.clear()
    assert _jit.signing_key() != key and mode(path) == 0o600


def test_a_planted_index_or_data_file_of_the_loop_is_not_unpickled(tmp_path):
    """The compiled loop's own files (kernels/__pycache__): a planted index, then a planted data
    file under a sound index. Neither runs; each next run warns once, compiles the loop again with
    the same torque, and a run after both loads from disk without compiling."""
    import pickle
    from pathlib import Path

    from tests.test_cache import heal_run

    cache = tmp_path / "cache"
    marker = tmp_path / "ran"
    first = heal_run(cache)
    kernel = Path(first["kernel"])
    for pattern in ("nbi", "*.nbc"):
        (path,) = (kernel.parent / "__pycache__").glob(f"{kernel.stem}.run_chunk-*.{pattern}")
        path.write_bytes(pickle.dumps(Plant(marker)))
        run = heal_run(cache)
        assert not marker.exists(), path
        assert run["tau"] == first["tau"] and run["misses"] >= 1
        assert len(run["warnings"]) == 1 and "not signed by this cache" in run["warnings"][0], run["warnings"]
    last = heal_run(cache)
    assert last["tau"] == first["tau"] and last["warnings"] == []
    assert last["hits"] >= 1 and last["misses"] == 0


# -- 4. I/O errors under the cache ----------------------------------------------------------------

def test_a_full_disk_under_the_cache_names_the_cache_and_how_to_move_it(cache, monkeypatch, quiet):
    import errno

    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    with pytest.raises(OSError) as e:
        a_kernel()
    monkeypatch.undo()
    assert str(e.value) == (f"cannot write the compile cache {cache / 'kernels'} (No space left on device); "
                            "free space there or set SO3CONTROL_CACHE_DIR to another folder")
    assert e.value.errno == errno.ENOSPC


def test_a_full_disk_when_numba_saves_names_its_folder(tmp_path, cache, monkeypatch):
    """numba's files of a user's law (beside its file, numba's own choice): the same one line."""
    import errno

    twice = a_users_function(tmp_path, "law_full")

    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    with pytest.raises(OSError) as e:
        twice(1.0)
    monkeypatch.undo()
    assert str(e.value) == (f"cannot write numba's compile cache {tmp_path / '__pycache__'} (No space left on "
                            "device); free space there or set NUMBA_CACHE_DIR to another folder")


def test_run_with_a_cache_that_cannot_be_made_exits_3_in_one_line_naming_it(tmp_path, monkeypatch, capsys, quiet):
    """SO3CONTROL_CACHE_DIR under a regular file: fails for root too. One line, exit 3, naming the
    cache and SO3CONTROL_CACHE_DIR, not --out (which can be written)."""
    from so3control.cli import main
    from so3control.loop import scenario as sc

    blocker = tmp_path / "a_file"
    blocker.write_text("")
    cache = blocker / "cache"
    monkeypatch.setenv("SO3CONTROL_CACHE_DIR", str(cache))
    monkeypatch.setattr(_kernel, "_KERNELS", {})
    toml = tmp_path / "s.toml"
    toml.write_text(sc.load("step_torque").with_overrides({"simulation.duration": 0.01}).to_toml())
    code = main(["run", str(toml), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if "error" in line]
    assert code == 3, err
    assert len(errors) == 1 and "Traceback" not in err, err
    assert str(cache) in errors[0] and "compile cache" in errors[0] and "SO3CONTROL_CACHE_DIR" in errors[0]
    assert "--out" not in errors[0] and str(tmp_path / "out") not in errors[0]


# -- 5. a user's law numba cannot type ---------------------------------------------------------------

@pytest.mark.parametrize("body, said", [("return {'tau': ff}", "returns DictType"),
                                        ("return undefined_thing(ff)", "name 'undefined_thing' is not defined")])
def test_a_users_law_numba_cannot_type_is_one_line_naming_its_file_and_line(tmp_path, capsys, quiet, body, said):
    from pathlib import Path

    from so3control.cli import main
    from so3control.loop import scenario as sc

    example = Path(__file__).resolve().parents[1] / "examples" / "my_pd.py"
    text = example.read_text()
    good = "    return la.add(la.add(la.scale(-p.k_R, e_R), la.scale(-p.k_Omega, e_Omega)), ff)\n"
    assert text.count(good) == 1
    law = tmp_path / f"bad_{len(body)}.py"
    law.write_text(text.replace(good, f"    {body}\n"))
    line = text[:text.index(good)].count("\n") + 1
    toml = tmp_path / "s.toml"
    toml.write_text(sc.load("step_torque").with_overrides({"simulation.duration": 0.01, "controller.preset": None,
                                                           "controller.type": f"{law}:MyPD"}).to_toml())
    code = main(["run", str(toml), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    errors = [x for x in err.splitlines() if x.startswith("so3control: error:")]
    assert code == 2, err
    assert len(errors) == 1 and "Traceback" not in err and "\x1b[" not in err, err  # numba's colours neither
    assert errors[0].startswith(f"so3control: error: {law}:{line}: "), errors[0]
    assert said in errors[0] and "the controller's law my_pd_law" in errors[0], errors[0]


def test_a_compile_error_of_the_packages_own_loop_keeps_numbas_error(quiet):
    """No user's component in the loop: numba failing is the package's bug, its traceback is kept."""
    from numba.core.errors import TypingError

    error = TypingError("Failed in nopython mode pipeline (step: nopython frontend)\nUnknown attribute 'x'")
    assert _kernel.compile_error(a_kernel(), error) is None
