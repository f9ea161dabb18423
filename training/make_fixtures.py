#!/usr/bin/env python3
"""Writes the parity fixtures for the C++ engine into test/data/parity/ (a few MB):

- tiny_model.safetensors: a small random-init igasa-v1 model (every weight perturbed, so a wrongly named or
  transposed tensor cannot go unnoticed), in the spec weights format.
- tiny_case.safetensors: the inputs of one synthetic pair and every stage's expected output, computed in float32
  on the CPU with the literal formulas (GSE "exact", RPE "exact", KPConv distances from differences).
- ops.safetensors: single-operator cases (KPConv, GroupNorm, LayerNorm, attention with additive bias, max pool,
  sinusoid, softplus, GSE on tiny node sets, the max_points stride rule).
- tiny_lrf_model.safetensors, tiny_lrf_case.safetensors: the same pair through a model with kpconv_frame "lrf"
  (KPConv in local reference frames, spec 2.5) and the overlap head, with the frames of every neighbour list and
  the head's probabilities; no GSE tensor (the GSE does not depend on kpconv_frame and tiny_case checks it).
- README.md: every tensor's name, dtype and shape, and what it is.

    /root/.cache/igasa/venv/bin/python training/make_fixtures.py [--out test/data/parity]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402

from igasa import config as C  # noqa: E402
from igasa import data as D  # noqa: E402
from igasa import export as X  # noqa: E402
from igasa import model as Mo  # noqa: E402
from igasa import preprocess as pp  # noqa: E402
from igasa import procedural  # noqa: E402

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
FIXTURE_VERSION = "1"


def perturb_(model: torch.nn.Module, seed: int):
    """Moves every parameter away from its structured init (norm weights 1, biases 0, gamma 0.1, theta 0.5)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith("norm.weight") or ".norm_a.weight" in name or ".norm_b.weight" in name:
                p.copy_(1.0 + 0.2 * (torch.rand(p.shape, generator=g) - 0.5) * 2)
            elif name.endswith(".bias"):
                p.add_(0.1 * (torch.rand(p.shape, generator=g) - 0.5) * 2)
            elif name.endswith("gfm.gamma"):
                p.copy_(torch.tensor([0.35]))
            elif name.endswith("saiga.theta"):
                p.copy_(0.3 + 0.4 * torch.rand(p.shape, generator=g))
            elif name.endswith("saiga.alpha_raw"):
                p.add_(0.3 * (torch.rand(p.shape, generator=g) - 0.5))
            else:
                p.mul_(1.0 + 0.3 * (torch.rand(p.shape, generator=g) - 0.5))


def tiny_pair(seed=11, n_raw=2200):
    """A small synthetic pair: a procedural room fragment pair thinned to ~n_raw raw points per cloud."""
    rng = np.random.default_rng(seed)
    src, tgt, T, ov = procedural.make_pair(rng, 0.5, 0.95)
    centre_t = np.median(tgt, axis=0)                       # crop both to one ball of the scene (size)
    centre_s = D.transform(np.linalg.inv(T), centre_t[None])[0]
    out = []
    for P, c in ((src, centre_s), (tgt, centre_t)):
        P = P[np.linalg.norm(P - c, axis=1) < 1.2]
        P = pp.voxel_downsample(P, 0.03)
        keep = np.sort(rng.choice(len(P), min(n_raw, len(P)), replace=False))
        out.append(np.ascontiguousarray(P[keep]))
    # a rigid re-pose of src (so the pair is not upright-aligned), folded into T
    R = D.rotation_matrix(rng.normal(size=3), 0.6)
    A = np.eye(4)
    A[:3, :3] = R
    A[:3, 3] = [0.3, -0.2, 0.1]
    return D.transform(A, out[0]), out[1], T @ np.linalg.inv(A), ov


def i32(a):
    return torch.from_numpy(np.ascontiguousarray(np.asarray(a, dtype=np.int32)))


def f32(a):
    if isinstance(a, torch.Tensor):
        return a.detach().float().contiguous()
    return torch.from_numpy(np.ascontiguousarray(np.asarray(a, dtype=np.float32)))


