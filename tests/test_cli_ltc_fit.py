"""``ltc-fit`` as a user runs it: a subprocess, bad arguments and unwritable outputs end with
status 2 and exactly one line on stderr (no traceback, no file written); a tiny fit writes a
loadable table and a PNG report atomically (no temporary files left behind)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ltcrender.tables import LTCTable

REPO = Path(__file__).resolve().parents[1]


def ltc_fit(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "cli.ltc_fit", *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout)


def assert_one_line_error(proc):
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = proc.stderr.strip("\n").split("\n")
    assert len(lines) == 1 and lines[0].startswith("ltc-fit: error: "), proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout


# run as subprocesses (what a user sees); the command takes ~2 s to start (torch is imported)
BAD_ARGUMENTS = {
    "size_zero": (["--size", "0"], "--size"),
    "size_negative": (["--size", "-3"], "--size"),
    "samples_not_multiple_of_4": (["--samples", "6"], "--samples"),
    "out_wrong_extension": (["--out", "{tmp}/x.txt"], "x.txt"),
    "out_folder_missing": (["--out", "{tmp}/no/such/folder/t.npz"], "does not exist"),
    "out_under_proc": (["--out", "/proc/ltc-fit-test.npz"], "/proc"),  # root may write anywhere but here
}
# the same checks in-process through cli.ltc_fit.main (fast)
MORE_BAD_ARGUMENTS = {
    "size_text": (["--size", "many"], "--size"),
    "samples_zero": (["--samples", "0"], "--samples"),
    "unknown_masking": (["--masking", "beckmann"], "--masking"),
    "error_power": (["--error-power", "4"], "--error-power"),
    "fresnel_weight": (["--fresnel-f0", "0.04", "--fresnel-weight", "-1"], "--fresnel-weight"),
    "out_is_a_folder": (["--out", "{tmp}"], "directory"),
    "out_under_sys": (["--out", "/sys/ltc-fit-test.npz"], "/sys"),
    "report_under_proc": (["--report", "/proc/ltc-fit-test.png"], "/proc"),
    "report_folder_missing": (["--report", "{tmp}/nope/r.png"], "does not exist"),
}


def complete(args, tmp_path):
    args = [a.format(tmp=tmp_path) for a in args]
    if "--out" not in args:
        args += ["--out", str(tmp_path / "t.npz")]
    if "--size" not in args:
        args += ["--size", "3"]
    if "--samples" not in args:
        args += ["--samples", "4"]
    return args


def test_bad_arguments_exit_2_with_one_line(tmp_path):
    """All cases at once, one subprocess each, run concurrently (each in its own folder)."""
    procs = {}
    for name, (args, _) in BAD_ARGUMENTS.items():
        (tmp_path / name).mkdir()
        procs[name] = subprocess.Popen([sys.executable, "-m", "cli.ltc_fit", *complete(args, tmp_path / name)],
                                       cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for name, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=300)
        assert_one_line_error(subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr))
        assert BAD_ARGUMENTS[name][1] in stderr, (name, stderr)
        assert stdout == "", (name, stdout)
        assert list((tmp_path / name).iterdir()) == [], name  # no output, no temporary file
    assert not Path("/proc/ltc-fit-test.npz").exists()


@pytest.mark.parametrize("name", list(MORE_BAD_ARGUMENTS))
def test_more_bad_arguments_in_process(tmp_path, capsys, name):
    from cli import ltc_fit as command

    args, expected = MORE_BAD_ARGUMENTS[name]
    try:
        status = command.main(complete(args, tmp_path))
    except SystemExit as exc:  # argparse errors exit from inside parse_args
        status = exc.code
    captured = capsys.readouterr()
    assert status == 2
    lines = captured.err.strip("\n").split("\n")
    assert len(lines) == 1 and lines[0].startswith("ltc-fit: error: ") and expected in lines[0], captured.err
    assert list(tmp_path.iterdir()) == []


def test_help_has_an_example(capsys):
    from cli import ltc_fit as command

    with pytest.raises(SystemExit) as info:
        command.main(["--help"])
    out = capsys.readouterr().out
    assert info.value.code == 0 and "example:" in out and "ltc-fit --size" in out


def test_tiny_fit_writes_table_and_report(tmp_path):
    out, report = tmp_path / "t.npz", tmp_path / "r.png"
    proc = ltc_fit("--size", "4", "--samples", "8", "--out", out, "--report", report, "--validate", "4")
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    table = LTCTable.load(out)
    assert table.size == 4 and table.masking == "height-correlated"
    assert table.metadata["ltc_command"] == f"ltc-fit --size 4 --samples 8 --out {out} --report {report} --validate 4"
    assert table.metadata["ltc_samples"] == "8" and float(table.metadata["ltc_fit_seconds"]) > 0
    assert (table.m_inv[..., 1, 1] == 1).all() and (table.norm > 0).all() and (table.norm <= 1 + 1e-6).all()
    assert report.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and report.stat().st_size > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.png", "t.npz"]  # no temporary files
    assert f"wrote {out}" in proc.stdout and "quad lights, F = 1" in proc.stdout
    assert "fitting" in proc.stderr  # progress


def test_tiny_fit_exr_other_masking_in_process(tmp_path, capsys):
    from cli import ltc_fit as command

    out = tmp_path / "t.exr"
    assert command.main(["--size", "3", "--samples", "4", "--masking", "schlick-ggx", "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    table = LTCTable.load(out, masking="schlick-ggx")
    assert table.size == 3 and table.metadata["ltc_masking"] == "schlick-ggx"
    assert os.listdir(tmp_path) == ["t.exr"]


def test_help_shows_the_defaults_and_explains_precision(capsys):
    from cli import ltc_fit as command

    with pytest.raises(SystemExit):
        command.main(["--help"])
    out = " ".join(capsys.readouterr().out.split())  # argparse wraps the help text
    assert "(default ltc_table.exr)" in out
    assert "--precision {float,double} floating-point type of the OpenCL error integrals" in out


def cyan_pixels(path) -> int:
    from reconstruct.imageio import read_image

    rgb = read_image(path)[..., :3].astype(float)
    rgb = rgb / 255 if rgb.max() > 1 else rgb
    return int(((rgb[..., 0] < 0.15) & (rgb[..., 1] > 0.85) & (rgb[..., 2] > 0.85)).sum())


def test_report_marks_the_heat_maps_colour_cap(tmp_path):
    from ltcrender import report

    table = LTCTable.load()  # the shipped fit: grazing smooth cells reach 1.45
    over = int((table.fit_error > report.ERROR_COLOUR_CAP).sum())
    top, note = report.error_scale(table.fit_error)
    assert over > 0 and top == report.ERROR_COLOUR_CAP
    assert "capped at 0.5" in note and f"{over} cells above" in note and "up to 1.45" in note and "cyan" in note
    report.write_fit_report(tmp_path / "capped.png", table)
    assert cyan_pixels(tmp_path / "capped.png") > 100  # the cells above the cap, and the colour bar's end
    table.fit_error = np.minimum(table.fit_error, 0.4)  # nothing above the cap: no mark
    assert report.error_scale(table.fit_error) == (pytest.approx(0.4), "")
    report.write_fit_report(tmp_path / "plain.png", table)
    assert cyan_pixels(tmp_path / "plain.png") == 0
