"""Budget ladders (``bevlab.report.ladder``) on hand-made finished runs in a run store: the
convergence rule (gain < 0.5 points, upper end < 1 point, 2 seeds), paired gains, and
the time to accuracy."""

import json

import numpy as np
import pytest
from omegaconf import OmegaConf

from bevlab import runs
from bevlab.jobs import shared_checkpoint, stage_config
from bevlab.report import ladder
from bevlab.results import final_step
from tests.helpers import finished_run


def _cfg(tmp_path, steps=100):
    return OmegaConf.create(
        {"paths": {"output_dir": str(tmp_path)}, "trainer": {"max_steps": steps}, "seed": 0}
    )


def test_a_budget_is_converged_only_when_2n_gains_little_on_two_seeds(tmp_path):
    cfg = _cfg(tmp_path)
    seqs = [0.40, 0.42, 0.38, 0.41, 0.39, 0.40]
    for steps, shift, minutes in ((50, 0.0, 1.0), (100, 0.05, 2.0), (200, 0.052, 4.0)):
        for seed in (0, 1):
            finished_run(cfg, steps, seed, [v + shift + 0.001 * seed for v in seqs], minutes)
    lad = ladder.Ladder.of(cfg)
    assert [r.steps for r in lad.rungs] == [50, 100, 200]
    first, second = lad.steps
    assert first.converged is False and first.gain.point == pytest.approx(5.0)
    assert second.converged is True and second.gain.point == pytest.approx(0.2)
    lo, hi = second.gain.interval()
    assert lo <= 0.2 <= hi < ladder.UPPER
    assert lad.converged_budget() == 100
    rung, value = lad.time_to_accuracy()
    assert (rung.steps, rung.train_minutes) == (100, 2.0)
    assert value == pytest.approx(lad.rungs[-1].mean)
    assert "time to accuracy (within 0.5): 100 steps, 2.0 training minutes" in "\n".join(
        lad.lines()
    )
    assert lad.next_runs() == [] and "Next for the rule" not in "\n".join(lad.lines())


def test_when_longer_runs_lose_the_converged_value_is_the_converged_budgets(tmp_path):
    """An overfitting ladder (50 -> 100 steps gain 0.8 points, 100 -> 200 lose 1): 100 is
    converged, its rung is the converged value, and the 50-step run, still climbing, is not
    its time to accuracy although it is within 0.5 points of the 200-step run."""
    cfg = _cfg(tmp_path)
    seqs = [0.40, 0.42, 0.38, 0.41, 0.39, 0.40]
    for steps, shift, minutes in ((50, 0.0, 1.0), (100, 0.008, 2.0), (200, -0.002, 4.0)):
        for seed in (0, 1):
            finished_run(cfg, steps, seed, [v + shift + 0.001 * seed for v in seqs], minutes)
    lad = ladder.Ladder.of(cfg)
    assert [s.converged for s in lad.steps] == [False, True]
    assert lad.converged_rung().steps == 100
    rung, value = lad.time_to_accuracy()
    assert rung.steps == 100 and value == pytest.approx(lad.rungs[1].mean)
    assert "Converged value" in (text := "\n".join(lad.lines())) and "the 100-step rung" in text


