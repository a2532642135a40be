"""End-to-end: compose configs with Hydra's compose API and run a few steps on `smoke`."""

import json
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.errors import InstantiationException
from omegaconf import OmegaConf

from bevlab import runs
from bevlab.config import register_resolvers
from bevlab.jobs import build_job, check_job, train, train_stage
from tests.helpers import smoke_cache, smoke_config

CONF = str(Path(__file__).resolve().parents[2] / "src" / "bevlab" / "conf")
register_resolvers()


def _cfg(tmp_path, overrides=()):
    return smoke_config(tmp_path, overrides, cache=smoke_cache())


@pytest.fixture(scope="module")
def shared(tmp_path_factory):
    return tmp_path_factory.mktemp("smoke")


def test_rendbev_never_reads_bev_labels(shared, monkeypatch):
    from bevlab.data import synthetic

    cfg = _cfg(shared / "a")
    dm = build_job(cfg, network=False).datamodule
    dm.prepare_data()
    dm.setup("fit")
    reads = []
    orig = synthetic.read_png

    def spy(path):
        reads.append(str(path))
        return orig(path)

    monkeypatch.setattr(synthetic, "read_png", spy)
    for batch in dm.train_dataloader():
        assert "bev_target" not in batch and "bev_valid" not in batch
    assert reads and not any("/bev/" in r for r in reads)


def test_train_smoke_writes_metrics_and_resumes(shared):
    run = shared / "b"
    run.mkdir()
    cfg = _cfg(shared / "b")
    m = train(cfg, run)
    assert m["step"] == 4 and 0.0 <= m["val/mIoU"] <= 1.0
    saved = json.loads((run / "metrics.json").read_text())
    assert saved["val/mIoU"] == m["val/mIoU"] and "baseline/IPM/mIoU" in saved
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["last.ckpt"]
    # counts.json: per-sequence TP / FP / FN whose sums give the metrics' IoU
    counts = json.loads((run / "counts.json").read_text())
    assert set(counts) == {"val", "baseline/IPM", "baseline/depth_unprojection"}
    for prefix, block in counts.items():
        tp, fp, fn = torch.tensor(list(block["sequences"].values()), dtype=torch.float64).sum(0)
        iou = torch.where(tp + fp + fn > 0, tp / (tp + fp + fn).clamp(min=1), 0.0)
        expected = [saved[f"{prefix}/IoU/{c}"] for c in block["classes"]]
        assert torch.allclose(iou, torch.tensor(expected, dtype=torch.float64)), prefix
    # rerun with more steps: resumes from the checkpoint's step, not from 0
    cfg2 = _cfg(shared / "b", ["trainer.max_steps=6"])
    ck = torch.load(run / "checkpoints" / "last.ckpt", weights_only=True)
    assert ck["global_step"] == 4
    m2 = train_stage(check_job(cfg2), run)
    assert m2["step"] == 6
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["last.ckpt"]  # no -v1


@pytest.mark.parametrize(
    "overrides",
    [
        ["dataset=synthetic_kitti360"],
        ["dataset=synthetic_vssim"],
        ["mode=supervised"],
        ["renderer=volumetric_step", "renderer.samples=4"],
        pytest.param(["renderer=volumetric_world", "renderer.samples=4"], marks=pytest.mark.slow),
        ["model.view_transformer.frame=camera"],
        ["trainer.precision=bf16-mixed"],
        pytest.param(["loss.compile=true", "trainer.precision=bf16-mixed"], marks=pytest.mark.slow),
    ],
)
def test_configs_run_on_smoke(shared, overrides):
    run = shared / ("c_" + "_".join(o.replace("=", "-").replace(".", "-") for o in overrides))
    run.mkdir()
    m = train(_cfg(run, overrides), run)
    assert m["step"] == 4


def test_finetune_needs_and_loads_checkpoint(shared):
    run = shared / "d"
    run.mkdir()
    train(_cfg(run), run)
    ft = shared / "e"
    ft.mkdir()
    m = train(
        _cfg(
            ft,
            [
                "mode=finetune",
                f"init_ckpt={run}/checkpoints/last.ckpt",
                "ablation.label_fraction=0.5",
            ],
        ),
        ft,
    )
    assert m["step"] == 4
    with pytest.raises(ValueError, match="init_ckpt"):
        train(_cfg(shared / "f", ["mode=finetune"]), shared)


@pytest.mark.parametrize("model", ["skyeye", "lss"])  # simple_bev: the default of every test
def test_every_model_trains_in_every_mode(shared, model):
    pre = shared / f"m_{model}"
    pre.mkdir()
    assert train(_cfg(pre, [f"model={model}"]), pre)["step"] == 4
    ckpt = f"init_ckpt={pre}/checkpoints/last.ckpt"
    for mode in (["mode=supervised"], ["mode=finetune", ckpt, "ablation.label_fraction=0.5"]):
        run = shared / f"m_{model}_{mode[0][5:]}"
        run.mkdir()
        m = train(_cfg(run, [f"model={model}", *mode]), run)
        assert m["step"] == 4 and 0.0 <= m["val/mIoU"] <= 1.0


