"""How well two facing criteria find a pose mesh's facing (the prototype behind npt's `--facing auto`).

    python -m npt_train.facing_check assets/weights/npt-mid-maxpool.safetensors --meshes 30

For kit pose meshes (random identities in the benchmark sets' poses, 2,048 random vertices unless
``--pose-vertices`` says otherwise), each
turned all four quarter ways about the up axis, it scores every candidate turn back to the
network's front by (a) the self-transfer error (the mesh as both pose and identity; mean squared
change) and (b) the chamfer distance of a transfer onto a random rest-shape identity to the turned
pose, and by their product, and counts how often the right turn scores lowest. The Rust tools use
the product (`crates/npt-core/src/facing.rs`); this is a measurement, not the tools' code path
(no placement or sampling as in Rust).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import torch

from .kit.body import BodyKit
from .pairs import bbox_center
from .weights_io import load_model


def turn(p: torch.Tensor, k: int) -> torch.Tensor:
    for _ in range(k % 4):
        p = torch.stack([-p[:, 1], p[:, 0], p[:, 2]], 1)
    return p


@torch.no_grad()
def scores(model, pose, identity):
    """Per residual turn 0..3 (0 = right): self-transfer error and chamfer distance."""
    selfs, chamfers = [], []
    i = identity - bbox_center(identity)
    for k in range(4):
        q = turn(pose, k)
        q = q - bbox_center(q)
        y = model(q.T[None], q.T[None])[0].T
        selfs.append(float(((y - bbox_center(y) - q) ** 2).mean()))
        y = model(q.T[None], i.T[None])[0].T
        d = torch.cdist(y - bbox_center(y), q)
        chamfers.append(float(0.5 * (d.min(1).values.mean() + d.min(0).values.mean())))
    return np.array(selfs), np.array(chamfers)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("weights")
    ap.add_argument("--kit", default="assets/kit/anny_kit.safetensors")
    ap.add_argument("--meshes", type=int, default=30)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--pose-vertices", type=int, default=2048, help="random pose vertices scored")
    ap.add_argument("--identity-vertices", type=int, default=1500, help="random identity vertices")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    kit = BodyKit.load(a.kit)
    model, _ = load_model(a.weights)
    g = torch.Generator().manual_seed(a.seed)
    n_ids = kit.phenotypes.shape[0]
    print("set           self-transfer  chamfer  product  (right turn lowest, of N)")
    for name in ["seen", "unseen", "wide_unseen"]:
        rot, tr = kit.pose_sets[name]
        idx = torch.randperm(rot.shape[0], generator=g)[: a.meshes]
        ids = torch.randint(0, n_ids, (len(idx),), generator=g)
        wins = np.zeros(3, dtype=int)
        for mesh in kit.pose(ids, rot[idx], tr[idx]):
            pose = mesh.float()[torch.randperm(mesh.shape[0], generator=g)[: a.pose_vertices]]
            ident = kit.rest_vertices[int(torch.randint(0, n_ids, (1,), generator=g))].float()
            ident = ident[torch.randperm(ident.shape[0], generator=g)[: a.identity_vertices]]
            s, c = scores(model, pose, ident)
            wins += [int(s.argmin() == 0), int(c.argmin() == 0), int((s * c).argmin() == 0)]
        print(f"{name:12s}  {wins[0]:13d}  {wins[1]:7d}  {wins[2]:7d}  (N = {len(idx)})", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
