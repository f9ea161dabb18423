"""The optional overlap head: config key, loss, metrics, and training it alone on top of a file without it."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from igasa import config as C
from igasa import export as X
from igasa import losses as Lo
from igasa.model import IGASA

HERE = os.path.dirname(os.path.abspath(__file__))
TRAIN = os.path.join(HERE, "..", "train.py")


def test_config_key_is_optional_and_checked():
    assert C.load("tiny")["overlap_head"] is False
    assert "overlap_head" not in C.to_json(C.load("tiny"))           # files from before the key stay identical
    cfg = C.validate(dict(C.TINY, overlap_head=True))
    assert json.loads(C.to_json(cfg))["overlap_head"] is True
    with pytest.raises(ValueError):
        C.validate(dict(C.TINY, overlap_head=1))
    plain, head = IGASA(C.load("tiny")).state_dict(), IGASA(cfg).state_dict()
    assert set(head) - set(plain) == {"overlap_unary.linear.weight", "overlap_unary.linear.bias",
                                      "overlap_unary.norm.weight", "overlap_unary.norm.bias",
                                      "overlap_out.weight", "overlap_out.bias"}


def test_targets_and_balanced_bce():
    O = np.zeros((4, 3), dtype=np.float32)
    O[0, 0], O[1, 1], O[1, 2] = 0.5, 0.06, 0.06
    ys, yt = Lo.overlap_targets(O, 0.1)
    assert ys.tolist() == [True, True, False, False] and yt.tolist() == [True, False, False]
    # balanced: one positive among many negatives weighs as much as all the negatives together
    y = np.array([True] + [False] * 9)
    right = torch.tensor([4.0] + [-4.0] * 9)
    wrong_pos = torch.tensor([-4.0] + [-4.0] * 9)
    assert Lo.overlap_bce(wrong_pos, y).item() > 10 * Lo.overlap_bce(right, y).item()
    assert abs(Lo.overlap_bce(torch.zeros(10), y).item() - np.log(2)) < 1e-6


def test_head_only_training_from_a_file_without_it(tmp_path):
    data, run_dir = str(tmp_path / "pairs"), str(tmp_path / "run")
    init, w = str(tmp_path / "init.safetensors"), str(tmp_path / "w.safetensors")
    X.export_weights(init, IGASA(C.load("tiny"), seed=3).state_dict(), C.load("tiny"), dataset="test")
    cfg_file = str(tmp_path / "ov.json")
    with open(cfg_file, "w") as f:
        json.dump({"base": "tiny", "overlap_head": True}, f)
    r = subprocess.run([sys.executable, TRAIN, "--config", cfg_file, "--init-weights", init, "--train-only",
                        "overlap_", "--procedural", "3", "--procedural-dir", data, "--run-dir", run_dir,
                        "--val-pairs", "1", "--eval-every", "2", "--log-every", "1", "--crop-points", "2500",
                        "--lr", "1e-2", "--warmup", "1", "--save-weights-only", w, "--max-steps", "2"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "overlap head starts at random init" in r.stdout and "ov_acc" in r.stdout
    sd, _, cfg = X.load_weights(w)
    assert cfg["overlap_head"] is True
    ref = X.load_weights(init)[0]
    for k, v in sd.items():
        if k.startswith("overlap_"):
            continue
        assert torch.allclose(v, ref[k], rtol=1e-3, atol=1e-6), k   # frozen (up to the F16 of the output)
    assert float(sd["overlap_out.weight"].abs().sum()) > 0
