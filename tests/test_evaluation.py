"""svbrdf-eval: SSIM against hand computations, map resampling, an end-to-end run on a tiny random
model whose CSV matches a direct recomputation, the perturbation sweep at zero perturbation, and
bad inputs (exit 2, one line, no traceback)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import ltcrender
from reconstruct import evaluation, procedural
from reconstruct.deschaintre import write_strip
from reconstruct.encoding import MAP_SLICES, encode_svbrdf, linear_to_srgb
from reconstruct.material_io import load_material, save_material
from reconstruct.metrics import map_rmse, map_rmse_interval, normal_tilt_rmse, ssim
from reconstruct.model import ReconstructionModel
from reconstruct.network import SVBRDFNet

REPO = Path(__file__).resolve().parents[1]
TINY_NET = {"width": 4, "enc_blocks": [1], "middle_blocks": 1, "dec_blocks": [1]}
SIZE = 32


# --------------------------------------------------------------------------- SSIM


def ssim_by_hand(x: np.ndarray, y: np.ndarray) -> float:
    """Wang et al.'s formula written out with loops over windows (one channel, 'valid')."""
    t = np.arange(11) - 5.0
    g = np.exp(-t * t / (2 * 1.5 ** 2))
    w = np.outer(g, g) / np.outer(g, g).sum()
    c1, c2 = (0.01 * 1.0) ** 2, (0.03 * 1.0) ** 2
    values = []
    for i in range(x.shape[0] - 10):
        for j in range(x.shape[1] - 10):
            a, b = x[i:i + 11, j:j + 11], y[i:i + 11, j:j + 11]
            mx, my = (w * a).sum(), (w * b).sum()
            vx, vy = (w * (a - mx) ** 2).sum(), (w * (b - my) ** 2).sum()
            cov = (w * (a - mx) * (b - my)).sum()
            values.append((2 * mx * my + c1) * (2 * cov + c2) / ((mx * mx + my * my + c1) * (vx + vy + c2)))
    return float(np.mean(values))


def test_map_rmse_interval_brackets_the_figure_and_agrees_with_redrawing_by_hand():
    maps = procedural.generate_batch(procedural.test_seeds(12), 16)
    pred = maps.clone()
    pred[:, 3:6] = (pred[:, 3:6] + 0.1 * torch.arange(12.0).view(12, 1, 1, 1)).clamp(0, 1)  # unequal errors
    low, high = map_rmse_interval(pred, maps, draws=400, seed=3)
    figure = map_rmse(pred, maps)["average"]
    assert low < figure < high
    # One draw by hand: map_rmse of the redrawn batch is the pooled figure the interval draws.
    picks = torch.randint(12, (400, 12), generator=torch.Generator().manual_seed(3))
    by_hand = torch.tensor([map_rmse(pred[row], maps[row])["average"] for row in picks], dtype=torch.float64)
    assert low == pytest.approx(float(torch.quantile(by_hand, 0.025)), rel=1e-5)
    assert high == pytest.approx(float(torch.quantile(by_hand, 0.975)), rel=1e-5)
    # Materials with equal errors leave nothing to redraw.
    same = torch.cat([pred[5:6]] * 6), torch.cat([maps[5:6]] * 6)
    low, high = map_rmse_interval(*same, draws=100)
    assert low == pytest.approx(high, rel=1e-6)


def test_normal_tilt_rmse_splits_the_axes_and_reads_flat_as_nothing_explained():
    maps = procedural.generate_batch(procedural.test_seeds(4), 16)
    truth = normal_tilt_rmse(maps, maps)
    assert truth["x"]["rmse"] == 0.0 and truth["y"]["explained"] == 1.0
    flat = maps.clone()
    flat[:, 0:3] = torch.tensor([0.0, 0.0, 1.0]).view(1, 3, 1, 1)
    f = normal_tilt_rmse(flat, maps)
    for axis, channel in (("x", 0), ("y", 1)):
        assert f[axis]["explained"] == pytest.approx(0.0, abs=1e-12)
        assert f[axis]["flat"] == pytest.approx(float(maps[:, channel].double().pow(2).mean().sqrt()), rel=1e-12)
    # the x-tilt right and the y-tilt flat: all of x explained, none of y
    half = maps.clone()
    half[:, 1] = 0.0
    h = normal_tilt_rmse(half, maps)
    assert h["x"]["explained"] == 1.0 and h["y"]["explained"] == pytest.approx(0.0, abs=1e-12)
    assert h["y"]["rmse"] == pytest.approx(f["y"]["flat"], rel=1e-12)


