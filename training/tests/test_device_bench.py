"""The GPU machine's benchmark script, rehearsed without a GPU: a stand-in npt, PyTorch on the CPU."""

import json
import stat

import pytest

from npt_train import bench_torch, device_bench
from npt_train.model import ModelConfig


def fake_npt(tmp_path, body: str):
    path = tmp_path / "npt"
    path.write_text("#!/bin/sh\n" + body + "\n")
    path.chmod(path.stat().st_mode | stat.S_IEXEC)
    return path


def test_report_names_the_adapter_and_says_when_it_is_software(tmp_path, capsys):
    line = json.dumps({"backend": "gpu", "adapter": "llvmpipe (LLVM 15.0.6, 256 bits), Vulkan", "median_ms": 50.0,
                       "gflops": 1.0})
    npt = fake_npt(tmp_path, f"echo 'Vulkan adapter chosen'; echo '{line}'")
    out = tmp_path / "out"
    assert device_bench.main(["--npt", str(npt), "--out", str(out), "--torch-device", "cpu", "--quick",
                              "--repeats", "1", "--threads", "1"]) == 0
    report = json.loads((out / "device_bench.json").read_text())
    (row,) = report["rows"]
    assert row["npt"]["median_ms"] == 50.0 and row["npt"]["process_wall_s"] > 0
    torch_row = row["pytorch"]["default"]
    assert torch_row["backend"] == "pytorch-cpu" and torch_row["median_ms"] > 0
    assert row["ratio_npt_over_pytorch"] == pytest.approx(50.0 / torch_row["median_ms"], rel=1e-2)
    assert report["hardware_adapter"] is False
    assert "npt_rows_kernel" not in row  # a software adapter already runs it
    assert "not GPU figures" in capsys.readouterr().err
    assert not list(out.glob("*.tmp"))


def test_a_hardware_adapter_also_times_the_rows_kernel(tmp_path):
    line = json.dumps({"backend": "gpu", "adapter": "NVIDIA H100 80GB HBM3, Vulkan", "median_ms": 2.0, "gflops": 9.0})
    rows_line = json.dumps({"backend": "gpu", "adapter": "NVIDIA H100 80GB HBM3, Vulkan", "median_ms": 5.0,
                            "gflops": 3.0})
    body = f'if [ "$NPT_MATMUL" = rows ]; then echo \'{rows_line}\'; else echo \'{line}\'; fi'
    npt = fake_npt(tmp_path, body)
    out = tmp_path / "out"
    assert device_bench.main(["--npt", str(npt), "--out", str(out), "--torch-device", "cpu", "--quick",
                              "--repeats", "1", "--threads", "1"]) == 0
    (row,) = json.loads((out / "device_bench.json").read_text())["rows"]
    assert row["npt"]["median_ms"] == 2.0
    assert row["npt_rows_kernel"]["median_ms"] == 5.0


def test_a_failing_npt_is_reported_and_fails_the_run(tmp_path):
    npt = fake_npt(tmp_path, "echo 'error: no GPU adapter' >&2; exit 3")
    out = tmp_path / "out"
    assert device_bench.main(["--npt", str(npt), "--out", str(out), "--torch-device", "cpu", "--quick",
                              "--repeats", "1", "--threads", "1"]) == 1
    (row,) = json.loads((out / "device_bench.json").read_text())["rows"]
    assert "no GPU adapter" in row["npt"]["error"]
    assert "ratio_npt_over_pytorch" not in row


def test_a_missing_binary_is_a_clear_error(tmp_path, capsys):
    assert device_bench.main(["--npt", str(tmp_path / "absent"), "--out", str(tmp_path)]) == 2
    assert "device-bench prepare" in capsys.readouterr().err


def test_hardware_adapters_are_told_from_software_ones():
    assert device_bench.is_software("llvmpipe (LLVM 15.0.6, 256 bits), Vulkan")
    assert device_bench.is_software(None)
    assert not device_bench.is_software("NVIDIA H100 80GB HBM3, Vulkan")


def test_torch_bench_without_cuda_refuses_cuda():
    if bench_torch.torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    with pytest.raises(SystemExit, match="no CUDA device"):
        bench_torch.bench(ModelConfig.slim("instance-norm"), 64, 1, 1, 1, device="cuda")
