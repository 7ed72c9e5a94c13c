"""svbrdf-run --refine [STEPS]: the bundled example photo refined; --refine 0 is no refinement; bad
values exit 2 with one line."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from cli.svbrdf_run import main
from reconstruct.material_io import load_material
from reconstruct.refine import REFINE_STEPS, TIME_LIMIT_S

EXAMPLE = Path(__file__).resolve().parents[1] / "reconstruct" / "data" / "example_photo.jpg"


def run(capsys, *args: str) -> tuple[int, str, str]:
    capsys.readouterr()
    try:
        code = main([str(EXAMPLE), *args])
    except SystemExit as exc:  # argparse errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_refine_zero_is_no_refinement_and_steps_refine(capsys, tmp_path):
    code, _, err = run(capsys, "--out", str(tmp_path / "plain"))
    assert code == 0, err
    code, _, err = run(capsys, "--out", str(tmp_path / "zero"), "--refine", "0")
    assert code == 0, err
    assert "refinement" not in err
    plain = load_material(tmp_path / "plain", source="exr")
    assert torch.equal(load_material(tmp_path / "zero", source="exr"), plain)
    code, out, err = run(capsys, "--out", str(tmp_path / "refined"), "--refine", "6")
    assert code == 0, err
    assert "refinement: step 6/6" in err  # the progress lines
    note = [line for line in err.splitlines() if line.startswith("refinement: re-render error")]
    assert len(note) == 1 and "6 steps" in note[0], err
    before, after = (float(v) for v in note[0].split("error ")[1].split(" (")[0].split(" -> "))
    assert after < before
    assert "refinement" in out  # the timings line
    refined = load_material(tmp_path / "refined", source="exr")
    assert refined.shape == plain.shape and not torch.equal(refined, plain)
    assert (tmp_path / "refined" / "summary.png").is_file()


def test_refine_time_limit(capsys, tmp_path):
    code, _, err = run(capsys, "--out", str(tmp_path / "o"), "--refine", "100000", "--refine-time", "0.5")
    assert code == 0, err
    assert "stopped by the 0.5 s time limit" in err


def test_help_states_the_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"{REFINE_STEPS} without a number" in text and f"(default {TIME_LIMIT_S:g})" in text


@pytest.mark.parametrize("args", [["--refine", "-1"], ["--refine", "abc"], ["--refine", "2.5"],
                                  ["--refine-time", "0"], ["--refine-time", "x"]])
def test_bad_refine_values_exit_2_with_one_line(capsys, tmp_path, args):
    code, _, err = run(capsys, "--out", str(tmp_path / "o"), *args)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err and args[0] in lines[0], err
    assert not (tmp_path / "o").exists()


def test_tiled_size_refine_zero_is_no_refinement_and_steps_refine_per_tile(capsys, tmp_path):
    """--size above the model's (128) and --refine-tiles: the refinement runs on the inference's 2 x 2
    tiles."""
    code, _, err = run(capsys, "--out", str(tmp_path / "plain"), "--size", "192")
    assert code == 0, err
    code, _, err = run(capsys, "--out", str(tmp_path / "zero"), "--size", "192", "--refine", "0", "--refine-tiles")
    assert code == 0, err
    assert "refinement" not in err
    plain = load_material(tmp_path / "plain", source="exr")
    assert torch.equal(load_material(tmp_path / "zero", source="exr"), plain)
    code, _, err = run(capsys, "--out", str(tmp_path / "refined"), "--size", "192", "--refine", "18",
                       "--refine-tiles")
    assert code == 0, err
    assert "refinement: tile 4/4, step 18/18" in err  # the progress lines name the tile
    note = [line for line in err.splitlines() if line.startswith("refinement: re-render error")]
    assert len(note) == 1 and "18 steps on 4 tiles" in note[0], err
    before, after = (float(v) for v in note[0].split("error ")[1].split(" (")[0].split(" -> "))
    assert after < before
    refined = load_material(tmp_path / "refined", source="exr")
    assert refined.shape == plain.shape == (10, 192, 192) and not torch.equal(refined, plain)
