"""The one-shot GPU script plans its schedule from a probe and exports weights (run here on the CPU)."""

from pathlib import Path

from npt_train.gpu_run import main
from npt_train.weights_io import load_weights

ROOT = Path(__file__).resolve().parents[2]
KIT = ROOT / "assets/kit/anny_kit.safetensors"


def test_gpu_script_trains_within_budget_and_exports(tmp_path, capsys):
    out = main([
        "--out", str(tmp_path), "--budget", "12", "--probe-steps", "10", "--kit", str(KIT),
        "--config", "[8,16,32],[35,16,8]", "--batch", "2", "--subset", "128", "--val-pairs", "2",
        "--validations", "2", "--threads", "1", "--device", "cpu", "--name", "tiny.safetensors",
    ])
    assert out.exists()
    tensors, config, provenance = load_weights(out)
    assert config is not None and provenance["steps"] >= 1
    assert (tmp_path / "run" / "checkpoint.pt").exists()
    assert not (tmp_path / "probe").exists()
    printed = capsys.readouterr().out
    assert '"planned_steps"' in printed


def test_gpu_script_exports_the_checkpoint_when_no_validation_fit(tmp_path, monkeypatch, capsys):
    import npt_train.gpu_run as gpu_run

    # A loaded machine: the probe eats the budget and the run stops before its first validation pass
    # (its time limit is reached after one step). The latest checkpoint is exported instead.
    real = gpu_run.trainer_args
    monkeypatch.setattr(gpu_run, "trainer_args", lambda a, run, steps, limit: real(a, run, 1000, 1e-3))
    out = main([
        "--out", str(tmp_path), "--budget", "60", "--probe-steps", "2", "--kit", str(KIT),
        "--config", "[8,16,32],[35,16,8]", "--batch", "2", "--subset", "128", "--val-pairs", "2",
        "--threads", "1", "--device", "cpu", "--name", "tiny.safetensors",
    ])
    assert out is not None and out.exists()
    assert not (tmp_path / "run" / "best.safetensors").exists()
    _, _, provenance = load_weights(out)
    assert provenance["steps"] >= 1 and provenance["steps"] < 1000
    assert "exporting the latest checkpoint" in capsys.readouterr().out


def test_gpu_script_fails_when_no_weights_were_written(tmp_path, monkeypatch, capsys):
    import npt_train.gpu_run as gpu_run

    # A trainer that never reaches a validation pass (e.g. cut off by the budget) writes no weights.
    monkeypatch.setattr(gpu_run.train, "main", lambda argv=None: None)
    out = main([
        "--out", str(tmp_path), "--budget", "5", "--probe-steps", "2", "--kit", str(KIT),
        "--config", "[8,16,32],[35,16,8]", "--batch", "2", "--subset", "128", "--device", "cpu",
    ])
    assert out is None, "main must report failure, so the script exits 1"
    assert "no weights written" in capsys.readouterr().err
