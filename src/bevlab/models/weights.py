"""Loading a network's weights from a Lightning checkpoint (``state_dict`` keys prefixed by
the task's attribute: ``model.*`` for a BEV network, ``field.*`` for a density field)."""

from __future__ import annotations

from pathlib import Path

import torch


def load_prefixed_weights(
    module: torch.nn.Module, path: str | Path, prefix: str, what: str
) -> None:
    """Load the ``prefix``-ed weights of a Lightning checkpoint (``state_dict`` keys such as
    ``model.*``) into ``module``; a missing or an unexpected key, or a shape mismatch, is a
    ValueError naming the file, ``what`` did not match, and the keys."""
    state = torch.load(path, map_location="cpu", weights_only=True)
    state = state.get("state_dict", state)
    loaded = {k[len(prefix) :]: v for k, v in state.items() if k.startswith(prefix)}
    own = module.state_dict()
    missing = [k for k in own if k not in loaded]
    unexpected = [k for k in loaded if k not in own]
    shapes = [
        f"{k} {tuple(loaded[k].shape)} vs {tuple(v.shape)}"
        for k, v in own.items()
        if k in loaded and loaded[k].shape != v.shape
    ]
    if missing or unexpected or shapes:
        raise ValueError(
            f"{path}: {what}: missing {missing[:5]}, unexpected {unexpected[:5]}, shape "
            f"(checkpoint vs model) {shapes[:5]} ({len(missing)} missing, "
            f"{len(unexpected)} unexpected, {len(shapes)} shapes)"
        )
    module.load_state_dict(loaded)
