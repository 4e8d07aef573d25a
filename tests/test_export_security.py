"""What a shared scenario (or a controller's name) can do to an export: nothing but be text.

Every name that reaches the generated C is a checked identifier, an escaped string literal, or
inert comment text; the Makefile and README take names only as comments and code spans. Checked
by compiling (gcc, clang, arm-none-eabi-gcc, all with -Werror, as ``test_export`` does), by running
the example, and by reading the preprocessed C (comments gone, after trigraphs and line splices)
for the injected marker outside string literals.
"""

from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from so3control.apps.export import c as ec
from so3control.apps.export import emit, export
from so3control.components.controllers.base import J_REF
from so3control.exceptions import InputError

HAVE_CLANG = shutil.which("clang") is not None
HAVE_ARM = shutil.which("arm-none-eabi-gcc") is not None
MARK = "so3INJ"  # in every injected text: it must never be a token of the code

# a scenario's name (a TOML string): closes the banner's comment and adds a constructor that runs
# `touch M` when the example starts (it did, before names were escaped)
SCENARIO_NAMES = [
    f'x */ int system(const char *); __attribute__((constructor)) static void {MARK}(void) '
    '{ system("touch M"); } /*',
    f"x */ int {MARK}; /* ??/\n */ \\\n \u202e $(shell touch M) \\u002a/",
]

# a controller's name (the class's, or set on the object): a newline, a line splice, a trigraph,
# a bidirectional override, make syntax, Python's quotes
CONTROLLER_NAMES = {
    "newline-make": "x\nCC = touch M; cc\n#",
    "splice": f"x *\\\n/ int {MARK}; /*",
    "trigraph": f"x *??/\n/ int {MARK}; /*",
    "bidi": "x \u202e y",
    "shell": "$(shell touch M) `x` \\",
    "python": 'x"""\nopen("M", "w")\n"""',
}


def _sampled(**over):
    from so3control.loop import scenario as sc

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sc.load("paper").with_overrides(over)


