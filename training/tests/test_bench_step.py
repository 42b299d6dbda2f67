import json

from npt_train import bench_step
from npt_train.model import ModelConfig


def test_step_time_is_measured_for_both_precisions(capsys):
    assert bench_step.step_ms(ModelConfig("maxpool", [8, 8, 8], [11, 8, 8]), 2, 64, "bf16", 1, warmup=0) > 0
    bench_step.main(["--sizes", "tiny", "--subsets", "64", "--steps", "1", "--threads", "1", "--json"])
    out = json.loads(capsys.readouterr().out)
    (row,) = out["rows"]
    assert row["size"] == "tiny" and row["subset"] == 64
    assert row["fp32_ms"] > 0 and row["bf16_ms"] > 0
    # samples/s = batch / step time (both rounded for the table).
    assert abs(row["fp32_samples_per_s"] * row["fp32_ms"] / 1e3 / 8 - 1) < 0.02
