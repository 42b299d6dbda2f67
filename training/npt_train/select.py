"""Pick between weights files on a larger validation sample than training logs (never the test set).

    python -m npt_train.select training/runs/r/best.safetensors final.safetensors --pairs 128

Training validates on 16 pairs every few hundred steps, which is noisy (+-5 x 1e-4 between
neighbouring checkpoints here); this scores candidates on `--pairs` other validation pairs
(validation identities in train_ext poses, drawn from a different seed) and prints the mean PMD x 1e-4
of each and its mean edge-length distortion against the identity (as `npt eval` reports it), best
first by PMD.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from .kit.body import BodyKit
from .train import validate, validation_pairs
from .weights_io import load_model


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("weights", nargs="+", type=Path)
    p.add_argument("--kit", default="assets/kit/anny_kit.safetensors")
    p.add_argument("--pairs", type=int, default=128)
    p.add_argument("--seed", type=int, default=7777, help="differs from training's validation seeds (1000 + run seed)")
    p.add_argument("--threads", type=int, default=2)
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    kit = BodyKit.load(a.kit)
    pairs = validation_pairs(kit, a.pairs, seed=a.seed)
    scores = []
    for w in a.weights:
        model, prov = load_model(w)
        pmd, distortion = validate(model, kit, pairs, torch.device("cpu"))
        scores.append((pmd, distortion, w, prov.get("steps")))
    print("PMD x1e-4  edge distortion")
    for v, ed, w, steps in sorted(scores, key=lambda s: s[0]):
        print(f"{v:9.3f}  {ed:9.4f}  step {steps}  {w}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
