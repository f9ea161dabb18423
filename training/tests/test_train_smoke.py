"""A 2-step training run on tiny data produces a loadable weights file; resuming continues the step count."""
import csv
import os
import subprocess
import sys

import torch

from igasa import export as X
from igasa.model import IGASA

HERE = os.path.dirname(os.path.abspath(__file__))
TRAIN = os.path.join(HERE, "..", "train.py")


def run(args):
    r = subprocess.run([sys.executable, TRAIN, *args], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout


def test_two_steps_then_resume(tmp_path):
    data, run_dir, w = str(tmp_path / "pairs"), str(tmp_path / "run"), str(tmp_path / "w16.safetensors")
    common = ["--config", "tiny", "--procedural", "3", "--procedural-dir", data, "--run-dir", run_dir,
              "--val-pairs", "1", "--eval-every", "2", "--log-every", "1", "--crop-points", "2500",
              "--save-weights-only", w]
    out = run(common + ["--max-steps", "2"])
    assert "checkpoint (end) at step 2" in out
    sd, meta, cfg = X.load_weights(w, IGASA(cfg=__import__("igasa.config", fromlist=["x"]).load("tiny")))
    assert meta["igasa.iterations"] == "2"
    assert all(v.dtype == torch.float32 for v in sd.values())
    raw = X.read_safetensors(w)[0]
    assert raw["coarse_proj.weight"].dtype == torch.float16      # the small, half-precision file
    model = IGASA(cfg)
    model.load_state_dict(sd)
    rows = list(csv.DictReader(open(os.path.join(run_dir, "log.csv"))))
    assert [r["step"] for r in rows] == ["0", "1", "2"] and rows[2]["val_coarse_ir"] != ""
    assert os.path.isfile(os.path.join(run_dir, "loss.png"))
    ck = torch.load(os.path.join(run_dir, "last.pt"), weights_only=False)
    assert ck["step"] == 2 and "optimizer" in ck and "rng" in ck
    out = run(common + ["--max-steps", "3"])
    assert "resumed" in out and "checkpoint (end) at step 3" in out
    rows = list(csv.DictReader(open(os.path.join(run_dir, "log.csv"))))
    assert rows[-1]["step"] == "3"


def test_exact_modes_and_device_option_train(tmp_path):
    """--gse-mode/--rpe-mode exact (the GPU-friendly literal paths) train; --device auto falls back to the CPU here,
    and the exported file equals what the same steps give in the default modes up to the LUT error."""
    data = str(tmp_path / "pairs")
    outs = {}
    for name, extra in (("exact", ["--gse-mode", "exact", "--rpe-mode", "exact", "--device", "auto"]),
                        ("default", [])):
        run_dir, w = str(tmp_path / name), str(tmp_path / f"{name}.safetensors")
        out = run(["--config", "tiny", "--procedural", "3", "--procedural-dir", data, "--run-dir", run_dir,
                   "--val-pairs", "1", "--eval-every", "0", "--log-every", "1", "--crop-points", "2500",
                   "--save-weights-only", w, "--max-steps", "2", "--lr", "1e-3", "--warmup", "1", *extra])
        assert "checkpoint (end) at step 2" in out
        expect = "cuda" if name == "exact" and torch.cuda.is_available() else "cpu"
        assert f"device {expect}" in out
        outs[name] = X.read_safetensors(w)[0]
    a, b = outs["exact"], outs["default"]
    assert a.keys() == b.keys()
    init = IGASA(cfg=__import__("igasa.config", fromlist=["x"]).load("tiny"), seed=0).state_dict()
    agree = total = 0
    for k in a:
        if k not in init or not a[k].is_floating_point():
            continue
        da, db = a[k].float() - init[k].float(), b[k].float() - init[k].float()
        # the same start: two Adam steps of lr 1e-3 move a weight by ~2e-3 at most (plus F16 rounding)
        assert float(da.abs().max()) < 1e-2 and float(db.abs().max()) < 1e-2, k
        big = (da.abs() > 1e-3) | (db.abs() > 1e-3)   # moved clearly beyond the F16 rounding of the file
        agree += int((torch.sign(da) == torch.sign(db))[big].sum())
        total += int(big.sum())
    assert total > 1000, total
    assert agree / total > 0.9, agree / total   # same gradients up to the LUT error (random: about 0.5)


def test_self_pair_option_trains_and_is_range_checked(tmp_path):
    data, run_dir, w = str(tmp_path / "pairs"), str(tmp_path / "run"), str(tmp_path / "w.safetensors")
    common = ["--config", "tiny", "--procedural", "2", "--procedural-dir", data, "--run-dir", run_dir,
              "--val-pairs", "1", "--eval-every", "0", "--log-every", "1", "--crop-points", "2500",
              "--save-weights-only", w, "--max-steps", "1"]
    out = run(common + ["--self-pair", "1"])
    assert "checkpoint (end) at step 1" in out
    r = subprocess.run([sys.executable, TRAIN, *common, "--self-pair", "1.5"], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode != 0 and "--self-pair must be a probability" in r.stderr
