"""Correspondence accuracy of a corr-v1 weights file on the kit benchmark's held-out bodies and poses.

    python -m npt_train.corr_eval training/runs/corr-r1/best.safetensors --json docs/corr_eval.json

For every benchmark pair (test identities, never trained on; poses from the seen, unseen and
wide-unseen sets) the identity mesh's vertices are matched to the pose mesh by nearest neighbours in
the network's canonical space; a match's error is the distance on the posed pose mesh between the
matched vertex and the true one (the kit shares one topology, so vertex i matches vertex i). Reported
per pose set: RMS (cm) and the share within 2 / 5 / 10 cm; also with the identity stylized (head,
limb lengths and girths scaled through the skeleton: kit/stylize.py, seeded per pair).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from .corr_model import CorrConfig, CorrNet
from .corr_train import canonical_template, correspondence_errors, summarize
from .kit.body import BodyKit
from .kit.stylize import Stylizer
from .pairs import bbox_center
from .weights_io import read_safetensors


def load_corr(path) -> tuple[CorrNet, dict]:
    tensors, meta = read_safetensors(path)
    if "config" not in meta:
        raise SystemExit(f"{path}: no config in the file's metadata")
    model = CorrNet(CorrConfig.from_json(meta["config"]))
    model.load_state_dict(tensors)
    return model.eval(), json.loads(meta.get("provenance", "{}"))


def evaluate(model: CorrNet, kit: BodyKit, limit: int | None = None) -> dict:
    template = canonical_template(kit)
    stylizer = Stylizer(kit)
    per_set: dict[str, dict[str, list]] = {}
    counts: dict[str, int] = {}
    for k, pair in enumerate(kit.benchmark()):
        if limit is not None and counts.get(pair.set, 0) >= limit:
            continue
        counts[pair.set] = counts.get(pair.set, 0) + 1
        m = kit.pair_meshes(pair)
        pose = m["pose"] - bbox_center(m["pose"])
        ident = m["identity"] - bbox_center(m["identity"])
        e, _ = correspondence_errors(model, ident, pose, template, "cpu")
        # The same identity, stylized (seeded per pair), in its own pose.
        g = torch.Generator().manual_seed(7000 + k)
        ids = torch.tensor([pair.identity])
        rest, heads = stylizer.apply(ids, stylizer.draw(1, g))
        rot, tr = kit.pose_sets[pair.identity_pose[0]]
        idx = pair.identity_pose[1]
        styl = kit.pose(ids, rot[idx : idx + 1], tr[idx : idx + 1], rest=rest, heads=heads)[0]
        es, _ = correspondence_errors(model, styl - bbox_center(styl), pose, template, "cpu")
        d = per_set.setdefault(pair.set, {"plain": [], "stylized": []})
        d["plain"].append(e)
        d["stylized"].append(es)
    return {
        s: {kind: summarize(torch.cat(v)) | {"pairs": len(v)} for kind, v in d.items()}
        for s, d in per_set.items()
    }


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("weights", type=Path)
    p.add_argument("--kit", default="assets/kit/anny_kit.safetensors")
    p.add_argument("--limit", type=int, default=None, help="pairs per pose set")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--json", type=Path, help="also write the figures to this file")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    model, prov = load_corr(a.weights)
    kit = BodyKit.load(a.kit)
    t = time.time()
    with torch.no_grad():
        res = evaluate(model, kit, a.limit)
    out = {"weights": str(a.weights), "steps": prov.get("steps"), "wall_time_s": prov.get("wall_time_s"),
           "hardware": prov.get("hardware"), "eval_seconds": round(time.time() - t), "sets": res}
    for s, d in res.items():
        for kind, v in d.items():
            print(f"{s:12s} {kind:9s} RMS {v['rms_cm']:6.2f} cm  within 2 cm {v['within_2cm']:.3f}  "
                  f"5 cm {v['within_5cm']:.3f}  10 cm {v['within_10cm']:.3f}  ({v['pairs']} pairs)")
    if a.json:
        a.json.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
