"""Stylized round trip: does a character with other proportions carry a pose as well as an ordinary body?

For each kit pose X: the pose mesh (kit identity 22 in X) is transferred onto a via-body (the stylized sample
`assets/samples/identity_stylized.obj`: identity 16 with head x1.6, arms and legs x0.8, remeshed; or the
ordinary sample `identity_remeshed.obj`: identity 16, remeshed), and that result is transferred as the pose
onto kit identity 25 in its rest shape. The ground truth is identity 25 in X (the kit poses it), so
PMD x1e-4 (bounding-box centred, as `npt eval`) scores the whole trip; the ratio stylized / ordinary says
how much the stylized proportions cost (issue 24's target: within 1.25x).

    python -m npt_train.round_trip --npt target/release/npt [--correspondence auto|learned|none]

(from the repository root; writes its meshes to a temporary folder).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np

POSES = ["unseen:7", "seen:50", "unseen:40", "wide_unseen:9", "seen:190"]
VIA = {"stylized": "assets/samples/identity_stylized.obj", "ordinary": "assets/samples/identity_remeshed.obj"}


def load_obj_points(path: Path) -> np.ndarray:
    return np.array([[float(x) for x in line.split()[1:4]] for line in path.read_text().splitlines()
                     if line.startswith("v ")])


def pmd_e4(a: np.ndarray, b: np.ndarray) -> float:
    a = a - (a.min(0) + a.max(0)) / 2
    b = b - (b.min(0) + b.max(0)) / 2
    return float(((a - b) ** 2).mean() * 1e4)


def run(npt: str, *args: str) -> None:
    subprocess.run([npt, *args], check=True, capture_output=True)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--npt", default="target/release/npt")
    p.add_argument("--correspondence", default="auto")
    p.add_argument("--json", type=Path, help="also write the figures here")
    a = p.parse_args(argv)
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        run(a.npt, "kit", "pose", "--identity", "25", "-o", str(d / "B.obj"))
        for pose in POSES:
            tag = pose.replace(":", "_")
            run(a.npt, "kit", "pose", "--identity", "22", "--pose", pose, "-o", str(d / f"P_{tag}.obj"))
            run(a.npt, "kit", "pose", "--identity", "25", "--pose", pose, "-o", str(d / f"GT_{tag}.obj"))
            gt = load_obj_points(d / f"GT_{tag}.obj")
            row = {}
            for via, body in VIA.items():
                x, r = d / f"X_{via}_{tag}.obj", d / f"R_{via}_{tag}.obj"
                c = ["--correspondence", a.correspondence]
                run(a.npt, "transfer", "--pose", str(d / f"P_{tag}.obj"), "--identity", body, "-o", str(x), *c)
                run(a.npt, "transfer", "--pose", str(x), "--identity", str(d / "B.obj"), "-o", str(r), *c)
                row[via] = pmd_e4(load_obj_points(r), gt)
            rows[pose] = row
            print(f"{pose:>14}: stylized {row['stylized']:7.2f}  ordinary {row['ordinary']:7.2f}  "
                  f"ratio {row['stylized'] / row['ordinary']:.3f}", flush=True)
    s = float(np.mean([r["stylized"] for r in rows.values()]))
    o = float(np.mean([r["ordinary"] for r in rows.values()]))
    print(f"{'mean':>14}: stylized {s:7.2f}  ordinary {o:7.2f}  ratio {s / o:.3f}")
    if a.json:
        a.json.write_text(json.dumps({"correspondence": a.correspondence, "pairs": rows, "mean_stylized": s,
                                      "mean_ordinary": o, "ratio": s / o}, indent=1) + "\n")


if __name__ == "__main__":
    main()
