"""The committed Anny kit and its torch posing (needs no Anny: compares with meshes Anny posed itself)."""

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from npt_train.kit import BodyKit, schema
from npt_train.kit.body import rotvec_to_matrix

KIT = Path(__file__).resolve().parents[2] / "assets" / "kit" / "anny_kit.safetensors"


@pytest.fixture(scope="module")
def kit():
    return BodyKit.load(KIT)


def test_reproduces_anny_reference_meshes(kit):
    ids, poses, verts = kit.check
    assert len(ids) >= 4
    for i, (set_code, index), ref in zip(ids.tolist(), poses.tolist(), verts):
        mine = kit.posed([i], schema.POSE_SETS[set_code], [index])[0]
        err = (mine - ref).norm(dim=-1).max().item()
        assert err <= 1e-5, f"identity {i} pose {schema.POSE_SETS[set_code]}[{index}]: {err} m"


def test_batched_equals_one_by_one(kit):
    ids = torch.tensor([0, 17, 40, 150])
    idx = torch.tensor([3, 99, 250, 399])
    batch = kit.posed(ids, "seen", idx)
    for k in range(4):
        one = kit.posed(ids[k : k + 1], "seen", idx[k : k + 1])[0]
        assert torch.allclose(batch[k], one, atol=1e-6)
    # Matrices and rotation vectors are the same pose.
    rot, tr = kit.pose_sets["wide_unseen"]
    a = kit.pose(ids, rot[:4], tr[:4])
    b = kit.pose(ids, rotvec_to_matrix(rot[:4].double()), tr[:4])
    assert torch.allclose(a, b, atol=1e-6)


def test_identity_pose_sets_and_manifest(kit):
    assert kit.vertex_count == 13718 and kit.bone_count == 104
    assert tuple(kit.faces.shape) == (27420, 3)
    sizes = {k: len(v) for k, v in kit.identity_sets.items()}
    assert sizes == {"train": 16, "test": 14, "val": 8, "train_ext": 120}
    all_ids = torch.cat(list(kit.identity_sets.values()))
    assert len(set(all_ids.tolist())) == kit.identity_count  # disjoint, covering
    assert kit.pose_set_len("seen") == 400
    assert kit.pose_set_len("unseen") >= 100 and kit.pose_set_len("wide_unseen") >= 100
    assert kit.pose_set_len("train_ext") >= 4000
    # Half the protocol poses are the straight variant; wide_unseen is all wide.
    assert (kit.pose_kinds["seen"] == 1).sum().item() == 200
    assert (kit.pose_kinds["wide_unseen"] == 2).all()

    test = set(kit.identity_sets["test"].tolist())
    pairs = kit.benchmark()
    assert len(pairs) == 216
    for name in schema.BENCHMARK_SETS:
        mine = [p for p in pairs if p.set == name]
        assert len(mine) == 72
        assert len({p.pose for p in mine}) == 72  # distinct poses
        for p in mine:
            assert p.identity in test and p.pose_identity in test and p.identity != p.pose_identity
            assert p.pose[0] == name and p.identity_pose[0] == "seen" and p.identity_pose != p.pose
    meshes = kit.pair_meshes(pairs[0])
    assert set(meshes) == {"identity", "pose", "ground_truth", "third"}


def test_posing_needs_no_anny():
    code = "import sys, npt_train.kit.body; assert 'anny' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_nonuniform_subsets_are_denser_on_one_side():
    from npt_train.pairs import PairSampler

    kit = BodyKit.load(KIT)
    skewed = PairSampler(kit, ["train"], ["seen"], 512, seed=3, nonuniform=1.0)
    b = skewed.sample(4)
    assert b.identity.shape == (4, 3, 512) and b.pose.shape == (4, 3, 512)
    for f in b.faces:
        assert f.min() >= 0 and f.max() < 512, "faces index the subset"
    mesh = kit.rest_vertices[0]
    w = skewed._density(mesh)
    assert w is not None and float(w.max()) == 1.0 and 0.1 <= float(w.min()) < 1.0
    # With weight 1 on one half of the vertices and 0.1 on the other, the subset comes mostly
    # from the dense half.
    dense = torch.zeros(kit.vertex_count, dtype=torch.bool)
    dense[: kit.vertex_count // 2] = True
    vid, _ = skewed._identity_subset(512, torch.where(dense, 1.0, 0.1))
    assert float(dense[vid].float().mean()) > 0.75
    # Without --nonuniform nothing extra is drawn: the same seed gives the same batch as before.
    a1 = PairSampler(kit, ["train"], ["seen"], 256, seed=9).sample(2)
    a2 = PairSampler(kit, ["train"], ["seen"], 256, seed=9, nonuniform=0.0).sample(2)
    assert torch.equal(a1.pose, a2.pose) and torch.equal(a1.identity, a2.identity)
