"""The eleven structures: relief, tone and masks of noise, brushed metal, tiles, bricks, wood,
scratches, pebbles, bumps, woven cloth, leather and flakes."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from .noise import coords, fbm, fork, log_uniform, rotated, scratch_field, smoothstep, unit, value_noise, worley
from .params import METAL_PROBABILITY, ROUGHNESS_MAX, ROUGHNESS_MIN, Array


@dataclasses.dataclass
class Structure:
    """What a structure draws, and its hints for the layers over it.

    ``height`` [H, W] (any scale: the bump strength is set later) and ``tone`` [H, W] in [0, 1]
    (drives the colour); optionally a ``mask`` [H, W] in [0, 1] (the second layer's region) named
    ``mask_name`` and used always when ``mask_always``, extra slopes ``tilt`` [2, H, W], scratch
    grooves ``scratches`` [H, W], and ``slope_scale``, the relief of the main height field. The
    layer hints: chances of a metal layer (``metal_prob``, ``metal_prob_b`` for the masked one),
    palettes (``palette``, ``palette_b``) and the first layer's roughness range.
    """

    height: Array
    tone: Array
    variant: str
    mask: Array | None = None
    mask_name: str | None = None
    mask_always: bool = False
    tilt: Array | None = None
    scratches: Array | None = None
    slope_scale: float = 1.0
    metal_prob: float = METAL_PROBABILITY
    metal_prob_b: float = METAL_PROBABILITY
    palette: str = "any"
    palette_b: str = "any"
    rough_range: tuple[float, float] = (ROUGHNESS_MIN, ROUGHNESS_MAX)


def noise_structure(rng: np.random.Generator, size: int) -> Structure:
    variant = str(rng.choice(["fbm", "ridged", "turbulence", "value", "terraced", "cellular"]))
    beta = rng.uniform(1.8, 3.6)
    fmin = rng.uniform(1.0, 6.0)
    fmax = rng.uniform(size / 10, size / 2)
    if variant == "value":
        h = value_noise(rng, size, int(rng.integers(3, 10)), int(rng.integers(2, 5)), rng.uniform(0.35, 0.6))
    else:
        h = fbm(rng, size, beta, fmin, fmax)
    if variant == "ridged":  # sharp crests, like eroded stone or plaster
        h = -np.abs(h)
    elif variant == "turbulence":  # sharp valleys, like crumpled or billowy surfaces
        h = np.abs(h)
    elif variant == "terraced":  # layered stone: quantised levels with soft risers
        levels = rng.uniform(3, 10)
        q = h * levels / 4
        h = np.floor(q) + smoothstep(0.8, 1.0, q - np.floor(q))
    elif variant == "cellular":  # plaster/stucco: large cells with detail
        cells = int(rng.integers(3, 12))
        u, v = coords(size)
        f1, _, _ = worley(rng, (u + 0.5) * cells, (v + 0.5) * cells, cells)
        h = -f1 + 0.2 * h
    tone = unit(h)
    return Structure(height=h, tone=tone, variant=variant)


def brushed_structure(rng: np.random.Generator, size: int) -> Structure:
    """Brushed / rolled surfaces: noise elongated along one direction."""
    angle = float(rng.choice([0.0, math.pi / 2, rng.uniform(0.0, math.pi)]))
    stretch = rng.uniform(8.0, 60.0)
    h = fbm(rng, size, rng.uniform(1.5, 2.5), 2.0, size / 2, stretch=stretch, angle=angle)
    h = h + 0.3 * fbm(rng, size, 3.0, 1.0, 16.0)
    return Structure(
        height=h,
        tone=unit(h),
        metal_prob=0.75,
        rough_range=(ROUGHNESS_MIN, 0.6),
        variant="brushed",
    )


def tile_structure(rng: np.random.Generator, size: int, brick: bool) -> Structure:
    """Tiles or bricks with grout: random counts, row offsets, grout width, bevel, per-tile tilt,
    height and colour."""
    if brick:
        rows = int(rng.integers(3, 15))
        aspect = rng.uniform(1.8, 4.0)
        cols = max(1, round(rows / aspect))
        offsets = (np.arange(rows) % 2) * 0.5 if rng.random() < 0.7 else rng.random(rows)
    else:
        rows = int(rng.integers(2, 10))
        cols = rows * int(rng.choice([1, 1, 2]))
        if rng.random() < 0.5:
            rows, cols = cols, rows
        offsets = np.zeros(rows) if rng.random() < 0.85 else (np.arange(rows) % 2) * 0.5
    angle = 0.0 if rng.random() < 0.5 else math.pi / 2
    if rng.random() < 0.15:
        angle = float(rng.choice([math.pi / 4, rng.uniform(0.0, math.pi)]))
    a, b = rotated(size, angle)
    a = a + 0.5
    b = (b + 0.5) * rows
    row = np.floor(b).astype(np.int32)
    fb = b - row
    aa = a * cols + offsets.astype(np.float32)[row % rows]
    col = np.floor(aa).astype(np.int32)
    fa = aa - col
    # Distance to the nearest tile edge, in sample widths.
    d = np.minimum(np.minimum(fa, 1 - fa) / cols, np.minimum(fb, 1 - fb) / rows)
    grout = rng.uniform(0.002, 0.02) if rng.random() < 0.85 else 0.0006
    bevel = rng.uniform(0.002, 0.03)
    profile = np.clip((d - grout) / bevel, 0.0, 1.0)
    profile = profile * (2.0 - profile)  # rounded bevel
    # Per-tile random values via a hashed table (prime sizes so rotated layouts do not repeat).
    table = rng.random((4, 37, 41), dtype=np.float32)
    tid = (row % 37) * 41 + (col % 41)
    t_val, t_h, t_sa, t_sb = (np.take(table[k], tid) for k in range(4))
    depth = rng.uniform(0.004, 0.02)
    tilt = rng.uniform(0.0, 0.06)
    height = depth * profile + profile * (
        tilt * ((t_sa - 0.5) * (fa - 0.5) / cols + (t_sb - 0.5) * (fb - 0.5) / rows)
        + 0.2 * depth * (t_h - 0.5)
    )
    grout_mask = np.clip((grout - d) * size + 0.5, 0.0, 1.0).astype(np.float32)
    variation = rng.uniform(0.1, 0.8)  # how much tiles differ in colour
    tone = np.clip(0.5 + variation * (t_val - 0.5), 0.0, 1.0)
    return Structure(
        height=height.astype(np.float32),
        tone=tone.astype(np.float32),
        mask=grout_mask,
        mask_name="grout",
        palette="brick" if brick and rng.random() < 0.6 else "any",
        palette_b="grout",
        metal_prob_b=0.0,
        variant="bricks" if brick else "tiles",
    )


def wood_structure(rng: np.random.Generator, size: int) -> Structure:
    """Wood grain: growth rings of a log cut by a plane, distorted by noise, optionally planks."""
    angle = rng.uniform(0.0, math.pi) if rng.random() < 0.3 else float(rng.choice([0.0, math.pi / 2]))
    a, b = rotated(size, angle)
    planks = int(rng.integers(2, 9)) if rng.random() < 0.5 else 0
    mask = None
    if planks:
        bb = (b + 0.5) * planks
        prow = np.floor(bb).astype(np.int32)
        length = rng.uniform(0.4, 1.5)
        joints = rng.random(planks + 2).astype(np.float32)
        along = (a + 0.5) / length + joints[prow % (planks + 2)]
        pcol = np.floor(along).astype(np.int32)
        gap = rng.uniform(0.001, 0.006)
        d = np.minimum(
            np.minimum(bb - prow, 1 - (bb - prow)) / planks,
            np.minimum(along - pcol, 1 - (along - pcol)) * length,
        )
        mask = np.clip((gap - d) * size + 0.5, 0.0, 1.0).astype(np.float32)
        table = rng.random((2, 29, 31), dtype=np.float32)
        pid = (prow % 29) * 31 + pcol % 31
        b0 = (np.take(table[0], pid) - 0.5) * 2.0
        phase = np.take(table[1], pid)
    else:
        b0 = rng.uniform(-1.0, 1.0)
        phase = 0.0
    z0 = rng.uniform(0.02, 0.8)
    tilt = rng.uniform(-0.5, 0.5)
    distort = fbm(rng, size, 3.0, 1.0, 12.0, stretch=6.0, angle=angle)
    r = np.sqrt((b - b0) ** 2 + (z0 + tilt * a) ** 2) + rng.uniform(0.005, 0.04) * distort
    freq = rng.uniform(8.0, 45.0)
    ph = r * freq + phase * 7.0
    ph = ph - np.floor(ph)
    sharp = rng.uniform(0.5, 0.85)
    late = smoothstep(sharp, 0.97, ph) * (1.0 - smoothstep(0.97, 1.0, ph))
    fibres = fbm(rng, size, 2.0, 4.0, size / 2, stretch=30.0, angle=angle)
    height = -0.6 * late + 0.25 * fibres
    if mask is not None:
        height = height * (1.0 - mask) - 2.0 * mask
    tone = np.clip(0.75 * late + 0.12 * fibres + 0.1, 0.0, 1.0)
    out = Structure(
        height=height.astype(np.float32),
        tone=tone.astype(np.float32),
        palette="wood" if rng.random() < 0.85 else "any",
        metal_prob=0.02,
        variant="planks" if planks else "wood",
    )
    if mask is not None:
        out = dataclasses.replace(out, mask=mask, mask_name="plank gaps", palette_b="dark", metal_prob_b=0.0)
    return out


def scratch_structure(rng: np.random.Generator, size: int) -> Structure:
    """A mildly noisy base covered with many scratches."""
    base = fbm(rng, size, rng.uniform(2.0, 3.5), 1.0, size / 4)
    count = int(rng.integers(40, 400))
    scratches = scratch_field(rng, size, count)
    return Structure(
        height=0.01 * base,
        tone=unit(base),
        scratches=scratches,
        mask=np.clip(scratches * 1.5, 0.0, 1.0),
        mask_name="scratches",
        slope_scale=0.3,  # the scratches, not the base, carry the relief
        metal_prob=0.5,
        variant="scratches",
    )


def pebble_structure(rng: np.random.Generator, size: int) -> Structure:
    """Pebbles / cobblestones: rounded Voronoi cells separated by mortar."""
    cells = int(rng.integers(3, 14))
    u, v = coords(size)
    warp = rng.uniform(0.0, 0.4)
    wu = fbm(rng, size, 3.0, 1.0, 2.0 * cells)
    wv = fbm(rng, size, 3.0, 1.0, 2.0 * cells)
    f1, f2, idx = worley(rng, (u + 0.5) * cells + warp * wu, (v + 0.5) * cells + warp * wv, cells,
                          rng.uniform(0.6, 1.0))
    border = 0.5 * (f2 - f1)  # approximate distance to the cell border, in cells
    gap = rng.uniform(0.01, 0.12)
    roundness = rng.uniform(0.1, 0.4)
    dome = np.clip((border - gap) / roundness, 0.0, 1.0)
    dome = np.sqrt(1.0 - (1.0 - dome) ** 2)
    table = rng.random((2, cells * cells), dtype=np.float32)
    hscale = 0.6 + 0.4 * np.take(table[0], idx)
    detail = fbm(rng, size, 2.5, 4.0, size / 3)
    height = dome * hscale / cells + 0.01 * detail * dome / cells
    mask = np.clip((gap - border) * size / cells + 0.5, 0.0, 1.0).astype(np.float32)
    tone = np.clip(0.5 + rng.uniform(0.2, 0.9) * (np.take(table[1], idx) - 0.5) + 0.1 * detail, 0, 1)
    return Structure(
        height=height.astype(np.float32),
        tone=tone.astype(np.float32),
        mask=mask,
        mask_name="mortar",
        palette="stone" if rng.random() < 0.6 else "any",
        palette_b="grout",
        metal_prob=0.05,
        metal_prob_b=0.0,
        variant="pebbles",
    )


def bump_structure(rng: np.random.Generator, size: int) -> Structure:
    """Bumps: random blobs (orange peel, bumps, dents), hammered dimples or a stud grid."""
    variant = str(rng.choice(["blobs", "hammered", "studs"]))
    if variant == "blobs":
        sigma = log_uniform(rng, 0.004, 0.04) * size
        count = int(rng.uniform(0.2, 1.2) * (size / sigma) ** 2)
        img = np.zeros((size, size), np.float32)
        sign = 1 if rng.random() < 0.7 else -1  # bumps or dents
        child = fork(rng)
        ri = child.integers(0, size, count)
        ci = child.integers(0, size, count)
        amp = child.uniform(0.5, 1.0, count).astype(np.float32) * sign
        np.add.at(img, (ri, ci), amp)
        h = cv2.GaussianBlur(img, (0, 0), sigma) * sigma
        tone = unit(h)
    elif variant == "hammered":
        cells = int(rng.integers(5, 30))
        u, v = coords(size)
        f1, _, _ = worley(rng, (u + 0.5) * cells, (v + 0.5) * cells, cells, rng.uniform(0.6, 1.0))
        h = f1 * f1 / cells
        tone = unit(h)
    else:
        cells = int(rng.integers(4, 20))
        u, v = coords(size)
        uu = (u + 0.5) * cells
        vv = (v + 0.5) * cells
        if rng.random() < 0.5:  # staggered rows
            uu = uu + 0.5 * (np.floor(vv) % 2)
        fu = uu - np.floor(uu) - 0.5
        fv = vv - np.floor(vv) - 0.5
        radius = rng.uniform(0.2, 0.45)
        d = np.sqrt(fu * fu + fv * fv) / radius
        h = np.sqrt(np.clip(1.0 - d * d, 0.0, 1.0)) / cells
        tone = (d < 1.0).astype(np.float32) * 0.6 + 0.2
    return Structure(height=h.astype(np.float32), tone=tone.astype(np.float32), variant=variant)


def woven_structure(rng: np.random.Generator, size: int) -> Structure:
    """Woven cloth: warp and weft threads passing over and under (plain, twill or basket)."""
    n = int(rng.integers(8, 48))
    angle = 0.0 if rng.random() < 0.7 else float(rng.choice([math.pi / 4, rng.uniform(0.0, math.pi)]))
    a, b = rotated(size, angle)
    a = (a + 0.5) * n
    b = (b + 0.5) * n
    ca = np.floor(a).astype(np.int32)
    cb = np.floor(b).astype(np.int32)
    fa = a - ca
    fb = b - cb
    variant = str(rng.choice(["plain", "twill", "basket"]))
    if variant == "plain":
        top = (ca + cb) % 2 == 0
    elif variant == "twill":
        period = int(rng.integers(3, 5))
        top = (ca - cb) % period < (period // 2)
    else:
        top = (ca // 2 + cb // 2) % 2 == 0
    width = rng.uniform(0.6, 0.95)
    cross_warp = np.sqrt(np.clip(1.0 - ((fa - 0.5) / (width / 2)) ** 2, 0.0, 1.0))
    cross_weft = np.sqrt(np.clip(1.0 - ((fb - 0.5) / (width / 2)) ** 2, 0.0, 1.0))
    # A thread arches up where it passes over the crossing thread.
    warp = cross_warp * (0.55 + 0.45 * np.sin(math.pi * fb))
    weft = cross_weft * (0.55 + 0.45 * np.sin(math.pi * fa))
    twist = rng.uniform(1.0, 4.0)  # yarn twist: fine diagonal ridges along each thread
    warp = warp * (0.9 + 0.1 * np.sin(2 * math.pi * (3 * fa + twist * fb)))
    weft = weft * (0.9 + 0.1 * np.sin(2 * math.pi * (3 * fb + twist * fa)))
    height = np.where(top, warp, weft) / n
    fuzz = fbm(rng, size, 2.0, 8.0, size / 2)
    height = height + 0.04 / n * fuzz
    tone = np.clip(np.where(top, cross_warp, cross_weft) * 0.6 + 0.2 + 0.1 * fuzz, 0.0, 1.0)
    return Structure(
        height=height.astype(np.float32),
        tone=tone.astype(np.float32),
        mask=(~top).astype(np.float32),
        mask_name="weft",
        palette="any",
        palette_b="any",
        metal_prob=0.03,
        metal_prob_b=0.1,
        rough_range=(0.4, ROUGHNESS_MAX),
        variant=variant,
    )


def leather_structure(rng: np.random.Generator, size: int) -> Structure:
    """Leather / skin: creases along the borders of distorted Voronoi cells, wrinkles, pores."""
    cells = int(rng.integers(8, 45))
    u, v = coords(size)
    warp = rng.uniform(0.2, 0.8)
    wu = fbm(rng, size, 3.0, 1.0, 1.5 * cells)
    wv = fbm(rng, size, 3.0, 1.0, 1.5 * cells)
    f1, f2, _ = worley(rng, (u + 0.5) * cells + warp * wu, (v + 0.5) * cells + warp * wv, cells)
    width = rng.uniform(0.04, 0.2)
    crease = np.exp(-(f2 - f1) / width)
    wrinkles = fbm(rng, size, 3.0, 1.0, 8.0)
    pores = fbm(rng, size, 1.0, size / 8, size / 2)
    height = (-crease + 0.25 * np.tanh(f1)) / cells + 0.01 * wrinkles + 0.05 / cells * pores
    tone = np.clip(0.7 - 0.5 * crease + 0.08 * wrinkles, 0.0, 1.0)
    return Structure(
        height=height.astype(np.float32),
        tone=tone.astype(np.float32),
        palette="leather" if rng.random() < 0.6 else "any",
        metal_prob=0.03,
        variant="leather",
    )


def flake_structure(rng: np.random.Generator, size: int) -> Structure:
    """Metallic flakes (car paint, glitter, mica): sparse small facets with random normals in a
    smooth or orange-peel base."""
    cells = max(8, int(size / rng.uniform(1.5, 6.0)))
    u, v = coords(size)
    f1, _, idx = worley(rng, (u + 0.5) * cells, (v + 0.5) * cells, cells)
    sigma = rng.uniform(0.15, 0.8)
    child = fork(rng)  # cells, hence the table sizes, follow the map size
    table = child.random((3, cells * cells), dtype=np.float32)
    tilts = child.normal(0.0, sigma, (2, cells * cells)).astype(np.float32)
    density = rng.uniform(0.1, 0.8)
    radius = rng.uniform(0.3, 0.6)
    present = (np.take(table[0], idx) < density) & (f1 < radius)
    mask = present.astype(np.float32)
    tilt = np.stack([np.take(tilts[0], idx), np.take(tilts[1], idx)]) * mask
    base = fbm(rng, size, 3.0, 2.0, 24.0)
    return Structure(
        height=0.002 * base,
        tone=unit(base),
        mask=mask,
        mask_name="flakes",
        mask_always=True,  # the flakes are the material's point
        slope_scale=0.3,  # a smooth (orange-peel) coat around the flakes
        tilt=tilt,
        metal_prob=0.15,
        metal_prob_b=1.0,
        variant="flakes",
    )


# Structure kinds and how often each is drawn.
STRUCTURES = {
    "noise": (noise_structure, 0.14),
    "brushed": (brushed_structure, 0.06),
    "tiles": (lambda rng, size: tile_structure(rng, size, brick=False), 0.1),
    "bricks": (lambda rng, size: tile_structure(rng, size, brick=True), 0.09),
    "wood": (wood_structure, 0.1),
    "scratches": (scratch_structure, 0.07),
    "pebbles": (pebble_structure, 0.08),
    "bumps": (bump_structure, 0.08),
    "woven": (woven_structure, 0.1),
    "leather": (leather_structure, 0.1),
    "flakes": (flake_structure, 0.08),
}
KINDS = tuple(STRUCTURES)
KIND_P = np.array([w for _, w in STRUCTURES.values()])
KIND_P = KIND_P / KIND_P.sum()


def draw_structure(rng: np.random.Generator, size: int) -> tuple[str, Structure]:
    kind = KINDS[int(rng.choice(len(KINDS), p=KIND_P))]
    return kind, STRUCTURES[kind][0](rng, size)
