#!/usr/bin/env python3
"""Weight averaging ("model soup", WiSE-FT interpolation) of weights files of one architecture and configuration.

Fine-tunes of one file stay in its basin, so a weighted mean of their tensors is a network too; averaging is a
known way to keep what a fine-tune gained while losing less of what it forgot (Wortsman et al. 2022). The result
is an ordinary weights file for the gate.

    /root/.cache/igasa/venv/bin/python training/soup.py --weights shipped.safetensors run/weights.safetensors \\
        [--coef 0.5 0.5] --out /tmp/soup.safetensors
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from typing import List, Optional, Sequence

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from igasa import config as C  # noqa: E402
from igasa import export as X  # noqa: E402


def _short(path: str) -> str:
    """The last two components of a path (run folders all hold a weights.safetensors)."""
    parts = os.path.normpath(path).split(os.sep)
    return "/".join(parts[-2:])


def soup(paths: Sequence[str], coefs: Optional[Sequence[float]], out: str, dataset: Optional[str] = None,
         fp16: bool = True) -> dict:
    """Writes sum_i coef_i * weights_i (coefficients normalised to sum 1; default uniform) to `out`; returns its
    metadata. Every file must have the same model configuration and tensor names and shapes."""
    if len(paths) < 1:
        raise ValueError("soup needs at least one weights file")
    if coefs is None:
        coefs = [1.0] * len(paths)
    if len(coefs) != len(paths):
        raise ValueError(f"{len(coefs)} coefficients for {len(paths)} files")
    if any(c < 0 for c in coefs) or sum(coefs) <= 0:
        raise ValueError("coefficients must be non-negative with a positive sum")
    total = float(sum(coefs))
    w = [c / total for c in coefs]
    acc = None
    cfg0 = None
    metas: List[dict] = []
    for p, c in zip(paths, w):
        sd, meta, cfg = X.load_weights(p)
        if cfg0 is None:
            cfg0 = cfg
        elif C.to_json(cfg) != C.to_json(cfg0):
            raise X.WeightsError(f"{p}: model configuration differs from {paths[0]}'s")
        if acc is None:
            acc = {k: v * c for k, v in sd.items()}
        else:
            if set(sd) != set(acc):
                raise X.WeightsError(f"{p}: tensor names differ from {paths[0]}'s")
            for k, v in sd.items():
                if tuple(v.shape) != tuple(acc[k].shape):
                    raise X.WeightsError(f"{p}: {k} shape {tuple(v.shape)} != {tuple(acc[k].shape)}")
                acc[k] = acc[k] + v * c
        metas.append(meta)
    name = dataset if dataset is not None else " + ".join(sorted({m.get("igasa.dataset", "") for m in metas}))
    # The iterations field counts the longest ingredient's last stage; the recipe goes in the dataset note.
    iters = max(int(m.get("igasa.iterations", "0") or 0) for m in metas)
    recipe = json.dumps([[_short(p), round(c, 4)] for p, c in zip(paths, w)])
    return X.export_weights(out, acc, cfg0, dataset=f"{name} (soup {recipe})", iterations=iters, fp16=fp16)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", nargs="+", required=True, help="weights files of one configuration")
    ap.add_argument("--coef", nargs="+", type=float, default=None, help="one weight per file (default: uniform)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--dataset", default=None, help="igasa.dataset of the result (default: the ingredients')")
    ap.add_argument("--fp32", action="store_true", help="keep float32 tensors (default: float16, as shipped)")
    a = ap.parse_args(argv)
    try:
        meta = soup(a.weights, a.coef, a.out, a.dataset, fp16=not a.fp32)
    except (ValueError, X.WeightsError) as e:
        print(f"soup: {e}", file=sys.stderr)
        return 2
    print(f"wrote {a.out}: {meta['igasa.dataset']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
