"""The host side's memory and thread safety around the shared OpenCL queue.

The zero-copy test holds the queue behind a user event, so that every kernel a call enqueues is
still waiting when the call reaches its blocking read; just before the read it fills the heap with
NaN-filled arrays (where freed host arrays would be reused) and only then lets the queue run. A
buffer whose host array had been freed would read garbage: the result must equal the unhindered
one exactly.
"""

from __future__ import annotations

import threading

import numpy as np
import pyopencl as cl
import pytest
import torch

import ltcrender
from ltcrender import exact, ltc, runtime
from ltcrender.render import default_table

# Sizes of the small temporaries a call allocates (the scene vector, the table, gradients).
JUNK_SIZES = (23, 64 * 64 * 6, 16 * 16 * 3, 46, 12)
JUNK_COPIES = 200


def _maps(seed: int, size: int = 16) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    maps = torch.rand(2, 10, size, size, generator=g)
    n = torch.nn.functional.normalize(torch.randn(2, 3, size, size, generator=g) * 0.3
                                      + torch.tensor([0.0, 0.0, 1.0])[None, :, None, None], dim=1)
    maps[:, 0:3] = n
    maps[:, 6] = 0.2 + 0.7 * maps[:, 6]
    return maps


class _HeldQueue:
    """Holds the shared queue behind a user event from the first launch of ``kernel_name`` (or
    of any exact-renderer kernel) until the next blocking read, which first fills the heap."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.rt = runtime.get_runtime()
        self.event: cl.UserEvent | None = None
        self.reads_held = 0
        original_from, original_launch, original_exact = runtime.from_device, ltc._launch, exact._launch

        def hold() -> None:
            if self.event is None:
                self.event = cl.UserEvent(self.rt.context)
                cl.enqueue_marker(self.rt.queue, wait_for=[self.event])

        def launch(kernel, *args, **kwargs):
            if kernel.function_name in ("ltc_render", "fetch_backward_parts"):
                hold()
            return original_launch(kernel, *args, **kwargs)

        def launch_exact(*args, **kwargs):
            hold()
            return original_exact(*args, **kwargs)

        def from_device(buffer, out):
            if self.event is not None:
                junk = [np.full(n, np.nan, np.float32) for n in JUNK_SIZES * JUNK_COPIES]
                self.event.set_status(cl.command_execution_status.COMPLETE)
                self.event = None
                self.reads_held += 1
                result = original_from(buffer, out)
                del junk
                return result
            return original_from(buffer, out)

        monkeypatch.setattr(runtime, "from_device", from_device)
        monkeypatch.setattr(ltc, "_launch", launch)
        monkeypatch.setattr(exact, "_launch", launch_exact)


def test_ltc_forward_and_backward_survive_freed_host_memory(monkeypatch):
    maps, pattern = _maps(0), torch.rand(3, 32, 32, generator=torch.Generator().manual_seed(1))
    weights = torch.rand(2, 3, 16, 16, generator=torch.Generator().manual_seed(2))

    def image_and_grad():
        p = pattern.clone().requires_grad_(True)
        image = ltcrender.render(maps, p)
        (image * weights).sum().backward()
        return image.detach(), p.grad

    ref_image, ref_grad = image_and_grad()
    held = _HeldQueue(monkeypatch)
    image, grad = image_and_grad()
    assert held.reads_held == 2  # the forward's read and the backward's were both held
    assert torch.equal(image, ref_image)
    assert torch.equal(grad, ref_grad)


def test_exact_render_survives_freed_host_memory(monkeypatch):
    maps, pattern = _maps(3, 8), torch.rand(3, 6, 6, generator=torch.Generator().manual_seed(4))
    ref = ltcrender.render(maps, pattern, method="exact", supersample=2)
    held = _HeldQueue(monkeypatch)
    out = ltcrender.render(maps, pattern, method="exact", supersample=2)
    assert held.reads_held == 1
    assert torch.equal(out, ref)


def test_rendering_from_several_threads_equals_one_at_a_time():
    cases = [(_maps(10 + k), torch.rand(3, 24 + 8 * k, 32, generator=torch.Generator().manual_seed(k)))
             for k in range(4)]

    def work(maps, pattern):
        p = pattern.clone().requires_grad_(True)
        image = ltcrender.render(maps, p)
        image.square().sum().backward()
        return image.detach(), p.grad

    expected = [work(*c) for c in cases]
    results: dict[tuple[int, int], tuple] = {}
    errors: list[BaseException] = []

    def thread(k: int) -> None:
        try:
            for r in range(3):
                results[k, r] = work(*cases[k])
        except BaseException as exc:  # noqa: BLE001 - reported by the main thread
            errors.append(exc)

    threads = [threading.Thread(target=thread, args=(k,)) for k in range(len(cases))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for (k, _), (image, grad) in results.items():
        assert torch.equal(image, expected[k][0])
        assert torch.equal(grad, expected[k][1])


def test_exact_render_refuses_a_pattern_that_requires_grad():
    pattern = torch.rand(3, 4, 4).requires_grad_(True)
    with pytest.raises(ValueError, match="method='exact' is not differentiable"):
        ltcrender.render(_maps(5, 4), pattern, method="exact", supersample=1)
    out = ltcrender.render(_maps(5, 4), pattern.detach(), method="exact", supersample=1)
    assert out.shape == (2, 3, 4, 4) and not out.requires_grad


def test_table_device_buffer_is_made_once_and_again_after_a_change():
    table = default_table()
    first = table.device_buffer("float")
    assert table.device_buffer("float") is first
    changed = ltcrender.tables.LTCTable(table.m_inv.copy(), table.norm.copy(), table.fresnel.copy(),
                                        table.fit_error.copy(), table.masking, dict(table.metadata))
    changed.device_buffer("float")
    buffer = changed.device_buffer("float")
    assert changed.device_buffer("float") is buffer
    changed.norm[3, 5] += 0.25
    assert changed.device_buffer("float") is not buffer
    back = np.empty(table.size * table.size * 6, np.float32)
    with runtime.Submission():
        runtime.from_device(changed.device_buffer("float"), back)
    np.testing.assert_array_equal(back.reshape(-1, 6), changed.packed())
