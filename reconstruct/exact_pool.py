"""A pool of training materials with *exact* renders under a held pattern (``svbrdf-exact-pool``),
for ``svbrdf-train``'s ``exact_pool`` / ``exact_fraction``.

Why: the network trains on the online (LTC) renderer's images and meets photos, or the exact
renderer's images, at test. The two differ by about 2 % (relative RMSE, BENCHMARKS.md), mostly at
low spatial frequency and in a way that depends on the material (``benchmarks/bench_input_gap.py``
on the step-24000 model: random smooth gain fields of 3 % leave its maps unchanged; the
exact-over-LTC ratio, low-passed, costs it 0.015 of the 0.021 by which exact inputs score worse
than LTC ones). A network that sees some exact renders
in training learns the real renderer's response, not the approximation's. An exact render costs
5 to 80 s here, so they are made once, into a pool that training draws from.

Layout of a pool directory:

- ``capture.pt``: ``{"pattern": [3, Hp, Wp] float32, "setup": CaptureSetup.to_dict(), "size": N,
  "families": str, "supersample_max": int}``, written by the first :func:`extend_pool` and checked
  by every later one and by :func:`load_pool` (a pool made under another pattern, setup, size or
  generator mix is refused, never mixed);
- ``exact_<seed>.pt``: one material, ``{"seed": int, "maps": [10, N, N] float32, "image": [3, N, N]
  float32, "parts": [9, N, N] float32}``; the maps are stored, not regenerated, so that a later
  change of the generator can never pair an image with other maps. ``parts`` is the render taken
  apart in the albedos (``ltcrender.exact.render_exact_parts``: ``image = kd P_d + ks P_a + P_b``),
  the image of the same normals and roughness under any albedos, for ``exact_recolour``; the image
  is composed from it. Materials made before the parts existed lack them until
  :func:`add_parts` (``svbrdf-exact-pool --parts``) renders them.

Mixes (``exact_mix``): the exact render is a sum over the screen *per texel* (no shadows, no
interreflection), so a pixel's value depends on its own texel's maps and place alone. A material
made of two pool materials by a hard mask therefore has, exactly, the image made of their two
images by the same mask. :func:`pool_mixes` draws such masks (half-planes and thresholded smooth
fields), so that a pool of N materials yields new exact samples at every step: a network trained
on the same N exact renders hundreds of times otherwise learns them by heart
(``benchmarks/pool_memorization.py``).

Renders use the exact renderer's automatic supersampling clamped at :data:`SUPERSAMPLE_MAX`
(the midpoint rule's error falls as 1/SS^2: on training material 700000006, r_min = 0.05, SS = 2
was 0.24 % off the automatic SS = 5, a tenth of the LTC renderer's error, in 14 s against 77 s;
measured 2026-12-23 by hand, and ``tests/test_exact_pool.py`` holds the pool to 1e-3 of SS = 8 on
small cases), in the adaptive form (``ltcrender.exact.render_exact_adaptive``, from 2026-12-24):
the screen summed in blocks as coarse as each texel's lobe allows where they lie, within the
fixed rule's supersampling error and 13.8x faster (BENCHMARKS.md exact-adaptive); files made before carry no
``renderer`` key and the fixed rule's image. Seeds are training seeds
(``procedural.train_seed``); :data:`DEFAULT_SEED_START` keeps them apart from the benchmarks'
tuning materials.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ltcrender.exact import auto_supersample, compose_exact_parts, render_exact_adaptive
from ltcrender.geometry import CaptureSetup
from svbrdf_base.errors import InputError

from . import procedural
from .encoding import DIFFUSE, SPECULAR
from .procedural.layers import draw_palette, metal_f0
from .procedural.params import DIELECTRIC_F0_MAX, DIELECTRIC_F0_MIN, METAL_DIFFUSE_MAX

SUPERSAMPLE_MAX = 2
DEFAULT_SEED_START = 700_000_000  # training range; bench_refine's tuning materials start at 500_000_000
CAPTURE_FILE = "capture.pt"
MIX_CELLS = (2, 6)  # the smooth mask field's coarse grid, cells a side (inclusive range)
MIX_QUANTILE = (0.25, 0.75)  # the share of a mixed sample its partner takes, range
MIX_CENTRE = (0.25, 0.75)  # a half-plane's edge passes through a point of this central square
PATTERN_TOLERANCE = 1e-6  # a pool's pattern against a run's: the same logits through the same sigmoid
RECOLOUR_METAL_PROBABILITY = 0.5  # a recoloured sample becomes a metal with this probability
RECOLOUR_METAL_TONE = 0.1  # a recoloured metal's F0 varies by +- this share with the old tone
LUMINANCE = (0.2126, 0.7152, 0.0722)  # Rec. 709, linear RGB
# add_parts: the new image against the stored one, relative RMSE (the adaptive form is 2e-4 off the
# fixed rule; another pattern is off by far more)
PARTS_TOLERANCE = 5e-3
LAZY_CACHE = 64  # pool files a lazily loaded pool keeps read
POOL_RENDERER = "render_exact_adaptive"  # what made a pool file's image and parts (files without the key: render_exact)


class PoolField:
    """One field (``"maps"``, ``"image"``, ``"parts"``, or ``"has_parts"``) of a lazily loaded pool:
    indexed like the tensor :func:`load_pool` would stack (an int, a slice, a list or a tensor of
    indices), it reads the files it needs (the last :data:`LAZY_CACHE` read are kept). A pool of
    thousands of materials then costs memory for a batch's files only."""

    def __init__(self, files: list[Path], key: str, cache: dict):
        self.files, self.key, self._cache = files, key, cache

    def _entry(self, k: int) -> dict:
        path = self.files[k]
        entry = self._cache.pop(path, None)
        if entry is None:
            entry = torch.load(path, weights_only=True)
        self._cache[path] = entry  # most recent last
        while len(self._cache) > LAZY_CACHE:
            self._cache.pop(next(iter(self._cache)))
        return entry

    def _value(self, k: int) -> torch.Tensor:
        entry = self._entry(k)
        if self.key == "has_parts":
            return torch.tensor("parts" in entry)
        if self.key == "parts" and "parts" not in entry:
            return torch.zeros(9, *entry["maps"].shape[1:])
        return entry[self.key]

    def __len__(self) -> int:
        return len(self.files)

    @property
    def shape(self) -> tuple[int, ...]:
        return (len(self.files), *self._value(0).shape)

    def __getitem__(self, index) -> torch.Tensor:
        if isinstance(index, int):
            return self._value(index)
        if isinstance(index, slice):
            index = range(*index.indices(len(self.files)))
        index = index.tolist() if isinstance(index, torch.Tensor) else list(index)
        return torch.stack([self._value(int(k)) for k in index])