def test_ssim_of_an_image_with_itself_is_one():
    x = torch.rand(2, 3, 20, 24, generator=torch.Generator().manual_seed(0))
    assert torch.allclose(ssim(x, x), torch.ones(2, dtype=torch.float64), atol=1e-12)


def test_ssim_is_symmetric_and_below_one_for_different_images():
    g = torch.Generator().manual_seed(1)
    x, y = torch.rand(2, 3, 16, 16, generator=g), torch.rand(2, 3, 16, 16, generator=g)
    assert torch.allclose(ssim(x, y), ssim(y, x), atol=1e-14)
    assert (ssim(x, y) < 0.5).all()


def test_ssim_of_a_constant_shift_is_the_luminance_term():
    # y = x + c leaves local variances and the covariance unchanged, so the contrast-structure
    # term is exactly 1 and SSIM is the luminance term of the local means
    rng = np.random.default_rng(2)
    x = rng.uniform(0, 0.6, (13, 12))
    c = 0.3
    got = float(ssim(torch.from_numpy(x)[None, None], torch.from_numpy(x + c)[None, None])[0])
    t = np.arange(11) - 5.0
    w = np.outer(np.exp(-t * t / 4.5), np.exp(-t * t / 4.5))
    w /= w.sum()
    c1 = 0.01 ** 2
    lum = [(2 * m * (m + c) + c1) / (m * m + (m + c) ** 2 + c1)
           for m in ((w * x[i:i + 11, j:j + 11]).sum() for i in range(3) for j in range(2))]
    assert got == pytest.approx(np.mean(lum), abs=1e-12)
    # a constant image: the closed form with no window at all
    a = 0.2
    const = torch.full((1, 1, 11, 11), a, dtype=torch.float64)
    assert float(ssim(const, const + c)[0]) == pytest.approx((2 * a * (a + c) + c1) / (a * a + (a + c) ** 2 + c1))


def test_ssim_matches_the_formula_by_hand_on_tiny_images():
    rng = np.random.default_rng(3)
    for shape in ((11, 11), (12, 14)):
        x = rng.uniform(0, 1, shape)
        y = np.clip(x + rng.normal(0, 0.2, shape), 0, 1)
        got = float(ssim(torch.from_numpy(x)[None, None], torch.from_numpy(y)[None, None])[0])
        assert got == pytest.approx(ssim_by_hand(x, y), abs=1e-12)


def test_ssim_refuses_images_smaller_than_the_window():
    with pytest.raises(ValueError, match="at least 11"):
        ssim(torch.zeros(1, 1, 10, 20), torch.zeros(1, 1, 10, 20))


# --------------------------------------------------------------------------- materials


def test_resample_area_filters_and_renormalises_normals():
    maps = procedural.generate(5, 16)
    half = evaluation.resample_maps(maps, 8)
    box = maps.reshape(10, 8, 2, 8, 2).mean(dim=(2, 4))  # exact 2x2 area average
    assert torch.allclose(half[3:], box[3:], atol=1e-6)
    n = box[0:3] / box[0:3].norm(dim=0, keepdim=True)
    assert torch.allclose(half[0:3], n, atol=1e-6)
    assert torch.allclose(half[0:3].norm(dim=0), torch.ones(8, 8), atol=1e-6)
    # a non-square map is centre-cropped to a square first
    wide = torch.cat([maps[:, :, :4], maps, maps[:, :, :4]], dim=2)
    assert torch.equal(evaluation.resample_maps(wide, 16), maps)


@pytest.mark.parametrize("size", [64, 37, 150])
def test_resample_takes_non_integer_factors(size):
    # 100 -> 64 and 37 are non-integer area filters (OpenCV's takes <= 4 channels there), 150 enlarges
    maps = procedural.generate(5, 100)
    out = evaluation.resample_maps(maps, size)
    assert out.shape == (10, size, size) and out.dtype == torch.float32
    assert torch.allclose(out[0:3].norm(dim=0), torch.ones(size, size), atol=1e-5)
    # each map's mean survives an area filter (and nearly a linear enlargement)
    assert torch.allclose(out[3:].mean(dim=(1, 2)), maps[3:].mean(dim=(1, 2)), atol=2e-3)
    assert out[3:].min() >= 0 and out[3:].max() <= 1


