"""The jobs package: components from config (a new dataset, the Trainer's arguments,
loggers and callbacks, the optimiser), the run's records, and the import layering."""

import ast
import textwrap
from pathlib import Path

import pytest
import torch

from bevlab.jobs import build_job, check_job
from bevlab.jobs.fit import StepTimer
from tests.helpers import smoke_cache, smoke_config

ROOT = Path(__file__).resolve().parents[1]


def test_a_datamodule_that_is_not_one_is_refused(tmp_path):
    cfg = smoke_config(tmp_path, ["+dataset.datamodule.foo=1"])
    with pytest.raises(Exception, match="foo"):
        build_job(cfg)
    cfg = smoke_config(tmp_path, ["dataset.datamodule=null"])
    with pytest.raises(ValueError, match=r"dataset.datamodule: .* names no datamodule"):
        build_job(cfg)


def test_every_lightning_argument_reaches_the_trainer_and_unknown_ones_are_refused(tmp_path):
    cfg = smoke_config(
        tmp_path, ["+trainer.gradient_clip_val=1", "+trainer.accumulate_grad_batches=2"]
    )
    trainer = check_job(cfg).trainers.fit(tmp_path, StepTimer())
    assert trainer.gradient_clip_val == 1 and trainer.accumulate_grad_batches == 2
    with pytest.raises(
        ValueError, match=r"trainer.no_such_key: not an argument of lightning.Trainer"
    ):
        check_job(smoke_config(tmp_path, ["+trainer.no_such_key=1"]))
    with pytest.raises(
        ValueError, match=r"trainer.logger: set by bevlab from the logger config group"
    ):
        check_job(smoke_config(tmp_path, ["+trainer.logger=false"]))


def test_a_net_key_the_model_does_not_read_is_refused(tmp_path):
    """conf/net's groups change one model's network; on another model they would be a
    silent copy of its own run (the same network under another run key)."""
    for overrides, unread in [
        (["+net=skyeye_z4"], "z_bins"),  # a SkyEye candidate on Simple-BEV
        (["model=skyeye", "+net=c1x1"], "compress"),  # a Simple-BEV candidate on SkyEye
        (["+net.z_bin=4"], "z_bin"),  # misspelt
    ]:
        with pytest.raises(ValueError, match=rf"net\.{unread}: the chosen model config does"):
            check_job(smoke_config(tmp_path, overrides))
    check_job(smoke_config(tmp_path, ["model=skyeye", "+net=skyeye_z4"]))  # its own model
    check_job(smoke_config(tmp_path, ["model=lss"]))  # the profile's widths: every model


def test_loggers_and_callbacks_come_from_config_with_the_config_as_hyperparameters(tmp_path):
    from lightning.pytorch.callbacks import LearningRateMonitor
    from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger

    cfg = smoke_config(tmp_path, ["logger=[csv,tensorboard]", "callbacks=lr_monitor"])
    trainer = build_job(cfg).trainers.fit(tmp_path, StepTimer())
    assert [type(lg) for lg in trainer.loggers] == [CSVLogger, TensorBoardLogger]
    assert any(isinstance(c, LearningRateMonitor) for c in trainer.callbacks)
    trainer.loggers[0].save()
    (hparams,) = tmp_path.rglob("hparams.yaml")
    assert "gradient" not in hparams.read_text() and "dataset:" in hparams.read_text()
    none = build_job(smoke_config(tmp_path, ["logger=none"])).trainers
    assert none.fit(tmp_path, StepTimer()).loggers == []


def test_the_optimiser_and_schedule_are_partials_of_the_config(tmp_path):
    cfg = smoke_config(
        tmp_path,
        ["optim.optimizer._target_=torch.optim.SGD", "~optim.optimizer.weight_decay",
         "optim.optimizer.lr=0.5", "optim.scheduler.warmup_fraction=0.5"],
    )  # fmt: skip
    opt = build_job(cfg).bev_task.configure_optimizers()
    assert isinstance(opt["optimizer"], torch.optim.SGD)
    # warm-up from 4 % over half of trainer.max_steps (4), then cosine to 0
    assert opt["optimizer"].param_groups[0]["lr"] == pytest.approx(0.5 * 0.04)
    with pytest.raises(ValueError, match=r"optim.scheduler.warmup_fraction"):
        build_job(
            smoke_config(tmp_path, ["optim.scheduler.warmup_fraction=1.5"])
        ).bev_task.configure_optimizers()


