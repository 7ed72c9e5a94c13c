"""Model files (reconstruct/model.py): a bad file is one InputError naming it, a bug is not; the
model leaves the caller's network as it was."""

from __future__ import annotations

import copy

import pytest
import torch

from cli.svbrdf_pattern import main as pattern_main
from ltcrender import CaptureSetup
from reconstruct import model as model_mod
from reconstruct.model import MODEL_FORMAT, ReconstructionModel, load_model, safe_save
from reconstruct.network import SVBRDFNet
from svbrdf_base.errors import InputError

TINY = {"width": 4, "enc_blocks": [1], "middle_blocks": 1, "dec_blocks": [1]}


def tiny_model() -> ReconstructionModel:
    torch.manual_seed(0)
    return ReconstructionModel(SVBRDFNet(**TINY), torch.full((3, 8, 8), 0.5), CaptureSetup(), {"size": 16})


@pytest.fixture
def good_file(tmp_path):
    path = tmp_path / "model.pt"
    tiny_model().save(path)
    return path


def assert_refused(path, *words):
    with pytest.raises(InputError) as info:
        load_model(path)
    message = str(info.value)
    assert str(path) in message and "\n" not in message, message
    for word in words:
        assert word in message, message


def test_a_good_file_round_trips(good_file):
    loaded = load_model(good_file)
    original = tiny_model()
    for a, b in zip(loaded.net.state_dict().values(), original.net.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert loaded.setup == original.setup and loaded.info == {"size": 16}


@pytest.mark.parametrize("keep", [0, 40, 0.5])
def test_a_truncated_file_is_refused(good_file, keep):
    data = good_file.read_bytes()
    good_file.write_bytes(data[:int(keep * len(data)) if isinstance(keep, float) else keep])
    assert_refused(good_file, "svbrdf-model/1", "truncated")


def test_random_bytes_and_other_formats_are_refused(tmp_path):
    noise = tmp_path / "noise.pt"
    noise.write_bytes(torch.randint(0, 256, (5000,), dtype=torch.uint8, generator=torch.Generator().manual_seed(1))
                      .numpy().tobytes())
    assert_refused(noise, "not a readable")
    other = tmp_path / "other.pt"
    safe_save({"format": "svbrdf-train/1"}, other)
    assert_refused(other, "svbrdf-train/1")
    legacy = tmp_path / "legacy.pt"
    torch.save(tiny_model().to_dict(), legacy, _use_new_zipfile_serialization=False)
    assert_refused(legacy, "zip archive")
    assert_refused(tmp_path / "absent.pt", "no such file")


def test_a_damaged_pickle_inside_the_archive_is_refused(good_file):
    import zipfile

    with zipfile.ZipFile(good_file) as z:
        pickled = z.read(next(n for n in z.namelist() if n.endswith("data.pkl")))
    data = bytearray(good_file.read_bytes())
    start = data.index(pickled[:64])  # torch stores the archive's members uncompressed
    data[start + 2:start + 40] = b"\xff" * 38  # not a pickle opcode
    good_file.write_bytes(bytes(data))
    assert_refused(good_file, "not a readable svbrdf-model/1 file")


def damaged(change) -> dict:
    data = tiny_model().to_dict()
    change(data)
    return data


@pytest.mark.parametrize("change,words", [
    (lambda d: d.pop("net"), ["no 'net'"]),
    (lambda d: d.pop("setup"), ["no 'setup'"]),
    (lambda d: d["setup"].pop("h"), ["no 'h'"]),
    (lambda d: d.update(net_config=[1, 2]), ["'net_config' is list"]),
    (lambda d: d["net_config"].update(colour=3), ["unknown net_config entry 'colour'"]),
    (lambda d: d["net_config"].update(middle_blocks=1.5), ["middle_blocks", "integer"]),
    (lambda d: d["net_config"].update(enc_blocks=2), ["enc_blocks", "list"]),
    (lambda d: d["net_config"].update(width=0), ["width must be positive"]),
    (lambda d: d["net_config"].update(dw_expand=-1), ["negative dimension"]),
    (lambda d: d["net_config"].update(width=8), ["size mismatch"]),  # weights of another shape
    (lambda d: d["net"].pop("intro.weight"), ["intro.weight"]),
    (lambda d: d["net"].update({"intro.weight": "x"}), ["named tensors"]),
    (lambda d: d.update(pattern=torch.zeros(8, 8)), ["[3, H, W] pattern"]),
    (lambda d: d.update(pattern=[1, 2, 3]), ["'pattern' is list"]),
    (lambda d: d["setup"].update(l="wide"), ["'l'", "number"]),
    (lambda d: d["setup"].update(light_tilt=[2.0, 0.0]), ["90 degrees"]),
    (lambda d: d["setup"].update(delta=-1.0), ["delta"]),
    (lambda d: d.update(info=[1]), ["'info' is list"]),
])
def test_missing_keys_wrong_types_and_wrong_shapes_are_refused(tmp_path, change, words):
    path = tmp_path / "m.pt"
    safe_save(damaged(change), path)
    assert_refused(path, *words)


@pytest.mark.parametrize("where", ["net", "setup", "weights"])
def test_a_bug_while_building_the_model_is_not_reported_as_a_bad_file(good_file, monkeypatch, where):
    def broken(*args, **kwargs):
        raise TypeError("a bug in the code")

    if where == "net":
        monkeypatch.setattr(model_mod, "SVBRDFNet", broken)
    elif where == "setup":
        monkeypatch.setattr(CaptureSetup, "from_dict", broken)
    else:
        monkeypatch.setattr(SVBRDFNet, "load_state_dict", broken)
    with pytest.raises(TypeError, match="a bug in the code"):
        load_model(good_file)


def test_a_bug_outside_torch_load_is_not_reported_as_a_bad_file(good_file, monkeypatch):
    """Only the torch.load call is guarded; an error in the format check after it propagates."""
    def broken(data, *args, **kwargs):
        raise KeyError("a bug in the code")

    monkeypatch.setattr(ReconstructionModel, "from_dict", classmethod(broken))
    with pytest.raises(KeyError, match="a bug in the code"):
        load_model(good_file)


def test_the_command_line_refuses_a_bad_model_file_with_one_line(tmp_path, good_file, capsys):
    good_file.write_bytes(good_file.read_bytes()[:100])
    rc = pattern_main(["--model", str(good_file), "--screen-px", "8x8", "--out", str(tmp_path / "p")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and str(good_file) in err and "Traceback" not in err


# ----------------------------------------------------------------------------- item 6: no side effect
def test_the_model_leaves_the_callers_network_in_its_mode_and_predicts_as_in_eval_mode():
    torch.manual_seed(0)
    net = SVBRDFNet(**TINY).train()
    reference = copy.deepcopy(net).eval()
    model = ReconstructionModel(net, torch.full((3, 8, 8), 0.5), CaptureSetup(), {"size": 16})
    assert net.training and all(m.training for m in net.modules())  # the caller's network is untouched
    assert not model.net.training and not any(m.training for m in model.net.modules())
    image = torch.rand(2, 3, 16, 16, generator=torch.Generator().manual_seed(2))
    with torch.no_grad():
        expected = reference(image)
    torch.testing.assert_close(model.predict(image), expected, rtol=0, atol=0)
    assert net.training  # predicting does not change it either
    assert model.to_dict()["format"] == MODEL_FORMAT
