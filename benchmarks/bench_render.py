#!/usr/bin/env python
"""Accuracy and speed of the online LTC renderer (``ltcrender.render``), written into BENCHMARKS.md.

(a) Accuracy: the LTC render against the brute-force exact render (``method="exact"``, automatic
supersampling chosen per material) of ``procedural.test_seeds(20)`` at 128 x 128, default
geometry, under the four 256 x 256 patterns of ``reconstruct.patterns.bench_pattern`` (constant,
smooth RGB, step edge, blocky RGB noise), for the fetches ("peak", the default: Eq. 4-5 with p5
at the exact peak of Eq. 4's weight; "paper": Eq. 4-5 with p5 on the average direction, as
printed; "original": TPR-LTC of Heitz et al. 2016). Per
material the relative RMSE is ``RMSE / mean(exact)`` over all pixels and channels; per pattern
the mean, median and maximum over materials are reported.
Exact renders are cached on disk (``--cache``), keyed by the exact kernel's source and build options, the maps,
the pattern, the geometry and the supersampling.

(b) Speed: pyramid + forward + backward (``.backward()`` of a random linear functional of the
image with respect to a pattern that requires grad) of the OpenCL op and of the pure-torch
oracle (``ltcrender.torch_ltc.render_torch``), medians after a warm-up, measured interleaved in
the same run; one training step of the default network in the same run and the renderer's share
of it; the exact renderer's throughput.

Example::

    python benchmarks/bench_render.py                 # full run, writes BENCHMARKS.md
    python benchmarks/bench_render.py --skip-speed --no-write --materials 4
"""

from __future__ import annotations

import argparse
import datetime
import functools
import hashlib
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
from benchmarks_md import write_section

REPO = Path(__file__).resolve().parents[1]
DEFAULT_BENCHMARKS = REPO / "BENCHMARKS.md"
DEFAULT_CACHE = Path("/tmp/bench_cache")
SECTION = "render"
# Targets on the default (peak) fetch's mean relative RMSE per pattern.
TARGETS = {"constant": 0.03, "smooth": 0.06, "step": 0.12, "noise": 0.12}
HETEROGENEOUS = ("smooth", "step", "noise")
SPEED_RATIO_TARGET = 20.0
RENDER_SHARE_TARGET = 0.10
CACHE_VERSION = "exact-v1"


# --------------------------------------------------------------------------- machine
def machine_lines(argv: list[str]) -> list[str]:
    from ltcrender.runtime import get_runtime

    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                              text=True, timeout=10).stdout.strip() or "?"
    except (OSError, subprocess.SubprocessError):
        head = "?"
    load = os.getloadavg()
    return [f"- command: `{' '.join(['python'] + argv)}`",
            f"- date: {datetime.datetime.now().isoformat(timespec='seconds')}, commit {head} (plus uncommitted work)",
            f"- machine: {os.cpu_count()} CPU cores (nproc), OpenCL `{get_runtime().description}`, "
            f"torch {torch.__version__} with {torch.get_num_threads()} threads",
            f"- load average at start (1, 5, 15 min): {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f}"]


def load_line(when: str) -> str:
    load = os.getloadavg()
    return f"- load average {when} (1, 5, 15 min): {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f}"


# --------------------------------------------------------------------------- exact renders, cached
@functools.cache
def _exact_source() -> str:
    """The exact kernel's source (includes inlined) as this process builds it: read once, and the
    program built right then, so that a kernel edited while a benchmark runs cannot file renders
    of the old program under the new source's key."""
    from ltcrender import exact, runtime

    defines = (("BRDF_VECTOR_WIDTH", str(exact.VECTOR_WIDTH)),)
    source = runtime.kernel_source(exact._KERNEL_FILE)
    runtime.get_program(exact._KERNEL_FILE, "float", defines)
    # with the build options: ltcrender/kernel_interface.py's numbers reach the kernel as -D defines
    return source + "\n" + " ".join(runtime.build_options("float", defines))