def test_the_environment_is_recorded():
    from bevlab.jobs import environment

    env = environment()
    assert env["packages"]["torch"] == torch.__version__.split("+")[0] or env["packages"]["torch"]
    assert env["hardware"]["cpu_cores"] >= 1 and env["python"].count(".") == 2
    assert env["git_commit"] is None or len(env["git_commit"].split("+")[0]) == 40


# bevlab's layers, bottom to top: a module imports from its own layer or lower ones only
LAYERS = [
    {"formats", "geometry", "config", "allocator", "lifetime", "run_lock", "results", "runs",
     "utilisation", "visualise", "console", "cli"},
    {"world"},
    {"data", "models", "losses", "metrics"},
    {"render"},
    {"lit"},
    {"jobs"},
    {"report", "sweep", "audit", "bench"},
]  # fmt: skip


def _imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("bevlab"):
            yield node.module, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            yield from ((a.name, []) for a in node.names if a.name.startswith("bevlab"))


def test_no_upward_import_and_no_private_name_imported_across_modules():
    src = ROOT / "src" / "bevlab"
    layer = {name: i for i, names in enumerate(LAYERS) for name in names}
    top_level = {p.stem for p in src.iterdir() if p.suffix == ".py" or p.is_dir()}
    top_level -= {"__init__", "__pycache__", "conf"}
    assert top_level <= set(layer), f"place {sorted(top_level - set(layer))} in LAYERS"
    upward, private = [], []
    for path in src.rglob("*.py"):
        own = path.relative_to(src).parts[0].removesuffix(".py")
        if own in ("__init__", "cli"):  # the entry points sit above everything
            continue
        for module, names in _imports(path):
            parts = module.split(".")
            if len(parts) > 1 and layer.get(parts[1], -1) > layer[own]:
                upward.append(f"{path.relative_to(src)} -> {module}")
            private += [
                f"{path.relative_to(src)}: {module}.{n}" for n in names if n.startswith("_")
            ]
    assert not upward and not private, (upward, private)


def _module_graph() -> dict[str, set[str]]:
    """bevlab's modules (``bevlab.data.check``; a package by its ``__init__``) and the
    bevlab modules each imports by name, at the top or inside a function."""
    src = ROOT / "src" / "bevlab"

    def name(p: Path) -> str:
        parts = ("bevlab", *p.relative_to(src).with_suffix("").parts)
        return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)

    paths = {name(p): p for p in src.rglob("*.py")}
    graph = {}
    for module, path in paths.items():
        found = set()
        for imported, names in _imports(path):
            subs = {f"{imported}.{n}" for n in names} & set(paths)
            found |= subs if subs else {imported}
        graph[module] = {m for m in found if m in paths and m != module}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index, low, stack, on, found = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while not comp or comp[-1] != v:
                comp.append(stack.pop())
                on.discard(comp[-1])
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycle_across_or_inside_packages():
    assert _cycles(_module_graph()) == []
    # the check finds one: a reader importing the command-line checker that builds it
    cyclic = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(cyclic) == [["a", "b", "c"]]


@pytest.mark.parametrize("script", ["train.py", "eval.py", "sweep.py"])
def test_entry_scripts_are_the_console_scripts(script):
    text = textwrap.dedent((ROOT / "src" / script).read_text())
    assert f"from bevlab.cli.{script.removesuffix('.py')} import main" in text


def test_class_weights_can_be_counted_on_the_rendered_pixels(tmp_path):
    """loss.count_on=rendered counts only the target pixels the renderer puts on the grid:
    fewer pixels than every PV pixel, and no sky (which never renders into the BEV)."""
    from bevlab.jobs import estimate_class_weights
    from bevlab.jobs.fit import training_targets

    job = build_job(smoke_config(tmp_path, cache=smoke_cache()), network=False)  # no network
    dm = job.datamodule
    dm.prepare_data()
    dm.setup("fit")
    sample = dm.train_set[0]
    t_pv, v_pv = training_targets(sample, job.space, job.supervision, "pv")
    t_r, v_r = training_targets(sample, job.space, job.supervision, "rendered")
    assert 0 < v_r.sum() < v_pv.sum()
    pv = estimate_class_weights(job, tmp_path, max_samples=4)["bce"]["pos_weight"]
    ren = estimate_class_weights(job, tmp_path, max_samples=4, count_on="rendered")
    assert pv != ren["bce"]["pos_weight"]
    assert job.loss_terms is not None
    assert job.loss_terms["bce"].pos_weight.tolist() == ren["bce"]["pos_weight"]
    with pytest.raises(ValueError, match=r"loss.count_on: expected one of \('pv', 'rendered'\)"):
        estimate_class_weights(job, tmp_path, count_on="bev")
