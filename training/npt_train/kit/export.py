"""Build the Anny kit: `python -m npt_train.kit.export --out assets/kit/anny_kit.safetensors [--verify]`.

Everything comes from fixed seeds, so rerunning reproduces the file; `--verify` rebuilds the kit in memory
and compares it tensor by tensor with the file at --out instead of writing it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

from . import anny_source, identities, poses, schema
from .body import BodyKit

SEEDS = {"identities": 20200614, "poses": 20200615, "benchmark": 20200616}
# Pose sets: size and which samplers fill their slots (slot i gets KIND_PATTERNS[...][i % len]).
POSE_SET_SIZES = {"seen": 400, "unseen": 120, "wide_unseen": 120, "train_ext": 4000}
KIND_PATTERNS = {"seen": [0, 1], "unseen": [0, 1], "wide_unseen": [2], "train_ext": [0, 1, 2, 2]}
# A pose is rejected when more triangles than this intersect on the mid-range identity.
MAX_INTERSECTING = 10
MAX_TRIES = 500
BENCHMARK_PAIRS = 72
# Anny-posed reference meshes for the posing tests: (identity set, slot, pose set, pose index).
CHECKS = [
    ("train", 0, "seen", 0),
    ("test", 3, "unseen", 5),
    ("val", 1, "wide_unseen", 0),
    ("train_ext", 7, "train_ext", 2),
]
DEFAULT_OUT = "assets/kit/anny_kit.safetensors"
# Metadata that describes the build machine rather than the data; --verify does not compare it.
INFORMATIONAL = {"tool_versions"}


def log(*a):
    print(*a, file=sys.stderr, flush=True)


def quantize_rest(rest: np.ndarray):
    """rest [N, V, 3] f64 -> mean f32 [V, 3], fit f32 [N, 2, 3], delta i16 [N, V, 3], step f32 [N, 3].

    Each identity is first fitted, per axis, as an affine map of the mean shape (this removes height and
    girth, the bulk of the variation), and only the residual is quantised to int16. The base is computed
    in f32 exactly as the readers compute it, so the residual absorbs its rounding too.
    """
    mean64 = rest.mean(0)
    mean = mean64.astype(np.float32)
    n = len(rest)
    fit = np.empty((n, 2, 3), dtype=np.float32)
    for i in range(n):
        for ax in range(3):
            a = np.stack([mean64[:, ax], np.ones(len(mean64))], 1)
            fit[i, :, ax] = np.linalg.lstsq(a, rest[i, :, ax], rcond=None)[0]
    base = mean[None] * fit[:, 0:1, :] + fit[:, 1:2, :]  # f32 arithmetic
    resid = rest - base.astype(np.float64)
    step = np.maximum(np.abs(resid).max(1) / 32767.0, 1e-9).astype(np.float32)
    q = np.clip(np.rint(resid / step[:, None, :].astype(np.float64)), -32767, 32767).astype(np.int16)
    return mean, fit, q, step


def sample_pose_set(model, geo, collide, name: str, log_every=500):
    """Rejection-samples one pose set. Slot i draws candidates from its own stream [seed, set, i] until one
    passes, so the result does not depend on how candidates are batched."""
    code = schema.POSE_SETS.index(name)
    n, pattern = POSE_SET_SIZES[name], KIND_PATTERNS[name]
    kinds = [pattern[i % len(pattern)] for i in range(n)]
    rngs = [np.random.default_rng([SEEDS["poses"], code, i]) for i in range(n)]
    chosen: list[poses.Pose | None] = [None] * n
    tries = np.zeros(n, dtype=np.int64)
    pending = list(range(n))
    mid = identities.MID[None]
    while pending:
        later = []
        for start in range(0, len(pending), 128):
            chunk = pending[start : start + 128]
            cands = [poses.sample_pose(rngs[i], kinds[i], geo) for i in chunk]
            verts = anny_source.posed(
                model, np.repeat(mid, len(chunk), 0), np.stack([c.rotvec for c in cands]), None
            )
            for i, c, v in zip(chunk, cands, verts):
                tries[i] += 1
                if collide.count(v) <= MAX_INTERSECTING:
                    chosen[i] = c
                elif tries[i] >= MAX_TRIES:
                    raise RuntimeError(f"{name}[{i}]: no pose passed in {MAX_TRIES} tries")
                else:
                    later.append(i)
        pending = later
        log(f"  {name}: {n - len(pending)}/{n} accepted, {int(tries.sum())} candidates")
    kinds_arr = np.array(kinds, dtype=np.int32)
    stats = {
        schema.POSE_KINDS[k]: {
            "poses": int((kinds_arr == k).sum()),
            "candidates": int(tries[kinds_arr == k].sum()),
        }
        for k in sorted(set(kinds))
    }
    rot = np.stack([c.rotvec for c in chosen]).astype(np.float32)
    tr = np.stack([c.transl for c in chosen]).astype(np.float32)
    return rot, tr, kinds_arr, stats


def build_benchmark(sets: dict[str, np.ndarray]) -> np.ndarray:
    """[216, 7] rows (schema.BENCHMARK_COLUMNS). Identity: a test identity, each used 5-6 times per set;
    pose identity: another test identity; identity pose: a `seen` pose other than the pair's pose."""
    rng = np.random.default_rng(SEEDS["benchmark"])
    test = sets["test"]
    rows = []
    seen = schema.POSE_SETS.index("seen")
    for b, name in enumerate(schema.BENCHMARK_SETS):
        pset = schema.POSE_SETS.index(name)
        pose_idx = rng.choice(POSE_SET_SIZES[name], BENCHMARK_PAIRS, replace=False)
        reps = -(-BENCHMARK_PAIRS // len(test))
        ident = np.concatenate([rng.permutation(test) for _ in range(reps)])[:BENCHMARK_PAIRS]
        for k in range(BENCHMARK_PAIRS):
            others = test[test != ident[k]]
            pose_ident = int(rng.choice(others))
            while True:
                ipose = int(rng.integers(POSE_SET_SIZES["seen"]))
                if not (pset == seen and ipose == pose_idx[k]):
                    break
            rows.append([b, int(ident[k]), seen, ipose, pose_ident, pset, int(pose_idx[k])])
    return np.array(rows, dtype=np.int32)


def build(model) -> tuple[dict[str, np.ndarray], dict[str, str], dict]:
    t0 = time.time()
    geo = anny_source.rig_geometry(model, identities.MID)
    phen, sets = identities.sample_all(SEEDS["identities"])
    log(f"identities: {len(phen)}")
    rest, bone_poses = anny_source.rest_data(model, phen)
    mean, fit, q, step = quantize_rest(rest)

    t: dict[str, np.ndarray] = {
        "faces": model.faces.numpy().astype(np.int32),
        "skin_indices": model.vertex_bone_indices.numpy().astype(np.int32),
        "skin_weights": model.vertex_bone_weights.numpy().astype(np.float32),
        "bone_parents": np.array(model.bone_parents, dtype=np.int32),
        "ref_orientations": model.reference_bone_orientations.numpy().astype(np.float32),
        "rest_mean": mean,
        "rest_fit": fit,
        "rest_delta": q,
        "rest_step": step,
        "rest_bone_poses": bone_poses.astype(np.float32),
        "phenotypes": phen.astype(np.float32),
    }
    for name in schema.IDENTITY_SETS:
        t[schema.ids_key(name)] = sets[name]

    collide = anny_source.CollisionCheck(model)
    pose_stats = {}
    for name in schema.POSE_SETS:
        rot, tr, kinds, stats = sample_pose_set(model, geo, collide, name)
        kr, kt, kk = schema.pose_keys(name)
        t[kr], t[kt], t[kk] = rot, tr, kinds
        pose_stats[name] = stats
    t["benchmark"] = build_benchmark(sets)

    # Reference meshes, posed by Anny itself from exactly the stored (f32) pose values.
    check_ids, check_poses, check_verts = [], [], []
    for set_name, slot, pose_set, index in CHECKS:
        ident = int(sets[set_name][slot])
        kr, kt, _ = schema.pose_keys(pose_set)
        v = anny_source.posed(model, phen[ident][None], t[kr][index][None].astype(np.float64),
                              t[kt][index][None].astype(np.float64))
        check_ids.append(ident)
        check_poses.append([schema.POSE_SETS.index(pose_set), index])
        check_verts.append(v[0].astype(np.float32))
    t["check_identity"] = np.array(check_ids, dtype=np.int32)
    t["check_pose"] = np.array(check_poses, dtype=np.int32)
    t["check_vertices"] = np.stack(check_verts)

    import anny
    import safetensors

    meta = {
        "format": schema.FORMAT,
        "format_version": schema.FORMAT_VERSION,
        "command": "python -m npt_train.kit.export --out " + DEFAULT_OUT,
        "anny_version": anny_source.anny_version(),
        "anny_model": json.dumps(anny_source.ANNY_CONFIG),
        "seeds": json.dumps(SEEDS),
        "phenotype_labels": json.dumps(schema.PHENOTYPES),
        "identities": json.dumps(identities.description()),
        "identity_sets": json.dumps({k: int(len(v)) for k, v in sets.items()}),
        "pose_sampler": json.dumps(poses.ranges_description()),
        "arm_neutral_deg": json.dumps({k: round(v, 3) for k, v in geo.neutral_angles().items()}),
        "pose_sets": json.dumps(
            {k: {"size": POSE_SET_SIZES[k], "kind_pattern": KIND_PATTERNS[k]} for k in POSE_SET_SIZES}
        ),
        "pose_kinds": json.dumps(schema.POSE_KINDS),
        "pose_set_codes": json.dumps(schema.POSE_SETS),
        "rejection": json.dumps({
            "module": "anny.utils.collision.SelfInterpenetrationModule, hands grouped (see anny_source.CollisionCheck)",
            "identity": identities.MID.tolist(),
            "max_intersecting_triangles": MAX_INTERSECTING,
            "candidates": pose_stats,
        }),
        "benchmark_sets": json.dumps(schema.BENCHMARK_SETS),
        "benchmark_columns": json.dumps(schema.BENCHMARK_COLUMNS),
        "benchmark": "identity: a test identity; pose_identity: another test identity; identity_pose: a seen "
        "pose other than the pair's pose. Ground truth = identity in pose; DT third mesh = pose_identity in "
        "identity_pose.",
        "rest_encoding": "rest_vertices[n] = rest_mean * rest_fit[n, 0] + rest_fit[n, 1] + f32(rest_delta[n]) * "
        "rest_step[n], per axis, in f32 arithmetic",
        "pose_encoding": "pose_<set>_rotvec: per-bone delta rotation (axis * angle, radians) in Anny local-ref "
        "(world-aligned axes of the reference pose, relative to the parent); pose_<set>_transl: root translation",
        "bone_labels": json.dumps(list(model.bone_labels)),
        "checks": json.dumps(CHECKS),
        "tool_versions": json.dumps({"torch": torch.__version__, "numpy": np.__version__,
                                     "safetensors": safetensors.__version__, "anny": anny.__version__}),
    }
    report = {"pose_stats": pose_stats, "seconds": time.time() - t0,
              "precision": measure_precision(model, t, meta, phen)}
    return t, meta, report


def measure_precision(model, t, meta, phen) -> dict:
    """Kit posing (torch, from the stored f32/i16 tensors) against Anny in float64, every identity in one
    protocol and one wide pose: the ground-truth error the kit's storage adds."""
    kit = BodyKit({k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in t.items()}, meta)
    n = len(phen)
    rest_err = np.linalg.norm(kit.rest_vertices.double().numpy() - anny_source.rest_data(model, phen)[0], axis=-1)
    out = {"rest_max_m": float(rest_err.max()), "rest_mean_m": float(rest_err.mean())}
    for pose_set in ("seen", "wide_unseen"):
        kr, kt, _ = schema.pose_keys(pose_set)
        idx = np.arange(n) % len(t[kr])
        ref = anny_source.posed(model, phen, t[kr][idx].astype(np.float64), t[kt][idx].astype(np.float64))
        mine = kit.pose(torch.arange(n), torch.from_numpy(t[kr][idx]), torch.from_numpy(t[kt][idx])).double().numpy()
        err = np.linalg.norm(mine - ref, axis=-1)
        out[f"posed_{pose_set}_max_m"] = float(err.max())
        out[f"posed_{pose_set}_mean_m"] = float(err.mean())
    return out


def save(t: dict[str, np.ndarray], meta: dict[str, str], path: Path) -> None:
    from safetensors.numpy import save_file

    path.parent.mkdir(parents=True, exist_ok=True)
    # Written beside, then renamed: an interrupted export never leaves a truncated kit in place.
    tmp = path.with_name(path.name + ".tmp")
    save_file({k: np.ascontiguousarray(v) for k, v in t.items()}, str(tmp), metadata=meta)
    os.replace(tmp, path)


def verify(t: dict[str, np.ndarray], meta: dict[str, str], path: Path) -> bool:
    """Compares a rebuilt kit with the file: every tensor bit for bit, and the metadata."""
    from safetensors import safe_open

    ok = True
    with safe_open(str(path), framework="np") as f:
        old_meta = f.metadata() or {}
        keys = set(f.keys())
        for k in sorted(keys | set(t)):
            if k not in keys or k not in t:
                log(f"DIFF {k}: only in {'rebuilt kit' if k in t else 'file'}")
                ok = False
                continue
            a, b = f.get_tensor(k), t[k]
            if a.dtype != b.dtype or a.shape != b.shape:
                log(f"DIFF {k}: {a.dtype}{list(a.shape)} in file, {b.dtype}{list(b.shape)} rebuilt")
                ok = False
            elif not np.array_equal(a, b):
                d = np.abs(a.astype(np.float64) - b.astype(np.float64))
                log(f"DIFF {k}: {int((d > 0).sum())} values differ, max {d.max():.3g}")
                ok = False
    for k in sorted(set(old_meta) | set(meta)):
        if k in INFORMATIONAL:
            continue
        if old_meta.get(k) != meta.get(k):
            log(f"DIFF metadata {k}")
            ok = False
    return ok


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(DEFAULT_OUT))
    ap.add_argument("--verify", action="store_true", help="rebuild and compare with --out instead of writing")
    ap.add_argument("--report", type=Path, help="write the build report (rejection counts, precision) as JSON")
    args = ap.parse_args(argv)
    torch.set_num_threads(2)
    model = anny_source.load_model()
    t, meta, report = build(model)
    log(json.dumps(report, indent=1))
    if args.report:
        args.report.write_text(json.dumps(report, indent=1) + "\n")
    if args.verify:
        ok = verify(t, meta, args.out)
        log("verify: identical" if ok else "verify: FAILED")
        return 0 if ok else 1
    save(t, meta, args.out)
    log(f"wrote {args.out} ({args.out.stat().st_size / 2**20:.2f} MiB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
