"""NPT (Neural Pose Transfer, Wang et al. CVPR 2020) in PyTorch.

Parameter names match the public reference implementation exactly, so its checkpoints load unchanged.
All convolutions are 1x1 ``Conv1d`` (per-vertex matrix multiplies); InstanceNorm has no affine parameters
and no running statistics, so the state_dict holds conv weights and biases only.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

from .resample import DEFAULT_RESAMPLE_SEED, resample_indices

VARIANTS = ("instance-norm", "maxpool")
IN_EPS = 1e-5


@dataclass
class ModelConfig:
    variant: str = "instance-norm"
    encoder_widths: list[int] = field(default_factory=lambda: [64, 128, 1024])
    decoder_widths: list[int] = field(default_factory=lambda: [1027, 513, 256])

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        for name in ("encoder_widths", "decoder_widths"):
            widths = [int(w) for w in getattr(self, name)]
            if len(widths) != 3 or min(widths) < 1:
                raise ValueError(f"{name} must be 3 positive ints, got {getattr(self, name)!r}")
            setattr(self, name, widths)

    @classmethod
    def paper(cls, variant: str = "instance-norm") -> "ModelConfig":
        return cls(variant, [64, 128, 1024], [1027, 513, 256])

    @classmethod
    def slim(cls, variant: str = "instance-norm") -> "ModelConfig":
        return cls(variant, [64, 128, 256], [259, 129, 64])

    def to_json(self) -> str:
        # Compact, fixed key order: the Rust side and the golden files rely on this exact text shape.
        return json.dumps(
            {"variant": self.variant, "encoder_widths": self.encoder_widths, "decoder_widths": self.decoder_widths},
            separators=(",", ":"),
        )

    @classmethod
    def from_json(cls, text: str) -> "ModelConfig":
        d = json.loads(text)
        return cls(d["variant"], list(d["encoder_widths"]), list(d["decoder_widths"]))

    def macs_per_vertex(self) -> int:
        """Multiply-adds per identity vertex over every 1x1 conv, the SPAdaIN 3->C convs included.

        The encoder runs on pose vertices; counting it per identity vertex is exact when Vp == Vi.
        """
        e1, e2, e3 = self.encoder_widths
        d1, d2, d3 = self.decoder_widths
        encoder = 3 * e1 + e1 * e2 + e2 * e3
        block = lambda c: 3 * c * c + 6 * 3 * c  # conv1, conv2, conv_res + 3 SPAdaINs x (gamma, beta)
        decoder = (e3 + 3) * d1 + block(d1) + d1 * d2 + block(d2) + d2 * d3 + block(d3) + d3 * 3
        return encoder + decoder


def _conv(cin: int, cout: int) -> nn.Conv1d:
    return nn.Conv1d(cin, cout, 1)


def _instance_norm(x: torch.Tensor) -> torch.Tensor:
    # Per sample and channel over vertices, biased variance, no affine (as nn.InstanceNorm1d defaults).
    return F.instance_norm(x, eps=IN_EPS)


class PoseEncoder(nn.Module):
    def __init__(self, widths: list[int]):
        super().__init__()
        e1, e2, e3 = widths
        self.conv1 = _conv(3, e1)
        self.conv2 = _conv(e1, e2)
        self.conv3 = _conv(e2, e3)

    def forward(self, pose: torch.Tensor) -> torch.Tensor:
        x = F.relu(_instance_norm(self.conv1(pose)))
        x = F.relu(_instance_norm(self.conv2(x)))
        return F.relu(_instance_norm(self.conv3(x)))


class SPAdaIN(nn.Module):
    """IN(x) * gamma(id) + beta(id): per-vertex modulation from the identity mesh's xyz."""

    def __init__(self, channels: int, normalize: bool = True):
        super().__init__()
        self.conv_weight = _conv(3, channels)
        self.conv_bias = _conv(3, channels)
        self.normalize = normalize  # False in the maxpool variant's first block (modulation only)

    def forward(self, x: torch.Tensor, identity: torch.Tensor) -> torch.Tensor:
        if self.normalize:
            x = _instance_norm(x)
        return x * self.conv_weight(identity) + self.conv_bias(identity)


