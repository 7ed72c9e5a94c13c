"""svbrdf-run's refusals: exit 2, one line on stderr naming the file and the problem, nothing written."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from image_files import write_image


def _subprocess(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cli.svbrdf_run", *args], capture_output=True, text=True,
                          timeout=120)


_capture = None


def _run(*args: str) -> subprocess.CompletedProcess:
    """The command in this process (the model loads once); stderr as the subprocess would see it."""
    from cli.svbrdf_run import main

    _capture.readouterr()
    try:
        code = main(list(args))
    except SystemExit as exc:  # argparse errors
        code = exc.code
    out, err = _capture.readouterr()
    return subprocess.CompletedProcess(args, code, out, err)


@pytest.fixture(autouse=True)
def _use_capsys(capsys):
    global _capture
    _capture = capsys


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    folder = tmp_path_factory.mktemp("photos")
    rng = np.random.default_rng(0)
    good = folder / "good.jpg"
    write_image(good, rng.integers(0, 255, (300, 400, 3), dtype=np.uint8), {"Exif:FocalLengthIn35mmFilm": 24})
    data = good.read_bytes()
    (folder / "truncated.jpg").write_bytes(data[: len(data) // 3])
    write_image(folder / "grey.png", np.zeros((300, 400, 1), np.uint8))
    write_image(folder / "nofov.png", np.zeros((300, 400, 3), np.uint8))
    write_image(folder / "black10.png", np.zeros((10, 10, 3), np.uint8))
    write_image(folder / "black.png", np.zeros((300, 400, 3), np.uint8), {"Exif:FocalLengthIn35mmFilm": 24})
    write_image(folder / "dark.png", np.ones((300, 400, 3), np.uint8))  # sRGB code 1: 0.0003 of the white
    (folder / "adir").mkdir()
    return folder


def _assert_refused(result: subprocess.CompletedProcess, *words: str) -> None:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    for word in words:
        assert word in lines[0], lines[0]


@pytest.mark.parametrize("name,args,words", [
    ("missing.jpg", [], ["missing.jpg", "no such file"]),
    ("adir", [], ["adir", "directory"]),
    ("truncated.jpg", [], ["truncated.jpg", "corrupt"]),
    ("grey.png", [], ["grey.png", "one-channel"]),
    ("nofov.png", [], ["nofov.png", "field of view"]),
    ("good.jpg", ["--crop", "100,100,900,500"], ["outside", "400x300"]),
    ("good.jpg", ["--crop", "100,100,50,500"], ["--crop"]),
    # a hand crop gets the checks of the FOV path: enough pixels, not black
    ("black10.png", ["--crop", "0,0,10,10"], ["black10.png", "--crop", "10 x 10 pixels", "32 x 32"]),
    ("good.jpg", ["--crop", "0,0,20,20"], ["--crop", "20 x 20 pixels"]),
    ("good.jpg", ["--crop", "0,0,100,100", "--size", "512"], ["512 x 512 maps need at least 128 x 128"]),
    ("black.png", ["--crop", "0,0,200,200"], ["black.png", "--crop is black"]),
    ("dark.png", ["--crop", "0,0,200,200"], ["dark.png", "is black", "0.0003"]),
    ("black.png", [], ["black.png", "field of view is black"]),
    ("black.png", ["--crop", "0,0,200,200", "--exposure", "auto"], ["black.png", "black"]),
    ("good.jpg", ["--fov", "20"], ["outside"]),
    ("good.jpg", ["--distance", "3"], ["geometry", "--force"]),
    ("good.jpg", ["--white-balance", "frame"], ["--markers"]),
    ("good.jpg", ["--markers"], ["good.jpg", "marker frame not found"]),
    ("good.jpg", ["--white-balance", "390,0,420,10"], ["good.jpg", "outside"]),
    ("good.jpg", ["--model", "good.jpg"], ["good.jpg", "svbrdf-model"]),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(photos, tmp_path, name, args, words):
    out = tmp_path / "out"
    args = [a.replace("good.jpg", str(photos / "good.jpg")) for a in args]
    _assert_refused(_run(str(photos / name), "--out", str(out), *args), *words)
    assert not out.exists() or not any(out.iterdir())


def test_bad_arguments_exit_2(photos, tmp_path):
    for args in (["--fov", "200"], ["--exposure", "-1"], ["--crop", "1,2,3"], ["--size", "0"]):
        _assert_refused(_run(str(photos / "good.jpg"), "--out", str(tmp_path / "o"), *args))
    _assert_refused(_run(str(photos / "good.jpg")), "--out")


def test_a_real_process_refuses_with_one_line(photos, tmp_path):
    result = _subprocess(str(photos / "truncated.jpg"), "--out", str(tmp_path / "o"))
    _assert_refused(result, "truncated.jpg")
    assert not (tmp_path / "o").exists()


def test_the_bundled_example_runs_and_both_finders_agree(tmp_path):
    import xml.etree.ElementTree as ET
    from pathlib import Path

    import torch

    from reconstruct import load_model
    from reconstruct.material_io import load_material
    from reconstruct.pipeline import RunOptions, run_photo

    example = Path(__file__).resolve().parents[1] / "reconstruct" / "data" / "example_photo.jpg"
    result = _run(str(example), "--out", str(tmp_path / "fov"))
    assert result.returncode == 0, result.stderr
    names = {p.name for p in (tmp_path / "fov").iterdir()}
    assert {"normal.png", "diffuse.png", "roughness.png", "specular.png", "maps.exr", "rerender.png", "relit.png",
            "summary.png", "material.mtlx"} <= names
    for node in ET.parse(tmp_path / "fov" / "material.mtlx").iter():
        if node.get("name") == "file" and node.get("value"):
            assert (tmp_path / "fov" / node.get("value")).is_file()
    model = load_model()
    fov = run_photo(example, tmp_path / "a", model, RunOptions(mode="fov"))
    markers = run_photo(example, tmp_path / "b", model, RunOptions(mode="markers", white_balance="frame"))
    width = 1600
    assert np.abs(fov.quad - markers.quad).max() < 0.005 * width
    torch.testing.assert_close(load_material(tmp_path / "a", source="exr"), fov.svbrdf[0], rtol=0, atol=1e-6)


def test_an_output_folder_that_cannot_be_created_is_named(photos, tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    for out, words in ((a_file / "maps", [f"{a_file} is a file, not a folder"]),
                       (a_file, [f"{a_file}: exists and is not a folder"]),
                       ("/proc/svbrdf-run-test/maps", ["cannot create the output folder /proc/svbrdf-run-test"])):
        _assert_refused(_run(str(photos / "good.jpg"), "--out", str(out)), *words)
    assert not Path("/proc/svbrdf-run-test").exists() and sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]
