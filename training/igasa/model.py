"""The igasa-v1 network, exactly as training/MODEL_SPEC.md defines it (sections 3-6).

Every size comes from the configuration dict (igasa/config.py). The state_dict keys are the tensor names of the
weights file (spec section 8). Two evaluation modes exist for the interaction blocks, selected per forward call:
- gse_mode="exact": the geometric structure embedding computed literally (Linear of the sinusoids at every
  (i, j[, m])); gse_mode="lut" (training default): the two 1-D functions Linear(s(x)) tabulated on a fine grid and
  linearly interpolated (ARCHITECTURE 12.3; interpolation error ~1e-6, the table itself is differentiable).
- rpe_mode="exact": P_ij = p(E_ij) materialised; rpe_mode="folded" (default): q.(W_p E + b_p) = (W_p^T q).E + q.b_p,
  which is exact algebra.
Parity fixtures are computed with gse_mode="exact", rpe_mode="exact".
"""
from __future__ import annotations

import math
from typing import Dict, List, Optional

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from . import config as C
from . import ext
from .geometry import uniform_so3

SHADOW_POS = 1e6
LRELU = 0.1
EPS = 1e-5
# PRECISE = True computes KPConv kernel distances literally (|y - X_k| from differences); the parity fixtures use
# it. The default expands the square (a matmul), equal up to float rounding.
PRECISE = False


class precise_mode:
    """Context manager: literal formulas everywhere (used for parity fixtures)."""

    def __enter__(self):
        global PRECISE
        self._old, PRECISE = PRECISE, True

    def __exit__(self, *a):
        global PRECISE
        PRECISE = self._old


# ---------------------------------------------------------------------------------------------------------------
# Basic layers
class GroupNorm(nn.Module):
    """GN with g = min(32, C) groups over all N points of one cloud; x is (N, C)."""

    def __init__(self, channels: int):
        super().__init__()
        self.channels = channels
        self.groups = min(32, channels)
        assert channels % self.groups == 0
        self.weight = nn.Parameter(torch.ones(channels))
        self.bias = nn.Parameter(torch.zeros(channels))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.group_norm(x.t().unsqueeze(0), self.groups, self.weight, self.bias, EPS)
        return y.squeeze(0).t()


class Unary(nn.Module):
    """Linear -> GN [-> LeakyReLU(0.1)]; tensors `linear.{weight,bias}`, `norm.{weight,bias}`."""

    def __init__(self, cin: int, cout: int, act: bool = True):
        super().__init__()
        self.linear = nn.Linear(cin, cout)
        self.norm = GroupNorm(cout)
        self.act = act

    def forward(self, x):
        x = self.norm(self.linear(x))
        return F.leaky_relu(x, LRELU) if self.act else x


