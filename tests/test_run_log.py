"""reconstruct/run_log.py: a run's config.toml and CSV logs stay readable whenever the run dies."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from reconstruct import run_log, training
from reconstruct.run_log import CSV_FIELDS, VALIDATION_FIELDS, RunLog

ROOT = Path(__file__).resolve().parents[1]


def rows(path: Path) -> list[list[str]]:
    with open(path, newline="") as f:
        return list(csv.reader(f))


def row(step: int) -> dict[str, float]:
    return {"step": step, "loss": 0.5 / step, "pixel": 0.25, "adversarial": 0.0, "critic": 0.0, "seconds": step * 1.5}


def test_a_fresh_run_writes_config_and_headers_over_old_files(tmp_path):
    (tmp_path / "log.csv").write_text("stale\n")
    log = RunLog(tmp_path, "steps = 3\n", tensorboard=False)
    log.step(row(1))
    log.validation(1, {"normal": 0.1, "diffuse": 0.2, "roughness": 0.3, "specular": 0.4, "average": 0.25})
    log.close()
    assert (tmp_path / "config.toml").read_text() == "steps = 3\n"
    assert rows(tmp_path / "log.csv") == [list(CSV_FIELDS), ["1", "0.5", "0.25", "0.0", "0.0", "1.500"]]
    assert rows(tmp_path / "validation.csv") == [list(VALIDATION_FIELDS),
                                                 ["1", "0.10000", "0.20000", "0.30000", "0.40000", "0.25000"]]


def test_a_resume_drops_later_rows_and_a_row_cut_short(tmp_path):
    log = RunLog(tmp_path, "", tensorboard=False)
    for step in range(1, 6):
        log.step(row(step))
    with open(tmp_path / "log.csv", "a", newline="") as f:
        f.write("6,0.08")  # what a power cut could leave: a row without its end
    resumed = RunLog(tmp_path, "", step=3, resume=True, tensorboard=False)
    assert [r[0] for r in rows(tmp_path / "log.csv")[1:]] == ["1", "2", "3"]
    resumed.step(row(4))  # appended on a line of its own
    assert [r[0] for r in rows(tmp_path / "log.csv")[1:]] == ["1", "2", "3", "4"]
    assert all(len(r) == len(CSV_FIELDS) for r in rows(tmp_path / "log.csv"))
    # a cut step number is no step: "1" cut from "12" must not stay as step 1
    with open(tmp_path / "log.csv", "a", newline="") as f:
        f.write("1")
    RunLog(tmp_path, "", step=10, resume=True, tensorboard=False)
    assert [r[0] for r in rows(tmp_path / "log.csv")[1:]] == ["1", "2", "3", "4"]


def test_a_failed_rewrite_leaves_the_old_files(tmp_path, monkeypatch):
    RunLog(tmp_path, "steps = 3\n", tensorboard=False).step(row(1))
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def killed(*args):
        raise KeyboardInterrupt  # as if the run were stopped between writing and renaming

    monkeypatch.setattr(os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        RunLog(tmp_path, "steps = 99\n", step=0, resume=True, tensorboard=False)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # no temporary file left either


KILLED = """
import sys
from reconstruct.run_log import RunLog
log = RunLog(sys.argv[1], "", tensorboard=False)
print("ready", flush=True)
step = 0
while True:
    step += 1
    log.step({"step": step, "loss": 1.0 / step, "pixel": 0.5 / step, "adversarial": 0.0, "critic": 0.0,
              "seconds": step * 0.001})
"""


def test_rows_appended_up_to_a_kill_are_whole(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", KILLED, str(tmp_path)], cwd=ROOT, stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        deadline = time.monotonic() + 60
        while len((tmp_path / "log.csv").read_bytes()) < 4000 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
    logged = rows(tmp_path / "log.csv")
    assert logged[0] == list(CSV_FIELDS) and len(logged) > 20
    assert (tmp_path / "log.csv").read_bytes().endswith(b"\r\n")  # no row cut by the kill
    assert [int(r[0]) for r in logged[1:]] == list(range(1, len(logged)))
    assert all(len(r) == len(CSV_FIELDS) and float(r[1]) == 1.0 / int(r[0]) for r in logged[1:])


def test_training_reexports_the_log_fields():
    assert training.CSV_FIELDS is run_log.CSV_FIELDS and training.VALIDATION_FIELDS is run_log.VALIDATION_FIELDS
