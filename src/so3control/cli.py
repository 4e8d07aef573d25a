"""The ``so3control`` command: a thin layer over the library.

    so3control scenarios                  list the built-in scenarios
    so3control show NAME                  print a built-in scenario's TOML (copy it to start your own)
    so3control run SCENARIO --out DIR     simulate; write timeseries.csv, metrics.json, figures, report.html
    so3control reproduce [--out DIR]      the paper's simulation with both presets, and report.md
    so3control compare SUITE --out DIR    controllers × scenarios: results.csv, report.md, plots
    so3control sweep SPEC --out DIR       Monte Carlo / grid sweep (resumable; --trial K, --scheduler)
    so3control flights                    list the built-in RotorPy flights (`show NAME` prints one)
    so3control fly FLIGHT --out DIR       fly RotorPy's quadrotor (--compare: SE3 and every listed law)
    so3control tune SPEC --out DIR        tune a controller's gains (resumable; --trials, --workers, --scheduler)
    so3control report DIR                 build DIR/report.html again (interactive figures; opens offline)
    so3control export SCENARIO --target c|crazyflie --out DIR [--precision float|double]
                                          the scenario's controller as a C99 library (README, Makefile)
                                          or a Crazyflie out-of-tree controller app

Exit codes: 0 done; 1 a simulation diverged (what it computed is written), or a tune found no
feasible candidate (no gains written); 2 bad input (one line, before any work); 3 a file could not
be read or written (out of space, permissions: one line, no partial file left, the results folder
not marked complete); 130 interrupted (Ctrl-C), 143 terminated (SIGTERM), 129 hung up (SIGHUP):
each handled as Ctrl-C is, no temporary file left, the folder not marked complete. Anything else
keeps its traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import tempfile
import threading
import warnings
from pathlib import Path

from so3control._files import Output
from so3control._text import suggest
from so3control.exceptions import InputError

PROG = "so3control"
EXIT_DIVERGED, EXIT_INPUT, EXIT_IO = 1, 2, 3


def _warning_line(message, category, filename, lineno, file=None, line=None):
    print(f"{PROG}: warning: {message}", file=sys.stderr)


def cmd_scenarios(args) -> int:
    from so3control.loop import scenario as sc

    width = max(map(len, sc.builtin_names())) + 2
    for name in sc.builtin_names():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # listing is not running: no warnings about contents
            s = sc.load(name)
        first = " ".join(s.description.split())
        print(f"{name:{width}s} {first[:100]}{'...' if len(first) > 100 else ''}")
    return 0


# every kind of file the package ships, in the order `show` looks a name up
BUILTIN_KINDS = (("so3control.scenarios", "scenario"), ("so3control.flights", "flight"),
                 ("so3control.sweeps", "sweep spec"), ("so3control.tunes", "tuning spec"),
                 ("so3control.suites", "comparison suite"))


def cmd_show(args) -> int:
    from so3control import _files

    kinds = [(package, what, _files.builtin_names(package)) for package, what in BUILTIN_KINDS]
    found = [(package, what) for package, what, names in kinds if args.name in names]
    if not found:
        every = [n for _, _, names in kinds for n in names]
        listing = "; ".join(f"{what}s: {', '.join(names)}" for _, what, names in kinds)
        raise InputError(f"no built-in file {args.name!r}" + suggest(args.name, every) + f" (built-in {listing})")
    package, what = found[0]
    if len(found) > 1:
        print(f"so3control show: {args.name!r} is also a built-in " + ", ".join(w for _, w in found[1:])
              + f"; this is the {what}", file=sys.stderr)
    sys.stdout.write(_files.builtin_text(package, args.name, what))
    return 0


def _float_arg(name, value):
    from so3control.validate import positive

    return None if value is None else positive(name, value)


def writable_out(path, flag: str = "--out") -> Path:
    """``path`` as an output directory that can be written, checked before any work: an InputError
    (one line naming ``flag`` and the fix) for a filesystem root, an existing file, a path under a
    file, or a place where no file can be created. Nothing is created here."""
    if not isinstance(path, (str, Path)) or not str(path).strip():
        raise InputError(f"`{flag}` is empty; give a directory for the results, e.g. {flag} runs/NAME")
    out = Path(path).expanduser()
    full = out.resolve()
    if full == full.parent:
        raise InputError(f"`{flag}` is the filesystem root {full}; give a directory for the results, "
                         f"e.g. {flag} runs/NAME")
    if full.exists() and not full.is_dir():
        raise InputError(f"`{flag}` {out} is an existing file, not a directory; give a directory for the results")
    probe_dir = full
    while not probe_dir.exists():
        probe_dir = probe_dir.parent
    if not probe_dir.is_dir():
        raise InputError(f"`{flag}` {out} cannot be created: {probe_dir} is a file; give a directory path")
    try:  # what os.access cannot tell (a read-only filesystem, root's rights): try to write
        with tempfile.TemporaryFile(dir=probe_dir):
            pass
    except OSError as e:
        raise InputError(f"`{flag}` {out} cannot be written ({probe_dir}: {e.strerror}); "
                         "give a directory you can write to") from None
    return out


def _controller_line(ctrl) -> str:
    """'continuous_smc (paper)', or with the gains that differ from the preset's named (a tuned
    best.toml, a scenario's own gains): 'continuous_smc (preset levant; gains set: L = 20)'."""
    preset = type(ctrl).PRESETS.get(ctrl.preset, {})
    own = {k: v for k, v in ctrl.gains.as_dict().items() if k in preset and v != preset[k]}
    if not own:
        return f"{ctrl.name} ({ctrl.preset})"
    return (f"{ctrl.name} (preset {ctrl.preset}; gains set: "
            + ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v!r}" for k, v in own.items()) + ")")