class SPAdaINResBlock(nn.Module):
    def __init__(self, channels: int, normalize: bool = True):
        super().__init__()
        self.spadain1 = SPAdaIN(channels, normalize)
        self.conv1 = _conv(channels, channels)
        self.spadain2 = SPAdaIN(channels, normalize)
        self.conv2 = _conv(channels, channels)
        self.spadain_res = SPAdaIN(channels, normalize)
        self.conv_res = _conv(channels, channels)

    def forward(self, x: torch.Tensor, identity: torch.Tensor) -> torch.Tensor:
        y = self.conv1(F.relu(self.spadain1(x, identity)))
        y = self.conv2(F.relu(self.spadain2(y, identity)))
        return y + self.conv_res(F.relu(self.spadain_res(x, identity)))


class Decoder(nn.Module):
    def __init__(self, in_channels: int, widths: list[int], first_block_normalizes: bool):
        super().__init__()
        d1, d2, d3 = widths
        self.conv1 = _conv(in_channels, d1)
        self.spadain_block1 = SPAdaINResBlock(d1, normalize=first_block_normalizes)
        self.conv2 = _conv(d1, d2)
        self.spadain_block2 = SPAdaINResBlock(d2)
        self.conv3 = _conv(d2, d3)
        self.spadain_block3 = SPAdaINResBlock(d3)
        self.conv4 = _conv(d3, 3)

    def forward(self, y: torch.Tensor, identity: torch.Tensor) -> torch.Tensor:
        # No ReLU between the convs and the blocks, as in the reference.
        x = self.spadain_block1(self.conv1(y), identity)
        x = self.spadain_block2(self.conv2(x), identity)
        x = self.spadain_block3(self.conv3(x), identity)
        return 2 * torch.tanh(self.conv4(x))


class NPT(nn.Module):
    def __init__(self, config: ModelConfig | None = None):
        super().__init__()
        self.config = config or ModelConfig.paper()
        self.encoder = PoseEncoder(self.config.encoder_widths)
        self.decoder = Decoder(
            self.config.encoder_widths[2] + 3,
            self.config.decoder_widths,
            first_block_normalizes=self.config.variant != "maxpool",
        )

    def forward(
        self, pose: torch.Tensor, identity: torch.Tensor, resample_seed: int = DEFAULT_RESAMPLE_SEED
    ) -> torch.Tensor:
        """pose [B, 3, Vp], identity [B, 3, Vi] -> identity mesh in the pose, [B, 3, Vi]."""
        if pose.dim() != 3 or identity.dim() != 3 or pose.shape[1] != 3 or identity.shape[1] != 3:
            raise ValueError(f"expected [B,3,V] inputs, got pose {tuple(pose.shape)} identity {tuple(identity.shape)}")
        if pose.shape[0] != identity.shape[0]:
            raise ValueError(f"batch sizes differ: pose {pose.shape[0]}, identity {identity.shape[0]}")
        vp, vi = pose.shape[2], identity.shape[2]
        feat = self.encoder(pose)
        if self.config.variant == "maxpool":
            # In fp32: under bf16 autocast, torch.compile's amax backward otherwise found no element
            # equal to the max and gave NaN gradients (torch 2.15, CPU). The values are the same.
            feat = feat.float().amax(dim=2, keepdim=True).expand(-1, -1, vi)
        elif vp != vi:
            # Resample after the encoder so its InstanceNorm statistics come from the whole pose mesh.
            idx = torch.tensor(resample_indices(vp, vi, resample_seed), dtype=torch.long, device=feat.device)
            feat = feat.index_select(2, idx)
        return self.decoder(torch.cat([feat, identity], dim=1), identity)
