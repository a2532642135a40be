"""Rendered target pixels, packed: only the pixels a renderer could supervise.

About half of the pixels of a forward camera see the sky, or ground beyond the BEV grid:
their rendering is invalid, and sampling, scoring and masking it cost as much as a valid
one (measured on 8 x 8 targets of 192 x 108, half of them valid: depth rendering plus
balanced BCE, forward and backward, 0.68x the time of the dense layout on 2 threads).
``RenderedPixels`` carries the M valid pixels of B x S target views of H x W: the
rendered values (C, M) and each pixel's flat index into (B, S, H, W). Loss terms read
them as a batch of one with M pixels: predictions (1, C, M).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class RenderedPixels:
    values: torch.Tensor  # (C, M) rendered logits (or probabilities) at the valid pixels
    index: torch.Tensor  # (M,) long, flat index into (B, S, H, W), increasing
    shape: tuple[int, int, int, int]  # (B, S, H, W) of the target views

    @classmethod
    def from_dense(cls, values: torch.Tensor, valid: torch.Tensor) -> RenderedPixels:
        """values (B, S, C, H, W) and valid (B, S, H, W) -> the valid pixels."""
        B, S, C, H, W = values.shape
        index = valid.flatten().nonzero().squeeze(1)
        return cls(_per_class(values, C)[:, index], index, (B, S, H, W))

    @property
    def frame(self) -> torch.Tensor:
        """(M,) long: each pixel's target view, a flat index into (B, S)."""
        return self.index // (self.shape[2] * self.shape[3])

    def take(self, t: torch.Tensor) -> torch.Tensor:
        """Per-pixel data of the targets at the valid pixels: (B, S, H, W) -> (M,), or one
        value a class (B, S, C, H, W) -> (C, M)."""
        if t.dim() == 4:
            return t.reshape(-1)[self.index]
        return _per_class(t, t.shape[2])[:, self.index]

    def dense(self) -> tuple[torch.Tensor, torch.Tensor]:
        """values (B, S, C, H, W), zero at invalid pixels, and valid (B, S, H, W)."""
        B, S, H, W = self.shape
        C = self.values.shape[0]
        out = self.values.new_zeros(C, B * S * H * W).index_copy(1, self.index, self.values)
        valid = torch.zeros(B * S * H * W, dtype=torch.bool, device=self.index.device)
        valid[self.index] = True
        return (
            out.view(C, B, S, H, W).permute(1, 2, 0, 3, 4).contiguous(),
            valid.view(B, S, H, W),
        )


def _per_class(t: torch.Tensor, C: int) -> torch.Tensor:
    """(B, S, C, H, W) -> (C, B * S * H * W): a row a class, columns the flat pixel index."""
    B, S, _, H, W = t.shape
    return t.reshape(B * S, C, H * W).transpose(0, 1).reshape(C, -1)
