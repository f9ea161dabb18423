"""train.py --workers: the prepared samples depend on (seed, draw index) only, not on the worker count, and a
stream restarted from a consumed sample's (pool state, index) continues with the same samples."""
import os
import subprocess
import sys

import numpy as np
import torch

from igasa import config as C
from igasa import data as D
from igasa import procedural
from igasa.workers import SampleStream

HERE = os.path.dirname(os.path.abspath(__file__))
TRAIN = os.path.join(HERE, "..", "train.py")
AUG = {"rotation": "so3", "small_deg": 30.0, "scale": [0.9, 1.1], "jitter": 0.0025}


def take(root, cfg, workers, n, state=None, start=0):
    pool = D.PairPool([root], seed=3)
    if state:
        pool.restore(state)
    s = SampleStream(pool, workers, 3, cfg, AUG, 0.0, 2500, start_index=start)
    try:
        return [s.next() for _ in range(n)]
    finally:
        s.close()


def same(a, b):
    return (a.name == b.name and np.array_equal(a.T, b.T) and np.array_equal(a.src.points[0], b.src.points[0])
            and np.array_equal(a.tgt.points[1], b.tgt.points[1]) and np.array_equal(a.overlap, b.overlap))


def test_samples_do_not_depend_on_the_worker_count_and_resume_exactly(tmp_path):
    root = str(tmp_path / "pairs")
    procedural.generate(root, 3, seed=5, verbose=False)
    cfg = C.load("tiny")
    one, two = take(root, cfg, 1, 4), take(root, cfg, 2, 4)
    assert all(r[1] is not None and r[2] is None for r in one + two)
    assert all(same(x[1], y[1]) for x, y in zip(one, two))
    # draws 0 and 3 are the same pair in different epochs: different augmentation
    assert not np.array_equal(one[0][1].T, one[3][1].T)
    _, _, _, state, k, _ = one[1]
    rest = take(root, cfg, 2, 2, state=state, start=k)
    assert k == 2 and same(rest[0][1], one[2][1]) and same(rest[1][1], one[3][1])


def test_a_broken_pair_is_reported_not_raised(tmp_path):
    root = str(tmp_path / "pairs")
    procedural.generate(root, 2, seed=5, verbose=False)
    bad = sorted(os.listdir(root))[0]
    with open(os.path.join(root, bad, "src.pcd"), "w") as f:
        f.write("not a cloud\n")
    got = take(root, C.load("tiny"), 1, 2)
    errs = [r for r in got if r[1] is None]
    assert len(errs) == 1 and errs[0][0].name.endswith(bad) and errs[0][2]


def test_train_with_workers_runs_and_resumes(tmp_path):
    data, run_dir = str(tmp_path / "pairs"), str(tmp_path / "run")
    common = [sys.executable, TRAIN, "--config", "tiny", "--procedural", "3", "--procedural-dir", data,
              "--run-dir", run_dir, "--val-pairs", "1", "--eval-every", "0", "--log-every", "1",
              "--crop-points", "2500", "--workers", "2"]
    r = subprocess.run(common + ["--max-steps", "2"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 worker processes" in r.stdout and "checkpoint (end) at step 2" in r.stdout
    ck = torch.load(os.path.join(run_dir, "last.pt"), weights_only=False)
    assert ck["data_index"] == 2   # two pairs drawn and consumed: the resume point of the stream
    r = subprocess.run(common + ["--max-steps", "3"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and "resumed" in r.stdout and "checkpoint (end) at step 3" in r.stdout
    r = subprocess.run(common + ["--max-steps", "1", "--prefetch"], capture_output=True, text=True, timeout=600)
    assert r.returncode != 0 and "--prefetch" in r.stderr
