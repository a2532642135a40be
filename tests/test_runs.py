"""The run store (``bevlab.runs``): one directory per run key for ``bevlab-train``, the
report, the sweeps and the recipes' shared stages; records exported and reused."""

from __future__ import annotations

import json
import shutil

import pytest

from bevlab import runs
from bevlab.jobs import shared_stage_dir, stage_config
from bevlab.report import matrix, tables
from bevlab.sweep.trial import compose_train
from tests.helpers import run_entry, smoke_cache, smoke_config


def _common(tmp_path) -> list[str]:
    return [
        "dataset=synthetic_nuscenes",
        "profile=smoke",
        f"paths.output_dir={tmp_path}/out",
        f"paths.cache_dir={smoke_cache()}",
    ]


def test_a_run_made_by_bevlab_train_is_reused_by_the_report_and_rebuilt_from_its_record(
    tmp_path, monkeypatch, capsys
):
    common = _common(tmp_path)
    rendbev = compose_train(["+experiment=nuscenes_rendbev", *common])
    code, err, out = run_entry(
        "train", ["+experiment=nuscenes_rendbev", *common], monkeypatch, capsys
    )
    assert code == 0, err
    # the run ends with its job's budget ladder: this one rung, no 2N run yet
    steps = rendbev.trainer.max_steps
    assert (
        "Budget ladder of this job (python -m bevlab.report.ladder +experiment=nuscenes_rendbev"
        in out
    )
    assert f"| {steps} | 1 |" in out and "| no 2N run |" in out
    pretrained = runs.Run.of(rendbev).path
    assert (pretrained / "metrics.json").is_file()
    # Table 3.1's RendBEV run is the pretraining stage of the fine-tuning recipe: one run
    recipe = compose_train(["+experiment=nuscenes_5pct", *common])
    assert shared_stage_dir(stage_config(recipe, recipe.stages.pretrain)) == pretrained
    ckpt_time = (pretrained / "checkpoints" / "last.ckpt").stat().st_mtime_ns
    code, err, _ = run_entry("train", ["+experiment=nuscenes_5pct", *common], monkeypatch, capsys)
    assert code == 0, err
    assert (pretrained / "checkpoints" / "last.ckpt").stat().st_mtime_ns == ckpt_time
    stages = runs.read_stages(runs.Run.of(recipe).path)
    assert stages == {
        "pretrain": pretrained.name,
        "finetune": f"{runs.Run.of(recipe).key}/finetune",
    }

    # the report plans the same command: reused, not trained, and exported
    records = tmp_path / "reports" / "runs"
    source = {"nuscenes": matrix.DataSource("nuscenes", ("dataset=synthetic_nuscenes",), "twin")}
    extra = tuple(common[2:])
    t31 = tables.by_id("3.1")

    def plan():
        jobs = matrix.plan([t31], "smoke", source, extra, records=records)
        return {r: j for r, j in jobs.items() if r == tables.Run("nuscenes_5pct")}

    jobs = plan()
    (job,) = jobs.values()
    assert job.stored.path == runs.Run.of(recipe).path
    assert matrix.run_all(jobs, train=False, echo=lambda _: None) == {job.run: "reused"}
    for rel in (job.stored.key, f"{job.stored.key}/finetune", pretrained.name):
        assert (records / rel / "metrics.json").is_file(), rel
        assert not (records / rel / "checkpoints").exists()

    # a fresh clone: no outputs, the records only
    shutil.rmtree(tmp_path / "out")
    (job,) = plan().values()
    assert job.run_dir == records / job.stored.key and job.metrics()["val/mIoU"] >= 0.0
    assert runs.stage_dir(job.run_dir, "pretrain") == records / pretrained.name
    assert (runs.stage_dir(job.run_dir, "pretrain") / "curve.json").is_file()


def test_a_record_of_another_configuration_is_refused(tmp_path):
    cfg = smoke_config(tmp_path)
    record = tmp_path / "records" / runs.Run.of(cfg).key
    record.mkdir(parents=True)
    (record / "metrics.json").write_text(json.dumps({"step": 4, "val/mIoU": 0.1}))
    other = smoke_config(tmp_path, ["seed=3"])
    from omegaconf import OmegaConf

    OmegaConf.save(other, record / "config.yaml", resolve=True)
    with pytest.raises(ValueError, match="holds a run of another configuration"):
        runs.Run.of(cfg, tmp_path / "records").finished_dir()


def test_an_unfinished_run_is_not_exported(tmp_path):
    cfg = smoke_config(tmp_path)
    run = runs.Run.of(cfg, tmp_path / "records")
    run.save_config()
    with pytest.raises(ValueError, match="not exported, the run has no result \\(missing\\)"):
        run.export()
    assert runs.main(["export", str(run.path), "--to", str(tmp_path / "records")]) == 2