def cmd_run(args) -> int:
    from so3control.loop import scenario as sc

    out = writable_out(args.out)
    scen = sc.load(args.scenario)
    over = {}
    if args.duration is not None:
        over["simulation.duration"] = _float_arg("--duration", args.duration)
    if args.dt is not None:
        over["simulation.dt"] = _float_arg("--dt", args.dt)
    if over:  # validated, and the run's budget checked, like the file's own values
        scen = scen.with_overrides(over)
    print(f"running {scen.name}: {_controller_line(scen.controller)}, {scen.duration:g} s at dt = {scen.dt:g} s ...")
    output = Output(out, "run")  # checked before the run
    log = f"timeseries.{args.format}"
    from so3control.loop.results import LogWriter

    sink = LogWriter(output.path(log), args.format)  # the log written beside the loop, as it runs
    try:
        res = scen.run(log_sink=sink)
    except BaseException:
        sink.abort()
        raise
    sink.close()
    res.write_metrics(output.path("metrics.json"))
    written = [log, "metrics.json"]
    if not args.no_plots:
        from so3control.apps.plotting import paper_figures

        figures = paper_figures(res, out, title=scen.name)
        output.add(figures)
        written += [p.name for p in figures]
        output.add([_html_report(out)])
        written.append("report.html")
    output.done()
    lm = res.loop_metrics
    own = "".join(f", {k} {lm[k]:.3g}" + ("" if u == "-" else f" {u}")  # the scenario's own [[metric]] results
                  for k, u in res.info.get("own_metrics", {}).items())
    print(f"{res.message}; final error {lm['final_error_deg']:.3g}°, settling time {lm['settling_time']:.3g} s, "
          f"effort {lm['effort']:.3g} N²·m²·s{own}")
    print(f"wrote {out}/: {', '.join(written)}")
    if not res.success:
        print(f"{PROG}: simulation {res.message}; the log up to there is in {out}/", file=sys.stderr)
        return EXIT_DIVERGED
    return 0


def cmd_reproduce(args) -> int:
    from so3control.apps.reproduce import reproduce

    out = writable_out(args.out)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the printed preset's k_c ≤ 1 and (35) are the point here
        summary = reproduce(out, dt=_float_arg("--dt", args.dt), progress=print)
    for preset, s in summary.items():
        verdict = ", ".join(f"{n}: {'holds' if h else 'does not hold'}" for n, h in s["claims"].items())
        print(f"{preset:7s} claims {verdict}")
    print(f"wrote {out}/report.md, {out}/paper/, {out}/levant/")
    return 0


