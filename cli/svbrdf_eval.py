"""``svbrdf-eval``: figures of a trained model on ground-truth materials, and the paper's Fig. 5
capture-perturbation sweep."""

from __future__ import annotations

import sys

from cli.common import Parser, Progress, non_negative_list, positive_int, run

EXAMPLE = """examples:
  svbrdf-eval procedural:8 --out runs/eval_shipped                 # 8 held-out procedural materials
  svbrdf-eval materials/ --out runs/eval --renderer ltc --size 128  # folders of maps and/or strip PNGs
  svbrdf-eval procedural:8 --perturb --out runs/perturb_shipped     # Fig. 5: error against perturbations
  svbrdf-eval procedural:8 --perturb --renderer exact --out runs/p  # the same with exact-rendered inputs
  svbrdf-eval procedural:4 --perturb --tilt 0,5,10 --shift 0,0.05 --intensity 0,0.2 --out runs/p

FOLDER is procedural:N, one material folder (normal.png diffuse.png roughness.png specular.png
and/or maps.exr), one Deschaintre et al. 2018 strip PNG (its maps; the photo is not used), or a
folder of such sub-folders and strips. Writes results.md, results.csv and grid.png into --out;
with --perturb, perturb.csv and perturb.png instead. Perturbation values are the sigmas of the
normal distributions the perturbations are drawn from (the paper's Fig. 5): screen tilt about x
and y in degrees, screen shift in x and y as a fraction of the screen size l, and a relative
intensity bias.
"""


def build_parser() -> Parser:
    from reconstruct.evaluation import DEFAULT_PERTURB_VALUES, RENDERERS

    def default(kind: str) -> str:
        return ",".join(f"{v:g}" for v in DEFAULT_PERTURB_VALUES[kind])

    p = Parser(prog="svbrdf-eval", description="Evaluate a trained model on ground-truth materials: map RMSE, "
               "re-render RMSE, SSIM and a comparison grid; or the capture-perturbation sweep.", epilog=EXAMPLE)
    p.add_argument("folder", metavar="FOLDER", help="materials: procedural:N, a folder, or a strip PNG")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--model", help="model file (default: the model shipped with the package)")
    p.add_argument("--renderer", choices=RENDERERS, default=None,
                   help="renderer of the inputs (and re-renders): default exact for the evaluation, ltc for "
                   "--perturb (the exact one costs minutes per glossy 128^2 material on 2 busy cores)")
    p.add_argument("--size", type=positive_int, help="map resolution (default: the model's training size)")
    p.add_argument("--limit", type=positive_int, help="evaluate only the first N materials")
    p.add_argument("--grid-rows", type=positive_int, default=16, help="materials drawn in grid.png (default 16)")
    p.add_argument("--perturb", action="store_true", help="run the capture-perturbation sweep (Fig. 5)")
    p.add_argument("--tilt", type=non_negative_list, default=None,
                   help=f"tilt sigmas, degrees (default {default('tilt')})")
    p.add_argument("--shift", type=non_negative_list, default=None,
                   help=f"shift sigmas, fractions of l (default {default('shift')})")
    p.add_argument("--intensity", type=non_negative_list, default=None,
                   help=f"relative intensity bias sigmas (default {default('intensity')})")
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbation draws (default 0)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)

    def body() -> int:
        from reconstruct import evaluation, load_model
        from svbrdf_base.fileio import check_output_folder

        # Fail before any long work, but create the folder only when the results are written.
        out = check_output_folder(args.out)
        model = load_model(args.model)
        # the sweep measures sensitivity to the capture: many renders, so the online renderer by default
        renderer = args.renderer or ("ltc" if args.perturb else "exact")
        size = args.size or int(model.info.get("size", 128))
        found = evaluation.find_materials(args.folder)[:args.limit]
        materials = [evaluation.Material(name, evaluation.load_one(source, size), source) for name, source in found]
        sys.stderr.write(f"svbrdf-eval: {len(found)} material(s) at {size} x {size}, {renderer} renderer\n")
        if args.perturb:
            values = {k: getattr(args, k) or evaluation.DEFAULT_PERTURB_VALUES[k] for k in ("tilt", "shift",
                                                                                            "intensity")}
            renders = len(materials) * len({(k, v) if v else 0 for k, vs in values.items() for v in vs})
            bar = Progress("perturbation sweep", renders, "renders", every=10.0)
            sweep = evaluation.perturb_sweep(model, materials, renderer, values, args.seed,
                                             lambda done, total: bar.update(done))
            paths = evaluation.write_perturb(sweep, out)
            for r in sweep.rows:
                print(f"{r['kind']:9s} sigma {r['value']:g}: average map RMSE {r['average']:.4f} "
                      f"(normal {r['normal']:.4f}, diffuse {r['diffuse']:.4f}, roughness {r['roughness']:.4f}, "
                      f"specular {r['specular']:.4f})")
        else:
            bar = Progress("evaluation", 2 * len(materials), "renders", every=10.0)
            ev = evaluation.evaluate(model, materials, renderer, lambda done, total: bar.update(done))
            paths = evaluation.write_evaluation(ev, out, title=args.folder, max_rows=args.grid_rows)
            m = ev.mean
            print(f"mean over {len(ev.rows)} materials: map RMSE normal {m['normal']:.4f} diffuse {m['diffuse']:.4f} "
                  f"roughness {m['roughness']:.4f} specular {m['specular']:.4f} average {m['average']:.4f}; "
                  f"re-render RMSE {m['render_rmse']:.4f} (rel. {m['render_rel']:.4f}), SSIM {m['ssim_render']:.4f}")
        print("wrote " + ", ".join(str(p) for p in paths))
        return 0

    return run("svbrdf-eval", body)


if __name__ == "__main__":
    sys.exit(main())
