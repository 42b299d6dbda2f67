"""Train NPT on the Anny body kit (CPU or CUDA), resumable, with CSV logs and validation PMD.

    python -m npt_train.train --run runs/slim-maxpool --config slim --variant maxpool --steps 20000

A run directory holds `checkpoint.pt` (model, optimizer, step, RNG state: a stopped run continues from it),
`log.csv` (one row per logged step) and `best.safetensors` (the weights with the best validation PMD, with
provenance metadata). Validation: fixed pairs of validation identities in poses from the extended pose set
(never the benchmark's test identities or unseen poses), on full-resolution meshes.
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

from .kit.body import BodyKit
from .model import NPT, ModelConfig
from .pairs import PairSampler, bbox_center, edge_loss
from .weights_io import save_weights

DATA = {
    # The paper's protocol: 16 identities x 400 poses.
    "protocol": (["train"], ["seen"]),
    # Beyond the protocol: every training identity and pose the kit holds (never test/val identities,
    # never unseen or wide-unseen poses).
    "extended": (["train", "train_ext"], ["seen", "train_ext"]),
}


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--kit", default="assets/kit/anny_kit.safetensors")
    p.add_argument("--run", required=True, help="run directory (created; resumed when it has a checkpoint)")
    p.add_argument("--config", default="slim", help="slim, paper, or JSON widths like '[64,128,256],[259,129,64]'")
    p.add_argument("--variant", default="maxpool", choices=["maxpool", "instance-norm"])
    p.add_argument("--data", default="extended", choices=sorted(DATA))
    p.add_argument("--steps", type=int, default=20000, help="total steps of the schedule")
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--subset", type=int, default=2048, help="vertices per mesh per sample (0 = all)")
    p.add_argument("--lr", type=float, default=5e-4)
    p.add_argument("--warmup", type=int, default=200)
    p.add_argument("--edge-weight", type=float, default=5e-4)
    p.add_argument("--nonuniform", type=float, default=0.0,
                   help="share of samples whose vertex subsets are denser on one side of a random plane "
                        "(meshes from other tools are; `npt eval`'s density rows measure it)")
    p.add_argument("--val-every", type=int, default=500)
    p.add_argument("--val-pairs", type=int, default=16)
    p.add_argument("--log-every", type=int, default=50)
    p.add_argument("--export", type=Path, metavar="OUT",
                   help="write the run's checkpoint (validated, with provenance) to OUT.safetensors and exit "
                        "without training (best.safetensors holds the best validation step, this the latest)")
    p.add_argument("--precision", default="fp32", choices=["fp32", "bf16"],
                   help="bf16: autocast the forward pass to bfloat16 (fp32 master weights, loss and optimizer; "
                        "about 2x faster at large widths on CPUs with AMX)")
    p.add_argument("--compile", action="store_true",
                   help="compile the network with torch.compile for training steps (mid model in bf16 on a "
                        "2-core CPU: 1.42x faster steps in bench_step, 1.1x in a real run, after about 30 s of "
                        "compiling); validation stays eager (its meshes have another size)")
    p.add_argument("--time-limit", type=float, default=0, help="stop (with a checkpoint) after this many seconds")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--val-seed", type=int, default=None,
                   help="seed of the validation pairs (default 1000 + --seed); set it to keep a warm "
                        "restart's validation comparable with its parent's while --seed gives it new samples")
    p.add_argument("--init", default=None,
                   help="start a new run from the weights of another run's checkpoint.pt (warm restart: "
                        "fresh optimizer and schedule; provenance records the parent's steps and time)")
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    return p.parse_args(argv)


def make_config(args) -> ModelConfig:
    if args.config == "slim":
        return ModelConfig.slim(args.variant)
    if args.config == "paper":
        return ModelConfig.paper(args.variant)
    enc, dec = json.loads(f"[{args.config}]")
    return ModelConfig(args.variant, enc, dec)


def init_weights(model: torch.nn.Module, gen: torch.Generator) -> None:
    # The reference's init: conv weights N(0, 0.02); biases zero.
    for m in model.modules():
        if isinstance(m, torch.nn.Conv1d):
            with torch.no_grad():
                m.weight.normal_(0.0, 0.02, generator=gen)
                m.bias.zero_()


def lr_at(step: int, args) -> float:
    if step < args.warmup:
        return args.lr * (step + 1) / args.warmup
    t = min(1.0, (step - args.warmup) / max(1, args.steps - args.warmup))
    return 1e-6 + (args.lr - 1e-6) * 0.5 * (1 + math.cos(math.pi * t))


def validation_pairs(kit: BodyKit, n: int, seed: int):
    g = torch.Generator().manual_seed(seed)
    ids = kit.identity_sets["val"]
    pool = kit.pose_sets["train_ext"]
    pairs = []
    for _ in range(n):
        a, b = torch.randperm(len(ids), generator=g)[:2]
        p_id, p_tgt = torch.randint(0, len(pool[0]), (2,), generator=g)
        pairs.append((int(ids[a]), int(ids[b]), int(p_id), int(p_tgt)))
    return pairs


@torch.no_grad()
def validate(model: NPT, kit: BodyKit, pairs, device, pose_subset: int | None = None) -> tuple[float, float]:
    """Mean PMD (reference definition) x 1e-4 on full-resolution meshes with shuffled vertex orders, and
    the mean edge-length distortion of the results against their identity meshes (`npt eval`'s
    `*_edge_distortion`: mean over unique edges of |len_result / len_identity - 1|).

    `pose_subset` keeps only that many random vertices of the pose mesh (the identity stays whole): how
    training sees pose meshes, to measure what the subset does to the max-pooled pose code.
    """
    model.eval()
    rot, tr = kit.pose_sets["train_ext"]
    g = torch.Generator().manual_seed(123)
    edges = unique_edges(kit.faces)
    total, distortion = 0.0, 0.0
    for ident, other, p_id, p_tgt in pairs:
        m = kit.pose(torch.tensor([ident, other, ident]), rot[[p_id, p_tgt, p_tgt]], tr[[p_id, p_tgt, p_tgt]])
        m = m - bbox_center(m)
        V = m.shape[1]
        pi, pp = torch.randperm(V, generator=g), torch.randperm(V, generator=g)
        if pose_subset:
            pp = pp[:pose_subset]
        idm, pose, gt = m[0, pi], m[1, pp], m[2, pi]
        pred = model(pose.T[None].to(device), idm.T[None].to(device))[0].T.cpu()
        pred = pred - bbox_center(pred)
        total += float(((pred - gt) ** 2).mean())
        unshuffled = torch.empty_like(pred)
        unshuffled[pi] = pred
        distortion += edge_distortion(unshuffled, m[0], edges)
    model.train()
    return total / len(pairs) * 1e4, distortion / len(pairs)


def unique_edges(faces: torch.Tensor) -> torch.Tensor:
    """[E, 2] vertex pairs, each edge of the triangles once."""
    e = torch.cat([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]).sort(dim=1).values
    return torch.unique(e, dim=0)


def edge_distortion(result: torch.Tensor, identity: torch.Tensor, edges: torch.Tensor) -> float:
    lr = (result[edges[:, 0]] - result[edges[:, 1]]).norm(dim=1)
    li = (identity[edges[:, 0]] - identity[edges[:, 1]]).norm(dim=1).clamp_min(1e-12)
    return float((lr / li - 1).abs().mean())


def main(argv=None):
    args = parse_args(argv)
    if args.export:
        # Everything but the output comes from the run itself, so the file describes its training.
        ckpt = Path(args.run) / "checkpoint.pt"
        if not ckpt.exists():
            raise SystemExit(f"{ckpt}: no checkpoint to export")
        saved = torch.load(ckpt, map_location="cpu", weights_only=False)["args"]
        args = argparse.Namespace(**{**vars(args), **saved, "export": args.export})
    torch.set_num_threads(args.threads)
    run = Path(args.run)
    run.mkdir(parents=True, exist_ok=True)
    device = torch.device(args.device)
    kit = BodyKit.load(args.kit)
    config = make_config(args)
    ids, poses = DATA[args.data]
    sampler = PairSampler(kit, ids, poses, args.subset or None, seed=args.seed,
                          nonuniform=args.nonuniform)
    model = NPT(config).to(device)
    init_weights(model, torch.Generator().manual_seed(args.seed))
    opt = torch.optim.Adam(model.parameters(), lr=args.lr)
    val_seed = 1000 + args.seed if args.val_seed is None else args.val_seed
    val_pairs = validation_pairs(kit, args.val_pairs, seed=val_seed)

    ckpt_path = run / "checkpoint.pt"
    step, elapsed, best = 0, 0.0, float("inf")
    parent = {}
    if args.init and not ckpt_path.exists():
        pk = torch.load(args.init, map_location=device, weights_only=False)
        model.load_state_dict(pk["model"])
        parent = {"init_from": str(args.init), "init_steps": pk["step"] + pk.get("parent", {}).get("init_steps", 0),
                  "init_wall_time_s": round(pk["elapsed"] + pk.get("parent", {}).get("init_wall_time_s", 0))}
        print(f"initialized from {args.init} (step {pk['step']})", flush=True)
    if ckpt_path.exists():
        ck = torch.load(ckpt_path, map_location=device, weights_only=False)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sampler.set_state(ck["sampler_rng"])
        torch.set_rng_state(ck["torch_rng"])
        step, elapsed, best = ck["step"], ck["elapsed"], ck["best"]
        parent = ck.get("parent", {})
        if args.init is None and "init_from" in parent:
            # A resumed warm restart keeps its --init in args.json (the curve draws it after its parent).
            args.init = parent["init_from"]
        print(f"resumed {run} at step {step} ({elapsed / 3600:.2f} h trained, best val PMD {best:.3f})", flush=True)
    hardware = f"{platform.processor() or platform.machine()}, {args.threads} threads" if device.type == "cpu" else torch.cuda.get_device_name()

    def save_checkpoint():
        tmp = ckpt_path.with_suffix(".tmp")
        torch.save(
            {"model": model.state_dict(), "optimizer": opt.state_dict(), "sampler_rng": sampler.state(),
             "torch_rng": torch.get_rng_state(), "step": step, "elapsed": elapsed, "best": best,
             "args": vars(args), "parent": parent},
            tmp,
        )
        os.replace(tmp, ckpt_path)

    def export(path: Path, val: float):
        prov = {
            "data": f"Anny body kit ({args.kit}), {args.data} split: identities {ids}, poses {poses}",
            "steps": step, "batch": args.batch, "subset_vertices": args.subset, "lr": args.lr,
            "edge_weight": args.edge_weight, "hardware": hardware, "wall_time_s": round(elapsed),
            "val_pmd_e4": round(val, 4), "trainer": "npt_train.train", "seed": args.seed,
            **parent,
        }
        save_weights(model, config, path, prov)

    if args.export:
        v, _ = validate(model, kit, val_pairs, device)
        export(args.export, v)
        print(f"exported step {step} (val PMD x1e-4 {v:.3f}) to {args.export}", flush=True)
        return

    with open(run / "args.json", "w") as f:
        json.dump(vars(args), f, indent=1)
    log_path = run / "log.csv"
    new_log = not log_path.exists()
    if not new_log:
        # A run killed without its SIGINT checkpoint logged steps past the checkpoint it resumes
        # from; they are trained again, so their rows go (else the log has those steps twice).
        lines = log_path.read_text().splitlines(keepends=True)
        kept = lines[:1] + [ln for ln in lines[1:] if ln.strip() and int(ln.split(",", 1)[0]) <= step]
        if len(kept) < len(lines):
            tmp = log_path.with_suffix(".tmp")
            tmp.write_text("".join(kept))
            os.replace(tmp, log_path)
            print(f"log: dropped {len(lines) - len(kept)} rows after step {step} (not in the checkpoint)", flush=True)
    log = open(log_path, "a", newline="")
    writer = csv.writer(log)
    if new_log:
        writer.writerow(["step", "elapsed_s", "samples_per_s", "loss", "rec", "edge", "lr", "val_pmd_e4", "val_edge"])

    t_start = time.time() - elapsed
    t_log, samples = time.time(), 0
    stop_at = time.time() + args.time_limit if args.time_limit > 0 else None
    # SIGINT/SIGTERM end the run after the current step, with a checkpoint (resume continues it,
    # e.g. with another --threads while the machine has other work).
    stop_requested = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop_requested.append(True))
    acc = [0.0, 0.0, 0.0, 0]
    model.train()
    if args.compile:
        # In place, so parameter names (checkpoints, exports) are unchanged.
        model.compile()
    params = list(model.parameters())
    while step < args.steps:
        for gp in opt.param_groups:
            gp["lr"] = lr_at(step, args)
        b = sampler.sample(args.batch)
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=args.precision == "bf16"):
            pred = model(b.pose.to(device), b.identity.to(device))
        pred = pred.float()
        rec = ((pred - b.target.to(device)) ** 2).mean()
        edge = edge_loss(pred, b.identity.to(device), [f.to(device) for f in b.faces])
        loss = rec + args.edge_weight * edge
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if not bool(torch.isfinite(torch.stack([p.grad.norm() for p in params if p.grad is not None])).all()):
            # Stop before the update poisons the weights: the checkpoint keeps the last finite state.
            save_checkpoint()
            raise SystemExit(f"step {step}: non-finite gradients (loss {float(loss):.4g}); checkpoint saved "
                             "before the update, resume or restart without --compile / --precision bf16")
        opt.step()
        step += 1
        samples += args.batch
        acc[0] += float(loss.detach())
        acc[1] += float(rec.detach())
        acc[2] += float(edge.detach())
        acc[3] += 1
        elapsed = time.time() - t_start
        val, val_edge = "", ""
        if step % args.val_every == 0 or step == args.steps:
            with torch.compiler.set_stance("force_eager"):
                v, ed = validate(model, kit, val_pairs, device)
            val, val_edge = f"{v:.4f}", f"{ed:.4f}"
            if v < best:
                best = v
                export(run / "best.safetensors", v)
        if step % args.log_every == 0 or val:
            now = time.time()
            n = max(acc[3], 1)
            row = [step, f"{elapsed:.1f}", f"{samples / (now - t_log):.2f}", f"{acc[0] / n:.6g}",
                   f"{acc[1] / n:.6g}", f"{acc[2] / n:.6g}", f"{lr_at(step, args):.3g}", val, val_edge]
            writer.writerow(row)
            log.flush()
            print(" ".join(map(str, row)), flush=True)
            acc, t_log, samples = [0.0, 0.0, 0.0, 0], now, 0
        if val:
            save_checkpoint()
        if (stop_at and time.time() > stop_at) or stop_requested:
            break
    save_checkpoint()
    print(f"stopped at step {step}, {elapsed / 3600:.2f} h, best val PMD x1e-4 {best:.3f}", flush=True)


if __name__ == "__main__":
    main()