DESCR = {
    "input.{c}.raw": "raw input cloud (m); the engine preprocesses it with the model's config",
    "input.T_gt": "4x4 ground truth (float32), maps src into tgt (not needed for parity)",
    "{c}.points.{l}": "level-l points after preprocessing (level 0 after voxel grid and max_points stride)",
    "{c}.conv.{l}": "conv_l neighbour indices into level l, shadow = N_l",
    "{c}.sub.{l}": "sub_l: level l+1 queries, level-l indices, shadow = N_l",
    "{c}.up.{l}": "up_l: nearest level-(l+1) point of each level-l point",
    "{c}.u": "nearest primary node of each minor node (u in spec 4)",
    "{c}.angle_knn": "GSE angle reference neighbours of each minor node (k = min(angle_k, N_m - 1))",
    "{c}.conv_frames.{l}": "local frames of the conv_l rows (spec 2.5): e1, e2, e3 = rows of R^T, bit-exact",
    "{c}.sub_frames.{l}": "local frames of the sub_l rows (spec 2.5): e1, e2, e3 = rows of R^T, bit-exact",
    "{c}.E.{l}": "encoder output E_l (E_0 = enc0_1 output)",
    "{c}.D.{l}": "decoder output D_l",
    "{c}.F_skip": "max-pooled E_{minor-1} over sub_{minor-1} (spec 3)",
    "{c}.hcla.X": "in_proj_minor(F_minor)",
    "{c}.hcla.Y": "in_proj_primary(F_primary)",
    "{c}.hcla.X1": "after SGIRA (LN residual)",
    "{c}.hcla.X2": "after GFM",
    "{c}.hcla.X3": "after SAIGA (LN residual)",
    "{c}.hcla.X4": "after the HCLA FFN = F_hcla = input of block 0",
    "src.gse.E": "GSE E_ij (N_m, N_m, d) of src, exact formula",
    "{c}.blocks.{b}.self": "after block b's RPE self-attention + FFN",
    "{c}.blocks.{b}.cross": "after block b's cross-attention + FFN (block output)",
    "{c}.phi": "coarse descriptors (N_m, coarse_dim), unit norm",
    "{c}.overlap": "overlap head: probability (N_m, 1) that a minor node lies in the overlap (models with the head)",
    "{c}.delta": "fine descriptors (N_1, fine_dim), unit norm",
}


def make_case(model, cfg, seed, with_gse=True):
    src_raw, tgt_raw, T, ov = tiny_pair(seed)
    ps = pp.build_pyramid(src_raw, cfg)
    pt = pp.build_pyramid(tgt_raw, cfg)
    rec = {}
    model.eval()
    with torch.no_grad(), Mo.precise_mode():
        out = model(Mo.pyramid_to_torch(ps), Mo.pyramid_to_torch(pt), gse_mode="exact", rpe_mode="exact", record=rec)
        fast = model(Mo.pyramid_to_torch(ps), Mo.pyramid_to_torch(pt))
    for c in ("src", "tgt"):
        for k in ("phi", "delta"):
            diff = float((out[c][k] - fast[c][k]).abs().max())
            assert diff < 1e-4, f"fast path differs from the exact one on {c}.{k}: {diff}"
    tensors = {"input.src.raw": f32(src_raw), "input.tgt.raw": f32(tgt_raw), "input.T_gt": f32(T)}
    for c, pyr in (("src", ps), ("tgt", pt)):
        for l, p in enumerate(pyr.points):
            tensors[f"{c}.points.{l}"] = f32(p)
            tensors[f"{c}.conv.{l}"] = i32(pyr.conv[l])
        for l in range(len(pyr.sub)):
            tensors[f"{c}.sub.{l}"] = i32(pyr.sub[l])
            tensors[f"{c}.up.{l}"] = i32(pyr.up[l])
        tensors[f"{c}.u"] = i32(pyr.primary_of_minor)
        tensors[f"{c}.angle_knn"] = i32(pyr.angle_knn)
        if pyr.conv_frames is not None:
            for l, fr in enumerate(pyr.conv_frames):
                tensors[f"{c}.conv_frames.{l}"] = f32(fr)
            for l, fr in enumerate(pyr.sub_frames):
                tensors[f"{c}.sub_frames.{l}"] = f32(fr)
    for k, v in rec.items():
        if k == "tgt.gse.E" or (k == "src.gse.E" and not with_gse):
            continue  # one cloud's E is enough (size)
        tensors[k] = f32(v)
    info = {"overlap": ov, "sizes_src": ps.sizes(), "sizes_tgt": pt.sizes(),
            "n0_src": len(pp.voxel_downsample(src_raw, cfg["voxel_size"])),
            "n0_tgt": len(pp.voxel_downsample(tgt_raw, cfg["voxel_size"]))}
    return tensors, info


