"""Train as you infer? Validation PMD of a model against the size of the pose mesh it is given.

    python -m npt_train.subset_gap assets/weights/npt-mid-maxpool.safetensors --sizes 512,1024,2048,4096,0

Training feeds the network random vertex subsets (1,024 by default) of the pose mesh; inference feeds the
whole mesh (13,718 kit vertices). In the max-pool variant the pose code is a maximum over the pose
vertices, and a maximum over 13,718 points is not the one over 1,024: this prints the validation PMD
x 1e-4 for each pose-mesh size (0 = the whole mesh) on the same pairs, identity always whole.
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
    p.add_argument("weights", type=Path)
    p.add_argument("--kit", default="assets/kit/anny_kit.safetensors")
    p.add_argument("--pairs", type=int, default=32)
    p.add_argument("--sizes", default="512,1024,2048,4096,0")
    p.add_argument("--seed", type=int, default=7777)
    p.add_argument("--threads", type=int, default=2)
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    kit = BodyKit.load(a.kit)
    model, _ = load_model(a.weights)
    pairs = validation_pairs(kit, a.pairs, seed=a.seed)
    for size in (int(s) for s in a.sizes.split(",")):
        v, _ = validate(model, kit, pairs, torch.device("cpu"), pose_subset=size or None)
        print(f"pose vertices {size or kit.vertex_count:6d}: val PMD x1e-4 {v:8.3f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
