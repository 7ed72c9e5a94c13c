"""svbrdf-train under torchrun: two gloo processes on localhost end with identical weights and pattern,
and, where nothing depends on the rank (no sensor noise, no critic), with those of one rank on the
same global batch."""

from __future__ import annotations

import csv
import socket
import subprocess
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]

CONFIG = {"steps": 3, "size": 16, "batch": 4, "pattern_size": 8, "val_count": 2, "val_every": 3,
          "checkpoint_every": 3, "log_every": 1, "image_every": 3, "threads": 1,
          "network": {"width": 4, "enc_blocks": [1], "middle_blocks": 1, "dec_blocks": [1]}}
# Sensor noise and the critic's gradient-penalty draws depend on the rank; without them a rank's
# loss is the mean over its equal share and DDP averages the gradients: one rank's step.
RANK_FREE = {"noise": 0.0, "critic": False}

DRIVER = """
import sys, torch, torch.distributed as dist
from reconstruct import training
for out, extra in (({out!r}, {{}}), ({out!r} + "/rank_free", {rank_free!r})):
    trainer = training.train(training.load_config(None, {{**{config!r}, **extra, "out": out}}))
    torch.save({{"net": trainer.net.state_dict(), "pattern": trainer.current_pattern(),
                "critic": trainer.critic.state_dict() if trainer.critic else {{}}, "backend": dist.get_backend(),
                "device": str(trainer.device)}}, f"{{out}}/rank{{dist.get_rank()}}.pt")
dist.destroy_process_group()
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_ranks_stay_identical(tmp_path):
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER.format(out=str(tmp_path), config=CONFIG, rank_free=RANK_FREE))
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "--master-addr", "127.0.0.1",
           "--master-port", str(free_port()), str(driver)]
    result = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600,
                            env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1"})
    assert result.returncode == 0, result.stderr[-3000:]
    a, b = (torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in (0, 1))
    assert not torch.equal(a["pattern"], torch.full_like(a["pattern"], 0.5)), "pattern not trained"
    assert torch.equal(a["pattern"], b["pattern"])
    for part in ("net", "critic"):
        for key in a[part]:
            assert torch.equal(a[part][key], b[part][key]), f"{part}.{key} differs between ranks"
    # the two ranks saw different materials: the per-rank batch is half the global one
    assert (tmp_path / "checkpoint.pt").is_file()
    # the backend follows the device (gloo on the CPU), and rank 0 alone writes the logs: one row a step
    assert a["backend"] == b["backend"] == "gloo" and a["device"] == b["device"] == "cpu"
    for name, steps in (("log.csv", ["1", "2", "3"]), ("validation.csv", ["3"])):
        with open(tmp_path / name, newline="") as f:
            assert [r[0] for r in list(csv.reader(f))[1:]] == steps, name
    # the rank-free run matches one rank on the same global batch, to float rounding (the reduction
    # order differs), after three steps in which every weight moved
    from reconstruct import training

    ranks = torch.load(tmp_path / "rank_free" / "rank0.pt", weights_only=True)
    one = training.train(training.load_config(None, {**CONFIG, **RANK_FREE, "threads": 0,
                                                     "out": str(tmp_path / "one")}))
    assert torch.allclose(ranks["pattern"], one.current_pattern(), rtol=0, atol=1e-5)
    assert not torch.allclose(ranks["pattern"], torch.full_like(ranks["pattern"], 0.5), rtol=0, atol=1e-3)
    for key, value in one.net.state_dict().items():
        assert torch.allclose(ranks["net"][key], value, rtol=1e-4, atol=1e-5), key
