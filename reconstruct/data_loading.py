"""The training batches: the materials of each step, made in the training process or in
``torch.utils.data`` worker processes.

A step's batch is :func:`batch_materials` of (data, size, seed, step, batch, rank, world, families):
a pure function, so it is the same whichever process makes it and however many do, and a resumed
run draws the batches of the uninterrupted one. :class:`StepBatches` is that function as a
map-style ``Dataset`` (item ``i`` is the batch of step ``i``), and :class:`BatchLoader` reads it
through a ``DataLoader`` with ``workers`` processes from the step asked for on: the next
``PREFETCH_FACTOR`` batches per worker are made while the current step trains. Asked for a step
that is not the next one (the first step, a resume, a benchmark's look at step 0), it starts again
from there on the same workers (``persistent_workers``).

The workers are spawned, not forked (a fork would copy the training process's OpenCL and OpenMP
state), run one torch thread each (the training process keeps the cores' threads) and, when the
training device is CUDA, hand over pinned batches (``pin_memory``), which the staging copies to
the device without another copy.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.utils.data

from . import procedural

PREFETCH_FACTOR = 2  # batches queued per worker (torch's default; the prefetcher it replaces kept 2 too)


def batch_seeds(step: int, batch: int, rank: int = 0, world: int = 1) -> list[int]:
    """The material seeds of rank ``rank``'s share of the global batch of ``step``."""
    per_rank = batch // world
    first = (step * batch + rank * per_rank) % procedural.TRAIN_SEED_LIMIT
    return [procedural.train_seed((first + k) % procedural.TRAIN_SEED_LIMIT) for k in range(per_rank)]


class _StripSource:
    """Training materials from a Deschaintre-layout folder, indexed like procedural seeds."""

    def __init__(self, dataset) -> None:
        self.dataset = dataset

    def materials(self, seeds: list[int]) -> torch.Tensor:
        return torch.stack([self.dataset[s % len(self.dataset)][1] for s in seeds])


_STRIP_SOURCES: dict[tuple, _StripSource] = {}


def batch_materials(data: str, size: int, seed: int, step: int, batch: int, rank: int = 0,
                    world: int = 1, families: str = "v1") -> torch.Tensor:
    """The training materials ``[batch / world, 10, size, size]`` of ``step`` on ``rank``: procedural
    (``data == "procedural"``) or from a folder of Deschaintre et al. strips. A pure function of its
    arguments, so a worker process makes the very batch the training process would."""
    seeds = batch_seeds(step, batch, rank, world)
    if data == "procedural":
        return procedural.generate_batch(seeds, size, families)
    key = (data, size, seed)
    if key not in _STRIP_SOURCES:  # indexing the folder once per process
        from .deschaintre import DeschaintreDataset

        _STRIP_SOURCES[key] = _StripSource(DeschaintreDataset(data, crop=size, train=True, seed=seed))
    return _STRIP_SOURCES[key].materials(seeds)


@dataclass(frozen=True)
class BatchSpec:
    """Everything a step's batch depends on but the step."""

    data: str
    size: int
    seed: int
    batch: int  # global batch
    rank: int = 0
    world: int = 1
    families: str = "v1"

    def materials(self, step: int) -> torch.Tensor:
        return batch_materials(self.data, self.size, self.seed, step, self.batch, self.rank, self.world,
                               self.families)


class StepBatches(torch.utils.data.Dataset):
    """Map-style dataset of a run's batches: item ``i`` is the batch of step ``i``, ``0 <= i < steps``."""

    def __init__(self, spec: BatchSpec, steps: int) -> None:
        self.spec = spec
        self.steps = steps

    def __len__(self) -> int:
        return self.steps

    def __getitem__(self, step: int) -> torch.Tensor:
        if not 0 <= step < self.steps:
            raise IndexError(f"step {step} outside [0, {self.steps})")
        return self.spec.materials(step)


class _StepsFrom(torch.utils.data.Sampler[int]):
    """The steps ``start, start + 1, ..., steps - 1``; ``start`` is set before each pass, and
    ``stopped`` ends a pass early (no step is handed out after it is set)."""

    def __init__(self, steps: int) -> None:
        self.start = 0
        self.steps = steps
        self.stopped = False

    def __iter__(self):
        step = self.start
        while step < self.steps and not self.stopped:
            yield step
            step += 1

    def __len__(self) -> int:
        return self.steps - self.start


def _init_worker(worker_id: int) -> None:
    torch.set_num_threads(1)  # the training process keeps the cores' threads


class BatchLoader:
    """The batches of ``spec`` for steps ``0 .. steps - 1`` from ``workers`` spawned
    ``torch.utils.data`` worker processes (module docstring); ``get(step)`` returns
    ``spec.materials(step)``. A step outside the run's range is made in this process."""

    def __init__(self, spec: BatchSpec, steps: int, workers: int, pin_memory: bool = False,
                 prefetch_factor: int = PREFETCH_FACTOR) -> None:
        if workers < 1:
            raise ValueError(f"a BatchLoader needs at least one worker, got {workers}")
        self.dataset = StepBatches(spec, steps)
        self.sampler = _StepsFrom(steps)
        # Its own generator: the loader draws its base seed from it, not from torch's global
        # generator, whose stream the training's initial weights come from.
        self.loader = torch.utils.data.DataLoader(
            self.dataset, batch_size=None, sampler=self.sampler, num_workers=workers,
            prefetch_factor=prefetch_factor, persistent_workers=True, multiprocessing_context="spawn",
            pin_memory=pin_memory, worker_init_fn=_init_worker, generator=torch.Generator().manual_seed(0))
        self.iterator = None
        self.next_step: int | None = None

    def get(self, step: int) -> torch.Tensor:
        if not 0 <= step < self.dataset.steps:
            return self.dataset.spec.materials(step)
        if self.iterator is None or step != self.next_step:
            self.sampler.start, self.sampler.stopped = step, False
            self.iterator = iter(self.loader)  # persistent workers: the same processes, restarted at step
        batch = next(self.iterator)
        self.next_step = step + 1
        return batch

    def close(self) -> None:
        """Stop the worker processes (DataLoader has no public close; its iterator's shutdown is
        what its finaliser runs). The batches already queued are made first: a worker shut down
        while it makes one aborts ("terminate called without an active exception", torch 2.13), and
        the loader raises that as an error."""
        iterator = self.loader._iterator
        if iterator is not None:
            self.sampler.stopped = True
            try:
                for _ in iterator:
                    pass
            except RuntimeError:
                pass  # a worker already gone (a Ctrl-C reaches the workers too): shut down the rest
            iterator._shutdown_workers()
        self.loader._iterator = None
        self.iterator = None
        self.next_step = None


__all__ = ["BatchLoader", "BatchSpec", "StepBatches", "batch_materials", "batch_seeds", "PREFETCH_FACTOR"]
