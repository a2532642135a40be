"""OmegaConf resolvers used by conf/ (registered by the entry points before composing)."""

from __future__ import annotations

import hashlib

from omegaconf import OmegaConf


def overrides_hash(overrides: str) -> str:
    """A short stable name for a run's overrides: 'default' when there are none."""
    return "default" if not overrides else hashlib.sha1(overrides.encode()).hexdigest()[:10]


def register_resolvers() -> None:
    if not OmegaConf.has_resolver("overrides_hash"):
        OmegaConf.register_new_resolver("overrides_hash", overrides_hash)
