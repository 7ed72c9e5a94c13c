"""LTC table files and lookup (ltcrender/tables.py).

Round trips through .exr and .npz are bit-exact and keep the metadata; ``lookup`` returns the
stored values at the grid corners, reproduces bilinear data exactly, matches a hand-computed
bilinear interpolation inside a cell and clamps outside [0, 1]; every kind of bad file (another
BRDF or masking, a missing channel, NaN, wrong sizes, bad metadata, a truncated or random file)
raises InputError naming the file.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from ltcrender import tables
from ltcrender.tables import CHANNELS, LTCTable
from svbrdf_base.errors import InputError


def random_table(n=5, seed=0, masking="height-correlated", metadata=None) -> LTCTable:
    rng = np.random.default_rng(seed)
    m = np.zeros((n, n, 3, 3), np.float32)
    m[..., 0, 0], m[..., 0, 2] = rng.uniform(0.1, 2, (n, n)), rng.uniform(-1, 1, (n, n))
    m[..., 2, 0], m[..., 2, 2] = rng.uniform(-1, 1, (n, n)), rng.uniform(0.1, 2, (n, n))
    m[..., 1, 1] = 1
    norm = rng.uniform(0.2, 1, (n, n)).astype(np.float32)
    fresnel = (norm * rng.uniform(0, 1, (n, n))).astype(np.float32)
    fit_error = rng.uniform(0, 0.5, (n, n)).astype(np.float32)
    return LTCTable(m, norm, fresnel, fit_error, masking, dict(metadata or {}))


def entries(table):
    return [table.m_inv, table.norm, table.fresnel, table.fit_error]


def assert_no_temporaries(folder):
    assert not [p for p in os.listdir(folder) if ".tmp" in p]


# ------------------------------------------------------------------ round trips
@pytest.mark.parametrize("suffix", [".exr", ".npz"])
@pytest.mark.parametrize("masking", tables.MASKINGS)
def test_round_trip_is_bit_exact(tmp_path, suffix, masking):
    table = random_table(n=7, seed=1, masking=masking, metadata={"ltc_command": "ltc-fit --size 7", "note": "x y"})
    path = tmp_path / f"table{suffix}"
    table.save(path)
    back = LTCTable.load(path)
    for a, b in zip(entries(table), entries(back), strict=True):
        assert b.dtype == np.float32 and a.shape == b.shape
        assert np.array_equal(a, b)
    assert back.masking == masking and back.size == 7
    assert back.metadata["ltc_command"] == "ltc-fit --size 7" and back.metadata["note"] == "x y"
    assert back.metadata["ltc_size"] == "7" and back.metadata["ltc_masking"] == masking
    assert back.metadata["ltc_brdf"] == tables.BRDF and back.metadata["ltc_format"] == tables.FORMAT
    assert float(back.metadata["ltc_fit_error_max"]) == pytest.approx(float(table.fit_error.max()), rel=1e-5)
    LTCTable.load(path, masking=masking)  # the matching masking is accepted
    assert_no_temporaries(tmp_path)


def test_shipped_table_round_trips_through_npz(tmp_path):
    table = LTCTable.load()
    table.save(tmp_path / "copy.npz")
    back = LTCTable.load(tmp_path / "copy.npz")
    for a, b in zip(entries(table), entries(back), strict=True):
        assert np.array_equal(a, b)
    assert back.metadata["ltc_command"] == table.metadata["ltc_command"]


def test_save_rejects_other_extensions(tmp_path):
    with pytest.raises(InputError, match="x.txt"):
        random_table().save(tmp_path / "x.txt")
    assert os.listdir(tmp_path) == []


# ------------------------------------------------------------------ lookup
def test_lookup_at_grid_corners_is_exact():
    """N = 5: the corners r = i/4 and u = j/4 (cos = 1 - u^2) are exact in binary."""
    table = random_table(n=5, seed=2)
    for i in range(5):
        for j in range(5):
            r, u = i / 4, j / 4
            m, norm, fresnel = table.lookup(r, 1 - u * u)
            assert np.array_equal(m, table.m_inv[i, j].astype(np.float64))
            assert norm == table.norm[i, j] and fresnel == table.fresnel[i, j]


def bilinear(g, i, j, a, b):
    g = g.astype(np.float64)
    return (1 - a) * (1 - b) * g[i, j] + (1 - a) * b * g[i, j + 1] + a * (1 - b) * g[i + 1, j] + a * b * g[i + 1, j + 1]


def test_lookup_is_bilinear_in_r_and_u():
    n = 9
    table = random_table(n=n, seed=3)
    rng = np.random.default_rng(4)
    r, u = rng.uniform(0, 1, 200), rng.uniform(0, 1, 200)
    m, norm, fresnel = table.lookup(r, 1 - u * u)
    for k in range(200):  # by hand: the cell, the weights, four corners
        fr, fu = r[k] * (n - 1), u[k] * (n - 1)
        i, j = min(int(fr), n - 2), min(int(fu), n - 2)
        a, b = fr - i, fu - j
        assert abs(norm[k] - bilinear(table.norm, i, j, a, b)) < 1e-12, k
        assert abs(fresnel[k] - bilinear(table.fresnel, i, j, a, b)) < 1e-12, k
        np.testing.assert_allclose(m[k], bilinear(table.m_inv, i, j, a, b), atol=1e-12)


def test_lookup_reproduces_bilinear_data():
    """Data a + b r + c u + d r u (exact in float32 on this grid) comes back exactly at any point."""
    n = 5
    table = random_table(n=n)
    r_axis = np.linspace(0, 1, n)
    rr, uu = np.meshgrid(r_axis, r_axis, indexing="ij")
    table.norm = (0.25 + 0.5 * rr + 0.125 * uu + 0.0625 * rr * uu).astype(np.float32)
    r = np.array([0.1, 0.33, 0.5, 0.77, 0.999])
    u = np.array([0.9, 0.2, 0.61, 0.05, 0.4])
    _, norm, _ = table.lookup(r, 1 - u * u)
    np.testing.assert_allclose(norm, 0.25 + 0.5 * r + 0.125 * u + 0.0625 * r * u, rtol=1e-12)


def test_lookup_clamps_and_broadcasts():
    table = random_table(n=6, seed=5)
    edge = table.lookup(np.array([0.0, 1.0, 0.0, 1.0]), np.array([1.0, 1.0, 0.0, 0.0]))
    outside = table.lookup(np.array([-0.5, 1.7, -3.0, 2.0]), np.array([1.4, 2.0, -0.3, -5.0]))
    for a, b in zip(edge, outside, strict=True):
        assert np.array_equal(a, b)
    assert edge[1][3] == table.norm[-1, -1] and edge[1][0] == table.norm[0, 0]
    m, norm, fresnel = table.lookup(np.full((2, 3), 0.4), np.linspace(0.1, 0.9, 3))
    assert m.shape == (2, 3, 3, 3) and norm.shape == (2, 3) and fresnel.shape == (2, 3)
    assert (m[..., 1, 1] == 1).all() and (m[..., 0, 1] == 0).all()


def test_packed_layout():
    table = random_table(n=4, seed=6)
    packed = table.packed()
    assert packed.shape == (16, tables.TABLE_STRIDE) and packed.dtype == np.float32
    i, j = 2, 3
    row = packed[i * 4 + j]
    assert list(row) == [table.m_inv[i, j, 0, 0], table.m_inv[i, j, 0, 2], table.m_inv[i, j, 2, 0],
                         table.m_inv[i, j, 2, 2], table.norm[i, j], table.fresnel[i, j]]


# ------------------------------------------------------------------ bad files
def write_npz(path, channels, meta):
    with open(path, "wb") as f:
        np.savez(f, metadata=json.dumps(meta) if not isinstance(meta, str) else meta, **channels)


def parts(table):
    meta = table._full_metadata()
    channels = dict(zip(CHANNELS, table._channel_arrays(), strict=True))
    return channels, meta


def write(path, channels, meta):
    if path.suffix == ".npz":
        write_npz(path, channels, meta)
    else:
        tables._write_exr(path, channels, meta)


def check_rejected(path, match, **kwargs):
    with pytest.raises(InputError) as info:
        LTCTable.load(path, **kwargs)
    message = str(info.value)
    assert str(path) in message, message
    assert "\n" not in message
    assert match in message, message


@pytest.mark.parametrize("suffix", [".exr", ".npz"])
def test_rejects_other_brdf(tmp_path, suffix):
    channels, meta = parts(random_table())
    meta["ltc_brdf"] = "disney-principled"
    path = tmp_path / f"t{suffix}"
    write(path, channels, meta)
    check_rejected(path, "disney-principled")


@pytest.mark.parametrize("suffix", [".exr", ".npz"])
def test_rejects_other_masking_when_asked(tmp_path, suffix):
    path = tmp_path / f"t{suffix}"
    random_table(masking="schlick-ggx").save(path)
    assert LTCTable.load(path).masking == "schlick-ggx"  # without masking=, any known term loads
    check_rejected(path, "schlick-ggx", masking="height-correlated")
    channels, meta = parts(random_table())
    meta["ltc_masking"] = "beckmann-smith"
    write(path, channels, meta)
    check_rejected(path, "beckmann-smith")


@pytest.mark.parametrize("suffix", [".exr", ".npz"])
@pytest.mark.parametrize("channel", ["m_inv.02", "fresnel", "fit_error"])
def test_rejects_missing_channel(tmp_path, suffix, channel):
    channels, meta = parts(random_table())
    del channels[channel]
    path = tmp_path / f"t{suffix}"
    write(path, channels, meta)
    check_rejected(path, channel)


@pytest.mark.parametrize("suffix", [".exr", ".npz"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_rejects_nan_and_inf(tmp_path, suffix, bad):
    table = random_table()
    table.norm[2, 3] = bad
    path = tmp_path / f"t{suffix}"
    table.save(path)
    check_rejected(path, "NaN")


@pytest.mark.parametrize("suffix", [".exr", ".npz"])
def test_rejects_wrong_sizes(tmp_path, suffix):
    channels, meta = parts(random_table(n=5))
    meta["ltc_size"] = "6"
    path = tmp_path / f"t{suffix}"
    write(path, channels, meta)
    check_rejected(path, "ltc_size")
    channels, meta = parts(random_table(n=5))
    channels["norm"] = np.zeros((5, 4), np.float32) + 0.5  # one channel of another shape (npz only)
    if suffix == ".npz":
        write(path, channels, meta)
        check_rejected(path, "ltc_size")


@pytest.mark.parametrize("suffix", [".exr", ".npz"])
def test_rejects_other_formats_and_bad_metadata(tmp_path, suffix):
    path = tmp_path / f"t{suffix}"
    channels, meta = parts(random_table())
    meta["ltc_format"] = "ltc-table/0"
    write(path, channels, meta)
    check_rejected(path, "ltc-table/1")
    channels, meta = parts(random_table())
    meta["ltc_size"] = "five"
    write(path, channels, meta)
    check_rejected(path, "ltc_size")


def test_rejects_npz_with_bad_metadata(tmp_path):
    channels, _ = parts(random_table())
    path = tmp_path / "t.npz"
    for meta in ("[1, 2]", "not json", '"a string"'):
        write_npz(path, channels, meta)
        check_rejected(path, "")
    with open(path, "wb") as f:  # no metadata at all
        np.savez(f, **channels)
    check_rejected(path, "")


@pytest.mark.parametrize("suffix", [".exr", ".npz"])
def test_rejects_truncated_file(tmp_path, suffix):
    good = tmp_path / f"good{suffix}"
    random_table(n=16, seed=7).save(good)
    data = good.read_bytes()
    for keep in (len(data) // 2, 40, 0):
        path = tmp_path / f"cut{keep}{suffix}"
        path.write_bytes(data[:keep])
        check_rejected(path, "")


@pytest.mark.parametrize("suffix", [".exr", ".npz", ".bin"])
def test_rejects_random_bytes(tmp_path, suffix):
    path = tmp_path / f"noise{suffix}"
    path.write_bytes(np.random.default_rng(8).bytes(5000))
    check_rejected(path, "")


def test_rejects_missing_file_and_folder(tmp_path):
    check_rejected(tmp_path / "absent.exr", "no such")
    check_rejected(tmp_path, "")  # a folder is not a table file


def test_rejects_a_npy_array_named_npz(tmp_path):
    path = tmp_path / "t.npz"
    with open(path, "wb") as f:
        np.save(f, np.zeros((5, 5), np.float32))
    check_rejected(path, ".npy array")


@pytest.mark.parametrize("suffix,reader", [(".exr", "_read_exr"), (".npz", "_read_npz")])
@pytest.mark.parametrize("error", [TypeError, AttributeError, KeyError, IndexError])
def test_a_bug_in_the_reader_is_not_reported_as_a_bad_file(tmp_path, monkeypatch, suffix, reader, error):
    """Only what a bad file raises becomes InputError; a programming error propagates as itself."""
    path = tmp_path / f"t{suffix}"
    random_table().save(path)

    def broken(_path):
        raise error("a bug in the reader")

    monkeypatch.setattr(tables, reader, broken)
    with pytest.raises(error, match="a bug in the reader"):
        LTCTable.load(path)


def test_a_bad_file_keeps_the_decoders_error_as_its_cause(tmp_path):
    path = tmp_path / "cut.npz"
    random_table().save(path)
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(InputError) as info:
        LTCTable.load(path)
    assert isinstance(info.value.__cause__, tables.NPZ_ERRORS)
