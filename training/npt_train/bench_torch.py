"""Time the PyTorch forward pass of NPT, the baseline other backends are compared with.

``python -m npt_train.bench_torch --config paper|slim --vertices V --batch B [--threads 2] [--repeats N]
[--variant instance-norm|maxpool] [--device cpu|cuda] [--no-tf32] [--json]``

On CUDA each timed call ends with ``torch.cuda.synchronize()`` (kernels run asynchronously) and PyTorch's
own default precision is kept unless ``--no-tf32``: cuDNN may run the 1x1 convolutions in TF32 (10-bit
mantissa) on Ampere and later, which the WGSL engine (f32 throughout) does not; the JSON names which ran.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import time

import torch

from .model import NPT, VARIANTS, ModelConfig


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def bench(
    config: ModelConfig,
    vertices: int,
    batch: int,
    threads: int,
    repeats: int,
    warmup: int = 2,
    device: str = "cpu",
    tf32: bool = True,
) -> dict:
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    cuda = device == "cuda"
    if cuda:
        if not torch.cuda.is_available():
            raise SystemExit("--device cuda: PyTorch sees no CUDA device")
        torch.backends.cudnn.allow_tf32 = tf32
        torch.backends.cuda.matmul.allow_tf32 = tf32
        torch.cuda.reset_peak_memory_stats()
    model = NPT(config).eval().to(device)
    pose = (torch.randn(batch, 3, vertices) * 0.3).to(device)
    identity = (torch.randn(batch, 3, vertices) * 0.3).to(device)
    times = []
    with torch.inference_mode():
        for i in range(warmup + repeats):
            if cuda:
                torch.cuda.synchronize()
            t0 = time.perf_counter()
            model(pose, identity)
            if cuda:
                torch.cuda.synchronize()
            if i >= warmup:  # the first calls pay for allocator growth and kernel selection
                times.append(time.perf_counter() - t0)
    seconds = statistics.median(times)
    r = {
        "config": None,
        "variant": config.variant,
        "vertices": vertices,
        "batch": batch,
        "backend": f"pytorch-{device}",
        "device": torch.cuda.get_device_name() if cuda else cpu_model(),
        "threads": threads,
        "median_ms": round(seconds * 1e3, 3),
        "gflops": round(2 * config.macs_per_vertex() * vertices * batch / 1e9 / seconds, 2),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),  # Linux: KiB
        "torch": torch.__version__,
    }
    if cuda:
        r["tf32"] = tf32
        r["peak_gpu_mb"] = round(torch.cuda.max_memory_allocated() / 2**20, 1)
    return r


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", choices=("paper", "slim"), default="paper")
    ap.add_argument("--variant", choices=VARIANTS, default="instance-norm")
    ap.add_argument("--vertices", type=int, default=6890)
    ap.add_argument("--batch", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--device", choices=("cpu", "cuda"), default="cpu")
    ap.add_argument("--no-tf32", action="store_true", help="CUDA: keep cuDNN and matmuls in full f32")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    config = getattr(ModelConfig, args.config)(args.variant)
    r = bench(config, args.vertices, args.batch, args.threads, args.repeats, device=args.device, tf32=not args.no_tf32)
    r["config"] = args.config
    if args.json:
        print(json.dumps(r))
    else:
        print(f"{r['config']}/{r['variant']} V={r['vertices']} B={r['batch']} {r['backend']} on {r['device']} "
              f"({r['threads']} threads): {r['median_ms']:.1f} ms median, {r['gflops']:.1f} GFLOP/s, "
              f"peak RSS {r['peak_rss_mb']:.0f} MB")


if __name__ == "__main__":
    main()
