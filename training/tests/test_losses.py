"""The low-overlap options of the coarse loss: off changes nothing, on penalises what it says."""
import numpy as np
import torch
import torch.nn.functional as F

from igasa import losses as Lo


def _phis(n_s, n_t, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (F.normalize(torch.randn(n_s, 16, generator=g), dim=1),
            F.normalize(torch.randn(n_t, 16, generator=g), dim=1))


def _overlap(n_s, n_t, matched):
    """Node i <-> node i overlaps (O = 0.6) for i < matched, nothing else."""
    O = np.zeros((n_s, n_t), dtype=np.float32)
    for i in range(matched):
        O[i, i] = 0.6
    return O


def test_defaults_leave_the_dual_softmax_loss_unchanged():
    ps, pt = _phis(12, 10)
    O = _overlap(12, 10, 4)
    cfg = dict(Lo.DEFAULT_LOSS)
    base, info = Lo.coarse_dual_softmax(ps, pt, O, cfg)
    assert "loss_unmatched" not in info
    on, info_on = Lo.coarse_dual_softmax(ps, pt, O, dict(cfg, ds_unmatched_weight=0.5))
    assert on.item() > base.item()
    assert abs(on.item() - base.item() - 0.5 * info_on["loss_unmatched"]) < 1e-5


def test_unmatched_penalty_is_larger_for_a_peaked_unmatched_node():
    n = 8
    O = _overlap(n, n, 4)                      # nodes 4..7 match nothing
    eye = F.normalize(torch.eye(n, 16), dim=1)
    flat = eye.clone()
    flat[4:] = F.normalize(torch.ones(4, 16), dim=1)  # unmatched nodes all alike: no peak
    logp_peak = torch.log_softmax(eye @ eye.t() / 0.1, 1) + torch.log_softmax(eye @ eye.t() / 0.1, 0)
    logp_flat = torch.log_softmax(flat @ eye.t() / 0.1, 1) + torch.log_softmax(flat @ eye.t() / 0.1, 0)
    assert Lo.unmatched_penalty(logp_peak, O).item() > 2 * Lo.unmatched_penalty(logp_flat, O).item()
    # no node without overlap: nothing to penalise
    assert Lo.unmatched_penalty(logp_peak, _overlap(n, n, n)).item() == 0.0


def test_unmatched_penalty_has_gradient_towards_flattening():
    ps, pt = _phis(6, 6, seed=3)
    ps.requires_grad_(True)
    O = _overlap(6, 6, 2)
    S = ps @ pt.t() / 0.1
    logp = torch.log_softmax(S, 1) + torch.log_softmax(S, 0)
    lu = Lo.unmatched_penalty(logp, O)
    lu.backward()
    assert ps.grad is not None and float(ps.grad[2:].abs().sum()) > 0


def test_pair_overlap_share():
    assert Lo.pair_overlap(_overlap(10, 10, 3)) == 0.3
    assert Lo.pair_overlap(np.zeros((0, 0))) == 0.0
