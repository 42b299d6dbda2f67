import json
from pathlib import Path

import pytest
import torch

from npt_train import convert_checkpoint, export_golden
from npt_train.model import NPT, ModelConfig
from npt_train.weights_io import load_weights, read_safetensors, save_weights

DATA = Path(__file__).resolve().parents[2] / "tests" / "data"
SMALL = ModelConfig("maxpool", [8, 12, 13], [16, 9, 7])


def test_save_load_weights_round_trip(tmp_path):
    model = NPT(SMALL)
    path = tmp_path / "w.safetensors"
    save_weights(model, SMALL, path, {"source": "test"})
    state, config, provenance = load_weights(path)
    assert config == SMALL and provenance == {"source": "test"}
    ref = model.state_dict()
    assert state.keys() == ref.keys()
    for k in ref:
        assert state[k].dtype == torch.float32 and torch.equal(state[k], ref[k])
    NPT(config).load_state_dict(state)  # strict: names and shapes match


def test_convert_checkpoint_round_trip(tmp_path, capsys):
    model = NPT(SMALL)
    # DataParallel-style names inside a {"state_dict": ...} wrapper, as training scripts often save them.
    wrapped = {"state_dict": {f"module.{k}": v for k, v in model.state_dict().items()}, "epoch": 170}
    torch.save(wrapped, tmp_path / "ckpt.pt")
    out = tmp_path / "ckpt.safetensors"
    convert_checkpoint.main([str(tmp_path / "ckpt.pt"), str(out)])
    assert "assuming maxpool" in capsys.readouterr().out
    state, config, provenance = load_weights(out)
    assert config == SMALL
    assert provenance["source"] == "ckpt.pt" and provenance["converter"] == "npt_train.convert_checkpoint"
    for k, v in model.state_dict().items():
        assert torch.equal(state[k], v)

    torch.save(model.state_dict(), tmp_path / "plain.pt")
    convert_checkpoint.main([str(tmp_path / "plain.pt"), str(out), "--variant", "instance-norm"])
    assert load_weights(out)[1] == ModelConfig("instance-norm", SMALL.encoder_widths, SMALL.decoder_widths)


@pytest.mark.parametrize(
    "mutate, offender",
    [
        (lambda sd: sd.__setitem__("decoder.conv2.weight", torch.zeros(9, 16, 3)), "decoder.conv2.weight"),
        (lambda sd: sd.pop("decoder.spadain_block3.spadain_res.conv_bias.bias"),
         "decoder.spadain_block3.spadain_res.conv_bias.bias"),
        (lambda sd: sd.__setitem__("decoder.extra.weight", torch.zeros(1)), "decoder.extra.weight"),
        (lambda sd: sd.pop("encoder.conv2.weight"), "encoder.conv2.weight"),
    ],
)
def test_convert_checkpoint_rejects_bad(tmp_path, mutate, offender):
    sd = NPT(SMALL).state_dict()
    mutate(sd)
    torch.save(sd, tmp_path / "bad.pt")
    with pytest.raises(SystemExit) as e:
        convert_checkpoint.main([str(tmp_path / "bad.pt"), str(tmp_path / "bad.safetensors")])
    assert offender in str(e.value.code)
    assert not (tmp_path / "bad.safetensors").exists()


def test_export_golden_deterministic(tmp_path):
    for sub in ("a", "b"):
        export_golden.main(["--out", str(tmp_path / sub)])
    for name in export_golden.CASES:
        f = f"golden_{name}.safetensors"
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f


@pytest.mark.parametrize("name", list(export_golden.CASES))
def test_committed_golden_files(name, tmp_path):
    committed = DATA / f"golden_{name}.safetensors"
    fresh = export_golden.export_case(name, tmp_path)
    g, f = export_golden.load_golden(committed), export_golden.load_golden(fresh)
    variant, batch, vp, vi, _ = export_golden.CASES[name]
    assert g["config"] == ModelConfig(variant, export_golden.ENCODER_WIDTHS, export_golden.DECODER_WIDTHS)
    assert g["pose"].shape == (batch, vp, 3) and g["identity"].shape == (vi, 3) and g["output"].shape == (batch, vi, 3)
    # Weights and inputs come from the RNG alone: exact. Outputs may differ in the last bits between CPUs.
    for k in ("pose", "identity"):
        assert torch.equal(g[k], f[k])
    assert g["state_dict"].keys() == f["state_dict"].keys()
    for k in g["state_dict"]:
        assert torch.equal(g["state_dict"][k], f["state_dict"][k]), k
    torch.testing.assert_close(g["output"], f["output"], atol=1e-5, rtol=1e-5)

    _, metadata = read_safetensors(committed)
    assert set(metadata) == {"config", "provenance", "golden.resample_seed"}
    assert json.loads(metadata["provenance"])["kind"] == "golden"

    # The float32 output is close to a float64 evaluation of the same model and inputs.
    model = NPT(g["config"]).double().eval()
    model.load_state_dict(g["state_dict"])
    ident = g["identity"].double().T.unsqueeze(0).expand(batch, 3, vi)
    with torch.no_grad():
        out64 = model(g["pose"].double().transpose(1, 2), ident, g["resample_seed"]).transpose(1, 2)
    torch.testing.assert_close(g["output"].double(), out64, atol=1e-4, rtol=1e-4)


def test_golden_total_size():
    assert sum(p.stat().st_size for p in DATA.glob("golden_*.safetensors")) < 2_000_000
