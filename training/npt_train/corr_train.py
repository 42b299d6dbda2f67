"""Train the correspondence network (corr_model.py) on the Anny body kit, resumable, with CSV logs.

    python -m npt_train.corr_train --run training/runs/corr-r1 --time-limit 7200

Each sample is one kit identity in one pose, optionally with stylized proportions (kit/stylize.py: head
x0.8-1.8, limb lengths and girths x0.7-1.4), turned about the vertical axis by a few degrees (auto facing
is not exact), with vertex noise and a random, optionally non-uniform vertex subset (meshes from other
tools are denser in places). The target of each vertex is its position on the canonical template (mean
training identity in the rest pose). Loss: mean Euclidean distance to the target (metres).

Validation (every --val-every steps, full-resolution meshes of held-out validation identities in
train_ext poses, half of them stylized): the identity vertex's nearest pose-mesh vertex in canonical
space is its correspondence; its error is the distance, on the posed pose mesh, to the true matching
vertex. Logged: RMS (cm) and the fractions within 2 / 5 / 10 cm.

A run directory holds `checkpoint.pt`, `log.csv`, `args.json` and `best.safetensors` (lowest validation
RMS). Precision `auto` uses bf16 autocast only on CPUs with native bf16 (AVX512_BF16 or AMX), where it
is faster; elsewhere it is many times slower (npt_train.bench_step on an AVX2 EPYC: 834 ms fp32 vs
21,453 ms bf16 for the mid NPT model).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import signal
import time
from pathlib import Path

import torch

from .corr_model import ARCHITECTURE, ARCHITECTURES, CorrConfig, CorrNet
from .kit.body import BodyKit
from .kit.stylize import Stylizer
from .pairs import bbox_center
from .train import lr_at
from .weights_io import write_safetensors

IDS = ["train", "train_ext"]
POSES = ["seen", "train_ext"]
WIDE_KIND = 2  # kit/poses.py: kind 0 protocol (bent), 1 protocol (straight), 2 wide


def cpu_has_native_bf16() -> bool:
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return "avx512_bf16" in flags or "amx_bf16" in flags


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--kit", default="assets/kit/anny_kit.safetensors")
    p.add_argument("--run", required=True, help="run directory (created; resumed when it has a checkpoint)")
    p.add_argument("--widths", default=None, help="JSON list of the 7 hidden widths (default corr_model's)")
    p.add_argument("--architecture", default=ARCHITECTURE, choices=ARCHITECTURES,
                   help="corr-v2 adds the pooled codes after the instance norm; corr-v1 (no pooled context) "
                        "is kept for its run (a resumed run keeps its checkpoint's)")
    p.add_argument("--steps", type=int, default=20000, help="total steps of the cosine schedule")
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--subset", type=int, default=1024, help="vertices per mesh per sample (0 = all)")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--warmup", type=int, default=200)
    p.add_argument("--nonuniform", type=float, default=0.5, help="share of samples with non-uniform subsets")
    p.add_argument("--stylize", type=float, default=0.5, help="share of samples with stylized proportions")
    p.add_argument("--wide-share", type=float, default=None,
                   help="share of samples posed by the kit's wide sampler (default: as the pose pools hold them, "
                        "2,000 of 4,400); the wide held-out set is the hardest, so a run may lean on it")
    p.add_argument("--yaw", type=float, default=10.0, help="max turn about the vertical axis (degrees)")
    p.add_argument("--noise", type=float, default=0.004, help="max per-sample vertex noise sigma (metres)")
    p.add_argument("--val-every", type=int, default=500)
    p.add_argument("--val-pairs", type=int, default=8)
    p.add_argument("--log-every", type=int, default=50)
    p.add_argument("--precision", default="auto", choices=["auto", "fp32", "bf16"])
    p.add_argument("--compile", action="store_true", help="torch.compile the network for training steps")
    p.add_argument("--time-limit", type=float, default=0, help="stop (with a checkpoint) after this many seconds")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--val-seed", type=int, default=2000)
    p.add_argument("--init", default=None,
                   help="start a new run from another run's checkpoint.pt (warm restart: its architecture, "
                        "widths and weights; fresh optimizer and schedule; provenance records the parent's "
                        "steps and time)")
    p.add_argument("--export", type=Path, metavar="OUT", help="write the checkpoint's weights to OUT and exit")
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    return p.parse_args(argv)


def canonical_template(kit: BodyKit) -> torch.Tensor:
    """[V, 3]: the mean training identity in the rest pose, bounding-box centred."""
    ids = torch.cat([kit.identity_sets[s] for s in IDS])
    t = kit.rest_vertices[ids].mean(0)
    return t - bbox_center(t)


def yaw_matrices(angles: torch.Tensor) -> torch.Tensor:
    """Rotations about the kit's vertical axis (+z), [B] radians -> [B, 3, 3]."""
    c, s = torch.cos(angles), torch.sin(angles)
    z, o = torch.zeros_like(c), torch.ones_like(c)
    return torch.stack([c, -s, z, s, c, z, z, z, o], -1).reshape(-1, 3, 3)


