"""Impossible config values fail before any work, naming the key and what was expected;
a non-finite loss stops with step, term and batch ids, or is skipped and counted."""

import lightning as L
import pytest
import torch

from bevlab.cli import user_errors_in_one_line
from bevlab.jobs import evaluate_job, train
from tests.helpers import run_entry, smoke_cache, smoke_config


def _cfg(tmp, *overrides):
    return smoke_config(tmp, overrides)


def _shared(tmp, *overrides):
    """On the shared smoke world, for tests past the config check (they read, never change it)."""
    return smoke_config(tmp, overrides, cache=smoke_cache())


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["renderer=volumetric_step", "renderer.near=5", "renderer.far=2"], "far > near"),
        (["dataset.grid.resolution=0"], "resolution"),
        (["dataset.grid.resolution=-0.5"], "resolution"),
        (["ablation.targets.offsets=[]"], "ablation.offsets: expected a non-empty list"),
        (["ablation.targets.offsets=[0,1,1]"], "duplicate offsets"),
        (
            ["mode=supervised", "ablation.label_fraction=0"],
            r"label_fraction: expected a value in \(0, 1\]",
        ),
        (["mode=supervised", "ablation.label_fraction=1.5"], "label_fraction"),
        (
            ["dataset=synthetic_kitti360", "loss.terms.ce.term.class_weights=[1.0,2.0]"],
            "loss.class_weights: expected 8 weights, got 2",
        ),
        (
            ["dataset.object_classes=[car,hovercraft]"],
            "dataset.object_classes: unknown class 'hovercraft'",
        ),
        (["mode=teleport"], "mode: expected one of .*rendbev.*density"),
        (["trainer.on_nonfinite=ignore"], "on_nonfinite"),
        (["data.on_error=ignore"], "on_error"),
        (["trainer.max_steps=abc"], "trainer.max_steps: expected an integer >= 1, got 'abc'"),
        (["trainer.max_steps=0"], "trainer.max_steps: expected an integer >= 1, got 0"),
        (["trainer.ckpt_every=1.5"], "trainer.ckpt_every: expected an integer"),
        (["data.batch_size=0"], "data.batch_size: expected an integer >= 1"),
        # refused before the data set-up and the training, not after them (issue 37, item 8)
        (["data.max_val_samples=-1"], r"data.max_val_samples: expected an integer >= 1 or null"),
        (["data.max_val_samples=0"], r"data.max_val_samples: expected an integer >= 1 or null"),
        (["data.num_workers=-1"], "data.num_workers: expected an integer >= 0, got -1"),
        (["seed=-1"], "seed: expected an integer >= 0, got -1"),
        (["optim.optimizer.lr=-1"], "optim.optimizer.lr: expected a learning rate > 0, got -1"),
        (
            ["dataset=synthetic_kitti360", "loss=balanced_bce"],
            "loss.terms.bce: BalancedBCE is a multilabel loss, but dataset 'synthetic_kitti360' "
            "has multiclass labels",
        ),
        (["model=ipm"], "model=ipm: a non-learned baseline has nothing to train"),
    ],
)
def test_bad_config_fails_before_any_work(tmp_path, overrides, message):
    cfg = _cfg(tmp_path, *overrides)
    with pytest.raises(ValueError, match=message):
        train(cfg, tmp_path)
    assert not (tmp_path / "checkpoints").exists(), "work started before the config was checked"
    assert not (tmp_path / "cache").exists(), (
        "the dataset was generated before the config was checked"
    )


@pytest.mark.parametrize(
    "overrides, n",
    [
        (["data.batch_size=9"], "8"),
        (["mode=supervised", "ablation.label_fraction=0.25"], "2 labelled"),
    ],
)
def test_a_batch_larger_than_the_training_split_stops_before_training(tmp_path, overrides, n):
    with pytest.raises(ValueError, match=f"data.batch_size: .* is more than the {n}"):
        train(
            _shared(
                tmp_path, *overrides, *([] if "data" in overrides[0] else ["data.batch_size=3"])
            ),
            tmp_path / "r",
        )
    assert (
        not (tmp_path / "r" / "checkpoints").exists()
        and not (tmp_path / "r" / "metrics.json").exists()
    )


