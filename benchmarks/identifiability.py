"""What one image can tell about the maps (issue 15, item 1): inverse-rendering fits and a local
linearisation under three patterns, on held-out procedural materials and the frozen outside set.

Truths are the materials at the model's resolution (128) area-downsampled to ``--size`` (default
32 x 32); inputs are their *exact* renders at that size under each pattern (``ltcrender.render(...,
method="exact")``), and every fit and Jacobian goes through the torch oracle, so the oracle's own
mismatch is part of what is measured: the truth re-rendered by the oracle is reported as the floor.
The network's prediction is ``load_model().predict`` on the exact render at 128 under its own
pattern (the shipped one), downsampled the same way.

Patterns: the shipped model's learned pattern; a constant white screen; and an RGB ramp
(``identifiability.ramp_pattern``: red along x, green along y, blue constant: gradient illumination,
so a glossy pixel's colour says where its reflection lands).

Per pattern:
- each map alone, the other three known (Levenberg-Marquardt per pixel from the flat/mean start, for
  normals and roughness from the best value of a per-pixel grid search, since a local fit of either
  gets stuck in local minima; normals also from a height field, by Adam from flat): what the image
  holds about that map;
- all maps together, normals per pixel (LM from the start) or from a height field (Adam, then LM on
  the rest);
- under the shipped pattern, all maps from the network's prediction with a Gaussian prior towards it
  (``PRIOR_SIGMA`` per encoded channel): whether the image holds more than the network took from it;
- the per-pixel Jacobian at the truth: singular values under 1 % relative noise, and the Cramer-Rao
  bound of every subset of maps (the rest known).

The start is the flat normal and the mean maps of ``MEAN_MATERIALS`` training materials. Every exact
render is cached per material under ``--cache`` (shared with ``bench_model.py``, whose run leaves the
128 x 128 inputs the network needs there): with that cache warm the default run took 22 and 27 minutes
here; cold, the 128 x 128 renders of the glossy held-out materials add about 25 minutes
(``--no-network`` skips them). Writes
``OUT/tables.md``, ``OUT/results.json`` and the ``<!-- identifiability -->`` section of BENCHMARKS.md.

    python benchmarks/identifiability.py [--size 32] [--count 12] [--out runs/identifiability]
    nohup python benchmarks/identifiability.py > runs/identifiability/log.txt 2>&1 &
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from bench_model import exact_inputs, exact_renders
from benchmarks_md import write_section

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from reconstruct import baselines, identifiability, load_model, outside_set, procedural  # noqa: E402
from reconstruct.encoding import MAP_SLICES  # noqa: E402
from reconstruct.evaluation import predict_batched, resample_maps  # noqa: E402
from reconstruct.identifiability import DETERMINED, MAPS, NOISE_RELATIVE, PRIOR_SIGMA  # noqa: E402
from reconstruct.metrics import map_rmse  # noqa: E402

MEAN_MATERIALS = 256  # training materials whose mean maps are the start
PATTERN_TEXELS = 64  # the constant and ramp screens (smooth: more texels change nothing)
PATTERNS = ("shipped", "constant", "ramp")
RECOVERED = 0.5  # a fit "recovers" a map when its RMSE is at most this fraction of the start's
SETS = ("held-out", "outside")
SEARCHED = ("normal", "roughness")  # alone, these start from a per-pixel grid search (local minima otherwise)
START = "start (flat normal, mean maps)"
PRIOR_FIT = "all maps, network start and prior"


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def downsampled(maps: torch.Tensor, size: int) -> torch.Tensor:
    return torch.stack([resample_maps(m, size) for m in maps])


def fmt(x: float) -> str:
    return f"{x:.4f}"


def pct(x: float) -> str:
    return f"{100 * x:.0f} %"


@dataclass
class Summary:
    """What the tables are made from (also what ``results.json`` holds, so ``--from-results`` can
    write them again without refitting)."""

    args: dict
    names: list[str]
    families: list[str]
    n_held: int
    outside_names: list[str]
    pattern_names: list[str]
    results: dict
    elapsed: float


class Study:
    """The materials (held-out then outside, one batch), their truths, inputs and the results."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.model = load_model()
        full = int(self.model.info.get("size", 128))
        seeds = procedural.test_seeds(args.count)
        held, self.families = [], []
        for s in seeds:
            m, info = procedural.generate_with_info(s, full)
            held.append(m)
            self.families.append(info["kind"])
        names, outside = outside_set.outside_materials(full)
        if args.outside is not None:
            names, outside = names[:args.outside], outside[:args.outside]
        self.outside_names = names
        self.families += ["outside set"] * len(names)
        self.names = [str(s) for s in seeds] + list(names)
        self.n_held = len(seeds)
        full_maps = torch.cat([torch.stack(held), outside])
        self.truth = downsampled(full_maps, args.size)
        train = procedural.generate_batch([procedural.train_seed(i) for i in range(MEAN_MATERIALS)], args.size)
        mean = baselines.mean_maps(train)
        self.start = baselines.predict_mean_maps(mean, self.truth).clone()
        self.start[:, 0:2], self.start[:, 2] = 0.0, 1.0  # flat
        self.network = None
        if not args.no_network:
            t = time.perf_counter()
            inputs, _ = exact_inputs(self.model, full_maps, self.names, Path(args.cache))
            self.network = downsampled(predict_batched(self.model, inputs), args.size)
            log(f"network predictions from exact {full} x {full} inputs: {time.perf_counter() - t:.0f} s")
        self.pattern_names = [p for p in PATTERNS if p in args.patterns]
        self.patterns = {"shipped": self.model.pattern,
                         "constant": torch.ones(3, PATTERN_TEXELS, PATTERN_TEXELS),
                         "ramp": identifiability.ramp_pattern(PATTERN_TEXELS)}
        self.results: dict = {"fits": {}, "bounds": {}, "subsets": {}, "singular": {}, "floor": {}}
        o = self.split(self.truth)["outside"]
        if len(o):
            constant = baselines.predict_mean_maps(baselines.best_constant_material(o), o)
            self.results["best_constant"] = map_rmse(constant, o)

    def summary(self, elapsed: float) -> Summary:
        return Summary(vars(self.args), self.names, self.families, self.n_held, list(self.outside_names),
                       self.pattern_names, self.results, elapsed)

    def split(self, t: torch.Tensor) -> dict[str, torch.Tensor]:
        return {"held-out": t[:self.n_held], "outside": t[self.n_held:]}

    def scores(self, maps: torch.Tensor) -> dict[str, dict[str, float]]:
        """Per-set ``map_rmse`` of ``maps`` against the truth."""
        return {k: map_rmse(v, self.split(self.truth)[k]) for k, v in self.split(maps).items() if len(v)}

    def record(self, pattern: str, label: str, maps: torch.Tensor, oracle: identifiability.Oracle,
               image: torch.Tensor, free: tuple[str, ...] = MAPS, seconds: float = 0.0) -> None:
        with torch.no_grad():
            image_error = identifiability.relative_image_error(oracle.render(maps), image)
        outcomes = identifiability.pixel_outcomes(maps, self.truth, image, oracle, free)
        entry = {"scores": self.scores(maps), "seconds": seconds, "free": list(free),
                 "per_material": [map_rmse(maps[i:i + 1], self.truth[i:i + 1]) for i in range(len(maps))],
                 "image_error": {k: float(v.median()) for k, v in self.split(image_error).items() if len(v)},
                 "image_error_per_material": [float(x) for x in image_error],
                 "pixels": {k: {o: float(self.split(mask)[k].float().mean()) for o, mask in outcomes.items()}
                            for k in SETS if len(self.split(maps)[k])}}
        self.results["fits"].setdefault(pattern, {})[label] = entry
        sc = entry["scores"]
        log(f"{pattern:8s} {label:34s} " + "  ".join(
            f"{k}: avg {v['average']:.4f} (n {v['normal']:.3f} d {v['diffuse']:.3f} r {v['roughness']:.3f} "
            f"s {v['specular']:.3f}) image {100 * entry['image_error'][k]:.1f} %" for k, v in sc.items())
            + f"  {seconds:.0f} s")

    def run_pattern(self, name: str) -> None:
        args = self.args
        pattern = self.patterns[name]
        oracle = identifiability.Oracle(pattern, self.model.setup)
        t = time.perf_counter()
        image, _ = exact_renders(self.truth, self.names, pattern, self.model.setup, "learned", Path(args.cache))
        log(f"{name}: exact inputs at {args.size} x {args.size}: {time.perf_counter() - t:.0f} s")
        with torch.no_grad():
            floor = identifiability.relative_image_error(oracle.render(self.truth), image)
        self.results["floor"][name] = {k: {"median": float(v.median()), "max": float(v.max())}
                                       for k, v in self.split(floor).items() if len(v)}
        self.record(name, START, self.start, oracle, image)
        if self.network is not None and name == "shipped":
            self.record(name, "network", self.network, oracle, image)
        self.linearise(name, oracle, image)
        for m in MAPS:
            start = self.truth.clone()
            start[:, MAP_SLICES[m]] = self.start[:, MAP_SLICES[m]]
            t = time.perf_counter()
            searched = identifiability.search_start(image, start, oracle, m) if m in SEARCHED else start
            fit = identifiability.fit_maps(image, searched, oracle, [m], steps=0, refine=args.lm)
            self.record(name, f"{m} alone", fit.maps, oracle, image, (m,), time.perf_counter() - t)
            if m == "normal":
                t = time.perf_counter()
                fit = identifiability.fit_maps(image, start, oracle, [m], normals="height", steps=args.adam)
                self.record(name, "normal alone, height field", fit.maps, oracle, image, (m,), time.perf_counter() - t)
        t = time.perf_counter()
        fit = identifiability.fit_maps(image, self.start, oracle, MAPS, steps=0, refine=args.lm_all)
        self.record(name, "all maps", fit.maps, oracle, image, MAPS, time.perf_counter() - t)
        t = time.perf_counter()
        fit = identifiability.fit_maps(image, self.start, oracle, MAPS, normals="height", steps=args.adam,
                                       refine=args.lm)
        self.record(name, "all maps, height field", fit.maps, oracle, image, MAPS, time.perf_counter() - t)
        if self.network is not None and name == "shipped":
            t = time.perf_counter()
            fit = identifiability.fit_maps(image, self.network, oracle, MAPS, steps=0, refine=args.lm_all,
                                           prior=self.network, prior_sigma=PRIOR_SIGMA)
            self.record(name, PRIOR_FIT, fit.maps, oracle, image, MAPS, time.perf_counter() - t)

    def linearise(self, name: str, oracle: identifiability.Oracle, image: torch.Tensor) -> None:
        t = time.perf_counter()
        white = identifiability.whitened(identifiability.local_jacobian(self.truth, oracle), image)
        sv = torch.linalg.svdvals(white.double())  # [B, H, W, 3]
        rank = (sv > 1 / DETERMINED).sum(-1)
        self.results["singular"][name] = {
            k: {"median": [float(x) for x in v.flatten(0, 2).median(0).values],
                "rank": [float((r == q).float().mean()) for q in range(4)]}
            for (k, v), r in zip(self.split(sv).items(), self.split(rank).values(), strict=True) if len(v)}
        bounds, subsets = {}, {}
        for subset in identifiability.map_subsets():
            b = identifiability.cramer_rao(white, subset)
            ok = torch.stack([b[m] < DETERMINED for m in subset]).all(0)
            subsets[",".join(subset)] = {k: float(v.float().mean()) for k, v in self.split(ok).items() if len(v)}
            if len(subset) == 1:
                m = subset[0]
                bounds[m] = {k: {"rms": float(v.pow(2).mean().sqrt()),
                                 "determined": float((v < DETERMINED).float().mean())}
                             for k, v in self.split(b[m]).items() if len(v)}
        self.results["bounds"][name] = bounds
        self.results["subsets"][name] = subsets
        log(f"{name}: Jacobian, singular values and bounds: {time.perf_counter() - t:.0f} s")


