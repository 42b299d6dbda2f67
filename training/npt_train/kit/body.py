"""Pose kit identities with batched torch forward kinematics and linear blend skinning (no Anny needed).

The recipe is Anny 0.6.2's `local-ref` parameterization (read from its code; the kit's `check_*` meshes
hold Anny's own output to test against). For bone c with parent p, rest pose
P_c = [R_c | h_c], reference orientation U_c and delta rotation D_c (root translation d_0, other bones none):

    A_c = U_c R_c^T,  q_c = A_p (h_c - h_p)                        (per identity, precomputed)
    G_0 = U_0^T D_0,  w_0 = U_0^T d_0;   G_c = G_p D_c,  w_c = w_p + G_p q_c
    T_c = [G_c A_c | w_c - G_c A_c h_c];  v' = sum_k w_k T_{i_k} [v; 1]

G_c is bone c's posed orientation relative to its reference orientation (W_c = [G_c U_c | w_c] in the
reference's notation); this form needs one 3x3 product per bone instead of two.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors import safe_open

from . import schema


def rotvec_to_matrix(rotvec: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula, [..., 3] -> [..., 3, 3]; exact at zero angle (the Taylor terms take over there)."""
    theta2 = (rotvec * rotvec).sum(-1, keepdim=True)
    theta = theta2.sqrt()
    small = theta2 < 1e-12
    safe = torch.where(small, torch.ones_like(theta), theta)
    # sin(t)/t and (1-cos(t))/t^2, with their series near 0 so that tiny rotations stay accurate.
    a = torch.where(small, 1 - theta2 / 6, torch.sin(safe) / safe)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(safe)) / (safe * safe))
    x, y, z = rotvec.unbind(-1)
    zero = torch.zeros_like(x)
    k = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(rotvec.shape[:-1] + (3, 3))
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device).expand_as(k)
    return eye + a[..., None] * k + b[..., None] * (k @ k)


@dataclass(frozen=True)
class BenchmarkPair:
    """One benchmark pair. Ground truth = `identity` in `pose`; the identity mesh is `identity` in
    `identity_pose`, the pose mesh `pose_identity` in `pose`, the Deformation-Transfer third mesh
    `pose_identity` in `identity_pose`. Poses are (pose set name, index)."""

    set: str
    identity: int
    identity_pose: tuple[str, int]
    pose_identity: int
    pose: tuple[str, int]


