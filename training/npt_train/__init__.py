"""PyTorch side of npt: the NPT model, safetensors weight I/O, golden vectors and a CPU benchmark."""

from .model import NPT, ModelConfig
from .resample import DEFAULT_RESAMPLE_SEED, resample_indices

__all__ = ["NPT", "ModelConfig", "DEFAULT_RESAMPLE_SEED", "resample_indices"]
