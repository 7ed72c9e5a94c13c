"""``svbrdf-train``: train the reconstruction network and the light pattern together."""

from __future__ import annotations

import os
import sys

from cli.common import Parser, Progress, non_negative_int, positive_float, positive_int, run

EXAMPLE = """example:
  svbrdf-train --config configs/shipped.toml --out runs/shipped
  svbrdf-train --out runs/try --steps 200 --size 64 --batch 4
  svbrdf-train --out runs/try --resume            # continue from runs/try/checkpoint.pt
  torchrun --nproc-per-node 2 -m cli.svbrdf_train --out runs/ddp --steps 100
  svbrdf-train --config configs/paper.toml --device cuda --out runs/paper
  svbrdf-train --config configs/paper.toml --device cuda --renderer oracle --workers 8 --out runs/paper
  svbrdf-train --print-config > my.toml
"""


def build_parser() -> Parser:
    p = Parser(prog="svbrdf-train", description="Jointly train the SVBRDF network and the light "
               "pattern on images rendered online (the paper's Eq. 3).", epilog=EXAMPLE)
    p.add_argument("--config", help="TOML file of settings (see --print-config)")
    p.add_argument("--print-config", action="store_true", help="print the settings (defaults + file) and exit")
    p.add_argument("--out", help="output folder: checkpoints, model.pt, pattern.png/.exr, logs")
    p.add_argument("--steps", type=positive_int, help="total training steps")
    p.add_argument("--size", type=positive_int, help="map resolution")
    p.add_argument("--batch", type=positive_int, help="global batch size")
    p.add_argument("--pattern", help="learned | constant | linear | step | point | picked:PATH")
    p.add_argument("--seed", type=int, help="random seed")
    p.add_argument("--device", help="auto | cpu | cuda | cuda:N: where the network, critic, losses and pattern "
                   "live (auto: CUDA if available; under torchrun cuda is the rank's LOCAL_RANK GPU)")
    p.add_argument("--renderer", help="opencl | oracle: the OpenCL op on the host's OpenCL device (default; "
                   "LTCRENDER_DEVICE picks the device) or the torch oracle on --device")
    p.add_argument("--workers", type=non_negative_int, help="data worker processes making the next batches "
                   "(0: in the training process; the batches are the same for any number)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt if present")
    p.add_argument("--time-limit", type=positive_float, metavar="MINUTES", help="stop after this many minutes "
                   "of this call, on a validated and checkpointed step (for comparisons at equal wall clock; "
                   "--resume continues)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)

    def body() -> int:
        from reconstruct import training

        overrides = {"out": args.out, "steps": args.steps, "size": args.size, "batch": args.batch,
                     "pattern": args.pattern, "seed": args.seed, "device": args.device,
                     "renderer": args.renderer, "workers": args.workers}
        config = training.load_config(args.config, overrides)
        if args.print_config:
            sys.stdout.write(config.to_toml())
            return 0
        bar = Progress("training", config.steps, "steps", every=30.0)
        quiet = int(os.environ.get("RANK", "0")) != 0  # under torchrun rank 0 alone reports

        def progress(step: int, total: int, row: dict) -> None:
            if quiet:
                return
            bar.update(step)
            if "validation" in row:
                v = row["validation"]
                sys.stderr.write(f"step {step}: validation RMSE normal {v['normal']:.4f} diffuse {v['diffuse']:.4f} "
                                 f"roughness {v['roughness']:.4f} specular {v['specular']:.4f} "
                                 f"average {v['average']:.4f}\n")

        limit = None if args.time_limit is None else 60.0 * args.time_limit
        trainer = training.train(config, resume=args.resume, progress=progress, time_limit=limit)
        if trainer.rank == 0:
            split = training.timing_split(trainer)
            print(f"trained {trainer.step} steps; seconds per step: "
                  + ", ".join(f"{k} {v:.3f}" for k, v in split.items()))
            if trainer.step < config.steps:
                print(f"stopped at the time limit, step {trainer.step} of {config.steps}; --resume continues")
            print(f"wrote {config.out}/model.pt, checkpoint.pt, pattern.png, log.csv, validation.csv")
        return 0

    return run("svbrdf-train", body)


if __name__ == "__main__":
    sys.exit(main())
