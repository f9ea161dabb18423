#!/usr/bin/env python3
"""Widens a weights file's attention stage (hidden_dim and coarse_dim times an integer factor) without changing
what it computes, so the capacity question can be asked from a trained file instead of from random init.

The CPU cannot train the wide model from scratch (2.3x the cost per step, LOG 12-21 session 14); starting it from
the shipped file's function (Chen et al. 2016, "Net2Net", the wider-network transform) costs only the fine-tune.

Every width-d vector of the interaction stage becomes its f-fold interleaved copy (new channel c -> old c // f):
- a Linear from width d to width d: each output row is copied f times; each input column is split into f parts
  with random fractions that sum to 1 (the function is exact; unequal fractions give the copies of the layer
  before different gradients, so they can drift apart in training). Copies that meet only in dot products with
  other copies (queries, keys, the RPE map, coarse_proj) stay tied whatever the split: `--tie-noise` perturbs
  just those (session 27's first wide run had them tied);
- LayerNorm: the affine tensors are copied (mean and variance of a copied vector are the old ones);
- heads keep their number; each head's width grows f times, so q.k grows f times while 1/sqrt(d_h) shrinks by
  sqrt(f): the query maps are scaled by 1/sqrt(f) to keep every attention logit (the RPE term q.P included);
- GSE: sinusoid(t, f d) holds sinusoid(t, d)'s frequencies at every f-th index pair, so proj_d / proj_a read the
  old weights there and zeros elsewhere;
- coarse_proj's output is copied: phi is L2-normalised, so coarse similarities are unchanged.
The backbone (KPConv) and fine_proj are kept.

    <venv>/bin/python training/widen.py --weights weights/igasa_indoor.safetensors --factor 2 \\
        --tie-noise 0.1 --out /tmp/wide.safetensors [--seed 0]
"""
from __future__ import annotations

import argparse
import math
import os
import re
import sys
from typing import Dict

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from igasa import config as C  # noqa: E402
from igasa import export as X  # noqa: E402

# Linear layers whose input is the GSE sinusoid (not a width-d vector of the stage).
_SINUSOID_IN = re.compile(r"^gse\.proj_[da]\.weight$")
# Query maps of the four attention kinds (their logits are kept by scaling q by 1/sqrt(f)).
_QUERY = re.compile(r"(^hcla\.(sgira|saiga)\.q\.|^blocks\.\d+\.(self|cross)\.q\.)(weight|bias)$")
# Tensors whose row copies stay tied in training: their outputs meet only in dot products with other tied copies
# (q.k, q.P of the RPE, phi_s.phi_t), so both copies of a row always get the same gradient (and the same Adam
# state). They need --tie-noise to break the symmetry; every other copy is untied by its consumer's column split.
_TIED = re.compile(r"(^hcla\.(sgira|saiga)\.[qk]\.|^blocks\.\d+\.self\.[qkp]\.|^blocks\.\d+\.cross\.[qk]\.|"
                   r"^coarse_proj\.)(weight|bias)$")
# Tensors whose width does not involve hidden_dim or coarse_dim.
_KEPT = re.compile(r"^(backbone\.|fine_proj\.)|(alpha_raw|theta|gamma)$")


def _axis_kind(n_new: int, n_old: int, f: int) -> str:
    if n_new == n_old:
        return "kept"
    if n_new == f * n_old:
        return "copied"
    raise ValueError(f"axis {n_old} -> {n_new} is not a factor-{f} widening")


def _copy_rows(t: torch.Tensor, f: int) -> torch.Tensor:
    return t.repeat_interleave(f, dim=0)


def _split_cols(w: torch.Tensor, f: int, g: torch.Generator) -> torch.Tensor:
    """(out, in) -> (out, f in): column c becomes f columns whose fractions sum to 1, drawn per entry."""
    out, cin = w.shape
    frac = torch.rand((out, cin, f), generator=g, dtype=torch.float64) + 0.5   # in [0.5, 1.5): no near-zero part
    frac = frac / frac.sum(-1, keepdim=True)
    return (w.double()[:, :, None] * frac).reshape(out, cin * f).to(w.dtype)


