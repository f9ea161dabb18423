#!/usr/bin/env python3
"""Trains igasa-v1 (training/MODEL_SPEC.md) on a pool of registration pairs.

One command, resumable:
    /root/.cache/igasa/venv/bin/python training/train.py --data <pool> --run-dir training/runs/indoor \
        --budget-minutes 60 --save-weights-only weights/igasa_indoor.safetensors

The pool is a directory of <pair>/{src.pcd, tgt.pcd, gt.txt} (what igasa_synth writes; re-scanned every epoch),
or a 3DMatch-style fragment tree with gt.log, or KITTI odometry. Without --data, --procedural N pairs are made
with igasa/procedural.py into training/data_cache/procedural (a stand-in until igasa_synth exists).

Running again with the same --run-dir resumes from <run-dir>/last.pt (model, optimizer, step, RNG and data order).
A checkpoint is written every --ckpt-minutes and at exit (also on SIGINT / SIGTERM). Outputs in the run dir:
log.csv (per step; eval columns every --eval-every steps on the held-out pairs), loss.png, last.pt, config.json.
"""
from __future__ import annotations

import os

os.environ.setdefault("THP_MEM_ALLOC_ENABLE", "1")  # huge pages for the large (N_m^2 d) tensors (before torch)


def _early_threads():
    """--threads also bounds numpy's BLAS and OpenMP pools, which must be set before numpy/torch load."""
    import sys as _s
    n = "1"
    for i, v in enumerate(_s.argv):
        if v == "--threads" and i + 1 < len(_s.argv):
            n = _s.argv[i + 1]
        elif v.startswith("--threads="):
            n = v.split("=", 1)[1]
    for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(k, n)


_early_threads()

import argparse  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import random  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from igasa import config as C  # noqa: E402
from igasa import data as D  # noqa: E402
from igasa import export as X  # noqa: E402
from igasa import losses as Lo  # noqa: E402
from igasa import preprocess as pp  # noqa: E402
from igasa.model import IGASA, count_parameters, pyramid_to_torch  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
CSV_FIELDS = ["step", "epoch", "wall_s", "loss", "loss_coarse", "loss_fine", "loss_pose", "lr", "sec_per_step",
              "data_s", "n_src", "n_tgt", "n_minor_src", "n_minor_tgt", "coarse_pos", "val_coarse_ir",
              "val_coarse_ir_ov", "val_fine_ir", "val_dense_ir", "val_fine_n", "val_loss"]
