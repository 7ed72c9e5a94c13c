"""``material.mtlx``: a MaterialX 1.39 document of a ``standard_surface`` reading the four map PNGs.

Mapping (our Cook-Torrance, CONVENTIONS section 3, onto ``standard_surface``)
    * diffuse: ``base = 1``, ``base_color = k_d`` (``diffuse.png``, ``srgb_texture``),
      ``diffuse_roughness = 0`` (Lambert), ``metalness = 0``.
    * roughness: ``specular_roughness = r`` (``roughness.png``, raw float). Both are
      perceptual with ``alpha = r^2`` and GGX with Smith masking, so this is exact.
    * normal: ``normal.png`` read as raw ``vector3`` through a ``normalmap`` node. Our
      normals are tangent space, world x = +u (column direction), world y = +v (up in the
      image, "+y up", OpenGL), which is MaterialX's convention: no channel flip.
    * specular: standard_surface's dielectric lobe has Fresnel ``F_d(ior)`` scaled by
      ``specular * specular_color``; ours is Schlick with RGB ``F0 = k_s``. With
      ``m = clamp(max(k_s.r, k_s.g, k_s.b), 1e-4, 0.99)``, ``specular = 1``,
      ``specular_IOR = (1 + sqrt(m)) / (1 - sqrt(m))`` (so ``F_d`` at normal incidence is
      ``m``) and ``specular_color = k_s / m``, the reflectance at normal incidence is
      ``k_s`` in every channel (exact), and ``specular_color`` stays in [0, 1] (taking the
      maximum rather than the luminance keeps the tint a valid colour: a luminance-normalised
      tint exceeds 1 in a saturated channel and adds energy at grazing angles). Computed per
      texel in a nodegraph (:func:`specular_ior_and_tint` is the same formula in Python).
    Approximations, all of the specular lobe away from normal incidence or of the layering:
      - towards grazing, ``F_d`` rises to 1 like Schlick but along the exact dielectric curve
        (close to Schlick for ``ior`` about 1.5, higher at mid angles for large ``ior``), and
        the grazing reflectance is ``specular_color`` (white only for a grey ``k_s``) where
        ours is white;
      - ``k_s`` below 1e-4 is raised to it (ours still reflects ``(1 - v.h)^5`` at grazing);
        above 0.99 it is capped (a conductor-like F0 as a very high-index dielectric);
      - standard_surface layers the specular over the diffuse and scales the diffuse by one
        minus the specular layer's directional albedo (energy conservation); ours adds the
        two lobes, so renderers show the diffuse a few percent darker (about ``k_s`` at
        normal view, more at grazing);
      - renderers may add multiple-scattering compensation to GGX, which ours lacks.
"""

from __future__ import annotations

from collections.abc import Mapping
from xml.sax.saxutils import escape

import numpy as np

from .material_io import PNG_FILES

__all__ = ["F0_MIN", "F0_MAX", "specular_ior_and_tint", "materialx_document"]

F0_MIN, F0_MAX = 1e-4, 0.99  # the specular_IOR mapping's clamp (module doc)


