"""Where the pieces of a batch run (a sweep's chunks, a tuning's candidates, a comparison's runs): in this
process, in a pool of forked processes, or on Dask.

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


def run_pool(fn, args: tuple, pieces, workers: int, on_done, stream, before=None) -> None:
    """The pieces in ``workers`` processes forked from this one (spawned where fork is unsafe).

    before: (fn, args, pieces) run first by the same workers, every one finished before the pieces
    start, their results dropped: work the pieces share (``compare``: compiling what every loop
    shares), kept in the workers' memory.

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
        if before is not None:
            first_fn, first_args, first_pieces = before
            for f in [ex.submit(first_fn, *first_args, a, b) for a, b in first_pieces]:
                f.result()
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

DEFAULT_SCHEDULER_TIMEOUT = 10.0  # [s] the longest any one wait on a Dask cluster may take
ADDRESS_HINT = "give tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786), or drop --scheduler to run on this machine"


class ClusterError(InputError):
    """The Dask cluster cannot run the sweep: unreachable, silent, without workers, or it lost them.

    An ``InputError`` so that the CLI prints it as one line and exits 2, like any unusable
    argument; the runner adds how many trials are saved and that the same command resumes them."""


def check_address(address: str) -> None:
    """Reject a malformed scheduler address (an InputError naming the fix) before any work."""
    try:
        from distributed.comm import parse_address
        from distributed.comm.registry import get_backend
    except ImportError:
        raise InputError("--scheduler needs Dask: pip install 'so3control[cluster]'") from None
    why = None
    try:
        scheme, loc = parse_address(address)
        get_backend(scheme)
    except ValueError as e:
        why = str(e)
    else:
        if scheme != "inproc":  # inproc://... (a cluster in this process) has no host and port
            host, sep, port = loc.rpartition(":")
            if not sep or not port:
                why = "no port"
            elif not host:
                why = "no host"
            elif ":" in host and not (host.startswith("[") and host.endswith("]")):
                why = "an IPv6 host needs brackets, e.g. tcp://[::1]:8786"
            elif not port.isdigit():
                why = f"the port must be a number, got {port!r}"
            elif not 1 <= int(port) <= 65535:
                why = f"the port must be in 1 .. 65535, got {port}"
    if why:
        raise InputError(f"--scheduler {address!r} is not a Dask scheduler address ({why}); {ADDRESS_HINT}; "
                         "nothing ran, and trials already saved in --out resume with the corrected command")


def _probe(address: str, timeout: float) -> None:
    """Connect to the scheduler and read its handshake, within about ``timeout``: Dask's own connect
    retries a refused connection for its timeout, but then waits for the handshake without end."""
    import asyncio

    from distributed.comm import connect

    outcome: dict = {}
    bound = timeout + max(1.0, 0.5 * timeout)  # connect gives up after timeout; this catches silence

    async def probe():
        comm = await asyncio.wait_for(connect(address, timeout=timeout), bound)
        await comm.close()

    def target():  # its own thread and event loop: works under a running loop (a notebook) too
        try:
            asyncio.run(probe())
            outcome["ok"] = True
        except BaseException as e:  # noqa: BLE001 - reported below
            outcome["error"] = e

    th = threading.Thread(target=target, name="so3control-dask-probe", daemon=True)
    th.start()
    th.join(bound + 2.0)
    e = outcome.get("error")
    if outcome.get("ok"):
        return
    if e is None or isinstance(e, (asyncio.TimeoutError, TimeoutError)):
        raise ClusterError(f"{address} accepted the connection but did not answer within {timeout:g} s "
                           "(is it a Dask scheduler?)") from None
    if isinstance(e, OSError):
        raise ClusterError(f"cannot reach the Dask scheduler at {address} within {timeout:g} s; start one "
                           "(`dask scheduler`, then `dask worker ADDRESS`)") from None
    raise ClusterError(f"cannot talk to the Dask scheduler at {address} ({type(e).__name__}: {e})") from None


def _threads(client, address: str, timeout: float) -> int:
    """Worker threads the scheduler has now (asked within ``timeout``)."""
    try:
        return sum(client.nthreads(callback_timeout=timeout).values())
    except (OSError, TimeoutError) as e:
        raise ClusterError(f"lost the connection to the Dask scheduler at {address} "
                           f"({type(e).__name__}: {' '.join(str(e).split()) or 'no answer'})") from None


