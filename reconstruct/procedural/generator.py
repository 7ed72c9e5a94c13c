"""The generator's entry points: a family mix, the family of a seed, the material of a seed, batches
and the training dataset."""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence

import numpy as np
import torch

from .families import FAMILY_BUILDERS, classic_material, pick
from .params import DEFAULT_FAMILIES, FAMILIES, FAMILY_MIXES, FAMILY_STREAM
from .seeds import TRAIN_SEED_LIMIT, train_seed


def family_mix(families: str | Mapping[str, float]) -> dict[str, float]:
    """The proportions of each family in ``FAMILIES`` order (summing to 1) for a named generator
    version (``"v1"``, ``"v2"``, see ``FAMILY_MIXES``) or a mapping of family names to weights."""
    if isinstance(families, str):
        if families not in FAMILY_MIXES:
            raise ValueError(f"families {families!r}: expected one of {sorted(FAMILY_MIXES)} or a mapping")
        families = FAMILY_MIXES[families]
    unknown = set(families) - set(FAMILIES)
    if unknown:
        raise ValueError(f"families: unknown {sorted(unknown)}; expected some of {list(FAMILIES)}")
    weights = [float(families.get(name, 0.0)) for name in FAMILIES]
    if not all(math.isfinite(w) and w >= 0.0 for w in weights) or sum(weights) <= 0.0:
        raise ValueError(f"families: weights must be finite, non-negative and not all zero, got {dict(families)}")
    total = sum(weights)
    return {name: w / total for name, w in zip(FAMILIES, weights, strict=True)}


def draw_family(seed: int, families: str | Mapping[str, float] = DEFAULT_FAMILIES) -> str:
    """The family of material ``seed`` under ``families``, without generating it.

    Drawn from its own stream (``[seed, FAMILY_STREAM]``) so that a ``classic`` draw is the v1
    material of the same seed, bitwise, whichever mix picked it.
    """
    mix = family_mix(families)
    if mix["classic"] == 1.0:
        return "classic"
    return pick(np.random.default_rng([int(seed), FAMILY_STREAM]), mix)


def generate_with_fields(seed: int, size: int, families: str | Mapping[str, float]) -> tuple[torch.Tensor, dict, dict]:
    """The material, its description and (new families) the fields behind it, for the tests."""
    seed = int(seed)
    size = int(size)
    if size < 8:
        raise ValueError(f"size {size} too small (at least 8)")
    if seed < 0:
        raise ValueError(f"seed {seed} is negative")
    family = draw_family(seed, families)
    if family == "classic":
        return (*classic_material(seed, size), {})
    rng = np.random.default_rng([seed, FAMILY_STREAM])
    pick(rng, family_mix(families))  # the family draw, repeated to continue the same stream
    return FAMILY_BUILDERS[family](rng, size, seed)


def generate_with_info(
    seed: int, size: int, families: str | Mapping[str, float] = DEFAULT_FAMILIES
) -> tuple[torch.Tensor, dict]:
    """:func:`generate` and a dict describing what was drawn (family, structure kind, variant,
    mixture, layers, bump slope), for tests, per-family statistics and debugging. The dict depends
    on the seed and ``families`` only, not on the size."""
    out, info, _ = generate_with_fields(seed, size, families)
    return out, info


def generate(seed: int, size: int, families: str | Mapping[str, float] = DEFAULT_FAMILIES) -> torch.Tensor:
    """The procedural material of ``seed`` as a ``[10, size, size]`` float32 SVBRDF tensor.

    Deterministic: the same ``(seed, size, families)`` gives bitwise the same tensor. ``families``
    is a generator version (``"v1"``, the default: the classic families; ``"v2"``: widened) or a
    mapping of ``FAMILIES`` to weights. Training uses ``train_seed(i)``, evaluation ``test_seeds(n)``.
    """
    return generate_with_fields(seed, size, families)[0]


def generate_batch(
    seeds: Sequence[int], size: int, families: str | Mapping[str, float] = DEFAULT_FAMILIES
) -> torch.Tensor:
    """``[B, 10, size, size]``: :func:`generate` for each seed."""
    seeds = list(seeds)
    if not seeds:
        return torch.empty((0, 10, int(size), int(size)), dtype=torch.float32)
    return torch.stack([generate(s, size, families) for s in seeds])


class ProceduralDataset(torch.utils.data.IterableDataset):
    """Training materials ``generate(train_seed(seed_offset + i), size, families)`` for
    ``i = 0, 1, ...``.

    ``length=None`` iterates forever. Indexing (``dataset[i]``) gives the same material as
    iteration, so a material depends only on its index. With several DataLoader workers the
    indices are split between them (worker ``w`` of ``W`` takes ``w, w + W, ...``), so each
    material appears once per pass.
    """

    def __init__(
        self,
        size: int,
        length: int | None = None,
        seed_offset: int = 0,
        families: str | Mapping[str, float] = DEFAULT_FAMILIES,
    ) -> None:
        super().__init__()
        if length is not None and length < 0:
            raise ValueError(f"length {length} is negative")
        if not 0 <= seed_offset < TRAIN_SEED_LIMIT:
            raise ValueError(f"seed_offset {seed_offset} outside [0, {TRAIN_SEED_LIMIT})")
        family_mix(families)  # refuse a bad mix here, not in a worker
        self.size = int(size)
        self.length = None if length is None else int(length)
        self.seed_offset = int(seed_offset)
        self.families = families

    def __len__(self) -> int:
        if self.length is None:
            raise TypeError("ProceduralDataset(length=None) is infinite and has no len()")
        return self.length

    def __getitem__(self, index: int) -> torch.Tensor:
        if self.length is not None and not 0 <= index < self.length:
            raise IndexError(f"index {index} outside [0, {self.length})")
        return generate(train_seed(self.seed_offset + int(index)), self.size, self.families)

    def __iter__(self) -> Iterator[torch.Tensor]:
        info = torch.utils.data.get_worker_info()
        index, step = (0, 1) if info is None else (info.id, info.num_workers)
        while self.length is None or index < self.length:
            yield self[index]
            index += step