def both(values: dict, sets: list[str], f=fmt) -> str:
    """``held-out / outside`` cell of a per-set dict."""
    return " / ".join(f(values[s]) for s in sets)


def outcome_cell(entry: dict, sets: list[str]) -> str:
    """Pixels recovered / ambiguous / stuck (``identifiability.pixel_outcomes``), per set."""
    return " ; ".join("/".join(f"{100 * entry['pixels'][s][o]:.0f}" for o in ("recovered", "ambiguous", "stuck"))
                      for s in sets)


def header(study: Summary) -> list[str]:
    args, r, elapsed = argparse.Namespace(**study.args), study.results, study.elapsed
    outside = "" if args.outside is None else f" --outside {args.outside}"
    floor = "; ".join(f"{p}: " + ", ".join(f"{s} {pct(v['median'])} / {pct(v['max'])}"
                                           for s, v in r["floor"][p].items()) for p in study.pattern_names)
    return [
        f"Command: `python benchmarks/identifiability.py --size {args.size} --count {args.count}{outside} "
        f"--lm {args.lm} --lm-all {args.lm_all} --adam {args.adam}`; {study.n_held} held-out procedural materials "
        f"(seeds {study.names[0]}..{study.names[study.n_held - 1]}) and {len(study.outside_names)} of the outside "
        f"set, made at 128 x 128 and area-downsampled to {args.size} x {args.size}; inputs exact-rendered, fits and "
        f"Jacobians by the torch oracle; noise {100 * NOISE_RELATIVE:.0f} % of each pixel's radiance, floored at "
        f"{100 * NOISE_RELATIVE:.0f} % of the material's mean radiance; "
        f"{elapsed / 60:.0f} minutes with `torch.set_num_threads(1)` (the exact renderer's OpenCL uses its own "
        f"threads) on the shared 2-core machine.", "",
        "Cells are `held-out / outside`. *Determined*: Cramer-Rao bound below "
        f"{DETERMINED} (encoded RMSE). *Pixels r/a/s*: the share of pixels the fit recovered (encoded RMS error of "
        f"the free maps below {identifiability.RECOVERED_PIXEL}), got wrong while explaining the image as well as the "
        f"truth does (within {100 * identifiability.MATCH_SLACK:.0f} %: *ambiguous*, the image cannot tell), or got "
        "wrong explaining it worse (*stuck*: a local minimum). *Floor*: the truth re-rendered by the oracle against "
        f"its exact render, relative image RMSE, median / max: {floor}.", ""]


