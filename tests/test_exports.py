"""Tests of reconstruct.exports and the modules it joins (outputs, relight, tonemap, summary, sheet,
materialx): the files svbrdf-run writes, read back, failure cleanup, and writing without OpenCL."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import torch

import ltcrender
from ltcrender import CaptureSetup
from ltcrender.exact import render_point_light
from reconstruct import exports, outputs, sheet, summary
from reconstruct.exports import (
    MTLX_FILE,
    OUTPUT_FILES,
    RERENDER_FILE,
    OutputFolder,
    relight_lights,
    specular_ior_and_tint,
    tone_map,
    write_outputs,
)
from reconstruct.imageio import read_image, write_png
from reconstruct.material_io import load_material
from reconstruct.model import ReconstructionModel
from reconstruct.network import SVBRDFNet
from reconstruct.procedural import generate
from svbrdf_base.errors import InputError

SIZE = 24


@pytest.fixture(scope="module")
def model() -> ReconstructionModel:
    torch.manual_seed(0)
    net = SVBRDFNet(width=4, enc_blocks=[1], middle_blocks=1, dec_blocks=[1])
    g = torch.Generator().manual_seed(1)
    pattern = torch.rand(3, 16, 16, generator=g)
    return ReconstructionModel(net, pattern, CaptureSetup(), {"size": SIZE, "steps": 0})


@pytest.fixture(scope="module")
def material() -> torch.Tensor:
    return generate(7, SIZE)[None]


@pytest.fixture(scope="module")
def written(tmp_path_factory, model, material):
    """Outputs of the true maps with, as the crop, their own LTC render: the re-render must match it."""
    out = tmp_path_factory.mktemp("run") / "out"
    crop = ltcrender.render(material, model.pattern, model.setup)
    photo = torch.nn.functional.pad(crop[0], (10, 30, 5, 15))
    outline = [(10, 5), (10 + SIZE, 5), (10 + SIZE, 5 + SIZE), (10, 5 + SIZE)]
    paths = write_outputs(out, material, crop, model, photo=photo, crop_outline=outline,
                          metadata={"svbrdf:source": "test"})
    return out, paths, crop


def test_every_output_is_written_and_nothing_else(written):
    out, paths, _ = written
    assert sorted(os.listdir(out)) == sorted(OUTPUT_FILES)  # no staging folder left behind
    assert sorted(paths) == sorted(str(out / n) for n in OUTPUT_FILES)
    for name in OUTPUT_FILES:
        if name.endswith(".png"):
            img = read_image(out / name)
            assert img.ndim == 3 and min(img.shape[:2]) >= SIZE


def test_maps_read_back_through_the_project_loader(written, material):
    out, _, _ = written
    exr = load_material(out, source="exr")
    assert torch.equal(exr, material[0])  # EXR: bit-exact
    png = load_material(out, source="png")
    # 16-bit codes: encoded step 1/65535; sRGB's steepest decode slope is 1/12.92... at most ~1e-4
    # in linear albedo; normals, renormalised after quantisation, within a few 1e-5.
    assert float((png - material[0]).abs().max()) < 2e-4


def test_rerender_of_the_true_maps_matches_the_crop_under_one_exposure(written):
    out, _, crop = written
    img = read_image(out / RERENDER_FILE)
    label_h = img.shape[0] - SIZE
    left, right = img[label_h:, :SIZE], img[label_h:, -SIZE:]
    # The crop *is* the maps' LTC render: with one shared exposure the halves are the same picture.
    np.testing.assert_allclose(left, right, atol=1.5 / 255)
    exposure = exports.shared_exposure(crop)
    np.testing.assert_allclose(left, tone_map(crop[0], exposure), atol=0.6 / 255)
    assert 0.2 < float(left.mean()) < 0.95  # exposed, not black or blown out


def test_materialx_document_parses_and_names_files_that_exist(written):
    out, _, _ = written
    root = ET.parse(out / MTLX_FILE).getroot()
    assert root.tag == "materialx"
    files = [e.get("value") for e in root.iter("input") if e.get("type") == "filename"]
    assert sorted(files) == ["diffuse.png", "normal.png", "roughness.png", "specular.png"]
    for f in files:
        assert not os.path.isabs(f) and (out / f).is_file()
    colour = {e.get("value"): e.get("colorspace") for e in root.iter("input") if e.get("type") == "filename"}
    assert colour == {"diffuse.png": "srgb_texture", "specular.png": "srgb_texture",
                      "normal.png": None, "roughness.png": None}
    shader = root.find("standard_surface")
    assert shader is not None and shader.get("type") == "surfaceshader"


def test_materialx_document_validates_against_the_standard_library(written):
    mx = pytest.importorskip("MaterialX")
    out, _, _ = written
    doc = mx.createDocument()
    mx.readFromXmlFile(doc, str(out / MTLX_FILE))
    lib = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), lib)
    doc.importLibrary(lib)
    ok, message = doc.validate()
    assert ok, message
    graph = doc.getNodeGraph("NG_svbrdf")
    assert all(node.getNodeDef() is not None for node in graph.getNodes())  # every node resolves
    assert graph.getNode("normal_map").getNodeDef().getNodeString() == "normalmap"


def test_specular_mapping_reproduces_f0_at_normal_incidence():
    g = np.random.default_rng(0)
    ks = np.concatenate([g.uniform(0.0, 1.0, (200, 3)) ** 2, [[0.04, 0.04, 0.04], [0.9, 0.6, 0.2]]])
    ks = np.clip(ks, None, 0.99)
    ks = ks[ks.max(axis=1) >= 1e-4]
    ior, tint = specular_ior_and_tint(ks)
    f_normal = ((ior - 1) / (ior + 1)) ** 2  # dielectric Fresnel at normal incidence
    np.testing.assert_allclose(f_normal[:, None] * tint, ks, rtol=1e-9, atol=1e-12)
    assert (tint <= 1 + 1e-12).all() and (tint >= 0).all()  # a valid colour: no energy gain at grazing
    assert math.isclose(float(specular_ior_and_tint(np.array([0.04, 0.04, 0.04]))[0]), 1.5, rel_tol=1e-9)


def test_relight_lights_give_the_stated_irradiance_to_a_white_lambertian():
    setup = CaptureSetup()
    flat = torch.zeros(1, 10, 4, 4)
    flat[:, 2] = 1.0  # normal +z
    flat[:, 3:6] = 1.0  # k_d = 1
    flat[:, 6] = 0.5  # r
    # k_s = 0: Schlick still reflects (1 - v.h)^5, small away from grazing halfway vectors
    for label, pos, intensity in relight_lights(setup):
        assert math.isclose(float(np.linalg.norm(pos)), setup.h, rel_tol=1e-12)
        img = render_point_light(flat, pos, intensity, setup)
        centre = float(img[0, :, 1:3, 1:3].mean())  # around the sample's centre
        assert centre == pytest.approx(0.8, rel=0.08), label


def test_failed_write_leaves_nothing_and_keeps_old_files(tmp_path, model, material, monkeypatch):
    crop = torch.rand(1, 3, SIZE, SIZE) * 0.2
    calls = {"n": 0}
    real = outputs.write_png

    def failing_write_png(path, image, bits=8):
        calls["n"] += 1
        if os.path.basename(path) == "summary.png":
            raise OSError(28, "No space left on device", path)
        real(path, image, bits=bits)

    monkeypatch.setattr(outputs, "write_png", failing_write_png)
    fresh = tmp_path / "fresh"
    with pytest.raises(OSError):
        write_outputs(fresh, material, crop, model)
    assert calls["n"] >= 2 and not fresh.exists()  # the folder this call created is gone too

    old = tmp_path / "old"
    old.mkdir()
    write_png(old / "normal.png", np.zeros((2, 2, 3)))
    before = (old / "normal.png").read_bytes()
    with pytest.raises(OSError):
        write_outputs(old, material, crop, model)
    assert os.listdir(old) == ["normal.png"] and (old / "normal.png").read_bytes() == before


def test_output_folder_commits_together_and_refuses_odd_names(tmp_path):
    with OutputFolder(tmp_path / "o") as f:
        with open(f.path("a.txt"), "w") as fh:
            fh.write("a")
        assert not (tmp_path / "o" / "a.txt").exists()  # staged, not yet in place
        with pytest.raises(ValueError):
            f.path("../escape.txt")
    assert os.listdir(tmp_path / "o") == ["a.txt"]
    with pytest.raises(FileNotFoundError), OutputFolder(tmp_path / "p") as f:
        f.path("never.txt")  # named but never written: the commit fails and removes everything
    assert not (tmp_path / "p").exists()


def test_staging_folders_of_killed_runs_are_removed_by_the_next_run(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True)
    dead_pid = int(dead.stdout)  # that process has exited, as a SIGKILLed run's has
    out = tmp_path / "o"
    stale = out / f"{exports.STAGE_PREFIX}{dead_pid}-abc"
    live = out / f"{exports.STAGE_PREFIX}{os.getpid()}-def"  # a run in progress (this process)
    for folder in (stale, live):
        folder.mkdir(parents=True)
        (folder / "normal.png").write_bytes(b"half written")
    (out / ".staging-notes").mkdir()  # not a staging name with a pid: not ours to remove
    with OutputFolder(out) as f:
        with open(f.path("a.txt"), "w") as fh:
            fh.write("a")
    assert sorted(os.listdir(out)) == sorted(["a.txt", live.name, ".staging-notes"])


def test_bad_inputs_are_one_line_input_errors(tmp_path, model, material):
    with pytest.raises(InputError, match="svbrdf"):
        write_outputs(tmp_path / "x", material[0], torch.zeros(1, 3, 8, 8), model)
    with pytest.raises(InputError, match="crop"):
        write_outputs(tmp_path / "x", material, torch.full((1, 3, 8, 8), float("nan")), model)
    with pytest.raises(InputError, match="crop_outline"):
        write_outputs(tmp_path / "x", material, torch.zeros(1, 3, 8, 8), model, photo=np.zeros((9, 9, 3)),
                      crop_outline=[(0, 0), (1, 1)])
    assert not (tmp_path / "x").exists()


def test_crop_outline_is_drawn_where_the_corners_are():
    photo = np.zeros((100, 200, 3), np.float32)
    photo[40:60, 90:110] = 1.0  # something bright, so the exposure is finite
    corners = [(20, 10), (180, 10), (180, 90), (20, 90)]
    panel = summary.photo_panel(photo, corners, None, 200)  # scale 1, offset (0, 50)
    green = (panel[..., 1] > 0.5) & (panel[..., 0] < 0.5) & (panel[..., 2] < 0.5)
    assert green[60, 100] and green[140, 100] and green[100, 20] and green[100, 180]  # edges' midpoints
    assert not green[100, 100] and not green[30, 100]
    assert panel[60, 20, 0] > 0.8 and panel[60, 20, 1] < 0.5  # the first corner's red dot


# ----------------------------------------------------------------------------- the notes panel
LONG_NOTES = [
    "maps 128x128", "model: 11000 steps, trained at 128 px",
    "camera found at [-0.152, 0.003, 0.996] (expected [-0.15, 0.0, 1.0], off by 0.4 % of h)",
    "sample from the capture geometry, FOV 68.00 deg (EXIF FocalLengthIn35mmFilm 26 mm)",
    "white balance gains 1.021, 0.987, 1.113",
    "/a/very/long/path/without/any/spaces/to/the/photo/that/was/given/on/the/command/line.jpg",
]


def test_notes_are_wrapped_to_the_panel_without_losing_a_word():
    for note in LONG_NOTES:
        for scale in (0.42, 0.32):
            lines = sheet.wrap_note(note, 244, scale)
            assert all(sheet.note_width(line, scale) <= 244 for line in lines), lines
            assert all(line.startswith(sheet.NOTE_INDENT) for line in lines[1:])
            if " " in note:
                assert " ".join(" ".join(lines).split()) == note  # every word, in order
            else:  # one word longer than a line: broken, every character kept
                assert "".join(line.strip() for line in lines) == note and len(lines) > 1
    assert len(sheet.wrap_note(LONG_NOTES[2], 244, 0.42)) > 1


def test_the_notes_panel_keeps_its_text_inside_its_margins(monkeypatch):
    background = round(255 * summary.STYLE.background) / 255
    more = LONG_NOTES + LONG_NOTES[2:4]  # too many lines for the largest font
    for notes in (LONG_NOTES, more):
        panel = sheet.text_panel(notes, 256, summary.STYLE)
        ink = np.abs(panel - background).max(axis=2) > 0.05
        assert not ink[:, -4:].any() and not ink[-3:].any()  # nothing cut at the right or bottom edge
        assert ink[:, 128:].any()  # long lines fill the width
    drawn: list[tuple[str, float]] = []
    put_text = sheet.cv2.putText

    def recording(image, text, origin, font, scale, *args):
        drawn.append((text, scale))
        return put_text(image, text, origin, font, scale, *args)

    monkeypatch.setattr(sheet.cv2, "putText", recording)
    sheet.text_panel(more, 256, summary.STYLE)
    assert "".join("".join(t for t, _ in drawn).split()) == "".join("".join(more).split())
    scales = {scale for _, scale in drawn}
    assert len(scales) == 1 and scales.pop() < 0.42  # every word shown, in a smaller font
    drawn.clear()
    # more than fit even at the smallest font
    panel = sheet.text_panel([f"note {k}" for k in range(60)], 256, summary.STYLE)
    texts = [t for t, _ in drawn]
    assert texts[:-1] == [f"note {k}" for k in range(len(texts) - 1)]
    assert texts[-1] == f"... {60 - len(texts) + 1} more lines"
    assert not (np.abs(panel - background).max(axis=2) > 0.05)[-3:].any()


# ----------------------------------------------------------------------------- writing without OpenCL
NO_OPENCL = r"""
import os, sys, types
import torch

