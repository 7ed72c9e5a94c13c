"""docs/conventions.md against the code: the files and names it cites exist, and the numbers it
states are the code's constants, so that the page cannot drift from what the code does."""

from __future__ import annotations

import importlib
import math
import re
from fractions import Fraction
from pathlib import Path

import pytest

from ltcrender import exact, ltc

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "conventions.md"
TEXT = DOC.read_text(encoding="utf-8")
# Inline code, whole: `kernels/brdf.h`, `tests/test_geometry.py`, `ltcrender.geometry.CaptureSetup`.
CODE = re.findall(r"`([^`\n]+)`", TEXT)
PATH = re.compile(r"[A-Za-z_][\w.-]*(?:/[\w.-]+)*/[\w-]+\.[A-Za-z]+")  # folder/.../name.ext
DOTTED = re.compile(r"(?:ltcrender|reconstruct|cli)(?:\.[A-Za-z_]\w*)+")


def _number(text: str) -> float:
    return float(Fraction(text.strip()))


def _table_rows() -> list[tuple[str, str, str, str]]:
    """(what, value, constant, file) of the table of numbers at the end of the page."""
    rows = []
    for line in TEXT.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[2].startswith("`") and cells[3].startswith("`"):
            rows.append((cells[0], cells[1], cells[2].strip("`"), cells[3].strip("`")))
    return rows


def _code_value(name: str, file: str):
    """The constant ``name`` as the file named defines it: a module attribute for ``.py``, the
    ``#define`` (its number, without the ``(real)`` cast) for a kernel source."""
    if file.endswith(".py"):
        return getattr(importlib.import_module(file[:-3].replace("/", ".")), name)
    match = re.search(rf"^#define {name}\s+(.+)$", (ROOT / file).read_text(), re.M)
    assert match, f"{file} has no #define {name}"
    number = re.fullmatch(r"\(*(?:\(real\))?([-+0-9.eE]+)f?\)*", match.group(1).split("/*")[0].strip())
    assert number, f"{file}: {name} is not a plain number ({match.group(1)})"
    return float(number.group(1))


def test_every_cited_path_exists():
    paths = [c for c in CODE if PATH.fullmatch(c.split("::")[0])]
    assert len(paths) > 30  # the page cites its files; a broken pattern would find none
    missing = [p for p in paths if not (ROOT / p.split("::")[0]).exists()]
    assert not missing, f"docs/conventions.md cites files that do not exist: {missing}"


def test_every_cited_test_exists():
    """Tests named in the prose (``test_...``) are defined in the test files the page cites."""
    names = {c for c in CODE if re.fullmatch(r"test_\w+", c) and not c.startswith("test_docs")}
    sources = "".join((ROOT / p).read_text() for p in set(CODE) if re.fullmatch(r"tests/test_\w+\.py", p))
    assert names
    missing = [n for n in sorted(names) if f"def {n}(" not in sources]
    assert not missing, f"docs/conventions.md names tests that do not exist: {missing}"


def test_every_cited_python_name_resolves():
    names = sorted({c for c in CODE if DOTTED.fullmatch(c)})
    assert "ltcrender.geometry.CaptureSetup" in names
    for name in names:
        parts = name.split(".")
        for i in range(len(parts), 0, -1):  # the longest importable prefix, then attributes
            try:
                obj = importlib.import_module(".".join(parts[:i]))
            except ModuleNotFoundError:
                continue
            for attr in parts[i:]:
                assert hasattr(obj, attr), f"docs/conventions.md: {name}: no {attr!r}"
                obj = getattr(obj, attr)
            break
        else:
            pytest.fail(f"docs/conventions.md: {name} does not import")


def test_sections_keep_the_contracts_numbering():
    headings = re.findall(r"^## (\d+)\. ", TEXT, re.M)
    assert headings == [str(n) for n in range(1, 8)]


def test_table_of_numbers_matches_the_code():
    rows = _table_rows()
    constants = {name for _, _, name, _ in rows}
    required = {"ALPHA_MIN", "DELTA_A", "DELTA_B", "BIAS_MAX", "LOD_SCALE", "LOD_SCALE_ROUGH", "LOD_SCALE_DIFFUSE"}
    assert required <= constants, f"the table lacks {required - constants}"
    for what, value, name, file in rows:
        code = _code_value(name, file)
        stated = [_number(v) for v in value.split(",")]
        actual = list(code) if isinstance(code, (tuple, list)) else [code]
        assert len(stated) == len(actual) and all(math.isclose(s, float(a), rel_tol=1e-12)
                                                  for s, a in zip(stated, actual, strict=True)), \
            f"docs/conventions.md says {what} ({name}, {file}) is {value}; the code has {code}"


def _stated(pattern: str, count: int = 1) -> list[float]:
    match = re.search(pattern, TEXT)
    assert match, f"docs/conventions.md no longer states {pattern!r}"
    return [_number(g) for g in match.groups()[:count]]


NUM = r"(-?[0-9.]+(?:e-?[0-9]+)?)"


def test_prose_numbers_match_the_code():
    """The numbers written into the sentences, not only into the table."""
    assert _stated(rf"`alpha = max\(r\^2, {NUM}\)`") == [exact.ALPHA_MIN]
    assert _stated(rf"`alpha = max\(r_min\^2, {NUM}\)`") == [exact.ALPHA_MIN]
    assert _stated(rf"`a = {NUM}` and `b = {NUM}`", 2) == [ltc.DELTA_A, ltc.DELTA_B]
    assert _stated(rf"`b_max = {NUM}`") == [ltc.BIAS_MAX]
    assert _stated(rf"from `{NUM}` at `r = 0` to\s+`{NUM}` at `r = 1`", 2) == [ltc.LOD_SCALE, ltc.LOD_SCALE_ROUGH]
    assert _stated(rf"diffuse fetch has `k = {NUM}`") == [ltc.LOD_SCALE_DIFFUSE]
    assert _stated(rf"clamped to `\[1, {NUM}\]`") == [exact.AUTO_SUPERSAMPLE_MAX]
    # and the options' defaults are those constants
    opts = ltc.LTCOptions()
    assert (opts.delta_a, opts.delta_b, opts.bias_max) == (ltc.DELTA_A, ltc.DELTA_B, ltc.BIAS_MAX)
    assert (opts.lod_scale, opts.lod_scale_rough, opts.lod_scale_diffuse) == (
        ltc.LOD_SCALE, ltc.LOD_SCALE_ROUGH, ltc.LOD_SCALE_DIFFUSE)


def test_readme_and_help_point_at_the_page():
    """A user's clone has docs/conventions.md, not the contracts' ../shared/CONVENTIONS.md."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "docs/conventions.md" in readme
    texts = {"README.md": readme, **{str(p.relative_to(ROOT)): p.read_text() for p in (ROOT / "cli").glob("*.py")}}
    stale = [name for name, text in texts.items() if "CONVENTIONS.md" in text or "shared/" in text]
    assert not stale, f"these still point at ../shared/CONVENTIONS.md: {stale}"
