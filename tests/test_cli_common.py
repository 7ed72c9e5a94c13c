"""The commands' argument types (cli.common): each accepts what it should and refuses the rest with
"expected WHAT, got 'TEXT'"; every command turns a refusal into exit status 2 and one line."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from cli import common

REPO = Path(__file__).resolve().parents[1]
INF, NAN = "inf", "nan"


@pytest.mark.parametrize("parse,text,value", [
    (common.positive_int, "7", 7),
    (common.positive_int, " 12 ", 12),
    (common.non_negative_int, "0", 0),
    (common.positive_float, "0.25", 0.25),
    (common.positive_float, "1e3", 1000.0),
    (common.non_negative_float, "0", 0.0),
    (common.field_of_view, "179.5", 179.5),
    (common.integer_in(1, 64), "64", 64),
    (common.integer_in(1, 64), "1", 1),
    (common.number_in(0, 1), "1", 1.0),
    (common.non_negative_list, "0,2.5,10", (0.0, 2.5, 10.0)),
    (common.non_negative_list, "0.05,", (0.05,)),  # a trailing comma is forgiven
    (common.pixel_box, "1210,380,1790,960", (1210.0, 380.0, 1790.0, 960.0)),
    (common.pixel_box, "-5,0,10.5,20", (-5.0, 0.0, 10.5, 20.0)),
    (common.pixel_size, "1536x2048", (1536, 2048)),
    (common.pixel_size, "2048X1536", (2048, 1536)),
    (common.pixel_size, "8*8", (8, 8)),
    (common.OrWord("auto", common.positive_float), "auto", "auto"),
    (common.OrWord("auto", common.positive_float), "2", 2.0),
    (common.OrWord("frame", common.pixel_box), "frame", "frame"),
    (common.OrWord("frame", common.pixel_box), "0,0,4,4", (0.0, 0.0, 4.0, 4.0)),
])
def test_accepts(parse, text, value):
    got = parse(text)
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize("parse,text,message", [
    (common.positive_int, "0", "expected a positive integer, got '0'"),
    (common.positive_int, "-3", "expected a positive integer, got '-3'"),
    (common.positive_int, "2.5", "expected a positive integer, got '2.5'"),
    (common.positive_int, "many", "expected a positive integer, got 'many'"),
    (common.non_negative_int, "-1", "expected an integer >= 0, got '-1'"),
    (common.positive_float, "0", "expected a positive number, got '0'"),
    (common.positive_float, "-1", "expected a positive number, got '-1'"),
    (common.positive_float, INF, "expected a positive number, got 'inf'"),
    (common.positive_float, NAN, "expected a positive number, got 'nan'"),
    (common.positive_float, "", "expected a positive number, got ''"),
    (common.non_negative_float, "-0.1", "expected a number >= 0, got '-0.1'"),
    (common.non_negative_float, NAN, "expected a number >= 0, got 'nan'"),
    (common.field_of_view, "180", "expected a field of view in degrees, above 0 and below 180, got '180'"),
    (common.field_of_view, "0", "expected a field of view in degrees, above 0 and below 180, got '0'"),
    (common.integer_in(1, 64), "65", "expected an integer from 1 to 64, got '65'"),
    (common.integer_in(1, 100), "0", "expected an integer from 1 to 100, got '0'"),
    (common.number_in(0, 1000), "-1", "expected a number from 0 to 1000, got '-1'"),
    (common.number_in(0, 1), NAN, "expected a number from 0 to 1, got 'nan'"),
    (common.non_negative_list, "0,-5", "expected comma-separated numbers >= 0, got '0,-5'"),
    (common.non_negative_list, "0,a", "expected comma-separated numbers >= 0, got '0,a'"),
    (common.non_negative_list, ",", "expected comma-separated numbers >= 0, got ','"),
    (common.non_negative_list, "1,inf", "expected comma-separated numbers >= 0, got '1,inf'"),
    (common.pixel_box, "1,2,3", "expected four numbers X0,Y0,X1,Y1 in pixels, got '1,2,3'"),
    (common.pixel_box, "1,2,3,4,5", "expected four numbers X0,Y0,X1,Y1 in pixels, got '1,2,3,4,5'"),
    (common.pixel_box, "1,2,x,4", "expected four numbers X0,Y0,X1,Y1 in pixels, got '1,2,x,4'"),
    (common.pixel_box, "0,0,nan,4", "expected four numbers X0,Y0,X1,Y1 in pixels, got '0,0,nan,4'"),
    (common.pixel_size, "64", "expected WIDTHxHEIGHT in pixels, e.g. 2048x1536, got '64'"),
    (common.pixel_size, "8x8x3", "expected WIDTHxHEIGHT in pixels, e.g. 2048x1536, got '8x8x3'"),
    (common.pixel_size, "axb", "expected WIDTHxHEIGHT in pixels, e.g. 2048x1536, got 'axb'"),
    (common.pixel_size, "0x10", "expected pixel counts from 1 to 32768, got '0x10'"),
    (common.pixel_size, "32769x10", "expected pixel counts from 1 to 32768, got '32769x10'"),
    (common.OrWord("auto", common.positive_float), "-1", "expected a positive number or 'auto', got '-1'"),
    (common.OrWord("auto", common.positive_float), "Auto", "expected a positive number or 'auto', got 'Auto'"),
    (common.OrWord("frame", common.pixel_box), "1,2",
     "expected four numbers X0,Y0,X1,Y1 in pixels or 'frame', got '1,2'"),
])
def test_refuses_with_a_clear_message(parse, text, message):
    with pytest.raises(argparse.ArgumentTypeError) as info:
        parse(text)
    assert str(info.value) == message


# One bad value per command, through its own parser: exit 2, one line naming the argument.
def _ltc_fit(tmp):
    from cli.ltc_fit import main

    return main, "ltc-fit", ["--size", "1", "--out", f"{tmp}/t.npz"], "argument --size: expected an integer >= 2"


def _train(tmp):
    from cli.svbrdf_train import main

    return main, "svbrdf-train", ["--out", str(tmp), "--steps", "0"], "argument --steps: expected a positive integer"


def _eval(tmp):
    from cli.svbrdf_eval import main

    return (main, "svbrdf-eval", ["procedural:1", "--perturb", "--out", str(tmp), "--tilt", "0,-1"],
            "argument --tilt: expected comma-separated numbers >= 0")


def _frame(tmp):
    from cli.svbrdf_frame import main

    return main, "svbrdf-frame", ["--out", f"{tmp}/f.pdf", "--dpi", "inf"], "argument --dpi: expected a positive number"


def _pattern(tmp):
    from cli.svbrdf_pattern import main

    return (main, "svbrdf-pattern", ["--screen-px", "1536x0", "--out", f"{tmp}/p"],
            "argument --screen-px: expected pixel counts")


def _run(tmp):
    from cli.svbrdf_run import main

    return (main, "svbrdf-run", ["photo.jpg", "--out", str(tmp), "--exposure", "0"],
            "argument --exposure: expected a positive number or 'auto'")


def _simulate(tmp):
    from cli.simulate_photo import PROG, main

    return (main, PROG, ["--seed", "1", "--out", f"{tmp}/p.jpg", "--quality", "101"],
            "argument --quality: expected an integer from 1 to 100")


@pytest.mark.parametrize("command", [_ltc_fit, _train, _eval, _frame, _pattern, _run, _simulate])
def test_every_command_refuses_a_bad_value_with_exit_2_and_one_line(command, tmp_path, capsys):
    main, prog, args, needle = command(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(args)
    assert info.value.code == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: {needle}"), captured.err
    assert captured.out == "" and list(tmp_path.iterdir()) == []


def test_a_real_process_refuses_a_bad_box(tmp_path):
    result = subprocess.run([sys.executable, "-m", "cli.svbrdf_run", "photo.jpg", "--out", str(tmp_path / "o"),
                             "--crop", "0,0,10"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr == ("svbrdf-run: error: argument --crop: expected four numbers X0,Y0,X1,Y1 in pixels, "
                             "got '0,0,10' (see --help)\n")
    assert not (tmp_path / "o").exists()
