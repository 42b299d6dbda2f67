"""Golden vectors of the correspondence network (``corr-v1`` and ``corr-v2``, ``npt_train.corr_model``): a
small seeded CorrNet per case, meshes of awkward vertex counts and PyTorch's output for each, for checking
the Rust engines.

``python -m npt_train.export_corr_golden --out tests/data`` writes ``golden_<case>.safetensors``, each
holding every weight under its state_dict name (``conv1.weight`` ... ``conv8.bias``, and for corr-v2
``global4`` / ``global6``) plus, for mesh k,
``golden.mesh.<k>`` [V_k, 3] (network frame: bounding-box centred) and ``golden.output.<k>`` [V_k, 3]
(the model run on that mesh alone, batch 1); metadata ``config`` (``CorrConfig.to_json()``),
``golden.meshes`` (decimal count) and ``provenance``. Float32 throughout; bytes are deterministic
(``weights_io.write_safetensors``). Same weight init and point clouds as ``export_golden``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from .corr_model import CorrConfig, CorrNet
from .export_golden import init_golden_weights_, random_cloud
from .weights_io import read_safetensors, write_safetensors

# name -> (widths, vertex counts of the meshes, torch seed, architecture). Widths are multiples of no
# tile, SIMD width or reduction depth (below and above 64 output channels, reductions of 3, 17, 40, 70,
# 65, 19, and for corr-v2's pooled codes 67 and 33); 4 vertices is the fewest the engines accept, 37 is
# under one 64-column tile, 1001 leaves a ragged one.
CASES = {
    "corr_awkward": ([17, 40, 67, 70, 33, 65, 19], [4, 37, 1001], 2001, "corr-v1"),
    "corr_v2_awkward": ([17, 40, 67, 70, 33, 65, 19], [4, 37, 1001], 2002, "corr-v2"),
}


def make_case(name: str) -> tuple[CorrNet, dict[str, torch.Tensor]]:
    widths, counts, seed, architecture = CASES[name]
    gen = torch.Generator().manual_seed(seed)
    model = CorrNet(CorrConfig(widths, architecture)).eval()
    init_golden_weights_(model, gen)
    tensors = {}
    with torch.inference_mode():
        for k, v in enumerate(counts):
            mesh = random_cloud(gen, v)  # [V, 3]
            out = model(mesh.T.unsqueeze(0))  # [1, 3, V]
            tensors[f"golden.mesh.{k}"] = mesh
            tensors[f"golden.output.{k}"] = out[0].T.contiguous()
    return model, tensors


def export_case(name: str, out_dir) -> Path:
    model, tensors = make_case(name)
    path = Path(out_dir) / f"golden_{name}.safetensors"
    provenance = {
        "kind": "golden",
        "case": name,
        "generator": "npt_train.export_corr_golden",
        "torch_seed": CASES[name][2],
        "weights": "N(0, 1/sqrt(fan_in)) conv weights, N(0, 0.1) biases; not trained",
        "dtype": "float32",
    }
    metadata = {
        "config": model.config.to_json(),
        "provenance": json.dumps(provenance, sort_keys=True),
        "golden.meshes": str(len(CASES[name][1])),
    }
    write_safetensors({**model.state_dict(), **tensors}, metadata, path)
    return path


def load_corr_golden(path) -> dict:
    """Returns {"state_dict", "config", "meshes", "outputs"} of a corr golden file."""
    tensors, metadata = read_safetensors(path)
    n = int(metadata["golden.meshes"])
    return {
        "state_dict": {k: v for k, v in tensors.items() if not k.startswith("golden.")},
        "config": CorrConfig.from_json(metadata["config"]),
        "meshes": [tensors[f"golden.mesh.{k}"] for k in range(n)],
        "outputs": [tensors[f"golden.output.{k}"] for k in range(n)],
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, required=True, help="output folder, e.g. tests/data")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    for name in CASES:
        path = export_case(name, args.out)
        print(f"wrote {path} ({path.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