def exact_cached(svbrdf: torch.Tensor, pattern: torch.Tensor, cache: Path, setup=None,
                 supersample: int | None = None) -> tuple[np.ndarray, dict]:
    """The exact render ``[3, H, W]`` of one material ``svbrdf [1, 10, H, W]``, from the cache
    when there; and ``{"supersample", "seconds", "cached"}`` (seconds of the render when it was
    made, on whatever load the machine had then)."""
    from ltcrender import CaptureSetup
    from ltcrender.exact import auto_supersample, render_exact

    setup = setup or CaptureSetup()
    ss = supersample or auto_supersample(svbrdf, pattern.shape, setup)
    h = hashlib.sha256()
    for part in (CACHE_VERSION, _exact_source(), repr(setup), str(ss),
                 str(tuple(svbrdf.shape)), str(tuple(pattern.shape))):
        h.update(part.encode())
    h.update(np.ascontiguousarray(svbrdf.numpy(), np.float32).tobytes())
    h.update(np.ascontiguousarray(pattern.numpy(), np.float32).tobytes())
    file = Path(cache) / f"{h.hexdigest()[:32]}.npz"
    if file.exists():
        with np.load(file) as z:
            return z["image"], {"supersample": ss, "seconds": float(z["seconds"]), "cached": True}
    t0 = time.perf_counter()
    image = render_exact(svbrdf, pattern, setup, supersample=ss)[0].numpy()
    seconds = time.perf_counter() - t0
    file.parent.mkdir(parents=True, exist_ok=True)
    tmp = file.with_name(f".{file.stem}.tmp-{os.getpid()}.npz")
    with open(tmp, "wb") as f:
        np.savez(f, image=image, seconds=np.float64(seconds), supersample=np.int64(ss))
    os.replace(tmp, file)
    return image, {"supersample": ss, "seconds": seconds, "cached": False}


def relative_rmse(approx: np.ndarray, exact: np.ndarray) -> float:
    """RMSE over all pixels and channels divided by the exact image's mean."""
    a, e = np.asarray(approx, np.float64), np.asarray(exact, np.float64)
    return float(np.sqrt(np.mean((a - e) ** 2)) / np.mean(e))


def exact_set(maps: torch.Tensor, pattern: torch.Tensor, cache: Path, label: str,
              setup=None) -> tuple[np.ndarray, list]:
    """Exact renders ``[B, 3, H, W]`` of each material (one at a time: the automatic
    supersampling then depends on that material's roughness only), with progress."""
    images, metas = [], []
    t0 = time.perf_counter()
    for k in range(len(maps)):
        image, meta = exact_cached(maps[k:k + 1], pattern, cache, setup)
        images.append(image)
        metas.append(meta)
        if not meta["cached"]:
            print(f"  exact {label} {k + 1}/{len(maps)}: SS {meta['supersample']}, {meta['seconds']:.1f} s "
                  f"(total {time.perf_counter() - t0:.0f} s)", flush=True)
    return np.stack(images), metas