class CorrSampler:
    def __init__(self, kit: BodyKit, args, template: torch.Tensor, seed: int):
        self.kit, self.args, self.template = kit, args, template
        self.ids = torch.cat([kit.identity_sets[s] for s in IDS])
        self.rot = torch.cat([kit.pose_sets[s][0] for s in POSES])
        self.transl = torch.cat([kit.pose_sets[s][1] for s in POSES])
        kinds = torch.cat([kit.pose_kinds[s] for s in POSES])
        self.wide_rows = torch.nonzero(kinds == WIDE_KIND)[:, 0]
        self.other_rows = torch.nonzero(kinds != WIDE_KIND)[:, 0]
        self.stylizer = Stylizer(kit)
        self.gen = torch.Generator().manual_seed(seed)

    def state(self):
        return self.gen.get_state()

    def set_state(self, s):
        self.gen.set_state(s)

    def _u(self, *shape):
        return torch.rand(*shape, generator=self.gen)

    def meshes(self, ids, pose_rows, stylized: torch.Tensor) -> torch.Tensor:
        """Posed, centred meshes [B, V, 3]; rows with `stylized` get drawn proportions."""
        rest = self.kit.rest_vertices[ids].clone()
        heads = self.kit._heads[ids].clone()
        if bool(stylized.any()):
            sel = torch.nonzero(stylized)[:, 0]
            r, h = self.stylizer.apply(ids[sel], self.stylizer.draw(len(sel), self.gen))
            rest[sel], heads[sel] = r, h
        with torch.no_grad():
            m = self.kit.pose(ids, self.rot[pose_rows], self.transl[pose_rows], rest=rest, heads=heads)
        return m - bbox_center(m)

    def sample(self, batch: int):
        a = self.args
        g = self.gen
        ids = self.ids[torch.randint(0, len(self.ids), (batch,), generator=g)]
        rows = torch.randint(0, len(self.rot), (batch,), generator=g)
        if a.wide_share is not None:
            # Draws only when asked, so runs without the flag resume with the same random stream.
            wide = self.wide_rows[torch.randint(0, len(self.wide_rows), (batch,), generator=g)]
            other = self.other_rows[torch.randint(0, len(self.other_rows), (batch,), generator=g)]
            rows = torch.where(self._u(batch) < a.wide_share, wide, other)
        m = self.meshes(ids, rows, self._u(batch) < a.stylize)
        m = m @ yaw_matrices((self._u(batch) * 2 - 1) * math.radians(a.yaw)).transpose(1, 2)
        m = m + torch.randn(m.shape, generator=g) * (self._u(batch, 1, 1) * a.noise)
        V = m.shape[1]
        S = a.subset if 0 < a.subset < V else V
        xs, ts = [], []
        for b in range(batch):
            if S < V and float(self._u(())) < a.nonuniform:
                n = torch.randn(3, generator=g)
                side = (m[b] @ (n / n.norm().clamp_min(1e-8))) >= 0
                w = torch.where(side, torch.tensor(1.0), torch.tensor(0.1 + 0.9 * float(self._u(()))))
                idx = torch.multinomial(w, S, replacement=False, generator=g)
            else:
                idx = torch.randperm(V, generator=g)[:S]
            xs.append(m[b, idx].T)
            ts.append(self.template[idx].T)
        return torch.stack(xs), torch.stack(ts)


def nearest(query: torch.Tensor, points: torch.Tensor, chunk: int = 2048) -> tuple[torch.Tensor, torch.Tensor]:
    """Index into `points` [N, 3] of each `query` row's nearest neighbour, and the distance."""
    idx, dist = [], []
    for q in query.split(chunk):
        d = torch.cdist(q, points)
        v, i = d.min(dim=1)
        idx.append(i)
        dist.append(v)
    return torch.cat(idx), torch.cat(dist)