def test_export_keeps_a_record_with_another_result_and_replaces_a_broken_one(tmp_path, caplog):
    cfg = smoke_config(tmp_path)
    run = runs.Run.of(cfg)
    run.save_config()
    (run.path / "metrics.json").write_text(json.dumps({"step": 4, "val/mIoU": 0.1}))
    records = tmp_path / "records"
    record = records / run.key
    record.mkdir(parents=True)
    (record / "config.yaml").write_bytes((run.path / "config.yaml").read_bytes())
    committed = json.dumps({"step": 4, "val/mIoU": 0.2})
    (record / "metrics.json").write_text(committed)
    with caplog.at_level("WARNING"):
        run.export(records)
    assert (record / "metrics.json").read_text() == committed
    assert "record kept, its result differs" in caplog.text
    (record / "metrics.json").write_text(json.dumps({"step": 4, "val/mIoU": 0.1, "wall": 9}))
    run.export(records)  # the same result: copied again
    assert "wall" not in json.loads((record / "metrics.json").read_text())
    (record / "metrics.json").write_text('{"step": 4, "val/mIoU": ')  # torn: replaced
    run.export(records)
    assert json.loads((record / "metrics.json").read_text())["val/mIoU"] == 0.1


def _pretraining(*overrides: str):
    recipe = compose_train(
        ["+experiment=nuscenes_5pct", "dataset=synthetic_nuscenes", "profile=smoke", *overrides]
    )
    return shared_stage_dir(stage_config(recipe, recipe.stages.pretrain))


def test_a_shared_stage_is_keyed_by_everything_that_changes_its_result():
    """A fine-tuning recipe's pretraining under another batch size or motion strategy is
    another run (its key covered only some blocks once, and such a stage was reused with
    another config's numbers); a speed-only key leaves it the same run."""
    base = _pretraining()
    assert _pretraining("data.batch_size=1") != base
    assert _pretraining("+motion=mask") != base
    assert _pretraining("data.num_workers=0", "trainer.progress_bar=false") == base


def test_a_reused_stage_of_another_configuration_is_refused(tmp_path):
    cfg = smoke_config(tmp_path)
    run = runs.Run.of(cfg)
    run.save_config()
    other = smoke_config(tmp_path, ["data.batch_size=1"])
    with pytest.raises(
        ValueError, match=r"holds a run of another configuration \(differs in \['data'\]\)"
    ):
        runs.Run(other, run.path).save_config()


def test_folders_are_not_results(tmp_path, monkeypatch):
    """The same run wherever its folders are: the cache spelt absolute or relative, a moved
    cache or store, a real dataset under a moved data folder, a fine-tuning stage whose
    init_ckpt lies in a moved store."""
    from bevlab.config import config_hash

    monkeypatch.chdir(tmp_path)

    def key(*overrides: str) -> str:
        return config_hash(compose_train(["profile=smoke", *overrides]))

    default = key()
    assert key(f"paths.cache_dir={tmp_path}/data/cache") == default  # absolute spelling
    assert key("paths.cache_dir=elsewhere/cache") == default  # a moved cache
    assert key(f"paths.root_dir={tmp_path}/moved") == default  # store and data moved
    real = key("dataset=nuscenes")
    assert key("dataset=nuscenes", "paths.data_dir=/mnt/datasets") == real
    assert key("dataset=nuscenes", "dataset.root=/mnt/other/nuscenes") != real  # other data

    def finetune(root: str) -> str:
        recipe = compose_train(
            ["+experiment=nuscenes_5pct", "profile=smoke", f"paths.root_dir={root}"]
        )
        stage = stage_config(recipe, recipe.stages.finetune)
        ckpt = shared_stage_dir(stage_config(recipe, recipe.stages.pretrain)) / "checkpoints"
        stage.init_ckpt = str(ckpt / "last.ckpt")
        return config_hash(stage)

    assert finetune(str(tmp_path / "a")) == finetune(str(tmp_path / "b"))


@pytest.mark.slow
def test_a_finished_stage_whose_checkpoint_was_deleted_is_trained_again(tmp_path, caplog):
    """issue 37, item 10: the 5 % recipe's pretraining finished, then its last.ckpt was
    deleted; the 10 % recipe, which shares it, trains it again instead of failing on the
    missing file (errno only) and never retraining it."""
    from bevlab.jobs import train

    common = _common(tmp_path)
    first = train(compose_train(["+experiment=nuscenes_5pct", *common]))
    assert first["step"] == 4
    pre = stage_config(
        compose_train(["+experiment=nuscenes_5pct", *common]),
        compose_train(["+experiment=nuscenes_5pct", *common]).stages.pretrain,
    )
    ckpt = shared_stage_dir(pre) / "checkpoints" / "last.ckpt"
    ckpt.unlink()
    m = train(compose_train(["+experiment=nuscenes_10pct", *common]))
    assert m["step"] == 4 and ckpt.is_file()
    assert "missing, though the stage finished" in caplog.text