def cmd_sweep(args) -> int:
    import math

    from so3control.apps import sweep

    writable_out(args.out)
    spec = sweep.load(args.spec)
    if args.chunk_size is not None and args.chunk_size < 1:
        raise InputError(f"--chunk-size must be ≥ 1, got {args.chunk_size}")
    if args.trial is not None:
        row, res = sweep.run_single(spec, args.trial, args.out, plots=not args.no_plots)
        print(f"trial {args.trial} (seed {row['seed']}): {row['status']}, "
              f"{'success' if row['success'] else 'failure'}; final error {row.get('final_error_deg', math.nan):.3g}°, "
              f"settling time {row.get('settling_time', math.nan):.3g} s; {row['message']}")
        shown = (sorted(p.name for p in Path(args.out).iterdir() if p.suffix in (".png", ".html"))
                 if res is not None and not args.no_plots else [])  # with --no-plots, any there are older
        print(f"wrote {args.out}/: trial.parquet, metrics.json" + (", timeseries.csv" if res is not None else "")
              + "".join(f", {name}" for name in shown))
        return EXIT_DIVERGED if row["status"] == "diverged" else 0  # as `so3control run` does
    s = sweep.run(spec, args.out, workers=args.workers, scheduler=args.scheduler, chunk_size=args.chunk_size,
                  spec_arg=args.spec, plots=not args.no_plots)
    rate = f"; {s['steps_per_s']:,.0f} trial-steps/s on {s['workers']} worker(s)" if s["computed"] else ""
    print(f"{s['n_trials']:,} trials ({s['computed']:,} computed now, {s['seconds']:.1f} s{rate}); "
          f"success rate {100 * s['success_rate']:.2f} %")
    print(f"wrote {s['table']}" + (f", {s['report']}" if "report" in s else ""))
    return 0


def cmd_tune(args) -> int:
    import math

    from so3control.apps import tune

    writable_out(args.out)
    tune.require_optuna()
    spec = tune.load(args.spec)
    if args.trials is not None:
        spec = spec.with_trials(args.trials)
    s = tune.run(spec, args.out, workers=args.workers, scheduler=args.scheduler, spec_arg=args.spec,
                 plots=not args.no_plots)
    for line in s.get("lines", []):
        print(line)
    rate = s.get("runs_per_s", math.nan)
    speed = (f"{rate:.1f} candidate-runs/s on {s['workers']} worker(s)" if math.isfinite(rate)
             else "every candidate already evaluated")  # a warm resume runs none
    print(f"wrote {s['out']}/: {', '.join(s['files'])} ({s['seconds']:.1f} s, {speed})")
    if not s.get("feasible", True):
        print("so3control tune: no feasible candidate" + (" for some controllers" if len(s.get("results", ())) > 1
              else "") + ", so no tuned gains (see the line above)", file=sys.stderr)
        return EXIT_DIVERGED
    return 0


def cmd_compare(args) -> int:
    from so3control.apps.compare import load_suite, run_suite

    out = writable_out(args.out)
    suite = load_suite(args.suite)
    tuned = None
    if args.tuned:
        from so3control.apps.tune import apply_tuned

        suite, labels = apply_tuned(suite, args.tuned)
        tuned = (str(args.tuned), labels)
        print(f"gains tuned in {args.tuned}: {', '.join(labels)}")
    n = len(list(suite.runs()))
    full = len(suite.controllers) * len(suite.scenarios)
    print(f"suite {suite.name}: {n} runs of {len(suite.controllers)} controllers on {len(suite.scenarios)} scenarios"
          + (f" ({full - n} pairs left out by the controllers' `only`)" if n < full else ""))
    rows = run_suite(suite, out, progress=not args.no_progress, tuned=tuned, workers=args.workers)
    bad = [r for r in rows if r["status"] != "ok"]
    print(f"wrote {out}/results.csv, {out}/report.md and plots" + (f"; {len(bad)} run(s) diverged" if bad else ""))
    return EXIT_DIVERGED if bad else 0


def _html_report(out) -> Path:
    from so3control.apps import html

    return html.build(out)