EXPERIMENTS = sorted(p.stem for p in (Path(CONF) / "experiment").glob("*.yaml"))


def _synthetic_twin(name):
    """The override that runs a recipe on its synthetic twin (none for synthetic-only recipes)."""
    with initialize_config_dir(version_base="1.3", config_dir=CONF):
        d = compose("train", overrides=[f"+experiment={name}"]).dataset
    return f"dataset=synthetic_{d.kind}" if d.kind != "synthetic" else f"dataset={d.name}"


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_every_experiment_composes(name):
    with initialize_config_dir(version_base="1.3", config_dir=CONF):
        cfg = compose("train", overrides=[f"+experiment={name}", "profile=smoke"])
    assert cfg.experiment == name
    # the thesis' recipes default to the real datasets; only bevlab's motion study (it needs a
    # world whose objects can be frozen) and the objects study (its default row is the motion
    # study's plain run) are synthetic-only
    studies = ("motion_", "rendbev_plus_")
    assert cfg.dataset.kind in ("nuscenes", "kitti360", "vssim") or name.startswith(studies)


def test_real_dataset_missing_says_what_to_do(tmp_path):
    with pytest.raises(
        FileNotFoundError,
        match=r"nuScenes not found at .*nuscenes .*missing \[.*v1.0-trainval.*dataset=synthetic_nuscenes",
    ):
        train(_cfg(tmp_path, ["+experiment=nuscenes_5pct"]), tmp_path / "a")
    with pytest.raises(
        FileNotFoundError,
        match=r"KITTI-360 not found at .*kitti360 .*missing \[.*perspective.txt.*dataset=synthetic_kitti360",
    ):
        train(_cfg(tmp_path, ["+experiment=kitti360_rendbev"]), tmp_path / "b")
    assert not list(tmp_path.glob("**/checkpoints")), "work started before the data was checked"


def test_two_stage_recipe_reuses_pretraining(shared):
    run = shared / "g"
    run.mkdir()
    m = train(_cfg(run, ["+experiment=nuscenes_5pct", "dataset=synthetic_nuscenes"]), run)
    assert "pretrain/val/mIoU" in m and "finetune/val/mIoU" in m
    counts = json.loads((run / "counts.json").read_text())
    assert {"pretrain/val", "pretrain/baseline/IPM", "finetune/val", "val"} <= set(counts)
    assert counts["val"] == counts["finetune/val"]
    pre = runs.stage_dir(run, "pretrain")
    assert pre.parent == run / "out" / "runs"  # a shared stage is a run of the store
    stamp = (pre / "metrics.json").stat().st_mtime_ns
    run2 = shared / "h"
    run2.mkdir()
    cfg2 = _cfg(run, ["+experiment=nuscenes_10pct", "dataset=synthetic_nuscenes"])
    train(cfg2, run2)
    assert (
        pre / "metrics.json"
    ).stat().st_mtime_ns == stamp  # the 10 % recipe reused the pretraining


def test_bts_recipe_trains_a_field_and_renders_through_it(shared):
    """field -> RendBEV pretraining (volumetric, through that field) -> fine-tuning; the
    field's depth is evaluated, and a second recipe on the same data reuses the field."""
    run = shared / "bts"
    run.mkdir()
    m = train(_cfg(run, ["+experiment=kitti360_1pct_bts", "dataset=synthetic_kitti360"]), run)
    assert 0 < m["field/val/depth/abs_rel"] and "pretrain/val/mIoU" in m and m["step"] == 4
    field, pre = runs.stage_dir(run, "field"), runs.stage_dir(run, "pretrain")
    pre_cfg = OmegaConf.load(pre / "config.yaml")
    assert Path(pre_cfg.renderer.density.checkpoint) == field / "checkpoints" / "last.ckpt"
    assert "volumetric" in pre_cfg.renderer._target_.lower()
    stamp = (field / "metrics.json").stat().st_mtime_ns
    run2 = shared / "bts2"
    run2.mkdir()
    train(_cfg(run, ["+experiment=kitti360_10pct_bts", "dataset=synthetic_kitti360"]), run2)
    assert (field / "metrics.json").stat().st_mtime_ns == stamp


@pytest.mark.slow
@pytest.mark.parametrize("name", EXPERIMENTS)
def test_every_experiment_runs_on_smoke(shared, name):
    run = shared / f"x_{name}"
    run.mkdir()
    m = train(_cfg(run, [f"+experiment={name}", _synthetic_twin(name)]), run)
    assert m["step"] == 4


@pytest.mark.slow
def test_viewpoint_evaluation_reports_each_rig(shared):
    run = shared / "vp"
    run.mkdir()
    rigs = ["vssim_default", "vssim_pitch_p10"]
    cfg = _cfg(
        run,
        [
            "+experiment=vssim_mix",
            "dataset=synthetic_vssim",
            f"eval.viewpoints=[{','.join(rigs)}]",
        ],
    )
    m = train(cfg, run)
    counts = json.loads((run / "counts.json").read_text())
    for r in rigs:
        assert 0.0 <= m[f"viewpoint/{r}/mIoU"] <= 1.0
        assert counts[f"viewpoint/{r}"]["sequences"]
    assert m["viewpoint/vssim_default/mIoU"] != m["viewpoint/vssim_pitch_p10/mIoU"]


