"""``so3control report DIR`` trusts no file of the folder (issue 25): it reads only regular files
inside DIR (no symbolic link followed), bounds each file's size before reading it, checks its
shape, and answers a malformed folder in one line naming the file (exit 2; 3 for I/O), never a
traceback. The folders (``tests/_folders``) are built by hand in the shape the commands write (no
simulation runs), then broken one way each."""

from __future__ import annotations

import json
import os
import shutil

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from so3control.cli import main
from so3control.loop.simulator import COLUMNS
from tests._folders import make_compare, make_fly, make_run, make_sweep, make_tune, outside_log, run_log, write_csv

# each case: (name, how to break a folder, the file the one line must name, exit code)


def _metrics(text):
    def brk(d, tmp_path):
        (d / "metrics.json").write_bytes(text if isinstance(text, bytes) else text.encode())
    return brk


def _log(data: bytes):
    def brk(d, tmp_path):
        (d / "timeseries.csv").write_bytes(data)
    return brk


def _wrong_columns(d, tmp_path):
    write_csv(d / "timeseries.csv", pa.table({"t": [0.0, 1.0], "angle": [1.0, 2.0]}))


def _header_only(d, tmp_path):
    (d / "timeseries.csv").write_text(",".join(COLUMNS) + "\n")


def _text_in_a_column(d, tmp_path):
    write_csv(d / "timeseries.csv", run_log().set_column(1, "q_w", pa.array(["one"] * 5)))


def _sparse(d, tmp_path):
    with open(d / "timeseries.csv", "r+b") as f:
        f.truncate(3 << 30)  # 3 GiB of holes: nothing on disk, but a reader would take all of it


def _symlinked_log(d, tmp_path):
    (d / "timeseries.csv").unlink()
    (d / "timeseries.csv").symlink_to(outside_log(tmp_path))


def _symlinked_metrics(d, tmp_path):
    p = tmp_path / "elsewhere" / "metrics.json"
    p.parent.mkdir(exist_ok=True)
    p.write_text((d / "metrics.json").read_text())
    (d / "metrics.json").unlink()
    (d / "metrics.json").symlink_to(p)


def _fifo(d, tmp_path):
    (d / "timeseries.csv").unlink()
    os.mkfifo(d / "timeseries.csv")  # opening it to read would wait for a writer forever


def _log_a_folder(d, tmp_path):
    (d / "timeseries.csv").unlink()
    (d / "timeseries.csv").mkdir()


def _no_log(d, tmp_path):
    (d / "timeseries.csv").unlink()


def _garbage_parquet(d, tmp_path):
    (d / "timeseries.csv").unlink()
    (d / "timeseries.parquet").write_bytes(b"PAR1" + os.urandom(200) + b"PAR1")


def _manifest(d, tmp_path):
    (d / "manifest.json").write_text("{\"command\": ")


RUN_CASES = [
    ("metrics not JSON", _metrics("status = ok"), "metrics.json", 2),
    ("metrics nested 1e5 deep", _metrics("[" * 100_000 + "]" * 100_000), "metrics.json", 2),
    ("metrics nested 1e5 deep in an object", _metrics('{"a": ' + "[" * 100_000 + "]" * 100_000 + "}"),
     "metrics.json", 2),
    ("metrics a list", _metrics("[1, 2]"), "metrics.json", 2),
    ("metrics not UTF-8", _metrics(b'{"status": "\xff"}'), "metrics.json", 2),
    ("metrics status a number", _metrics('{"status": 3}'), "metrics.json", 2),
    ("metrics onset a string", _metrics('{"disturbance_onset": "soon"}'), "metrics.json", 2),
    ("metrics an integer beyond a float", _metrics('{"settling_time": 1' + "0" * 400 + "}"), "metrics.json", 2),
    ("empty log", _log(b""), "timeseries.csv", 2),
    ("garbage log", _log(os.urandom(4000)), "timeseries.csv", 2),
    ("log whose header is not UTF-8", _log(b"\x80\r"), "timeseries.csv", 2),  # found by test_fuzz
    ("log of wrong columns", _wrong_columns, "timeseries.csv", 2),
    ("log with a header only", _header_only, "timeseries.csv", 2),
    ("log with text in a number column", _text_in_a_column, "timeseries.csv", 2),
    ("huge sparse log", _sparse, "timeseries.csv", 2),
    ("symlinked log outside the folder", _symlinked_log, "timeseries.csv", 2),
    ("symlinked metrics", _symlinked_metrics, "metrics.json", 2),
    ("log a FIFO", _fifo, "timeseries.csv", 2),
    ("log a folder", _log_a_folder, "timeseries.csv", 2),
    ("no log", _no_log, "timeseries", 2),
    ("garbage parquet log", _garbage_parquet, "timeseries.parquet", 2),
    ("manifest not JSON", _manifest, "manifest.json", 2),
]