def validation_set(kit: BodyKit, n: int, seed: int, sampler: CorrSampler):
    """n (identity mesh, pose mesh) pairs of two validation identities in train_ext poses, full resolution;
    the identity mesh is stylized in every other pair."""
    g = torch.Generator().manual_seed(seed)
    ids = kit.identity_sets["val"]
    pool_rot, pool_tr = kit.pose_sets["train_ext"]
    state = sampler.state()
    sampler.set_state(torch.Generator().manual_seed(seed + 1).get_state())
    pairs = []
    for k in range(n):
        a, b = torch.randperm(len(ids), generator=g)[:2]
        p = torch.randint(0, len(pool_rot), (2,), generator=g)
        sel = ids[torch.stack([a, b])]
        rest = kit.rest_vertices[sel].clone()
        heads = kit._heads[sel].clone()
        if k % 2 == 1:
            r, h = sampler.stylizer.apply(sel[:1], sampler.stylizer.draw(1, sampler.gen))
            rest[:1], heads[:1] = r, h
        m = kit.pose(sel, pool_rot[p], pool_tr[p], rest=rest, heads=heads)
        m = m - bbox_center(m)
        pairs.append((m[0], m[1]))
    sampler.set_state(state)
    return pairs


@torch.no_grad()
def correspondence_errors(model: CorrNet, identity: torch.Tensor, pose: torch.Tensor, template: torch.Tensor, device):
    """Per identity vertex: the posed-space error of its nearest-neighbour correspondence on the pose mesh
    (metres) and the canonical-space error of its prediction. Both meshes share the kit topology, so
    vertex i of the pose mesh is the true match of identity vertex i."""
    ci = model(identity.T[None].to(device))[0].T.float().cpu()
    cp = model(pose.T[None].to(device))[0].T.float().cpu()
    j, _ = nearest(ci, cp)
    return (pose[j] - pose).norm(dim=1), (ci - template).norm(dim=1)


def summarize(err: torch.Tensor) -> dict:
    return {
        "rms_cm": float(err.pow(2).mean().sqrt()) * 100,
        "within_2cm": float((err < 0.02).float().mean()),
        "within_5cm": float((err < 0.05).float().mean()),
        "within_10cm": float((err < 0.10).float().mean()),
    }


def validate(model, pairs, template, device) -> tuple[dict, float]:
    model.eval()
    errs, canon = [], []
    for idm, pose in pairs:
        e, c = correspondence_errors(model, idm, pose, template, device)
        errs.append(e)
        canon.append(c)
    model.train()
    return summarize(torch.cat(errs)), float(torch.cat(canon).pow(2).mean().sqrt()) * 100


def config_of_state(state: dict) -> CorrConfig:
    """The config a state dict was made with (checkpoints from before corr-v2 hold no config text)."""
    widths = [int(state[f"conv{i}.weight"].shape[0]) for i in range(1, 8)]
    return CorrConfig(widths, "corr-v2" if "global4.weight" in state else "corr-v1")


def save_corr_weights(model: CorrNet, path, provenance: dict) -> None:
    metadata = {"config": model.config.to_json(), "provenance": json.dumps(provenance, sort_keys=True)}
    write_safetensors(model.state_dict(), metadata, path)


