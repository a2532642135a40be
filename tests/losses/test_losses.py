import torch

from bevlab.losses import BalancedBCE, Dice, WeightedCE, count_multilabel


def test_invalid_elements_never_contribute():
    logits = torch.randn(2, 3, 4, 5, requires_grad=True)
    ml = torch.rand(2, 3, 4, 5) > 0.5
    ids = torch.randint(0, 3, (2, 4, 5))
    valid = torch.zeros(2, 4, 5, dtype=torch.bool)
    valid[:, :2] = True
    for term, target in (
        (BalancedBCE(3), ml),
        (WeightedCE(3), ids),
        (Dice(3, multilabel=True), ml),
    ):
        logits.grad = None
        term(logits, target, valid).backward()
        assert logits.grad[:, :, 2:].abs().sum() == 0 and logits.grad[:, :, :2].abs().sum() > 0


def test_balanced_bce_pos_weight():
    t = torch.zeros(1, 2, 10, 10, dtype=torch.bool)
    t[0, 0, :1] = True  # class 0: 10 positives, 90 negatives
    t[0, 1, :5] = True  # class 1: 50 / 50
    pos, neg = count_multilabel(t, torch.ones(1, 10, 10, dtype=torch.bool))
    term = BalancedBCE(2)
    term.set_counts(pos, neg)
    assert torch.allclose(term.pos_weight, torch.tensor([3.0, 1.0]))


def test_weighted_ce_checks_weight_length():
    import pytest

    with pytest.raises(ValueError, match="expected 3 weights"):
        WeightedCE(3, class_weights=[1.0, 2.0])


def test_compiled_terms_equal_eager_at_every_pixel_count_and_follow_new_counts():
    """What ``loss.compile=true`` runs: each term compiled once with dynamic shapes; the
    rendered pixel count M changes every batch."""
    C = 4
    make = {
        "bce": lambda: BalancedBCE(C),
        "ce": lambda: WeightedCE(C, class_weights=[1.0, 2.0, 0.5, 1.5]),
        "dice": lambda: Dice(C, multilabel=True),
    }
    for name, new in make.items():
        eager, compiled = new(), new()
        compiled.compile(dynamic=True)
        for M in (3000, 4100):
            logits = torch.randn(1, C, M, requires_grad=True)
            if name == "ce":
                target = torch.randint(0, C, (1, M))
                target[0, :50] = 255  # ignored
            else:
                target = torch.rand(1, C, M) > 0.7
            valid = torch.rand(1, M) > 0.2
            a = eager(logits, target, valid)
            (ga,) = torch.autograd.grad(a, logits)
            b = compiled(logits, target, valid)
            (gb,) = torch.autograd.grad(b, logits)
            assert torch.allclose(a, b, rtol=1e-5), name
            assert torch.allclose(ga, gb, rtol=1e-4, atol=1e-9), name
    # class weights estimated after compilation reach the compiled term
    eager, compiled = BalancedBCE(C), BalancedBCE(C)
    compiled.compile(dynamic=True)
    logits, target = torch.randn(1, C, 2000), torch.rand(1, C, 2000) > 0.9
    valid = torch.ones(1, 2000, dtype=torch.bool)
    compiled(logits, target, valid)
    for term in (eager, compiled):
        term.set_counts(torch.tensor([10.0, 20, 30, 40]), torch.tensor([1000.0, 50, 30, 10]))
    assert torch.allclose(eager(logits, target, valid), compiled(logits, target, valid), rtol=1e-5)


def test_weighted_ce_is_pytorchs_weighted_mean_without_a_sync():
    """sum(w l) / sum(w) over labelled pixels, as F.cross_entropy's mean; no labelled pixel
    gives 0 with zero gradients (the old guard asked the host with .any() every step)."""
    import torch.nn.functional as F

    torch.manual_seed(0)
    w = torch.tensor([0.5, 2.0, 1.0, 3.0])
    ce = WeightedCE(4, class_weights=w.tolist())
    logits = torch.randn(2, 4, 5, 6, requires_grad=True)
    targets, valid = torch.randint(0, 4, (2, 5, 6)), torch.rand(2, 5, 6) > 0.3
    want = F.cross_entropy(logits, torch.where(valid, targets, 255), weight=w, ignore_index=255)
    assert torch.allclose(ce(logits, targets, valid), want, rtol=1e-6)
    none = ce(logits, targets, torch.zeros_like(valid))
    none.backward()
    assert none == 0 and not logits.grad.any()
