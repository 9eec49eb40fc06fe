"""Weight bundles (docs/algorithm.md §5.6): how networks are packed for actors and the planner, and rebuilt.

Tensors are named ``<module>.<state-dict key>``; ``actor`` = {hi_actor, lo_actor, phi} (or
{flat_actor}), ``planner`` = {phi, v, rnd_predictor, rnd_target}. Bundles travel as safetensors
(:func:`lesc_core.wire.messages.encode_weights`), never pickled.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch
from torch import nn

# The one place that names bundles and the modules inside them (issue 9); every packer and loader uses these.
ACTOR, PLANNER, LOW = "actor", "planner", "low"
"""Bundle names: ``weights/<name>`` and ``WeightsHeader.bundle``."""
HI_ACTOR, LO_ACTOR, FLAT_ACTOR = "hi_actor", "lo_actor", "flat_actor"
PHI, VALUE, RND_PREDICTOR, RND_TARGET = "phi", "v", "rnd_predictor", "rnd_target"
MODULES = {ACTOR: (HI_ACTOR, LO_ACTOR, PHI), PLANNER: (PHI, VALUE, RND_PREDICTOR, RND_TARGET), LOW: (LO_ACTOR,)}
"""The modules of each bundle (the flat-sac actor bundle holds ``FLAT_ACTOR`` alone)."""


def pack(modules: Mapping[str, nn.Module | Mapping[str, torch.Tensor]]) -> dict[str, np.ndarray]:
    """``{"phi": net, ...}`` → flat ``{"phi.0.weight": array, ...}`` of float32 numpy arrays."""
    out: dict[str, np.ndarray] = {}
    for prefix, mod in modules.items():
        state = mod.state_dict() if isinstance(mod, nn.Module) else mod
        for key, tensor in state.items():
            out[f"{prefix}.{key}"] = tensor.detach().cpu().float().numpy()
    return out


def unpack(tensors: Mapping[str, np.ndarray], prefix: str) -> dict[str, torch.Tensor]:
    """The state dict of module ``prefix`` inside a packed bundle."""
    p = prefix + "."
    out = {k[len(p) :]: torch.from_numpy(np.array(v)) for k, v in tensors.items() if k.startswith(p)}
    if not out:
        raise KeyError(f"bundle has no tensors for module {prefix!r}")
    return out


def load_into(module: nn.Module, tensors: Mapping[str, np.ndarray], prefix: str) -> nn.Module:
    """Load module ``prefix`` of a bundle into ``module`` (strict) and put it in eval mode."""
    module.load_state_dict(unpack(tensors, prefix), strict=True)
    module.eval()
    return module
