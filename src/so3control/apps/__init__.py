"""The applications, on top of a run: what the commands of the CLI do, as a library that returns
its results (``so3control.cli`` prints them).

``compare`` (suites of scenarios × controllers; suites in ``so3control/suites/``), ``sweep/`` (Monte
Carlo sweeps; ``sweeps/``), ``tune/`` (gain tuning; ``tunes/``), ``flight/`` (RotorPy flights;
``flights/``), ``rotorpy`` (the adapter to RotorPy's quadrotor) and ``_paramfile`` (reading its
vehicle files), ``reproduce`` and ``proof`` (the paper's claims), ``export/`` (the law as C99, the
Crazyflie app), ``html/`` (report pages), ``plotting`` (matplotlib figures), ``executors`` (where a
batch of runs runs: this process, a fork pool, Dask) and ``progress`` (the progress bar of a batch).

Nothing is imported here: ``import so3control.apps.sweep`` loads the sweep package alone.
"""
