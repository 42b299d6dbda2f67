"""Stylized kit bodies, the correspondence network and its trainer."""

from pathlib import Path

import pytest
import torch

from npt_train.corr_model import CorrConfig, CorrNet
from npt_train.kit import BodyKit
from npt_train.kit.stylize import Stylizer

ROOT = Path(__file__).resolve().parents[2]
KIT = ROOT / "assets/kit/anny_kit.safetensors"


@pytest.fixture(scope="module")
def kit():
    return BodyKit.load(KIT)


@pytest.fixture(scope="module")
def stylizer(kit):
    return Stylizer(kit)


def test_unit_scales_reproduce_the_kit_body(kit, stylizer):
    ids = torch.tensor([3, 40])
    rest, heads = stylizer.apply(ids, torch.ones(2, kit.bone_count, 2))
    assert torch.allclose(rest, kit.rest_vertices[ids], atol=1e-6)
    rot, tr = kit.pose_sets["seen"]
    plain = kit.pose(ids, rot[:2], tr[:2])
    again = kit.pose(ids, rot[:2], tr[:2], rest=rest, heads=heads)
    assert (plain - again).abs().max() < 1e-5


def test_scales_change_the_parts_they_name(kit, stylizer):
    ids = torch.tensor([3])
    s = torch.ones(1, kit.bone_count, 2)
    s[:, stylizer.head] = 1.6
    s[:, stylizer.legs, 0] = 0.7
    rest, _ = stylizer.apply(ids, s)
    base = kit.rest_vertices[ids]
    height = lambda v: float(v[0, :, 2].max() - v[0, :, 2].min())  # the kit is Z up
    # Short legs make the body shorter although the head grew.
    assert height(rest) < 0.95 * height(base)
    head_w = stylizer.weights[:, stylizer.head].sum(1) > 0.99
    span = lambda v: float((v[0, head_w].max(0).values - v[0, head_w].min(0).values).norm())
    # A uniform scale about the head bone: the head's own vertices keep their shape, 1.6x larger.
    assert span(rest) == pytest.approx(1.6 * span(base), rel=2e-3)


def test_rest_and_heads_go_together(kit):
    rot, tr = kit.pose_sets["seen"]
    with pytest.raises(ValueError):
        kit.pose(torch.tensor([0]), rot[:1], tr[:1], rest=kit.rest_vertices[:1])


@pytest.mark.parametrize("architecture", ["corr-v1", "corr-v2"])
def test_corr_net_is_pointwise_up_to_pooling_and_order_free(architecture):
    torch.manual_seed(0)
    net = CorrNet(CorrConfig([5, 7, 9, 6, 11, 4, 3], architecture)).eval()
    x = torch.randn(1, 3, 50)
    perm = torch.randperm(50)
    with torch.no_grad():
        y = net(x)
        yp = net(x[:, :, perm])
    assert y.shape == (1, 3, 50)
    assert torch.allclose(y[:, :, perm], yp, atol=1e-5)
    assert CorrConfig.from_json(net.config.to_json()) == net.config
    with pytest.raises(ValueError):
        CorrConfig([1, 2, 3])
    with pytest.raises(ValueError):
        CorrConfig([1] * 7, "corr-v9")
    with pytest.raises(ValueError):
        net(torch.randn(1, 4, 5))


def test_corr_config_json_and_sizes():
    """The numbers the Rust side (npt_core::corr::CorrConfig) repeats."""
    v1, v2 = CorrConfig(architecture="corr-v1"), CorrConfig()
    assert v2.architecture == "corr-v2"
    assert v1.to_json() == '{"architecture":"corr-v1","widths":[64,128,256,256,512,256,128]}'
    assert v2.to_json() == '{"architecture":"corr-v2","widths":[64,128,256,256,512,256,128]}'
    assert (v1.macs_per_vertex(), v2.macs_per_vertex()) == (500_288, 303_680)
    count = lambda m: sum(p.numel() for p in m.parameters())
    assert (count(CorrNet(v1)), count(CorrNet(v2))) == (501_891, 502_403)
    assert v2.global_in_out() == {"global4": (256, 256), "global6": (512, 256)} and v1.global_in_out() == {}
    with pytest.raises(ValueError):
        CorrConfig.from_json('{"widths":[1,2,3,4,5,6,7]}')


def test_config_of_state_picks_the_architecture():
    from npt_train.corr_train import config_of_state

    for architecture in ("corr-v1", "corr-v2"):
        config = CorrConfig([4, 5, 6, 7, 3, 5, 2], architecture)
        assert config_of_state(CorrNet(config).state_dict()) == config


def test_trainer_runs_resumes_and_exports(tmp_path):
    from npt_train.corr_train import main
    from npt_train.weights_io import read_safetensors

    run = tmp_path / "run"
    common = ["--kit", str(KIT), "--run", str(run), "--widths", "[8,8,8,8,8,8,8]", "--subset", "256",
              "--batch", "2", "--val-every", "3", "--val-pairs", "1", "--log-every", "1", "--threads", "1"]
    main(common + ["--steps", "3"])
    rows = (run / "log.csv").read_text().splitlines()
    assert len(rows) == 4 and rows[-1].split(",")[5] != ""  # header + 3 steps, validated at step 3
    main(common + ["--steps", "5"])
    assert (run / "log.csv").read_text().splitlines()[-1].startswith("5,")
    out = tmp_path / "corr.safetensors"
    main(common + ["--export", str(out)])
    tensors, meta = read_safetensors(out)
    assert CorrConfig.from_json(meta["config"]) == CorrConfig([8] * 7, "corr-v2")
    convs = [f"conv{i}" for i in range(1, 9)] + ["global4", "global6"]
    assert set(tensors) == {f"{c}.{p}" for c in convs for p in ("weight", "bias")}


@pytest.mark.parametrize("share", [0.0, 1.0])
def test_wide_share_picks_the_pose_sampler(kit, share):
    """--wide-share 1 poses every sample with the kit's wide sampler, 0 none; the default keeps the pools'
    own mix (and draws nothing extra, so runs without the flag resume on the same random stream)."""
    from npt_train.corr_train import WIDE_KIND, CorrSampler, POSES, canonical_template, parse_args

    args = parse_args(["--run", "unused", "--wide-share", str(share), "--subset", "64"])
    sampler = CorrSampler(kit, args, canonical_template(kit), seed=3)
    kinds = torch.cat([kit.pose_kinds[s] for s in POSES])
    assert 0 < len(sampler.wide_rows) < len(kinds)
    seen = []
    real_meshes = sampler.meshes
    sampler.meshes = lambda ids, rows, stylized: (seen.append(rows), real_meshes(ids, rows, stylized))[1]
    sampler.sample(4)
    wide = (kinds[seen[0]] == WIDE_KIND).tolist()
    assert wide == [share == 1.0] * 4