# --------------------------------------------------------------------------- accuracy
def accuracy(args, report) -> dict:
    import ltcrender
    from ltcrender import ltc
    from reconstruct import procedural
    from reconstruct.patterns import BENCH_PATTERNS, bench_pattern

    seeds = procedural.test_seeds(args.materials)
    maps = procedural.generate_batch(seeds, args.size)
    fetches = ("peak", "paper", "original")  # the default first
    default = ltc.LTCOptions().fetch
    errors = {}  # (pattern, fetch) -> [per-material relative RMSE]
    metas = None
    exact_seconds, exact_evals = 0.0, 0.0
    for name in BENCH_PATTERNS:
        pattern = bench_pattern(name, args.pattern_size)
        print(f"pattern {name}: exact renders of {len(seeds)} materials (cache {args.cache})", flush=True)
        exact, metas = exact_set(maps, pattern, args.cache, name)
        for m in metas:
            if not m["cached"]:
                exact_seconds += m["seconds"]
                exact_evals += args.size ** 2 * args.pattern_size ** 2 * m["supersample"] ** 2
        for fetch in fetches:
            image = ltcrender.render(maps, pattern, options=ltc.LTCOptions(fetch=fetch)).numpy()
            errors[name, fetch] = [relative_rmse(image[k], exact[k]) for k in range(len(seeds))]
    report(f"### Accuracy: LTC vs exact, relative RMSE (RMSE / mean of exact) over {len(seeds)} materials")
    report("")
    report(f"`procedural.test_seeds({len(seeds)})` at {args.size} x {args.size}, default `CaptureSetup()`, "
           f"{args.pattern_size} x {args.pattern_size} patterns of `reconstruct.patterns.bench_pattern` "
           f"(constant; smooth RGB sinusoids; step edge, right half lit; blocky RGB noise, "
           f"16 x 16 blocks). Exact: `method=\"exact\"`, automatic supersampling per material "
           f"(SS = {', '.join(str(m['supersample']) for m in metas)}). Constants: DELTA_A={ltc.DELTA_A}, "
           f"DELTA_B={ltc.DELTA_B}, LOD_SCALE={ltc.LOD_SCALE}, LOD_SCALE_ROUGH={ltc.LOD_SCALE_ROUGH}, "
           f"LOD_SCALE_DIFFUSE={ltc.LOD_SCALE_DIFFUSE}, "
           f"BIAS_MAX={ltc.BIAS_MAX}, the same for every fetch. Fetches: peak (the default), the paper's with "
           f"p5 at the exact peak of Eq. 4's weight; paper, p5 where the average direction meets the plane, "
           f"as printed; original, Heitz et al. 2016.")
    report("")
    report("| pattern | fetch | mean | median | max | target (mean) | result |")
    report("|---|---|---|---|---|---|---|")
    checks = []
    for name in BENCH_PATTERNS:
        for fetch in fetches:
            e = errors[name, fetch]
            target, verdict = "", ""
            if fetch == default:
                ok = float(np.mean(e)) <= TARGETS[name]
                checks.append(ok)
                target, verdict = f"<= {100 * TARGETS[name]:.0f} %", "PASS" if ok else "FAIL"
            elif fetch == "paper":  # as printed: reported against the same target, not counted
                verdict = f"({'PASS' if float(np.mean(e)) <= TARGETS[name] else 'FAIL'})"
            report(f"| {name} | {fetch} | {100 * np.mean(e):.2f} % | {100 * np.median(e):.2f} % | "
                   f"{100 * np.max(e):.2f} % | {target} | {verdict} |")
    report("")
    for name in HETEROGENEOUS:
        p, o = np.mean(errors[name, default]), np.mean(errors[name, "original"])
        wins = sum(a < b for a, b in zip(errors[name, default], errors[name, "original"], strict=True))
        ok = p < o
        checks.append(ok)
        report(f"- {name}: {default} fetch {100 * p:.2f} % vs original {100 * o:.2f} % (mean); {default} better on "
               f"{wins}/{len(seeds)} materials: {'PASS' if ok else 'FAIL'} (the paper's strategy must win)")
        k = np.mean(errors[name, "paper"])
        paper_wins = sum(a < b for a, b in zip(errors[name, "paper"], errors[name, "original"], strict=True))
        report(f"  - paper fetch as printed (p5 on the average direction): {100 * k:.2f} %, better than the "
               f"original on {paper_wins}/{len(seeds)} materials: {'better' if k < o else 'not better'} on the mean")
    report("")
    report("<details><summary>per material (relative RMSE, %; peak / paper / original)</summary>")
    report("")
    report("| seed | r min | r mean | SS | " + " | ".join(BENCH_PATTERNS) + " |")
    report("|---|---|---|---|" + "---|" * len(BENCH_PATTERNS))
    for k, seed in enumerate(seeds):
        r = maps[k, 6]
        cells = [" / ".join(f"{100 * errors[n, f][k]:.2f}" for f in fetches) for n in BENCH_PATTERNS]
        report(f"| {seed} | {float(r.min()):.3f} | {float(r.mean()):.3f} | {metas[k]['supersample']} | "
               + " | ".join(cells) + " |")
    report("")
    report("</details>")
    report("")
    return {"checks": checks, "exact_seconds": exact_seconds, "exact_evals": exact_evals}