def dask_client(address: str, timeout: float = DEFAULT_SCHEDULER_TIMEOUT):
    """A Client of the scheduler at ``address`` that has at least one worker, or a ClusterError
    within a few times ``timeout``."""
    check_address(address)
    from dask.distributed import Client

    _probe(address, timeout)
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as e:
        raise ClusterError(f"cannot reach the Dask scheduler at {address} ({' '.join(str(e).split())})") from None
    deadline = time.monotonic() + timeout
    while _threads(client, address, timeout) == 0:
        if time.monotonic() > deadline:
            close_client(client, timeout)
            raise ClusterError(f"the Dask scheduler at {address} has no workers (waited {timeout:g} s); start "
                               f"some (`dask worker {address}`)")
        time.sleep(0.2)
    return client


def dask_threads(client, address: str = "", timeout: float = DEFAULT_SCHEDULER_TIMEOUT) -> int:
    return max(1, _threads(client, address, timeout))


def close_client(client, timeout: float = DEFAULT_SCHEDULER_TIMEOUT) -> None:
    """Close the client without waiting long for a scheduler that is gone."""
    try:
        client.close(timeout=timeout)
    except Exception:  # noqa: BLE001 - closing a broken connection may fail; nothing is left to save
        pass


def _lost(address: str, e: BaseException) -> ClusterError:
    """The cluster stopped the run: the scheduler or every worker is gone."""
    first = (str(e).strip().splitlines() or [type(e).__name__])[0]
    return ClusterError(f"the Dask cluster at {address} stopped the run: it lost its scheduler or its workers "
                        f"({type(e).__name__}: {first[:160]})")


def run_dask(client, fn, args: tuple, pieces, on_done, address: str = "",
             timeout: float = DEFAULT_SCHEDULER_TIMEOUT) -> None:
    """The pieces as Dask tasks, results handed to ``on_done`` as they arrive.

    The arguments travel with each task (a spec is a few kB) instead of being scattered: scattered
    data lives only on the workers, so losing them cancelled every task. A worker lost is replaced
    by the others; when the cluster has had no worker for ``timeout`` seconds, or the scheduler is
    gone, a ClusterError is raised (every wait here is bounded)."""
    from concurrent.futures import CancelledError

    from dask.distributed import wait

    try:
        from distributed.scheduler import KilledWorker
    except ImportError:  # pragma: no cover - moved in some releases
        from distributed import KilledWorker

    futures = []
    try:
        futures = [client.submit(fn, *args, a, b, pure=False) for a, b in pieces]
        pending = set(futures)
        last_check, no_workers_since = time.monotonic(), None
        while pending:
            try:
                with client.as_current():  # wait() asks for the current client; ours is not the default
                    done, pending = wait(pending, timeout=0.5, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            except (CancelledError, OSError) as e:
                raise _lost(address, e) from None
            for f in done:
                try:
                    result = f.result(timeout=timeout)
                except TimeoutError:  # finished on a worker since lost: Dask computes it again
                    pending.add(f)
                    continue
                except (CancelledError, OSError) as e:
                    raise _lost(address, e) from None
                except KilledWorker as e:
                    raise ClusterError(f"a chunk was lost with every Dask worker that ran it ({e}); the "
                                       "workers crash (memory?)") from None
                on_done(result)
            now = time.monotonic()
            if pending and now - last_check > 0.5:
                last_check = now
                if client.status not in ("running", "connecting"):
                    raise ClusterError(f"lost the connection to the Dask scheduler at {address}")
                if _threads(client, address, timeout) == 0:
                    no_workers_since = no_workers_since or now
                    if now - no_workers_since > timeout:
                        raise ClusterError(f"the Dask cluster at {address} lost its last worker (none for "
                                           f"{timeout:g} s); start workers (`dask worker {address}`)")
                else:
                    no_workers_since = None
    except BaseException:
        try:
            client.cancel(futures, force=True)
        except Exception:  # noqa: BLE001 - a scheduler that is gone has nothing left to cancel
            pass
        raise
