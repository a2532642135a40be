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
