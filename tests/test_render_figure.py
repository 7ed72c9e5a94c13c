"""The renderer's benchmark patterns (reconstruct.patterns.bench_pattern), its picture
(reconstruct.render_figure) and the ``ltc-figure`` command (cli/render_figure.py)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from cli.render_figure import main
from ltcrender.ltc import LTCOptions
from reconstruct import procedural
from reconstruct.imageio import read_image
from reconstruct.patterns import BENCH_PATTERNS, NOISE_BLOCKS, bench_pattern, fixed_pattern
from reconstruct.render_figure import luminance, map_gradient, pixel_gradient, support_box

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.parametrize("name", BENCH_PATTERNS)
def test_bench_patterns_are_rgb_in_the_unit_range(name):
    p = bench_pattern(name, 64)
    assert p.shape == (3, 64, 64) and p.dtype == torch.float32 and p.is_contiguous()
    assert float(p.min()) >= 0 and float(p.max()) <= 1


def test_bench_patterns_are_as_documented():
    assert torch.equal(bench_pattern("constant", 32), torch.ones(3, 32, 32))
    step = bench_pattern("step", 32)
    assert torch.equal(step, fixed_pattern("step", 32))
    assert float(step[:, :, :16].max()) == 0 and float(step[:, :, 16:].min()) == 1
    smooth = bench_pattern("smooth", 64).double()
    x, y = (5 + 0.5) / 64, (9 + 0.5) / 64  # column 5, row 9
    expected = [0.5 + 0.4 * np.sin(2 * np.pi * (x + 0.1)), 0.5 + 0.4 * np.sin(2 * np.pi * (y + 0.3)),
                0.5 + 0.4 * np.cos(2 * np.pi * (x - y) / np.sqrt(2))]
    assert np.allclose(smooth[:, 9, 5].numpy(), expected, atol=1e-6)
    noise = bench_pattern("noise", 64)
    blocks = noise.reshape(3, NOISE_BLOCKS, 4, NOISE_BLOCKS, 4)
    assert torch.equal(blocks, blocks[:, :, :1, :, :1].expand_as(blocks))  # constant 4 x 4 blocks
    assert not torch.equal(noise[0], noise[1])  # independent channels
    assert torch.equal(noise, bench_pattern("noise", 64))  # seeded


def test_bench_pattern_refuses_bad_names_and_sizes():
    with pytest.raises(ValueError, match="multiple of 16"):
        bench_pattern("smooth", 40)
    with pytest.raises(ValueError, match="expected one of"):
        bench_pattern("linear", 64)


def test_support_box_holds_the_gradient_and_is_at_least_minimum_wide():
    g = np.zeros((64, 64))
    g[40, 10] = 1.0
    r0, r1, c0, c1 = support_box(g, minimum=16)
    assert r0 <= 40 < r1 and c0 <= 10 < c1
    assert r1 - r0 >= 16 and c1 - c0 >= 16 and r1 - r0 < 64
    assert support_box(np.zeros((8, 12))) == (0, 8, 0, 12)


def test_pixel_gradient_is_the_pixel_luminance_over_the_pattern():
    """The render is linear in the pattern: with the diffuse gradient kept, the gradient dotted with
    the pattern gives the pixel's luminance back."""
    maps = procedural.generate(3, 8)[None]
    pattern = bench_pattern("smooth", 32)
    options = LTCOptions(diffuse_gradient=True)
    grad = pixel_gradient(maps, pattern, (3, 5), options)
    assert grad.shape == pattern.shape
    import ltcrender

    value = float(luminance(ltcrender.render(maps, pattern, options=options)[0])[3, 5])
    assert float((grad * pattern).sum()) == pytest.approx(value, rel=1e-4)


def _refusal(argv, capsys) -> str:
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and err.startswith("ltc-figure: error:"), err
    return err


def test_map_gradient_matches_central_differences_of_the_pixel():
    import ltcrender

    opts = LTCOptions(precision="double")
    svbrdf = procedural.generate(3, 16)[None].double()
    pattern = fixed_pattern("step", 32).double() * 0.8 + 0.1
    pixel = (6, 9)
    grad = map_gradient(svbrdf, pattern, pixel, opts)
    assert grad.shape == (10,) and grad.abs().sum() > 0

    def lum(maps):
        return float(luminance(ltcrender.render(maps, pattern, options=opts)[0, :, pixel[0], pixel[1], None, None]))

    h = 1e-6
    for c in (3, 6, 8):  # a diffuse, the roughness and a specular channel (away from their bounds)
        plus, minus = svbrdf.clone(), svbrdf.clone()
        plus[0, c, pixel[0], pixel[1]] += h
        minus[0, c, pixel[0], pixel[1]] -= h
        fd = (lum(plus) - lum(minus)) / (2 * h)
        assert abs(float(grad[c]) - fd) <= 1e-4 * max(abs(fd), 1e-3), c


def test_bad_inputs_are_refused_in_one_line(tmp_path, capsys):
    out = str(tmp_path / "f.png")
    assert "outside the 8 x 8 image" in _refusal(["--seed", "1", "--pattern", "step", "--size", "8", "--out", out,
                                                    "--pixel", "8,0"], capsys)
    assert "no such file" in _refusal(["--seed", "1", "--pattern", str(tmp_path / "none.png"), "--out", out], capsys)
    assert "--pattern-size" in _refusal(["--seed", "1", "--pattern", "noise", "--pattern-size", "40", "--out", out],
                                         capsys)
    assert "expected one of" in _refusal(["--seed", "1", "--pattern", "stripes", "--out", out], capsys)
    for argv in (["--seed", "-1"], ["--seed", "1", "--size", "4"], ["--seed", "1", "--pixel", "1.5,2"]):
        with pytest.raises(SystemExit) as exit_:
            main([*argv, "--pattern", "step", "--out", out])
        assert exit_.value.code == 2
        assert "(see --help)" in capsys.readouterr().err
    assert not os.listdir(tmp_path)


def test_python_m_writes_the_figure(tmp_path):
    out = tmp_path / "sub" / "fig.png"
    result = subprocess.run([sys.executable, "-m", "cli.render_figure", "--seed", "7", "--pattern", "step",
                             "--size", "8", "--pattern-size", "16", "--supersample", "1", "--out", str(out),
                             "--pixel", "2,6"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "relative RMSE" in result.stdout and f"wrote {out}" in result.stdout
    image = read_image(out)
    assert image.shape[:2] == (900, 1350) and float(image.std()) > 0.05
    assert os.listdir(out.parent) == ["fig.png"]  # no temporary file left
