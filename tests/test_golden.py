"""Golden results: a generated smoke town (every file), a smoke training's final weights
and metrics, a smoke evaluation and a smoke audit, pinned by digest (``tests/golden.json``).

A refactor keeps every digest; a change that changes results pins new ones in its own
commit, with its reason (``BEVLAB_UPDATE_GOLDEN=1 make test ARGS=tests/test_golden.py``),
and bumps ``results_version`` (the run key) so that no stored run is reused across it. A
change of the world's output must also change the world's cache key (``FORMAT_VERSION``).
"""

from __future__ import annotations

import json

import pytest

from bevlab.config import compose_config
from tests import golden
from tests.helpers import smoke_config

RESULT_CHANGED = (
    "results changed: if that is intended, bump results_version (conf/train.yaml) with its "
    "reason and pin the new digests in that commit (BEVLAB_UPDATE_GOLDEN=1)"
)


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """A temporary root whose world cache starts empty (each world generated here)."""
    return tmp_path_factory.mktemp("golden")


@pytest.fixture(scope="module")
def trained(fresh):
    """A 4-step RendBEV training on the smoke profile (its world generated fresh)."""
    from bevlab.jobs import train

    run = fresh / "run"
    run.mkdir()
    train(smoke_config(fresh, cache=f"{fresh}/cache"), run)
    return run


@pytest.mark.parametrize("dataset", ["synthetic_nuscenes", "synthetic_kitti360"])
def test_a_smoke_town_is_pinned_file_by_file(fresh, dataset):
    from bevlab.jobs import build_job
    from bevlab.world.spec import FORMAT_VERSION

    cfg = smoke_config(fresh, [f"dataset={dataset}"], cache=f"{fresh}/cache")
    dm = build_job(cfg).datamodule
    dm.prepare_data()
    world = dm.root
    files = golden.file_digests(world)
    measured = {
        "cache_key": world.name,
        "format_version": FORMAT_VERSION,
        "files": len(files),
        "digest": golden.combined(files),
    }
    pinned = (
        json.loads(golden.GOLDEN.read_text()).get(dataset, {}).get("values", {})
        if golden.GOLDEN.is_file()
        else {}
    )
    if not golden.UPDATE and pinned.get("cache_key") == world.name:
        assert pinned.get("digest") == measured["digest"], (
            f"{dataset}: the world's output changed but its cache key {world.name} did not: "
            f"bump FORMAT_VERSION (bevlab/world/spec.py) so that no cached world of the old "
            f"output is read, then pin the new digests (BEVLAB_UPDATE_GOLDEN=1)"
        )
    golden.check(dataset, measured, "the world changed: pin it in a commit that says why")


def test_a_smoke_training_is_pinned(trained):
    metrics = json.loads((trained / "metrics.json").read_text())
    digests = {
        "weights": golden.weights_digest(trained / "checkpoints" / "last.ckpt"),
        "metrics": golden.json_digest(golden.result_entries(metrics)),
        "counts": golden.json_digest(json.loads((trained / "counts.json").read_text())),
    }
    golden.check("training", golden.result_entries(metrics), RESULT_CHANGED, digests)


def test_a_smoke_evaluation_is_pinned(trained, fresh):
    from bevlab.jobs import evaluate_job

    cfg = compose_config(
        "eval",
        [
            "profile=smoke",
            f"paths.output_dir={fresh}/out",
            f"paths.cache_dir={fresh}/cache",
            f"ckpt_path={trained / 'checkpoints' / 'last.ckpt'}",
        ],
    )
    out = fresh / "eval"
    out.mkdir()
    metrics = evaluate_job(cfg, out)
    digests = {
        "metrics": golden.json_digest(golden.result_entries(metrics)),
        "counts": golden.json_digest(json.loads((out / "counts.json").read_text())),
    }
    golden.check("evaluation", golden.result_entries(metrics), RESULT_CHANGED, digests)


def test_a_smoke_audit_is_pinned(fresh):
    from bevlab.audit.__main__ import main as audit_main

    overrides = [
        "profile=smoke", f"paths.root_dir={fresh}", f"paths.cache_dir={fresh}/cache",
        "audit.samples=3", "audit.optimum_samples=2", "audit.optimum_steps=2",
        "audit.progress=false", "audit.name=golden",
    ]  # fmt: skip
    assert audit_main(overrides) == 0
    res = json.loads((fresh / "reports" / "audit" / "golden" / "audit.json").read_text())
    golden.check("audit", res["summary"], RESULT_CHANGED, {"audit": golden.json_digest(res)})
