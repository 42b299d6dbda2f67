"""Validation curve of training runs as a PNG line chart (Pillow only; no plotting library here).

    python -m npt_train.curve training/runs/tiny-maxpool training/runs/tiny-maxpool-r2 \
        training/runs/slim-maxpool -o docs/training_curve.png

A run started with `--init` from another run's checkpoint continues that run's line: its steps and
wall time are offset by the parent's (read from the parent's log). Validation PMD is drawn on a log
scale against steps of batch 8; each run's last point is labelled with its wall-clock hours.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

from PIL import Image, ImageDraw, ImageFont

COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b"]


def read_run(run: Path, column: str = "val_pmd_e4"):
    """(step, elapsed_s, value of `column`) rows with a validation value, the last logged (step,
    elapsed_s), and the name of the run this one started from."""
    rows, end = [], (0, 0.0)
    with open(run / "log.csv", newline="") as f:
        for r in csv.DictReader(f):
            end = max(end, (int(r["step"]), float(r["elapsed_s"])))
            if r.get(column):
                rows.append((int(r["step"]), float(r["elapsed_s"]), float(r[column])))
    args = json.loads((run / "args.json").read_text())
    init = args.get("init")
    # Matched by directory name: `--init` paths are relative to wherever training was started.
    return rows, end, Path(init).parent.name if init else None


def chained(runs: list[Path], column: str = "val_pmd_e4") -> list[tuple[str, list[tuple[int, float, float]]]]:
    """Every run's rows on one axis: a run continues where its parent's checkpoint ended, and the
    parent where its own parent's did (parents listed before their children)."""
    by_dir = {r.name: read_run(r, column) for r in runs}
    ends: dict[str, tuple[int, float]] = {}
    out = []
    for r in runs:
        rows, (end_step, end_t), parent = by_dir[r.name]
        step0, t0 = 0, 0.0
        if parent is not None:
            if parent not in ends:
                raise SystemExit(f"{r} starts from {parent}: list that run too, before it")
            # The parent's last logged step, on the shared axis: where this run starts.
            step0, t0 = ends[parent]
        ends[r.name] = (end_step + step0, end_t + t0)
        out.append((r.name, [(s + step0, t + t0, v) for s, t, v in rows]))
    return out


def chart(series, title: str, ylabel: str = "val PMD x 1e-4 (log scale)", hours: bool = False) -> Image.Image:
    """Log-scale values against steps of batch 8, or against training hours with `hours`."""
    w, h, ml, mr, mt, mb = 900, 500, 70, 210, 60, 50
    if hours:
        series = [(name, [(t / 3600, t, v) for _, t, v in rows]) for name, rows in series]
    pts = [p for _, rows in series for p in rows]
    if not pts:
        raise SystemExit("no validation rows in these runs")
    xmax = max(p[0] for p in pts) * 1.02
    vmin, vmax = min(p[2] for p in pts), max(p[2] for p in pts)
    lo, hi = math.floor(math.log10(vmin * 0.9)), math.ceil(math.log10(vmax * 1.1))

    def x(s):
        return ml + (w - ml - mr) * s / xmax

    def y(v):
        return mt + (h - mt - mb) * (hi - math.log10(v)) / (hi - lo)

    img = Image.new("RGB", (w, h), "white")
    d = ImageDraw.Draw(img)
    f, small = font(14), font(12)
    d.text((ml, 12), title, fill="black", font=f)
    for e in range(lo, hi + 1):
        for m in (1, 2, 5):
            v = m * 10**e
            if 10**lo <= v <= 10**hi:
                d.line([(ml, y(v)), (w - mr, y(v))], fill="#dddddd")
                d.text((ml - 6, y(v)), f"{v:g}", fill="black", font=small, anchor="rm")
    tick = 10 ** math.floor(math.log10(xmax / 2))
    s = 0
    while s <= xmax:
        d.line([(x(s), mt), (x(s), h - mb)], fill="#eeeeee")
        d.text((x(s), h - mb + 6), f"{s:g}", fill="black", font=small, anchor="mt")
        s += tick
    xlabel = "training hours (CPU)" if hours else "training step (batch 8)"
    d.text(((ml + w - mr) / 2, h - 20), xlabel, fill="black", font=small, anchor="mt")
    d.text((8, mt - 22), ylabel, fill="black", font=small)
    for i, (name, rows) in enumerate(series):
        c = COLOURS[i % len(COLOURS)]
        if len(rows) > 1:
            d.line([(x(s), y(v)) for s, _, v in rows], fill=c, width=2)
        if rows:
            s, t, v = rows[-1]
            d.ellipse([x(s) - 3, y(v) - 3, x(s) + 3, y(v) + 3], fill=c)
            best = min(r[2] for r in rows)
            d.text((w - mr + 12, mt + 10 + 40 * i), name, fill=c, font=f)
            d.text((w - mr + 12, mt + 28 + 40 * i), f"best {best:.2f}, {t / 3600:.1f} h of CPU", fill=c, font=small)
    return img


def font(size: int):
    try:
        return ImageFont.truetype("DejaVuSans.ttf", size)
    except OSError:
        return ImageFont.load_default()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path, help="run directories (parents before runs started from them)")
    p.add_argument("-o", "--out", type=Path, required=True, help="PNG to write")
    p.add_argument("--title", default="Validation PMD of the CPU training runs (8 validation identities, 16 pairs)")
    p.add_argument("--column", default="val_pmd_e4", help="log.csv column to draw (corr runs: val_rms_cm)")
    p.add_argument("--ylabel", default="val PMD x 1e-4 (log scale)")
    p.add_argument("--hours", action="store_true", help="training hours on the x axis instead of steps")
    a = p.parse_args(argv)
    chart(chained(a.runs, a.column), a.title, a.ylabel, a.hours).save(a.out)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
