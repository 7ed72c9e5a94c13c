"""The device pick skips a listed device whose compiler cannot build a kernel.

PyPI's PoCL 3.0 lists a device on a CPU its LLVM does not know and then fails every build with
"unknown target CPU 'generic'"; the pick must then fall to the next device (Debian's PoCL), and say
why when none builds. A fake pyopencl module stands in for both, so the test needs no such CPU.
"""

from __future__ import annotations

import types

import pytest

from ltcrender import runtime
from svbrdf_base.errors import DeviceError

CPU = 2


class _FakeError(Exception):
    pass


def _fake_cl(devices: list[tuple[str, str, bool]]):
    """A pyopencl stand-in listing (platform version, device name, builds?) in order."""
    platforms = {}
    for version, name, builds in devices:
        device = types.SimpleNamespace(name=name, type=CPU, builds=builds)
        platform = platforms.setdefault(
            version, types.SimpleNamespace(name="Portable Computing Language", version=version, devices=[])
        )
        platform.devices.append(device)
    for platform in platforms.values():
        platform.get_devices = (lambda ds: lambda: ds)(platform.devices)

    class Program:
        def __init__(self, context, source):
            self.device = context.device

        def build(self):
            if not self.device.builds:
                raise _FakeError("clBuildProgram failed\nerror: unknown target CPU 'generic'\n")

    return types.SimpleNamespace(
        get_platforms=lambda: list(platforms.values()),
        Context=lambda ds: types.SimpleNamespace(device=ds[0]),
        Program=Program,
        Error=_FakeError,
        LogicError=_FakeError,
        device_type=types.SimpleNamespace(CPU=CPU),
    )


def test_pick_skips_a_device_that_cannot_build(monkeypatch):
    monkeypatch.delenv(runtime.DEVICE_ENV, raising=False)
    cl = _fake_cl([("PoCL 3.0-rc2", "pthread-AMD EPYC", False), ("PoCL 3.1+debian", "pthread-skylake", True)])
    assert runtime._pick_device(cl).name == "pthread-skylake"


def test_pick_takes_the_first_device_that_builds(monkeypatch):
    monkeypatch.delenv(runtime.DEVICE_ENV, raising=False)
    cl = _fake_cl([("PoCL 3.0-rc2", "first", True), ("PoCL 3.1+debian", "second", True)])
    assert runtime._pick_device(cl).name == "first"


def test_pick_names_each_failure_when_none_builds(monkeypatch):
    monkeypatch.delenv(runtime.DEVICE_ENV, raising=False)
    cl = _fake_cl([("PoCL 3.0-rc2", "pthread-AMD EPYC", False)])
    with pytest.raises(DeviceError, match=r"pthread-AMD EPYC: error: unknown target CPU 'generic'.*pocl-opencl-icd"):
        runtime._pick_device(cl)


def test_a_chosen_device_that_cannot_build_is_refused(monkeypatch):
    monkeypatch.setenv(runtime.DEVICE_ENV, "3.0-rc2")
    cl = _fake_cl([("PoCL 3.0-rc2", "pthread-AMD EPYC", False), ("PoCL 3.1+debian", "pthread-skylake", True)])
    with pytest.raises(DeviceError, match="cannot build a kernel"):
        runtime._pick_device(cl)


def test_the_device_in_use_builds_kernels():
    import pyopencl as cl

    assert runtime._build_failure(cl, runtime.get_runtime().device) is None
