"""Convert a PyTorch NPT checkpoint (.pt/.pth state_dict) into an npt safetensors weights file.

``python -m npt_train.convert_checkpoint IN.pt OUT.safetensors [--variant maxpool|instance-norm]``

Widths are inferred from tensor shapes, then every name and shape is checked against ``NPT(config)``.
The variant cannot be inferred: both variants have identical names and shapes. The default is maxpool
because that is the model the reference ``train.py`` trains (and so what its released checkpoints are).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from .model import NPT, VARIANTS, ModelConfig
from .weights_io import save_weights


class ConvertError(ValueError):
    pass


def unwrap_state_dict(obj) -> dict[str, torch.Tensor]:
    """Accept a bare state_dict, {"state_dict": ...} / {"model": ...}, and strip DataParallel's "module."."""
    for key in ("state_dict", "model"):
        if isinstance(obj, dict) and isinstance(obj.get(key), dict):
            obj = obj[key]
            break
    if not isinstance(obj, dict) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise ConvertError("checkpoint is not a state_dict (a dict of tensor names to tensors)")
    if obj and all(k.startswith("module.") for k in obj):
        obj = {k[len("module."):]: v for k, v in obj.items()}
    return dict(obj)


def infer_config(state: dict[str, torch.Tensor], variant: str) -> ModelConfig:
    def out_channels(name: str) -> int:
        if name not in state:
            raise ConvertError(f"missing tensor {name!r} (needed to infer the layer widths)")
        return int(state[name].shape[0])

    enc = [out_channels(f"encoder.conv{k}.weight") for k in (1, 2, 3)]
    dec = [out_channels(f"decoder.conv{k}.weight") for k in (1, 2, 3)]
    return ModelConfig(variant, enc, dec)


def check_against_model(state: dict[str, torch.Tensor], config: ModelConfig) -> None:
    expected = {k: tuple(v.shape) for k, v in NPT(config).state_dict().items()}
    problems = [f"missing tensor {k!r} (expected shape {list(s)})" for k, s in expected.items() if k not in state]
    problems += [f"unexpected tensor {k!r} (shape {list(state[k].shape)})" for k in state if k not in expected]
    problems += [
        f"tensor {k!r} has shape {list(state[k].shape)}, expected {list(s)}"
        for k, s in expected.items()
        if k in state and tuple(state[k].shape) != s
    ]
    if problems:
        raise ConvertError("checkpoint does not match NPT " + config.to_json() + ":\n  " + "\n  ".join(problems))


def convert(in_path, out_path, variant: str = "maxpool") -> ModelConfig:
    # weights_only: a checkpoint is data; never run pickled code from a downloaded file.
    obj = torch.load(in_path, map_location="cpu", weights_only=True)
    state = unwrap_state_dict(obj)
    config = infer_config(state, variant)
    check_against_model(state, config)
    state = {k: v.to(torch.float32) for k, v in state.items()}
    provenance = {"source": Path(in_path).name, "converter": "npt_train.convert_checkpoint", "variant_assumed": variant}
    save_weights(state, config, out_path, provenance)
    return config


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("input", type=Path, help="PyTorch checkpoint (.pt / .pth)")
    ap.add_argument("output", type=Path, help="safetensors file to write")
    ap.add_argument("--variant", choices=VARIANTS, default=None,
                    help="architecture variant (default maxpool, what the reference train.py trains)")
    args = ap.parse_args(argv)
    variant = args.variant
    if variant is None:
        variant = "maxpool"
        print("note: --variant not given; assuming maxpool (the model the reference train.py trains). "
              "Checkpoints of both variants have identical tensors, so this cannot be detected.")
    try:
        config = convert(args.input, args.output, variant)
    except ConvertError as e:
        sys.exit(f"error: {args.input}: {e}")
    print(f"wrote {args.output}: {config.to_json()}")


if __name__ == "__main__":
    main()
