"""Side-by-side picture of benchmark pairs: pose | identity | result | ground truth, one pair per row.

    npt eval --dump /tmp/pairs --dump-count 2     # the Rust engine writes the meshes
    python -m npt_train.figure /tmp/pairs docs/pairs.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .kit.render import contact_sheet

ROLES = ["pose", "identity", "result", "gt"]


def read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    v, f = [], []
    for line in path.read_text().splitlines():
        if line.startswith("v "):
            v.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            f.append([int(tok.split("/")[0]) - 1 for tok in line.split()[1:4]])
    return np.array(v), np.array(f)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dump", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--title", default="pose | identity | npt result | ground truth")
    args = ap.parse_args(argv)
    tags = sorted({p.name.rsplit("_", 1)[0] for p in args.dump.glob("*_result.obj")})
    if not tags:
        print(f"no *_result.obj in {args.dump}", file=sys.stderr)
        return 1
    meshes, labels, faces = [], [], None
    for tag in tags:
        for role in ROLES:
            v, f = read_obj(args.dump / f"{tag}_{role}.obj")
            faces = f if faces is None else faces
            meshes.append(v)
            labels.append(f"{tag} {role}")
    contact_sheet(meshes, faces, labels, cols=4, path=args.out, title=args.title)
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