def test_find_materials_reads_folders_strips_and_procedural(tmp_path):
    save_material(tmp_path / "b_folder", procedural.generate(1, 16))
    maps = procedural.generate(2, 16)
    write_strip(tmp_path / "a_strip.png", torch.zeros(3, 16, 16), maps)
    (tmp_path / "notes").mkdir()  # a folder with no maps is not a material
    found = evaluation.find_materials(str(tmp_path))
    assert [name for name, _ in found] == ["a_strip", "b_folder"]
    loaded = evaluation.load_one(found[0][1], 8)
    assert loaded.shape == (10, 8, 8)
    assert [n for n, _ in evaluation.find_materials("procedural:3")] == [
        f"procedural-{s}" for s in procedural.test_seeds(3)]


# --------------------------------------------------------------------------- end to end


@pytest.fixture(scope="module")
def setup_files(tmp_path_factory):
    root = tmp_path_factory.mktemp("eval")
    mats = root / "materials"
    for k, seed in enumerate(procedural.test_seeds(2)):
        save_material(mats / f"m{k}", procedural.generate(seed, SIZE))
    torch.manual_seed(0)
    pattern = torch.rand(3, 16, 16, generator=torch.Generator().manual_seed(4))
    model = ReconstructionModel(SVBRDFNet(**TINY_NET), pattern, ltcrender.CaptureSetup(), {"size": SIZE})
    model.save(root / "model.pt")
    return root, mats, model


def run_cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "cli.svbrdf_eval", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout)


def test_end_to_end_files_and_numbers_match_a_direct_recomputation(setup_files, tmp_path):
    root, mats, model = setup_files
    proc = run_cli(mats, "--out", tmp_path / "out", "--model", root / "model.pt", "--renderer", "ltc",
                   "--size", SIZE)
    assert proc.returncode == 0, proc.stderr
    for name in ("results.md", "results.csv", "grid.png"):
        assert (tmp_path / "out" / name).is_file(), name
    assert not [p for p in (tmp_path / "out").iterdir() if ".tmp-" in p.name]
    rows = evaluation.read_csv(tmp_path / "out" / "results.csv")
    assert [r["material"] for r in rows] == ["m0", "m1", "mean"]
    assert "| m1 |" in (tmp_path / "out" / "results.md").read_text()
    # direct recomputation of m1 from the files, without the evaluation module
    gt = load_material(mats / "m1")[None]
    image = ltcrender.render(gt, model.pattern, model.setup, method="ltc")
    pred = model.predict(image)
    rerender = ltcrender.render(pred, model.pattern, model.setup, method="ltc")
    want = map_rmse(pred, gt)
    want["render_rmse"] = float((rerender - image).pow(2).mean().sqrt())
    want["render_rel"] = want["render_rmse"] / float(image.mean())
    want["ssim_render"] = float(ssim(linear_to_srgb(rerender), linear_to_srgb(image))[0])
    for n, sl in MAP_SLICES.items():
        want[f"ssim_{n}"] = float(ssim(encode_svbrdf(pred)[:, sl], encode_svbrdf(gt)[:, sl])[0])
    for key, value in want.items():
        assert rows[1][key] == pytest.approx(value, abs=2e-6, rel=1e-5), key
    for key in want:
        assert rows[2][key] == pytest.approx((rows[0][key] + rows[1][key]) / 2, abs=2e-6), key
    # the grid: a header and a labelled row per material, ten tiles across
    import cv2

    grid = cv2.imread(str(tmp_path / "out" / "grid.png"))
    side = evaluation.GRID_TILE_MIN
    assert grid.shape[1] == 10 * side + 9 * 2
    assert grid.shape[0] == 18 + 2 * (18 + side)


def test_perturb_sweep_at_zero_equals_the_unperturbed_evaluation(setup_files):
    _, mats, model = setup_files
    materials = evaluation.load_materials(str(mats), SIZE)
    ev = evaluation.evaluate(model, materials, "ltc")
    values = {"tilt": (0.0, 5.0), "shift": (0.0,), "intensity": (0.0, 0.3)}
    sweep = evaluation.perturb_sweep(model, materials, "ltc", values)
    zero = [r for r in sweep.rows if r["value"] == 0.0]
    assert [r["kind"] for r in zero] == ["tilt", "shift", "intensity"]
    for r in zero:
        for key in ("normal", "diffuse", "roughness", "specular", "average"):
            assert r[key] == pytest.approx(ev.mean[key], abs=1e-7), (r["kind"], key)
    tilted = next(r for r in sweep.rows if r["kind"] == "tilt" and r["value"] == 5.0)
    assert tilted["average"] != pytest.approx(ev.mean["average"], abs=1e-7)  # the perturbation acts


