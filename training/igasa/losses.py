"""Training losses for pipeline v1 (no keypoint detector) and quick matching metrics.

Coarse (minor nodes, descriptors phi, ground truth = patch overlap O from data.node_overlap):
- "circle": overlap-aware circle loss on feature distances d = |phi_a - phi_b|: per anchor node
  softplus(LSE_pos(g a_p (d - m_p)) + LSE_neg(g a_n (m_n - d))) / g with a_p = relu(d - o_p) w, a_n = relu(o_n - d)
  (both detached), w = O^pos_weight_power; anchors from both clouds.
- "dual_softmax": -sum_pos w log(softmax_row(S / t) softmax_col(S / t)) / sum_pos w, S = phi_s phi_t^T.
Low-overlap options (both off by default; the shipped files were trained without them):
- "ds_unmatched_weight" w_u: nodes with no overlap at all (their O row / column is 0) add
  w_u * mean(-log(1 - max_j P_ij)) with P the dual-softmax probability, so a node outside the overlap learns a flat
  row: the C++ engine ranks coarse pairs by P (coarse_topk), and at low overlap most nodes are outside it.
- "lowov_power" p: the pair's coarse loss is scaled by clamp((lowov_ref / overlap)^p, 1, lowov_max), overlap =
  the share of source nodes with any patch overlap, so low-overlap pairs weigh more.
Positives: (a, b) with O_ab > pos_overlap that is the maximum of its row and of its column ("mutual", the
default) or every O_ab > pos_overlap ("all"); negatives: O_ab == 0 (pairs with a little overlap are ignored).
Fine (level-1 descriptors delta): InfoNCE inside the ground-truth window of every level-1 point with a GT match
(data.fine_candidates), both directions.
Half-turn negatives (optional, w_flip > 0): node pairs that overlap under a half-turn of the ground truth which
the geometry nearly fits (data.flip_negatives) compete with the positives for the dual-softmax mass
(flip_penalty): the wrong pose low-overlap rooms are registered at gets fewer votes. Off by default.
Pose (optional): soft fine correspondences inside the predicted coarse pairs -> weighted Kabsch (SVD) ->
rotation + translation error.
"""
from __future__ import annotations

import math
from typing import Dict, Optional

import numpy as np
import torch
import torch.nn.functional as F

from . import config as C
from . import data as D
from . import preprocess as pp

DEFAULT_LOSS = {
    "coarse": "dual_softmax",    # dual_softmax | circle | none (dual softmax trained best, see README)
    "positives": "mutual",       # mutual | all
    "pos_overlap": 0.1,
    "pos_weight_power": 0.5,     # circle: positive scale = O^p
    "circle_pos_margin": 0.1, "circle_neg_margin": 1.4,
    "circle_pos_optimal": 0.1, "circle_neg_optimal": 1.4,
    "circle_log_scale": 24.0,
    "ds_temperature": 0.1,       # dual softmax temperature on cosine similarities
    "fine_temperature": 0.1,
    "w_coarse": 1.0, "w_fine": 1.0, "w_pose": 0.0,
    "ds_unmatched_weight": 0.0,  # > 0: push the dual-softmax peak of nodes outside the overlap down
    "lowov_power": 0.0, "lowov_ref": 0.4, "lowov_max": 3.0,  # > 0: weight low-overlap pairs' coarse loss up
    "pose_temperature": 0.05, "pose_max_nodes": 128,
    "w_overlap": 1.0,            # overlap head (models with overlap_head only): class-balanced BCE per minor node
    "w_flip": 0.0,               # > 0: positives against the pairs a half-turn of the GT makes overlap (flip_penalty;
    "flip_min_fit": 0.5,         #   data.flip_negatives: turns fitting >= this share of the GT's overlap)
}


def coarse_labels(O: np.ndarray, thr: float, mode: str = "mutual"):
    """(pos mask, pos weight O, neg mask) as numpy bool/float arrays (N_s, N_t)."""
    pos = O > thr
    if mode == "mutual" and O.size:
        rmax = O.max(1, keepdims=True)
        cmax = O.max(0, keepdims=True)
        pos &= (O >= rmax) & (O >= cmax)
    neg = O <= 0
    return pos, O * pos, neg