def kernel_point_disposition(k: int) -> np.ndarray:
    """Unit kernel disposition: the centre plus k-1 directions at radius 0.66 (15 points: the 6 axis and 8
    diagonal directions; otherwise a Fibonacci sphere)."""
    if k == 1:
        return np.zeros((1, 3))
    if k == 15:
        dirs = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
        dirs += [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
        dirs = np.asarray(dirs, dtype=np.float64)
    else:
        n = k - 1
        i = np.arange(n) + 0.5
        z = 1 - 2 * i / n
        phi = i * math.pi * (3 - math.sqrt(5))
        rr = np.sqrt(1 - z * z)
        dirs = np.stack([rr * np.cos(phi), rr * np.sin(phi), z], 1)
    dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    return np.concatenate([np.zeros((1, 3)), 0.66 * dirs], 0)


class KPConv(nn.Module):
    """KPConv(a -> b; r, s) of spec section 3. `weight` (K, a, b), `bias` (b), `kernel_points` (K, 3) in metres
    (frozen buffer, drawn at construction: the disposition scaled by r, randomly rotated, N(0, 0.01^2) r noise)."""

    def __init__(self, cin: int, cout: int, k: int, radius: float, sigma: float, rng: np.random.Generator):
        super().__init__()
        self.cin, self.cout, self.k = cin, cout, k
        self.radius, self.sigma = float(radius), float(sigma)
        kp = kernel_point_disposition(k) @ uniform_so3(rng).T
        kp = (kp + rng.normal(scale=0.01, size=kp.shape)) * radius
        self.register_buffer("kernel_points", torch.tensor(kp, dtype=torch.float32))
        bound = 1.0 / math.sqrt(cin)
        self.weight = nn.Parameter(torch.empty(k, cin, cout).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.zeros(cout))

    def forward(self, q_pts, s_pts, nbr, feats, frames=None):
        return kpconv(q_pts, s_pts, nbr, feats, self.kernel_points, self.weight, self.bias, self.sigma, frames)


def kpconv(q_pts, s_pts, nbr, feats, kernel_points, weight, bias, sigma, frames=None):
    """Functional KPConv (spec section 3): shadow slots (index = len(s_pts)) sit at 1e6 with zero features;
    o_i = (sum_k A_ik W_k) / max(1, n_i) + bias, n_i = #slots whose gathered feature row sums to > 0.
    frames (N, 3, 3) (kpconv_frame lrf, spec 2.5: rows e1, e2, e3 = R_i^T): y = R_i^T (p_j - q_i)."""
    n, h = nbr.shape
    k, a, b = weight.shape
    s_pad = torch.cat([s_pts, s_pts.new_full((1, 3), SHADOW_POS)], 0)
    f_pad = torch.cat([feats, feats.new_zeros((1, feats.shape[1]))], 0)
    y = s_pad[nbr] - q_pts[:, None, :]                                          # (N, H, 3)
    if frames is not None:   # y_b = e_b . (p_j - q_i); shadow slots stay ~1e6 away (no influence)
        y = torch.bmm(y, frames.transpose(1, 2))
    if PRECISE:
        dist = torch.linalg.vector_norm(y[:, :, None, :] - kernel_points[None, None], dim=-1)  # (N, H, K)
    else:  # |y - X|^2 = |y|^2 - 2 y.X + |X|^2 (faster; differs from the direct form by float rounding only)
        d2 = (y * y).sum(-1, keepdim=True) - 2.0 * (y @ kernel_points.t()) + (kernel_points ** 2).sum(-1)
        dist = torch.sqrt(torch.clamp(d2, min=0.0))
    infl = torch.clamp(1.0 - dist / sigma, min=0.0)
    nf = f_pad[nbr]                                                             # (N, H, a)
    agg = torch.bmm(infl.transpose(1, 2), nf)                                   # (N, K, a)
    out = agg.reshape(n, k * a) @ weight.reshape(k * a, b)
    cnt = (nf.sum(-1) > 0).sum(-1).clamp(min=1).to(out.dtype)
    return out / cnt[:, None] + bias


def maxpool_rows(feats, nbr):
    """Max over each row's slots of `feats`, the shadow row (zeros) included."""
    f_pad = torch.cat([feats, feats.new_zeros((1, feats.shape[1]))], 0)
    return f_pad[nbr].max(dim=1).values


class ConvBlock(nn.Module):
    def __init__(self, cin, cout, k, radius, sigma, rng):
        super().__init__()
        self.kpconv = KPConv(cin, cout, k, radius, sigma, rng)
        self.norm = GroupNorm(cout)

    def forward(self, feats, q_pts, s_pts, nbr, frames=None):
        return F.leaky_relu(self.norm(self.kpconv(q_pts, s_pts, nbr, feats, frames)), LRELU)


class ResBlock(nn.Module):
    def __init__(self, cin, cout, k, radius, sigma, rng, strided=False):
        super().__init__()
        mid = cout // 4
        self.strided = strided
        self.unary1 = Unary(cin, mid) if cin != mid else None
        self.kpconv = KPConv(mid, mid, k, radius, sigma, rng)
        self.norm = GroupNorm(mid)
        self.unary2 = Unary(mid, cout, act=False)
        self.shortcut = Unary(cin, cout, act=False) if cin != cout else None

    def forward(self, feats, q_pts, s_pts, nbr, frames=None):
        x = self.unary1(feats) if self.unary1 is not None else feats
        x = F.leaky_relu(self.norm(self.kpconv(q_pts, s_pts, nbr, x, frames)), LRELU)
        x = self.unary2(x)
        s = maxpool_rows(feats, nbr) if self.strided else feats
        if self.shortcut is not None:
            s = self.shortcut(s)
        return F.leaky_relu(x + s, LRELU)


class Backbone(nn.Module):
    """HPA KPConv encoder/decoder (spec section 3)."""

    def __init__(self, cfg, rng):
        super().__init__()
        self.cfg = cfg
        L, K = cfg["num_levels"], cfg["kernel_size"]
        W = C.widths(cfg)
        c = cfg["init_dim"]
        self.add_module("enc0_0", ConvBlock(cfg["input_dim"], c, K, C.radius(cfg, 0), C.sigma(cfg, 0), rng))
        self.add_module("enc0_1", ResBlock(c, W[0], K, C.radius(cfg, 0), C.sigma(cfg, 0), rng))
        for l in range(1, L):
            self.add_module(f"enc{l}_0", ResBlock(W[l - 1], W[l - 1], K, C.radius(cfg, l - 1), C.sigma(cfg, l - 1),
                                                  rng, strided=True))
            self.add_module(f"enc{l}_1", ResBlock(W[l - 1], W[l], K, C.radius(cfg, l), C.sigma(cfg, l), rng))
            self.add_module(f"enc{l}_2", ResBlock(W[l], W[l], K, C.radius(cfg, l), C.sigma(cfg, l), rng))
        for l in range(L - 2, 0, -1):
            self.add_module(f"dec{l}", Unary(W[l + 1] + W[l], W[l]))

    def forward(self, pyr, record: Optional[Dict] = None, prefix: str = ""):
        cfg = self.cfg
        L = cfg["num_levels"]
        pts, conv, sub, up = pyr["points"], pyr["conv"], pyr["sub"], pyr["up"]
        if cfg["kpconv_frame"] == "lrf":   # spec 2.5: the frames come from the C API (never recomputed here)
            if pyr.get("conv_frames") is None or pyr.get("sub_frames") is None:
                raise ValueError("kpconv_frame 'lrf' needs the pyramid's local frames (preprocess.build_pyramid "
                                 "with this config, or preprocess.add_local_frames)")
            cf, sf = pyr["conv_frames"], pyr["sub_frames"]
        else:
            cf = sf = [None] * L
        x = pts[0].new_ones((pts[0].shape[0], cfg["input_dim"]))
        x = getattr(self, "enc0_0")(x, pts[0], pts[0], conv[0], cf[0])
        x = getattr(self, "enc0_1")(x, pts[0], pts[0], conv[0], cf[0])
        E = [x]
        for l in range(1, L):
            x = getattr(self, f"enc{l}_0")(x, pts[l], pts[l - 1], sub[l - 1], sf[l - 1])
            x = getattr(self, f"enc{l}_1")(x, pts[l], pts[l], conv[l], cf[l])
            x = getattr(self, f"enc{l}_2")(x, pts[l], pts[l], conv[l], cf[l])
            E.append(x)
        D = {L - 1: E[L - 1]}
        for l in range(L - 2, 0, -1):
            D[l] = getattr(self, f"dec{l}")(torch.cat([D[l + 1][up[l]], E[l]], 1))
        m = cfg["minor_level"]
        f_skip = maxpool_rows(E[m - 1], sub[m - 1])
        if record is not None:
            for l in range(L):
                record[f"{prefix}E.{l}"] = E[l]
            for l in range(1, L - 1):
                record[f"{prefix}D.{l}"] = D[l]
            record[f"{prefix}F_skip"] = f_skip
        return {"E": E, "D": D, "primary": E[L - 1], "minor": D[m], "fine": D[1], "skip": f_skip}


# ---------------------------------------------------------------------------------------------------------------
# Attention pieces
def split_heads(x, h):
    n, d = x.shape
    return x.view(n, h, d // h).transpose(0, 1)          # (H, N, d_h)


def merge_heads(x):
    h, n, dh = x.shape
    return x.transpose(0, 1).reshape(n, h * dh)


def attention(qh, kh, vh, bias=None):
    """Softmax(q k^T / sqrt(d_h) + bias) v per head; q/k/v (H, N, d_h), bias broadcastable to (H, Nq, Nk)."""
    logits = qh @ kh.transpose(1, 2) / math.sqrt(qh.shape[-1])
    if bias is not None:
        logits = logits + bias
    return torch.softmax(logits, dim=-1) @ vh, logits


def sq_dist(a, b):
    """Squared distances from coordinate differences, (Na, Nb)."""
    return ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)


class FFN(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.fc1 = nn.Linear(d, 2 * d)
        self.fc2 = nn.Linear(2 * d, d)
        self.norm = nn.LayerNorm(d, eps=EPS)

    def forward(self, x):
        return self.norm(x + self.fc2(F.relu(self.fc1(x))))


class QKVO(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.q = nn.Linear(d, d)
        self.k = nn.Linear(d, d)
        self.v = nn.Linear(d, d)
        self.o = nn.Linear(d, d)
        self.norm = nn.LayerNorm(d, eps=EPS)


class GFM(nn.Module):
    def __init__(self, d, cskip):
        super().__init__()
        self.norm_a = nn.LayerNorm(d, eps=EPS)
        self.norm_b = nn.LayerNorm(d, eps=EPS)
        self.skip_proj = nn.Linear(cskip, d)
        self.branch_a = nn.Linear(d, d)
        self.branch_b = nn.Linear(d, d)
        self.adjust = nn.Linear(d, d)
        self.gamma = nn.Parameter(torch.full((1,), 0.1))

    def forward(self, x1, f_skip):
        ua = self.branch_a(self.norm_a(x1))
        ub = self.branch_b(self.norm_b(self.skip_proj(f_skip)))
        ft = ua + ub
        g = torch.sigmoid(ft + self.adjust(ft))
        phi = g * ua + (1 - g) * ub
        return x1 + self.gamma * phi


class SAIGA(QKVO):
    def __init__(self, d, h, alpha_init):
        super().__init__(d)
        self.alpha_raw = nn.Parameter(torch.full((h,), C.softplus_inverse(alpha_init)))
        self.theta = nn.Parameter(torch.full((h,), 0.5))


class HCLA(nn.Module):
    """Spec section 4: SGIRA -> GFM -> SAIGA -> FFN, once per cloud."""

    def __init__(self, cfg):
        super().__init__()
        W = C.widths(cfg)
        d, m, L = cfg["hidden_dim"], cfg["minor_level"], cfg["num_levels"]
        self.h = cfg["num_heads"]
        self.sgira_sigma = cfg["sgira_sigma"]
        self.in_proj_minor = nn.Linear(W[m], d)
        self.in_proj_primary = nn.Linear(W[L - 1], d)
        self.sgira = QKVO(d)
        self.gfm = GFM(d, W[m - 1])
        self.saiga = SAIGA(d, self.h, cfg["saiga_alpha_init"])
        self.ffn = FFN(d)

    def forward(self, f_minor, f_primary, f_skip, M, P, u, record=None, prefix=""):
        H = self.h
        X = self.in_proj_minor(f_minor)
        Y = self.in_proj_primary(f_primary)
        s = self.sgira
        qh, kh, vh = split_heads(s.q(X), H), split_heads(s.k(Y), H), split_heads(s.v(Y), H)
        bias = -sq_dist(M, P) / (self.sgira_sigma ** 2)
        att, lam = attention(qh, kh, vh, bias[None])
        X1 = s.norm(X + s.o(merge_heads(att)))
        X2 = self.gfm(X1, f_skip)
        a = self.saiga
        qh, kh, vh = split_heads(a.q(X2), H), split_heads(a.k(X2), H), split_heads(a.v(X2), H)
        alpha = F.softplus(a.alpha_raw)
        bias2 = -alpha[:, None, None] * sq_dist(M, M)[None] + a.theta[:, None, None] * lam[:, :, u]
        att2, _ = attention(qh, kh, vh, bias2)
        X3 = a.norm(X2 + a.o(merge_heads(att2)))
        X4 = self.ffn(X3)
        if record is not None:
            record[f"{prefix}hcla.X"] = X
            record[f"{prefix}hcla.Y"] = Y
            record[f"{prefix}hcla.X1"] = X1
            record[f"{prefix}hcla.X2"] = X2
            record[f"{prefix}hcla.X3"] = X3
            record[f"{prefix}hcla.X4"] = X4
        return X4


def sinusoid(t, d):
    """[sin(w_0 t), cos(w_0 t), sin(w_1 t), ...], w_m = 10000^(-2m/d); t (...), returns (..., d)."""
    m = torch.arange(d // 2, dtype=torch.float32, device=t.device)
    w = torch.pow(torch.tensor(10000.0, device=t.device), -2.0 * m / d)
    arg = t[..., None] * w
    return torch.stack([torch.sin(arg), torch.cos(arg)], -1).reshape(*t.shape, d)


class GSE(nn.Module):
    """Geometric structure embedding (spec section 5), shared by all blocks; tensors `gse.proj_{d,a}`.
    forward returns an Embedding: E transposed, (N, d, N) with [i, :, j] = E_ij (the folded RPE's layout)."""

    LUT_ANGLE_NODES = 1024   # over [0, 180 / sigma_a]
    LUT_DIST_STEP = 0.016    # in units of sigma_d (interpolation error ~1e-4 of the embedding at init)

    def __init__(self, cfg):
        super().__init__()
        self.d = cfg["hidden_dim"]
        self.sigma_d, self.sigma_a = cfg["sigma_d"], cfg["sigma_a"]
        self.proj_d = nn.Linear(self.d, self.d)
        self.proj_a = nn.Linear(self.d, self.d)

    def geometry(self, M, knn):
        """rho (N, N) and alpha (N, N, k) in embedding units (alpha None when there are no angle neighbours)."""
        diff = M[None, :, :] - M[:, None, :]                        # a_ij = M_j - M_i
        rho = torch.linalg.vector_norm(diff, dim=-1) / self.sigma_d
        if knn.shape[1] == 0:
            return rho, None
        r = M[knn] - M[:, None, :]                                  # r_im = M_{n_m(i)} - M_i, (N, k, 3)
        n, k = M.shape[0], r.shape[1]
        cross = torch.linalg.vector_norm(torch.cross(r[:, None, :, :].expand(n, n, k, 3),
                                                     diff[:, :, None, :].expand(n, n, k, 3), dim=-1), dim=-1)
        dot = torch.einsum("imc,ijc->ijm", r, diff)
        alpha = torch.atan2(cross, dot) * (180.0 / (math.pi * self.sigma_a))
        return rho, alpha

    def forward(self, M, knn, mode="lut"):
        with torch.no_grad():
            rho, alpha = self.geometry(M, knn)
        if mode == "exact":
            E = self.proj_d(sinusoid(rho, self.d))
            if alpha is not None:
                E = E + self.proj_a(sinusoid(alpha, self.d)).max(dim=2).values
            return Embedding(E.transpose(1, 2))
        # Tabulated: E_ij = T_d(rho_ij) + max_m T_a(alpha_ijm), linear interpolation between grid nodes.
        step_d = self.LUT_DIST_STEP
        nd = int(math.ceil(float(rho.max()) / step_d)) + 2
        table_d = self.proj_d(sinusoid(torch.arange(nd, dtype=torch.float32, device=rho.device) * step_d, self.d))
        pos_d = rho / step_d
        if alpha is None:
            table_a = table_d.new_zeros((2, self.d))
            pos_a = rho.new_zeros(rho.shape + (0,))
        else:
            step_a = (180.0 / self.sigma_a) / (self.LUT_ANGLE_NODES - 1)
            table_a = self.proj_a(sinusoid(torch.arange(self.LUT_ANGLE_NODES + 1, dtype=torch.float32,
                                                        device=rho.device) * step_a, self.d))
            pos_a = alpha / step_a
        stash: List = []
        Et, token = _GseLut.apply(table_d, pos_d, table_a, pos_a, stash)
        return Embedding(Et, token, stash)


class Embedding:
    """The GSE of one cloud: Et (N, d, N) with Et[i, :, j] = E_ij. In LUT mode Et carries no autograd history;
    its gradient reaches the tables through `token` (see _PosLogits)."""

    def __init__(self, Et, token=None, stash=None):
        self.Et, self.token, self.stash = Et, token, stash

    def nnd(self):
        return self.Et.transpose(1, 2)


def _lut_nodes(pos, n):
    i0 = torch.clamp(pos.floor().long(), 0, n - 2)
    return i0, (pos - i0.to(pos.dtype))


class _GseLut(torch.autograd.Function):
    """Et[i, :, j] = lerp(T_d, pos_d[i, j]) + max_m lerp(T_a, pos_a[i, j, m]) (channel-wise max).

    Et is returned without autograd history: its only consumers are _PosLogits, which stash (qt, dL/dlogits)
    and return a zero gradient for `token`. Autograd runs this backward after all of them, and it forms
    dL/dE_ij = sum_(b,h) qt_b[i, h] dL/dlogit_b[i, h, j] in row chunks and scatters it into the two tables, so the
    (N, N, d) gradient is never materialised. Native kernel (igasa/csrc/gse_lut.c) or PyTorch fallback."""

    CHUNK = 32

    @staticmethod
    def forward(ctx, table_d, pos_d, table_a, pos_a, stash):
        N1, N2 = pos_d.shape
        d, k = table_d.shape[1], pos_a.shape[2]
        td, ta = table_d.detach().float().contiguous(), table_a.detach().float().contiguous()
        pd, pa = pos_d.float().contiguous(), pos_a.float().contiguous()
        lib = ext.gse_lib()
        ctx.native = lib is not None and k < 256 and td.device.type == "cpu"  # the C kernel reads host memory
        ctx.shapes = (tuple(td.shape), tuple(ta.shape), k)
        ctx.stash = stash
        out = torch.empty((N1, d, N2), dtype=torch.float32, device=td.device)
        if ctx.native:
            arg = torch.empty((N1, N2, d) if k > 1 else (0,), dtype=torch.uint8)
            rc = lib.gse_lut_forward(td.data_ptr(), td.shape[0], ta.data_ptr(), ta.shape[0], d, pd.data_ptr(),
                                     pa.data_ptr() if k > 0 else None, N1, N2, k, out.data_ptr(),
                                     arg.data_ptr() if k > 1 else None)
            if rc != 0:
                raise MemoryError("gse_lut_forward")
        else:
            arg = torch.empty((N1, N2, d) if k > 1 else (0,), dtype=torch.long, device=td.device)
            i0d, wd = _lut_nodes(pd, td.shape[0])
            i0a, wa = _lut_nodes(pa, ta.shape[0])
            for r0 in range(0, N1, _GseLut.CHUNK):
                r1 = min(N1, r0 + _GseLut.CHUNK)
                e = torch.lerp(td[i0d[r0:r1]], td[i0d[r0:r1] + 1], wd[r0:r1, :, None])
                if k > 0:
                    ia = i0a[r0:r1]
                    va = torch.lerp(ta[ia], ta[ia + 1], wa[r0:r1, :, :, None])     # (c, N2, k, d)
                    if k > 1:
                        mx, am = va.max(dim=2)
                        arg[r0:r1] = am
                    else:
                        mx = va[:, :, 0]
                    e = e + mx
                out[r0:r1] = e.transpose(1, 2)
        ctx.save_for_backward(pd, pa, arg)
        ctx.mark_non_differentiable(out)
        ctx.set_materialize_grads(False)
        return out, table_d.new_zeros(1)

    @staticmethod
    def backward(ctx, _g_out, _g_token):
        pd, pa, arg = ctx.saved_tensors
        (nd, d), (na, _), k = ctx.shapes
        gd = torch.zeros((nd, d), dtype=torch.float32, device=pd.device)
        ga = torch.zeros((na, d), dtype=torch.float32, device=pd.device)
        if not ctx.stash:
            return gd, None, ga, None, None
        qts = torch.stack([q for q, _ in ctx.stash], 0)           # (B, N, H, d)
        gls = torch.stack([g for _, g in ctx.stash], 0)           # (B, N, H, N)
        ctx.stash.clear()
        B, N1, H, _ = qts.shape
        N2 = gls.shape[-1]
        qts = qts.permute(1, 0, 2, 3).reshape(N1, B * H, d)        # (N, BH, d)
        gls = gls.permute(1, 0, 2, 3).reshape(N1, B * H, N2)       # (N, BH, N)
        lib = ext.gse_lib() if ctx.native else None
        ch = torch.arange(d, device=pd.device)
        for r0 in range(0, N1, _GseLut.CHUNK):
            r1 = min(N1, r0 + _GseLut.CHUNK)
            gE = torch.bmm(gls[r0:r1].transpose(1, 2), qts[r0:r1]).contiguous()   # (c, N2, d) = dL/dE_ij
            if lib is not None:
                rc = lib.gse_lut_backward(gE.data_ptr(), nd, na, d, pd[r0:r1].data_ptr(),
                                          pa[r0:r1].data_ptr() if k > 0 else None, r1 - r0, N2, k,
                                          arg[r0:r1].data_ptr() if k > 1 else None, gd.data_ptr(), ga.data_ptr())
                if rc != 0:
                    raise MemoryError("gse_lut_backward")
                continue
            gdf, gaf = gd.view(-1), ga.view(-1)
            i0d, wd = _lut_nodes(pd[r0:r1], nd)
            base = i0d[:, :, None] * d + ch
            w = wd[:, :, None]
            gdf.index_add_(0, base.reshape(-1), (gE * (1 - w)).reshape(-1))
            gdf.index_add_(0, (base + d).reshape(-1), (gE * w).reshape(-1))
            if k > 0:
                i0a, wa = _lut_nodes(pa[r0:r1], na)
                if k > 1:
                    am = arg[r0:r1]
                    ia = torch.gather(i0a, 2, am)
                    w = torch.gather(wa, 2, am)
                else:
                    ia = i0a[:, :, :1].expand(-1, -1, d)
                    w = wa[:, :, :1].expand(-1, -1, d)
                base = ia * d + ch
                gaf.index_add_(0, base.reshape(-1), (gE * (1 - w)).reshape(-1))
                gaf.index_add_(0, (base + d).reshape(-1), (gE * w).reshape(-1))
        return gd, None, ga, None, None


class _PosLogits(torch.autograd.Function):
    """logits[i, h, j] = qt[i, h] . E_ij (bmm with Et (N, d, N)); the E-gradient is deferred to _GseLut."""

    @staticmethod
    def forward(ctx, qt, Et, token, stash):
        ctx.save_for_backward(qt, Et)
        ctx.stash = stash
        return torch.bmm(qt, Et)

    @staticmethod
    def backward(ctx, g):
        qt, Et = ctx.saved_tensors
        g = g.contiguous()
        ctx.stash.append((qt.detach(), g))
        return torch.bmm(g, Et.transpose(1, 2)), None, torch.zeros(1, device=g.device), None


class SelfRPE(QKVO):
    def __init__(self, d):
        super().__init__(d)
        self.p = nn.Linear(d, d)
        self.ffn = FFN(d)

    def forward(self, X, emb: "Embedding", H, mode="folded"):
        n, d = X.shape
        dh = d // H
        qh, kh, vh = split_heads(self.q(X), H), split_heads(self.k(X), H), split_heads(self.v(X), H)
        if mode == "exact":
            P = self.p(emb.nnd()).view(n, n, H, dh)                  # P_ij = p(E_ij), per head
            pos = torch.einsum("hic,ijhc->hij", qh, P)
        else:
            wp = self.p.weight.view(H, dh, d)
            qt = torch.einsum("hnc,hcd->nhd", qh, wp).contiguous()    # (N, H, d): W_p,h^T q_ih
            if emb.token is not None:
                pos = _PosLogits.apply(qt, emb.Et, emb.token, emb.stash)
            else:
                pos = torch.bmm(qt, emb.Et)
            pos = pos.transpose(0, 1) + (qh @ self.p.bias.view(H, dh, 1))   # (H, N, N)
        att, _ = attention(qh, kh, vh, pos / math.sqrt(dh))
        X1 = self.norm(X + self.o(merge_heads(att)))
        return self.ffn(X1)


class Cross(QKVO):
    def __init__(self, d):
        super().__init__(d)
        self.ffn = FFN(d)

    def forward(self, X, Xo, H):
        qh, kh, vh = split_heads(self.q(X), H), split_heads(self.k(Xo), H), split_heads(self.v(Xo), H)
        att, _ = attention(qh, kh, vh)
        return self.ffn(self.norm(X + self.o(merge_heads(att))))


class Block(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.add_module("self", SelfRPE(d))
        self.cross = Cross(d)


# ---------------------------------------------------------------------------------------------------------------
class IGASA(nn.Module):
    """igasa-v1. forward(src, tgt) with pyramids as produced by `pyramid_to_torch`."""

    def __init__(self, cfg, seed: int = 0):
        super().__init__()
        self.cfg = C.validate(cfg)
        cfg = self.cfg
        rng = np.random.default_rng(seed)
        torch.manual_seed(seed)
        self.backbone = Backbone(cfg, rng)
        self.hcla = HCLA(cfg)
        self.gse = GSE(cfg)
        self.blocks = nn.ModuleList([Block(cfg["hidden_dim"]) for _ in range(cfg["num_blocks"])])
        W = C.widths(cfg)
        self.coarse_proj = nn.Linear(cfg["hidden_dim"], cfg["coarse_dim"])
        self.fine_proj = nn.Linear(W[1], cfg["fine_dim"])
        if cfg["overlap_head"]:
            # Per-node probability of lying in the overlap (paper L_c's estimated overlap; Predator / CAST's head),
            # read from the interacted features, so it is conditioned on the other cloud.
            self.overlap_unary = Unary(cfg["hidden_dim"], cfg["hidden_dim"])
            self.overlap_out = nn.Linear(cfg["hidden_dim"], 1)

    def encode(self, pyr, record=None, prefix=""):
        """Per-cloud part: backbone + HCLA + GSE."""
        cfg = self.cfg
        m, L = cfg["minor_level"], cfg["num_levels"]
        bb = self.backbone(pyr, record, prefix)
        M, P = pyr["points"][m], pyr["points"][L - 1]
        x = self.hcla(bb["minor"], bb["primary"], bb["skip"], M, P, pyr["u"], record, prefix)
        return bb, x

    def forward(self, src, tgt, gse_mode="lut", rpe_mode="folded", record=None):
        cfg = self.cfg
        m, H = cfg["minor_level"], cfg["num_heads"]
        bb_s, xs = self.encode(src, record, "src.")
        bb_t, xt = self.encode(tgt, record, "tgt.")
        Es = self.gse(src["points"][m], src["angle_knn"], gse_mode)
        Et = self.gse(tgt["points"][m], tgt["angle_knn"], gse_mode)
        if record is not None:
            record["src.gse.E"] = Es.nnd()
            record["tgt.gse.E"] = Et.nnd()
        for b, blk in enumerate(self.blocks):
            sa = getattr(blk, "self")
            ys, yt = sa(xs, Es, H, rpe_mode), sa(xt, Et, H, rpe_mode)
            xs, xt = blk.cross(ys, yt, H), blk.cross(yt, ys, H)
            if record is not None:
                record[f"src.blocks.{b}.self"] = ys
                record[f"tgt.blocks.{b}.self"] = yt
                record[f"src.blocks.{b}.cross"] = xs
                record[f"tgt.blocks.{b}.cross"] = xt
        out = {}
        for name, x, bb in (("src", xs, bb_s), ("tgt", xt, bb_t)):
            out[name] = {
                "phi": F.normalize(self.coarse_proj(x), dim=-1, eps=1e-12),
                "delta": F.normalize(self.fine_proj(bb["fine"]), dim=-1, eps=1e-12),
                "f_int": x,
            }
            if cfg["overlap_head"]:
                out[name]["overlap_logit"] = self.overlap_out(self.overlap_unary(x)).squeeze(-1)
            if record is not None:
                record[f"{name}.phi"] = out[name]["phi"]
                record[f"{name}.delta"] = out[name]["delta"]
                if cfg["overlap_head"]:
                    record[f"{name}.overlap"] = torch.sigmoid(out[name]["overlap_logit"]).unsqueeze(-1)
        return out


def pyramid_to_torch(pyr, device=None) -> Dict:
    """Pyramid (numpy, igasa.preprocess) -> dict of torch tensors (indices int64) the model consumes, on `device`
    (None = CPU)."""
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a)).to(device or "cpu")  # no copy when already there
    out = {
        "points": [t(p).float() for p in pyr.points],
        "conv": [t(c).long() for c in pyr.conv],
        "sub": [t(s).long() for s in pyr.sub],
        "up": [t(u).long() for u in pyr.up],
        "u": t(pyr.primary_of_minor).long(),
        "angle_knn": t(pyr.angle_knn).long(),
    }
    if getattr(pyr, "conv_frames", None) is not None:   # (N, 9) -> (N, 3, 3), rows e1, e2, e3
        out["conv_frames"] = [t(f).float().view(-1, 3, 3) for f in pyr.conv_frames]
        out["sub_frames"] = [t(f).float().view(-1, 3, 3) for f in pyr.sub_frames]
    return out


def count_parameters(model: nn.Module):
    """(trainable parameters, frozen buffer elements in the state_dict)."""
    trainable = sum(p.numel() for p in model.parameters() if p.requires_grad)
    frozen = sum(b.numel() for _, b in model.named_buffers())
    return trainable, frozen
