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