# --------------------------------------------------------------------------- speed
def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def speed(args, report, acc: dict | None) -> list[bool]:
    import ltcrender
    from ltcrender.exact import render_exact
    from ltcrender.torch_ltc import render_torch
    from reconstruct import losses, procedural
    from reconstruct.network import DEFAULT_NET_CONFIG, SVBRDFNet

    torch.manual_seed(0)
    checks = []
    report("### Speed")
    report("")
    report("Medians of the repetitions after one warm-up; the OpenCL op, the torch oracle and the training step "
           "were timed interleaved in the same run (so under the same background load), ratios from those "
           "medians. Each render time is pyramid + forward + `.backward()` of `(image * w).sum()`, `w` a fixed "
           "random tensor, with respect to a pattern requiring grad.")
    report("")
    report("| maps | pattern | OpenCL `render` | torch `render_torch` | ratio | target | result "
           "| max diff image / grad | error vs float64, image / grad: OpenCL; torch |")
    report("|---|---|---|---|---|---|---|---|---|")
    step_info = None
    for batch, size, psize, reps in ((8, 128, 256, args.reps), (6, 256, 1024, max(2, args.reps - 2))):
        maps = procedural.generate_batch(procedural.test_seeds(batch), size)
        base = torch.rand(3, psize, psize)
        weight = torch.randn(batch, 3, size, size)
        results = {}

        def run(render_fn, base=base, maps=maps, weight=weight, results=results):
            p = base.clone().requires_grad_(True)
            image = render_fn(maps, p)
            (image * weight).sum().backward()
            results[render_fn] = (image.detach(), p.grad)

        def run_cl():
            run(ltcrender.render)

        def run_torch():
            run(render_torch)

        timings = {"cl": [], "torch": [], "net": [], "full": []}
        jobs = [("cl", run_cl), ("torch", run_torch)]
        if size == 128:  # the training step at the paper's training size, interleaved with these
            net = SVBRDFNet(**DEFAULT_NET_CONFIG)
            opt = torch.optim.Adam(net.parameters(), lr=1e-4)
            logits = torch.zeros(3, psize, psize, requires_grad=True)
            opt_p = torch.optim.Adam([logits], lr=1e-2)
            images = ltcrender.render(maps, base).detach()

            def net_step(net=net, opt=opt, images=images, maps=maps):
                opt.zero_grad(set_to_none=True)
                loss = losses.pixel_loss(net(images), maps)
                loss.backward()
                opt.step()

            def full_step(net=net, opt=opt, maps=maps, logits=logits, opt_p=opt_p):
                opt.zero_grad(set_to_none=True)
                opt_p.zero_grad(set_to_none=True)
                image = ltcrender.render(maps, torch.sigmoid(logits))
                loss = losses.pixel_loss(net(image), maps)
                loss.backward()
                opt.step()
                opt_p.step()

            jobs += [("net", net_step), ("full", full_step)]
        print(f"speed: {batch} x {size}^2 maps, {psize}^2 pattern: warm-up", flush=True)
        for _, fn in jobs:
            fn()
        for rep in range(reps):
            for key, fn in jobs:
                timings[key].append(_timed(fn))
            print(f"  rep {rep + 1}/{reps}: " + ", ".join(f"{k} {v[-1]:.3f} s" for k, v in timings.items() if v),
                  flush=True)
        (img_cl, g_cl), (img_t, g_t) = results[ltcrender.render], results[render_torch]
        diff_img = float((img_cl - img_t).abs().max() / img_t.abs().max())
        diff_grad = float((g_cl - g_t).abs().max() / g_t.abs().max())
        # both float32 renderers against the oracle in float64 (untimed): their own rounding errors
        p64 = base.double().requires_grad_(True)
        img64 = render_torch(maps.double(), p64)
        (img64 * weight.double()).sum().backward()
        img64, g64 = img64.detach(), p64.grad

        def err(a, b):
            return float((a.double() - b).abs().max() / b.abs().max())

        errors = (f"{err(img_cl, img64):.1e} / {err(g_cl, g64):.1e}; "
                  f"{err(img_t, img64):.1e} / {err(g_t, g64):.1e}")
        t_cl, t_torch = statistics.median(timings["cl"]), statistics.median(timings["torch"])
        ratio = t_torch / t_cl
        ok = ratio >= SPEED_RATIO_TARGET
        checks.append(ok)
        report(f"| {batch} x {size}^2 | {psize}^2 | {1e3 * t_cl:.0f} ms | {1e3 * t_torch:.0f} ms | {ratio:.1f}x | "
               f">= {SPEED_RATIO_TARGET:.0f}x | {'PASS' if ok else 'FAIL'} | {diff_img:.1e} / {diff_grad:.1e} | "
               f"{errors} |")
        if size == 128:
            step_info = (t_cl, statistics.median(timings["net"]), statistics.median(timings["full"]), reps)
    report("")
    report("(max diff: max |OpenCL - torch| / max |torch| of the image and of the pattern gradient; error vs "
           "float64: max |x - ref| / max |ref| with ref the torch oracle run in float64, for the OpenCL op and the "
           "torch oracle, both float32: each one's own rounding error.)")
    report("")
    t_cl, t_net, t_full, reps = step_info
    share = t_cl / t_full
    ok = share <= RENDER_SHARE_TARGET
    checks.append(ok)
    report(f"Training step, default network `SVBRDFNet(**DEFAULT_NET_CONFIG)` "
           f"({sum(p.numel() for p in SVBRDFNet(**DEFAULT_NET_CONFIG).parameters()) / 1e6:.2f} M parameters), "
           f"batch 8 x 3 x 128 x 128, `losses.pixel_loss` (L1), Adam; medians of {reps}:")
    report("")
    report(f"- network step alone (forward, loss, backward, Adam): {1e3 * t_net:.0f} ms")
    report(f"- full step (render 8 x 128^2 under sigmoid(logits) 256^2, network, loss, backward to network and "
           f"pattern, two Adam steps): {1e3 * t_full:.0f} ms")
    report(f"- OpenCL renderer (pyramid + forward + backward, above): {1e3 * t_cl:.0f} ms = "
           f"**{100 * share:.1f} %** of the full step (target <= {100 * RENDER_SHARE_TARGET:.0f} %): "
           f"{'PASS' if ok else 'FAIL'}")
    report("")
    # Exact renderer throughput.
    maps = procedural.generate_batch(procedural.test_seeds(1), 128)
    pattern = torch.rand(3, 256, 256)
    render_exact(maps, pattern, supersample=1)  # build the program
    secs = [_timed(lambda: render_exact(maps, pattern, supersample=1)) for _ in range(2)]
    evals = 128 * 128 * 256 * 256
    t = statistics.median(secs)
    report(f"Exact renderer (`render_exact`, brute force): 128 x 128 pixels x 256 x 256 screen texels x SS^2 = 1 "
           f"in {t:.2f} s (median of 2) = **{evals / t / 1e9:.2f} G BRDF evaluations/s**.")
    if acc and acc["exact_seconds"] > 0:
        report(f"The exact renders made for the accuracy table in this run: {acc['exact_evals'] / 1e9:.1f} G "
               f"evaluations in {acc['exact_seconds']:.0f} s = {acc['exact_evals'] / acc['exact_seconds'] / 1e9:.2f} "
               f"G/s (supersampled renders included).")
    report("")
    return checks


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     epilog="example: python benchmarks/bench_render.py --cache /tmp/bench_cache")
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE,
                        help=f"exact-render cache (default {DEFAULT_CACHE})")
    parser.add_argument("--materials", type=int, default=20, help="number of test materials (default 20)")
    parser.add_argument("--size", type=int, default=128, help="map size for the accuracy part (default 128)")
    parser.add_argument("--pattern-size", type=int, default=256, help="pattern size for the accuracy part")
    parser.add_argument("--reps", type=int, default=5, help="timed repetitions (the 1024^2 case does 2 fewer)")
    parser.add_argument("--skip-accuracy", action="store_true")
    parser.add_argument("--skip-speed", action="store_true")
    parser.add_argument("--no-write", action="store_true", help="print only, leave BENCHMARKS.md alone")
    parser.add_argument("--benchmarks", type=Path, default=DEFAULT_BENCHMARKS,
                        help="the file to write the section into")
    parser.add_argument("--note", default="", help="a line on the conditions of the run, written into the section")
    args = parser.parse_args(argv)

    lines: list[str] = []

    def report(line: str = "") -> None:
        print(line, flush=True)
        lines.append(line)

    report("## Online renderer: accuracy and speed (`benchmarks/bench_render.py`)")
    report("")
    for line in machine_lines(["benchmarks/bench_render.py"] + argv):
        report(line)
    report("- these cores are shared (see the load averages and the note), so absolute times are noisy; "
           "compare the ratios, measured side by side")
    if args.note:
        report(f"- note: {args.note}")
    report("")
    t0 = time.perf_counter()
    checks = []
    acc = None
    if not args.skip_accuracy:
        acc = accuracy(args, report)
        checks += acc["checks"]
    if not args.skip_speed:
        checks += speed(args, report, acc)
    report(load_line("at the end"))
    report(f"- wall time {time.perf_counter() - t0:.0f} s; {sum(checks)}/{len(checks)} targets PASS")
    if args.no_write or args.skip_accuracy or args.skip_speed:
        print(f"(not writing {args.benchmarks}: " + ("--no-write)" if args.no_write else "partial run)"))
    else:
        write_section(args.benchmarks, SECTION, "\n".join(lines))
        print(f"wrote the '{SECTION}' section of {args.benchmarks}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
