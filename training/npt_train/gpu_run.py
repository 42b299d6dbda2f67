"""One short GPU session: train the paper-size model within a wall-clock budget.

On a lent NVIDIA machine (torch, numpy and safetensors installed; no Anny: everything comes from the
body kit), from the repository root:

    PYTHONPATH=training python -m npt_train.gpu_run --out "$OUT" --budget 480

It measures steps per second with a short probe run, sizes the cosine schedule so it ends inside the
budget, trains (with the trainer's time limit as a safety net) and leaves the run folder
(`checkpoint.pt`, `log.csv`, `best.safetensors` with provenance) and `npt-paper-maxpool.safetensors`
in OUT (the best validated weights; the latest checkpoint's when no validation pass fit the budget).
The run folder resumes like any other (`python -m npt_train.train --run OUT/run ...`).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from . import train


def trainer_args(a, run: Path, steps: int, time_limit: float) -> list[str]:
    return [
        "--kit", a.kit, "--run", str(run), "--config", a.config, "--variant", a.variant,
        "--steps", str(steps), "--batch", str(a.batch), "--subset", str(a.subset),
        "--lr", str(a.lr), "--warmup", str(min(a.warmup, max(steps // 10, 1))),
        "--val-every", str(max(steps // a.validations, 1)), "--val-pairs", str(a.val_pairs),
        "--time-limit", str(time_limit), "--threads", str(a.threads), "--device", a.device,
    ]


def main(argv=None) -> Path:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="folder for the run and the exported weights")
    p.add_argument("--budget", type=float, default=480, help="seconds for probe + training (default 480)")
    p.add_argument("--probe-steps", type=int, default=30)
    p.add_argument("--kit", default="assets/kit/anny_kit.safetensors")
    p.add_argument("--config", default="paper")
    p.add_argument("--variant", default="maxpool", choices=["maxpool", "instance-norm"])
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--subset", type=int, default=0, help="vertices per mesh (0 = full resolution)")
    p.add_argument("--lr", type=float, default=2e-4)
    p.add_argument("--warmup", type=int, default=200)
    p.add_argument("--validations", type=int, default=10, help="validation passes over the run")
    p.add_argument("--val-pairs", type=int, default=16)
    p.add_argument("--threads", type=int, default=8)
    p.add_argument("--device", default="cuda")
    p.add_argument("--name", default="npt-paper-maxpool.safetensors")
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()

    # Probe: a throwaway run of a few steps (startup, kit load and CUDA warm-up included once).
    probe = out / "probe"
    shutil.rmtree(probe, ignore_errors=True)
    t = time.time()
    train.main(trainer_args(a, probe, a.probe_steps, 0) + ["--val-every", str(10**9), "--log-every", "5"])
    probe_s = time.time() - t
    rows = list(csv_rows(probe / "log.csv"))
    rate = a.probe_steps / max(probe_s, 1e-3)
    if len(rows) >= 2:
        # Steady-state rate from the logged rows, without the start-up cost.
        (s0, e0), (s1, e1) = rows[0], rows[-1]
        if e1 > e0:
            rate = (s1 - s0) / (e1 - e0)
    left = a.budget - (time.time() - t0)
    # Validation passes and the final export cost time too: plan on 85% of what is left.
    steps = max(int(rate * left * 0.85), 1)
    print(json.dumps({"probe_s": round(probe_s, 1), "steps_per_s": round(rate, 2), "planned_steps": steps,
                      "seconds_left": round(left, 1)}), flush=True)
    run = out / "run"
    train.main(trainer_args(a, run, steps, max(left - 5, 1)))
    best = run / "best.safetensors"
    shutil.rmtree(probe, ignore_errors=True)
    if best.exists():
        shutil.copy(best, out / a.name)
    elif (run / "checkpoint.pt").exists():
        # The budget ran out before the first validation pass (a slow or loaded machine): the trainer
        # still left a checkpoint, so export its latest weights (validated once, like any export).
        print("no validation pass inside the budget: exporting the latest checkpoint", flush=True)
        train.main(["--run", str(run), "--export", str(out / a.name)])
    if not (out / a.name).exists():
        # Nothing trained at all: say so, and exit non-zero.
        print(f"no weights written: {run} holds neither best.safetensors nor a checkpoint after "
              f"{time.time() - t0:.0f} s", file=sys.stderr, flush=True)
        return None
    print(f"done in {time.time() - t0:.0f} s: {out / a.name}", flush=True)
    return out / a.name


def csv_rows(path: Path):
    """(step, elapsed seconds) of each logged row."""
    if not path.exists():
        return
    with open(path) as f:
        next(f, None)
        for line in f:
            parts = line.strip().split(",")
            if len(parts) >= 2:
                yield int(parts[0]), float(parts[1])


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
