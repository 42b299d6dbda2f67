"""Time the PyTorch CPU forward pass of the correspondence network (``corr-v1``), the baseline the Rust
engines are compared with (``cargo run --release -p npt-runtime --example corr_bench`` runs it).

``python -m npt_train.bench_corr_torch --vertices V [--widths '[64,...]'] [--threads 2] [--repeats N] [--json]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch

from .bench_torch import cpu_model
from .corr_model import CorrConfig, CorrNet


def bench(config: CorrConfig, vertices: int, threads: int, repeats: int, warmup: int = 2) -> dict:
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = CorrNet(config).eval()
    x = torch.randn(1, 3, vertices) * 0.3
    times = []
    with torch.inference_mode():
        for i in range(warmup + repeats):
            t0 = time.perf_counter()
            model(x)
            if i >= warmup:
                times.append(time.perf_counter() - t0)
    return {
        "widths": config.widths,
        "vertices": vertices,
        "backend": "pytorch-cpu",
        "device": cpu_model(),
        "threads": threads,
        "median_ms": round(statistics.median(times) * 1e3, 3),
        "torch": torch.__version__,
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--widths", help="JSON list of 7 widths (default: CorrConfig's)")
    ap.add_argument("--vertices", type=int, default=13718)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    config = CorrConfig(json.loads(args.widths)) if args.widths else CorrConfig()
    r = bench(config, args.vertices, args.threads, args.repeats)
    if args.json:
        print(json.dumps(r))
    else:
        print(f"corr-v1 {r['widths']} V={r['vertices']} {r['backend']} on {r['device']} ({r['threads']} threads): "
              f"{r['median_ms']:.1f} ms median")


if __name__ == "__main__":
    main()