def _answer(d, capsys):
    code = main(["report", str(d)])
    err = capsys.readouterr().err
    return code, err


def _check(code, err, d, name, want):
    assert code == want, (code, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("so3control: error: "), err
    assert name in lines[0], (name, err)
    assert "Traceback" not in err
    assert not (d / "report.html").exists()


@pytest.mark.parametrize("case", RUN_CASES, ids=[c[0] for c in RUN_CASES])
def test_a_malformed_run_folder_is_answered_in_one_line_naming_the_file(case, tmp_path, capsys):
    _, brk, name, want = case
    d = make_run(tmp_path / "run")
    brk(d, tmp_path)
    _check(*_answer(d, capsys), d, name, want)


def test_the_well_formed_folders_build(tmp_path, capsys):
    """The folders the catalogue breaks are good as built: each makes its page."""
    for d in (make_run(tmp_path / "run"), make_run(tmp_path / "runp", log="parquet"), make_sweep(tmp_path / "sweep"),
              make_compare(tmp_path / "compare")):
        code, err = _answer(d, capsys)
        assert code == 0 and (d / "report.html").is_file(), err


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads a file whatever its mode")
def test_an_unreadable_log_is_an_io_error(tmp_path, capsys):
    d = make_run(tmp_path / "run")
    (d / "timeseries.csv").chmod(0)
    _check(*_answer(d, capsys), d, "timeseries.csv", 3)


def test_a_parquet_log_that_unpacks_beyond_the_bound_is_refused_before_it_is_read(tmp_path, capsys, monkeypatch):
    """A small Parquet file can unpack to gigabytes (a column of zeros encodes in a few bytes): its
    size unpacked, from the file's footer, is bounded before a row is read. The bound is lowered
    here, so the test unpacks to 7 MB rather than gigabytes."""
    from so3control.apps.html import folder

    d = make_run(tmp_path / "run", log="parquet")
    log = run_log(20_000)
    pq.write_table(log, d / "timeseries.parquet", compression="zstd")
    size = (d / "timeseries.parquet").stat().st_size
    assert size < 2 << 20 < log.nbytes  # small on disk, large unpacked
    monkeypatch.setattr(folder, "MAX_TABLE_BYTES", 2 << 20)
    code, err = _answer(d, capsys)
    _check(code, err, d, "timeseries.parquet", 2)
    assert "unpacks to" in err, err


def test_a_symlinked_preset_folder_of_a_reproduction_is_not_followed(tmp_path, capsys):
    d = tmp_path / "repro"
    d.mkdir()
    (d / "manifest.json").write_text(json.dumps({"command": "reproduce"}))
    (d / "claims.json").write_text(json.dumps({"paper": {"claims": {"1": True}}}))
    make_run(tmp_path / "elsewhere")
    (d / "paper").symlink_to(tmp_path / "elsewhere")
    _check(*_answer(d, capsys), d, "paper", 2)


def test_claims_of_the_wrong_shape_name_claims_json(tmp_path, capsys):
    d = tmp_path / "repro"
    d.mkdir()
    (d / "manifest.json").write_text(json.dumps({"command": "reproduce"}))
    (d / "claims.json").write_text(json.dumps({"paper": ["1"]}))
    shutil.copytree(make_run(tmp_path / "r"), d / "paper")
    _check(*_answer(d, capsys), d, "claims.json", 2)


def _sweep_zero_trials(d, tmp_path):
    table = pq.read_table(d / "trials.parquet")
    pq.write_table(table.slice(0, 0), d / "trials.parquet")


def _sweep_lacks_columns(d, tmp_path):
    pq.write_table(pq.read_table(d / "trials.parquet").drop(["success"]), d / "trials.parquet")


def _sweep_json_a_list(d, tmp_path):
    (d / "sweep.json").write_text("[]")


def _sweep_name_a_table(d, tmp_path):
    (d / "sweep.json").write_text('{"name": {"a": 1}}')


def _sweep_no_trials(d, tmp_path):
    (d / "trials.parquet").unlink()


SWEEP_CASES = [
    ("zero trials", _sweep_zero_trials, "trials.parquet"),
    ("trials without a column", _sweep_lacks_columns, "trials.parquet"),
    ("no trials.parquet", _sweep_no_trials, "trials.parquet"),
    ("sweep.json a list", _sweep_json_a_list, "sweep.json"),
    ("sweep name a table", _sweep_name_a_table, "sweep.json"),
]


@pytest.mark.parametrize("case", SWEEP_CASES, ids=[c[0] for c in SWEEP_CASES])
def test_a_malformed_sweep_folder_is_answered_in_one_line_naming_the_file(case, tmp_path, capsys):
    _, brk, name = case
    d = make_sweep(tmp_path / "sweep")
    brk(d, tmp_path)
    _check(*_answer(d, capsys), d, name, 2)


def _compare_lacks_a_column(d, tmp_path):
    lines = (d / "results.csv").read_text().splitlines()
    (d / "results.csv").write_text("\n".join(",".join(x.split(",")[1:]) for x in lines) + "\n")


def _compare_no_rows(d, tmp_path):
    (d / "results.csv").write_text((d / "results.csv").read_text().splitlines()[0] + "\n")


def _compare_garbage_runs(d, tmp_path):
    (d / "runs.parquet").write_bytes(os.urandom(1000))


def _compare_binary_results(d, tmp_path):
    (d / "results.csv").write_bytes(b"\xff\xfe" + os.urandom(100))


COMPARE_CASES = [
    ("results without a column", _compare_lacks_a_column, "results.csv"),
    ("results without rows", _compare_no_rows, "results.csv"),
    ("results not text", _compare_binary_results, "results.csv"),
    ("runs.parquet garbage", _compare_garbage_runs, "runs.parquet"),
]


@pytest.mark.parametrize("case", COMPARE_CASES, ids=[c[0] for c in COMPARE_CASES])
def test_a_malformed_comparison_is_answered_in_one_line_naming_the_file(case, tmp_path, capsys):
    _, brk, name = case
    d = make_compare(tmp_path / "compare")
    brk(d, tmp_path)
    _check(*_answer(d, capsys), d, name, 2)


def test_a_study_without_its_spec_names_tune_json(tmp_path, capsys):
    d = make_tune(tmp_path / "tune", tmp_path)
    (d / "tune.json").write_text(json.dumps({"name": "t"}))
    (d / "study.db").write_bytes(b"")
    _check(*_answer(d, capsys), d, "tune.json", 2)


@pytest.mark.parametrize("content", [None, b"", b"SQLite format 3\x00" + b"\x00" * 200, os.urandom(3000)],
                         ids=["missing", "empty", "truncated", "garbage"])
def test_a_study_db_that_is_not_a_study_names_study_db_and_is_left_as_it_was(content, tmp_path, capsys):
    d = make_tune(tmp_path / "tune", tmp_path)
    if content is not None:
        (d / "study.db").write_bytes(content)
    _check(*_answer(d, capsys), d, "study.db", 2)
    assert (d / "study.db").read_bytes() == content if content is not None else not (d / "study.db").exists()


def test_a_flight_without_a_controller_and_a_symlinked_flight_log(tmp_path, capsys):
    d = make_fly(tmp_path / "fly")
    m = json.loads((d / "metrics.json").read_text())
    (d / "metrics.json").write_text(json.dumps({**m, "controller": 7}))
    _check(*_answer(d, capsys), d, "metrics.json", 2)
    d = make_fly(tmp_path / "fly2")
    shutil.move(d / "timeseries.parquet", tmp_path / "log.parquet")
    (d / "timeseries.parquet").symlink_to(tmp_path / "log.parquet")
    _check(*_answer(d, capsys), d, "timeseries.parquet", 2)


def test_the_files_list_leaves_links_out(tmp_path):
    from so3control.apps import html

    d = make_run(tmp_path / "run")
    (d / "secret.txt").symlink_to(outside_log(tmp_path))
    page = html.render(d)
    assert "secret.txt" not in page and "metrics.json" in page
