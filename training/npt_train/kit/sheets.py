"""Contact sheets of a kit: `python -m npt_train.kit.sheets --kit assets/kit/anny_kit.safetensors --out docs`.

Writes contact_sheet.png (the first 32 `seen` protocol poses), contact_sheet_wide.png (the first 32
`wide_unseen` poses), each pose on a different train/test identity, and contact_sheet_identities.png (the
train and test identities in Anny's reference pose). Needs only the kit (no Anny).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from .body import BodyKit
from .render import contact_sheet


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kit", type=Path, default=Path("assets/kit/anny_kit.safetensors"))
    ap.add_argument("--out", type=Path, default=Path("docs"))
    args = ap.parse_args(argv)
    torch.set_num_threads(2)
    kit = BodyKit.load(args.kit)
    faces = kit.faces.numpy()
    people = torch.cat([kit.identity_sets["train"], kit.identity_sets["test"]])
    args.out.mkdir(parents=True, exist_ok=True)
    kinds = ["bent", "straight", "wide"]
    for pose_set, name, title in [
        ("seen", "contact_sheet.png", "protocol poses (seen set 0-31), one train/test identity each"),
        ("wide_unseen", "contact_sheet_wide.png", "wide poses (wide_unseen set 0-31), one train/test identity each"),
    ]:
        idx = torch.arange(32)
        ids = people[idx % len(people)]
        verts = kit.posed(ids, pose_set, idx).numpy()
        k = kit.pose_kinds[pose_set][idx].tolist()
        labels = [f"{pose_set}[{i}] {kinds[k[i]]} id{int(ids[i])}" for i in range(32)]
        contact_sheet(list(verts), faces, labels, cols=8, path=args.out / name, title=title)
    # Identities in the reference pose (identity deltas), the train set first, then the test set.
    n = len(people)
    eye = torch.zeros(n, kit.bone_count, 3)
    verts = kit.pose(people, eye).numpy()
    ph = kit.phenotypes[people].tolist()
    labels = [
        f"{'train' if i < 16 else 'test'} id{int(people[i])} " + " ".join(f"{v:.2f}" for v in ph[i]) for i in range(n)
    ]
    contact_sheet(list(verts), faces, labels, cols=8, cell=(240, 300), path=args.out / "contact_sheet_identities.png",
                  title="train (16) and test (14) identities; labels: gender age muscle weight height proportions")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