class BodyKit:
    """A loaded kit: identities, pose sets and benchmark manifest, posable in batches."""

    def __init__(self, tensors: dict[str, torch.Tensor], metadata: dict[str, str], device="cpu"):
        self.metadata = metadata
        self.device = torch.device(device)
        t = {k: v.to(self.device) for k, v in tensors.items()}
        self.faces = t["faces"].long()
        self.parents = [int(p) for p in t["bone_parents"].tolist()]
        self.bone_labels = json.loads(metadata["bone_labels"]) if "bone_labels" in metadata else None
        self.phenotypes = t["phenotypes"]

        # Rest vertices in f32, decoded once (the Rust crate does the same f32 sums).
        fit = t["rest_fit"].float()
        base = t["rest_mean"].float()[None] * fit[:, 0:1, :] + fit[:, 1:2, :]
        self.rest_vertices = base + t["rest_delta"].float() * t["rest_step"].float()[:, None, :]

        # Per-identity FK constants, in f64 so that the chain adds no error beyond f32 storage.
        poses = t["rest_bone_poses"].double()
        self._rest_rot = poses[:, :, :3, :3]
        self._heads = poses[:, :, :3, 3]
        self._u = t["ref_orientations"].double()
        self._a = self._u[None] @ self._rest_rot.transpose(-1, -2)
        parent = torch.tensor([max(p, 0) for p in self.parents], device=self.device)
        q = (self._a[:, parent] @ (self._heads - self._heads[:, parent])[..., None])[..., 0]
        q[:, 0] = 0.0
        self._q = q
        self._levels = _depth_levels(self.parents, self.device)

        # Influences as flat (bone, weight) lists per vertex, zero weights dropped, for embedding_bag: it
        # sums weighted rows of the bone-transform table without materialising the gathered rows
        # (4x faster on CPU than a dense [V, J] matmul, and exactly the same sums).
        idx, w = t["skin_indices"].long(), t["skin_weights"].float()
        nz = w != 0
        self._skin_bones = idx[nz]
        self._skin_weights = w[nz]
        self._skin_offsets = torch.cat([nz.new_zeros(1, dtype=torch.long), nz.sum(1).cumsum(0)[:-1]])
        # Homogeneous rest vertices, so that applying the blended 3x4 transforms is one bmm.
        ones = self.rest_vertices.new_ones(self.rest_vertices.shape[:2] + (1,))
        self._rest_h = torch.cat([self.rest_vertices, ones], -1)

        self.identity_sets = {s: t[schema.ids_key(s)].long() for s in schema.IDENTITY_SETS}
        self.pose_sets = {}
        self.pose_kinds = {}
        for s in schema.POSE_SETS:
            kr, kt, kk = schema.pose_keys(s)
            self.pose_sets[s] = (t[kr].float(), t[kt].float())
            self.pose_kinds[s] = t[kk].long()
        self.benchmark_table = t["benchmark"].long()
        self.check = (t["check_identity"].long(), t["check_pose"].long(), t["check_vertices"].float())

    @classmethod
    def load(cls, path: str | Path, device="cpu") -> "BodyKit":
        with safe_open(str(path), framework="np") as f:
            metadata = f.metadata() or {}
            if metadata.get("format") != schema.FORMAT:
                raise ValueError(f"{path}: not an {schema.FORMAT} file (format={metadata.get('format')!r})")
            tensors = {k: torch.from_numpy(np.ascontiguousarray(f.get_tensor(k))) for k in f.keys()}
        return cls(tensors, metadata, device)

    @property
    def vertex_count(self) -> int:
        return self.rest_vertices.shape[1]

    @property
    def bone_count(self) -> int:
        return len(self.parents)

    @property
    def identity_count(self) -> int:
        return self.rest_vertices.shape[0]

    def pose_set_len(self, pose_set: str) -> int:
        return self.pose_sets[pose_set][0].shape[0]

    def bone_transforms(self, identities, rotations, translation=None, heads=None) -> torch.Tensor:
        """Skinning transforms T_c [B, J, 3, 4] (f64). rotations: rotvecs [B, J, 3] or matrices [B, J, 3, 3].

        `heads` [B, J, 3] replaces the identities' rest bone heads (a stylized body, kit/stylize.py)."""
        ids = torch.as_tensor(identities, device=self.device).long().reshape(-1)
        rot = rotations.to(self.device, torch.float64)
        d = rotvec_to_matrix(rot) if rot.shape[-1] == 3 and rot.dim() == 3 else rot
        b, j = d.shape[0], d.shape[1]
        if ids.numel() == 1 and b > 1:
            ids = ids.expand(b)
        if ids.numel() != b or j != self.bone_count:
            raise ValueError(f"{ids.numel()} identities for {b} poses of {j} bones (kit has {self.bone_count})")
        u0t = self._u[0].T
        g = torch.empty(b, j, 3, 3, dtype=torch.float64, device=self.device)
        w = torch.empty(b, j, 3, dtype=torch.float64, device=self.device)
        g[:, 0] = u0t @ d[:, 0]
        if translation is None:
            w[:, 0] = 0.0
        else:
            w[:, 0] = torch.as_tensor(translation, device=self.device).double().reshape(b, 3) @ u0t.T
        if heads is None:
            q, h = self._q[ids], self._heads[ids]
        else:
            h = heads.to(self.device, torch.float64)
            parent = torch.tensor([max(p, 0) for p in self.parents], device=self.device)
            q = (self._a[ids][:, parent] @ (h - h[:, parent])[..., None])[..., 0]
            q[:, 0] = 0.0
        for bones, parents in self._levels:
            gp = g[:, parents]
            g[:, bones] = gp @ d[:, bones]
            w[:, bones] = w[:, parents] + (gp @ q[:, bones, :, None])[..., 0]
        rot_t = g @ self._a[ids]
        trans_t = w - (rot_t @ h[..., None])[..., 0]
        return torch.cat([rot_t, trans_t[..., None]], -1)

    def pose(self, identities, rotations, translation=None, rest=None, heads=None) -> torch.Tensor:
        """Posed vertices [B, V, 3] (f32) of identities [B] (or one) in poses `rotations` (+ root translation).

        `rest` [B, V, 3] and `heads` [B, J, 3] replace the identities' rest mesh and bone heads (both or
        neither: a stylized body from kit/stylize.py)."""
        ids = torch.as_tensor(identities, device=self.device).long().reshape(-1)
        if (rest is None) != (heads is None):
            raise ValueError("rest and heads replace the rest body together")
        t = self.bone_transforms(ids, rotations, translation, heads).float()
        b, j = t.shape[0], self.bone_count
        ids = ids.expand(b) if ids.numel() == 1 else ids
        nnz = self._skin_bones.numel()
        # One bag per (mesh, vertex): its influences' rows of the [B * J, 12] transform table.
        bones = (self._skin_bones[None, :] + (torch.arange(b, device=self.device) * j)[:, None]).reshape(-1)
        offsets = (self._skin_offsets[None, :] + (torch.arange(b, device=self.device) * nnz)[:, None]).reshape(-1)
        blended = torch.nn.functional.embedding_bag(
            bones, t.reshape(b * j, 12), offsets, mode="sum", per_sample_weights=self._skin_weights.repeat(b)
        )  # [B * V, 12]
        if rest is None:
            rest = self._rest_h[ids].reshape(-1, 4, 1)
        else:
            rest = torch.cat([rest.float(), rest.new_ones(rest.shape[:2] + (1,)).float()], -1).reshape(-1, 4, 1)
        return torch.bmm(blended.reshape(-1, 3, 4), rest).reshape(b, -1, 3)

    def posed(self, identities, pose_set: str, pose_indices) -> torch.Tensor:
        """Identities [B] in poses `pose_indices` [B] of a stored pose set."""
        rotvec, transl = self.pose_sets[pose_set]
        idx = torch.as_tensor(pose_indices, device=self.device).long().reshape(-1)
        return self.pose(identities, rotvec[idx], transl[idx])

    def rest(self, identity: int) -> torch.Tensor:
        return self.rest_vertices[identity]

    def benchmark(self) -> list[BenchmarkPair]:
        pairs = []
        for row in self.benchmark_table.tolist():
            s, ident, ips, ipi, pid, ps, pi = row
            pairs.append(
                BenchmarkPair(
                    set=schema.BENCHMARK_SETS[s],
                    identity=ident,
                    identity_pose=(schema.POSE_SETS[ips], ipi),
                    pose_identity=pid,
                    pose=(schema.POSE_SETS[ps], pi),
                )
            )
        return pairs

    def pair_meshes(self, pair: BenchmarkPair) -> dict[str, torch.Tensor]:
        """The four meshes of a pair: identity, pose, ground truth, and the DT third mesh, each [V, 3]."""
        def one(ident, ref):
            return self.posed([ident], ref[0], [ref[1]])[0]

        return {
            "identity": one(pair.identity, pair.identity_pose),
            "pose": one(pair.pose_identity, pair.pose),
            "ground_truth": one(pair.identity, pair.pose),
            "third": one(pair.pose_identity, pair.identity_pose),
        }


def _depth_levels(parents: list[int], device) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """Bones grouped by depth below the root, with their parents: each group is posed in one batched product."""
    depth = [0] * len(parents)
    for c in range(1, len(parents)):
        if not 0 <= parents[c] < c:
            raise ValueError(f"bone {c}: parent {parents[c]} must precede it")
        depth[c] = depth[parents[c]] + 1
    levels = []
    for lv in range(1, max(depth) + 1):
        bones = [c for c in range(len(parents)) if depth[c] == lv]
        levels.append(
            (torch.tensor(bones, device=device), torch.tensor([parents[c] for c in bones], device=device))
        )
    return levels
