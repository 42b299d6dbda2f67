"""The correspondence network's golden vectors (``npt_train.export_corr_golden``): deterministic, the
committed file matches a fresh export, and its weights load into ``CorrNet``."""

import json
from pathlib import Path

import pytest
import torch

from npt_train import export_corr_golden
from npt_train.corr_model import CorrConfig, CorrNet
from npt_train.weights_io import read_safetensors

DATA = Path(__file__).resolve().parents[2] / "tests" / "data"


def test_export_corr_golden_deterministic(tmp_path):
    for sub in ("a", "b"):
        export_corr_golden.main(["--out", str(tmp_path / sub)])
    for name in export_corr_golden.CASES:
        f = f"golden_{name}.safetensors"
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f


@pytest.mark.parametrize("name", list(export_corr_golden.CASES))
def test_committed_corr_golden_files(name, tmp_path):
    committed = DATA / f"golden_{name}.safetensors"
    fresh = export_corr_golden.export_case(name, tmp_path)
    g, f = export_corr_golden.load_corr_golden(committed), export_corr_golden.load_corr_golden(fresh)
    widths, counts, _, architecture = export_corr_golden.CASES[name]
    assert g["config"] == CorrConfig(widths, architecture)
    assert [m.shape for m in g["meshes"]] == [(v, 3) for v in counts]
    assert [o.shape for o in g["outputs"]] == [(v, 3) for v in counts]
    # Weights and inputs come from the RNG alone: exact. Outputs may differ in the last bits between CPUs.
    for a, b in zip(g["meshes"], f["meshes"]):
        assert torch.equal(a, b)
    assert g["state_dict"].keys() == f["state_dict"].keys()
    for k in g["state_dict"]:
        assert torch.equal(g["state_dict"][k], f["state_dict"][k]), k
    for a, b in zip(g["outputs"], f["outputs"]):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)

    _, metadata = read_safetensors(committed)
    assert set(metadata) == {"config", "provenance", "golden.meshes"}
    assert json.loads(metadata["provenance"])["kind"] == "golden"
    assert json.loads(metadata["config"])["architecture"] == architecture
    globals_ = {"global4.weight", "global4.bias", "global6.weight", "global6.bias"}
    assert (globals_ <= g["state_dict"].keys()) == (architecture == "corr-v2")

    # The weights load into CorrNet by name (strict), and a float64 evaluation is close to the output.
    model = CorrNet(g["config"]).double().eval()
    model.load_state_dict(g["state_dict"])
    with torch.no_grad():
        for mesh, out in zip(g["meshes"], g["outputs"]):
            out64 = model(mesh.double().T.unsqueeze(0))[0].T
            assert out.abs().max() > 0.1, "golden output is ~0"
            torch.testing.assert_close(out.double(), out64, atol=1e-4, rtol=1e-4)


def _golden_model(name: str):
    g = export_corr_golden.load_corr_golden(DATA / f"golden_{name}.safetensors")
    model = CorrNet(g["config"]).double().eval()
    model.load_state_dict(g["state_dict"])
    return model, g["config"], g["meshes"][2].double().T.unsqueeze(0)


def _rerandomized(model, x, params, seed=5):
    """The output of `model` on `x` after `params` are drawn afresh (in place)."""
    with torch.no_grad():
        gen = torch.Generator().manual_seed(seed)
        for p in params:
            p.copy_(torch.randn(p.shape, generator=gen, dtype=p.dtype))
        return model(x)


def test_pooled_vectors_cancel_under_instance_norm():
    """What the Rust engines rely on: g1 and g2 enter conv4/conv6 as a per-channel constant, which the
    InstanceNorm after them removes, so conv3, conv5 and the global columns do not change the output."""
    g = export_corr_golden.load_corr_golden(DATA / "golden_corr_awkward.safetensors")
    model = CorrNet(g["config"]).double().eval()
    model.load_state_dict(g["state_dict"])
    w2, w4 = g["config"].widths[1], g["config"].widths[3]
    x = g["meshes"][2].double().T.unsqueeze(0)
    with torch.no_grad():
        before = model(x)
        gen = torch.Generator().manual_seed(5)
        for p in (model.conv3.weight, model.conv3.bias, model.conv5.weight, model.conv5.bias):
            p.copy_(torch.randn(p.shape, generator=gen, dtype=p.dtype))
        model.conv4.weight[:, w2:] = torch.randn(model.conv4.weight[:, w2:].shape, generator=gen, dtype=torch.double)
        model.conv6.weight[:, w4:] = torch.randn(model.conv6.weight[:, w4:].shape, generator=gen, dtype=torch.double)
        after = model(x)
    torch.testing.assert_close(after, before, atol=1e-9, rtol=1e-9)


def test_corr_v2_pooled_codes_reach_the_output():
    """corr-v2 adds the pooled codes after the norm: global4 / global6 and conv3 / conv5 (which make the
    codes) change the output, where in corr-v1 conv3 does not."""
    for name, live in (("corr_awkward", False), ("corr_v2_awkward", True)):
        model, config, x = _golden_model(name)
        assert config.architecture == ("corr-v2" if live else "corr-v1")
        with torch.no_grad():
            before = model(x)
        groups = [[model.conv3.weight], [model.conv5.weight]]
        if live:
            groups += [[model.global4.weight], [model.global6.weight], [model.global4.bias]]
        for params in groups:
            saved = [p.detach().clone() for p in params]
            after = _rerandomized(model, x, params)
            change = float((after - before).abs().max())
            if live:
                assert change > 1e-2, (name, change)
            else:
                assert change < 1e-9, (name, change)
            with torch.no_grad():
                for p, s in zip(params, saved):
                    p.copy_(s)


def test_corr_v2_biases_before_a_norm_cancel():
    """What the Rust engines rely on in corr-v2: conv1..conv7's biases feed an InstanceNorm and cancel;
    the global convs' biases enter after it and do not (tested above)."""
    model, _, x = _golden_model("corr_v2_awkward")
    with torch.no_grad():
        before = model(x)
    after = _rerandomized(model, x, [getattr(model, f"conv{i}").bias for i in range(1, 8)])
    torch.testing.assert_close(after, before, atol=1e-9, rtol=1e-9)