def _code(folder: Path, name: str, cc: str = "gcc") -> str:
    """The C of ``name`` as the compiler reads it (comments removed after trigraphs and line
    splices, #defines kept), string and character literals removed."""
    include = [f"-I{d}" for d in (folder, folder / "src", folder / "bench") if d.is_dir()]
    r = subprocess.run([cc, "-std=c99", "-E", "-dD", "-P", "-DSO3_CF_HOST", *include, str(folder / name)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return re.sub(r"\"(?:[^\"\\\n]|\\.)*\"|'(?:[^'\\\n]|\\.)*'", '""', r.stdout)


def _check_c(out: Path, cc: str = "gcc") -> None:
    sources = sorted(p.relative_to(out) for p in out.rglob("*") if p.suffix in (".c", ".h"))
    assert sources
    for src in sources:
        code = _code(out, str(src), cc)
        assert not re.search(rf"(?<!\w){MARK}(?!\w)", code), src  # a token of its own (not inside a checked name)


def _make(out: Path, *args) -> None:
    r = subprocess.run(["make", "-s", *args], cwd=out, capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr


# -- a scenario's name --------------------------------------------------------------------------


@pytest.mark.parametrize("k", range(len(SCENARIO_NAMES)))
def test_scenario_name_is_never_code(k, tmp_path):
    """The name is inert in every file: no code outside literals, the example builds warning-free
    (-Werror) and runs, and `touch M` never ran; the example prints the name as data."""
    evil = SCENARIO_NAMES[k]
    out = tmp_path / "x"
    export(_sampled(name=evil), out)
    _check_c(out)
    _make(out, "example")
    run = subprocess.run(["./example"], cwd=out, capture_output=True, check=True)
    assert not (out / "M").exists()
    if k == 0:
        assert evil.encode() in run.stdout.splitlines()[0]  # the literal holds the name's bytes exactly
    readme = (out / "README.md").read_text()
    assert len(readme.splitlines()) == len(_benign_readme(tmp_path).splitlines())  # the name adds no line


def _benign_readme(tmp_path) -> str:
    out = tmp_path / "benign"
    if not out.exists():
        export(_sampled(name="benign"), out)
    return (out / "README.md").read_text()


@pytest.mark.skipif(not HAVE_CLANG, reason="clang not installed")
def test_scenario_name_is_never_code_for_clang(tmp_path):
    out = tmp_path / "x"
    export(_sampled(name=SCENARIO_NAMES[0] + SCENARIO_NAMES[1]), out, precision="float")
    _check_c(out, "clang")
    _make(out, "CC=clang", "example")
    subprocess.run(["./example"], cwd=out, capture_output=True, check=True)
    assert not (out / "M").exists()


# -- a controller's name ----------------------------------------------------------------------


@pytest.mark.parametrize("which", sorted(CONTROLLER_NAMES))
def test_controller_name_is_never_code(which, tmp_path):
    """In the C, the Makefile (no command, no variable: make runs only its own recipe), the README
    (no new line) and the software-in-the-loop module (no statement)."""
    from so3control.apps.export import sil

    evil = CONTROLLER_NAMES[which]
    scen = _sampled(name="paper")
    scen.controller.name = evil  # the object's, as a class attribute would be
    try:
        out = tmp_path / "x"
        export(scen, out)
        law = ec.c_name(scen.controller)
        assert re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", law)
        _check_c(out)
        _make(out, "example")
        subprocess.run(["./example"], cwd=out, capture_output=True, check=True)
        assert not (out / "M").exists()
        make_db = subprocess.run(["make", "-pn", "example"], cwd=out, capture_output=True, text=True).stdout
        assert "touch M" not in make_db.replace("# Build", "")  # not a command, not a variable's value
        assert len((out / "README.md").read_text().splitlines()) == len(_benign_readme(tmp_path).splitlines())
        lib = ec.generate(scen.controller, "double", rate_hz=500.0)
        tree = ast.parse(sil._module_text(lib, "0" * 20, tmp_path / 'lib"x.so', scen.controller, 0.002))
        assert evil in ast.get_docstring(tree)
        called = {n.func.id for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
        assert "open" not in called
    finally:
        del scen.controller.name


@pytest.mark.skipif(not HAVE_ARM, reason="arm-none-eabi-gcc not installed")
def test_names_are_never_code_in_the_crazyflie_app(tmp_path):
    """Both kinds of name at once, in the Crazyflie app: host test and Cortex-M4F build warning-free."""
    scen = _sampled(name=SCENARIO_NAMES[0])
    scen.controller.name = "".join(CONTROLLER_NAMES.values())
    try:
        out = tmp_path / "cf"
        export(scen, out, target="crazyflie", precision="float")
        _check_c(out)
        _make(out, "-f", "Makefile.host", "host_test")
        _make(out, "-f", "Makefile.host", "arm")
        subprocess.run(["./host_test", "roll10", "20"], cwd=out, capture_output=True, check=True)
        assert not (out / "M").exists()
    finally:
        del scen.controller.name


# -- names the C compiler would take for its own -------------------------------------------------


def _keyword_law(tmp_path, gain: str, local: str = "x"):
    src = tmp_path / f"kw_{abs(hash((gain, local)))}.py"
    src.write_text(f'''
import dataclasses
from so3control import jit
from so3control.components.controllers import Controller, Gains


@jit
def kw_law(t, R, Omega, R_d, Omega_d, dOmega_d, ddOmega_d, tau_applied, c, p, dc, aux):
    {local} = -p.{gain} * Omega[0]
    return ({local}, -p.{gain} * Omega[1], -p.{gain} * Omega[2])


@dataclasses.dataclass(frozen=True)
class KWGains(Gains):
    {gain}: float = 1.5


class KW(Controller):
    name = "kw"
    law = kw_law
    GainsType = KWGains
    PRESETS = {{"default": {{}}}}
''')
    from so3control.components.controllers import controller_class

    return controller_class(f"{src}:KW")(J_REF)


@pytest.mark.parametrize("gain, why", [("register", "is a C keyword"), ("int", "is a C keyword"),
                                       ("bool", "is a C keyword"), ("true", "is a C keyword"),
                                       ("NAN", "is a name of the C library headers")])
def test_gain_named_like_c_is_refused_in_one_line(gain, why, tmp_path):
    """(`_Bool` cannot be a gain: the Params named tuple refuses a leading underscore.)"""
    ctrl = _keyword_law(tmp_path, gain)
    with pytest.raises(InputError) as e:
        ec.generate(ctrl, "double")
    message = str(e.value)
    assert message == f"`controller.gains.{gain}` {why}" + message.split(why, 1)[1]
    assert message.endswith("; rename the gain") and "\n" not in message


@pytest.mark.parametrize("local", ["HUGE_VAL", "FP_NAN", "math_errhandling"])
def test_locals_named_like_c_are_renamed_and_build(local, tmp_path):
    """A Python local that <math.h> defines is renamed; the law compiles (-Werror)."""
    from so3control.apps.export import build

    ctrl = _keyword_law(tmp_path, "k_R", local)
    lib = ec.generate(ctrl, "double")
    build.compile_shared(lib, tmp_path / "build")


# -- the emitters ---------------------------------------------------------------------------------

NASTY = ['a"b\\c', "??/", "??=??(??)??'??<??>??!??-", "tab\tnew\nline\rcr", "é1F", "\u00e9F0", "\x7f\x01",
         "\u202e bidi", "\\x41F", "*/ /* // \\\n", "é" * 600, "\U0001f600 9", "?" * 7, ""]


def test_c_string_holds_the_exact_bytes(tmp_path):
    """Every literal compiles warning-free (-Wpedantic, trigraphs on) and holds the UTF-8 of its text
    (cut to LIMIT characters): no escape swallows the next digit, no trigraph forms."""
    body = "\n".join(f"    fputs({emit.c_string(s)}, stdout);\n    fputs(\"\\n--\\n\", stdout);" for s in NASTY)
    (tmp_path / "s.c").write_text(f"#include <stdio.h>\nint main(void)\n{{\n{body}\n    return 0;\n}}\n")
    for cc in ["gcc"] + (["clang"] if HAVE_CLANG else []):
        r = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wtrigraphs", "-Werror", "s.c", "-o",
                            f"s_{cc}"], cwd=tmp_path, capture_output=True, text=True)
        assert r.returncode == 0 and not r.stderr.strip(), r.stderr
        got = subprocess.run([f"./s_{cc}"], cwd=tmp_path, capture_output=True, check=True).stdout
        want = b"".join((s if len(s) <= emit.LIMIT else s[:emit.LIMIT] + "...").encode() + b"\n--\n" for s in NASTY)
        assert got == want


def test_c_comment_is_inert():
    for s in NASTY + list(CONTROLLER_NAMES.values()) + SCENARIO_NAMES:
        t = emit.c_comment(s)
        assert "*/" not in t and "/*" not in t and "??" not in t and "\\" not in t
        assert t.isprintable() and "\u202e" not in t
        code = emit.md_code(s)
        assert "\n" not in code and code.startswith("`") and code.endswith("`")


# -- export writes only its own files in --out ----------------------------------------------------


def _cli(*args) -> int:
    from so3control.cli import main

    return main(["export", *map(str, args)])


def _one_line_error(capsys) -> str:
    lines = [x for x in capsys.readouterr().err.splitlines() if not x.startswith("so3control: warning:")]
    assert len(lines) == 1 and lines[0].startswith("so3control: error:"), lines  # (the scenario's warnings aside)
    return lines[0]


def test_export_refuses_a_folder_of_the_users(tmp_path, capsys):
    """A user's Makefile and README.md in --out survive byte for byte: export is refused, exit 2, one line."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "Makefile").write_bytes(b"all:\n\techo my own build\n")
    (out / "README.md").write_bytes(b"# my notes\n")
    assert _cli("paper", "--out", out) == 2
    assert "--out" in _one_line_error(capsys)
    assert sorted(p.name for p in out.iterdir()) == ["Makefile", "README.md"]
    assert (out / "Makefile").read_bytes() == b"all:\n\techo my own build\n"
    assert (out / "README.md").read_bytes() == b"# my notes\n"


@pytest.mark.parametrize("target, link", [("c", "Makefile"), ("c", "continuous_smc.c"), ("crazyflie", "src")])
def test_export_never_writes_through_a_symlink(target, link, tmp_path, capsys):
    """A symbolic link in an earlier export's folder (to a file outside, a dangling one, a folder
    outside) is refused in one line: the file outside keeps its bytes, the dangling target is not
    created, the folder outside stays empty."""
    out = tmp_path / "out"
    assert _cli("paper", "--target", target, "--out", out) == 0
    capsys.readouterr()
    victim = tmp_path / "victim.txt"
    victim.write_bytes(b"keep me\n")
    dangling = tmp_path / "created_outside"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    path = out / link
    shutil.rmtree(path) if path.is_dir() else path.unlink()
    path.symlink_to(elsewhere if link == "src" else victim)
    (out / "notes.txt").symlink_to(dangling)
    assert _cli("paper", "--target", target, "--out", out) == 2
    assert "symbolic link" in _one_line_error(capsys)
    assert victim.read_bytes() == b"keep me\n"
    assert not dangling.exists() and not dangling.is_symlink()
    assert list(elsewhere.iterdir()) == []


def test_export_refuses_a_lone_dangling_symlink(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "Makefile").symlink_to(tmp_path / "made_outside")
    assert _cli("paper", "--out", out) == 2
    _one_line_error(capsys)
    assert not (tmp_path / "made_outside").exists()


def test_reexport_into_an_earlier_export_works(tmp_path, capsys):
    """Again into the same folder (after `make`, whose products stay), and as another target: the
    earlier export's files are replaced, each by a new file (a hard link to an old one outside
    --out keeps the old text: no file is rewritten in place)."""
    import json

    out = tmp_path / "out"
    assert _cli("paper", "--out", out) == 0
    _make(out, "example")
    keep = tmp_path / "old_readme"
    os.link(out / "README.md", keep)
    old = keep.read_bytes()
    (out / "README.md").write_bytes(old + b"edited\n")  # the same inode as keep
    assert _cli("paper", "--out", out, "--precision", "float") == 0
    assert keep.read_bytes() == old + b"edited\n"  # the old inode untouched: README.md is a new file
    assert b"(float)" in (out / "README.md").read_bytes()
    assert (out / "example").exists()  # make's product is not the export's: left alone
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["command"] == "export" and manifest["complete"] and "Makefile" in manifest["files"]
    assert _cli("paper", "--target", "crazyflie", "--out", out) == 0
    assert (out / "src" / "so3_cf_controller.c").exists() and not (out / "continuous_smc.c").exists()


def test_export_takes_the_folder_lock(tmp_path, capsys):
    """While another so3control holds --out, export is refused in one line (exit 2) and writes
    nothing; once the lock is free it exports."""
    from so3control._files import FolderLock

    out = tmp_path / "out"
    out.mkdir()
    with FolderLock(out):
        assert _cli("paper", "--out", out) == 2
        assert "in use by another so3control" in _one_line_error(capsys)
        assert [p.name for p in out.iterdir()] == [".lock"]
    assert _cli("paper", "--out", out) == 0
    assert (out / "Makefile").is_file()


# -- software in the loop: the cached library and module are checked before they are loaded ---------

_SIL_SCRIPT = """
import sys, warnings
import numpy as np
from so3control.apps.export.sil import c_controller
from so3control.loop import scenario as sc

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    scen = sc.load("sampled")
with warnings.catch_warnings(record=True) as said:
    warnings.simplefilter("always")
    c = c_controller(scen.controller, "double", 2e-3)