def make_ops(seed):
    g = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    t = {}
    # KPConv: real neighbours, padded rows, an empty row, features with non-positive row sums.
    Ns, Nq, H, K, a, b = 60, 25, 10, 15, 6, 5
    s = torch.rand(Ns, 3, generator=g) * 0.4
    q = s[:Nq] + 0.01 * torch.randn(Nq, 3, generator=g)
    r, sig = 0.15, 0.12
    nbr = pp.radius_neighbors(q.numpy(), s.numpy(), r, H)
    nbr[3, :] = Ns                      # an empty neighbourhood
    feats = torch.randn(Ns, a, generator=g)
    feats[::4] = -feats[::4].abs()      # rows with a negative sum do not count in n_i
    kp = torch.from_numpy(Mo.kernel_point_disposition(K) * r).float() + 0.003 * torch.randn(K, 3, generator=g)
    W = torch.randn(K, a, b, generator=g) * 0.3
    bias = torch.randn(b, generator=g) * 0.1
    with Mo.precise_mode():
        out = Mo.kpconv(q, s, torch.from_numpy(nbr).long(), feats, kp, W, bias, sig)
    t.update({"kpconv.q": q, "kpconv.s": s, "kpconv.nbr": i32(nbr), "kpconv.feats": feats,
              "kpconv.kernel_points": kp, "kpconv.weight": W, "kpconv.bias": bias,
              "kpconv.sigma": torch.tensor([sig]), "kpconv.out": out})
    # max pool over neighbour slots (shadow row = zeros participates)
    t["maxpool.feats"] = feats
    t["maxpool.nbr"] = i32(nbr)
    t["maxpool.out"] = Mo.maxpool_rows(feats, torch.from_numpy(nbr).long())
    # GroupNorm over all N points (two channel counts: 2 channels / group and 1 channel / group)
    for C_, name in ((64, "group_norm64"), (16, "group_norm16")):
        x = torch.randn(37, C_, generator=g) * 2 + 0.5
        gn = Mo.GroupNorm(C_)
        with torch.no_grad():
            gn.weight.copy_(torch.rand(C_, generator=g) + 0.5)
            gn.bias.copy_(torch.randn(C_, generator=g) * 0.1)
        t.update({f"{name}.x": x, f"{name}.weight": gn.weight.detach().clone(), f"{name}.bias": gn.bias.detach().clone(),
                  f"{name}.groups": i32([gn.groups]), f"{name}.out": gn(x).detach()})
    # LayerNorm
    x = torch.randn(19, 32, generator=g) * 3
    w_ = torch.rand(32, generator=g) + 0.5
    b_ = torch.randn(32, generator=g) * 0.1
    t.update({"layer_norm.x": x, "layer_norm.weight": w_, "layer_norm.bias": b_,
              "layer_norm.out": F.layer_norm(x, (32,), w_, b_, 1e-5)})
    # multi-head attention with an additive per-head bias (before the output projection)
    Hh, d, nq, nk = 2, 16, 9, 13
    qq, kk, vv = (torch.randn(n, d, generator=g) for n in (nq, nk, nk))
    bb = torch.randn(Hh, nq, nk, generator=g) * 2
    att, logits = Mo.attention(Mo.split_heads(qq, Hh), Mo.split_heads(kk, Hh), Mo.split_heads(vv, Hh), bb)
    t.update({"attention.q": qq, "attention.k": kk, "attention.v": vv, "attention.bias": bb,
              "attention.heads": i32([Hh]), "attention.logits": logits, "attention.out": Mo.merge_heads(att)})
    # sinusoid and softplus
    ts = torch.tensor([0.0, 0.3, 1.0, 2.5, 7.0, 12.0, 31.7])
    t.update({"sinusoid.t": ts, "sinusoid.out32": Mo.sinusoid(ts, 32)})
    xs = torch.tensor([-30.0, -5.0, -1.2, 0.0, 0.7, 5.0, 19.0, 25.0])
    t.update({"softplus.x": xs, "softplus.out": F.softplus(xs)})
    # GSE on small node sets: 8 nodes (k = 3), 3 nodes (k_eff = 2), 1 node (no angle term)
    gcfg = dict(C.TINY)
    gse = Mo.GSE(gcfg)
    with torch.no_grad():
        for prm in gse.parameters():
            prm.add_(0.05 * torch.randn(prm.shape, generator=g))
    t.update({"gse.proj_d.weight": gse.proj_d.weight.detach().clone(), "gse.proj_d.bias": gse.proj_d.bias.detach().clone(),
              "gse.proj_a.weight": gse.proj_a.weight.detach().clone(), "gse.proj_a.bias": gse.proj_a.bias.detach().clone(),
              "gse.sigma_d": torch.tensor([gcfg["sigma_d"]]), "gse.sigma_a": torch.tensor([gcfg["sigma_a"]]),
              "gse.angle_k": i32([gcfg["angle_k"]])})
    for n in (8, 3, 1):
        M = (torch.rand(n, 3, generator=g) * 1.5).numpy()
        k_eff = min(gcfg["angle_k"], n - 1)
        if k_eff > 0:
            idx, _ = pp.knn(M, M, k_eff + 1)
            rows = np.arange(n)[:, None]
            valid = (idx != rows) & (idx >= 0)
            order = np.argsort(~valid, axis=1, kind="stable")
            knn = np.take_along_axis(idx, order, 1)[:, :k_eff]
        else:
            knn = np.zeros((n, 0), np.int32)
        with torch.no_grad():
            E = gse(torch.from_numpy(M), torch.from_numpy(knn.astype(np.int64)), "exact").nnd()
        t.update({f"gse{n}.M": torch.from_numpy(M), f"gse{n}.angle_knn": i32(knn), f"gse{n}.E": E})
    # the max_points stride rule (spec 2.1), including exact halves
    cases = [(6, 3), (10, 4), (30001, 30000), (100000, 30000), (7, 1), (5, 9)]
    for i, (n, m) in enumerate(cases):
        t[f"stride{i}.n_m"] = i32([n, m])
        t[f"stride{i}.out"] = i32(pp.stride_indices(n, m))
    return {k: (f32(v) if v.dtype != torch.int32 else v) for k, v in t.items()}