def test_perturbed_setup_scales_one_draw():
    setup = ltcrender.CaptureSetup()
    draw = np.array([1.0, -2.0, 0.5, 1.5, -0.5])
    s = evaluation.perturbed_setup(setup, "tilt", 10.0, draw)
    assert s.light_tilt == pytest.approx((math.radians(10), math.radians(-20)))
    s = evaluation.perturbed_setup(setup, "shift", 0.1, draw)
    assert s.light_shift == pytest.approx((0.05, 0.15))
    assert evaluation.perturbed_setup(setup, "intensity", 0.4, draw).intensity == pytest.approx(0.8)
    assert evaluation.perturbed_setup(setup, "intensity", 4.0, draw).intensity == evaluation.INTENSITY_MIN
    assert evaluation.perturbed_setup(setup, "tilt", 0.0, draw).same_geometry(setup)


def test_perturb_cli_writes_csv_and_figure(setup_files, tmp_path):
    root, mats, _ = setup_files
    from cli import svbrdf_eval

    args = [mats, "--perturb", "--out", tmp_path, "--model", root / "model.pt", "--renderer", "ltc", "--size", SIZE,
            "--tilt", "0,4", "--shift", "0,0.05", "--intensity", "0,0.2", "--limit", "1"]
    assert svbrdf_eval.main([str(a) for a in args]) == 0
    rows = evaluation.read_csv(tmp_path / "perturb.csv")
    assert [(r["kind"], r["value"]) for r in rows] == [("tilt", 0), ("tilt", 4), ("shift", 0), ("shift", 0.05),
                                                       ("intensity", 0), ("intensity", 0.2)]
    assert all(r["materials"] == 1 and r["renderer"] == "ltc" for r in rows)
    assert (tmp_path / "perturb.png").stat().st_size > 1000


def assert_one_line_error(proc, needle):
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = proc.stderr.strip("\n").split("\n")
    assert len(lines) == 1 and lines[0].startswith("svbrdf-eval: error: "), proc.stderr
    assert needle in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout


def test_bad_inputs_exit_2_with_one_line(setup_files, tmp_path, capsys):
    root, mats, _ = setup_files
    empty = tmp_path / "empty"
    empty.mkdir()
    broken = tmp_path / "broken" / "m"
    broken.mkdir(parents=True)
    (broken / "normal.png").write_bytes(b"not a png")
    bad_model = tmp_path / "model.pt"
    bad_model.write_bytes(b"garbage")
    not_strip = tmp_path / "strips"
    not_strip.mkdir()
    import cv2

    cv2.imwrite(str(not_strip / "square.png"), np.zeros((8, 8, 3), np.uint8))
    model = ["--model", root / "model.pt", "--renderer", "ltc", "--size", SIZE]
    cases = {
        "missing folder": ([tmp_path / "nope", "--out", tmp_path / "o1", *model], "nope: no such folder"),
        "no materials": ([empty, "--out", tmp_path / "o2", *model], "no materials found"),
        "unreadable material": ([broken.parent, "--out", tmp_path / "o3", *model], str(broken)),
        "not a strip": ([not_strip, "--out", tmp_path / "o4", *model], "square.png"),
        "bad model": ([mats, "--out", tmp_path / "o5", "--model", bad_model], "model.pt"),
        "bad procedural": (["procedural:0", "--out", tmp_path / "o6", *model], "procedural:0"),
    }
    # one case as a user runs it (a subprocess: no traceback reaches the terminal), the rest in-process
    name = "missing folder"
    assert_one_line_error(run_cli(*map(str, cases.pop(name)[0])), "nope: no such folder")
    from cli import svbrdf_eval

    for args, needle in cases.values():
        code = svbrdf_eval.main([str(a) for a in args])
        captured = capsys.readouterr()
        assert_one_line_error(subprocess.CompletedProcess(args, code, captured.out, captured.err), needle)
    # No refusal leaves an (empty) output folder behind.
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith("o")]
    # An output folder that cannot be created is named, before any work.
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    for out, needle in ((a_file / "sub" / "out", f"{a_file} is a file, not a folder"),
                        (a_file, f"{a_file}: exists and is not a folder")):
        code = svbrdf_eval.main([str(mats), "--out", str(out), *map(str, model)])
        captured = capsys.readouterr()
        assert_one_line_error(subprocess.CompletedProcess([], code, captured.out, captured.err), needle)


def test_help_has_an_example(capsys):
    from cli import svbrdf_eval

    with pytest.raises(SystemExit) as exc:
        svbrdf_eval.main(["--help"])
    assert exc.value.code == 0
    assert "svbrdf-eval procedural:8" in capsys.readouterr().out
