"""ltcrender/kernel_interface.py: the one definition of the numbers the host and the kernels share.

A kernel built without one of its defines must fail with the #error that names the module, and the
scene vector's fields must tile it exactly."""

from __future__ import annotations

import numpy as np
import pytest

from ltcrender import kernel_interface as ki
from ltcrender import ltc, runtime
from ltcrender.geometry import CaptureSetup

MESSAGE = "passed by ltcrender/kernel_interface.py"


def test_scene_offsets_are_contiguous_and_cover_the_stride():
    end = 0
    for name, size in ki.SCENE_FIELDS:
        assert size > 0
        assert ki.SCENE_OFFSETS[name] == end, f"{name} does not start where the field before it ends"
        end += size
    assert end == ki.SCENE_STRIDE
    assert list(ki.SCENE_OFFSETS) == [name for name, _ in ki.SCENE_FIELDS]  # names unique, in order
    assert ("SCENE_S", str(ki.SCENE_OFFSETS["s"])) in ki.defines()


def test_scene_params_put_each_field_at_its_offset():
    setup = CaptureSetup(l=1.3, h=0.8, delta=0.2, intensity=2.5)
    opts = ltc.LTCOptions(delta_a=5.0, delta_b=-0.25, lod_scale=1.2, lod_scale_rough=0.7, bias_max=2.0,
                          lod_scale_diffuse=0.9)
    p = ltc.scene_params(setup, opts)
    assert p.shape == (ki.SCENE_STRIDE,)

    def field(name: str) -> np.ndarray:
        size = dict(ki.SCENE_FIELDS)[name]
        return p[ki.SCENE_OFFSETS[name]:ki.SCENE_OFFSETS[name] + size]

    np.testing.assert_array_equal(field("corners"), setup.light_corners().reshape(-1))
    np.testing.assert_array_equal(field("camera"), setup.camera_position())
    assert field("s")[0] == setup.s and field("intensity")[0] == setup.intensity
    for name in ("delta_a", "delta_b", "lod_scale", "lod_scale_rough", "bias_max", "lod_scale_diffuse"):
        assert field(name)[0] == getattr(opts, name), name


def test_pack_scene_refuses_missing_and_misshapen_fields():
    values = {name: np.zeros(size) for name, size in ki.SCENE_FIELDS}
    with pytest.raises(ValueError, match="expected the fields"):
        ki.pack_scene({k: v for k, v in values.items() if k != "camera"})
    with pytest.raises(ValueError, match="camera has 2 values"):
        ki.pack_scene({**values, "camera": np.zeros(2)})


def test_defines_round_trip_the_values():
    d = dict(ki.defines())
    assert float(d["ALPHA_MIN"]) == ki.ALPHA_MIN and float(d["FETCH_TIE"]) == ki.FETCH_TIE
    assert float(d["PEAK_EPS"]) == ki.PEAK_EPS
    assert (float(d["PYRAMID_TAP_OUTER"]), float(d["PYRAMID_TAP_INNER"])) == ki.PYRAMID_TAPS[:2]
    assert {int(d[f"FETCH_{k.upper()}"]) for k in ki.FETCHES} == set(ki.FETCHES.values())
    assert int(d["TABLE_STRIDE"]) == ki.TABLE_STRIDE
    assert int(d["RECORD_STRIDE"]) == ki.RECORD_STRIDE and int(d["FETCH_RECORD_STRIDE"]) == ki.FETCH_RECORD_STRIDE
    assert int(d["LTC_STRIDE"]) == ki.LTC_STRIDE and float(d["COS_THETA_V_MIN"]) == ki.COS_THETA_V_MIN


def test_a_define_of_the_interface_cannot_be_overridden():
    with pytest.raises(ValueError, match="ALPHA_MIN"):
        runtime.build_options("float", (("ALPHA_MIN", "0.5"),))


def _build_without(file: str, missing: str, defines: tuple[tuple[str, str], ...] = ()) -> str:
    """The build error of ``kernels/<file>`` built with every interface define but ``missing``."""
    import pyopencl as cl

    interface = tuple((k, v) for k, v in ki.defines() if k != missing)
    assert len(interface) == len(ki.defines()) - 1
    rt = runtime.get_runtime()
    with pytest.raises(cl.RuntimeError) as info:
        cl.Program(rt.context, runtime.kernel_source(file)).build(
            options=runtime.build_options("float", defines, interface))
    return str(info.value)


# The defines only the LTC fit reads (kernels/ltc_fit.cl); every other one is the renderer's.
FIT_ONLY = ("LTC_STRIDE", "COS_THETA_V_MIN")


@pytest.mark.parametrize("name", [k for k, _ in ki.defines() if k not in FIT_ONLY])
def test_the_renderer_does_not_build_without_a_define(name):
    """Every define the interface passes but the fit's own is checked by kernels/ltc_render.cl (or
    the headers it includes): none falls back to a kernel-side copy."""
    log = _build_without("ltc_render.cl", name, (("BRDF_VECTOR_WIDTH", "8"),))
    expected = "SCENE_<FIELD>" if name.startswith("SCENE_") else name
    assert f"{expected}: {MESSAGE}" in log


@pytest.mark.parametrize(("file", "name"), [("exact_render.cl", "ALPHA_MIN"), ("ltc_fit.cl", "ALPHA_MIN"),
                                            *[("ltc_fit.cl", name) for name in FIT_ONLY],
                                            ("pyramid.cl", "PYRAMID_TAP_OUTER"), ("pyramid.cl", "PYRAMID_TAP_INNER")])
def test_other_kernels_do_not_build_without_their_defines(file, name):
    assert f"{name}: {MESSAGE}" in _build_without(file, name)


def test_the_fit_only_defines_are_the_interfaces():
    assert set(FIT_ONLY) <= {k for k, _ in ki.defines()}


KERNEL_SUFFIXES = (".cl", ".h")


def test_no_kernel_defines_an_interface_constant_itself():
    """No kernel source #defines (or #undefs) a name the interface passes: a kernel-side copy would
    either clash with the -D define or, behind an #ifndef, hide a missing one."""
    import re

    names = {k for k, _ in ki.defines()} | {"SCENE_STRIDE"}
    sources = [p for p in runtime.kernels_dir().iterdir() if p.suffix in KERNEL_SUFFIXES]
    assert sources
    for path in sources:
        for match in re.finditer(r"^\s*#\s*(?:define|undef)\s+(\w+)", path.read_text(), re.M):
            assert match.group(1) not in names, f"{path.name} defines {match.group(1)} itself"


def test_the_torch_oracle_does_not_use_the_scene_packing():
    """ltcrender/torch_ltc.py checks the kernels, whose scene vector is part of what it checks: it
    reads the geometry from CaptureSetup itself."""
    import inspect

    from ltcrender import torch_ltc

    source = inspect.getsource(torch_ltc)
    assert "scene_params" not in source.replace("``ltc.scene_params``", "")
    assert "pack_scene" not in source and "SCENE_" not in source