def _circle_dir(dist, pos, w, neg, cfg):
    g = cfg["circle_log_scale"]
    rows = pos.any(1) & neg.any(1)
    if not bool(rows.any()):
        return dist.sum() * 0.0, 0
    d, p, n, ww = dist[rows], pos[rows], neg[rows], w[rows]
    ap = torch.relu(d - cfg["circle_pos_optimal"]).detach() * ww
    an = torch.relu(cfg["circle_neg_optimal"] - d).detach()
    lp = torch.where(p, g * ap * (d - cfg["circle_pos_margin"]), torch.full_like(d, -1e9))
    ln = torch.where(n, g * an * (cfg["circle_neg_margin"] - d), torch.full_like(d, -1e9))
    loss = F.softplus(torch.logsumexp(lp, 1) + torch.logsumexp(ln, 1)) / g
    return loss.mean(), int(rows.sum())


def coarse_circle(phi_s, phi_t, O, cfg):
    pos, w, neg = coarse_labels(O, cfg["pos_overlap"], cfg["positives"])
    dev = phi_s.device
    pos_t, neg_t = torch.from_numpy(pos).to(dev), torch.from_numpy(neg).to(dev)
    wt = torch.from_numpy(w.astype(np.float32)).to(dev).pow(cfg["pos_weight_power"])
    dist = torch.sqrt(torch.clamp(2.0 - 2.0 * phi_s @ phi_t.t(), min=1e-12))
    l1, n1 = _circle_dir(dist, pos_t, wt, neg_t, cfg)
    l2, n2 = _circle_dir(dist.t(), pos_t.t(), wt.t(), neg_t.t(), cfg)
    return 0.5 * (l1 + l2), {"coarse_pos": int(pos.sum()), "coarse_anchors": n1 + n2}


def dual_softmax_logp(S):
    """log(softmax_row(S) softmax_col(S)) of a scaled similarity matrix S: the probability the C++ engine ranks
    coarse pairs by (learned.coarse_topk)."""
    return torch.log_softmax(S, 1) + torch.log_softmax(S, 0)


def coarse_dual_softmax(phi_s, phi_t, O, cfg):
    pos, w, _ = coarse_labels(O, cfg["pos_overlap"], cfg["positives"])
    if not pos.any():
        return phi_s.sum() * 0.0, {"coarse_pos": 0, "coarse_anchors": 0}
    logp = dual_softmax_logp(phi_s @ phi_t.t() / cfg["ds_temperature"])
    ii, jj = np.nonzero(pos)
    dev = phi_s.device
    ww = torch.from_numpy(w[ii, jj].astype(np.float32)).to(dev)
    loss = -(ww * logp[torch.from_numpy(ii).to(dev), torch.from_numpy(jj).to(dev)]).sum() / ww.sum()
    info = {"coarse_pos": int(pos.sum()), "coarse_anchors": int(len(ii))}
    if cfg["ds_unmatched_weight"] > 0:
        lu = unmatched_penalty(logp, O)
        loss = loss + cfg["ds_unmatched_weight"] * lu
        info["loss_unmatched"] = float(lu.detach())
    return loss, info


def unmatched_penalty(logp, O):
    """mean over nodes without any patch overlap (rows and columns) of -log(1 - max P), P = exp(logp)."""
    dev = logp.device
    terms = []
    rows = torch.from_numpy(~(O > 0).any(1)).to(dev)
    cols = torch.from_numpy(~(O > 0).any(0)).to(dev)
    if bool(rows.any()):
        terms.append(logp[rows].max(1).values)
    if bool(cols.any()):
        terms.append(logp[:, cols].max(0).values)
    if not terms:
        return logp.sum() * 0.0
    pmax = torch.exp(torch.cat(terms)).clamp(max=1.0 - 1e-6)
    return -torch.log1p(-pmax).mean()


