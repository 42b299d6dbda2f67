"""The trainer runs end to end on the kit and its export is a loadable, golden-checkable model."""

from pathlib import Path

import torch

from npt_train.export_golden import load_golden
from npt_train.model import NPT
from npt_train.smoke import run

ROOT = Path(__file__).resolve().parents[2]
KIT = ROOT / "assets/kit/anny_kit.safetensors"


def test_smoke_training_exports_a_model(tmp_path):
    out = run(tmp_path / "smoke.safetensors", str(KIT), steps=3)
    g = load_golden(out)
    model = NPT(g["config"]).eval()
    model.load_state_dict(g["state_dict"])
    with torch.inference_mode():
        y = model(g["pose"].transpose(1, 2), g["identity"].T[None], g["resample_seed"])
    assert torch.allclose(y.transpose(1, 2), g["output"], atol=1e-6)
    # Training moved the weights away from the reference's zero-bias init.
    assert any(v.abs().max() > 0 for k, v in g["state_dict"].items() if k.endswith("bias"))


def test_committed_smoke_export_is_consistent():
    g = load_golden(ROOT / "tests/data/golden_trained_smoke.safetensors")
    model = NPT(g["config"]).eval()
    model.load_state_dict(g["state_dict"])
    with torch.inference_mode():
        y = model(g["pose"].transpose(1, 2), g["identity"].T[None], g["resample_seed"])
    assert torch.allclose(y.transpose(1, 2), g["output"], atol=1e-5)
