"""What the command-line tests share: the smallest specs they run (a few steps each: a sweep, a
suite and a tune on the paper's scenario), the CLI as a child process, and a wait on it. Used by
the tests of output folders, signals and "wrote" lines."""

import sys
import time

CLI = [sys.executable, "-c", "import sys; from so3control.cli import main; sys.exit(main(sys.argv[1:]))"]
FAST = ["--duration", "0.05", "--dt", "1e-3"]  # `run`'s flags for a run of 50 steps


def sweep(trials: int = 2) -> str:
    """``trials`` random initial attitudes, 0.05 s at dt = 1e-3 each."""
    return f"""
name = "tiny"
scenario = "paper"
trials = {trials}
seed = 1

[scenario_overrides]
"simulation.dt" = 1e-3
"simulation.duration" = 0.05

[[param]]
key = "initial.attitude"
dist = "uniform_so3"
"""


def suite(duration: float = 0.05) -> str:
    """The geometric PD on the paper's scenario for ``duration`` seconds at dt = 1e-3."""
    return f"""
[[controller]]
type = "geometric_pd"
[[scenario]]
name = "paper"
overrides = {{ "simulation.duration" = {duration}, "simulation.dt" = 1e-3 }}
"""


def tune(feasible: bool = True) -> str:
    """Two candidates of the geometric PD's k_R, one sample each; with ``feasible=False`` a peak
    torque of at most 1e-9 N·m that no candidate meets."""
    return """
name = "small"
seed = 1
samples = 1
scenario = "paper"
[scenario_overrides]
"simulation.dt" = 2e-3
"simulation.duration" = 0.05
[controller]
type = "geometric_pd"
[[gain]]
name = "k_R"
low = 1.0
high = 40.0
[[param]]
key = "plant.J"
dist = "scale_per_axis"
low = 0.9
high = 1.1
[[objective]]
metric = "rms_error_deg"
statistic = "mean"
""" + ("" if feasible else "[constraints]\nmax_peak_torque = 1e-9\n") + """[search]
trials = 2
batch = 2
[validation]
samples = 1
"""


def wait_for(condition, proc, timeout=300, poll=0.02):
    """Poll until ``condition()`` is true while ``proc`` runs (its output in the failure)."""
    t0 = time.monotonic()
    while not condition():
        if proc.poll() is not None:
            raise AssertionError(f"the command ended ({proc.returncode}): {proc.communicate()}")
        if time.monotonic() - t0 > timeout:
            raise AssertionError("timed out")
        time.sleep(poll)
