"""Time the PyTorch CPU forward pass of NPT, the baseline other backends are compared with.

``python -m npt_train.bench_torch --config paper|slim --vertices V --batch B [--threads 2] [--repeats N]
[--variant instance-norm|maxpool] [--json]``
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


def bench(config: ModelConfig, vertices: int, batch: int, threads: int, repeats: int, warmup: int = 2) -> dict:
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = NPT(config).eval()
    pose = torch.randn(batch, 3, vertices) * 0.3
    identity = torch.randn(batch, 3, vertices) * 0.3
    times = []
    with torch.inference_mode():
        for i in range(warmup + repeats):
            t0 = time.perf_counter()
            model(pose, identity)
            if i >= warmup:  # the first calls pay for allocator growth and kernel selection
                times.append(time.perf_counter() - t0)
    seconds = statistics.median(times)
    return {
        "config": None,
        "variant": config.variant,
        "vertices": vertices,
        "batch": batch,
        "backend": "pytorch-cpu",
        "device": cpu_model(),
        "threads": threads,
        "median_ms": round(seconds * 1e3, 3),
        "gflops": round(2 * config.macs_per_vertex() * vertices * batch / 1e9 / seconds, 2),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),  # Linux: KiB
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", choices=("paper", "slim"), default="paper")
    ap.add_argument("--variant", choices=VARIANTS, default="instance-norm")
    ap.add_argument("--vertices", type=int, default=6890)
    ap.add_argument("--batch", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    config = getattr(ModelConfig, args.config)(args.variant)
    r = bench(config, args.vertices, args.batch, args.threads, args.repeats)
    r["config"] = args.config
    if args.json:
        print(json.dumps(r))
    else:
        print(f"{r['config']}/{r['variant']} V={r['vertices']} B={r['batch']} {r['backend']} on {r['device']} "
              f"({r['threads']} threads): {r['median_ms']:.1f} ms median, {r['gflops']:.1f} GFLOP/s, "
              f"peak RSS {r['peak_rss_mb']:.0f} MB")


if __name__ == "__main__":
    main()