@dataclass
class ExactPool:
    """A loaded pool: ``maps [N, 10, S, S]``, ``images [N, 3, S, S]`` (float32) and their seeds, in
    increasing seed order; ``parts [N, 9, S, S]`` where ``has_parts [N]`` (zeros elsewhere), or
    ``None`` when no material has them. Loaded lazily (``load_pool(lazy=True)``), each is a
    :class:`PoolField` that reads its files when indexed."""

    seeds: list[int]
    maps: torch.Tensor | PoolField
    images: torch.Tensor | PoolField
    parts: torch.Tensor | PoolField | None = None
    has_parts: torch.Tensor | PoolField | None = None

    def __len__(self) -> int:
        return len(self.seeds)


def _capture(pattern: torch.Tensor, setup: CaptureSetup, size: int, families: str) -> dict:
    return {"pattern": pattern.detach().float().cpu().contiguous(), "setup": setup.to_dict(), "size": int(size),
            "families": str(families), "supersample_max": SUPERSAMPLE_MAX}


def _check_capture(directory: Path, want: dict) -> None:
    """InputError unless the pool's ``capture.pt`` is the capture ``want`` describes."""
    have = torch.load(directory / CAPTURE_FILE, weights_only=True)
    for key in ("setup", "size", "families"):
        if have[key] != want[key]:
            raise InputError(f"exact pool {directory}: made with {key} {have[key]!r}, not {want[key]!r}")
    if have["pattern"].shape != want["pattern"].shape or \
            float((have["pattern"] - want["pattern"]).abs().max()) > PATTERN_TOLERANCE:
        raise InputError(f"exact pool {directory}: made under another pattern (make a new pool for this one)")


def material_path(directory: Path, seed: int) -> Path:
    return Path(directory) / f"exact_{int(seed):010d}.pt"


def render_material(maps: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup,
                    parts: bool = False) -> torch.Tensor:
    """The exact render ``[1, 3, S, S]`` of ``maps [1, 10, S, S]`` (``parts``: taken apart in the
    albedos, ``[1, 9, S, S]`` as ``render_exact_parts``, the same samples), supersampling clamped at
    :data:`SUPERSAMPLE_MAX`, by the adaptive form (``ltcrender.exact.render_exact_adaptive``: rough
    texels sum the screen in blocks their lobe allows; BENCHMARKS.md exact-adaptive)."""
    ss = min(auto_supersample(maps, pattern.shape, setup), SUPERSAMPLE_MAX)
    return render_exact_adaptive(maps, pattern.detach().float(), setup, supersample=ss, parts=parts).float()