class NoOpenCL:  # as on a machine without pyopencl: importing it fails
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "pyopencl":
            raise ImportError("no OpenCL on this machine")

sys.meta_path.insert(0, NoOpenCL())
from ltcrender.geometry import CaptureSetup
from reconstruct.outputs import write_files
from reconstruct.procedural import generate

model = types.SimpleNamespace(pattern=torch.rand(3, 8, 8), setup=CaptureSetup(), info={"size": 16})
paths = write_files(sys.argv[1], generate(3, 16)[None], torch.rand(1, 3, 40, 40), model, notes=["no renderer"])
assert "pyopencl" not in sys.modules, "pyopencl was imported"
print(" ".join(sorted(os.path.basename(p) for p in paths)))
"""


def test_writing_a_material_and_its_summary_needs_no_opencl(tmp_path):
    out = tmp_path / "o"
    result = subprocess.run([sys.executable, "-c", NO_OPENCL, str(out)], capture_output=True, text=True, timeout=120,
                            cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert result.returncode == 0, result.stderr
    written = ["diffuse.png", "maps.exr", "material.mtlx", "normal.png", "roughness.png", "specular.png",
               "summary.png"]
    assert result.stdout.split() == written and sorted(os.listdir(out)) == written


RENDERING_OPS = {"ltcrender.render", "ltcrender.exact", "ltcrender.ltc", "ltcrender.runtime", "pyopencl",
                 "ltcrender.render_exact", "ltcrender.render_point_light", "reconstruct.relight"}


def _imports(module) -> set[str]:
    """The modules (and ``module.name``s) that ``module``'s source imports anywhere, relative ones resolved."""
    import ast

    found = set()
    for node in ast.walk(ast.parse(open(module.__file__).read())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # from .x import y, inside reconstruct
                package = module.__name__.rsplit(".", node.level)[0]
                base = f"{package}.{base}" if base else package
            found |= {base, *(f"{base}.{a.name}" for a in node.names)}
    return found


def test_only_relight_imports_the_rendering_ops():
    from reconstruct import materialx, relight, tonemap

    for module in (outputs, tonemap, materialx, sheet, summary):
        imported = _imports(module)
        assert not imported & RENDERING_OPS, module
    assert "reconstruct.summary" in _imports(outputs)  # relative imports are seen
    assert {"ltcrender.render", "ltcrender.exact"} <= _imports(relight)


def test_write_files_with_the_renders_is_write_outputs(tmp_path, written, model, material):
    from reconstruct.relight import render_pictures

    out, _, crop = written
    photo = torch.nn.functional.pad(crop[0], (10, 30, 5, 15))
    outline = [(10, 5), (10 + SIZE, 5), (10 + SIZE, 5 + SIZE), (10, 5 + SIZE)]
    renders = render_pictures(material, model)
    paths = outputs.write_files(tmp_path / "o", material, crop, model, photo, outline, renders=renders,
                                metadata={"svbrdf:source": "test"})
    assert sorted(os.path.basename(p) for p in paths) == sorted(OUTPUT_FILES)
    for name in ("summary.png", "rerender.png", "relit.png", "material.mtlx"):
        assert (tmp_path / "o" / name).read_bytes() == (out / name).read_bytes(), name
    # Without the renders: the same sheet, but the re-render's panel says so and the relit ones are gone.
    outputs.write_files(tmp_path / "n", material, crop, model, photo, outline)
    assert sorted(os.listdir(tmp_path / "n")) == sorted(set(OUTPUT_FILES) - {"rerender.png", "relit.png"})
    full, bare = read_image(out / "summary.png"), read_image(tmp_path / "n" / "summary.png")
    assert full.shape == bare.shape
    top, step = summary.STYLE.caption_height, summary.PANEL + summary.STYLE.gap  # first row; panels across
    photo_and_crop = np.s_[:top + summary.PANEL, :2 * step]
    np.testing.assert_array_equal(full[photo_and_crop], bare[photo_and_crop])
    rerender_panel = np.s_[top:top + summary.PANEL, 2 * step:2 * step + summary.PANEL]
    assert np.abs(full[rerender_panel] - bare[rerender_panel]).max() > 0.2
    relit_panels = np.s_[-summary.PANEL:, :3 * step]
    assert np.abs(full[relit_panels] - bare[relit_panels]).max() > 0.2