def tables(study: Summary) -> tuple[str, str]:
    """(the markdown tables, the conclusion paragraph)."""
    r = study.results
    pats = study.pattern_names
    fits = r["fits"]
    sets = [s for s in SETS if s in fits[pats[0]][START]["scores"]]
    out = header(study)
    out += ["### Each map alone (the other three known)", "",
            "Map RMSE of the start (flat normal, mean maps) and of the fit (per-pixel LM, for the normal and the "
            "roughness after a per-pixel grid search, `identifiability.search_start`; the normal also from a height "
            "field, Adam from flat), the Cramer-Rao bound at the truth (RMS over pixels) and the share of pixels it "
            "determines, the fit's pixel outcomes, and the image error it reached (median relative RMSE).", "",
            "| pattern | map | start | fit | bound | determined | pixels r/a/s | image error |",
            "|---|---|---|---|---|---|---|---|"]
    for p in pats:
        for m in MAPS:
            start = {s: v[m] for s, v in fits[p][START]["scores"].items()}
            b = r["bounds"][p][m]
            labels = [f"{m} alone"] + (["normal alone, height field"] if m == "normal" else [])
            for label in labels:
                e = fits[p][label]
                name = m if label.endswith("alone") else "normal (height field)"
                fit = {s: e["scores"][s][m] for s in sets}
                out.append(f"| {p} | {name} | {both(start, sets)} | {both(fit, sets)} | "
                           f"{both({s: b[s]['rms'] for s in sets}, sets)} | "
                           f"{both({s: b[s]['determined'] for s in sets}, sets, pct)} | {outcome_cell(e, sets)} | "
                           f"{both(e['image_error'], sets, pct)} |")
    out += ["", "### All maps together", "",
            "| pattern | fit | normal | diffuse | roughness | specular | average | pixels r/a/s | image error |",
            "|---|---|---|---|---|---|---|---|---|"]
    for p in pats:
        for label in (START, "network", "all maps", "all maps, height field", PRIOR_FIT):
            if label in fits[p]:
                e = fits[p][label]
                cells = [both({s: e["scores"][s][k] for s in sets}, sets) for k in (*MAPS, "average")]
                out.append(f"| {p} | {label} | " + " | ".join(cells) + f" | {outcome_cell(e, sets)} | "
                           f"{both(e['image_error'], sets, pct)} |")
    if "outside" in sets:
        bc = r["best_constant"]
        out.append("| - | best constant material for the outside set | " + " | ".join(
            f"- / {fmt(bc[k])}" for k in (*MAPS, "average")) + " | | |")
    out += ["", "### Which map combinations are locally determined", "",
            f"Share of pixels (both sets) where every map of the subset has a Cramer-Rao bound below {DETERMINED}, "
            "the other maps known.", "",
            "| unknown maps | parameters | " + " | ".join(pats) + " |", "|---|---|" + "---|" * len(pats)]
    weights = {"held-out": study.n_held, "outside": len(study.outside_names)}
    for subset in identifiability.map_subsets():
        row = []
        for p in pats:
            v = r["subsets"][p][",".join(subset)]
            row.append(pct(sum(v[s] * weights[s] for s in v) / sum(weights[s] for s in v)))
        out.append(f"| {' + '.join(subset)} | {identifiability.parameter_count(subset)} | " + " | ".join(row) + " |")
    out += ["", f"The whitened per-pixel Jacobian (3 x 9, encoded units): median singular values, and the share of "
            f"pixels with 0 / 1 / 2 / 3 directions determined to {DETERMINED} (singular value above "
            f"{1 / DETERMINED:.0f}).", "",
            "| pattern | set | singular values (median) | pixels with 0 / 1 / 2 / 3 determined directions |",
            "|---|---|---|---|"]
    for p in pats:
        for s, v in r["singular"][p].items():
            out.append(f"| {p} | {s} | {' / '.join(f'{x:.0f}' for x in v['median'])} | "
                       f"{' / '.join(pct(x) for x in v['rank'])} |")
    out += ["", "### Per family", "",
            "Each material's average map RMSE (the normal RMSE in the normal-alone columns), averaged over the "
            "family; held-out families by the generator's kind.", ""]
    labels = [("start", pats[0], START), ("network", "shipped", "network"), ("network + prior", "shipped", PRIOR_FIT)]
    labels += [(f"all maps, {p}", p, "all maps") for p in pats]
    labels += [(f"normal alone, {p}", p, "normal alone") for p in pats]
    labels = [x for x in labels if x[1] in fits and x[2] in fits[x[1]]]
    out += ["| family | materials | " + " | ".join(x[0] for x in labels) + " |", "|---|---|" + "---|" * len(labels)]
    for fam in dict.fromkeys(study.families):
        idx = [i for i, f in enumerate(study.families) if f == fam]
        cells = []
        for _, p, label in labels:
            key = "normal" if label == "normal alone" else "average"
            cells.append(fmt(sum(fits[p][label]["per_material"][i][key] for i in idx) / len(idx)))
        out.append(f"| {fam} | {len(idx)} | " + " | ".join(cells) + " |")
    return "\n".join(out), conclusion(study)


