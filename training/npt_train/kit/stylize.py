"""Stylized proportions: per-part scaling of kit bodies through their skeleton (big heads, short legs).

Real characters are not kit-proportioned. A stylized body is made in the rest pose: each bone c gets a
3x3 scale S_c in its own frame (bone axis = the local Y column of its rest rotation, as in Anny's
Blender-style rig) and its head moves with its parent's scale,

    h'_c = h'_p + S_p (h_c - h_p),      v' = sum_k w_k (h'_k + S_k (v - h_k)),

so children follow a lengthened limb and skin weights blend the scales smoothly across joints. The
stylized body is then posed with the kit's own forward kinematics on the moved heads
(`BodyKit.pose(..., rest=, heads=)`).
"""

from __future__ import annotations

import torch

# Ranges from the correspondence issue: head x0.8-1.8, limb lengths and girths x0.7-1.4.
HEAD_RANGE = (0.8, 1.8)
LIMB_RANGE = (0.7, 1.4)
TORSO_GIRTH_RANGE = (0.8, 1.3)

_ARM = ("upperarm01", "upperarm02", "lowerarm01", "lowerarm02")
_LEG = ("upperleg01", "upperleg02", "lowerleg01", "lowerleg02")
_HEAD = ("head", "eye.L", "eye.R")
_TORSO = ("spine01", "spine02", "spine03", "spine04", "spine05")


def _bones(labels: list[str], names, sides=("",)) -> list[int]:
    want = {n + s for n in names for s in sides}
    return [i for i, b in enumerate(labels) if b in want]


class Stylizer:
    """Draws per-part scales and applies them to kit identities' rest meshes and bone heads."""

    def __init__(self, kit):
        if kit.bone_labels is None:
            raise ValueError("kit has no bone labels: cannot find the head and limbs")
        labels = kit.bone_labels
        self.kit = kit
        self.arms = _bones(labels, _ARM, (".L", ".R"))
        self.legs = _bones(labels, _LEG, (".L", ".R"))
        self.head = _bones(labels, _HEAD)
        self.torso = _bones(labels, _TORSO)
        if not (self.arms and self.legs and self.head):
            raise ValueError("kit bone labels lack arms, legs or head")
        # Dense [V, J] skin weights: the rest meshes are small enough (13.7k x 104).
        V, J = kit.vertex_count, kit.bone_count
        w = torch.zeros(V * J)
        rows = torch.repeat_interleave(torch.arange(V), torch.diff(torch.cat([kit._skin_offsets, torch.tensor([kit._skin_bones.numel()])])))
        w.index_put_((rows * J + kit._skin_bones,), kit._skin_weights, accumulate=True)
        self.weights = w.reshape(V, J)

    def draw(self, batch: int, gen: torch.Generator) -> torch.Tensor:
        """Per-bone (along, across) scale factors [B, J, 2]; 1 where a part is not scaled."""
        def u(lo_hi):
            lo, hi = lo_hi
            return lo + (hi - lo) * torch.rand(batch, generator=gen)

        s = torch.ones(batch, self.kit.bone_count, 2)
        head = u(HEAD_RANGE)
        s[:, self.head, 0] = head[:, None]
        s[:, self.head, 1] = head[:, None]
        s[:, self.arms, 0] = u(LIMB_RANGE)[:, None]
        s[:, self.arms, 1] = u(LIMB_RANGE)[:, None]
        s[:, self.legs, 0] = u(LIMB_RANGE)[:, None]
        s[:, self.legs, 1] = u(LIMB_RANGE)[:, None]
        s[:, self.torso, 1] = u(TORSO_GIRTH_RANGE)[:, None]
        return s

    def apply(self, identities: torch.Tensor, scales: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Stylized rest vertices [B, V, 3] and bone heads [B, J, 3] (f64) of identities [B]."""
        kit = self.kit
        rot = kit._rest_rot[identities]  # [B, J, 3, 3]
        heads = kit._heads[identities]  # [B, J, 3]
        diag = torch.stack([scales[..., 1], scales[..., 0], scales[..., 1]], -1).double()  # local X, Y(bone), Z
        S = rot @ torch.diag_embed(diag) @ rot.transpose(-1, -2)  # [B, J, 3, 3]
        new_heads = heads.clone()
        for c, p in enumerate(kit.parents):
            if p >= 0:
                new_heads[:, c] = new_heads[:, p] + (S[:, p] @ (heads[:, c] - heads[:, p])[..., None])[..., 0]
        rest = kit.rest_vertices[identities].double()  # [B, V, 3]
        # v' = sum_k w_k (h'_k + S_k (v - h_k)) = sum_k w_k (h'_k - S_k h_k) + (sum_k w_k S_k) v
        offset = new_heads - (S @ heads[..., None])[..., 0]  # [B, J, 3]
        w = self.weights.double()
        blended_s = torch.einsum("vj,bjxy->bvxy", w, S)
        blended_o = torch.einsum("vj,bjx->bvx", w, offset)
        out = (blended_s @ rest[..., None])[..., 0] + blended_o
        return out.float(), new_heads


def main(argv=None) -> None:
    """Writes one stylized kit body as OBJ (kit frame: Z up, metres, facing -Y), e.g. the stylized sample:

        python -m npt_train.kit.stylize --identity 16 --head 1.6 --arms 0.8 --legs 0.8 -o stylized.obj
    """
    import argparse
    from pathlib import Path

    from .body import BodyKit

    p = argparse.ArgumentParser(description=main.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--kit", default="assets/kit/anny_kit.safetensors")
    p.add_argument("--identity", type=int, required=True)
    p.add_argument("--head", type=float, default=1.0, help="head scale (along and across)")
    p.add_argument("--arms", type=float, default=1.0, help="arm length and girth scale")
    p.add_argument("--legs", type=float, default=1.0, help="leg length and girth scale")
    p.add_argument("--torso", type=float, default=1.0, help="torso girth scale")
    p.add_argument("-o", "--output", type=Path, required=True)
    a = p.parse_args(argv)
    kit = BodyKit.load(a.kit)
    st = Stylizer(kit)
    s = torch.ones(1, kit.bone_count, 2)
    s[:, st.head] = a.head
    s[:, st.arms] = a.arms
    s[:, st.legs] = a.legs
    s[:, st.torso, 1] = a.torso
    rest, _ = st.apply(torch.tensor([a.identity]), s)
    v = rest[0].numpy()
    lines = [f"# kit identity {a.identity} stylized by npt_train.kit.stylize: head x{a.head}, arms x{a.arms}, "
             f"legs x{a.legs}, torso girth x{a.torso} (rest pose)"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v]
    lines += [f"f {i + 1} {j + 1} {k + 1}" for i, j, k in kit.faces.tolist()]
    a.output.write_text("\n".join(lines) + "\n")
    print(f"{a.output}: {len(v)} vertices, {kit.faces.shape[0]} triangles")


if __name__ == "__main__":
    main()
