"""Half-turn negatives: the ground truth's fitting half-turns and the coarse pairs they would make overlap."""
import numpy as np
import torch

from igasa import config as C
from igasa import data as D
from igasa import losses as Lo


def _plane(rng, n, lo, hi, fixed_axis, value):
    p = rng.uniform(lo, hi, size=(n, 3))
    p[:, fixed_axis] = value
    return p


def _trough(rng):
    """A floor (4 m x 2 m) between two long walls: the same surface after a half-turn about the vertical axis."""
    floor = _plane(rng, 16000, [0, 0, 0], [4, 2, 0], 2, 0.0)
    w1 = _plane(rng, 8000, [0, 0, 0], [4, 0, 1], 1, 0.0)
    w2 = _plane(rng, 8000, [0, 2, 0], [4, 2, 1], 1, 2.0)
    return np.concatenate([floor, w1, w2]).astype(np.float32)


def _bumpy(rng):
    """A height field with bumps placed at random: no turn of it fits itself."""
    xy = rng.uniform(0, 3, size=(30000, 2))
    c = rng.uniform(0, 3, size=(60, 2))
    h = rng.uniform(0.5, 1.5, size=60)
    z = sum(hi * np.exp(-((xy - ci) ** 2).sum(1) / 0.1) for ci, hi in zip(c, h))
    return np.column_stack([xy, z]).astype(np.float32)


def _angle(T):
    return np.degrees(np.arccos(np.clip((np.trace(T[:3, :3]) - 1) / 2, -1, 1)))


def _self_sample(make, seed):
    """(sample of a cloud against itself, identity ground truth; tiny config; the GT overlap radius in m)."""
    rng = np.random.default_rng(seed)
    cloud = make(rng)
    cfg = C.load("tiny")
    smp = D.make_sample(cloud, cloud.copy(), np.eye(4), cfg, rng, aug=False)
    return smp, cfg, D.DEFAULT_GT["overlap_radius"] * cfg["voxel_size"]


def test_a_symmetric_scene_has_its_half_turn_and_flip_negatives():
    smp, cfg, r = _self_sample(_trough, 0)
    turns = D.half_turn_poses(smp.src, smp.tgt, smp.T, r)
    assert turns, "the trough's half-turn about the vertical fits it"
    # the vertical turn: z stays up, x and y flip
    vert = [T for T in turns if T[2, 2] > 0.99]
    assert vert and abs(_angle(vert[0]) - 180.0) < 5.0
    neg = D.flip_negatives(smp, cfg, 0.1)
    assert neg.any() and not (neg & (smp.overlap > 0)).any()   # only pairs that do not overlap under the truth


def test_an_asymmetric_scene_has_none():
    smp, _, r = _self_sample(_bumpy, 1)
    assert D.half_turn_poses(smp.src, smp.tgt, smp.T, r) == []


def _logp(phi_s, phi_t):
    return Lo.dual_softmax_logp(phi_s @ phi_t.t() / Lo.DEFAULT_LOSS["ds_temperature"])


def test_flip_penalty_grows_when_a_flip_pair_takes_the_mass_and_defaults_are_off():
    assert Lo.DEFAULT_LOSS["w_flip"] == 0.0
    torch.manual_seed(0)
    phi_s = torch.nn.functional.normalize(torch.randn(6, 8), dim=1)
    phi_t = phi_s.clone()
    pos = np.eye(6, dtype=bool)
    neg = np.zeros((6, 6), dtype=bool)
    neg[0, 1] = True
    low, share_low = Lo.flip_penalty(_logp(phi_s, phi_t), neg, pos)
    peaked = phi_t.clone()
    peaked[1] = phi_s[0]          # target node 1 now looks exactly like source node 0
    high, share_high = Lo.flip_penalty(_logp(phi_s, peaked), neg, pos)
    assert high.item() > low.item() and 0 < share_low < share_high < 1
    none, _ = Lo.flip_penalty(_logp(phi_s, phi_t), np.zeros((6, 6), dtype=bool), pos)
    assert none.item() == 0.0
    # the gradient lowers the flip pair's similarity
    ps = phi_s.clone().requires_grad_(True)
    loss, _ = Lo.flip_penalty(_logp(ps, peaked), neg, pos)
    loss.backward()
    assert float(ps.grad[0] @ peaked[1]) > 0       # descending moves phi_s[0] away from target node 1


def test_training_with_the_half_turn_loss_logs_it(tmp_path):
    import csv
    import os
    import subprocess
    import sys
    train = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "train.py")
    data, run_dir = str(tmp_path / "pairs"), str(tmp_path / "run")
    r = subprocess.run([sys.executable, train, "--config", "tiny", "--procedural", "3", "--procedural-dir", data,
                        "--run-dir", run_dir, "--val-pairs", "1", "--eval-every", "2", "--log-every", "1",
                        "--crop-points", "2500", "--loss", '{"w_flip": 1.0}', "--max-steps", "2"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert " flip " in r.stdout and " share " in r.stdout
    rows = list(csv.DictReader(open(os.path.join(run_dir, "log.csv"))))
    assert "loss_flip" in rows[0] and "val_coarse_flip_share" in rows[0]
    assert any(row["loss_flip"] not in ("", None) and float(row["loss_flip"]) >= 0 for row in rows[1:])