def cmd_report(args) -> int:
    from so3control import _trust
    from so3control._files import FolderLock
    from so3control.apps import html

    html.kind_of(args.dir)  # a folder of results, before its .lock is made
    # not while another command writes it; a folder from someone else is drawn, none of its code run
    with FolderLock(args.dir), _trust.no_code("`so3control report`"):
        path = html.build(args.dir)
    print(f"wrote {path} ({html.kind_of(args.dir)}, {path.stat().st_size / 1e6:.1f} MB; opens offline)")
    return 0


def cmd_export(args) -> int:
    from so3control.apps.export import export
    from so3control.loop import scenario as sc

    out = writable_out(args.out)
    scenario, tuned = _tuned_scenario(args.scenario)
    scen = sc.load(scenario)
    precision = args.precision or ("float" if args.target == "crazyflie" else "double")
    written = export(scen, out, target=args.target, precision=precision)
    c = scen.controller
    print(f"exported {c.name} ({c.preset}) of {scen.name}" + (f", gains tuned in {tuned}," if tuned else "")
          + f" as C99, {precision}: {', '.join(str(p.relative_to(out)) for p in written)}")
    if args.target == "crazyflie":
        print(f"wrote {out}/; build with `make -C {out} CRAZYFLIE_BASE=/path/to/crazyflie-firmware`, test on the host "
              f"with `make -C {out} -f Makefile.host host_test` (see {out}/README.md)")
    else:
        print(f"wrote {out}/; build with `make -C {out}` (see {out}/README.md)")
    return 0


def _tuned_scenario(name):
    """(the scenario to load, the tuning folder or None): a `so3control tune` --out folder stands for
    its best.toml, a whole scenario when one controller was tuned, as a flight's `from` takes it; a
    tuning of several names each one's DIR/LABEL/best.toml."""
    from so3control import _files

    folder = Path(name)
    if not folder.is_dir():
        return name, None
    best = folder / "best.toml"
    if not best.is_file():
        raise InputError(f"`SCENARIO` {folder} is a folder without best.toml; give a scenario file, a built-in "
                         "scenario or the --out folder of a finished `so3control tune`")
    ctrl = _files.parse_toml(_files.read_file(best, "scenario"), str(best)).get("controller")
    if isinstance(ctrl, list):
        each = sorted(str(p) for p in folder.glob("*/best.toml"))
        raise InputError(f"{best} holds {len(ctrl)} tuned controllers; export one of them as a whole scenario: "
                         + (", ".join(each) if each else "rerun `so3control tune` to write DIR/LABEL/best.toml"))
    return best, folder


# -- RotorPy flights (so3control.apps.flight) --------------------------------------------------------


def cmd_flights(args) -> int:
    from so3control.apps import flight

    for name in flight.builtin_names():
        fl = flight.load(name)
        first = " ".join(fl.description.split())
        print(f"{name:14s} {first[:100]}{'...' if len(first) > 100 else ''}")
    return 0


def cmd_fly(args) -> int:
    from so3control.apps import flight

    out = writable_out(args.out)
    fl = flight.load(args.flight).with_changes(vehicle=args.vehicle, duration=args.duration)
    if args.compare:
        print(f"flying {fl.name} on the {fl.vehicle}: se3 and {len(fl.controllers)} attitude law(s), "
              f"{fl.duration:g} s ...")
        def said(label, r):
            why = "" if r.success else f" ({r.message})"
            print(f"  {label:24s} {r.status}{why}: position RMS {r.metrics['position_rms_mm']:.3g} mm, "
                  f"attitude RMS {r.metrics['attitude_rms_deg']:.3g}°")

        rows = flight.compare(fl, out, plots=not args.no_plots, progress=said)
        print(f"wrote {out}/results.csv, {out}/report.md" + ("" if args.no_plots else ", report.html and figures"))
        return 0 if all(r["status"] == "ok" for r in rows) else EXIT_DIVERGED
    output = Output(out, "fly")  # checked before the flight
    res = flight.fly(fl, args.controller)
    written = flight.write(res, output, plots=not args.no_plots)
    m = res.metrics
    print(f"{fl.name} on the {fl.vehicle} with {res.controller}: {res.status}; "
          f"position RMS {m['position_rms_mm']:.3g} mm, "
          f"attitude RMS {m['attitude_rms_deg']:.3g}° after {fl.startup:g} s")
    print(f"wrote {out}/: {', '.join(written)}")
    if not res.success:
        print(f"{PROG}: flight {res.status} ({res.message}); the log up to there is in {out}/", file=sys.stderr)
        return EXIT_DIVERGED
    return 0


