"""A training checkpoint with a larger network that computes the same function (issue 15: is the
shipped network too small for the data it sees?): deeper (more blocks) or wider inside its blocks
(larger hidden expansions), or both.

Deeper: NAFNet's blocks start as the identity (``beta = gamma = 0``, :class:`reconstruct.network.NAFBlock`),
so blocks appended to a stage (an encoder level, the middle, a decoder level) leave the network's
output unchanged.

Wider: ``dw_expand`` and ``ffn_expand`` set how many hidden channels each block's two branches
have (``c * expand``, which the SimpleGate halves). A block's old hidden channels keep their weights
and their pairing in the gate (channel i of the first half with channel i of the second: the old
halves go to the start of the new halves), the new ones draw a fresh network's weights, and every
layer reading the hidden channels (the attention's 1x1 conv, ``conv3``, ``conv5``) gives the new
ones zero weight: they add nothing to the output until training moves those weights, which their
gradient does from the first step. The layer norms sit before the expansions, so nothing they
normalise changes.

Either way a run continues from its checkpoint with more capacity and no setback, and an arm with
the larger network beside the same run without it asks whether capacity limits it.

:func:`grown_checkpoint` keeps every existing weight (by name, in place within a widened tensor),
its moving average and its Adam moments; new weights are drawn as a fresh network's (seeded), and
their Adam moments start at zero (a new tensor's step count starts too, as for any parameter;
within a widened tensor the count is the tensor's, which Adam's ``beta2 = 0.9`` here makes harmless:
the new entries' first steps are smaller than the rate, not larger). Only block counts and the two
expansions may grow; everything else in the network's configuration must stay, and nothing may
shrink.
"""

from __future__ import annotations

import copy

import torch

from svbrdf_base.errors import InputError

from .network import SVBRDFNet

BLOCK_COUNTS = ("enc_blocks", "middle_blocks", "dec_blocks")
EXPANSIONS = ("dw_expand", "ffn_expand")
# A block's layers whose output channels feed a SimpleGate (each half's first channels are the old ones)
GATED_LAYERS = ("conv1", "conv2", "conv4")


def _check_growth(old: dict, new: dict) -> None:
    for key in sorted(set(old) | set(new)):
        if key in BLOCK_COUNTS + EXPANSIONS:
            continue
        if old.get(key) != new.get(key):
            raise InputError(f"deepen: only block counts and expansions may change, and {key} differs "
                             f"({old.get(key)!r} -> {new.get(key)!r})")
    for key in ("enc_blocks", "dec_blocks"):
        if len(old[key]) != len(new[key]) or any(b < a for a, b in zip(old[key], new[key], strict=True)):
            raise InputError(f"deepen: {key} {new[key]} must keep {old[key]}'s levels and not shrink any")
    for key in ("middle_blocks", *EXPANSIONS):
        if new[key] < old[key]:
            raise InputError(f"deepen: {key} {new[key]} is less than {old[key]}")


def _old_indices(name: str, old_shape: torch.Size, new_shape: torch.Size) -> list[torch.Tensor]:
    """Per dimension of the new tensor ``name``, the indices the old tensor's entries go to."""
    parts = name.split(".")
    layer = parts[-3] if parts[-2].isdigit() else parts[-2]  # "...sca.1.weight": the attention's conv
    indices = []
    for dim, (old, new) in enumerate(zip(old_shape, new_shape, strict=True)):
        if old != new and dim == 0 and layer in GATED_LAYERS:
            half_old, half_new = old // 2, new // 2
            indices.append(torch.cat([torch.arange(half_old), half_new + torch.arange(half_old)]))
        else:
            indices.append(torch.arange(old))
    return indices


def _placed(name: str, old: torch.Tensor, fill: torch.Tensor, zero_new_inputs: bool) -> torch.Tensor:
    """``fill`` (the new tensor's shape) with ``old``'s entries put in place (:func:`_old_indices`);
    with ``zero_new_inputs``, a weight's new input channels (dimension 1) zeroed first, so that the
    layer ignores the new hidden channels."""
    if old.shape == fill.shape:
        return old.clone()
    if old.dim() != fill.dim() or any(a > b for a, b in zip(old.shape, fill.shape, strict=True)):
        raise InputError(f"deepen: {name} cannot grow from {list(old.shape)} to {list(fill.shape)}")
    out = fill.clone()
    if zero_new_inputs and out.dim() > 1 and old.shape[1] != out.shape[1]:
        out[:, old.shape[1]:] = 0
    out[torch.meshgrid(*_old_indices(name, old.shape, out.shape), indexing="ij")] = old
    return out


def grown_checkpoint(data: dict, network: dict, seed: int = 0) -> dict:
    """``data`` (an ``svbrdf-train`` checkpoint's contents) for the network configuration
    ``network``: the same weights, grown in place, plus the new ones (module docstring).
    InputError where ``network`` is not a deepening or widening of the checkpoint's."""
    old_config = dict(data["net_config"])
    new_config = {**old_config, **network}
    _check_growth(old_config, new_config)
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
    fresh = new_net.state_dict()
    for key in ("net", "ema_net"):
        if not data.get(key):
            continue
        unexpected = set(data[key]) - set(fresh)
        if unexpected:
            raise InputError(f"deepen: the checkpoint's {key} has {sorted(unexpected)[0]}, which the network lacks")
        out[key] = {**fresh, **{name: _placed(name, value, fresh[name], zero_new_inputs=True)
                                for name, value in data[key].items()}}
    opt = data["opt_net"]
    old_index = {name: k for k, name in enumerate(old_names)}
    state = {}
    for new_k, name in enumerate(new_names):
        if name not in old_index or old_index[name] not in opt["state"]:
            continue
        moments = dict(opt["state"][old_index[name]])
        for moment in ("exp_avg", "exp_avg_sq"):
            if moment in moments:
                moments[moment] = _placed(name, moments[moment], torch.zeros_like(fresh[name]), zero_new_inputs=False)
        state[new_k] = moments
    groups = [dict(group) for group in opt["param_groups"]]
    if len(groups) != 1:
        raise InputError(f"deepen: expected one optimiser parameter group, got {len(groups)}")
    groups[0]["params"] = list(range(len(new_names)))
    out["opt_net"] = {"state": state, "param_groups": groups}
    return out