def test_one_seed_or_a_wide_interval_is_not_judged(tmp_path):
    cfg = _cfg(tmp_path)
    for steps in (100, 200):
        finished_run(cfg, steps, 0, [0.4, 0.5])
    lad = ladder.Ladder.of(cfg)
    (step,) = lad.steps
    assert step.converged is None and "1 seed" in step.reason
    # what judges it: the second seed of both rungs
    assert lad.next_runs() == [(100, 1), (200, 1)]
    assert "Next for the rule: 100 steps seed 1, 200 steps seed 1." in lad.lines()
    finished_run(cfg, 100, 1, [0.41, 0.51])
    finished_run(cfg, 200, 1, [0.43, 0.53])  # +2 points on seed 1, +1 on the mean
    lad = ladder.Ladder.of(cfg)
    assert lad.steps[0].converged is False  # climbing: the longest rung's 2N on two seeds
    assert lad.next_runs() == [(400, 0), (400, 1)]
    # two seeds, no mean gain, but sequences that disagree by +-3 points: upper end >= 1
    cfg2 = _cfg(tmp_path / "wide")
    for seed in (0, 1):
        finished_run(cfg2, 100, seed, [0.40, 0.40, 0.40, 0.40])
        finished_run(cfg2, 200, seed, [0.43, 0.37, 0.43, 0.37])
    lad = ladder.Ladder.of(cfg2)
    assert lad.steps[0].converged is None and "upper end" in lad.steps[0].reason
    assert lad.time_to_accuracy() is None


def test_rungs_stop_at_the_first_missing_seed_and_need_counts(tmp_path):
    cfg = _cfg(tmp_path)
    finished_run(cfg, 100, 0, [0.4])
    finished_run(cfg, 100, 2, [0.5])  # seed 1 missing: seed 2 is not read
    (rung,) = ladder.Ladder.of(cfg).rungs
    assert rung.seeds == [0]
    (runs.Run.of(ladder.at_budget(cfg, 100, 0)).path / "counts.json").unlink()
    with pytest.raises(ValueError, match="counts.json: no 'val' counts"):
        ladder.Ladder.of(cfg)


def test_the_report_marks_a_row_by_its_ladder_where_2n_was_trained(tmp_path):
    """The row's own runs gain nothing in their last quarter (the curve says plateau), but
    the same runs at twice the budget gain 5 points: the row is still climbing."""
    from bevlab.report import matrix, tables, values, write
    from bevlab.report.tables import Run, seeded

    t = tables.by_id("3.8")
    row = next(r for r in t.rows if r.run == Run("seq_t"))
    cfg = _cfg(tmp_path)
    jobs = {}
    C = len(t.columns)
    for seed in (0, 1):
        for steps, shift in ((100, 0.0), (200, 0.05)):
            finished_run(cfg, steps, seed, [0.40 + shift, 0.42 + shift, 0.38 + shift])
            stored = runs.Run.of(ladder.at_budget(cfg, steps, seed))  # every class alike
            m = json.loads((stored.path / "metrics.json").read_text())
            m |= {f"val/IoU/{c}": m["val/mIoU"] for _, c in t.columns}
            (stored.path / "metrics.json").write_text(
                json.dumps(m | {"curve/last_quarter_gain": 0})
            )
            seqs = json.loads((stored.path / "counts.json").read_text())["val"]["sequences"]
            seqs = {q: [[v[0][0]] * C, [0.0] * C, [v[2][0]] * C] for q, v in seqs.items()}
            classes = [c for _, c in t.columns]
            (stored.path / "counts.json").write_text(
                json.dumps({"val": {"classes": classes, "samples": 6, "sequences": seqs}})
            )
        stored = runs.Run.of(ladder.at_budget(cfg, 100, seed))
        run = seeded(row.run, seed)
        jobs[run] = matrix.Job(run, [], ladder.at_budget(cfg, 100, seed), stored)
    r = values.bevlab_values(t, row, jobs, {}, seeds=2)
    assert r.gain == 0 and r.ladder is not None and r.ladder.upper.steps == 200
    assert r.climbing and f"{row.method} ↑" in write.cells(t, r)
    assert "2N (200 steps) gains +5.0" in r.status and "climbing" in r.status


