"""The package's compile decorator: constants passed between compiled functions share one version
of the callee, a callee that needs the constant still gets it, and ``borrowed`` views are the
arrays they view."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np

CODE = textwrap.dedent('''
    import numpy as np
    from so3control._jit import jit
    from so3control.loop._loop_parts import borrowed

    @jit
    def at(v, i):
        return v[i] * 2.0

    @jit
    def pick(tup, i):  # a heterogeneous tuple indexed by the argument: needs the literal
        return tup[i]

    @jit
    def caller(v):
        return at(v, 0) + at(v, 1) + at(v, 2) + pick((1.0, 2), 0) + pick((1.0, 2), 1)

    @jit
    def through_view(a):
        b = borrowed(a)
        for i in range(b.shape[0]):
            b[i] += 1.0
        return b.sum()

    v = np.array([1.0, 2.0, 3.0])
    print(caller(v))
    print(len(at.signatures), [str(s) for s in pick.signatures])
    a = np.arange(4.0)
    print(through_view(a), a.tolist())
''')


def test_constants_share_one_version_and_literals_still_type(tmp_path):
    env = {"SO3CONTROL_CACHE_DIR": str(tmp_path), "NUMBA_CACHE_DIR": str(tmp_path)}

    (tmp_path / "jit_probe.py").write_text(CODE)  # a file: numba caches what a file defines
    out = subprocess.run([sys.executable, "jit_probe.py"], capture_output=True, text=True, check=True,
                         env=dict(os.environ, **env), cwd=tmp_path).stdout.split("\n")
    assert float(out[0]) == 2.0 + 4.0 + 6.0 + 1.0 + 2.0
    n_at, pick_sigs = out[1].split(" ", 1)
    assert n_at == "1"  # at(v, 0), at(v, 1), at(v, 2): one int64 version, not three literal ones
    assert "Literal[int](0)" in pick_sigs and "Literal[int](1)" in pick_sigs  # the fallback kept them
    total, after = out[2].split(" ", 1)
    assert float(total) == 10.0 and after == str([1.0, 2.0, 3.0, 4.0])  # the view writes the array


def test_borrowed_uncompiled_is_the_array():
    code = ("from so3control.loop._loop_parts import borrowed; import numpy as np; a = np.zeros(2); "
            "print(borrowed(a) is a)")

    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=dict(os.environ, NUMBA_DISABLE_JIT="1")).stdout.strip()
    assert out == "True"
    assert np  # numpy imported for the compiled case above