def render_material_parts(maps: torch.Tensor, pattern: torch.Tensor, setup: CaptureSetup) -> torch.Tensor:
    """:func:`render_material` with ``parts=True``."""
    return render_material(maps, pattern, setup, parts=True)


def compose(parts: torch.Tensor, maps: torch.Tensor) -> torch.Tensor:
    """The exact image ``[B, 3, S, S]`` of ``maps [B, 10, S, S]``'s albedos from ``parts
    [B, 9, S, S]`` rendered for its normals and roughness."""
    return compose_exact_parts(parts, maps[:, DIFFUSE], maps[:, SPECULAR])


def extend_pool(directory: str | Path, pattern: torch.Tensor, setup: CaptureSetup, seeds: Sequence[int],
                size: int, families: str, progress: Callable[[int, int, int, float], None] | None = None) -> int:
    """Add the materials of ``seeds`` that ``directory`` lacks (rendered in seed order, each file
    written whole, so an interrupted run resumes where it stopped); returns how many were made.
    ``progress(done, total, seed, seconds)`` after each."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    want = _capture(pattern, setup, size, families)
    if (directory / CAPTURE_FILE).exists():
        _check_capture(directory, want)
    else:
        _atomic_save(want, directory / CAPTURE_FILE)
    todo = [int(s) for s in seeds if not material_path(directory, s).exists()]
    for k, seed in enumerate(todo):
        procedural.train_seed(seed)  # a held-out seed is refused
        start = time.perf_counter()
        maps = procedural.generate(seed, size, families)[None].contiguous()
        parts = render_material_parts(maps, pattern, setup)
        _atomic_save({"seed": seed, "maps": maps[0], "image": compose(parts, maps)[0], "parts": parts[0],
                      "renderer": POOL_RENDERER}, material_path(directory, seed))
        if progress is not None:
            progress(k + 1, len(todo), seed, time.perf_counter() - start)
    return len(todo)


def add_parts(directory: str | Path, progress: Callable[[int, int, int, float], None] | None = None) -> int:
    """Render the parts of the pool's materials that lack them (made before the parts existed), under
    the pool's own capture, and the image from them (it replaces the stored one, made by the fixed
    rule, so that image and parts are one render); returns how many. The new image is checked
    against the stored one (:data:`PARTS_TOLERANCE`, relative RMSE: another pattern is refused).
    It rewrites the files in place: a training run reading the pool lazily while it works would see
    some images change (by 2e-4), so run it between runs."""
    directory = Path(directory)
    if not (directory / CAPTURE_FILE).exists():
        raise InputError(f"exact pool {directory}: not found (make it with svbrdf-exact-pool)")
    capture = torch.load(directory / CAPTURE_FILE, weights_only=True)
    setup = CaptureSetup.from_dict(capture["setup"])
    # mmap: which files lack parts is read from their keys, not their tensors (each is loaded whole once, below)
    todo = [f for f in sorted(directory.glob("exact_*.pt"))
            if "parts" not in torch.load(f, weights_only=True, mmap=True)]
    for k, path in enumerate(todo):
        start = time.perf_counter()
        entry = torch.load(path, weights_only=True)
        maps = entry["maps"][None]
        parts = render_material_parts(maps, capture["pattern"], setup)
        image = compose(parts, maps)[0]
        scale = float(entry["image"].pow(2).mean().sqrt()) or 1.0
        if float((image - entry["image"]).pow(2).mean().sqrt()) > PARTS_TOLERANCE * scale:
            raise InputError(f"exact pool {path}: its parts do not compose to its image (made under another "
                             "pattern)")
        _atomic_save({**entry, "image": image, "parts": parts[0], "renderer": POOL_RENDERER}, path.resolve())
        if progress is not None:
            progress(k + 1, len(todo), int(entry["seed"]), time.perf_counter() - start)
    return len(todo)


def _atomic_save(obj: dict, path: Path) -> None:
    tmp = path.with_name(path.name + f".tmp-{os.getpid()}")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def load_pool(directory: str | Path, pattern: torch.Tensor, setup: CaptureSetup, size: int,
              families: str, with_parts: bool = True, lazy: bool = False) -> ExactPool:
    """Every material of the pool at ``directory``, checked against the run's capture (InputError
    for a missing or empty pool, or one made under another pattern, setup, size or mix); the
    albedo parts only ``with_parts`` (they take three times the images' memory). ``lazy``: the
    files are listed, and read when indexed (:class:`PoolField`); the seeds come from the names."""
    directory = Path(directory)
    if not (directory / CAPTURE_FILE).exists():
        raise InputError(f"exact pool {directory}: not found (make it with svbrdf-exact-pool)")
    _check_capture(directory, _capture(pattern, setup, size, families))
    files = sorted(directory.glob("exact_*.pt"))
    if not files:
        raise InputError(f"exact pool {directory}: holds no materials yet")
    if lazy:
        cache: dict = {}
        fields = {key: PoolField(files, key, cache) for key in ("maps", "image", "parts", "has_parts")}
        return ExactPool([int(f.stem.split("_")[1]) for f in files], fields["maps"], fields["image"],
                         fields["parts"] if with_parts else None, fields["has_parts"] if with_parts else None)
    entries = [torch.load(f, weights_only=True) for f in files]
    pool = ExactPool([int(e["seed"]) for e in entries], torch.stack([e["maps"] for e in entries]),
                     torch.stack([e["image"] for e in entries]))
    has_parts = torch.tensor(["parts" in e for e in entries])
    if with_parts and has_parts.any():
        empty = torch.zeros(9, size, size)
        pool.parts = torch.stack([e.get("parts", empty) for e in entries])
        pool.has_parts = has_parts
    return pool


def load_pool_as_made(directory: str | Path) -> tuple[ExactPool, torch.Tensor, CaptureSetup]:
    """Every material of the pool at ``directory`` with the pattern ``[3, Hp, Wp]`` and setup it was
    rendered under (its ``capture.pt``), for work on the pool itself (``svbrdf-fit-gap``)."""
    path = Path(directory) / CAPTURE_FILE
    if not path.exists():
        raise InputError(f"exact pool {directory}: not found (make it with svbrdf-exact-pool)")
    capture = torch.load(path, weights_only=True)
    setup = CaptureSetup.from_dict(capture["setup"])
    return (load_pool(directory, capture["pattern"], setup, capture["size"], capture["families"]),
            capture["pattern"], setup)


def pool_indices(seed: int, step: int, rank: int, batch: int, fraction: float, pool_size: int) -> torch.Tensor:
    """Which pool materials replace a batch's first samples at ``step``: ``round(fraction * batch)``
    indices into the pool, a pure function of (seed, step, rank, the pool's size)."""
    count = round(fraction * batch)
    g = torch.Generator().manual_seed(hash((seed, step, rank, 13)) & 0x7FFFFFFF)
    return torch.randint(pool_size, (count,), generator=g)


def mix_mask(generator: torch.Generator, size: int) -> torch.Tensor:
    """A ``[size, size]`` bool mask with both values present: a half-plane whose edge passes through
    the central square (:data:`MIX_CENTRE`) at a random angle, or a smooth random field (a
    :data:`MIX_CELLS` grid, bilinear) above its random quantile (:data:`MIX_QUANTILE`); half each."""
    g = generator
    centre = (torch.arange(size, dtype=torch.float32) + 0.5) / size
    y, x = centre[:, None], centre[None, :]
    half_plane = bool(torch.rand((), generator=g) < 0.5)
    angle = float(torch.rand((), generator=g)) * 2 * torch.pi
    lo, hi = MIX_CENTRE
    px, py = (lo + (hi - lo) * torch.rand(2, generator=g)).tolist()
    cells = int(torch.randint(MIX_CELLS[0], MIX_CELLS[1] + 1, (), generator=g))
    coarse = torch.randn(1, 1, cells, cells, generator=g)
    q = MIX_QUANTILE[0] + (MIX_QUANTILE[1] - MIX_QUANTILE[0]) * float(torch.rand((), generator=g))
    if half_plane:
        return (x - px) * math.cos(angle) + (y - py) * math.sin(angle) > 0
    field = torch.nn.functional.interpolate(coarse, size=(size, size), mode="bilinear", align_corners=False)[0, 0]
    return field > torch.quantile(field, q)


def pool_mixes(seed: int, step: int, rank: int, pooled: torch.Tensor, pool_size: int, size: int,
               probability: float) -> tuple[torch.Tensor, torch.Tensor]:
    """``(partners [n] long, masks [n, 1, size, size] bool)`` for the ``n`` pool materials
    ``pooled`` of ``step``'s batch: each is mixed with probability ``probability``, with a random
    partner of the pool where its mask is set (:func:`mix_mask`); an unmixed one has itself as
    partner and an empty mask. A pure function of (seed, step, rank, the pool's size)."""
    n = len(pooled)
    g = torch.Generator().manual_seed(hash((seed, step, rank, 17)) & 0x7FFFFFFF)
    mixed = torch.rand(n, generator=g) < probability
    partners = torch.where(mixed, torch.randint(pool_size, (n,), generator=g), pooled)
    masks = torch.zeros(n, 1, size, size, dtype=torch.bool)
    for k in range(n):
        mask = mix_mask(g, size)  # drawn for every sample, so that one sample's draw never shifts another's
        if mixed[k]:
            masks[k, 0] = mask
    return partners, masks


def mixed_samples(pool: ExactPool, pooled: torch.Tensor, partners: torch.Tensor,
                  masks: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(maps [n, 10, S, S], images [n, 3, S, S])``: the pool materials ``pooled`` with their
    partners' maps and exact images where ``masks`` is set (module docstring: still exact)."""
    return (torch.where(masks, pool.maps[partners], pool.maps[pooled]),
            torch.where(masks, pool.images[partners], pool.images[pooled]))


def mixed_parts(pool: ExactPool, pooled: torch.Tensor, partners: torch.Tensor,
                masks: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(parts [n, 9, S, S], has [n] bool)`` of :func:`mixed_samples`' materials: the parts are
    per texel as the render is, so they mix by the same masks; a sample has parts where every
    material it takes texels from has them."""
    if pool.parts is None:
        return torch.zeros(len(pooled), 9, *pool.maps.shape[2:]), torch.zeros(len(pooled), dtype=torch.bool)
    mixed = masks.flatten(1).any(1)
    has = pool.has_parts[pooled] & (pool.has_parts[partners] | ~mixed)
    return torch.where(masks, pool.parts[partners], pool.parts[pooled]), has


def recoloured_albedos(rng: np.random.Generator, maps: torch.Tensor) -> torch.Tensor:
    """``maps [10, S, S]`` with new albedos over its normals and roughness: a metal with probability
    :data:`RECOLOUR_METAL_PROBABILITY` (a metal's F0 from the generator's presets, varied by the
    material's own tone, a dark diffuse), else a dielectric (a palette colour pair blended by the
    tone, a grey F0 in the generator's dielectric range). The tone is the old diffuse albedo's
    luminance scaled to [0, 1], so the new colours keep the old structure's edges."""
    lum = (maps[DIFFUSE] * torch.tensor(LUMINANCE)[:, None, None]).sum(0)
    span = float(lum.max() - lum.min())
    tone = (lum - lum.min()) / span if span > 1e-6 else torch.full_like(lum, 0.5)
    out = maps.clone()
    if rng.random() < RECOLOUR_METAL_PROBABILITY:
        f0 = torch.from_numpy(np.asarray(metal_f0(rng), np.float32))
        out[SPECULAR] = f0[:, None, None] * (1 - RECOLOUR_METAL_TONE + 2 * RECOLOUR_METAL_TONE * tone)[None]
        dark = rng.uniform(0.0, METAL_DIFFUSE_MAX) * rng.uniform(0.5, 1.0, 3)
        out[DIFFUSE] = torch.from_numpy(dark.astype(np.float32))[:, None, None].expand_as(out[DIFFUSE])
    else:
        c0, c1 = (torch.from_numpy(np.asarray(c, np.float32)) for c in draw_palette(rng, "any"))
        out[DIFFUSE] = c0[:, None, None] + (c1 - c0)[:, None, None] * tone[None]
        out[SPECULAR] = float(rng.uniform(DIELECTRIC_F0_MIN, DIELECTRIC_F0_MAX))
    out[DIFFUSE], out[SPECULAR] = out[DIFFUSE].clamp(0, 1), out[SPECULAR].clamp(0, 1)
    return out


def recolour(seed: int, step: int, rank: int, maps: torch.Tensor, parts: torch.Tensor, has: torch.Tensor,
             probability: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(maps, images, recoloured [n] bool)``: each sample with parts (``has``) gets, with
    probability ``probability``, :func:`recoloured_albedos` and their exact image composed from its
    parts; the others keep their maps and get their images from the parts where they have them
    (the caller keeps its images elsewhere). A pure function of (seed, step, rank)."""
    g = torch.Generator().manual_seed(hash((seed, step, rank, 19)) & 0x7FFFFFFF)
    picked = (torch.rand(len(maps), generator=g) < probability) & has
    out = maps.clone()
    for k in range(len(maps)):
        if picked[k]:
            out[k] = recoloured_albedos(np.random.default_rng((seed, step, rank, 19, k)), maps[k])
    return out, compose(parts, out), picked
