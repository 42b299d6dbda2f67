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


def test_resume_continues_and_export_describes_the_run(tmp_path):
    from npt_train.train import main as train_main
    from npt_train.weights_io import load_weights

    run = tmp_path / "run"
    common = ["--kit", str(KIT), "--run", str(run), "--config", "[8,8,8],[11,8,8]", "--variant", "maxpool",
              "--data", "protocol", "--batch", "1", "--subset", "64", "--val-every", "2", "--val-pairs", "1",
              "--threads", "1", "--log-every", "1"]
    train_main(common + ["--steps", "2"])
    train_main(common + ["--steps", "4"])  # resumes at step 2
    steps = [int(line.split(",")[0]) for line in (run / "log.csv").read_text().splitlines()[1:]]
    assert steps == [1, 2, 3, 4]
    # A run killed after logging step 5 but before checkpointing it: resuming trains step 5 again
    # and logs it once.
    with open(run / "log.csv", "a") as f:
        f.write("5,1.0,1.0,0.1,0.1,1.0,0.0001,,\n")
    train_main(common + ["--steps", "6"])
    steps = [int(line.split(",")[0]) for line in (run / "log.csv").read_text().splitlines()[1:]]
    assert steps == [1, 2, 3, 4, 5, 6]
    args_before = (run / "args.json").read_text()
    train_main(["--run", str(run), "--export", str(tmp_path / "last.safetensors")])
    assert (run / "args.json").read_text() == args_before, "export must not rewrite the run's args"
    state, config, prov = load_weights(tmp_path / "last.safetensors")
    assert prov["steps"] == 6 and prov["subset_vertices"] == 64 and config.encoder_widths == [8, 8, 8]
    assert prov["val_pmd_e4"] > 0
    # Validation rows carry the edge distortion of the results, a figure between 0 and a few.
    rows = [line.split(",") for line in (run / "log.csv").read_text().splitlines()]
    assert rows[0][-1] == "val_edge"
    assert all(0 < float(r[-1]) < 10 for r in rows[1:] if r[-1])


def test_edge_distortion_is_zero_for_the_identity_and_the_stretch_of_a_scaled_copy():
    from npt_train.train import edge_distortion, unique_edges

    faces = torch.tensor([[0, 1, 2], [0, 2, 3]])
    edges = unique_edges(faces)
    assert edges.tolist() == [[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]]  # the shared edge 0-2 once
    quad = torch.tensor([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    assert edge_distortion(quad, quad, edges) == 0.0
    assert abs(edge_distortion(quad * 1.25, quad, edges) - 0.25) < 1e-6
    # Moving corner 3 to (0, 2, 0) stretches 2-3 to sqrt(2) and 0-3 to 2; 0-1, 0-2, 1-2 keep their lengths.
    moved = quad.clone()
    moved[3] = torch.tensor([0.0, 2, 0])
    expected = ((2**0.5 - 1) + (2 - 1)) / 5
    assert abs(edge_distortion(moved, quad, edges) - expected) < 1e-6


def test_a_resumed_warm_restart_keeps_its_parent_in_args(tmp_path):
    import json

    from npt_train.train import main as train_main

    common = ["--kit", str(KIT), "--config", "[8,8,8],[11,8,8]", "--variant", "maxpool", "--data", "protocol",
              "--batch", "1", "--subset", "64", "--val-every", "2", "--val-pairs", "1", "--threads", "1"]
    parent, child = tmp_path / "parent", tmp_path / "child"
    train_main(common + ["--run", str(parent), "--steps", "2"])
    train_main(common + ["--run", str(child), "--steps", "2", "--init", str(parent / "checkpoint.pt")])
    train_main(common + ["--run", str(child), "--steps", "4"])  # resumed without --init
    assert json.loads((child / "args.json").read_text())["init"] == str(parent / "checkpoint.pt")
