"""Sweeps on a Dask cluster that fails: every failure is one line, bounded in time, and says that the
saved trials resume with the same command. Everything runs on loopback (127.0.0.1) only; every wait
in this file is bounded."""

import os
import signal
import socket
import subprocess
import sys
import threading
import time
import warnings

import pyarrow.parquet as pq
import pytest

from so3control.apps import sweep as sw
from so3control.apps.executors import ClusterError
from so3control.cli import main
from so3control.exceptions import InputError, InputWarning

from .test_sweep import SMALL, assert_tables_equal, write_spec

distributed = pytest.importorskip("dask.distributed")

TIMEOUT = 2.0  # the scheduler timeout these tests give run() [s]


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("cluster")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InputWarning)
        return sw.load(write_spec(d, trials=8, duration=1.0))


def assert_one_clean_line(e, *needles):
    text = str(e.value)
    assert "\n" not in text, text
    for n in needles:
        assert n in text, text


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:notaport", "127.0.0.1:", "tcp://", "foo://127.0.0.1:1",
                                     "tcp://127.0.0.1:99999", "::::", "tcp://:8786"])
def test_a_malformed_scheduler_address_is_an_input_error(small, tmp_path, address, quiet):
    t0 = time.monotonic()
    with pytest.raises(InputError) as e:
        sw.run(small, tmp_path / "out", scheduler=address, report=False, scheduler_timeout=TIMEOUT)
    assert time.monotonic() - t0 < 1.0
    assert_one_clean_line(e, "--scheduler", "tcp://HOST:PORT")
    assert not isinstance(e.value, ClusterError)
    assert not (tmp_path / "out").exists()  # refused before any work


def test_cli_prints_a_malformed_address_in_one_line(small, tmp_path, capsys):
    spec = write_spec(tmp_path, trials=4, duration=1.0)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:x"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("so3control: error: --scheduler") and "Traceback" not in err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_nothing_listening_is_a_cluster_error_within_the_timeout(small, tmp_path, quiet):
    t0 = time.monotonic()
    with pytest.raises(ClusterError) as e:
        sw.run(small, tmp_path / "out", scheduler=f"tcp://127.0.0.1:{_free_port()}", report=False,
               scheduler_timeout=TIMEOUT)
    assert time.monotonic() - t0 < TIMEOUT + 5
    assert_one_clean_line(e, "cannot reach", "0 of 8 trials are saved", "run the same command to resume")


def test_a_listener_that_never_answers_is_a_cluster_error_within_the_timeout(small, tmp_path, quiet):
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    srv.settimeout(0.1)
    stop = threading.Event()
    accepted = []

    def accept():  # accept every connection and never answer, until stopped
        while not stop.is_set():
            try:
                accepted.append(srv.accept()[0])
            except OSError:
                pass

    th = threading.Thread(target=accept, daemon=True)
    th.start()
    try:
        t0 = time.monotonic()
        with pytest.raises(ClusterError) as e:
            sw.run(small, tmp_path / "out", scheduler=f"tcp://127.0.0.1:{srv.getsockname()[1]}", report=False,
                   scheduler_timeout=TIMEOUT)
        assert time.monotonic() - t0 < TIMEOUT + 5
    finally:
        stop.set()
        th.join(timeout=5)
        for c in accepted:
            c.close()
        srv.close()
    assert accepted  # it did connect: the silence came after
    assert_one_clean_line(e, "did not answer within 2 s", "run the same command to resume")


def test_a_scheduler_without_workers_is_a_cluster_error_within_the_timeout(small, tmp_path, quiet):
    with distributed.LocalCluster(n_workers=0, processes=True, host="127.0.0.1", dashboard_address=None) as cluster:
        t0 = time.monotonic()
        with pytest.raises(ClusterError) as e:
            sw.run(small, tmp_path / "out", scheduler=cluster.scheduler_address, report=False,
                   scheduler_timeout=TIMEOUT)
        assert time.monotonic() - t0 < TIMEOUT + 8
    assert_one_clean_line(e, "no workers", "dask worker", "0 of 8 trials are saved", "run the same command")


def test_losing_the_last_worker_is_a_cluster_error_and_the_saved_trials_resume(tmp_path, quiet):
    spec = write_spec(tmp_path, SMALL.format(trials=160, duration=6.0))
    sweep = sw.load(spec)
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=0, processes=True, host="127.0.0.1", dashboard_address=None) as cluster:
        worker = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", cluster.scheduler_address, "--no-nanny",
             "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ, "PYTHONWARNINGS": "ignore"})
        killed = {}

        def kill_after_first_chunk():
            t0 = time.monotonic()
            while time.monotonic() - t0 < 120 and worker.poll() is None:
                if (out / "chunks").is_dir() and any((out / "chunks").glob("trials-*")):
                    os.kill(worker.pid, signal.SIGKILL)
                    killed["at"] = time.monotonic()
                    return
                time.sleep(0.01)

        th = threading.Thread(target=kill_after_first_chunk, daemon=True)
        th.start()
        try:
            with pytest.raises(ClusterError) as e:
                sw.run(sweep, out, scheduler=cluster.scheduler_address, chunk_size=4, report=False,
                       scheduler_timeout=TIMEOUT)
        finally:
            th.join(timeout=10)
            if worker.poll() is None:
                worker.kill()
            worker.wait(timeout=10)
    assert "at" in killed, "the worker was not killed"
    assert time.monotonic() - killed["at"] < TIMEOUT + 15
    saved = 4 * len(list((out / "chunks").glob("trials-*")))
    assert 0 < saved < 160
    assert_one_clean_line(e, "lost", f"{saved} of 160 trials are saved", "run the same command to resume")
    again = sw.run(sweep, out, workers=1, report=False)  # resume here
    assert again["computed"] == 160 - saved
    full = sw.run(sweep, tmp_path / "full", workers=1, report=False)
    assert_tables_equal(pq.read_table(again["table"]), pq.read_table(full["table"]))