def _add_flight_commands(sub) -> None:
    s = sub.add_parser("flights", help="list the built-in RotorPy flights")
    s.set_defaults(func=cmd_flights)
    s = sub.add_parser("fly", help="fly a flight file on RotorPy's quadrotor (pip install 'so3control[rotorpy]')")
    s.add_argument("flight", help="a flight .toml file or a built-in flight (see `so3control flights`)")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--compare", action="store_true", help="fly SE3 and every listed controller: results.csv, report.md")
    s.add_argument("--controller", metavar="LABEL", help="the listed controller to fly (default the first; se3: SE3)")
    s.add_argument("--vehicle", help="override the vehicle: crazyflie, hummingbird or a parameter file")
    s.add_argument("--duration", type=float, help="override the duration [s]")
    s.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    s.set_defaults(func=cmd_fly)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Robust attitude control on SO(3).")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(func=cmd_scenarios)

    s = sub.add_parser("show", help="print a built-in file as TOML: a scenario, flight, sweep, tuning spec or suite")
    s.add_argument("name")
    s.set_defaults(func=cmd_show)

    s = sub.add_parser("run", help="simulate a scenario file or built-in scenario")
    s.add_argument("scenario", help="a .toml file or a built-in name (see `so3control scenarios`)")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--duration", type=float, help="override the duration [s]")
    s.add_argument("--dt", type=float, help="override the integration step [s]")
    s.add_argument("--no-plots", action="store_true", help="skip the PNG figures and report.html")
    s.add_argument("--format", choices=("csv", "parquet"), default="csv",
                   help="format of the log timeseries.* (default csv)")
    s.set_defaults(func=cmd_run)

    s = sub.add_parser("compare", help="run a comparison suite (built-in: standard)")
    s.add_argument("suite", help="a suite .toml file or a built-in suite name")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.add_argument("--tuned", metavar="DIR", help="use the gains of a `so3control tune` output directory")
    s.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: all cores)")
    s.set_defaults(func=cmd_compare)

    s = sub.add_parser("reproduce", help="reproduce the paper's simulation and test its claims")
    s.add_argument("--out", default="results/reproduce", help="output directory (default results/reproduce)")
    s.add_argument("--dt", type=float, help="integration step [s] (default the scenario's, 1e-4)")
    s.set_defaults(func=cmd_reproduce)

    s = sub.add_parser("sweep", help="run (or resume) a Monte Carlo / grid sweep; --trial K reruns one trial")
    s.add_argument("spec", help="a sweep .toml file or a built-in sweep name (e.g. paper_large_angles)")
    s.add_argument("--out", required=True, help="results directory (rerun the same command to resume)")
    s.add_argument("--trial", type=int, metavar="K", help="rerun only trial K, with its full log, into --out")
    s.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: all cores)")
    s.add_argument("--scheduler", metavar="ADDRESS", help="run the chunks on this Dask scheduler")
    s.add_argument("--chunk-size", type=int, metavar="N", help="trials per saved chunk (default: automatic)")
    s.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    s.set_defaults(func=cmd_sweep)

    _add_flight_commands(sub)
    s = sub.add_parser("tune", help="tune a controller's gains on scenarios with robustness draws (resumable)")
    s.add_argument("spec", help="a tuning .toml file or a built-in spec name (e.g. paper_differentiator)")
    s.add_argument("--out", required=True, help="results directory (rerun the same command to resume)")
    s.add_argument("--trials", type=int, metavar="N", help="candidates per controller (default: the spec's)")
    s.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: all cores)")
    s.add_argument("--scheduler", metavar="ADDRESS", help="evaluate the candidates on this Dask scheduler")
    s.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    s.set_defaults(func=cmd_tune)

    s = sub.add_parser("report", help="build report.html again for a results directory (any command's --out)")
    s.add_argument("dir", help="the --out directory of run, reproduce, compare, sweep, tune or fly")
    s.set_defaults(func=cmd_report)

    s = sub.add_parser("export", help="write a scenario's controller as a C99 library (README, Makefile)")
    s.add_argument("scenario", help="a .toml file, a built-in name (see `so3control scenarios`) or a "
                   "`so3control tune` --out folder (its best.toml)")
    s.add_argument("--target", choices=("c", "crazyflie"), default="c",
                   help="c: a C99 library; crazyflie: an out-of-tree controller app for its firmware (float)")
    s.add_argument("--out", required=True, help="output directory")
    s.add_argument("--precision", choices=("float", "double"),
                   help="real type of the C code (default: double for c, float for crazyflie)")
    s.set_defaults(func=cmd_export)
    for s in sub.choices.values():
        s.add_argument("--allow-code", action="append", metavar="PATH", default=[],
                       help="let the files given run .py files under PATH too (by default only those in each "
                            "file's own folder; see the README)")
    return p


