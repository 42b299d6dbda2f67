"""The PyTorch refinement used to choose the Rust refinement's default behaves as the Rust one."""

import math

import torch

from npt_train.refine_sweep import refine
from npt_train.train import edge_distortion, unique_edges


def tube(rings=12, around=10):
    pts, faces = [], []
    for k in range(rings):
        for j in range(around):
            t = 2 * math.pi * j / around
            r = 0.1 + 0.03 * math.sin(3 * t)
            pts.append([r * math.cos(t), r * math.sin(t), 0.05 * k])
    for k in range(rings - 1):
        for j in range(around):
            a, b = k * around + j, k * around + (j + 1) % around
            faces += [[a, b, b + around], [a, b + around, a + around]]
    return torch.tensor(pts), torch.tensor(faces)


def test_identity_is_a_fixed_point_and_noise_is_removed():
    p, f = tube()
    edges = unique_edges(f)
    assert torch.allclose(refine(p, p, edges, 0.003), p, atol=1e-5)
    g = torch.Generator().manual_seed(0)
    c, s = math.cos(1.1), math.sin(1.1)
    turn = torch.tensor([[1.0, 0, 0], [0, c, -s], [0, s, c]])
    truth = p @ turn.T
    ragged = truth + (torch.rand(p.shape, generator=g) * 2 - 1) * 0.02
    out = refine(p, ragged, edges, 0.003)
    assert edge_distortion(out, p, edges) < 0.25 * edge_distortion(ragged, p, edges)
    assert ((out - truth) ** 2).sum() < 0.5 * ((ragged - truth) ** 2).sum()
