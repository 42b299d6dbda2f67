"""Everything that calls Anny itself (only the kit builder needs it)."""

from __future__ import annotations

import numpy as np
import torch

from . import schema
from .poses import RigGeometry
from .rotations import rotvec_to_matrix

# The model the kit is made of: default anny.Anny() (rig anny, topology anny, local-ref, LBS), float64.
ANNY_CONFIG = {"rig": "anny", "topology": "anny", "pose_parameterization": "local-ref", "skinning": "lbs"}
# Phenotypes the kit leaves at Anny's default.
OTHER_PHENOTYPES_DEFAULT = 0.5


def load_model():
    import anny

    model = anny.Anny()
    cfg = model.config
    if cfg.pose_parameterization != "local-ref" or model.dtype != torch.float64:
        raise RuntimeError(f"unexpected Anny defaults: {cfg}, dtype {model.dtype}")
    return model


def anny_version() -> str:
    import anny

    return anny.__version__


def phenotype_kwargs(values: np.ndarray) -> dict[str, torch.Tensor]:
    """[B, 6] values (schema.PHENOTYPES order) -> Anny's phenotype_kwargs."""
    v = torch.as_tensor(np.asarray(values, dtype=np.float64))
    return {name: v[:, i] for i, name in enumerate(schema.PHENOTYPES)}


def deltas(rotvec: np.ndarray, transl: np.ndarray | None) -> torch.Tensor:
    """[B, J, 3] rotvecs (+ [B, 3] root translation) -> Anny's pose_parameters [B, J, 4, 4] (f64)."""
    b, j = rotvec.shape[:2]
    d = np.tile(np.eye(4), (b, j, 1, 1))
    d[:, :, :3, :3] = rotvec_to_matrix(rotvec.astype(np.float64))
    if transl is not None:
        d[:, 0, :3, 3] = transl
    return torch.as_tensor(d)


@torch.no_grad()
def rest_data(model, phenotypes: np.ndarray, batch: int = 32):
    """Rest vertices [N, V, 3] and rest bone poses [N, J, 4, 4] (f64) of each identity."""
    verts, poses = [], []
    for i in range(0, len(phenotypes), batch):
        out = model(phenotype_kwargs=phenotype_kwargs(phenotypes[i : i + batch]))
        verts.append(out["rest_vertices"].numpy())
        poses.append(out["rest_bone_poses"].numpy())
    return np.concatenate(verts), np.concatenate(poses)


@torch.no_grad()
def posed(model, phenotypes: np.ndarray, rotvec: np.ndarray, transl: np.ndarray | None, batch: int = 16):
    """Anny's own posed vertices [B, V, 3] (f64) for per-item phenotypes [B, 6] and poses."""
    out = []
    for i in range(0, len(rotvec), batch):
        sl = slice(i, i + batch)
        res = model(
            pose_parameters=deltas(rotvec[sl], None if transl is None else transl[sl]),
            phenotype_kwargs=phenotype_kwargs(phenotypes[sl]),
        )
        out.append(res["vertices"].numpy())
    return np.concatenate(out)


@torch.no_grad()
def rig_geometry(model, mid_phenotype: np.ndarray) -> RigGeometry:
    out = model(phenotype_kwargs=phenotype_kwargs(mid_phenotype[None]))
    heads = out["bone_poses"][0, :, :3, 3].numpy()  # identity deltas: the reference pose
    return RigGeometry(model.bone_labels, model.bone_parents, model.reference_bone_orientations.numpy(), heads)


class CollisionCheck:
    """Counts self-intersecting triangles with Anny's SelfInterpenetrationModule.

    Triangles are tested only against triangles of other collision groups: a group is one bone, except that
    each foot's toes, the head with its eyes, and each hand (wrist, metacarpals, fingers) form one group.
    Anny groups the toes and eyes itself; the hands are grouped here because curled fingers of a
    skinned mesh always press into their neighbours, which is contact within the hand, not a broken pose.
    """

    def __init__(self, model):
        import warp as wp
        from anny.utils.collision import SelfInterpenetrationModule, get_intersection_kernel

        module = SelfInterpenetrationModule(model)
        groups = [self.group(label) for label in model.bone_labels]
        ids = {g: i for i, g in enumerate(sorted(set(groups)))}  # sorted: no hash-order dependence
        bone_bit = [1 << ids[g] for g in groups]
        idx = model.vertex_bone_indices.cpu().numpy()
        w = model.vertex_bone_weights.cpu().numpy()
        vmask = [0] * len(idx)
        for v in range(len(idx)):
            for b, wt in zip(idx[v], w[v]):
                if wt > 0:
                    vmask[v] |= bone_bit[b]
        faces = module.triangular_faces.cpu().numpy()
        words = (len(ids) + 31) // 32
        fmask = np.zeros((len(faces), words), dtype=np.uint32)
        for f, (a, b, c) in enumerate(faces):
            m = vmask[a] | vmask[b] | vmask[c]
            for k in range(words):
                fmask[f, k] = (m >> (32 * k)) & 0xFFFFFFFF
        kernel, mask_type = get_intersection_kernel(words)
        module.test_self_intersection_kernel = kernel
        module.wp_triangular_faces_mask = wp.from_numpy(fmask, dtype=mask_type, device="cpu")
        self.module = module
        self.group_count = len(ids)

    @staticmethod
    def group(label: str) -> str:
        side = label[-2:] if label.endswith((".L", ".R")) else ""
        if "toe" in label:
            return "toes" + side
        if label.startswith(("eye", "tongue")):
            return "head"
        if label.startswith(("wrist", "metacarpal", "finger")):
            return "hand" + side
        return label

    def count(self, vertices: np.ndarray) -> int:
        hit = self.module.detect_self_intersections(torch.as_tensor(vertices, dtype=torch.float32))
        return int((hit >= 0).sum())