OPS_DESCR = {
    "kpconv.*": "KPConv inputs (q, s, nbr with shadow = len(s), feats, kernel_points, weight (K, a, b), bias, sigma) "
                "and out; row 3 has no neighbour, every 4th support row has a negative feature sum",
    "maxpool.*": "max over each nbr row of feats, shadow row = zeros included",
    "group_norm64.*, group_norm16.*": "GN over all rows, groups = min(32, C)",
    "layer_norm.*": "LN over the last dim, eps 1e-5",
    "attention.*": "per-head softmax(q k^T / sqrt(d_h) + bias) v, heads concatenated (no projections); logits "
                   "(H, Nq, Nk) before the softmax",
    "sinusoid.*": "s(t) with d = 32, interleaved sin/cos",
    "softplus.*": "softplus (beta 1, PyTorch threshold 20)",
    "gse.*": "GSE projection weights shared by gse8/gse3/gse1 (hidden_dim 32, sigma_d 0.4, sigma_a 15, angle_k 3)",
    "gse{8,3,1}.*": "node coordinates M, angle neighbours, exact E (N, N, 32); N = 3 uses k = 2, N = 1 no angle term",
    "stride{i}.*": "(n, m) -> kept indices of the max_points stride rule",
}


def readme(path, case, ops, model_meta, info, cfg, lrf=None):
    lines = [
        "# Parity fixtures (written by training/make_fixtures.py; do not edit by hand)",
        "",
        "Regenerate: `/root/.cache/igasa/venv/bin/python training/make_fixtures.py` (needs the C API library,",
        "see training/README.md). All float tensors are F32, index tensors I32 (safetensors dtypes), row-major.",
        "Expected outputs were computed by the PyTorch reference (training/igasa/model.py) in float32 on the CPU with",
        "the literal formulas: KPConv kernel distances from coordinate differences, the exact GSE (no tables) and the",
        "exact RPE (P_ij = p(E_ij) materialised). The table/folded fast paths agree with them to < 1e-4.",
        "",
        "## tiny_model.safetensors",
        f"A random-init igasa-v1 model in the spec weights format; config (`igasa.model_config`):",
        "```json",
        json.dumps(json.loads(C.to_json(cfg))),   # as stored: optional keys only when not at their default
        "```",
        "Every parameter was perturbed away from its structured init (norm weights != 1, biases != 0, gamma 0.35,",
        "theta in [0.3, 0.7], alpha_raw jittered), so a misnamed or transposed tensor changes the outputs.",
        f"max_points = {cfg['max_points']} is below the level-0 voxel counts of both clouds (src {info['n0_src']}, tgt "
        f"{info['n0_tgt']}), so the stride rule is exercised.",
        "",
        "## tiny_case.safetensors",
        "Run the engine on `input.src.raw` / `input.tgt.raw` with tiny_model and compare stage by stage. `{c}` is",
        "`src` or `tgt`. Pyramid indices must match exactly; features to ~1e-5 relative (backbone) / 1e-4 (after",
        "attention); `src.gse.E` is the exact embedding (a table-based engine should agree to ~1e-5).",
        f"Pyramid sizes: src {info['sizes_src']}, tgt {info['sizes_tgt']} (levels 0..3); pair overlap "
        f"{info['overlap']:.2f}.",
        "",
        "| name | dtype | shape | meaning |",
        "|---|---|---|---|",
    ]

    def meaning(name, table):
        for pat, txt in table.items():
            pat_parts = pat.split(".")
            parts = name.split(".")
            if len(pat_parts) != len(parts):
                continue
            if all(pp_ == p or (pp_.startswith("{") and pp_.endswith("}")) for pp_, p in zip(pat_parts, parts)):
                return txt
        return ""

    for k, v in case.items():
        lines.append(f"| `{k}` | {X._DT[v.dtype]} | {tuple(v.shape)} | {meaning(k, DESCR)} |")
    lines += ["", "## ops.safetensors", "Single operators; groups:", ""]
    for pat, txt in OPS_DESCR.items():
        lines.append(f"- `{pat}`: {txt}")
    lines += ["", "| name | dtype | shape |", "|---|---|---|"]
    for k, v in ops.items():
        lines.append(f"| `{k}` | {X._DT[v.dtype]} | {tuple(v.shape)} |")
    if lrf is not None:
        lcase, lmeta, linfo, lcfg = lrf
        lines += [
            "",
            "## tiny_lrf_model.safetensors, tiny_lrf_case.safetensors",
            "The same raw pair through a random-init, perturbed model with `kpconv_frame` = `\"lrf\"` (every KPConv",
            "works in local reference frames, MODEL_SPEC 2.5) and the overlap head (`{c}.overlap`: each minor node's",
            "probability of lying in the overlap); config:",
            "```json",
            json.dumps(json.loads(C.to_json(lcfg))),
            "```",
            "The case holds the frames of every conv/sub list (`{c}.conv_frames.{l}`, `{c}.sub_frames.{l}`, written",
            "by the C API, so the engine must reproduce them bit for bit) and every stage as in tiny_case, without",
            f"`src.gse.E` (the GSE does not depend on kpconv_frame). Pyramid sizes: src {linfo['sizes_src']}, tgt "
            f"{linfo['sizes_tgt']}. Model file crc32 {lmeta['igasa.data_crc32']}.",
            "",
            "| name | dtype | shape | meaning |",
            "|---|---|---|---|",
        ]
        for k, v in lcase.items():
            lines.append(f"| `{k}` | {X._DT[v.dtype]} | {tuple(v.shape)} | {meaning(k, DESCR)} |")
    lines += ["", f"Model file crc32 {model_meta['igasa.data_crc32']}; fixture format version {FIXTURE_VERSION}.", ""]
    with open(path, "w") as f:
        f.write("\n".join(lines))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=os.path.join(REPO, "test", "data", "parity"))
    ap.add_argument("--seed", type=int, default=2024)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    pp.set_num_threads(1)
    os.makedirs(a.out, exist_ok=True)

    # Probe the case first to choose a max_points that caps src's level 0 (exercises the stride rule).
    src_raw, _, _, _ = tiny_pair(a.seed)
    n0 = len(pp.voxel_downsample(src_raw, C.TINY["voxel_size"]))
    cfg = C.validate(dict(C.TINY, max_points=int(n0 * 0.9)))
    model = Mo.IGASA(cfg, seed=a.seed)
    perturb_(model, a.seed)
    mpath = os.path.join(a.out, "tiny_model.safetensors")
    meta = X.export_weights(mpath, model.state_dict(), cfg, dataset=f"none (random init, seed {a.seed}, perturbed)",
                            iterations=0, sha="fixture")
    model2, _ = X.model_from_weights(mpath)
    case, info = make_case(model2, cfg, a.seed)
    fmeta = {"igasa.fixture_version": FIXTURE_VERSION, "igasa.model_file": "tiny_model.safetensors",
             "igasa.model_crc32": meta["igasa.data_crc32"], "igasa.torch_version": torch.__version__,
             "igasa.capi_version": pp.version(), "igasa.model_config": C.to_json(cfg)}
    X.write_safetensors(os.path.join(a.out, "tiny_case.safetensors"), case, fmeta)
    ops = make_ops(a.seed + 1)
    X.write_safetensors(os.path.join(a.out, "ops.safetensors"), ops, {"igasa.fixture_version": FIXTURE_VERSION})

    # The lrf twin: same pair and max_points, another weight seed, KPConv in local reference frames.
    lcfg = C.validate(dict(cfg, kpconv_frame="lrf", overlap_head=True))
    lmodel = Mo.IGASA(lcfg, seed=a.seed + 7)
    perturb_(lmodel, a.seed + 7)
    lpath = os.path.join(a.out, "tiny_lrf_model.safetensors")
    lmeta = X.export_weights(lpath, lmodel.state_dict(), lcfg,
                             dataset=f"none (random init, seed {a.seed + 7}, perturbed)", iterations=0, sha="fixture")
    lmodel2, _ = X.model_from_weights(lpath)
    lcase, linfo = make_case(lmodel2, lcfg, a.seed, with_gse=False)
    lfmeta = dict(fmeta, **{"igasa.model_file": "tiny_lrf_model.safetensors",
                            "igasa.model_crc32": lmeta["igasa.data_crc32"], "igasa.model_config": C.to_json(lcfg)})
    X.write_safetensors(os.path.join(a.out, "tiny_lrf_case.safetensors"), lcase, lfmeta)
    readme(os.path.join(a.out, "README.md"), case, ops, meta, info, cfg, lrf=(lcase, lmeta, linfo, lcfg))
    total = 0
    for f in ("tiny_model.safetensors", "tiny_case.safetensors", "ops.safetensors", "tiny_lrf_model.safetensors",
              "tiny_lrf_case.safetensors"):
        sz = os.path.getsize(os.path.join(a.out, f))
        total += sz
        print(f"{f}: {sz / 1e6:.2f} MB")
    print(f"total {total / 1e6:.2f} MB; src sizes {info['sizes_src']}, tgt sizes {info['sizes_tgt']}")


if __name__ == "__main__":
    main()
