"""safetensors weight files for npt: f32 tensors under state_dict names plus string metadata.

Metadata keys: ``config`` (``ModelConfig.to_json()``) and ``provenance`` (a JSON object: where the weights
came from). Golden files add ``golden.*`` tensors and a ``golden.resample_seed`` key.

We write the file ourselves instead of calling ``safetensors.torch.save_file`` because the library emits
``__metadata__`` in hash-map order, which changes from run to run; golden files must be byte-identical
across exports. The layout is the standard one (8-byte little-endian header length, JSON header padded
with spaces to a multiple of 8, then the raw little-endian data), and reading goes through the library.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping

import numpy as np
import torch
from safetensors import safe_open

from .model import NPT, ModelConfig


def write_safetensors(tensors: Mapping[str, torch.Tensor], metadata: Mapping[str, str], path) -> None:
    """Write f32 tensors (sorted by name) and string metadata (sorted by key) deterministically."""
    header: dict = {"__metadata__": {k: str(metadata[k]) for k in sorted(metadata)}}
    blobs = []
    offset = 0
    for name in sorted(tensors):
        arr = tensors[name].detach().to("cpu", torch.float32).contiguous().numpy().astype("<f4", copy=False)
        blob = arr.tobytes()
        header[name] = {"dtype": "F32", "shape": list(arr.shape), "data_offsets": [offset, offset + len(blob)]}
        blobs.append(blob)
        offset += len(blob)
    text = json.dumps(header, separators=(",", ":")).encode("utf-8")
    text += b" " * (-len(text) % 8)  # keeps the data section 8-byte aligned, as the format recommends
    tmp = f"{os.fspath(path)}.tmp"
    with open(tmp, "wb") as f:
        f.write(len(text).to_bytes(8, "little"))
        f.write(text)
        for blob in blobs:
            f.write(blob)
    os.replace(tmp, path)  # never leave a half-written weights file behind


def save_weights(
    model_or_state_dict,
    config: ModelConfig,
    path,
    provenance: dict,
    extra_tensors: Mapping[str, torch.Tensor] | None = None,
    extra_metadata: Mapping[str, str] | None = None,
) -> None:
    state = model_or_state_dict.state_dict() if isinstance(model_or_state_dict, torch.nn.Module) else model_or_state_dict
    tensors = dict(state)
    tensors.update(extra_tensors or {})
    metadata = {"config": config.to_json(), "provenance": json.dumps(provenance, sort_keys=True)}
    metadata.update(extra_metadata or {})
    write_safetensors(tensors, metadata, path)


def read_safetensors(path) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    with safe_open(os.fspath(path), framework="pt") as f:
        return {k: f.get_tensor(k) for k in f.keys()}, dict(f.metadata() or {})


def load_weights(path) -> tuple[dict[str, torch.Tensor], ModelConfig | None, dict]:
    """Returns (state_dict, config or None, provenance dict). ``golden.*`` tensors are left out."""
    tensors, metadata = read_safetensors(path)
    state = {k: v for k, v in tensors.items() if not k.startswith("golden.")}
    config = ModelConfig.from_json(metadata["config"]) if "config" in metadata else None
    provenance = json.loads(metadata["provenance"]) if "provenance" in metadata else {}
    return state, config, provenance


def load_model(path) -> tuple[NPT, dict]:
    """The network in a weights file, in eval mode, and its provenance; a clear error without config."""
    state, config, provenance = load_weights(path)
    if config is None:
        raise SystemExit(f"{path}: no config in the file's metadata")
    model = NPT(config)
    model.load_state_dict(state)
    return model.eval(), provenance
