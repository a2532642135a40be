"""The quick matrix's budgets per kind of run (``bevlab.report.budgets``): which steps each
run and recipe stage trains, and what each budget's ladder says of it."""

import pytest
from omegaconf import OmegaConf

from bevlab.jobs.stages import stage_config
from bevlab.report import budgets, matrix, tables
from bevlab.report.budgets import QUICK, Budget, kind_budget
from bevlab.report.ladder import stage_job
from bevlab.report.tables import Run
from bevlab.sweep.trial import compose_train
from tests.helpers import finished_run, twin_sources


def test_each_run_and_recipe_stage_gets_its_kinds_budget():
    kinds = {"rendbev": (Budget(300),), "finetune": (Budget(70),), "density": (Budget(None),)}
    fraction = {"ablation": {"label_fraction": 1.0}}
    plain = OmegaConf.create({"mode": "rendbev", "trainer": {"max_steps": 5}, **fraction})
    assert budgets.budget_overrides(plain, kinds) == ("trainer.max_steps=300",)
    recipe = OmegaConf.create(
        {
            "mode": "rendbev",
            "trainer": {"max_steps": 5},
            **fraction,
            "stages": {
                "field": {"mode": "density"},
                "pretrain": {"mode": "rendbev"},
                "finetune": {"mode": "finetune"},
            },
        }
    )
    assert budgets.budget_overrides(recipe, kinds) == (
        "++stages.pretrain.trainer.max_steps=300",
        "++stages.finetune.trainer.max_steps=70",
    )  # the density field keeps the profile's budget
    with pytest.raises(ValueError, match="no budget for mode 'supervised'"):
        budgets.budget_overrides(OmegaConf.create({"mode": "supervised", **fraction}), kinds)


def test_a_labelled_kind_trains_the_budget_of_the_nearest_measured_fraction():
    low, high = Budget(100, fraction=0.05), Budget(200, fraction=0.4)
    kinds = {"supervised": (high, low), "rendbev": (Budget(300),)}
    # the bands meet at the geometric mean, sqrt(0.05 * 0.4) = 0.141
    for fraction, steps in [(0.01, 100), (0.05, 100), (0.1, 100), (0.2, 200), (1.0, 200)]:
        assert budgets.kind_budget("supervised", fraction, kinds).steps == steps, fraction
    assert budgets.kind_budget("rendbev", 0.2, kinds).steps == 300  # no labels: one budget
    tie = (Budget(100, fraction=0.1), Budget(200, fraction=0.4))
    assert budgets.kind_budget("supervised", 0.2, {"supervised": tie}).steps == 100
    assert budgets.band(low, kinds["supervised"]) == "5 % (below 14 %)"
    assert budgets.band(high, kinds["supervised"]) == "40 % (from 14 %)"
    assert budgets.band(low, (low,)) == "5 % (every fraction)"
    assert budgets.band(Budget(300), kinds["rendbev"]) == "any"
    with pytest.raises(ValueError, match="needs its fraction"):
        budgets.kind_budget("supervised", 0.2, {"supervised": (low, Budget(50))})
    # a recipe's fine-tuning trains the budget of its own stage's fraction
    kinds["finetune"] = (Budget(10, fraction=0.05), Budget(40, fraction=0.4))
    recipe = compose_train(["+experiment=nuscenes_40pct", "profile=smoke"])
    assert budgets.budget_overrides(recipe, kinds) == (
        "++stages.pretrain.trainer.max_steps=300",
        "++stages.finetune.trainer.max_steps=40",
    )
    scratch = compose_train(["+experiment=nuscenes_10pct_scratch", "profile=smoke"])
    assert budgets.budget_overrides(scratch, kinds) == ("trainer.max_steps=100",)


def test_each_quick_budget_names_the_fraction_its_ladder_trained_on():
    for kind, options in QUICK.items():
        for b in (b for b in options if b.fraction is not None):
            cfg = compose_train(list(b.ladder))
            stages = list((cfg.get("stages") or {}).values())
            part = stage_config(cfg, stages[-1]) if stages else cfg  # the kind's own stage
            assert part.mode == kind and part.ablation.label_fraction == b.fraction, b