def test_viewpoint_evaluation_uses_the_fixed_rig_not_the_random_ones(tmp_path):
    cfg = _cfg(tmp_path, ["+experiment=vssim_random", "dataset=synthetic_vssim"])
    job = build_job(cfg, network=False)
    assert job.datamodule.spec.rig_sampler is not None
    dm = job.viewpoints["heldout_yaw_p10"]
    assert dm.spec.rig_sampler is None and dm.spec.camera_rig().mount.yaw == 10.0
    assert list(dm.spec.splits) == ["val"]


@pytest.mark.parametrize("dataset", ["synthetic_nuscenes", "synthetic_kitti360"])
def test_rendbev_with_motion_masking_trains(shared, dataset):
    run = shared / f"motion-{dataset}"
    run.mkdir()
    cfg = _cfg(run, ["+motion=mask", f"dataset={dataset}"])
    assert cfg.motion.strategy == "mask"
    m = train(cfg, run)
    assert m["step"] == 4 and 0.0 <= m["val/mIoU"] <= 1.0


def test_motion_strategy_is_checked_before_work(shared):
    with pytest.raises(ValueError, match="motion.strategy: expected 'mask' or 'flow', got 'spin'"):
        train(_cfg(shared / "m", ["+motion=mask", "motion.strategy=spin"]), shared / "m")
    with pytest.raises(ValueError, match="followed by the depth renderer only"):
        train(_cfg(shared / "m", ["+motion=flow", "renderer=volumetric_step"]), shared / "m")
    with pytest.raises(ValueError, match="renderer.segments"):
        train(_cfg(shared / "m", ["+motion=flow", "renderer=depth_objects"]), shared / "m")
    with pytest.raises(ValueError, match="motion.moved_m: masking only the objects that moved"):
        train(_cfg(shared / "m", ["+motion=mask_moved"]), shared / "m")  # no dataset.world.speed
    with pytest.raises(ValueError, match="motion.dynamic_classes: none of"):
        train(
            _cfg(shared / "m", ["+motion=flow_gated", "motion.dynamic_classes=[ufo]"]), shared / "m"
        )
    # the nested component's own error, in Hydra's, with its key (full_key: renderer.segments)
    with pytest.raises(InstantiationException, match=r"renderer.segments.extent_m: \['ufo'\]"):
        train(
            _cfg(shared / "m", ["renderer=depth_objects", "+dataset.object_extent_m.ufo=1"]),
            shared / "m",
        )
    assert not list((shared / "m").glob("**/checkpoints"))


@pytest.mark.parametrize("motion", ["flow", "flow_gated"])
def test_rendbev_with_bev_flow_trains_the_flow_head(shared, motion):
    run = shared / motion
    run.mkdir()
    cfg = _cfg(run, [f"+motion={motion}"])
    m = train(cfg, run)
    assert m["step"] == 4 and 0.0 <= m["val/mIoU"] <= 1.0
    state = torch.load(run / "checkpoints" / "last.ckpt", weights_only=True)["state_dict"]
    last = state["flow_head.3.weight"]
    assert last.abs().sum() > 0  # it started at zero: the rendering loss moved it


@pytest.mark.parametrize(
    "overrides",
    [
        [],  # depth renderer
        ["+motion=flow", "dataset=synthetic_nuscenes"],  # the renderer follows the BEV flow
        pytest.param(  # through a field (the BTS recipe trains one in make test)
            ["+experiment=kitti360_1pct_bts", "dataset=synthetic_kitti360"], marks=pytest.mark.slow
        ),
        ["renderer=depth_objects"],  # the renderer reads the PV targets
    ],
    ids=["depth", "flow", "bts", "objects"],
)
def test_visualiser_renders_with_every_input_the_renderer_reads(shared, overrides):
    run = shared / f"vis_{len(overrides)}_{overrides[0][1:6] if overrides else 'depth'}"
    run.mkdir()
    train(_cfg(run, [*overrides, "trainer.vis_every=2"]), run)
    assert list(run.glob("**/vis/step_000002.png"))  # the run's, or its RendBEV stage's


def test_a_loss_term_that_cannot_be_compiled_names_the_key(shared):
    from torch._dynamo.exc import BackendCompilerFailed

    job = build_job(_cfg(shared / "a"))
    dm = job.datamodule
    dm.prepare_data()
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    task = job.bev_task

    def no_compiler(*args):  # what torch.compile raises without a C++ compiler
        raise BackendCompilerFailed("inductor", RuntimeError("no C++ compiler"), None)

    task.loss_terms["bce"].forward = no_compiler
    with pytest.raises(RuntimeError, match="set loss.compile=false"):
        task.training_step(batch, 0)
