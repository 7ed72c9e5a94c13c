"""A training checkpoint with a deeper network that computes the same function (issue 15: is the
shipped network too small for the data it sees?).

NAFNet's blocks start as the identity (``beta = gamma = 0``, :class:`reconstruct.network.NAFBlock`),
so blocks appended to a stage (an encoder level, the middle, a decoder level) leave the network's
output unchanged: a run can continue from its checkpoint with more capacity and no setback, and an
arm with the deeper network beside the same run without it asks whether capacity limits it.

:func:`deepened_checkpoint` keeps every existing weight (by name), its moving average and its Adam
moments; the new blocks' weights are drawn as a fresh network's (seeded) and their Adam moments start
at zero (Adam's per-parameter step count starts them as it starts any parameter). Only block counts
may grow; everything else in the network's configuration must stay, and no count may shrink.
"""

from __future__ import annotations

import copy

import torch

from svbrdf_base.errors import InputError

from .network import SVBRDFNet

BLOCK_COUNTS = ("enc_blocks", "middle_blocks", "dec_blocks")


def _check_deepening(old: dict, new: dict) -> None:
    for key in sorted(set(old) | set(new)):
        if key in BLOCK_COUNTS:
            continue
        if old.get(key) != new.get(key):
            raise InputError(f"deepen: only block counts may change, and {key} differs ({old.get(key)!r} -> "
                             f"{new.get(key)!r})")
    for key in ("enc_blocks", "dec_blocks"):
        if len(old[key]) != len(new[key]) or any(b < a for a, b in zip(old[key], new[key], strict=True)):
            raise InputError(f"deepen: {key} {new[key]} must keep {old[key]}'s levels and not shrink any")
    if new["middle_blocks"] < old["middle_blocks"]:
        raise InputError(f"deepen: middle_blocks {new['middle_blocks']} is fewer than {old['middle_blocks']}")


def deepened_checkpoint(data: dict, network: dict, seed: int = 0) -> dict:
    """``data`` (an ``svbrdf-train`` checkpoint's contents) for the network configuration
    ``network``: the same blocks, plus the new (identity) ones. InputError where ``network`` is not
    a deepening of the checkpoint's (module docstring)."""
    old_config = dict(data["net_config"])
    new_config = {**old_config, **network}
    _check_deepening(old_config, new_config)
    old_net = SVBRDFNet(**old_config)
    torch.manual_seed(seed)
    new_net = SVBRDFNet(**new_config)
    old_names = [name for name, _ in old_net.named_parameters()]
    new_names = [name for name, _ in new_net.named_parameters()]
    missing = set(old_names) - set(new_names)
    if missing:
        raise InputError(f"deepen: the new network lacks {sorted(missing)[0]}")
    out = copy.copy(data)
    out["net_config"] = new_net.config()
    if isinstance(data.get("config"), dict):  # the run settings it was saved under, with the new network
        out["config"] = {**data["config"], "network": new_net.config()}
    for key in ("net", "ema_net"):
        if not data.get(key):
            continue
        state = new_net.state_dict()
        unexpected = set(data[key]) - set(state)
        if unexpected:
            raise InputError(f"deepen: the checkpoint's {key} has {sorted(unexpected)[0]}, which the network lacks")
        state.update(data[key])
        out[key] = state
    opt = data["opt_net"]
    old_index = {name: k for k, name in enumerate(old_names)}
    state = {new_k: opt["state"][old_index[name]] for new_k, name in enumerate(new_names)
             if name in old_index and old_index[name] in opt["state"]}
    groups = [dict(group) for group in opt["param_groups"]]
    if len(groups) != 1:
        raise InputError(f"deepen: expected one optimiser parameter group, got {len(groups)}")
    groups[0]["params"] = list(range(len(new_names)))
    out["opt_net"] = {"state": state, "param_groups": groups}
    return out
