"""Smoke training: a tiny model trained for a few steps on kit meshes, exported as a golden case.

    python -m npt_train.smoke --out tests/data/golden_trained_smoke.safetensors

The file holds the trained weights (with the trainer's provenance metadata) and, in the golden format of
`export_golden`, one kit pair (decimated to a few hundred vertices to stay small) with PyTorch's output,
so the Rust engines can check that they load a trainer export and compute what PyTorch computes.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import torch

from .kit.body import BodyKit
from .model import NPT
from .pairs import bbox_center
from .resample import DEFAULT_RESAMPLE_SEED
from .train import main as train_main
from .weights_io import load_weights, save_weights

TINY = "[8,16,32],[35,16,8]"


def run(out: Path, kit_path: str, steps: int = 8) -> Path:
    with tempfile.TemporaryDirectory() as tmp:
        train_main([
            "--kit", kit_path, "--run", tmp, "--config", TINY, "--variant", "maxpool", "--data", "protocol",
            "--steps", str(steps), "--batch", "2", "--subset", "256", "--val-every", str(steps),
            "--val-pairs", "1", "--threads", "1", "--device", "cpu", "--log-every", "1",
            # A large step so a few steps move the output well away from the near-zero init.
            "--lr", "1e-2", "--warmup", "1",
        ])
        state, config, provenance = load_weights(Path(tmp) / "best.safetensors")
    model = NPT(config).eval()
    model.load_state_dict(state)
    kit = BodyKit.load(kit_path)
    g = torch.Generator().manual_seed(7)
    keep_p = torch.randperm(kit.vertex_count, generator=g)[:300]
    keep_i = torch.randperm(kit.vertex_count, generator=g)[:240]
    ident = kit.identity_sets["test"][0]
    other = kit.identity_sets["test"][1]
    meshes = kit.posed([int(other), int(ident)], "unseen", [0, 0])
    pose = meshes[0, keep_p]
    identity = kit.posed([int(ident)], "seen", [0])[0, keep_i]
    pose = pose - bbox_center(pose)
    identity = identity - bbox_center(identity)
    with torch.inference_mode():
        y = model(pose.T[None], identity.T[None], DEFAULT_RESAMPLE_SEED)[0].T.contiguous()
    provenance = dict(provenance, kind="golden", case="trained_smoke", generator="npt_train.smoke")
    save_weights(model, config, out, provenance,
                 extra_tensors={"golden.pose": pose[None], "golden.identity": identity, "golden.output": y[None]},
                 extra_metadata={"golden.resample_seed": str(DEFAULT_RESAMPLE_SEED)})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--kit", default="assets/kit/anny_kit.safetensors")
    args = ap.parse_args(argv)
    print(run(args.out, args.kit))


if __name__ == "__main__":
    main()