@pytest.mark.slow
def test_quick_matrix_trains_each_kind_for_its_budget(tmp_path):
    sources = twin_sources(tmp_path)
    chosen = [tables.by_id("motion"), tables.by_id("3.1"), tables.by_id("3.6")]
    out = (f"paths.output_dir={tmp_path}/out",)
    jobs = matrix.plan(chosen, "quick", sources, out)
    rendbev, finetune = (kind_budget(m, 0.05, QUICK).steps for m in ("rendbev", "finetune"))
    assert jobs[Run("motion_plain")].cfg.trainer.max_steps == rendbev
    for name, fraction in [("nuscenes_5pct_scratch", 0.05), ("nuscenes_40pct_scratch", 0.4)]:
        scratch = jobs[Run(name)].cfg
        assert scratch.mode == "supervised"
        assert scratch.trainer.max_steps == kind_budget("supervised", fraction, QUICK).steps
    recipe = jobs[Run("nuscenes_5pct")]
    steps = {k: stage_config(recipe.cfg, o).trainer.max_steps for k, o in recipe.cfg.stages.items()}
    assert steps == {"pretrain": rendbev, "finetune": finetune}
    assert matrix.planned_steps(recipe) == rendbev + finetune
    # a length on the command line is the user's: every run and stage trains it
    short = matrix.plan(chosen, "quick", sources, (*out, "trainer.max_steps=50"))
    assert matrix.planned_steps(short[Run("nuscenes_5pct")]) == 100
    assert short[Run("motion_plain")].cfg.trainer.max_steps == 50
    # with the real data (no dataset override) the budgets still follow the profile
    real = sources | {"nuscenes": matrix.DataSource("nuscenes", (), "real nuScenes")}
    on_real = matrix.plan([tables.by_id("3.1")], "quick", real, out)[Run("nuscenes_5pct")]
    assert on_real.overrides[:3] == [
        "+experiment=nuscenes_5pct",
        "profile=quick",
        f"++stages.pretrain.trainer.max_steps={rendbev}",
    ]
    smoke = matrix.plan(chosen, "smoke", sources, out)
    assert smoke[Run("motion_plain")].cfg.trainer.max_steps == 4  # only quick has budgets


@pytest.mark.slow
def test_every_run_of_the_quick_matrix_trains_its_kinds_budget(tmp_path):
    own = compose_train(["profile=quick"]).trainer.max_steps  # a kind without a budget's
    for j in matrix.plan(list(tables.TABLES), "quick", twin_sources(tmp_path)).values():
        stages = j.cfg.get("stages") or {}
        for part in [stage_config(j.cfg, o) for o in stages.values()] or [j.cfg]:
            budget = kind_budget(part.mode, part.ablation.label_fraction, QUICK)
            assert part.trainer.max_steps == (budget.steps or own), (j.name, part.mode)


def test_verdicts_read_each_budgets_ladder(tmp_path):
    job = ("+experiment=nuscenes_5pct_scratch", "profile=smoke", f"paths.output_dir={tmp_path}")
    recipe_job = ("+experiment=nuscenes_5pct", *job[1:])
    kinds = {
        "supervised": (Budget(100, job, fraction=0.05),),
        "rendbev": (Budget(100, recipe_job, "pretrain"),),
        "finetune": (Budget(50, recipe_job, fraction=0.05),),
        "density": (Budget(None, note="no ladder: a density field has no val IoU"),),
    }
    scratch = compose_train(list(job))
    for seed in (0, 1):
        finished_run(scratch, 100, seed, [0.40, 0.41, 0.39])
        finished_run(scratch, 200, seed, [0.401, 0.411, 0.391])
    pretrain = stage_job(compose_train(list(kinds["rendbev"][0].ladder)), "pretrain")
    finished_run(pretrain, 100, 0, [0.40, 0.41, 0.39])
    finished_run(pretrain, 200, 0, [0.50, 0.51, 0.49])  # the recipe's stage, one seed
    # the fine-tune ladder is the recipe as the matrix trains it: its fine-tuning at 50 and
    # 100 steps, its pretraining at the rendbev budget in both (not at N as well)
    recipe = compose_train(budgets.with_budgets(list(recipe_job), budgets=kinds))
    for seed in (0, 1):
        finished_run(recipe, 50, seed, [0.30, 0.31, 0.29])
        finished_run(recipe, 100, seed, [0.40, 0.41, 0.39])
    lines = budgets.verdict_lines(kinds, records=None)
    assert lines[2].startswith("| supervised | 5 % (every fraction) | 100 |")
    assert "converged: 2N gains +0.10" in lines[2]
    assert ", 2 seeds |" in lines[2]
    assert "(stage pretrain)" in lines[3] and "1 seed | climbing: 2N gains +10.00" in lines[3]
    assert (
        lines[4].startswith("| finetune | 5 % (every fraction) | 50 |")
        and "2 seeds | climbing: 2N gains +10.00" in lines[4]
    )
    assert lines[5] == (
        "| density | any | the profile's | | | no ladder: a density field has no val IoU |"
    )
    # a budget with a rung below it but none at twice it says what the rung below says
    (_, _, longer) = budgets.verdict_lines({"supervised": (Budget(200, job),)}, records=None)
    assert "| 200 |" in longer and "+0.10 [" in longer and ", 2 seeds (100 -> 200) |" in longer
    assert "not judged: no run at twice this budget (400); at 100: converged: 2N gains" in longer
