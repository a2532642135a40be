import pytest
from omegaconf import OmegaConf

from bevlab.config import check_same_run, config_hash, register_resolvers


def test_the_run_key_names_the_run_directory_however_the_command_is_spelt():
    from hydra import compose, initialize_config_module

    from bevlab.sweep.trial import compose_train

    register_resolvers()
    with initialize_config_module("bevlab.conf", version_base="1.3"):
        dirs = [
            compose("train", overrides=o, return_hydra_config=True).hydra.run.dir
            for o in (["profile=smoke"], ["profile=smoke", "ablation/pose_noise=none"],
                      ["profile=smoke", "trainer.progress_bar=true"], ["profile=smoke", "seed=1"])
        ]  # fmt: skip
    # the same job (a default spelt out, a speed-only key): one directory, the sweeps' key
    assert dirs[0] == dirs[1] == dirs[2] != dirs[3]
    assert dirs[0].endswith(f"/runs/{config_hash(compose_train(['profile=smoke']))}")


def test_a_recipe_is_one_run_however_its_stages_are_spelt():
    from bevlab.sweep.trial import compose_train

    job = ["+experiment=nuscenes_5pct", "profile=smoke", "++stages.pretrain.trainer.max_steps=7"]
    default = compose_train(job)
    assert default.trainer.max_steps == 4  # the fine-tune stage's budget: the profile's
    keys = {
        spelt: config_hash(compose_train(job + list(spelt)))
        for spelt in [(), ("++stages.finetune.trainer.max_steps=4",),
                      ("++stages.finetune.data.num_workers=1",), ("++stages.finetune.trainer.max_steps=5",),
                      ("++stages.pretrain.trainer.max_steps=8",)]
    }  # fmt: skip
    # the default spelt out and a speed-only key: the same run; another budget of either stage
    # is another run
    assert len({keys[()], *list(keys.values())[1:3]}) == 1
    assert len(set(keys.values())) == 3


def test_resuming_a_run_of_another_config_is_refused(tmp_path):
    saved = tmp_path / "config.yaml"
    cfg = OmegaConf.create({"model": {"z_bins": 8}, "data": {"num_workers": 2}, "seed": 0})
    check_same_run(cfg, saved)  # nothing saved yet
    OmegaConf.save(cfg, saved)
    check_same_run(
        OmegaConf.create({"model": {"z_bins": 8}, "data": {"num_workers": 0}, "seed": 0}), saved
    )
    with pytest.raises(ValueError, match=r"another configuration \(differs in \['model'\]\)"):
        check_same_run(
            OmegaConf.create({"model": {"z_bins": 4}, "data": {"num_workers": 2}, "seed": 0}), saved
        )


def test_real_datasets_read_the_depth_of_the_ablations_model():
    from bevlab.sweep.trial import compose_train

    for dataset in ("nuscenes", "kitti360"):
        base = compose_train([f"dataset={dataset}"])
        small = compose_train(["+experiment=depth_small", f"dataset={dataset}"])
        assert base.dataset.depth_source == "metric3d_giant2"
        assert small.dataset.depth_source == "metric3d_small"


def test_a_compiled_network_is_the_same_run_with_the_same_checkpoint_keys():
    from bevlab.config import config_hash
    from bevlab.data.label_space import LabelSpace
    from bevlab.jobs.build import build_model
    from bevlab.sweep.trial import compose_train

    eager_cfg = compose_train(["profile=smoke"])
    compiled_cfg = compose_train(["profile=smoke", "model.compile=true"])
    # compiling changes how the forward runs, not what the run computes: same directory
    assert config_hash(compiled_cfg) == config_hash(eager_cfg)
    assert config_hash(compose_train(["profile=smoke", "trainer.precision=bf16-mixed"])) != (
        config_hash(eager_cfg)
    )
    space = LabelSpace.of(eager_cfg.dataset)
    eager, compiled = build_model(eager_cfg.model, space), build_model(compiled_cfg.model, space)
    assert compiled._compiled_call_impl is not None and eager._compiled_call_impl is None
    assert list(compiled.state_dict()) == list(eager.state_dict())


def test_compiled_loss_terms_are_the_same_run():
    from bevlab.config import config_hash
    from bevlab.jobs import build_job
    from bevlab.sweep.trial import compose_train

    assert compose_train(["profile=quick"]).loss.compile is True
    eager_cfg = compose_train(["profile=smoke"])
    compiled_cfg = compose_train(["profile=smoke", "loss.compile=true"])
    assert eager_cfg.loss.compile is False  # tests run eager: compiling costs seconds
    assert config_hash(compiled_cfg) == config_hash(eager_cfg)
    eager, compiled = build_job(eager_cfg).bev_task, build_job(compiled_cfg).bev_task
    assert all(t._compiled_call_impl is not None for t in compiled.loss_terms.values())
    assert all(t._compiled_call_impl is None for t in eager.loss_terms.values())
    assert list(compiled.state_dict()) == list(eager.state_dict())


@pytest.mark.parametrize(
    "recipe, changed",
    [
        ("warmup5", {"optim.scheduler.warmup_fraction": 0.05}),
        ("clip5", {"trainer.gradient_clip_val": 5}),
        ("lr4e-3", {"optim.optimizer.lr": 4e-3}),
        (
            "wsd",
            {
                "optim.scheduler._target_": "bevlab.lit.schedule.warmup_stable_decay",
                "optim.scheduler.warmup_fraction": 0.05,
                "optim.scheduler.decay_fraction": 0.2,
            },
        ),
        (
            "wsd_steps",
            {
                "optim.scheduler._target_": "bevlab.lit.schedule.warmup_stable_decay",
                "optim.scheduler.warmup_steps": 50,
                "optim.scheduler.decay_fraction": 0.2,
            },
        ),
        (
            "ema",
            {
                "callbacks.ema._target_": "lightning.pytorch.callbacks.EMAWeightAveraging",
                "callbacks.ema.decay": 0.995,
            },
        ),
    ],
)
def test_each_recipe_variant_changes_only_what_it_names(recipe, changed):
    """conf/recipe (issue 38's recipe screening, sweep=quick_recipe): each variant differs
    from the plain run in the keys it names alone, and `+recipe=plain` is the plain run."""
    from bevlab.sweep.trial import compose_train

    register_resolvers()
    base = ["profile=smoke", "+net=c1x1_sum_ch32"]
    plain = OmegaConf.to_container(compose_train(base), resolve=True)
    varied = OmegaConf.to_container(compose_train([*base, f"+recipe={recipe}"]), resolve=True)
    assert config_hash(compose_train([*base, "+recipe=plain"])) == config_hash(compose_train(base))

    def flat(d, prefix=""):  # dotted keys of the leaves (an empty group has none)
        out = {}
        for k, v in d.items():
            out |= flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v}
        return out

    a, b = flat(plain), flat(varied)
    assert {k: b.get(k) for k in a.keys() | b.keys() if a.get(k) != b.get(k)} == changed
