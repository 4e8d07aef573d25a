"""The compiled closed loop and a run: what composes components into a simulation and measures it.

``_loop`` (the loop, written once) and ``_loop_parts`` (its component-free parts), ``_kernel`` (its
compiled copy for each combination of components, kept on disk), ``settings`` (the run's settings),
``simulator`` (``simulate``), ``scenario`` (a scenario file, parsed once into components and
settings; the built-in files are in ``so3control/scenarios/``), ``results`` (``SimulationResult``)
and ``metrics`` (the metric registry and the in-loop metric slot).

The compile decorator and its disk cache (``so3control._jit``) are not here: every layer compiles
with it (``geometry`` first), so it stays at the top of the package, below all of them.

Nothing is imported here: numba-heavy modules load only when they are imported.
"""
