"""Training and held-out seeds: the two ranges never meet."""

from __future__ import annotations

# --- seeds -----------------------------------------------------------------------------------
TRAIN_SEED_LIMIT = 1_000_000_000  # training seeds are [0, TRAIN_SEED_LIMIT)
TEST_SEED_START = 1_000_000_000  # held-out test seeds are [TEST_SEED_START, ...)
TEST_SEED_COUNT_MAX = 1_000_000


def train_seed(index: int) -> int:
    """The seed of training material ``index`` (identity on ``[0, TRAIN_SEED_LIMIT)``)."""
    index = int(index)
    if not 0 <= index < TRAIN_SEED_LIMIT:
        raise ValueError(f"train index {index} outside [0, {TRAIN_SEED_LIMIT})")
    return index


def test_seeds(count: int) -> list[int]:
    """The fixed held-out test seeds: ``TEST_SEED_START, TEST_SEED_START + 1, ...``.

    No ``train_seed`` index ever maps into this range, so test materials are never trained on.
    """
    count = int(count)
    if not 0 <= count <= TEST_SEED_COUNT_MAX:
        raise ValueError(f"test seed count {count} outside [0, {TEST_SEED_COUNT_MAX}]")
    return [TEST_SEED_START + k for k in range(count)]


def is_test_seed(seed: int) -> bool:
    """Whether ``seed`` belongs to the held-out test range."""
    return TEST_SEED_START <= int(seed) < TEST_SEED_START + TEST_SEED_COUNT_MAX
