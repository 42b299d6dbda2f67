"""Golden vectors: small seeded NPT models with inputs and the PyTorch output, for checking other backends.

``python -m npt_train.export_golden --out tests/data`` writes ``golden_<case>.safetensors``, each holding
every model weight under its state_dict name plus ``golden.pose`` [B, Vp, 3], ``golden.identity`` [Vi, 3]
(one identity shared by the batch) and ``golden.output`` [B, Vi, 3]; metadata ``config``,
``golden.resample_seed`` (decimal) and ``provenance``. Everything is computed in float32, as a user would.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import torch

from .model import NPT, ModelConfig
from .resample import DEFAULT_RESAMPLE_SEED
from .weights_io import read_safetensors, save_weights

# Awkward widths (odd, not multiples of 4/8/16) so tiled kernels must handle remainders.
ENCODER_WIDTHS = [16, 24, 61]
DECODER_WIDTHS = [64, 33, 17]

# name -> (variant, batch, pose vertices, identity vertices, torch seed)
CASES = {
    "instance_norm": ("instance-norm", 2, 150, 150, 1001),
    "maxpool": ("maxpool", 2, 150, 150, 1002),
    "instance_norm_diffcount": ("instance-norm", 2, 211, 150, 1003),
    "maxpool_diffcount": ("maxpool", 1, 97, 150, 1004),
}


def init_golden_weights_(model: NPT, gen: torch.Generator) -> None:
    """Conv weights ~ N(0, std 1/sqrt(fan_in)), biases ~ N(0, std 0.1).

    Not the reference's N(0, 0.02) init: with that, activations shrink layer by layer and the output is ~0,
    so a broken backend could still "match". Unit-gain weights keep every layer's signal alive.
    """
    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith(".weight"):
                p.copy_(torch.randn(p.shape, generator=gen) / math.sqrt(p.shape[1]))
            else:
                p.copy_(torch.randn(p.shape, generator=gen) * 0.1)


def random_cloud(gen: torch.Generator, vertices: int) -> torch.Tensor:
    """[V, 3] points in roughly [-1, 1], centred on the bounding-box centre as the reference centres meshes."""
    # Anisotropic normal noise: a body-like elongated blob; the extra cube term bends it a little.
    p = torch.randn(vertices, 3, generator=gen) * torch.tensor([0.25, 0.15, 0.4])
    p = p + 0.3 * p[:, 2:3] ** 3 * torch.tensor([1.0, 0.5, 0.0])
    return p - (p.amax(0) + p.amin(0)) / 2


def make_case(name: str) -> tuple[NPT, dict[str, torch.Tensor], int]:
    variant, batch, vp, vi, seed = CASES[name]
    gen = torch.Generator().manual_seed(seed)
    model = NPT(ModelConfig(variant, ENCODER_WIDTHS, DECODER_WIDTHS)).eval()
    init_golden_weights_(model, gen)
    pose = torch.stack([random_cloud(gen, vp) for _ in range(batch)])  # [B, Vp, 3]
    identity = random_cloud(gen, vi)  # [Vi, 3]
    with torch.inference_mode():
        out = model(pose.transpose(1, 2), identity.T.unsqueeze(0).expand(batch, 3, vi), DEFAULT_RESAMPLE_SEED)
    tensors = {"golden.pose": pose, "golden.identity": identity, "golden.output": out.transpose(1, 2).contiguous()}
    return model, tensors, DEFAULT_RESAMPLE_SEED


def export_case(name: str, out_dir) -> Path:
    model, tensors, resample_seed = make_case(name)
    path = Path(out_dir) / f"golden_{name}.safetensors"
    provenance = {
        "kind": "golden",
        "case": name,
        "generator": "npt_train.export_golden",
        "torch_seed": CASES[name][4],
        "weights": "N(0, 1/sqrt(fan_in)) conv weights, N(0, 0.1) biases; not trained",
        "dtype": "float32",
    }
    save_weights(model, model.config, path, provenance, extra_tensors=tensors,
                 extra_metadata={"golden.resample_seed": str(resample_seed)})
    return path


def load_golden(path) -> dict:
    """Returns {"state_dict", "config", "resample_seed", "pose", "identity", "output"} of a golden file."""
    tensors, metadata = read_safetensors(path)
    return {
        "state_dict": {k: v for k, v in tensors.items() if not k.startswith("golden.")},
        "config": ModelConfig.from_json(metadata["config"]),
        "resample_seed": int(metadata["golden.resample_seed"]),
        "pose": tensors["golden.pose"],
        "identity": tensors["golden.identity"],
        "output": tensors["golden.output"],
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, required=True, help="output folder, e.g. tests/data")
    args = ap.parse_args(argv)
    torch.set_num_threads(2)
    args.out.mkdir(parents=True, exist_ok=True)
    for name in CASES:
        path = export_case(name, args.out)
        print(f"wrote {path} ({path.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
