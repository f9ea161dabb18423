#!/usr/bin/env python3
"""Held-out matching quality of one or more weights files, upright and re-posed (losses.metrics).

Every model sees the very same samples: for each held-out pair, repeat and rotation mode the augmentation RNG is
seeded by (seed, pair index, repeat, mode), and the rotation is applied to src and tgt independently about their
centroids (data.augment; no scale, no jitter), exactly as in training. `so3` = uniform SO(3) re-posing (what the
real evaluation pairs get), `none` = the pairs as stored (upright).

    /root/.cache/igasa/venv/bin/python training/evaluate.py --weights a.safetensors b.safetensors \\
        --val-data training/data_cache/synth_val --rotations so3 none --repeats 3 --crop-points 4000 [--json out.json]
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import zlib  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from igasa import data as D  # noqa: E402
from igasa import export as X  # noqa: E402
from igasa import losses as Lo  # noqa: E402
from igasa import preprocess as pp  # noqa: E402
from igasa.model import pyramid_to_torch  # noqa: E402

KEYS = ("coarse_ir", "coarse_ir_ov", "coarse_ir_top", "fine_ir", "dense_ir", "coarse_flip_share", "fine_hits",
        "fine_flip")
# reported too for files with an overlap head (losses.metrics): its node accuracy and the candidates it keeps
OV_KEYS = ("ov_acc", "ov_recall", "ov_precision", "coarse_ir_ovf", "fine_ir_ovf", "fine_n", "fine_n_ovf",
           "fine_true", "fine_true_ovf")


def stored_overlap(ref):
    """The pair's overlap as its meta.json states it (igasa_synth: src@2v; shared pairs: `overlap`), else None."""
    return D.read_meta_overlap(os.path.dirname(ref.src)) if ref.src else None


@torch.no_grad()
def evaluate(weights, refs, rotations, repeats, crop_points, seed, small_deg=30.0):
    """{rotation: {metric: mean}} for one weights file (plus the per-sample values under 'samples')."""
    model, _ = X.model_from_weights(weights)
    model.eval()
    cfg = model.cfg
    out = {}
    loaded = [r.load(cfg["voxel_size"]) for r in refs]
    overlaps = [stored_overlap(r) for r in refs]
    keys = KEYS + (OV_KEYS if cfg.get("overlap_head") else ())
    for mode in rotations:
        mode_id = zlib.crc32(mode.encode())
        acc = {k: [] for k in keys}
        samples = []
        for i, (s, t, T) in enumerate(loaded):
            for rep in range(repeats):
                rng = np.random.default_rng((seed, 99991, i, rep, mode_id))
                aug = {"rotation": mode, "small_deg": small_deg, "scale": None, "jitter": 0.0}
                smp = D.make_sample(s, t, T, cfg, rng, aug, name=refs[i].name, crop_points=crop_points)
                res = model(pyramid_to_torch(smp.src), pyramid_to_torch(smp.tgt))
                m = Lo.metrics(res, smp, cfg)
                for k in keys:
                    acc[k].append(m.get(k, 0.0))
                samples.append({"pair": refs[i].name, "repeat": rep, "overlap": overlaps[i],
                                **{k: float(m.get(k, 0.0)) for k in keys}})
        out[mode] = {k: float(np.mean(v)) for k, v in acc.items()}
        out[mode]["n"] = len(acc[KEYS[0]])
        out[mode]["samples"] = samples
    return out, cfg


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", nargs="+", required=True)
    ap.add_argument("--val-data", required=True)
    ap.add_argument("--data-kind", default="auto")
    ap.add_argument("--val-pairs", type=int, default=0, help="first N pairs (0 = all)")
    ap.add_argument("--rotations", nargs="+", default=["so3", "none"], choices=["so3", "yaw", "small", "none"])
    ap.add_argument("--small-deg", type=float, default=30.0)
    ap.add_argument("--repeats", type=int, default=3, help="re-posings per pair (rotation modes other than none)")
    ap.add_argument("--crop-points", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", default=None)
    ap.add_argument("--per-pair", action="store_true", help="also print every sample (pair, repeat, overlap, metrics)")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    pp.set_num_threads(a.threads)
    refs = sorted(D.list_pairs(a.val_data, a.data_kind), key=lambda r: r.name)
    if a.val_pairs:
        refs = refs[: a.val_pairs]
    results = {}
    for w in a.weights:
        per = {}
        for mode in a.rotations:
            reps = 1 if mode == "none" else a.repeats
            r, cfg = evaluate(w, refs, [mode], reps, a.crop_points, a.seed, a.small_deg)
            per.update(r)
        results[w] = {"kpconv_frame": cfg["kpconv_frame"], **per}
        for mode, m in per.items():
            if a.per_pair:
                for smp in m["samples"]:
                    ov = "-" if smp["overlap"] is None else f"{smp['overlap']:.2f}"
                    print(f"  {mode:5s} {smp['pair']:<24} rep {smp['repeat']} overlap {ov:>4} " +
                          " ".join(f"{k} {smp[k]:.4f}" for k in KEYS + OV_KEYS if k in smp))
            print(f"{w} [{cfg['kpconv_frame']}] {mode:5s} n={m['n']:3d} " +
                  " ".join(f"{k} {m[k]:.4f}" for k in KEYS + OV_KEYS if k in m), flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
