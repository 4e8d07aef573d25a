"""Where the chunks of a sweep run: in this process, in a pool of forked processes, or on Dask.

Each executor calls ``fn(*args, start, stop)`` for every piece ``(start, stop)`` and hands each
result to ``on_done`` in this process, as soon as it arrives (this process alone writes files).
``fn`` must be a module-level function (it is pickled by name) that depends only on its arguments.
The executors know nothing of sweeps.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

from so3control.exceptions import InputError


def cpu_count() -> int:
    """Cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def run_serial(fn, args: tuple, pieces, on_done) -> None:
    """Every piece in this process, in order."""
    for a, b in pieces:
        on_done(fn(*args, a, b))


def _worker_init() -> None:
    """Local pool workers: leave Ctrl-C to the parent, and exit when the parent is gone (kill -9):
    a thread polls the parent's pid (the compiled loop holds the GIL, so it runs between trials)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def run_pool(fn, args: tuple, pieces, workers: int, on_done, stream) -> None:
    """The pieces in ``workers`` processes forked from this one (spawned where fork is unsafe).

    Ctrl-C: the pieces not started are dropped, the running ones are finished and handed to
    ``on_done`` (a second Ctrl-C drops them too), then KeyboardInterrupt is raised again."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    # fork: the workers inherit the compiled kernels and the parsed spec instead of importing and
    # loading them again (measured on 2 cores: pool start to first result 0.04 s with fork, 1.0 s
    # with spawn or forkserver and the kernels on disk; a cold cache costs ~14 s to compile).
    method = "fork" if sys.platform.startswith("linux") else "spawn"
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method),
                             initializer=_worker_init)
    pending = set()
    try:
        pending = {ex.submit(fn, *args, a, b) for a, b in pieces}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                on_done(f.result())
    except KeyboardInterrupt:
        for f in pending:
            f.cancel()
        running = [f for f in pending if not f.cancelled()]
        if running:
            print(f"\nstopping: saving the {len(running)} chunk(s) being computed (Ctrl-C again to drop them)",
                  file=stream, flush=True)
            try:
                for f in running:
                    try:
                        on_done(f.result())
                    except Exception:  # noqa: BLE001 - a broken chunk is simply not saved
                        pass
            except KeyboardInterrupt:
                pass
        _terminate(ex)
        raise
    except BaseException:
        _terminate(ex)
        raise
    ex.shutdown(wait=True)


def _terminate(ex) -> None:
    procs = list(getattr(ex, "_processes", {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=2.0)


# -- Dask ---------------------------------------------------------------------------------------


def dask_client(address: str):
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError("--scheduler needs Dask: pip install 'so3control[cluster]'") from None
    try:
        return Client(address, timeout="20s")
    except (OSError, TimeoutError) as e:
        raise InputError(f"cannot reach the Dask scheduler at {address!r} ({e}); start one "
                         "(`dask scheduler`, then `dask worker ADDRESS`) or drop --scheduler to run here") from None


def dask_threads(client) -> int:
    return max(1, sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()))


def run_dask(client, fn, args: tuple, pieces, on_done) -> None:
    """The pieces as Dask tasks; the first argument is scattered to every worker once."""
    from dask.distributed import as_completed

    futures = []
    try:
        first = client.scatter(args[0], broadcast=True)
        futures = [client.submit(fn, first, *args[1:], a, b, pure=False) for a, b in pieces]
        for f in as_completed(futures):
            on_done(f.result())
    except BaseException:
        client.cancel(futures)
        raise