def _sinusoid_cols(w: torch.Tensor, f: int) -> torch.Tensor:
    """(out, d) -> (out, f d): old sin/cos pair m lands on new pair f m; the other pairs get zero weight."""
    out, d = w.shape
    new = w.new_zeros((out, f * d))
    old = w.view(out, d // 2, 2)
    new.view(out, f * d // 2, 2)[:, ::f, :] = old
    return new


def widen_state_dict(sd: Dict[str, torch.Tensor], cfg: dict, f: int, seed: int = 0, tie_noise: float = 0.0):
    """The state dict and configuration of the f-times wider network that computes what (sd, cfg) computes (up to
    float rounding; `tie_noise` > 0 adds N(0, (tie_noise * std)^2), std per tensor, to the tied tensors only
    (_TIED), the least change that lets every copy train apart)."""
    if f < 1 or int(f) != f:
        raise ValueError("factor must be a positive integer")
    f = int(f)
    new_cfg = C.validate(dict(cfg, hidden_dim=cfg["hidden_dim"] * f, coarse_dim=cfg["coarse_dim"] * f))
    from igasa.model import IGASA
    shapes = {k: tuple(v.shape) for k, v in IGASA(new_cfg).state_dict().items()}
    if set(shapes) != set(sd):
        raise X.WeightsError("tensor names differ from the model's: "
                             f"{sorted(set(shapes) ^ set(sd))[:6]}")
    g = torch.Generator().manual_seed(seed)
    gn = torch.Generator().manual_seed(seed + 1)
    out: Dict[str, torch.Tensor] = {}
    qscale = 1.0 / math.sqrt(f)
    for k, v in sd.items():
        v = v.float()
        want = shapes[k]
        if _KEPT.search(k) or tuple(v.shape) == want:
            if tuple(v.shape) != want:
                raise X.WeightsError(f"{k}: kept tensor {tuple(v.shape)} but the wide model wants {want}")
            out[k] = v.clone()
            continue
        if v.dim() == 1:
            _axis_kind(want[0], v.shape[0], f)
            w = _copy_rows(v, f)
        elif v.dim() == 2:
            rows = _axis_kind(want[0], v.shape[0], f)
            cols = _axis_kind(want[1], v.shape[1], f)
            w = v
            if cols == "copied":
                w = _sinusoid_cols(w, f) if _SINUSOID_IN.match(k) else _split_cols(w, f, g)
            if rows == "copied":
                w = _copy_rows(w, f)
        else:
            raise X.WeightsError(f"{k}: unexpected {v.dim()}-d tensor in the attention stage")
        if _QUERY.search(k):
            w = w * qscale
        if tie_noise > 0 and _TIED.search(k):
            w = w + torch.randn(w.shape, generator=gn) * (tie_noise * float(v.std()) if v.numel() > 1 else tie_noise)
        if tuple(w.shape) != want:
            raise X.WeightsError(f"{k}: widened to {tuple(w.shape)}, the wide model wants {want}")
        out[k] = w.contiguous()
    return out, new_cfg


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", required=True, help="weights file to widen")
    ap.add_argument("--factor", type=int, default=2, help="integer width factor of hidden_dim and coarse_dim")
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=0, help="seed of the column splits (and of --tie-noise)")
    ap.add_argument("--tie-noise", type=float, default=0.0,
                    help="relative Gaussian noise on the tied tensors only (q, k, RPE p, coarse_proj): without it "
                         "their copies never train apart (0: exact; 0.1 unties them and leaves the shipped indoor file's "
                         "real-pair inlier ratios level, LOG session 27)")
    ap.add_argument("--fp32", action="store_true", help="keep float32 tensors (default: float16, as shipped)")
    a = ap.parse_args(argv)
    try:
        sd, meta, cfg = X.load_weights(a.weights)
        wide, wcfg = widen_state_dict(sd, cfg, a.factor, a.seed, a.tie_noise)
        name = meta.get("igasa.dataset", "")
        iters = int(meta.get("igasa.iterations", "0") or 0)
        X.export_weights(a.out, wide, wcfg, dataset=f"{name} (widened x{a.factor} from "
                         f"{os.path.basename(a.weights)})", iterations=iters, fp16=not a.fp32)
    except (X.WeightsError, ValueError, OSError) as e:
        print(f"widen: {e}", file=sys.stderr)
        return 1
    print(f"widen: {a.weights} -> {a.out}: hidden_dim {cfg['hidden_dim']} -> {wcfg['hidden_dim']}, coarse_dim "
          f"{cfg['coarse_dim']} -> {wcfg['coarse_dim']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
