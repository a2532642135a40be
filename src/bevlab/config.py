"""Config helpers: OmegaConf resolvers used by ``bevlab/conf``, the run key, the
run-directory check and the check of an integer setting."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

# bevlab's Hydra config tree, inside the package (Hydra's pkg://bevlab.conf)
CONF_DIR = Path(__file__).resolve().parent / "conf"

# keys that may differ between a run and its resumption (they do not change results;
# a compiled forward or loss computes what the eager one does, up to float rounding;
# trainer.branches only adds the checkpoints shorter budgets branch from), and
# the names of the experiment and of the Hydra task: two experiments that compute the same
# are one run
VOLATILE = (
    "experiment",
    "task_name",
    "trainer.progress_bar",
    "data.num_workers",
    "data.gen_workers",
    "paths",
    "model.compile",
    "loss.compile",
    "trainer.keep_freed_memory",
    "trainer.branches",
)


def compose_config(name: str, overrides) -> DictConfig:
    """``conf/<name>.yaml`` composed with Hydra's compose API and ``overrides`` (the
    resolvers registered): the config an entry point of that name would get."""
    from hydra import compose, initialize_config_dir

    register_resolvers()
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF_DIR)):
        return compose(name, overrides=list(overrides))


def short_hash(text: str) -> str:
    """A short stable name of ``text`` (10 hex digits of its SHA-1)."""
    return hashlib.sha1(text.encode()).hexdigest()[:10]


def run_key(*, _root_: DictConfig) -> str:
    """The ``${run_key:}`` resolver of ``hydra.run.dir``: ``config_hash`` of the job's
    config (``_root_`` without its ``hydra`` node), the name sweeps and the report give
    the same run."""
    job = OmegaConf.masked_copy(_root_, [k for k in _root_ if k != "hydra"])
    return config_hash(job)


def register_resolvers() -> None:
    if not OmegaConf.has_resolver("run_key"):
        OmegaConf.register_new_resolver("run_key", run_key)


def without_locations(node, locations: dict[str, str]):
    """``node`` (a resolved config's container) with every string that is, or lies under,
    one of ``locations`` (a folder -> its name, e.g. ``<paths.cache_dir>``) spelt by that
    name: the same run wherever its folders are (an absolute or a relative spelling, a
    moved cache, a finetune's ``init_ckpt`` in a moved store)."""
    if isinstance(node, dict):
        return {k: without_locations(v, locations) for k, v in node.items()}
    if isinstance(node, list):
        return [without_locations(v, locations) for v in node]
    if isinstance(node, str):
        for folder, name in locations.items():
            if node == folder or node.startswith(folder.rstrip("/") + "/"):
                return name + node[len(folder.rstrip("/")) :]
    return node


def result_defining(cfg: DictConfig) -> dict:
    """The resolved config without the keys that do not change results (``VOLATILE``),
    its folders (``paths.*``, and every value under one of them) by name, not location."""
    d = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(d, dict)
    folders = {
        spelling: f"<paths.{k}>"
        for k, v in (d.get("paths") or {}).items()
        if isinstance(v, str)
        for spelling in {v, os.path.normpath(v), str(Path(v).resolve())} - {"", ".", "/"}
    }
    # the longest spelling names a value first (cache_dir lies under data_dir, under root_dir)
    d = without_volatile(
        without_locations(d, dict(sorted(folders.items(), key=lambda kv: -len(kv[0]))))
    )
    if isinstance(d.get("stages"), dict):
        base = {k: v for k, v in d.items() if k not in ("stages", "pretrained_ckpt")}
        d["stages"] = {name: stage_delta(base, o or {}) for name, o in d["stages"].items()}
    return d


def without_volatile(d: dict) -> dict:
    """``d`` (a resolved config's container) without its ``VOLATILE`` keys, in place."""
    for key in VOLATILE:
        node = d
        *parents, leaf = key.split(".")
        for p in parents:
            node = node.get(p, {})
        node.pop(leaf, None)
    return d


def with_stage_overrides(node: DictConfig, overrides) -> DictConfig:
    """``node`` with a recipe stage's overrides (dotted or nested keys) applied, in place."""
    for key, value in overrides.items():
        OmegaConf.update(node, key, value, force_add=True)
    return node


def leaves(node: dict, prefix: str = "") -> dict:
    """A nested dict's leaves by dotted path (a list or an empty dict is one leaf)."""
    out = {}
    for k, v in node.items():
        if isinstance(v, dict) and v:
            out.update(leaves(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def stage_delta(base: dict, overrides: dict) -> dict:
    """What a recipe stage's ``overrides`` change in ``base`` (the recipe's config without
    its stages), applied as ``jobs.stages.stage_config`` applies them (``with_stage_overrides``), by dotted path: equal
    for overrides that train the same stage however they are spelt (nested or dotted, or
    restating a value the stage has anyway); the ``VOLATILE`` keys left out."""
    stage = OmegaConf.to_container(with_stage_overrides(OmegaConf.create(base), overrides))
    assert isinstance(stage, dict)
    before, after = leaves(base), leaves(without_volatile(stage))
    changed = {p: v for p, v in after.items() if p not in before or before[p] != v}
    changed.update({p: "<removed>" for p in before.keys() - after.keys()})
    return dict(sorted(changed.items()))


def config_hash(cfg: DictConfig) -> str:
    """A short name for what a run computes: equal for configs that train the same thing,
    however they were composed (e.g. a sweep's ``ablation/pose_noise=none`` and the default)."""
    return short_hash(json.dumps(result_defining(cfg), sort_keys=True, default=str))


def check_same_run(cfg: DictConfig, saved: Path) -> None:
    """Refuse to resume a run directory whose saved config differs from ``cfg`` (e.g. the
    code or a config file changed since): resuming would mix two experiments."""
    if not saved.is_file():
        return
    keep = (
        "restore it, or move the folder away to start over (its checkpoints stay in it: "
        "deleting the folder would delete them)"
    )
    try:
        loaded = OmegaConf.load(saved)
    except Exception as e:  # yaml's scanner/parser errors and OmegaConf's
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ValueError(
            f"{saved}: the run's saved config is unreadable ({first}); {keep}"
        ) from None
    if not isinstance(loaded, DictConfig) or not loaded:
        raise ValueError(f"{saved}: the run's saved config is empty or not a mapping; {keep}")
    old, new = result_defining(loaded), result_defining(cfg)
    if old != new:
        diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        raise ValueError(
            f"{saved.parent}: holds a run of another configuration (differs in {diff}); "
            f"delete the folder to start over, or change an override to get a new run directory"
        )


def check_integer(key: str, value, least: int, optional: bool = False) -> None:
    """ValueError naming the config ``key`` unless ``value`` is an integer (not a bool)
    >= ``least``, or None when ``optional`` (null: the setting's "all" or "off")."""
    if optional and value is None:
        return
    if not isinstance(value, int) or isinstance(value, bool) or value < least:
        expected = f"an integer >= {least}" + (" or null" if optional else "")
        raise ValueError(f"{key}: expected {expected}, got {value!r}")