def test_a_candidate_reaches_the_reference_at_its_least_close_budget_on_two_seeds(tmp_path):
    """Item 4's rule: within 0.5 points of the reference's converged value (its longest
    rung), the paired interval's lower end above -1, on 2 seeds; it qualifies when it
    also keeps the sign of the reference's comparison with IPM."""
    ref = _cfg(tmp_path)
    seqs = [0.40, 0.42, 0.38, 0.41, 0.39, 0.40]
    ipm = [0.35, 0.36, 0.34, 0.35, 0.37, 0.33]
    for steps, shift in ((100, 0.0), (200, 0.002)):
        for seed in (0, 1):
            finished_run(ref, steps, seed, [v + shift + 0.001 * seed for v in seqs], ipm=ipm)
    cand = OmegaConf.merge(ref, {"net": {"compress": "conv1x1"}})
    for steps, shift, minutes in ((50, -0.03, 0.5), (100, -0.002, 1.0), (200, 0.0, 2.0)):
        for seed in (0, 1) if steps > 50 else (0,):
            v = [v + shift + 0.001 * seed for v in seqs]
            finished_run(cand, steps, seed, v, minutes, ipm=ipm)
    reference, candidate = ladder.Ladder.of(ref), ladder.Ladder.of(cand)
    assert reference.converged_budget() == 100
    value = reference.converged_rung()
    assert value is reference.rungs[-1]  # training still gains a little: the longest rung
    far, near, _ = (ladder.reaches(r, value) for r in candidate.rungs)
    assert far[0].point == pytest.approx(-3.2) and far[1:] == (1, False)
    assert near[0].point == pytest.approx(-0.4) and near[1:] == (2, True)
    versus_ipm = ladder.minus_baselines(candidate.rungs[1])["baseline/IPM"]["mIoU"]
    assert versus_ipm.point == pytest.approx(100 * (np.mean(seqs) + 0.0005 - 0.002 - 0.35))
    text = "\n".join(ladder.against(candidate, reference))
    assert "its converged value (200 steps)" in text
    assert "Reaches it at 100 steps, 1.0 training minutes." in text
    assert "Qualifies (issue 38, item 4): yes" in text
    # one seed within 0.5 points is not enough
    assert ladder.reaches(candidate.rungs[0], candidate.rungs[0])[1:] == (1, False)


def test_a_candidate_that_loses_the_sign_of_a_comparison_does_not_qualify(tmp_path):
    """The candidate reaches the reference's mean, but where the reference beats IPM by
    5 points, the candidate is 5 points below its IPM: it changes the sign."""
    ref, cand = _cfg(tmp_path), _cfg(tmp_path / "candidate")
    seqs = [0.40, 0.42, 0.38, 0.41]
    for steps in (100, 200):
        for seed in (0, 1):
            finished_run(ref, steps, seed, seqs, ipm=[v - 0.05 for v in seqs])
            finished_run(cand, steps, seed, seqs, ipm=[v + 0.05 for v in seqs])
    kept = ladder.signs_kept(ladder.Ladder.of(cand).rungs[0], ladder.Ladder.of(ref).rungs[-1])
    assert kept["baseline/IPM"][2] == "no"
    text = "\n".join(ladder.against(ladder.Ladder.of(cand), ladder.Ladder.of(ref)))
    assert "Qualifies (issue 38, item 4): no: at 100 steps it loses the sign" in text


def test_a_run_ends_with_its_ladder_or_says_why_it_has_none(tmp_path):
    cfg = _cfg(tmp_path)
    finished_run(cfg, 100, 0, [0.4, 0.5])
    assert "| 100 | 1 | 45.00 |" in "\n".join(ladder.job_lines(cfg, records=None))
    density = _cfg(tmp_path / "density")
    run = runs.Run.of(density)
    run.path.mkdir(parents=True)
    (run.path / "metrics.json").write_text(json.dumps({"step": 100, "val/depth/abs_rel": 0.1}))
    run.save_config()
    (line,) = ladder.job_lines(density, records=None)
    assert line.startswith("no budget ladder: ") and "no 'val' counts" in line


