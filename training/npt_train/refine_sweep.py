"""Choose the refinement's smoothing length on validation pairs (never the test set).

    python -m npt_train.refine_sweep assets/weights/npt-mid-maxpool.safetensors --pairs 8 \
        --lambdas 0.0003,0.001,0.003,0.01,0.03,0.1,0.3

The Rust tools refine the network's result onto the identity's surface (`crates/npt-core/src/
refine.rs`: as-rigid-as-possible edges of the identity plus lambda x distance to the result,
rotations per vertex, conjugate gradients). This is the same objective and alternation in PyTorch
(rotations by SVD instead of Mueller's iteration), run on validation identities in train_ext poses,
printing PMD x 1e-4 against the ground truth and edge distortion against the identity for each
lambda. Rust's `--smoothing` s relates to lambda by lambda = (mean edge / (s x sqrt(area)))^2.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch

from .kit.body import BodyKit
from .pairs import bbox_center
from .train import edge_distortion, unique_edges, validation_pairs
from .weights_io import load_model


class Laplacian:
    """Uniform graph Laplacian of a mesh's unique edges, applied matrix-free."""

    def __init__(self, edges: torch.Tensor, n: int):
        self.i, self.j, self.n = edges[:, 0], edges[:, 1], n

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        d = x[self.i] - x[self.j]
        return torch.zeros_like(x).index_add_(0, self.i, d).index_add_(0, self.j, -d)


def conjugate_gradients(apply, b, x, steps=2000, tol=1e-8):
    r = b - apply(x)
    p, rs = r.clone(), (r * r).sum(0)
    stop = (b * b).sum(0) * tol * tol
    for _ in range(steps):
        if bool((rs <= stop).all()):
            break
        ap = apply(p)
        a = rs / (p * ap).sum(0)
        x = x + a * p
        r = r - a * ap
        rn = (r * r).sum(0)
        p, rs = r + (rn / rs) * p, rn
    return x


def refine(rest: torch.Tensor, result: torch.Tensor, edges: torch.Tensor, lam: float, iterations=4):
    """argmin over x of sum |(x_i - x_j) - R_ij (p_i - p_j)|^2 + lam sum |x_i - r_i|^2 (f64)."""
    p, r = rest.double(), result.double()
    lap = Laplacian(edges, len(p))
    i, j = edges[:, 0], edges[:, 1]
    dp = p[i] - p[j]
    x = r.clone()
    for _ in range(iterations):
        dx = x[i] - x[j]
        outer = dp[:, :, None] * dx[:, None, :]
        s = torch.zeros(len(p), 3, 3, dtype=torch.float64).index_add_(0, i, outer).index_add_(0, j, outer)
        u, _, vh = torch.linalg.svd(s)
        flip = torch.linalg.det(vh.transpose(1, 2) @ u.transpose(1, 2)) < 0
        vh[flip, 2, :] *= -1
        rot = vh.transpose(1, 2) @ u.transpose(1, 2)
        g = (0.5 * (rot[i] + rot[j]) @ dp[:, :, None])[:, :, 0]
        b = torch.zeros_like(p).index_add_(0, i, g).index_add_(0, j, -g) + lam * r
        x = conjugate_gradients(lambda y: lap(y) + lam * y, b, x)
    return x.float()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("weights")
    ap.add_argument("--kit", default="assets/kit/anny_kit.safetensors")
    ap.add_argument("--pairs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=4242)
    ap.add_argument("--lambdas", default="0.0003,0.001,0.003,0.01,0.03,0.1,0.3")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    kit = BodyKit.load(a.kit)
    model, _ = load_model(a.weights)
    edges = unique_edges(kit.faces)
    lams = [float(x) for x in a.lambdas.split(",")]
    rows = {"raw": ([], [])} | {lam: ([], []) for lam in lams}
    rot, tr = kit.pose_sets["train_ext"]
    t0 = time.time()
    for ident, other, p_id, p_tgt in validation_pairs(kit, a.pairs, seed=a.seed):
        m = kit.pose(torch.tensor([ident, other, ident]), rot[[p_id, p_tgt, p_tgt]], tr[[p_id, p_tgt, p_tgt]])
        m = m - bbox_center(m)
        identity, pose, truth = m[0], m[1], m[2]
        with torch.no_grad():
            pred = model(pose.T[None], identity.T[None])[0].T
        pred = pred - bbox_center(pred)

        def score(x, key):
            x = x - bbox_center(x)
            rows[key][0].append(float(((x - truth) ** 2).mean()) * 1e4)
            rows[key][1].append(edge_distortion(x, identity, edges))

        score(pred, "raw")
        for lam in lams:
            score(refine(identity, pred, edges, lam), lam)
    mean_edge = float((kit.rest_vertices[0][edges[:, 0]] - kit.rest_vertices[0][edges[:, 1]]).norm(dim=1).mean())
    print(f"{a.pairs} validation pairs, {time.time() - t0:.0f} s; mean edge {mean_edge * 100:.2f} cm (identity 0)")
    print("lambda    length (m)  PMD x1e-4  edge distortion")
    for key, (pmd, ed) in rows.items():
        length = "" if key == "raw" else f"{mean_edge / key ** 0.5:.3f}"
        print(f"{key!s:>8}  {length:>10}  {np.mean(pmd):9.2f}  {np.mean(ed):15.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