def conclusion(study: Summary) -> str:
    """The answer the study is for, by a stated rule: which maps a better network can win, which need a
    better pattern, and which a prior."""
    r = study.results
    fits = r["fits"]
    pats = study.pattern_names
    weights = {"held-out": study.n_held, "outside": len(study.outside_names)}

    def pooled(p: str, label: str, m: str) -> float:
        """The map's RMSE over both sets (pixel-weighted; for "average", the mean of the four)."""
        if m == "average":
            return sum(pooled(p, label, k) for k in MAPS) / len(MAPS)
        sc = fits[p][label]["scores"]
        return (sum(sc[s][m] ** 2 * weights[s] for s in sc) / sum(weights[s] for s in sc)) ** 0.5

    def share(p: str, label: str, outcome: str) -> float:
        px = fits[p][label]["pixels"]
        return sum(px[s][outcome] * weights[s] for s in px) / sum(weights[s] for s in px)

    start = {m: pooled(pats[0], START, m) for m in (*MAPS, "average")}
    alone = {m: {p: min(pooled(p, label, m) for label in (f"{m} alone", "normal alone, height field")
                        if label in fits[p] and (label.startswith(m)))
                 for p in pats} for m in MAPS}
    network, pattern, prior, lines = [], [], [], []
    for m in MAPS:
        rec = {p: alone[m][p] <= RECOVERED * start[m] for p in pats}
        best = min(pats, key=lambda p: alone[m][p])
        figures = ", ".join(f"{alone[m][p]:.3f} {p}" for p in pats)
        lines.append(f"{m} {start[m]:.3f} -> {figures}")
        if rec.get("shipped"):
            network.append(m)
            if best != "shipped" and alone[m][best] <= RECOVERED * alone[m]["shipped"]:
                pattern.append(f"{m} (to {alone[m][best]:.3f} under {best} instead of {alone[m]['shipped']:.3f})")
        elif any(rec.values()):
            pattern.append(f"{m} (recovered under {', '.join(p for p in pats if rec[p])} only)")
        else:
            prior.append(m)
    text = (f"Rule: a map is *recoverable* under a pattern when, the other three known, the fit brings its RMSE "
            f"(both sets pooled) to at most {RECOVERED}x the flat/mean start's; it *needs a better pattern* when "
            f"another pattern recovers it to at most {RECOVERED}x of what the shipped one does. Alone (start -> "
            f"best fit per pattern): {'; '.join(lines)}. So, given the other maps, a better network can win "
            f"{', '.join(network) or 'nothing'} from the shipped pattern's image; a better pattern would win "
            f"{'; '.join(pattern) or 'nothing'}; and {', '.join(prior) or 'nothing'} "
            f"{'needs' if len(prior) == 1 else 'need'} a prior, recoverable under no pattern.")
    if "normal" in prior:
        label, height = "normal alone", "normal alone, height field"
        amb = ", ".join(f"{100 * share(p, label, 'ambiguous'):.0f} % {p}" for p in pats)
        amb_h = ", ".join(f"{100 * share(p, height, 'ambiguous'):.0f} % {p}" for p in pats)
        per_pixel = {p: pooled(p, label, "normal") for p in pats}
        integrable = {p: pooled(p, height, "normal") for p in pats}
        text += (" The per-pixel normal fits explain the image (median error "
                 f"{', '.join(pct(fits[p][label]['image_error']['held-out']) for p in pats)} held-out) with wrong "
                 f"normals on {amb} of the pixels, ending at RMSE "
                 + ", ".join(f"{per_pixel[p]:.3f} {p}" for p in pats) + f" against flat's {start['normal']:.3f}; "
                 f"from a height field (integrable) the ambiguous pixels fall to {amb_h} and the RMSE is "
                 + ", ".join(f"{integrable[p]:.3f} {p}" for p in pats) + ".")
    joint = {p: [m for m in MAPS if min(pooled(p, label, m) for label in ("all maps", "all maps, height field"))
                 <= RECOVERED * start[m]] for p in pats}
    sv = {p: [v["median"][2] for v in r["singular"][p].values()] for p in pats}
    multi = {}
    for key in r["subsets"][pats[0]]:
        if "," in key:
            d = {p: sum(r["subsets"][p][key][s] * weights[s] for s in r["subsets"][p][key]) / sum(weights.values())
                 for p in pats}
            if max(d.values()) > 0.01:
                multi[key] = d
    short = {p: sum(sum(v["rank"][:3]) * weights[s] for s, v in r["singular"][p].items()) / sum(weights.values())
             for p in pats}
    text += (" Per pixel the image determines at most three numbers of nine (the Jacobian's third singular value, "
             "median: " + ", ".join(f"{p} {'/'.join(f'{x:.0f}' for x in sv[p])}" for p in pats)
             + f"; pixels with fewer than three directions determined to {DETERMINED}: "
             + ", ".join(f"{100 * short[p]:.0f} % {p}" for p in pats)
             + "); of the subsets of two or more maps only "
             + (", ".join(f"{k.replace(',', ' + ')} ({', '.join(f'{100 * v:.0f} % {p}' for p, v in d.items())})"
                          for k, d in multi.items()) or "none")
             + " are locally determined on more than 1 % of the pixels. With all maps free the fits explain the "
             "image (median error " + ", ".join(pct(fits[p]["all maps"]["image_error"]["held-out"]) for p in pats)
             + " held-out) and recover "
             + ("; ".join(f"under {p}: {', '.join(v)}" for p, v in joint.items() if v) or "no map under any pattern")
             + " (" + ", ".join(f"{p} average {pooled(p, 'all maps', 'average'):.3f}" for p in pats)
             + f" against the start's {start['average']:.3f}): whatever is not in those three numbers must come from "
             "priors and spatial context, i.e. from the network.")
    if "network" in fits.get("shipped", {}) and PRIOR_FIT in fits["shipped"]:
        gain = [f"{m} {pooled('shipped', 'network', m):.3f} -> {pooled('shipped', PRIOR_FIT, m):.3f}"
                for m in (*MAPS, "average")]
        moved = pooled("shipped", "network", "average") - pooled("shipped", PRIOR_FIT, "average")
        err = pct(fits["shipped"][PRIOR_FIT]["image_error"]["held-out"])
        text += (f" Started from the network's prediction with a Gaussian prior of {PRIOR_SIGMA} towards it, fitting "
                 f"the image (to a median error of {err}) {'barely moves' if abs(moved) < 0.01 else 'moves'} the "
                 "maps (network -> fit: " + ", ".join(gain) + ")")
        if abs(moved) < 0.01:
            text += (": the image holds little that the network left unused and a per-pixel fit could take; what "
                     "is left to win is in the priors (what the network infers from context)"
                     + (f" and, for {', '.join(m.split(' ')[0] for m in pattern)}, in the pattern" if pattern else ""))
        text += "."
    return text


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", type=int, default=32)
    p.add_argument("--count", type=int, default=12, help="held-out procedural materials")
    p.add_argument("--outside", type=int, default=None, help="only the first N outside materials (default all)")
    p.add_argument("--lm", type=int, default=12, help="Levenberg-Marquardt steps of the one-map fits")
    p.add_argument("--lm-all", type=int, default=25, help="Levenberg-Marquardt steps of the all-maps fits")
    p.add_argument("--adam", type=int, default=120, help="Adam steps of the height-field fits")
    p.add_argument("--no-network", action="store_true",
                   help="skip the network's prediction (it needs 128 x 128 exact renders)")
    p.add_argument("--patterns", nargs="+", default=list(PATTERNS), choices=PATTERNS)
    p.add_argument("--cache", default="/tmp/bench_cache")
    p.add_argument("--out", default=str(ROOT / "runs" / "identifiability"))
    p.add_argument("--no-benchmarks-md", action="store_true", help="do not write BENCHMARKS.md (trial runs)")
    p.add_argument("--from-results", default=None,
                   help="write the tables again from a results.json of an earlier run (no fitting)")
    args = p.parse_args()
    out = Path(args.out)
    if args.from_results:
        summary = Summary(**json.loads(Path(args.from_results).read_text()))
    else:
        torch.set_num_threads(1)
        start = time.perf_counter()
        study = Study(args)
        for name in study.pattern_names:
            study.run_pattern(name)
        summary = study.summary(time.perf_counter() - start)
        out.mkdir(parents=True, exist_ok=True)
        tmp = out / f".results.json.tmp-{os.getpid()}"
        tmp.write_text(json.dumps(asdict(summary), indent=1))
        os.replace(tmp, out / "results.json")
    text, concl = tables(summary)
    body = "## Identifiability: what one image tells (`benchmarks/identifiability.py`)\n\n" + text + \
        "\n\n**Conclusion.** " + concl
    print(body)
    out.mkdir(parents=True, exist_ok=True)
    (out / "tables.md").write_text(body + "\n")
    if not args.no_benchmarks_md:
        write_section(ROOT / "BENCHMARKS.md", "identifiability", body)


if __name__ == "__main__":
    main()