def main(argv=None):
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    run = Path(args.run)
    run.mkdir(parents=True, exist_ok=True)
    device = torch.device(args.device)
    precision = args.precision
    if precision == "auto":
        precision = "bf16" if device.type == "cuda" or cpu_has_native_bf16() else "fp32"
    kit = BodyKit.load(args.kit)
    template = canonical_template(kit)
    ckpt_path = run / "checkpoint.pt"
    ck = torch.load(ckpt_path, map_location=device, weights_only=False) if ckpt_path.exists() else None
    pk = None
    if ck is None and args.init:
        pk = torch.load(args.init, map_location=device, weights_only=False)
    if ck is not None:
        config = config_of_state(ck["model"])  # a resumed run keeps its own architecture and widths
    elif pk is not None:
        config = config_of_state(pk["model"])  # a warm restart keeps its parent's
    else:
        config = CorrConfig(json.loads(args.widths) if args.widths else CorrConfig().widths, args.architecture)
    args.architecture = config.architecture
    model = CorrNet(config).to(device)
    sampler = CorrSampler(kit, args, template, args.seed)
    opt = torch.optim.Adam(model.parameters(), lr=args.lr)
    val_pairs = validation_set(kit, args.val_pairs, args.val_seed, sampler)

    step, elapsed, best = 0, 0.0, float("inf")
    parent = {}
    if pk is not None:
        model.load_state_dict(pk["model"])
        grand = pk.get("parent", {})
        parent = {"init_from": str(args.init), "init_steps": pk["step"] + grand.get("init_steps", 0),
                  "init_wall_time_s": round(pk["elapsed"] + grand.get("init_wall_time_s", 0))}
        print(f"initialized from {args.init} (step {pk['step']})", flush=True)
    if ck is not None:
        parent = ck.get("parent", {})
        if args.init is None and "init_from" in parent:
            args.init = parent["init_from"]  # a resumed warm restart keeps its --init in args.json
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sampler.set_state(ck["sampler_rng"])
        step, elapsed, best = ck["step"], ck["elapsed"], ck["best"]
        print(f"resumed {run} at step {step} ({elapsed / 3600:.2f} h, best val RMS {best:.2f} cm)", flush=True)
    hardware = (f"{platform.processor() or platform.machine()}, {args.threads} threads, {precision}"
                if device.type == "cpu" else torch.cuda.get_device_name())

    def save_checkpoint():
        tmp = ckpt_path.with_suffix(".tmp")
        torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "sampler_rng": sampler.state(),
                    "step": step, "elapsed": elapsed, "best": best, "args": vars(args),
                    "config": config.to_json(), "parent": parent}, tmp)
        os.replace(tmp, ckpt_path)

    def provenance(val: dict) -> dict:
        return {"data": f"Anny body kit ({args.kit}): identities {IDS}, poses {POSES}, stylized share "
                        f"{args.stylize}", "steps": step, "batch": args.batch, "subset_vertices": args.subset,
                "lr": args.lr, "hardware": hardware, "wall_time_s": round(elapsed), "trainer": "npt_train.corr_train",
                "seed": args.seed, "val": val, **parent}

    if args.export:
        v, _ = validate(model, val_pairs, template, device)
        save_corr_weights(model, args.export, provenance(v))
        print(f"exported step {step} (val RMS {v['rms_cm']:.2f} cm) to {args.export}", flush=True)
        return

    with open(run / "args.json", "w") as f:
        json.dump({**vars(args), "precision_used": precision}, f, indent=1, default=str)
    log_path = run / "log.csv"
    new_log = not log_path.exists()
    if not new_log:
        lines = log_path.read_text().splitlines(keepends=True)
        kept = lines[:1] + [ln for ln in lines[1:] if ln.strip() and int(ln.split(",", 1)[0]) <= step]
        if len(kept) < len(lines):
            log_path.write_text("".join(kept))
    log = open(log_path, "a", newline="")
    writer = csv.writer(log)
    cols = ["step", "elapsed_s", "samples_per_s", "loss_cm", "lr", "val_rms_cm", "val_2cm", "val_5cm",
            "val_10cm", "val_canonical_rms_cm"]
    if new_log:
        writer.writerow(cols)

    t_start = time.time() - elapsed
    t_log, samples, acc, n_acc = time.time(), 0, 0.0, 0
    stop_at = time.time() + args.time_limit if args.time_limit > 0 else None
    stop_requested = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop_requested.append(True))
    model.train()
    if args.compile:
        model.compile()
    print(f"training {config.to_json()} ({config.macs_per_vertex()} MACs/vertex) in {precision}", flush=True)
    while step < args.steps:
        for gp in opt.param_groups:
            gp["lr"] = lr_at(step, args)
        x, target = sampler.sample(args.batch)
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16"):
            pred = model(x.to(device))
        dist = (pred.float() - target.to(device)).pow(2).sum(1).add(1e-12).sqrt()
        loss = dist.mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if not bool(torch.isfinite(loss)):
            save_checkpoint()
            raise SystemExit(f"step {step}: non-finite loss; checkpoint saved before the update")
        opt.step()
        step += 1
        samples += args.batch
        acc += float(loss.detach())
        n_acc += 1
        elapsed = time.time() - t_start
        vals = [""] * 5
        if step % args.val_every == 0 or step == args.steps:
            with torch.compiler.set_stance("force_eager"):
                v, canon = validate(model, val_pairs, template, device)
            vals = [f"{v['rms_cm']:.3f}", f"{v['within_2cm']:.4f}", f"{v['within_5cm']:.4f}",
                    f"{v['within_10cm']:.4f}", f"{canon:.3f}"]
            if v["rms_cm"] < best:
                best = v["rms_cm"]
                save_corr_weights(model, run / "best.safetensors", provenance(v))
        if step % args.log_every == 0 or vals[0]:
            now = time.time()
            row = [step, f"{elapsed:.1f}", f"{samples / (now - t_log):.2f}", f"{acc / max(n_acc, 1) * 100:.4f}",
                   f"{lr_at(step, args):.3g}", *vals]
            writer.writerow(row)
            log.flush()
            print(" ".join(map(str, row)), flush=True)
            t_log, samples, acc, n_acc = now, 0, 0.0, 0
        if vals[0]:
            save_checkpoint()
        if (stop_at and time.time() > stop_at) or stop_requested:
            break
    save_checkpoint()
    print(f"stopped at step {step}, {elapsed / 3600:.2f} h, best val RMS {best:.3f} cm", flush=True)


if __name__ == "__main__":
    main()
