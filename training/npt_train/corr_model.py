"""Correspondence network: every vertex of a human mesh -> a canonical body coordinate.

The canonical coordinate of a vertex is where the matching vertex sits on the kit's template (the mean
training identity in the rest pose, bounding-box centred, metres). Two meshes that share nothing (vertex
order, density, proportions) correspond through nearest neighbours in that space.

Built only from the layer types the npt engines already run for NPT: 1x1 convolutions (per-vertex matrix
multiplies), instance norm (no affine), ReLU, max-pool over vertices and concatenation of a per-vertex
feature with a broadcast global one. Two stages of global context (PointNet-style segmentation with a
second pooling, so every vertex sees the whole body twice):

    f1 = relu(IN(conv1 x))         3 -> w1
    f2 = relu(IN(conv2 f1))        w1 -> w2
    f3 = relu(IN(conv3 f2))        w2 -> w3,       g1 = max_v f3
    f4 = relu(IN(conv4 [f2, g1]))  w2 + w3 -> w4
    f5 = relu(IN(conv5 f4))        w4 -> w5,       g2 = max_v f5
    f6 = relu(IN(conv6 [f4, g2]))  w4 + w5 -> w6
    f7 = relu(IN(conv7 f6))        w6 -> w7
    out = conv8 f7                 w7 -> 3

corr-v1 has a flaw: the broadcast g1/g2 columns of the concatenation are constant over vertices, so the
instance norm right after conv4/conv6 subtracts their contribution exactly, and the network gets no pooled
context at all. corr-v2 (the default) adds the pooled code *after* the norm, as a per-channel bias:

    f4 = relu(IN(conv4 f2) + global4 g1)   conv4: w2 -> w4, global4: w3 -> w4 (one matrix-vector per mesh)
    f6 = relu(IN(conv6 f4) + global6 g2)   conv6: w4 -> w6, global6: w5 -> w6

so f4 and f6 move with the whole body's pooled features. The other layers are as in corr-v1.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

from .model import IN_EPS

ARCHITECTURES = ("corr-v1", "corr-v2")
ARCHITECTURE = "corr-v2"  # the default for new runs


@dataclass
class CorrConfig:
    widths: list[int] = field(default_factory=lambda: [64, 128, 256, 256, 512, 256, 128])
    architecture: str = ARCHITECTURE

    def __post_init__(self):
        widths = [int(w) for w in self.widths]
        if len(widths) != 7 or min(widths) < 1:
            raise ValueError(f"widths must be 7 positive ints, got {self.widths!r}")
        if self.architecture not in ARCHITECTURES:
            raise ValueError(f"architecture must be one of {ARCHITECTURES}, got {self.architecture!r}")
        self.widths = widths

    @property
    def pooled_after_norm(self) -> bool:
        return self.architecture == "corr-v2"

    def to_json(self) -> str:
        # Compact, fixed key order (the Rust side reads this text).
        return json.dumps({"architecture": self.architecture, "widths": self.widths}, separators=(",", ":"))

    @classmethod
    def from_json(cls, text: str) -> "CorrConfig":
        d = json.loads(text)
        if d.get("architecture") not in ARCHITECTURES:
            raise ValueError(f"not a correspondence config ({', '.join(ARCHITECTURES)}): {text}")
        return cls(list(d["widths"]), d["architecture"])

    def in_out(self) -> list[tuple[int, int]]:
        """(in, out) channels of conv1..conv8 (per-vertex layers)."""
        w1, w2, w3, w4, w5, w6, w7 = self.widths
        if self.pooled_after_norm:
            return [(3, w1), (w1, w2), (w2, w3), (w2, w4), (w4, w5), (w4, w6), (w6, w7), (w7, 3)]
        return [(3, w1), (w1, w2), (w2, w3), (w2 + w3, w4), (w4, w5), (w4 + w5, w6), (w6, w7), (w7, 3)]

    def global_in_out(self) -> dict[str, tuple[int, int]]:
        """(in, out) channels of the per-mesh layers on pooled codes (corr-v2 only)."""
        w1, w2, w3, w4, w5, w6, w7 = self.widths
        return {"global4": (w3, w4), "global6": (w5, w6)} if self.pooled_after_norm else {}

    def macs_per_vertex(self) -> int:
        return sum(a * b for a, b in self.in_out())


def _block(conv: nn.Conv1d, x: torch.Tensor) -> torch.Tensor:
    return F.relu(F.instance_norm(conv(x), eps=IN_EPS))


def _pool(feat: torch.Tensor) -> torch.Tensor:
    # Max-pool in fp32 (as NPT's: compiled bf16 amax backward gave NaN gradients on CPU).
    return feat.float().amax(dim=2, keepdim=True).to(feat.dtype)


def _with_global(local: torch.Tensor, feat: torch.Tensor) -> torch.Tensor:
    return torch.cat([local, _pool(feat).expand(-1, -1, local.shape[2])], dim=1)


def _block_with_bias(conv: nn.Conv1d, x: torch.Tensor, bias_conv: nn.Conv1d, pooled: torch.Tensor) -> torch.Tensor:
    # The pooled code enters after the norm, so it is not subtracted away (see the module docstring).
    return F.relu(F.instance_norm(conv(x), eps=IN_EPS) + bias_conv(pooled))


class CorrNet(nn.Module):
    def __init__(self, config: CorrConfig | None = None):
        super().__init__()
        self.config = config or CorrConfig()
        for i, (a, b) in enumerate(self.config.in_out(), start=1):
            setattr(self, f"conv{i}", nn.Conv1d(a, b, 1))
        for name, (a, b) in self.config.global_in_out().items():
            setattr(self, name, nn.Conv1d(a, b, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x [B, 3, V] (bounding-box centred, metres, kit facing) -> canonical coordinates [B, 3, V]."""
        if x.dim() != 3 or x.shape[1] != 3:
            raise ValueError(f"expected [B,3,V] input, got {tuple(x.shape)}")
        f1 = _block(self.conv1, x)
        f2 = _block(self.conv2, f1)
        f3 = _block(self.conv3, f2)
        if self.config.pooled_after_norm:
            f4 = _block_with_bias(self.conv4, f2, self.global4, _pool(f3))
            f5 = _block(self.conv5, f4)
            f6 = _block_with_bias(self.conv6, f4, self.global6, _pool(f5))
        else:
            f4 = _block(self.conv4, _with_global(f2, f3))
            f5 = _block(self.conv5, f4)
            f6 = _block(self.conv6, _with_global(f4, f5))
        f7 = _block(self.conv7, f6)
        return self.conv8(f7)
