"""Time one training step (forward, backward, Adam) per model size, precision and subset size, on this
machine: the samples/s table of docs/MODEL_CARD.md.

``python -m npt_train.bench_step [--threads 2] [--batch 8] [--subsets 1024,2048] [--steps 6] [--compile] [--json]``

Synthetic inputs (random point clouds of the subset size; the network's cost does not depend on the
values), the reconstruction loss only: the real step also samples its batch from the kit (about 30 ms,
model card) and adds the edge loss. ``bf16`` is ``torch.autocast("cpu", dtype=torch.bfloat16)`` around the forward
pass, fp32 master weights, loss and Adam: exactly what ``train.py --precision bf16`` does. ``--compile``
adds a bf16 column with the network under ``torch.compile`` (``train.py --compile``); its compiling
happens in the warm-up steps.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch

from .bench_torch import cpu_model
from .model import NPT, ModelConfig

SIZES = {
    "tiny": ([32, 64, 128], [131, 64, 32]),
    "slim": ([64, 128, 256], [259, 129, 64]),
    "mid": ([64, 128, 512], [515, 256, 128]),
    "paper": ([64, 128, 1024], [1027, 513, 256]),
}


def step_ms(
    config: ModelConfig, batch: int, vertices: int, precision: str, steps: int, warmup: int = 2, compile: bool = False
) -> float:
    """Median milliseconds of one step after `warmup` steps (allocator growth, kernel selection, compiling)."""
    torch.manual_seed(0)
    model = NPT(config).train()
    if compile:
        model.compile()
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    pose = torch.randn(batch, 3, vertices) * 0.3
    identity = torch.randn(batch, 3, vertices) * 0.3
    target = torch.randn(batch, 3, vertices) * 0.3
    times = []
    for i in range(warmup + steps):
        t0 = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16"):
            pred = model(pose, identity)
        loss = ((pred.float() - target) ** 2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if i >= warmup:
            times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--subsets", default="1024,2048", help="comma-separated vertices per mesh")
    ap.add_argument("--sizes", default=",".join(SIZES), help=f"comma-separated, of {list(SIZES)}")
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--compile", action="store_true", help="also time bf16 under torch.compile")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    rows = []
    for name in a.sizes.split(","):
        enc, dec = SIZES[name]
        config = ModelConfig("maxpool", enc, dec)
        for v in (int(s) for s in a.subsets.split(",")):
            ms = {p: step_ms(config, a.batch, v, p, a.steps) for p in ("fp32", "bf16")}
            row = {
                "size": name, "encoder": enc, "decoder": dec,
                "macs_per_vertex_m": round(config.macs_per_vertex() / 1e6, 2), "subset": v,
                "fp32_ms": round(ms["fp32"], 2), "bf16_ms": round(ms["bf16"], 2),
                "fp32_samples_per_s": round(a.batch / ms["fp32"] * 1e3, 1),
                "bf16_samples_per_s": round(a.batch / ms["bf16"] * 1e3, 1),
            }
            if a.compile:
                ms_c = step_ms(config, a.batch, v, "bf16", a.steps, warmup=3, compile=True)
                row["bf16_compiled_ms"] = round(ms_c, 2)
                row["bf16_compiled_samples_per_s"] = round(a.batch / ms_c * 1e3, 1)
            rows.append(row)
    if a.json:
        print(json.dumps({"device": cpu_model(), "threads": a.threads, "batch": a.batch, "rows": rows}, indent=1))
        return
    print(f"{cpu_model()}, {a.threads} threads, batch {a.batch}, torch {torch.__version__}")
    compiled = " bf16 compiled ms (samples/s) |" if a.compile else ""
    print(f"| size (enc / dec) | M MACs / vertex | subset | fp32 ms (samples/s) | bf16 ms (samples/s) | bf16 speed-up |{compiled}")
    print("|---|---|---|---|---|---|" + ("---|" if a.compile else ""))
    for r in rows:
        enc = "-".join(map(str, r["encoder"]))
        dec = "-".join(map(str, r["decoder"]))
        print(f"| {r['size']} {enc} / {dec} | {r['macs_per_vertex_m']} | {r['subset']} | "
              f"{r['fp32_ms']:.0f} ({r['fp32_samples_per_s']}) | {r['bf16_ms']:.0f} ({r['bf16_samples_per_s']}) | "
              f"{r['fp32_ms'] / r['bf16_ms']:.2f} |"
              + (f" {r['bf16_compiled_ms']:.0f} ({r['bf16_compiled_samples_per_s']}) |" if a.compile else ""))


if __name__ == "__main__":
    main()