def flip_penalty(logp, neg: np.ndarray, pos: np.ndarray):
    """softplus(LSE_neg - LSE_pos) over the dual-softmax log-probabilities logp (dual_softmax_logp): -log of the
    share the ground-truth positives hold of the probability mass of positives and half-turn negatives together, so
    the gradient goes to the negatives that would enter the top-k, not to the many that are already far down.
    Returns (loss, that share of the negatives as a float log); 0 without both kinds."""
    if not neg.any() or not pos.any():
        return logp.sum() * 0.0, 0.0
    dev = logp.device
    lse_n = torch.logsumexp(logp[torch.from_numpy(neg).to(dev)], 0)
    lse_p = torch.logsumexp(logp[torch.from_numpy(pos).to(dev)], 0)
    loss = F.softplus(lse_n - lse_p)
    return loss, float(torch.sigmoid(lse_n - lse_p).detach())


def overlap_targets(O: np.ndarray, thr: float):
    """(src, tgt) node labels of the overlap head: a node is in the overlap when its patch-overlap row (column) of O
    sums to at least `thr` (about that share of its points lie near the other cloud under the ground truth)."""
    return O.sum(1) >= thr, O.sum(0) >= thr


def overlap_bce(logit, target: np.ndarray):
    """Class-balanced BCE: positives and negatives each weigh half (low-overlap pairs have few positives)."""
    y = torch.from_numpy(target.astype(np.float32)).to(logit.device)
    npos = float(target.sum())
    nneg = float(len(target) - npos)
    if npos == 0 or nneg == 0:
        return F.binary_cross_entropy_with_logits(logit, y)
    w = torch.where(y > 0.5, 0.5 / npos, 0.5 / nneg)
    return (w * F.binary_cross_entropy_with_logits(logit, y, reduction="none")).sum()


def pair_overlap(O: np.ndarray) -> float:
    """Share of source nodes whose patch overlaps any target patch."""
    return float((O > 0).any(1).mean()) if O.size else 0.0


def fine_infonce(delta_a, delta_b, fine, tau):
    anchors, cand, pos, valid = fine
    if len(anchors) == 0:
        return delta_a.sum() * 0.0
    dev = delta_a.device
    a = delta_a[torch.from_numpy(anchors).to(dev)]                  # (A, c)
    b = delta_b[torch.from_numpy(cand).to(dev)]                     # (A, k, c)
    logits = torch.einsum("ac,akc->ak", a, b) / tau
    pos_t, valid_t = torch.from_numpy(pos).to(dev), torch.from_numpy(valid).to(dev)
    neg_inf = torch.full_like(logits, -1e9)
    lse_all = torch.logsumexp(torch.where(valid_t, logits, neg_inf), 1)
    lse_pos = torch.logsumexp(torch.where(pos_t, logits, neg_inf), 1)
    return (lse_all - lse_pos).mean()


def weighted_kabsch(p, q, w, eps=1e-6):
    """R, t minimising sum w |R p + t - q|^2 (reflection fixed); differentiable through the SVD."""
    w = torch.clamp(w, min=0)
    ws = w.sum() + eps
    pc = (w[:, None] * p).sum(0) / ws
    qc = (w[:, None] * q).sum(0) / ws
    Hm = ((p - pc) * w[:, None]).t() @ (q - qc)
    U, S, Vh = torch.linalg.svd(Hm.double())
    V = Vh.t()
    dsign = torch.sign(torch.det(V @ U.t()))
    Dm = torch.diag(torch.stack([torch.ones_like(dsign), torch.ones_like(dsign), dsign]))
    R = (V @ Dm @ U.t()).float()
    t = qc - R @ pc
    return R, t