@pytest.mark.slow
def test_checkpoint_of_another_model_lists_the_mismatch(tmp_path):
    run = tmp_path / "a"
    run.mkdir()
    train(_cfg(tmp_path), run)
    ck = run / "checkpoints" / "last.ckpt"
    with pytest.raises(ValueError, match="does not match the model config: missing"):
        train(_cfg(tmp_path, "mode=finetune", f"init_ckpt={ck}", "net.bev_width=8"), tmp_path / "b")


def _nan_after(n):
    calls = {"n": 0}
    from bevlab.losses import BalancedBCE

    orig = BalancedBCE.forward

    def forward(self, *a, **k):
        calls["n"] += 1
        out = orig(self, *a, **k)
        return out * float("nan") if calls["n"] == n else out

    return forward


def test_nonfinite_loss_stops_naming_step_term_and_batch(tmp_path, monkeypatch):
    from bevlab.losses import BalancedBCE

    monkeypatch.setattr(BalancedBCE, "forward", _nan_after(4))
    run = tmp_path / "r"
    run.mkdir()
    with pytest.raises(
        FloatingPointError, match=r"step 3: loss term 'bce' is nan for batch \['train_"
    ):
        train(_cfg(tmp_path, "trainer.max_steps=6"), run)
    # the last good checkpoint (step 2) is kept
    assert torch.load(run / "checkpoints" / "last.ckpt", weights_only=True)["global_step"] == 2


@pytest.mark.slow
def test_nonfinite_loss_skip_counts_it(tmp_path, monkeypatch):
    from bevlab.losses import BalancedBCE

    monkeypatch.setattr(BalancedBCE, "forward", _nan_after(4))
    run = tmp_path / "s"
    run.mkdir()
    m = train(_cfg(tmp_path, "trainer.on_nonfinite=skip"), run)
    assert m["nonfinite_skipped"] == 1 and m["step"] == 4


@pytest.mark.parametrize(
    "entry, overrides, message",
    [
        ("train", ["trainer.max_steps=abc"], "train: trainer.max_steps: expected an integer"),
        ("eval", ["ckpt_path={tmp}"], "eval: ckpt_path: {tmp} is a directory"),
        (
            "eval",
            ["model=ipm", "data.max_val_samples=0"],
            "data.max_val_samples: expected an integer >= 1",
        ),
    ],
)
def test_entry_points_say_it_in_one_line_and_exit_2(
    tmp_path, monkeypatch, capsys, entry, overrides, message
):
    args = ["profile=smoke", f"paths.output_dir={tmp_path}/out",
            f"paths.cache_dir={tmp_path}/cache", *[o.format(tmp=tmp_path) for o in overrides]]  # fmt: skip
    code, err, _ = run_entry(entry, args, monkeypatch, capsys)
    assert code == 2, err[-3000:]
    assert message.format(tmp=tmp_path) in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "cache").exists(), "work started before the check"


class StopAt(L.Callback):
    """Ends the fit early, as an early-stopping or a buggy callback would."""

    def on_train_batch_end(self, trainer, *args):
        trainer.should_stop = trainer.global_step >= 2


def test_a_fit_that_ends_short_of_max_steps_reports_nothing(tmp_path):
    run = tmp_path / "r"
    with pytest.raises(RuntimeError, match=r"training stopped at step 2 of trainer.max_steps=4"):
        train(_shared(tmp_path), run, callbacks=[StopAt()])
    assert not (run / "metrics.json").exists()


def test_eval_names_a_missing_checkpoint_before_reading_data(tmp_path):
    cfg = smoke_config(tmp_path, ["+ckpt_path=" + str(tmp_path / "nope.ckpt")])
    with pytest.raises(FileNotFoundError, match=f"ckpt_path: {tmp_path}/nope.ckpt is missing"):
        evaluate_job(cfg, tmp_path)
    assert not (tmp_path / "cache").exists()


def test_user_errors_are_one_line_and_exit_2(capsys, monkeypatch):
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)

    @user_errors_in_one_line("train")
    def job():
        raise ValueError("data.batch_size: expected an integer >= 1, got 0")

    with pytest.raises(SystemExit) as e:
        job()
    assert e.value.code == 2
    assert capsys.readouterr().err == "train: data.batch_size: expected an integer >= 1, got 0\n"
    monkeypatch.setenv("HYDRA_FULL_ERROR", "1")
    with pytest.raises(ValueError):
        job()
