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
