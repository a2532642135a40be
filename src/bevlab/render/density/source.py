"""A trained density field, frozen, as the density source of ``VolumetricRenderer``.

Each ray of a target frame t' is answered by the field run on that target's own image
I^{t'} (thesis Section 3.3.3: "a feature map extracted from I^{t'} from which the ray is
cast"), so every sample of a ray projects onto the ray's own pixel: the feature is
sampled once per ray and the MLP once per sample.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from bevlab.geometry import normalise_pixels
from bevlab.models.weights import load_prefixed_weights
from bevlab.render.density.field import DensityField


def load_field_weights(field: nn.Module, path: str | Path, prefix: str = "field.") -> None:
    """Load the ``prefix``-ed weights of a Lightning checkpoint (a ``mode=density`` run's
    ``checkpoints/last.ckpt``) into ``field``; a missing file, a missing or an unexpected
    key, or a shape mismatch is an error naming the file and the keys."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"renderer.density.checkpoint: {path} does not exist (train a density field "
            f"with 'bevlab-train +experiment=density_field', or use a *_bts recipe, "
            f"which trains one as its first stage)"
        )
    load_prefixed_weights(
        field, path, prefix, "the density field checkpoint does not match renderer.density.field"
    )


class FieldDensity(nn.Module):
    """Args:
    field: a ``DensityField`` (or any module with ``encode``, ``ray_features``,
        ``densities``, see ``bevlab.render.density.field``).
    checkpoint: a ``mode=density`` checkpoint; ``None`` only to check a config before
        the field is trained (rendering with it is then an error).
    encode_batch: images encoded at once (bounds the encoder's memory).
    """

    def __init__(self, field: DensityField, checkpoint: str | None = None, encode_batch: int = 16):
        super().__init__()
        self.field, self.checkpoint, self.encode_batch = field, checkpoint, encode_batch
        if checkpoint is not None:
            load_field_weights(field, checkpoint)
        self.field.requires_grad_(False)
        self.field.eval()

    def train(self, mode: bool = True) -> FieldDensity:
        """The field stays in eval mode (frozen batch statistics) while RendBEV trains."""
        super().train(mode)
        self.field.eval()
        return self

    @torch.no_grad()
    def prepare(
        self, tgt_image: torch.Tensor | None, pixels: torch.Tensor, size: tuple[int, int]
    ) -> dict:
        """Features of each target image once per step: ``tgt_image`` (B, S, 3, H, W) and
        the rendered rays' ``pixels`` (N, 2) of a (H, W) target -> {"feats": (B * S, F, Hf,
        Wf), "uv": (N, 2) the rays as normalised image coordinates}."""
        if self.checkpoint is None:
            raise ValueError(
                "renderer.density.checkpoint is null: set it to a trained density field "
                "(a mode=density run's checkpoints/last.ckpt)"
            )
        if tgt_image is None:
            raise ValueError(
                "renderer.density=FieldDensity needs the target images in the batch: use "
                "renderer=volumetric_field (it sets data.target_images=true)"
            )
        images = tgt_image.flatten(0, 1)
        feats = torch.cat([self.field.encode(x) for x in images.split(self.encode_batch)], 0)
        return {"feats": feats, "uv": normalise_pixels(pixels, *size)}

    @torch.no_grad()
    def forward(
        self, z: torch.Tensor, context: dict, rays: tuple[int, int], **unused
    ) -> torch.Tensor:
        """Densities (B, S, n, m) per metre at z-depths ``z`` (B, S, n, m) of rays lo:hi."""
        B, S, n, _ = z.shape
        uv = context["uv"][rays[0] : rays[1]].expand(B * S, n, 2)
        f = self.field.ray_features(context["feats"], uv)  # (B * S, n, F)
        sigma = self.field.densities(f, uv, z.reshape(B * S, n, -1))
        return sigma.reshape(z.shape)