class Interrupted(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised where Ctrl-C's KeyboardInterrupt is, so that the same clean-up runs
    (the log's temporary file removed, finished chunks saved, the folder not marked complete);
    the command exits 128 + ``signum``."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise_interrupted(signum, frame):
    raise Interrupted(signum)


_HANDLED = (signal.SIGTERM, signal.SIGHUP)
_replaced: dict = {}  # signal -> the handler main() replaced, while it runs
_fork_hook = []


def _restore_in_child() -> None:
    """A process forked while main() runs (a pool's worker) gets the signals' earlier handlers
    back: the parent stops it with SIGTERM, which must end it, not raise in it."""
    for sig, handler in _replaced.items():
        with contextlib.suppress(ValueError, OSError):  # forked from a thread: not settable there
            signal.signal(sig, handler)


@contextlib.contextmanager
def _signals_as_interrupts():
    """SIGTERM and SIGHUP raise ``Interrupted`` meanwhile (in the main thread; one that the process
    inherited as ignored, e.g. under nohup, stays ignored); the earlier handlers come back after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if not _fork_hook and hasattr(os, "register_at_fork"):
        os.register_at_fork(after_in_child=_restore_in_child)
        _fork_hook.append(True)
    replaced = {}
    for sig in _HANDLED:
        old = signal.getsignal(sig)
        if old is signal.SIG_IGN:
            continue
        replaced[sig] = signal.SIG_DFL if old is None else old
        signal.signal(sig, _raise_interrupted)
    _replaced.update(replaced)
    try:
        yield
    finally:
        for sig, old in replaced.items():
            signal.signal(sig, old)
            _replaced.pop(sig, None)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    warnings.showwarning = _warning_line
    import matplotlib

    matplotlib.use("Agg")  # the CLI only writes files; the library leaves the backend to the user
    from so3control import _trust
    from so3control._jit import on_loop_compile

    before = _trust.allowed_roots()
    stop_listening = on_loop_compile(_compiling_line)
    try:
        _trust.reset_allowed()  # the command's own --allow-code, nothing a caller allowed before
        _trust.allow_code(*args.allow_code)
        with _signals_as_interrupts():
            return args.func(args)
    except InputError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # out of space, permissions, I/O: the machine's problem, not the input's nor the run's
        where = f" ({e.filename})" if e.filename else ""
        print(f"{PROG}: error: cannot read or write files{where}: {e.strerror or e}; free space or fix the "
              "permissions, then run the same command again", file=sys.stderr)
        return EXIT_IO
    except KeyboardInterrupt as e:
        signum = getattr(e, "signum", signal.SIGINT)
        what = "interrupted" if signum == signal.SIGINT else f"stopped by {signal.Signals(signum).name}"
        print(f"{PROG}: {what}", file=sys.stderr)
        return 128 + signum
    finally:
        _trust.reset_allowed()
        _trust.allow_code(*before)
        stop_listening()


def _compiling_line(label: str) -> None:
    """The loop ``label`` is not in the compile cache: say why the next tens of seconds are silent
    (numbered from the second loop this process compiles)."""
    from so3control._jit import loop_compiles
    from so3control.apps.progress import note

    n = loop_compiles()
    which = f" (loop {n} this command compiles)" if n > 1 else ""
    note(f"{PROG}: compiling {label}{which} … (once: later runs load it from the compile cache)")


if __name__ == "__main__":
    sys.exit(main())