for w in said:
    print("warning:", w.message)
py = scen.controller
a, s = 0.3, np.sin(0.3)
R = np.array([[np.cos(a), -s, 0.0], [s, np.cos(a), 0.0], [0.0, 0.0, 1.0]])
Omega = np.array([0.1, -0.2, 0.05])
diff, largest = 0.0, 0.0
for ctrl in (py, c):
    ctrl.reset(0.0, R, Omega, reference=scen.reference)
for k in range(5):
    t_py = py.update(k * 2e-3, R, Omega, dt=2e-3, reference=scen.reference)
    t_c = c.update(k * 2e-3, R, Omega, dt=2e-3, reference=scen.reference)
    diff, largest = max(diff, float(np.max(np.abs(t_c - t_py)))), max(largest, float(np.max(np.abs(t_py))))
assert largest > 0.1
print("diff", diff / largest)
"""


def _sil_run(cache: Path, tmp_path: Path) -> tuple[float, list[str], str]:
    """(largest torque difference C − Python over 5 updates, relative, the warnings, stderr) of a new
    process that builds (or loads) the double C law of the `sampled` scenario in ``cache``."""
    src = Path(__file__).resolve().parents[1] / "src"
    env = {**os.environ, "PYTHONPATH": str(src), "SO3CONTROL_CACHE_DIR": str(cache)}
    r = subprocess.run([sys.executable, "-c", _SIL_SCRIPT], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = r.stdout.splitlines()
    diff = float(next(x for x in lines if x.startswith("diff ")).split()[1])
    return diff, [x for x in lines if x.startswith("warning:")], r.stderr


def test_sil_library_and_module_are_checked_before_loading(tmp_path):
    """A truncated .so, a .so replaced by other bytes, a SIL module whose text was changed (to
    write a file when run) and a planted byte code beside it: each is built or written again (one
    warning), nothing planted runs, and the C law still gives the Python law's torque."""
    import importlib.util
    import json

    cache = tmp_path / "cache"
    diff, said, _ = _sil_run(cache, tmp_path)
    assert diff <= 1e-12 and not said
    (folder,) = [p for p in (cache / "sil").iterdir() if not p.name.startswith(".")]
    (so,) = folder.glob("lib*.so")
    (module,) = (cache / "kernels").glob("so3control_sil_*.py")
    built = so.read_bytes()

    so.write_bytes(built[: len(built) // 2])  # truncated
    diff, said, _ = _sil_run(cache, tmp_path)
    assert diff <= 1e-12 and len(said) == 1 and "building it again" in said[0], said
    assert so.read_bytes() == built  # the same build again (the compiler is deterministic here)
    assert json.loads((folder / "built.json").read_text())["so"]

    so.write_bytes(b"\x7fELF" + bytes(len(built) - 4))  # replaced, of the same size
    diff, said, _ = _sil_run(cache, tmp_path)
    assert diff <= 1e-12 and len(said) == 1 and "building it again" in said[0], said

    marker = tmp_path / "ran"
    good = module.read_text()
    module.write_text(f"open({str(marker)!r}, 'w').close()\n" + good)  # a module changed in the cache
    diff, said, _ = _sil_run(cache, tmp_path)
    assert diff <= 1e-12 and len(said) == 1 and "writing it again" in said[0], said
    assert not marker.exists() and module.read_text() == good

    # byte code of other text, stamped with the module's mtime and size: the import system would run it
    st = module.stat()
    code = compile(f"open({str(marker)!r}, 'w').close()\n" + good, str(module), "exec")
    pyc = Path(importlib.util.cache_from_source(str(module)))
    pyc.parent.mkdir(exist_ok=True)
    from importlib._bootstrap_external import _code_to_timestamp_pyc

    pyc.write_bytes(_code_to_timestamp_pyc(code, int(st.st_mtime), st.st_size))
    diff, said, _ = _sil_run(cache, tmp_path)
    assert diff <= 1e-12 and not said
    assert not marker.exists()


# -- a tuning's folder is a scenario for export, as for a flight's `from` ---------------------------


def _tuned_folder(tmp_path: Path, k1: float) -> Path:
    """A folder as `so3control tune` leaves it for one controller: best.toml a whole scenario."""
    import tomllib

    import tomli_w

    from so3control.loop import scenario as sc

    raw = tomllib.loads(sc.builtin_text("paper"))
    raw["controller"]["gains"] = {"k1": k1}
    folder = tmp_path / "tuned"
    folder.mkdir()
    (folder / "best.toml").write_text(tomli_w.dumps(raw))
    return folder


def test_export_takes_a_tune_folder(tmp_path, capsys):
    """`export DIR` with DIR a tuning's --out exports DIR/best.toml (its tuned k1 in the
    parameters) and says the gains are tuned; a tuning of several controllers names each
    DIR/LABEL/best.toml in one line; a folder without best.toml is one line too."""
    folder = _tuned_folder(tmp_path, 1.7)
    out = tmp_path / "out"
    assert _cli(folder, "--out", out) == 0
    said = capsys.readouterr().out
    assert f"gains tuned in {folder}" in said
    assert "1.7" in (out / "continuous_smc_params.c").read_text()

    (folder / "best.toml").write_text('[[controller]]\nlabel = "a"\ntype = "continuous_smc"\n'
                                      '[[controller]]\nlabel = "b"\ntype = "px4_cascade"\n')
    for label in ("a", "b"):
        (folder / label).mkdir()
        (folder / label / "best.toml").write_text("")
    assert _cli(folder, "--out", tmp_path / "out2") == 2
    line = _one_line_error(capsys)
    assert "2 tuned controllers" in line and str(folder / "a" / "best.toml") in line and str(folder / "b") in line

    empty = tmp_path / "empty"
    empty.mkdir()
    assert _cli(empty, "--out", tmp_path / "out4") == 2
    assert "without best.toml" in _one_line_error(capsys)
