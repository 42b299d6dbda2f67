import json

import pytest
import torch

from npt_train.model import NPT, ModelConfig
from npt_train.resample import SplitMix64, resample_indices

SMALL = dict(encoder_widths=[8, 12, 13], decoder_widths=[16, 9, 7])


def small(variant):
    torch.manual_seed(0)
    return NPT(ModelConfig(variant, **SMALL)).eval()


def cloud(*shape):
    return torch.randn(*shape) * 0.4


def block_names(k):
    base = f"decoder.spadain_block{k}"
    names = []
    for s in ("spadain1", "spadain2", "spadain_res"):
        names += [f"{base}.{s}.{c}.{p}" for c in ("conv_weight", "conv_bias") for p in ("weight", "bias")]
    names += [f"{base}.{c}.{p}" for c in ("conv1", "conv2", "conv_res") for p in ("weight", "bias")]
    return names


def test_paper_config_tensors_and_params():
    sd = NPT(ModelConfig.paper()).state_dict()
    assert len(sd) == 68
    assert sum(v.numel() for v in sd.values()) == 6_054_941
    expected = [f"encoder.conv{k}.{p}" for k in (1, 2, 3) for p in ("weight", "bias")]
    expected += [f"decoder.conv{k}.{p}" for k in (1, 2, 3, 4) for p in ("weight", "bias")]
    for k in (1, 2, 3):
        expected += block_names(k)
    assert sorted(sd) == sorted(expected)
    assert tuple(sd["encoder.conv3.weight"].shape) == (1024, 128, 1)
    assert tuple(sd["decoder.conv1.weight"].shape) == (1027, 1027, 1)
    assert tuple(sd["decoder.spadain_block2.spadain1.conv_weight.weight"].shape) == (513, 3, 1)
    assert tuple(sd["decoder.conv4.bias"].shape) == (3,)
    assert len(list(NPT(ModelConfig.paper(), ).buffers())) == 0


def test_config_json_and_macs():
    c = ModelConfig.paper()
    assert c.to_json() == '{"variant":"instance-norm","encoder_widths":[64,128,1024],"decoder_widths":[1027,513,256]}'
    assert ModelConfig.from_json(ModelConfig.slim("maxpool").to_json()) == ModelConfig.slim("maxpool")
    assert json.loads(ModelConfig.slim().to_json())["decoder_widths"] == [259, 129, 64]
    # MACs equal the weight count of all convs (1x1 conv: one multiply-add per weight per vertex).
    model = NPT(c)
    weights = sum(v.numel() for k, v in model.state_dict().items() if k.endswith("weight"))
    assert c.macs_per_vertex() == weights
    with pytest.raises(ValueError):
        ModelConfig("avgpool")


@pytest.mark.parametrize("variant", ["instance-norm", "maxpool"])
@pytest.mark.parametrize("vp,vi", [(40, 40), (57, 40), (23, 40)])
def test_output_shape(variant, vp, vi):
    out = small(variant)(cloud(2, 3, vp), cloud(2, 3, vi))
    assert out.shape == (2, 3, vi)
    assert torch.isfinite(out).all() and out.abs().max() <= 2


@pytest.mark.parametrize("variant", ["instance-norm", "maxpool"])
def test_permutation_equivariance(variant):
    # Same permutation on both meshes: with instance-norm the pairing pose i <-> identity i is preserved.
    model = small(variant)
    pose, ident = cloud(2, 3, 50), cloud(2, 3, 50)
    perm = torch.randperm(50)
    with torch.no_grad():
        out = model(pose, ident)
        out_p = model(pose[:, :, perm], ident[:, :, perm])
    torch.testing.assert_close(out_p, out[:, :, perm], atol=1e-5, rtol=1e-5)


def test_maxpool_pose_order_and_identity_permutation():
    model = small("maxpool")
    pose, ident = cloud(1, 3, 31), cloud(1, 3, 44)
    with torch.no_grad():
        out = model(pose, ident)
        # Pose order is irrelevant after the max over vertices.
        torch.testing.assert_close(model(pose[:, :, torch.randperm(31)], ident), out, atol=1e-5, rtol=1e-5)
        perm = torch.randperm(44)
        torch.testing.assert_close(model(pose, ident[:, :, perm]), out[:, :, perm], atol=1e-5, rtol=1e-5)


def test_instance_norm_diffcount_uses_resample_map():
    model = small("instance-norm")
    pose, ident = cloud(1, 3, 30), cloud(1, 3, 45)
    with torch.no_grad():
        # Equivalent by construction: resampled encoder features fed straight to the decoder.
        feat = model.encoder(pose)[:, :, resample_indices(30, 45, seed=7)]
        expected = model.decoder(torch.cat([feat, ident], 1), ident)
        torch.testing.assert_close(model(pose, ident, resample_seed=7), expected)
        assert not torch.allclose(model(pose, ident, resample_seed=8), expected)


def test_splitmix64_known_values():
    # Published splitmix64 outputs for seed 0.
    rng = SplitMix64(0)
    assert [rng.next() for _ in range(3)] == [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F]


def test_resample_hand_computed():
    # Seed 0, Vp = 3: i=2: j = (0xE220A8397B1DCDAF * 3) >> 64 = 2 (0.883 * 3 = 2.65), no swap;
    # i=1: j = (0x6E789E6AA1B965F4 * 2) >> 64 = 0 (0.432 * 2 = 0.86), swap -> perm = [1, 0, 2].
    assert resample_indices(3, 3, seed=0) == [1, 0, 2]
    assert resample_indices(3, 7, seed=0) == [1, 0, 2, 1, 0, 2, 1]
    assert resample_indices(3, 2, seed=0) == [1, 0]
    assert resample_indices(1, 4, seed=123) == [0, 0, 0, 0]


@pytest.mark.parametrize("vp,vi", [(1, 1), (97, 150), (150, 150), (211, 211), (64, 1000)])
def test_resample_covers_pose_vertices(vp, vi):
    idx = resample_indices(vp, vi)
    assert len(idx) == vi
    assert set(idx) == set(range(vp))
    assert idx[:vp] == resample_indices(vp, vp)  # a prefix is one full permutation


def test_resample_subsamples_without_repeats():
    idx = resample_indices(211, 150)
    assert len(set(idx)) == 150 and max(idx) < 211


def test_compiled_bf16_training_gradients_are_finite_and_match_eager():
    # train.py --compile: under bf16 autocast the compiled max-pool's backward once found no element
    # equal to the max and gave NaN pose-encoder gradients; the pool now runs in fp32.
    torch.manual_seed(0)
    model = NPT(ModelConfig("maxpool", [16, 32, 64], [67, 32, 16])).train()
    model.compile()
    pose, identity, target = cloud(2, 3, 256), cloud(2, 3, 256), cloud(2, 3, 256)

    def grads(stance):
        with torch.compiler.set_stance(stance):
            model.zero_grad(set_to_none=True)
            with torch.autocast("cpu", dtype=torch.bfloat16):
                pred = model(pose, identity)
            ((pred.float() - target) ** 2).mean().backward()
        return torch.cat([p.grad.flatten() for p in model.parameters()])

    eager, compiled = grads("force_eager"), grads("default")
    assert torch.isfinite(eager).all() and torch.isfinite(compiled).all()
    # Both round to bf16 at different points, so they agree to bf16's precision, not exactly.
    assert (compiled - eager).norm() / eager.norm() < 0.1