# appended for models with an overlap head (a run's header never changes: the config is fixed at its start)
CSV_FIELDS_OVERLAP = ["loss_overlap", "val_ov_acc", "val_coarse_ir_ovf", "val_fine_ir_ovf", "val_fine_n_ovf"]
# appended for runs with the half-turn loss (w_flip > 0; the loss config is fixed at a run's start too)
CSV_FIELDS_FLIP = ["loss_flip", "flip_share", "val_coarse_flip_share", "val_fine_hits", "val_fine_flip"]


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    g = ap.add_argument_group("data")
    g.add_argument("--data", action="append", default=[], help="pair pool directory (repeatable)")
    g.add_argument("--data-kind", default="auto", choices=["auto", "pairs", "3dmatch", "kitti"])
    g.add_argument("--procedural", type=int, default=64, help="pairs to generate when no --data is given")
    g.add_argument("--procedural-dir", default=os.path.join(HERE, "data_cache", "procedural"))
    g.add_argument("--val-data", default=None, help="held-out pairs directory (default: --val-pairs from the pool)")
    g.add_argument("--val-pairs", type=int, default=4, help="pairs held out of the pool for the quick metric")
    g.add_argument("--rotation", default="so3", choices=["so3", "yaw", "small", "none"],
                   help="augmentation: independent re-posing of src and tgt")
    g.add_argument("--small-deg", type=float, default=30.0)
    g.add_argument("--scale", type=float, nargs=2, default=[0.9, 1.1], help="isotropic scale range (1 1 = off)")
    g.add_argument("--jitter", type=float, default=0.0025, help="uniform per-point jitter (m)")
    g.add_argument("--crop-points", type=int, default=0,
                   help="bound the cost: crop level-0 clouds above this size around an overlapping point (0 = off)")
    g.add_argument("--self-pair", type=float, default=0.0,
                   help="probability that a pair is replaced by its src cloud against a re-posed, re-voxelized "
                        "copy of itself (identity ground truth; teaches voxel-grid invariance; 0 = off)")
    g = ap.add_argument_group("model and loss")
    g.add_argument("--config", default="indoor",
                   help="preset (indoor, paper, tiny), a yaml/json file, or from-init (the --init-weights file's own)")
    g.add_argument("--loss", default=None, help="JSON object or file overriding igasa.losses.DEFAULT_LOSS")
    g.add_argument("--init-weights", default=None, help="start from a weights file (fine-tuning)")
    g.add_argument("--train-only", nargs="+", default=None, metavar="PREFIX",
                   help="train only the parameters whose names start with a prefix (e.g. overlap_); the rest frozen")
    g = ap.add_argument_group("optimisation")
    g.add_argument("--lr", type=float, default=2e-4)
    g.add_argument("--weight-decay", type=float, default=1e-4)
    g.add_argument("--warmup", type=int, default=100)
    g.add_argument("--lr-decay", type=float, default=0.95, help="multiplied every --decay-steps")
    g.add_argument("--decay-steps", type=int, default=1000)
    g.add_argument("--grad-clip", type=float, default=0.5)
    g.add_argument("--max-steps", type=int, default=0, help="0 = unlimited (use --budget-minutes)")
    g.add_argument("--budget-minutes", type=float, default=0.0, help="wall-clock budget of this invocation")
    g.add_argument("--threads", type=int, default=1)
    g.add_argument("--device", default="cpu", choices=["cpu", "cuda", "auto"],
                   help="where the model runs (auto = cuda when available); data preparation stays on the CPU")
    g.add_argument("--gse-mode", default="lut", choices=["lut", "exact"],
                   help="geometric embedding: tabulated (default) or literal (more memory, e.g. on a GPU)")
    g.add_argument("--rpe-mode", default="folded", choices=["folded", "exact"],
                   help="relative-position attention term: folded (default) or materialised")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--prefetch", action="store_true",
                   help="prepare the next pair in a background thread (uses a second core; off by default)")
    g.add_argument("--workers", type=int, default=0,
                   help="prepare pairs in N worker processes (for a GPU machine's cores). Each pair's augmentation "
                        "is seeded by (seed, its draw index), so the samples do not depend on N, but they differ "
                        "from the single-process trajectory of N = 0 (the default)")
    g = ap.add_argument_group("output")
    g.add_argument("--run-dir", default=None, help="default training/runs/<time>")
    g.add_argument("--resume", default="auto", help="auto (= <run-dir>/last.pt if present), a .pt path, or none")
    g.add_argument("--ckpt-minutes", type=float, default=5.0)
    g.add_argument("--eval-every", type=int, default=100)
    g.add_argument("--log-every", type=int, default=10)
    g.add_argument("--save-weights-only", default=None,
                   help="also write a small half-precision weights file (spec format) at checkpoints and exit")
    g.add_argument("--dataset-name", default=None, help="igasa.dataset metadata")
    return ap.parse_args(argv)


class Stopper:
    def __init__(self):
        self.stop = False
        self.signal = None
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, self._handle)

    def _handle(self, signum, frame):
        if self.stop:  # second signal: give up immediately
            raise KeyboardInterrupt
        self.stop = True
        self.signal = signum
        print(f"\n[train] signal {signum}: finishing the step, checkpointing, exiting", flush=True)


def lr_at(a, step):
    warm = min(1.0, (step + 1) / max(1, a.warmup))
    return a.lr * warm * a.lr_decay ** (step / max(1, a.decay_steps))


def load_loss_cfg(s):
    if not s:
        return dict(Lo.DEFAULT_LOSS)
    obj = json.load(open(s)) if os.path.isfile(s) else json.loads(s)
    unknown = set(obj) - set(Lo.DEFAULT_LOSS)
    if unknown:
        raise SystemExit(f"unknown loss keys {sorted(unknown)}")
    return dict(Lo.DEFAULT_LOSS, **obj)


def atomic_save(obj, path):
    tmp = path + ".tmp"
    torch.save(obj, tmp)
    os.replace(tmp, path)