def specular_ior_and_tint(ks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """standard_surface ``(specular_IOR, specular_color)`` for Schlick F0 ``ks [..., 3]`` (module doc)."""
    ks = np.asarray(ks, dtype=np.float64)
    m = np.clip(ks.max(axis=-1), F0_MIN, F0_MAX)
    root = np.sqrt(m)
    return (1 + root) / (1 - root), ks / m[..., None]


def materialx_document(files: Mapping[str, str] | None = None, name: str = "svbrdf",
                       comment: str = "") -> str:
    """A MaterialX 1.39 document (text) of a ``standard_surface`` reading the four map PNGs.

    ``files`` maps ``normal diffuse roughness specular`` to file names relative to the
    document (default :data:`reconstruct.material_io.PNG_FILES`).
    """
    files = dict(PNG_FILES if files is None else files)
    f = {k: escape(v, {'"': "&quot;"}) for k, v in files.items()}
    note = escape(comment.replace("--", "- -")) if comment else ""

    def inp(n: str, t: str, **attrs: str) -> str:
        extra = "".join(f' {k}="{v}"' for k, v in attrs.items())
        return f'<input name="{n}" type="{t}"{extra} />'

    def node(kind: str, node_name: str, t: str, *inputs: str) -> list[str]:
        return [f'    <{kind} name="{node_name}" type="{t}">', *("      " + i for i in inputs), f"    </{kind}>"]

    def texture(map_name: str, t: str, **attrs: str) -> list[str]:
        return node("image", f"{map_name}_image", t, inp("file", "filename", value=f[map_name], **attrs))

    ng = f"NG_{name}"
    lines = [
        '<?xml version="1.0"?>',
        '<materialx version="1.39" colorspace="lin_rec709">',
        f"  <!-- {note} -->" if note else None,
        "  <!-- Cook-Torrance (GGX, alpha = roughness^2, Schlick F0 = specular map, Lambert diffuse) mapped",
        "       onto standard_surface: F0 = specular_color * dielectric Fresnel(specular_IOR) at normal",
        "       incidence, with m = max(F0), specular_IOR = (1 + sqrt m) / (1 - sqrt m), specular_color = F0 / m.",
        "       Normal map: tangent space, +y up (OpenGL). -->",
        f'  <nodegraph name="{ng}">',
        *texture("diffuse", "color3", colorspace="srgb_texture"),
        *texture("specular", "color3", colorspace="srgb_texture"),
        "    <!-- roughness and normal are data: no colorspace, read as stored -->",
        *texture("roughness", "float"),
        *texture("normal", "vector3"),
        *node("normalmap", "normal_map", "vector3", inp("in", "vector3", nodename="normal_image"),
              inp("scale", "float", value="1.0")),
    ]
    for i, c in enumerate("rgb"):
        lines += node("extract", f"f0_{c}", "float", inp("in", "color3", nodename="specular_image"),
                      inp("index", "integer", value=str(i)))
    lines += [
        *node("max", "f0_max_rg", "float", inp("in1", "float", nodename="f0_r"), inp("in2", "float", nodename="f0_g")),
        *node("max", "f0_max", "float", inp("in1", "float", nodename="f0_max_rg"),
              inp("in2", "float", nodename="f0_b")),
        *node("clamp", "f0_m", "float", inp("in", "float", nodename="f0_max"), inp("low", "float", value=repr(F0_MIN)),
              inp("high", "float", value=repr(F0_MAX))),
        *node("sqrt", "f0_root", "float", inp("in", "float", nodename="f0_m")),
        *node("add", "ior_numerator", "float", inp("in1", "float", value="1.0"),
              inp("in2", "float", nodename="f0_root")),
        *node("subtract", "ior_denominator", "float", inp("in1", "float", value="1.0"),
              inp("in2", "float", nodename="f0_root")),
        *node("divide", "specular_ior", "float", inp("in1", "float", nodename="ior_numerator"),
              inp("in2", "float", nodename="ior_denominator")),
        *node("divide", "specular_tint", "color3", inp("in1", "color3", nodename="specular_image"),
              inp("in2", "float", nodename="f0_m")),
        '    <output name="base_color_out" type="color3" nodename="diffuse_image" />',
        '    <output name="specular_color_out" type="color3" nodename="specular_tint" />',
        '    <output name="specular_ior_out" type="float" nodename="specular_ior" />',
        '    <output name="specular_roughness_out" type="float" nodename="roughness_image" />',
        '    <output name="normal_out" type="vector3" nodename="normal_map" />',
        "  </nodegraph>",
        f'  <standard_surface name="SR_{name}" type="surfaceshader">',
        "    " + inp("base", "float", value="1.0"),
        "    " + inp("base_color", "color3", nodegraph=ng, output="base_color_out"),
        "    " + inp("diffuse_roughness", "float", value="0.0"),
        "    " + inp("metalness", "float", value="0.0"),
        "    " + inp("specular", "float", value="1.0"),
        "    " + inp("specular_color", "color3", nodegraph=ng, output="specular_color_out"),
        "    " + inp("specular_roughness", "float", nodegraph=ng, output="specular_roughness_out"),
        "    " + inp("specular_IOR", "float", nodegraph=ng, output="specular_ior_out"),
        "    " + inp("normal", "vector3", nodegraph=ng, output="normal_out"),
        "  </standard_surface>",
        f'  <surfacematerial name="M_{name}" type="material">',
        "    " + inp("surfaceshader", "surfaceshader", nodename=f"SR_{name}"),
        "  </surfacematerial>",
        "</materialx>",
    ]
    return "\n".join(line for line in lines if line is not None) + "\n"
