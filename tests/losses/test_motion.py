"""Motion masking: dynamic classes supervised on the reference frame only."""

import pytest
import torch

from bevlab.losses import BalancedBCE, Dice
from bevlab.losses.motion import dynamic_class_mask, mask_dynamic

NAMES = ["road", "car", "sidewalk", "person"]
DYN = dynamic_class_mask(NAMES, ["car", "person", "bus"])


def test_dynamic_class_mask_keeps_the_datasets_classes_and_names_the_key():
    assert DYN.tolist() == [False, True, False, True]
    with pytest.raises(ValueError, match=r"motion.dynamic_classes: none of \['bus'\]"):
        dynamic_class_mask(NAMES, ["bus"])


def test_multilabel_dynamic_channels_only_on_the_reference_frame():
    target = torch.zeros(2, 4, 3, 5, dtype=torch.bool)
    valid = torch.ones(2, 3, 5, dtype=torch.bool)
    valid[:, 0, 0] = False
    is_ref = torch.tensor([True, False])
    v = mask_dynamic(target, valid, is_ref, DYN, multilabel=True)
    assert v.shape == (2, 4, 3, 5)
    assert torch.equal(v[0], valid[0].expand(4, 3, 5))  # reference: every class
    assert v[1, [0, 2]].equal(valid[1].expand(2, 3, 5))  # other frame: static classes
    assert not v[1, [1, 3]].any()  # ... and no dynamic class


def test_multiclass_pixels_of_dynamic_classes_only_on_the_reference_frame():
    target = torch.tensor([[[0, 1, 2, 3, 255]], [[0, 1, 2, 3, 255]]])
    valid = target != 255
    v = mask_dynamic(target, valid, torch.tensor([True, False]), DYN, multilabel=False)
    assert v.tolist() == [[[True, True, True, True, False]], [[True, False, True, False, False]]]


@pytest.mark.parametrize("term", [BalancedBCE(4), Dice(4, multilabel=True)])
def test_multilabel_terms_take_a_mask_per_class(term):
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(2, 4, 3, 5, generator=g)
    target = torch.rand(2, 4, 3, 5, generator=g) > 0.5
    valid = torch.rand(2, 3, 5, generator=g) > 0.3
    # a per-class mask equal on every class is the shared mask
    per_class = valid.unsqueeze(1).expand(2, 4, 3, 5)
    assert term(logits, target, per_class) == pytest.approx(term(logits, target, valid).item())
    # a masked-out channel does not change the loss, whatever it predicts
    m = mask_dynamic(target, valid, torch.tensor([False, False]), DYN, multilabel=True)
    other = logits.clone()
    other[:, [1, 3]] = 50.0
    assert term(other, target, m) == pytest.approx(term(logits, target, m).item())
    assert term(other, target, valid) != pytest.approx(term(logits, target, valid).item())