def fmt_time(s):
    s = int(max(0, s))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def plot(run_dir):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    path = os.path.join(run_dir, "log.csv")
    if not os.path.isfile(path):
        return
    rows = list(csv.DictReader(open(path)))
    if not rows:
        return

    def col(name):
        xs, ys = [], []
        for r in rows:
            if r.get(name) not in (None, ""):
                xs.append(int(r["step"]))
                ys.append(float(r[name]))
        return np.asarray(xs), np.asarray(ys)

    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    for name in ("loss", "loss_coarse", "loss_fine", "loss_pose"):
        x, y = col(name)
        if len(y):
            k = max(1, min(50, len(y) // 20))
            ys = np.convolve(y, np.ones(k) / k, mode="valid")
            ax[0].plot(x[k - 1:], ys, label=f"{name} (avg {k})")
    ax[0].set_xlabel("step")
    ax[0].set_yscale("log")
    ax[0].legend()
    ax[0].set_title("training loss")
    for name in ("val_coarse_ir", "val_coarse_ir_ov", "val_fine_ir", "val_dense_ir"):
        x, y = col(name)
        if len(y):
            ax[1].plot(x, y, marker=".", label=name)
    ax[1].set_xlabel("step")
    ax[1].set_title("held-out inlier ratios")
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(os.path.join(run_dir, "loss.png"), dpi=90)
    plt.close(fig)


def make_val(a, cfg, pool_refs):
    """Held-out samples, prepared once with a fixed augmentation (deterministic)."""
    if a.val_data:
        refs = D.list_pairs(a.val_data, a.data_kind)[: max(1, a.val_pairs)]
    else:
        refs = pool_refs
    aug = {"rotation": a.rotation, "small_deg": a.small_deg, "scale": None, "jitter": 0.0}
    out = []
    for i, r in enumerate(refs):
        s, t, T = r.load(cfg["voxel_size"])
        out.append(D.make_sample(s, t, T, cfg, np.random.default_rng((a.seed, 99991, i)), aug, name=r.name,
                                 crop_points=a.crop_points))
    return out


@torch.no_grad()
def evaluate(model, samples, cfg, loss_cfg, device=None, modes=("lut", "folded")):
    if not samples:
        return {}
    model.eval()
    acc = {}
    for smp in samples:
        out = model(pyramid_to_torch(smp.src, device), pyramid_to_torch(smp.tgt, device), gse_mode=modes[0],
                    rpe_mode=modes[1])
        m = Lo.metrics(out, smp, cfg)
        _, logs = Lo.compute(out, smp, cfg, loss_cfg)
        m["loss"] = logs["loss"]
        for k, v in m.items():
            acc.setdefault(k, []).append(v)
    model.train()
    return {k: float(np.mean(v)) for k, v in acc.items()}


def main(argv=None):
    a = parse_args(argv)
    if not 0.0 <= a.self_pair <= 1.0:
        raise SystemExit(f"--self-pair must be a probability in [0, 1], got {a.self_pair}")
    if a.workers < 0 or (a.workers and a.prefetch):
        raise SystemExit("--workers must be >= 0, and --prefetch (one thread) goes without it")
    torch.set_num_threads(a.threads)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:
        pass
    pp.set_num_threads(a.threads)
    run_dir = a.run_dir or os.path.join(HERE, "runs", time.strftime("%Y%m%d-%H%M%S"))
    os.makedirs(run_dir, exist_ok=True)
    ck_path = os.path.join(run_dir, "last.pt")
    resume = None
    if a.resume == "auto" and os.path.isfile(ck_path):
        resume = ck_path
    elif a.resume not in ("auto", "none", "", None):
        resume = a.resume

    ck = torch.load(resume, map_location="cpu", weights_only=False) if resume else None
    if a.config == "from-init" and not ck:
        # the network the file holds, heads included: a config named beside a file can lag behind what it became
        if not a.init_weights:
            raise SystemExit("--config from-init needs --init-weights")
        cfg = X.load_weights(a.init_weights)[2]   # validated there; a file without a valid one is refused
    else:
        cfg = C.validate(ck["model_config"]) if ck else C.load(a.config)
    loss_cfg = ck["loss_config"] if ck and not a.loss else load_loss_cfg(a.loss)

    # ---- data
    roots = list(a.data)
    if not roots:
        names = pp  # noqa: F841  (keep the C API loaded before generating)
        from igasa import procedural
        have = len(D.list_pair_dirs(a.procedural_dir)) if os.path.isdir(a.procedural_dir) else 0
        if have < a.procedural:
            print(f"[train] generating {a.procedural - have} procedural pairs into {a.procedural_dir}", flush=True)
            procedural.generate(a.procedural_dir, a.procedural, seed=a.seed, verbose=False)
        roots = [a.procedural_dir]
    all_refs = []
    for r in roots:
        all_refs += D.list_pairs(r, a.data_kind)
    if not all_refs:
        raise SystemExit(f"no pairs found under {roots}")
    all_refs.sort(key=lambda r: r.name)
    distinct = list({r.name: r for r in all_refs}.values())  # a root given twice weighs its pairs, not the held-out set
    val_refs = [] if a.val_data else distinct[: min(a.val_pairs, max(0, len(distinct) - 1))]
    pool = D.PairPool(roots, a.data_kind, exclude=[r.name for r in val_refs], seed=a.seed,
                      on_growth=lambda n, e: print(f"[train] pool: {n} pairs from epoch {e}", flush=True))
    val = make_val(a, cfg, val_refs)
    aug = {"rotation": a.rotation, "small_deg": a.small_deg,
           "scale": list(a.scale) if a.scale[0] != a.scale[1] else None, "jitter": a.jitter}
    dataset = a.dataset_name or (ck.get("dataset") if ck else None) or \
        f"{'+'.join(os.path.basename(os.path.normpath(r)) for r in roots)} ({len(pool)} pairs, aug {a.rotation})"

    # ---- model and optimizer
    model = IGASA(cfg, seed=a.seed)
    if a.init_weights and not ck:
        # A head the file lacks (the overlap head of a model that has one) starts at random init; every other
        # tensor must match as usual.
        sd, _, init_cfg = X.load_weights(a.init_weights)
        ref = model.state_dict()
        new = [k for k in ref if k not in sd and k.startswith("overlap_")]
        sd.update({k: ref[k] for k in new})
        X.check_state_dict(a.init_weights, sd, model)
        if new:
            print(f"[train] init weights {a.init_weights}: overlap head starts at random init", flush=True)
        if init_cfg is not None and abs(init_cfg["voxel_size"] - cfg["voxel_size"]) > 1e-9:
            # e.g. outdoor_lrf from indoor_lrf weights: same network at another length scale (config.scaled)
            s = cfg["voxel_size"] / init_cfg["voxel_size"]
            want = C.scaled(init_cfg, s)
            if any(abs(want[k] - cfg[k]) > 1e-6 * max(1.0, abs(cfg[k])) for k in C.LENGTH_KEYS):
                print(f"[train] warning: {a.init_weights} lengths are not the run's lengths scaled by {s:g}", flush=True)
            sd = C.scale_state_dict(sd, s)
            print(f"[train] init weights {a.init_weights} rescaled by {s:g} (voxel {init_cfg['voxel_size']} -> "
                  f"{cfg['voxel_size']} m)", flush=True)
        model.load_state_dict(sd)
    device = torch.device("cuda" if a.device == "cuda" or (a.device == "auto" and torch.cuda.is_available())
                          else "cpu")
    if device.type == "cuda" and not torch.cuda.is_available():
        raise SystemExit("[train] --device cuda: no CUDA device is visible")
    model.to(device)
    modes = (a.gse_mode, a.rpe_mode)
    print(f"[train] device {device}" + (f" ({torch.cuda.get_device_name(device)})" if device.type == "cuda" else "")
          + f", gse {a.gse_mode}, rpe {a.rpe_mode}", flush=True)
    if a.train_only:
        for n, p in model.named_parameters():
            p.requires_grad_(any(n.startswith(pre) for pre in a.train_only))
        print(f"[train] training only {sum(p.numel() for p in model.parameters() if p.requires_grad)} parameters "
              f"({', '.join(a.train_only)}*)", flush=True)
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=a.lr, weight_decay=a.weight_decay)
    step, total_wall, data_index = 0, 0.0, 0
    rng = np.random.default_rng(a.seed)
    if ck:
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        step = int(ck["step"])
        total_wall = float(ck.get("wall_s", 0.0))
        rng.bit_generator.state = ck["rng"]["numpy"]
        random.setstate(ck["rng"]["python"])
        torch.set_rng_state(ck["rng"]["torch"])
        pool.restore(ck["pool"])
        data_index = int(ck.get("data_index", 0))
        print(f"[train] resumed {resume} at step {step}", flush=True)
    else:
        random.seed(a.seed)
    n_par, n_frozen = count_parameters(model)
    with open(os.path.join(run_dir, "config.json"), "w") as f:
        json.dump({"model_config": cfg, "loss_config": loss_cfg, "args": vars(a), "parameters": n_par,
                   "pool_pairs": len(pool), "val_pairs": [r.name for r in val_refs] or a.val_data}, f, indent=1)
    print(f"[train] {n_par} parameters (+{n_frozen} frozen), pool {len(pool)} pairs, {len(val)} held out, "
          f"run dir {run_dir}, threads {a.threads}", flush=True)

    csv_path = os.path.join(run_dir, "log.csv")
    new_csv = not os.path.isfile(csv_path)
    csv_file = open(csv_path, "a", newline="")
    fields = (CSV_FIELDS + (CSV_FIELDS_OVERLAP if cfg["overlap_head"] else []) +
              (CSV_FIELDS_FLIP if loss_cfg.get("w_flip", 0) > 0 else []))
    writer = csv.DictWriter(csv_file, fieldnames=fields, extrasaction="ignore")
    if new_csv:
        writer.writeheader()

    stopper = Stopper()
    pool_state = pool.state()

    def checkpoint(reason):
        atomic_save({"model": model.state_dict(), "optimizer": opt.state_dict(), "step": step,
                     "model_config": cfg, "loss_config": loss_cfg, "dataset": dataset,
                     "wall_s": total_wall + (time.time() - t_start),
                     "rng": {"numpy": rng_state, "python": random.getstate(),
                             "torch": torch.get_rng_state()},
                     "pool": pool_state, "data_index": data_index, "args": vars(a)}, ck_path)
        if a.save_weights_only:
            X.export_weights(a.save_weights_only, model.state_dict(), cfg, dataset=dataset, iterations=step,
                             fp16=True)
        csv_file.flush()
        plot(run_dir)
        print(f"[train] checkpoint ({reason}) at step {step}: {ck_path}"
              + (f", weights {a.save_weights_only}" if a.save_weights_only else ""), flush=True)

    t_start = time.time()
    last_ckpt = t_start
    budget_s = a.budget_minutes * 60.0 if a.budget_minutes > 0 else math.inf
    start_step = step
    hist = []
    if step == 0 and val:
        ev = evaluate(model, val, cfg, loss_cfg, device, modes)
        writer.writerow({"step": 0, "wall_s": 0.0, **{f"val_{k}": v for k, v in ev.items()}})
        print(f"[train] step 0 ({'init weights' if a.init_weights else 'random init'}) held-out: " +
              ", ".join(f"{k} {v:.3f}" for k, v in ev.items() if k.endswith("_ir")), flush=True)
    model.train()
    failures = [0]

    def give_up(ref, err):
        """Counts a pair that failed to load; True past 20, when the run should stop."""
        failures[0] += 1
        print(f"[train] skipping pair {ref.name}: {err}", flush=True)
        return failures[0] > 20

    data_rng = np.random.default_rng()
    data_rng.bit_generator.state = rng.bit_generator.state

    def produce():
        """(ref, sample, pool state after it, data-RNG state after it, seconds) for the next usable pair."""
        while True:
            t0 = time.time()
            ref = pool.next()
            try:
                smp = D.prepare_pair(ref, cfg, data_rng, aug, a.self_pair, a.crop_points)
            except Exception as e:  # a broken pair must not kill a long run
                if give_up(ref, e):
                    raise
                continue
            return ref, smp, pool.state(), data_rng.bit_generator.state, time.time() - t0

    executor = None
    stream = None
    if a.workers:
        from igasa.workers import SampleStream
        stream = SampleStream(pool, a.workers, a.seed, cfg, aug, a.self_pair, a.crop_points, start_index=data_index)
        print(f"[train] {a.workers} worker processes prepare the pairs", flush=True)
    elif a.prefetch:
        from concurrent.futures import ThreadPoolExecutor
        executor = ThreadPoolExecutor(max_workers=1)
        pending = [executor.submit(produce)]

    def next_sample():
        nonlocal data_index
        if stream is not None:
            waited = 0.0
            while True:
                ref, smp, err, st, data_index, w = stream.next()
                waited += w
                if smp is not None:
                    return ref, smp, st, data_rng.bit_generator.state, waited
                if give_up(ref, err):
                    raise RuntimeError(f"more than 20 pairs failed to load, the last: {err}")
        if executor is None:
            return produce()
        res = pending[0].result()
        pending[0] = executor.submit(produce)
        return res

    rng_state = rng.bit_generator.state
    while not stopper.stop:
        if a.max_steps and step >= a.max_steps:
            break
        if time.time() - t_start >= budget_s:
            break
        t0 = time.time()
        try:
            ref, smp, pool_state, rng_state, t_data = next_sample()
        except StopIteration:
            break
        for g in opt.param_groups:
            g["lr"] = lr_at(a, step)
        out = model(pyramid_to_torch(smp.src, device), pyramid_to_torch(smp.tgt, device), gse_mode=modes[0],
                    rpe_mode=modes[1])
        loss, logs = Lo.compute(out, smp, cfg, loss_cfg)
        opt.zero_grad(set_to_none=True)
        if loss.requires_grad and torch.isfinite(loss):
            loss.backward()
            if a.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), a.grad_clip)
            opt.step()
        else:
            print(f"[train] step {step}: non-finite or empty loss on {ref.name}, skipped", flush=True)
        step += 1
        dt = time.time() - t0
        hist.append(dt)
        row = {"step": step, "epoch": pool.epoch, "wall_s": round(total_wall + time.time() - t_start, 2),
               "lr": lr_at(a, step - 1), "sec_per_step": round(dt, 4), "data_s": round(t_data, 4),
               "n_src": smp.src.sizes()[0], "n_tgt": smp.tgt.sizes()[0],
               "n_minor_src": smp.src.sizes()[cfg["minor_level"]], "n_minor_tgt": smp.tgt.sizes()[cfg["minor_level"]],
               **{k: v for k, v in logs.items()}}
        if a.eval_every and step % a.eval_every == 0 and val:
            ev = evaluate(model, val, cfg, loss_cfg, device, modes)
            row.update({f"val_{k}": v for k, v in ev.items()})
            print(f"[train] step {step} held-out: " +
                  ", ".join(f"{k} {v:.3f}" for k, v in ev.items()
                            if k.endswith(("_ir", "_ovf")) or k in ("loss", "ov_acc")), flush=True)
        writer.writerow(row)
        if step % a.log_every == 0 or step == start_step + 1:
            recent = hist[-50:]
            sps = float(np.mean(recent))
            left = []
            if a.max_steps:
                left.append((a.max_steps - step) * sps)
            if budget_s < math.inf:
                left.append(budget_s - (time.time() - t_start))
            eta = fmt_time(min(left)) if left else "-"
            print(f"[train] step {step}{'/' + str(a.max_steps) if a.max_steps else ''} loss {logs['loss']:.4f} "
                  f"(coarse {logs.get('loss_coarse', 0):.4f} fine {logs.get('loss_fine', 0):.4f}"
                  + (f" flip {logs['loss_flip']:.4f} share {logs['flip_share']:.3f}" if "loss_flip" in logs else "")
                  + ") "
                  f"lr {lr_at(a, step - 1):.2e} {sps:.2f} s/step (data {t_data:.2f}) "
                  f"N0 {smp.src.sizes()[0]}/{smp.tgt.sizes()[0]} ETA {eta}", flush=True)
        if time.time() - last_ckpt >= a.ckpt_minutes * 60:
            checkpoint("periodic")
            last_ckpt = time.time()
    if executor is not None:
        executor.shutdown(wait=True, cancel_futures=True)
    if stream is not None:
        stream.close()
    reason = f"signal {stopper.signal}" if stopper.stop else "end"
    checkpoint(reason)
    csv_file.close()
    print(f"[train] done: step {step}, {fmt_time(time.time() - t_start)} this run", flush=True)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        traceback.print_exc()
        sys.exit(130)