@pytest.mark.parametrize("dotted", [False, True])
def test_a_recipe_whose_last_stage_has_its_own_budget_varies_that_one(tmp_path, dotted):
    """A recipe as the quick matrix trains it (``++stages.<name>.trainer.max_steps``): its
    ladder varies the last stage's budget, the earlier stages' held, so its rungs are the
    matrix's runs; without a stage budget, ``trainer.max_steps`` (every stage's)."""
    recipe = _cfg(tmp_path)
    recipe.mode = "rendbev"
    finetune = {"trainer.max_steps": 50} if dotted else {"trainer": {"max_steps": 50}}
    recipe.stages = {
        "pretrain": {"mode": "rendbev", "trainer": {"max_steps": 300}},
        "finetune": {"mode": "finetune", **finetune},
    }
    assert final_step(recipe) == 50  # the step its finished run's metrics.json holds
    c = ladder.at_budget(recipe, 100, 1)
    steps = {k: stage_config(c, o).trainer.max_steps for k, o in c.stages.items()}
    assert steps == {"pretrain": 300, "finetune": 100} and c.seed == 1
    assert c.trainer.max_steps == recipe.trainer.max_steps
    assert ladder.at_budget(c, 50, 0) == ladder.at_budget(recipe, 50, 0)  # the same run key
    finished_run(recipe, 50, 0, [0.3])
    finished_run(recipe, 100, 0, [0.4])
    assert [r.steps for r in ladder.Ladder.of(recipe).rungs] == [50, 100]
    del recipe.stages.finetune[next(iter(finetune))]
    c = ladder.at_budget(recipe, 100, 0)
    assert final_step(c) == c.trainer.max_steps == 100
    assert stage_config(c, c.stages.pretrain).trainer.max_steps == 300


def test_a_recipe_stage_has_the_ladder_of_its_own_runs(tmp_path):
    """``stage``: the ladder of a recipe's stage is read from the stage's own runs (those the
    recipes share), whatever the recipe's other stages."""
    recipe = _cfg(tmp_path)
    recipe.stages = {"pretrain": {"mode": "rendbev"}, "finetune": {"mode": "finetune"}}
    recipe.mode = "rendbev"
    pretrain = ladder.stage_job(recipe, "pretrain")
    assert "stages" not in pretrain and pretrain.trainer.max_steps == 100
    for seed in (0, 1):
        finished_run(pretrain, 100, seed, [0.40, 0.41, 0.39])
        finished_run(pretrain, 200, seed, [0.50, 0.51, 0.49])
    (step,) = ladder.Ladder.of(recipe, stage="pretrain").steps
    assert step.converged is False and step.gain.point == pytest.approx(10.0)
    assert ladder.Ladder.of(recipe).rungs == []  # the recipe itself never finished
    with pytest.raises(ValueError, match="stage 'field' not in the job's stages"):
        ladder.Ladder.of(recipe, stage="field")
    # after a density field, the stage trains (and is keyed) with that field's checkpoint
    recipe.stages = {"field": {"mode": "density"}, **recipe.stages}
    field, pretrain = ladder.stage_job(recipe, "field"), ladder.stage_job(recipe, "pretrain")
    assert pretrain.renderer.density.checkpoint == str(shared_checkpoint(field))


@pytest.mark.parametrize(
    "overrides",
    [
        ["model=skyeye", "trainer.max_steps=1000", "seed=1"],
        ["+experiment=nuscenes_40pct", "++stages.finetune.trainer.max_steps=500"],
    ],
)
def test_the_next_runs_commands_train_the_rungs_the_ladder_reads(overrides):
    """The ``bevlab-train`` arguments printed for a rung compose the run key the ladder
    reads at that budget and seed (a recipe's last stage's own budget where it sets one)."""
    from bevlab.config import config_hash
    from bevlab.sweep.trial import compose_train

    job = compose_train(overrides)
    args = ladder.train_overrides(job, overrides, 2000, 0)
    assert args[-1] == "seed=0" and sum(a.startswith("seed=") for a in args) == 1
    assert config_hash(compose_train(args)) == config_hash(ladder.at_budget(job, 2000, 0))
