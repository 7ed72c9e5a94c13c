"""``svbrdf-deepen``: a training checkpoint with more NAFNet blocks, or wider ones, that computes the
same function (reconstruct/deepen.py), for ``svbrdf-train --resume`` with a config whose [network]
has them."""

from __future__ import annotations

import sys

from cli.common import Parser, non_negative_int, run, writable_file

EXAMPLE = """example:
  svbrdf-deepen --checkpoint runs/shipped_v2/checkpoint.pt --config configs/experiments/deeper.toml \\
      --out runs/deeper/checkpoint.pt
      writes the checkpoint for the config's [network] (only enc_blocks, middle_blocks,
      dec_blocks, dw_expand and ffn_expand may grow); then svbrdf-train --config
      configs/experiments/deeper.toml --resume goes on from the same step with the same outputs.
"""


def build_parser() -> Parser:
    p = Parser(prog="svbrdf-deepen", description="Add identity NAFNet blocks, or hidden channels "
               "that the output ignores at first, to a training checkpoint's network (same outputs), for a config "
               "with more blocks or larger expansions.", epilog=EXAMPLE)
    p.add_argument("--checkpoint", required=True, help="the svbrdf-train checkpoint to deepen")
    p.add_argument("--config", required=True, help="the svbrdf-train config whose [network] the result is for")
    p.add_argument("--out", required=True, type=writable_file, help="the checkpoint file to write")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the new weights")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)

    def body() -> int:
        from reconstruct.deepen import grown_checkpoint
        from reconstruct.model import CHECKPOINT_FORMAT, safe_load, safe_save
        from reconstruct.train_config import load_config

        config = load_config(args.config)
        data = safe_load(args.checkpoint, CHECKPOINT_FORMAT)
        out = grown_checkpoint(data, config.network, args.seed)
        safe_save(out, args.out)
        before = sum(v.numel() for v in data["net"].values())
        after = sum(v.numel() for v in out["net"].values())
        net = out["net_config"]
        print(f"{args.out}: step {out['step']}, network {net['enc_blocks']} / {net['middle_blocks']} / "
              f"{net['dec_blocks']} blocks, expansions {net['dw_expand']} / {net['ffn_expand']}, "
              f"{before:,} -> {after:,} weights")
        return 0

    return run("svbrdf-deepen", body)