def patch_table(up_idx: np.ndarray, n_nodes: int):
    """(n_nodes, P) indices of the points whose node is each node (padded with -1)."""
    order = np.argsort(up_idx, kind="stable")
    counts = np.bincount(up_idx, minlength=n_nodes)
    P = max(1, int(counts.max()) if len(counts) else 1)
    table = -np.ones((n_nodes, P), dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    for node in np.nonzero(counts)[0]:
        table[node, :counts[node]] = order[starts[node]:starts[node] + counts[node]]
    return table


def pose_loss(out, sample, model_cfg, cfg):
    """Soft correspondences inside predicted coarse pairs -> weighted Kabsch -> |R^T R_gt - I|_F + |t - t_gt|."""
    m = model_cfg["minor_level"]
    phi_s, phi_t = out["src"]["phi"], out["tgt"]["phi"]
    ds, dt = out["src"]["delta"], out["tgt"]["delta"]
    S = phi_s @ phi_t.t()
    score, best = S.max(1)
    k = min(cfg["pose_max_nodes"], len(score))
    top = torch.topk(score.detach(), k).indices
    a_of = pp.compose_up(sample.src, 1, m)
    b_of = pp.compose_up(sample.tgt, 1, m)
    dev = phi_s.device
    tab_s = torch.from_numpy(patch_table(a_of, len(sample.src.points[m]))).to(dev)
    tab_t = torch.from_numpy(patch_table(b_of, len(sample.tgt.points[m]))).to(dev)
    ps = torch.from_numpy(sample.src.points[1]).to(dev)
    pt = torch.from_numpy(sample.tgt.points[1]).to(dev)
    src_idx = tab_s[top]                                    # (k, Ps)
    tgt_idx = tab_t[best[top]]                              # (k, Pt)
    ms, mt = src_idx >= 0, tgt_idx >= 0
    si, ti = src_idx.clamp(min=0), tgt_idx.clamp(min=0)
    logits = torch.einsum("kpc,kqc->kpq", ds[si], dt[ti]) / cfg["pose_temperature"]
    logits = logits.masked_fill(~mt[:, None, :], -1e9)
    prob = torch.softmax(logits, -1)
    q_hat = torch.einsum("kpq,kqc->kpc", prob, pt[ti])
    w = (prob.max(-1).values * score[top][:, None]).clamp(min=0) * ms
    R, t = weighted_kabsch(ps[si].reshape(-1, 3), q_hat.reshape(-1, 3), w.reshape(-1))
    Tg = torch.from_numpy(sample.T.astype(np.float32)).to(dev)
    err_r = torch.linalg.matrix_norm(R.t() @ Tg[:3, :3] - torch.eye(3, device=dev))
    err_t = torch.linalg.vector_norm(t - Tg[:3, 3])
    return torch.clamp(err_r, max=1.0) + torch.clamp(err_t, max=2.0)


def compute(out, sample, model_cfg, cfg=None):
    """Total loss and a dict of float logs."""
    cfg = dict(DEFAULT_LOSS, **(cfg or {}))
    phi_s, phi_t = out["src"]["phi"], out["tgt"]["phi"]
    logs: Dict[str, float] = {}
    total = phi_s.sum() * 0.0
    if cfg["coarse"] != "none" and cfg["w_coarse"] > 0:
        fn = coarse_circle if cfg["coarse"] == "circle" else coarse_dual_softmax
        lc, info = fn(phi_s, phi_t, sample.overlap, cfg)
        if cfg["lowov_power"] > 0:
            ov = max(pair_overlap(sample.overlap), 1e-3)
            lc = lc * min(max((cfg["lowov_ref"] / ov) ** cfg["lowov_power"], 1.0), cfg["lowov_max"])
        total = total + cfg["w_coarse"] * lc
        logs["loss_coarse"] = float(lc.detach())
        logs.update(info)
    if cfg["w_fine"] > 0:
        lf = 0.5 * (fine_infonce(out["src"]["delta"], out["tgt"]["delta"], sample.fine_st, cfg["fine_temperature"]) +
                    fine_infonce(out["tgt"]["delta"], out["src"]["delta"], sample.fine_ts, cfg["fine_temperature"]))
        total = total + cfg["w_fine"] * lf
        logs["loss_fine"] = float(lf.detach())
    if cfg["w_pose"] > 0:
        lp = pose_loss(out, sample, model_cfg, cfg)
        total = total + cfg["w_pose"] * lp
        logs["loss_pose"] = float(lp.detach())
    if cfg["w_overlap"] > 0 and "overlap_logit" in out["src"]:
        ys, yt = overlap_targets(sample.overlap, cfg["pos_overlap"])
        lo = 0.5 * (overlap_bce(out["src"]["overlap_logit"], ys) + overlap_bce(out["tgt"]["overlap_logit"], yt))
        total = total + cfg["w_overlap"] * lo
        logs["loss_overlap"] = float(lo.detach())
    if cfg["w_flip"] > 0:
        neg = D.flip_negatives(sample, model_cfg, cfg["pos_overlap"], cfg["flip_min_fit"])
        pos, _, _ = coarse_labels(sample.overlap, cfg["pos_overlap"], cfg["positives"])
        lfl, pm = flip_penalty(dual_softmax_logp(phi_s @ phi_t.t() / cfg["ds_temperature"]), neg, pos)
        total = total + cfg["w_flip"] * lfl
        logs["loss_flip"] = float(lfl.detach())
        logs["flip_pairs"] = float(neg.sum())
        logs["flip_share"] = pm
    logs["loss"] = float(total.detach())
    return total, logs


# ---------------------------------------------------------------------------------------------------------------
# Metrics


@torch.no_grad()
def metrics(out, sample, model_cfg) -> Dict[str, float]:
    """Quick matching quality on one pair (all ground truth from sample.T):
    - coarse_ir: inlier ratio of the v1 coarse candidates (row argmax U column argmax of phi_s phi_t^T), inlier =
      |T m_a - m_b| < 1.5 v_minor; coarse_ir_ov: inlier = GT patch overlap > 0.
    - coarse_ir_top: the same inlier test on the 128 pairs of highest dual-softmax probability (coarse_topk).
    - coarse_flip_share: the share of the dual-softmax mass of positives and half-turn negatives
      (data.flip_negatives) that the negatives hold (flip_penalty; 0 when no half-turn fits).
    - fine_ir: inlier ratio (< 2 v0) of the mutual-NN delta matches inside those candidate node pairs (spec 7.3).
    - fine_hits / fine_flip: those matches that are true / that back the ground truth's best-fitting half-turn
      instead (data.sample_half_turns; 0 when no turn fits).
    - dense_ir: inlier ratio (< 2 v0) of global mutual-NN delta matches between all level-1 points."""
    m = model_cfg["minor_level"]
    v0 = model_cfg["voxel_size"]
    T = sample.T
    Ms, Mt = sample.src.points[m], sample.tgt.points[m]
    phi_s, phi_t = out["src"]["phi"].cpu(), out["tgt"]["phi"].cpu()
    S = (phi_s @ phi_t.t()).numpy()
    row = S.argmax(1)
    col = S.argmax(0)
    pairs = set(zip(range(len(row)), row.tolist())) | set(zip(col.tolist(), range(len(col))))
    pairs = np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2)
    Ms_t = (Ms.astype(np.float64) @ T[:3, :3].T + T[:3, 3])
    dist = np.linalg.norm(Ms_t[pairs[:, 0]] - Mt[pairs[:, 1]], axis=1)
    res = {"coarse_ir": float(np.mean(dist < 1.5 * C.voxel(model_cfg, m))),
           "coarse_ir_ov": float(np.mean(sample.overlap[pairs[:, 0], pairs[:, 1]] > 0)),
           "coarse_n": float(len(pairs))}
    # the 128 pairs of highest dual-softmax probability (the engine's learned.coarse_topk ranking, temperature 0.1)
    lp2 = dual_softmax_logp(torch.from_numpy(S).double() / 0.1)
    lp = lp2.flatten()
    top = torch.topk(lp, min(128, lp.numel())).indices.numpy()
    ti, tj = top // S.shape[1], top % S.shape[1]
    dist_top = np.linalg.norm(Ms_t[ti] - Mt[tj], axis=1)
    res["coarse_ir_top"] = float(np.mean(dist_top < 1.5 * C.voxel(model_cfg, m)))
    # the share of the dual-softmax mass that the ground truth's fitting half-turns take from its positives
    flip_neg = D.flip_negatives(sample, model_cfg, DEFAULT_LOSS["pos_overlap"], DEFAULT_LOSS["flip_min_fit"])
    pos, _, _ = coarse_labels(sample.overlap, DEFAULT_LOSS["pos_overlap"], DEFAULT_LOSS["positives"])
    res["coarse_flip_share"] = flip_penalty(lp2, flip_neg, pos)[1]
    # fine matches inside candidate pairs
    ds, dt = out["src"]["delta"].cpu().numpy(), out["tgt"]["delta"].cpu().numpy()
    ps, pt = sample.src.points[1], sample.tgt.points[1]
    a_of = pp.compose_up(sample.src, 1, m)
    b_of = pp.compose_up(sample.tgt, 1, m)
    tab_s = patch_table(a_of, len(Ms))
    tab_t = patch_table(b_of, len(Mt))
    src_m, tgt_m, pair_of = [], [], []
    for k, (a, b) in enumerate(pairs):
        ia = tab_s[a][tab_s[a] >= 0]
        ib = tab_t[b][tab_t[b] >= 0]
        if len(ia) == 0 or len(ib) == 0:
            continue
        sim = ds[ia] @ dt[ib].T
        r = sim.argmax(1)
        c = sim.argmax(0)
        mutual = c[r] == np.arange(len(ia))
        src_m.append(ia[mutual])
        tgt_m.append(ib[r[mutual]])
        pair_of.append(np.full(int(mutual.sum()), k))
    thr = 2 * v0
    e = np.zeros(0)
    if src_m:
        si, ti = np.concatenate(src_m), np.concatenate(tgt_m)

        def match_error(Tx):  # |Tx p - q| of every fine match (m)
            return np.linalg.norm(ps[si].astype(np.float64) @ Tx[:3, :3].T + Tx[:3, 3] - pt[ti], axis=1)

        e = match_error(T)
    res["fine_ir"] = float(np.mean(e < thr)) if len(e) else 0.0
    res["fine_n"] = float(len(e))
    # the votes of the ground truth's best-fitting half-turn (data.sample_half_turns): how many of those matches back
    # the wrong pose a low-overlap pair is most often registered at, against fine_hits for the truth
    res["fine_hits"] = float((e < thr).sum())
    res["fine_flip"] = 0.0
    if len(e):
        for Tk in D.sample_half_turns(sample, model_cfg, DEFAULT_LOSS["flip_min_fit"]):
            res["fine_flip"] = max(res["fine_flip"], float(((match_error(Tk) < thr) & (e >= thr)).sum()))
    if "overlap_logit" in out["src"]:
        # the overlap head: its accuracy on the nodes, and the candidates it keeps (both nodes predicted in)
        os_ = torch.sigmoid(out["src"]["overlap_logit"]).cpu().numpy()
        ot_ = torch.sigmoid(out["tgt"]["overlap_logit"]).cpu().numpy()
        ys, yt = overlap_targets(sample.overlap, DEFAULT_LOSS["pos_overlap"])
        pred, lab = np.concatenate([os_, ot_]) >= 0.5, np.concatenate([ys, yt])
        res["ov_acc"] = float(np.mean(pred == lab))
        res["ov_recall"] = float(pred[lab].mean()) if lab.any() else 0.0
        res["ov_precision"] = float(lab[pred].mean()) if pred.any() else 0.0
        keep = (os_[pairs[:, 0]] >= 0.5) & (ot_[pairs[:, 1]] >= 0.5)
        res["coarse_ir_ovf"] = float(np.mean(dist[keep] < 1.5 * C.voxel(model_cfg, m))) if keep.any() else 0.0
        if len(e):
            kf = keep[np.concatenate(pair_of)]
            res["fine_ir_ovf"] = float(np.mean(e[kf] < thr)) if kf.any() else 0.0
            res["fine_n_ovf"] = float(kf.sum())
            res["fine_true"] = float((e < thr).sum())
            res["fine_true_ovf"] = float((e[kf] < thr).sum())
    sim = torch.from_numpy(ds) @ torch.from_numpy(dt).t()
    r = sim.argmax(1).numpy()
    c = sim.argmax(0).numpy()
    mutual = np.nonzero(c[r] == np.arange(len(r)))[0]
    e = np.linalg.norm(ps[mutual].astype(np.float64) @ T[:3, :3].T + T[:3, 3] - pt[r[mutual]], axis=1)
    res["dense_ir"] = float(np.mean(e < thr)) if len(e) else 0.0
    res["dense_n"] = float(len(e))
    return res
