"""Learning-rate schedules (``bevlab.lit.schedule``): the warm-up / stable / cool-down
schedule's shape, and its sameness across budgets until the cool-down."""

import pytest
import torch

from bevlab.lit.schedule import warmup_cosine, warmup_stable_decay


def _rates(factory, steps: int, **kw) -> list[float]:
    opt = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
    sched = factory(opt, total_steps=steps, **kw)
    out = []
    for _ in range(steps + 1):
        out.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    return out


def test_warmup_stable_decay_warms_holds_and_cools_to_zero():
    r = _rates(warmup_stable_decay, 100, warmup_fraction=0.05, decay_fraction=0.2)
    assert r[0] == pytest.approx(0.04) and r[4] < 1.0 and r[5] == 1.0
    assert all(v == 1.0 for v in r[5:80])  # the stable phase
    assert r[80] == 1.0 and r[85] == pytest.approx(1 - 0.5)  # 1 - sqrt(5 / 20)
    assert r[100] == 0.0 and all(a >= b for a, b in zip(r[80:], r[81:]))


def test_a_longer_wsd_run_is_the_shorter_one_until_its_cool_down():
    """With warm-up set in the same steps (5 % of 100 = 2.5 % of 200), a 200-step run's
    first 80 rates are the 100-step run's: its stable checkpoint is where the shorter
    budget's cool-down can branch off."""
    short = _rates(warmup_stable_decay, 100, warmup_fraction=0.05, decay_fraction=0.2)
    long = _rates(warmup_stable_decay, 200, warmup_fraction=0.025, decay_fraction=0.1)
    assert long[:80] == short[:80]
    cosine = _rates(warmup_cosine, 200)
    assert cosine[:80] != _rates(warmup_cosine, 100)[:80]  # cosine differs at every budget


@pytest.mark.parametrize("warm, decay", [(0.5, 0.6), (0.1, 0.0), (1.0, 0.1)])
def test_impossible_fractions_are_refused_by_name(warm, decay):
    opt = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
    with pytest.raises(ValueError, match="optim.scheduler"):
        warmup_stable_decay(opt, 100, warmup_fraction=warm, decay_fraction=decay)


def test_a_warmup_in_steps_makes_every_budget_one_run_until_its_cool_down():
    runs = {n: _rates(warmup_stable_decay, n, warmup_steps=5) for n in (100, 200, 400)}
    assert runs[400][:80] == runs[200][:80] == runs[100][:80]
    assert runs[400][:160] == runs[200][:160]
    assert runs[100][2] < 1.0 and runs[100][5] == 1.0 and runs[100][100] == 0.0
    with pytest.raises(ValueError, match="optim.scheduler.warmup_steps: expected 1 .. 80"):
        warmup_stable_decay(
            torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=1.0), 100, warmup_steps=90
        )
