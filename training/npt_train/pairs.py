"""Training pairs from the body kit, as the reference draws them, on random vertex subsets.

Each sample: an identity in a random pose (the identity mesh), a target pose worn by a different identity
(the pose mesh), and the identity in the target pose (ground truth). Identity and ground truth share one
vertex subset/permutation, the pose mesh gets an independent one, so no correspondence leaks through
vertex order. Meshes are centred on their full-mesh bounding-box centres (the reference's
normalization), exactly as the tools do at inference time.

Subsets: the network is point-wise except for per-channel statistics over vertices, so a uniform subset
of vertices estimates the full-mesh statistics. The edge loss needs whole triangles, so the identity
subset is built from whole faces: `S // 3` random faces contribute their vertices, the rest of the
subset is filled with random other vertices, and the edge loss runs over those faces only.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .kit.body import BodyKit


def bbox_center(v: torch.Tensor) -> torch.Tensor:
    """[..., V, 3] -> [..., 1, 3]."""
    return (v.amax(dim=-2, keepdim=True) + v.amin(dim=-2, keepdim=True)) * 0.5


@dataclass
class Batch:
    pose: torch.Tensor  # [B, 3, S] centred pose-mesh subset
    identity: torch.Tensor  # [B, 3, S] centred identity-mesh subset
    target: torch.Tensor  # [B, 3, S] centred ground truth, same vertices as identity
    faces: list[torch.Tensor]  # per sample [K, 3] faces into the subset (for the edge loss)


class PairSampler:
    def __init__(
        self,
        kit: BodyKit,
        identity_sets: list[str],
        pose_sets: list[str],
        subset: int | None,
        seed: int,
        nonuniform: float = 0.0,
    ):
        self.kit = kit
        self.ids = torch.cat([kit.identity_sets[s] for s in identity_sets])
        # Pose pool as (rotvec, translation) rows of the chosen sets.
        rot = [kit.pose_sets[s][0] for s in pose_sets]
        tr = [kit.pose_sets[s][1] for s in pose_sets]
        self.rot = torch.cat(rot)
        self.transl = torch.cat(tr)
        self.subset = subset
        self.gen = torch.Generator().manual_seed(seed)
        self.faces = kit.faces
        self.V = kit.vertex_count
        # Share of samples whose identity and pose subsets are denser on one side of a random plane
        # than on the other (as meshes from other tools are); 0 draws no extra random numbers, so
        # runs without it sample exactly as before.
        self.nonuniform = nonuniform

    def state(self) -> torch.Tensor:
        return self.gen.get_state()

    def set_state(self, s: torch.Tensor) -> None:
        self.gen.set_state(s)

    def _randint(self, n: int, size: int) -> torch.Tensor:
        return torch.randint(0, n, (size,), generator=self.gen)

    def sample(self, batch: int) -> Batch:
        n_ids, n_poses = len(self.ids), len(self.rot)
        i = self._randint(n_ids, batch)
        # A different identity wears the target pose.
        j = (i + 1 + self._randint(n_ids - 1, batch)) % n_ids
        ident, other = self.ids[i], self.ids[j]
        p_id, p_tgt = self._randint(n_poses, batch), self._randint(n_poses, batch)
        with torch.no_grad():
            all_ids = torch.cat([ident, other, ident])
            all_p = torch.cat([p_id, p_tgt, p_tgt])
            meshes = self.kit.pose(all_ids, self.rot[all_p], self.transl[all_p])
        idm, posem, gt = meshes[:batch], meshes[batch : 2 * batch], meshes[2 * batch :]
        idm = idm - bbox_center(idm)
        posem = posem - bbox_center(posem)
        gt = gt - bbox_center(gt)

        S = self.subset or self.V
        poses, idents, targets, faces = [], [], [], []
        for b in range(batch):
            w_id = self._density(idm[b]) if S < self.V else None
            w_pose = self._density(posem[b]) if S < self.V else None
            vid, f = self._identity_subset(S, w_id)
            if w_pose is None:
                vp = torch.randperm(self.V, generator=self.gen)[:S]
            else:
                vp = torch.multinomial(w_pose, S, replacement=False, generator=self.gen)
            poses.append(posem[b, vp].T)
            idents.append(idm[b, vid].T)
            targets.append(gt[b, vid].T)
            faces.append(f)
        return Batch(torch.stack(poses), torch.stack(idents), torch.stack(targets), faces)

    def _density(self, mesh: torch.Tensor) -> torch.Tensor | None:
        """Per-vertex sampling weights for a non-uniform subset, or None for a uniform one: 1 on one
        side of a random plane through the bounding-box centre, U(0.1, 1) on the other."""
        if self.nonuniform <= 0:
            return None
        if float(torch.rand((), generator=self.gen)) >= self.nonuniform:
            return None
        normal = torch.randn(3, generator=self.gen)
        normal = normal / normal.norm().clamp_min(1e-8)
        sparse = 0.1 + 0.9 * float(torch.rand((), generator=self.gen))
        side = (mesh - bbox_center(mesh)[0]) @ normal >= 0
        return torch.where(side, torch.tensor(1.0), torch.tensor(sparse))

    def _identity_subset(self, S: int, weights: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        F = self.faces.shape[0]
        if S >= self.V:
            perm = torch.randperm(self.V, generator=self.gen)
            inv = torch.empty_like(perm)
            inv[perm] = torch.arange(self.V)
            return perm, inv[self.faces]
        if weights is None:
            picked = self.faces[torch.randperm(F, generator=self.gen)[: S // 3]]
        else:
            face_w = weights[self.faces].mean(dim=1)
            picked = self.faces[torch.multinomial(face_w, S // 3, replacement=False, generator=self.gen)]
        verts = torch.unique(picked.reshape(-1))
        mask = torch.ones(self.V, dtype=torch.bool)
        mask[verts] = False
        rest = torch.nonzero(mask)[:, 0]
        if weights is None:
            fill = rest[torch.randperm(len(rest), generator=self.gen)[: S - len(verts)]]
        else:
            fill = rest[torch.multinomial(weights[rest], S - len(verts), replacement=False, generator=self.gen)]
        chosen = torch.cat([verts, fill])
        chosen = chosen[torch.randperm(S, generator=self.gen)]
        inv = torch.full((self.V,), -1, dtype=torch.long)
        inv[chosen] = torch.arange(S)
        return chosen, inv[picked]


def edge_loss(pred: torch.Tensor, ident: torch.Tensor, faces: list[torch.Tensor]) -> torch.Tensor:
    """Mean over faces of sum over its 3 edges of |len_pred / len_identity - 1| (reference's edge loss)."""
    total = []
    for b, f in enumerate(faces):
        p = pred[b].T  # [S, 3]
        q = ident[b].T
        e = 0.0
        for i, j in ((0, 1), (1, 2), (2, 0)):
            lp = (p[f[:, i]] - p[f[:, j]]).norm(dim=1)
            lq = (q[f[:, i]] - q[f[:, j]]).norm(dim=1).clamp_min(1e-8)
            e = e + (lp / lq - 1).abs()
        total.append(e.mean())
    return torch.stack(total).mean()
