import torch

from bevlab.metrics import MaskedIoU


def test_multiclass_iou_matches_hand_computation():
    # 1 x 2 x 3 grid, 3 classes; the last cell is invalid
    target = torch.tensor([[[0, 1, 1], [2, 2, 0]]])
    pred_ids = torch.tensor([[[0, 1, 2], [2, 0, 1]]])
    valid = torch.tensor([[[True, True, True], [True, True, False]]])
    logits = torch.nn.functional.one_hot(pred_ids, 3).permute(0, 3, 1, 2).float()
    m = MaskedIoU(3, multilabel=False)
    m.update(logits[:, :, :1], target[:, :1], valid[:, :1])  # accumulated over two updates
    m.update(logits[:, :, 1:], target[:, 1:], valid[:, 1:])
    r = m.compute()
    # class 0: TP (0,0), FP (1,1) -> 1/2; class 1: TP (0,1), FN (0,2) -> 1/2;
    # class 2: TP (1,0), FP (0,2), FN (1,1) -> 1/3; (1,2) is invalid
    assert torch.allclose(r["iou"], torch.tensor([0.5, 0.5, 1 / 3], dtype=torch.float64))


def test_multilabel_means_over_all_and_present_classes():
    target = torch.zeros(1, 3, 2, 2, dtype=torch.bool)
    target[0, 0] = True  # class 0 everywhere, class 1 and 2 absent
    logits = torch.full((1, 3, 2, 2), -5.0)
    logits[0, 0, 0] = 5.0  # class 0 predicted on the first row only
    logits[0, 1, 0, 0] = 5.0  # one false positive of class 1
    m = MaskedIoU(3, multilabel=True)
    m.update(logits, target, torch.ones(1, 2, 2, dtype=torch.bool))
    r = m.compute()
    assert torch.allclose(r["iou"], torch.tensor([0.5, 0.0, 0.0], dtype=torch.float64))
    assert abs(r["miou"].item() - 0.5 / 3) < 1e-9  # the thesis' Mean: all classes
    assert abs(r["miou_present"].item() - 0.5) < 1e-9  # PON's mean: classes with ground truth
