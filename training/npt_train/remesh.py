"""A sample body that shares no topology with the kit: quadric decimation of a kit OBJ.

    python -m npt_train.remesh assets/samples/identity.obj assets/samples/identity_remeshed.obj --keep 0.5

Real meshes from other tools share neither vertex order nor triangles with the kit, so the README's main
job must not be able to take the shared-topology shortcut. Decimation (Garland & Heckbert quadrics, via
the `fast-simplification` package: `pip install fast-simplification`; only this chore needs it) gives the
same body with other vertices and triangles.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    verts, faces = [], []
    for line in Path(path).read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            verts.append([float(x) for x in parts[1:4]])
        elif parts[0] == "f":
            idx = [int(p.split("/")[0]) - 1 for p in parts[1:]]
            faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    return np.asarray(verts, np.float64), np.asarray(faces, np.int64)


def write_obj(path: Path, verts: np.ndarray, faces: np.ndarray, comment: str) -> None:
    lines = [f"# {comment}"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in verts]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    Path(path).write_text("\n".join(lines) + "\n")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", type=Path)
    p.add_argument("output", type=Path)
    p.add_argument("--keep", type=float, default=0.5, help="share of the triangles to keep")
    a = p.parse_args(argv)
    import fast_simplification

    v, f = read_obj(a.input)
    v2, f2 = fast_simplification.simplify(v.astype(np.float32), f.astype(np.int32), target_reduction=1 - a.keep)
    # Drop vertices no triangle uses (decimation leaves none, but a clean file is cheap to ensure).
    used = np.unique(f2)
    remap = np.full(len(v2), -1)
    remap[used] = np.arange(len(used))
    write_obj(a.output, v2[used], remap[f2],
              f"{a.input.name} decimated to {a.keep:.2f} of its triangles by npt_train.remesh")
    print(f"{a.input}: {len(v)} vertices, {len(f)} triangles -> {a.output}: {len(used)} vertices, {len(f2)} triangles")


if __name__ == "__main__":
    main()
