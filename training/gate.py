#!/usr/bin/env python3
"""The weights gate: is a trained candidate better than what is shipped? Evaluates with the C++ CLI.

    nice /root/.cache/igasa/venv/bin/python training/gate.py --candidate W.safetensors \
        [--shipped weights/igasa_indoor.safetensors] [--promote] [--limit N] [--threads 1]

Pairs (read only; nothing here is ever trained on):
  real       <real-data>/<set>/<pair>/ (default ../shared/data) of the model's kinds (indoor model: indoor and
             object; outdoor model: outdoor; object model (--kind object): object), each at its kind's voxel (indoor 0.05, indoor-lidar 0.1, outdoor
             0.3, object 0.005). Skipped when the folder is absent.
  synthetic  --synth-pairs igasa_synth pairs with the FIXED seed --synth-seed (909090, disjoint from the training
             pools' seeds, checked), generated once into training/data_cache/gate_<kind>/upright/ with
             --rotation none, plus a RE-POSED copy of each (seeded uniform SO(3) rotation and offset applied to
             src, gt updated; outdoor: uniform yaw, +-5 deg roll/pitch) written once into .../reposed/.
  far        outdoor only: --synth-far pairs (16) with seed --synth-seed + 2 whose scans igasa_synth spaces
             20-40 m apart (overlap 0.25-0.5; the training pools' default spacing is 2-10 m), upright, plus a
             re-posed copy of each (the same way) in .../far_reposed/; the re-posed copies are in the decision set.
  objects    indoor model only: --synth-objects igasa_synth --kind object pairs (16, seed --synth-seed + 4; one
             catalogue model at 8-40 cm, two partial scans) run at the object voxel through config/object.yaml,
             upright plus a re-posed copy (uniform SO(3)) in .../object_reposed/; the re-posed copies are in the
             decision set.
Methods: candidate (learned), shipped (learned, when a shipped file exists and differs), random-init (the same
network, `export.py --random-init --seed 1` with the candidate's igasa.model_config), fpfh, hybrid (candidate),
hybrid-shipped (the shipped file + fpfh: what users run today; reported, not part of the decision).
Metrics per group (paper definitions): registration recall RR (RRE/RTE under the kind's thresholds: indoor and
indoor-lidar 15 deg / 0.3 m, outdoor 5 deg / 2 m, object 15 deg / 0.03 m), mean RRE / RTE over the successes,
inlier ratio IR (mean over pairs of gt_inlier_ratio, the fraction of the candidate correspondences within the
CLI's inlier radius under the ground truth; 0 for a run that failed), feature-match recall FMR (fraction of
pairs with IR > 5 %), confirmed (valid and right), agreement (fraction of pairs where `valid` == success),
false-valid count, errors and timeouts, median pipeline time (timings_s.total of the completed runs). Groups:
real per kind, real and synthetic per overlap class (meta.json overlap src@2v: >= 30 %, 10-30 %), synthetic upright vs re-posed.

Decision ("wins"): on the decision set D = real pairs + synthetic RE-POSED pairs (the same pairs for both), the
candidate wins iff (successes on D, mean IR on D) is lexicographically greater than the reference's, with IR
counted as higher only when it exceeds by > --ir-margin (0.005). The reference is the shipped file; with nothing
shipped it is the random-init network (an untrained net must never be shipped). A candidate that also fails to beat
random-init, has any weights error (CLI exit 3), or was evaluated with --limit (unless --allow-limited-promote)
is never promoted, and so is one with fewer successes or more false valids than the reference on the real pairs
(few, but what users have), more false valids than the reference on D, or, when both hybrids ran, a default path
(hybrid) with fewer successes or more false valids on D than hybrid-shipped. --promote copies the candidate to
weights/igasa_<kind>.safetensors only on a win and appends the decision to training/LOG.md; the decision is in the
report and JSON in every case.

Outputs: Markdown (stdout and --report, default training/gate_report.md) and JSON (--json-out, default
training/gate_report.json, with every run). Results are cached in training/data_cache/gate_<kind>/results.json
keyed by the sha256 of the CLI binary, of the weights and of the kind's config file, pair (and the sha256 of its
gt.txt and meta.json, so a regenerated pair is run again), pose, voxel and threads
(a timeout is retried under a longer --timeout), so a later gate re-runs only what changed (the candidate and
hybrid); --no-cache ignores it.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import glob
import hashlib
import json
import math
import os
import shutil
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, HERE)

KIND_VOXEL = {"indoor": 0.05, "indoor-lidar": 0.1, "outdoor": 0.3, "object": 0.005}
# (max RRE deg, max RTE m) per kind.
KIND_SUCCESS = {"indoor": (15.0, 0.3), "indoor-lidar": (15.0, 0.3), "outdoor": (5.0, 2.0), "object": (15.0, 0.03)}
MODEL_REAL_KINDS = {"indoor": ["indoor", "object"], "outdoor": ["outdoor"], "object": ["object"]}
# Each kind runs with the configuration the product ships for it (config/*.yaml), as a user would; --features,
# --weights and --voxel on the command line override it. object.yaml runs the room-scale model at the object voxel.
KIND_CONFIG = {"indoor": "indoor_rgbd.yaml", "indoor-lidar": "indoor_rgbd.yaml", "outdoor": "outdoor_lidar.yaml",
               "object": "object.yaml"}
FMR_TAU = 0.05
CLASSES = (("ov>=30%", 0.30, 1.01), ("ov10-30%", 0.10, 0.30))


# ----------------------------------------------------------------------------------------------- small helpers
def log(msg):
    print(f"[gate] {msg}", file=sys.stderr, flush=True)


def sha256_file(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_metadata(path):
    """The __metadata__ of a safetensors file (header only; no torch)."""
    with open(path, "rb") as f:
        head = f.read(8)
        if len(head) < 8:
            raise ValueError(f"{path}: too short for a safetensors file")
        (n,) = struct.unpack("<Q", head)
        if n > 100 * 1024 * 1024:
            raise ValueError(f"{path}: header length {n} is not plausible")
        header = json.loads(f.read(n).decode("utf-8"))
    meta = header.get("__metadata__", {}) or {}
    dtypes = sorted({v["dtype"] for k, v in header.items() if k != "__metadata__"})
    return meta, dtypes


def git_state():
    try:
        sha = subprocess.run(["git", "-C", REPO, "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=20).stdout.strip()
        dirty = subprocess.run(["git", "-C", REPO, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=20).stdout.strip()
        return sha + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def show_path(p):
    """Repository-relative when inside the repository, else absolute."""
    r = os.path.relpath(p, REPO)
    return p if r.startswith("..") else r


def find_binary(explicit, name, sub):
    if explicit:
        if not os.access(explicit, os.X_OK):
            raise SystemExit(f"{explicit} is not an executable")
        return os.path.abspath(explicit)
    cands = [os.path.join(REPO, "build-gate", "apps", name)]
    cands += sorted(glob.glob(os.path.join(REPO, "build*", "apps", name)) +
                    glob.glob(os.path.join(REPO, "build*", "apps", sub, name)),
                    key=lambda p: -os.path.getmtime(p))
    for c in cands:
        if os.path.isfile(c) and os.access(c, os.X_OK):
            return c
    raise SystemExit(f"{name} not found: build it (cmake -S {REPO} -B {REPO}/build-gate -G Ninja && "
                     f"nice ninja -C {REPO}/build-gate -j1 igasa_register igasa_synth_app) or pass its path")


def write_matrix(path, T):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        for r in range(4):
            f.write(" ".join(f"{T[r][c]:.17g}" for c in range(4)) + "\n")
    os.replace(tmp, path)


def atomic_json(path, obj):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1, sort_keys=False)
        f.write("\n")
    os.replace(tmp, path)


# ----------------------------------------------------------------------------------------------------- data
class Pair:
    def __init__(self, pid, d, kind, overlap, source, pose):
        self.id, self.dir, self.kind, self.overlap, self.source, self.pose = pid, d, kind, overlap, source, pose

    @property
    def voxel(self):
        return KIND_VOXEL[self.kind]

    def ov_class(self):
        for name, lo, hi in CLASSES:
            if lo <= self.overlap < hi:
                return name
        return "ov<10%"

    def key(self):
        return f"{self.source}/{self.pose}/{self.id}"

    def content_sha(self):
        """sha256 of gt.txt and meta.json: a regenerated pair (new generator, new frame) is a new cache entry."""
        h = hashlib.sha256()
        for f in ("gt.txt", "meta.json"):
            path = os.path.join(self.dir, f)
            if os.path.isfile(path):
                with open(path, "rb") as fh:
                    h.update(fh.read())
        return h.hexdigest()[:16]


def real_pairs(root, kinds):
    from igasa import data as D
    out = []
    for meta_path in sorted(glob.glob(os.path.join(root, "*", "*", "meta.json"))):
        d = os.path.dirname(meta_path)
        if not all(os.path.isfile(os.path.join(d, f)) for f in ("src.pcd", "tgt.pcd", "gt.txt")):
            continue
        m = json.load(open(meta_path))
        kind = m.get("kind")
        if kind not in kinds or kind not in KIND_VOXEL:
            continue
        ov = D.meta_overlap(m)
        ov = float("nan") if ov is None else ov
        pid = os.path.relpath(d, root)
        out.append(Pair(pid, d, kind, ov, "real", "as-given"))
    return out


def training_seeds(cache_root):
    """Seeds of the igasa_synth pools under training/data_cache (except the gate's own folders)."""
    seeds = {}
    for d in sorted(glob.glob(os.path.join(cache_root, "*"))):
        if not os.path.isdir(d) or os.path.basename(d).startswith("gate_"):
            continue
        metas = sorted(glob.glob(os.path.join(d, "*", "meta.json")))
        for mp in metas[:1] + metas[-1:]:
            try:
                s = json.load(open(mp)).get("seed")
            except (OSError, ValueError):
                continue
            if s is not None:
                seeds.setdefault(int(s), []).append(os.path.basename(d))
    return seeds


def ensure_synthetic(a, synth_bin, gate_dir, kind):
    """The upright set (generated once with a fixed seed; pairs depend only on (seed, index))."""
    from igasa import data as D
    up = os.path.join(gate_dir, "upright")
    man_path = os.path.join(gate_dir, "manifest.json")
    man = json.load(open(man_path)) if os.path.isfile(man_path) else None
    if man and (int(man["seed"]) != a.synth_seed or man["kind"] != kind):
        raise SystemExit(f"{gate_dir} holds seed {man['seed']} ({man['kind']}); the gate asks for seed "
                         f"{a.synth_seed}: remove the folder or use the same seed")
    missing = [i for i in range(a.synth_pairs) if not os.path.isfile(os.path.join(up, f"{i:06d}", "meta.json"))]
    if missing:
        log(f"generating {len(missing)} synthetic {kind} pairs (seed {a.synth_seed}) into {up}")
        runs = []  # contiguous index ranges
        for i in missing:
            if runs and runs[-1][1] == i:
                runs[-1][1] = i + 1
            else:
                runs.append([i, i + 1])
        for lo, hi in runs:
            cmd = [synth_bin, "--kind", kind, "--pairs", str(hi - lo), "--first", str(lo), "--out", up,
                   "--seed", str(a.synth_seed), "--rotation", "none", "--threads", str(a.threads), "--quiet"]
            r = subprocess.run(cmd, capture_output=True, text=True)
            if r.returncode != 0:
                raise SystemExit(f"igasa_synth failed ({r.returncode}): {' '.join(cmd)}\n{r.stderr[-2000:]}")
    gen = ""
    pairs = []
    for i in range(a.synth_pairs):
        d = os.path.join(up, f"{i:06d}")
        m = json.load(open(os.path.join(d, "meta.json")))
        if int(m.get("seed", -1)) != a.synth_seed:
            raise SystemExit(f"{d}: seed {m.get('seed')} != {a.synth_seed}")
        gen = m.get("generator", gen)
        ov = D.meta_overlap(m)
        if ov is None:
            raise SystemExit(f"{d}/meta.json states no overlap")
        pairs.append(Pair(f"{i:06d}", d, kind, ov, "synth", "upright"))
    if not man or int(man.get("pairs", 0)) < a.synth_pairs:
        atomic_json(man_path, {"kind": kind, "seed": a.synth_seed, "pairs": a.synth_pairs, "rotation": "none",
                               "generator": gen, "repose_seed": a.synth_seed + 1,
                               "note": "held-out gate pairs: never train on them"})
    return pairs


# The far set: scans further apart than the training pools' (outdoor: igasa_synth steers the spacing to this
# overlap range, 20-40 m, where KITTI's benchmark pairs are >= 10 m apart). Empty range = no far set for the kind.
FAR_OVERLAP = {"outdoor": (0.25, 0.5)}


def ensure_far(a, synth_bin, gate_dir, kind):
    """The far upright set: --synth-far pairs, seed --synth-seed + 2, in gate_dir/far_upright (generated once)."""
    from igasa import data as D
    if kind not in FAR_OVERLAP or a.synth_far <= 0:
        return []
    lo_ov, hi_ov = FAR_OVERLAP[kind]
    seed = a.synth_seed + 2
    up = os.path.join(gate_dir, "far_upright")
    missing = [i for i in range(a.synth_far) if not os.path.isfile(os.path.join(up, f"{i:06d}", "meta.json"))]
    if missing:
        log(f"generating {len(missing)} far synthetic {kind} pairs (seed {seed}, overlap {lo_ov}-{hi_ov}) into {up}")
        cmd = [synth_bin, "--kind", kind, "--pairs", str(a.synth_far), "--out", up, "--seed", str(seed),
               "--overlap-min", str(lo_ov), "--overlap-max", str(hi_ov), "--rotation", "none",
               "--threads", str(a.threads), "--quiet"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(f"igasa_synth failed ({r.returncode}): {' '.join(cmd)}\n{r.stderr[-2000:]}")
    pairs = []
    for i in range(a.synth_far):
        d = os.path.join(up, f"{i:06d}")
        m = json.load(open(os.path.join(d, "meta.json")))
        if int(m.get("seed", -1)) != seed:
            raise SystemExit(f"{d}: seed {m.get('seed')} != {seed}")
        ov = D.meta_overlap(m)
        if ov is None:
            raise SystemExit(f"{d}/meta.json states no overlap")
        pairs.append(Pair(f"{i:06d}", d, kind, ov, "synth-far", "upright"))
    return pairs


# The object set (indoor model only: object.yaml runs it at the object voxel): igasa_synth --kind object pairs,
# single catalogue models scaled to 8-40 cm and scanned from two viewpoints, overlap 0.3-0.95 (the generator's
# default), seed --synth-seed + 4.
OBJECT_MODELS = ("indoor",)


def ensure_objects(a, synth_bin, gate_dir, kind):
    """The object upright set: --synth-objects pairs in gate_dir/object_upright (generated once)."""
    from igasa import data as D
    if kind not in OBJECT_MODELS or a.synth_objects <= 0:
        return []
    seed = a.synth_seed + 4
    up = os.path.join(gate_dir, "object_upright")
    missing = [i for i in range(a.synth_objects) if not os.path.isfile(os.path.join(up, f"{i:06d}", "meta.json"))]
    if missing:
        log(f"generating {len(missing)} synthetic object pairs (seed {seed}) into {up}")
        cmd = [synth_bin, "--kind", "object", "--pairs", str(a.synth_objects), "--out", up, "--seed", str(seed),
               "--rotation", "none", "--threads", str(a.threads), "--quiet"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit(f"igasa_synth failed ({r.returncode}): {' '.join(cmd)}\n{r.stderr[-2000:]}")
    pairs = []
    for i in range(a.synth_objects):
        d = os.path.join(up, f"{i:06d}")
        m = json.load(open(os.path.join(d, "meta.json")))
        if int(m.get("seed", -1)) != seed or m.get("kind") != "object":
            raise SystemExit(f"{d}: not an object pair of seed {seed}")
        ov = D.meta_overlap(m)
        if ov is None:
            raise SystemExit(f"{d}/meta.json states no overlap")
        pairs.append(Pair(f"{i:06d}", d, "object", ov, "synth-object", "upright"))
    return pairs


def repose_rotation(rng, kind):
    from igasa import data as D
    import numpy as np
    if kind == "outdoor":
        yaw = rng.uniform(-math.pi, math.pi)
        tilt = D.rotation_matrix(np.array([math.cos(yaw), math.sin(yaw), 0.0]), math.radians(rng.uniform(-5, 5)))
        return tilt @ D.rotation_matrix(np.array([0.0, 0.0, 1.0]), yaw)
    return D.uniform_so3(rng)


def reposed_copy(p, gate_dir, seed, index, sub="reposed"):
    """src' = A src (A: seeded rotation + offset), gt' = gt A^-1: written once into gate_dir/sub, reused."""
    d = os.path.join(gate_dir, sub, p.id)
    done = os.path.join(d, "meta.json")
    if not os.path.isfile(done):
        import numpy as np
        from igasa import data as D
        rng = np.random.default_rng((seed, 7, index))
        A = np.eye(4)
        A[:3, :3] = repose_rotation(rng, p.kind)
        A[:3, 3] = rng.uniform(-1, 1, 3) * {"outdoor": 10.0, "object": 0.3}.get(p.kind, 2.0)
        src = D.read_points(os.path.join(p.dir, "src.pcd")).astype(np.float64)
        gt = D.read_matrix(os.path.join(p.dir, "gt.txt"))
        os.makedirs(d, exist_ok=True)
        D.write_pcd(os.path.join(d, "src.pcd"), src @ A[:3, :3].T + A[:3, 3])
        shutil.copyfile(os.path.join(p.dir, "tgt.pcd"), os.path.join(d, "tgt.pcd.tmp"))
        os.replace(os.path.join(d, "tgt.pcd.tmp"), os.path.join(d, "tgt.pcd"))
        write_matrix(os.path.join(d, "gt.txt"), (gt @ np.linalg.inv(A)).tolist())
        m = json.load(open(os.path.join(p.dir, "meta.json")))
        m["gate_repose"] = {"applied_to_src": A.tolist(), "seed": [seed, 7, index],
                            "rot_deg": float(math.degrees(math.acos(max(-1, min(1, (np.trace(A[:3, :3]) - 1) / 2)))))}
        atomic_json(done, m)  # last: marks the copy complete
    return Pair(p.id, d, p.kind, p.overlap, p.source, "reposed")


def select_limited(pairs, n):
    """The first n pairs, interleaving the overlap classes (index order inside each) so both appear."""
    if n <= 0 or n >= len(pairs):
        return list(pairs)
    by = {}
    for p in pairs:
        by.setdefault(p.ov_class(), []).append(p)
    names = [c for c, _, _ in CLASSES]
    order = names + sorted(set(by) - set(names))
    out, k = [], 0
    while len(out) < n:
        progressed = False
        for c in order:
            if k < len(by.get(c, [])) and len(out) < n:
                out.append(by[c][k])
                progressed = True
        if not progressed:
            break
        k += 1
    return sorted(out, key=lambda p: p.id)


# ------------------------------------------------------------------------------------------------ running
def kind_config(kind: str) -> str:
    return os.path.join(REPO, "config", KIND_CONFIG[kind])


def run_one(a, binary, p, features, weights):
    cmd = ["nice", "-n", str(a.nice_children), binary, os.path.join(p.dir, "src.pcd"),
           os.path.join(p.dir, "tgt.pcd"), "--config", kind_config(p.kind), "--features", features,
           "--voxel", repr(p.voxel), "--gt", os.path.join(p.dir, "gt.txt"), "--json", "--threads", str(a.threads)]
    if weights:
        cmd += ["--weights", weights]
    env = dict(os.environ, OMP_NUM_THREADS=str(a.threads))
    t0 = time.time()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=a.timeout)
        rc = proc.returncode
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        rc = None
    wall = time.time() - t0
    r = {"rc": rc, "wall_s": round(wall, 3), "valid": False, "rre_deg": None, "rte": None, "ir": 0.0,
         "num_candidates": 0, "reason": None, "time_s": None}
    if rc is None:
        r["status"] = "timeout"
        return r
    j = None
    if out and "{" in out:
        try:
            j = json.loads(out[out.index("{"):])
        except ValueError:
            j = None
    if rc in (0, 1) and j is not None:
        r["status"] = "ok"
        r["_json"] = j
        r.update(valid=bool(j.get("valid")), rre_deg=j.get("rre_deg"), rte=j.get("rte"),
                 ir=float(j.get("gt_inlier_ratio") or 0.0), num_candidates=int(j.get("num_candidates") or 0),
                 reason=j.get("reason"), time_s=float(j.get("timings_s", {}).get("total", wall)))
    else:
        r["status"] = {2: "error", 3: "weights_error"}.get(rc, "crash")
        r["reason"] = (err or "").strip().splitlines()[-1][-300:] if (err or "").strip() else f"exit {rc}"
    return r


def is_success(p, r):
    if r["status"] != "ok" or r["rre_deg"] is None or r["rte"] is None:
        return False
    R, t = KIND_SUCCESS[p.kind]
    return math.isfinite(r["rre_deg"]) and math.isfinite(r["rte"]) and r["rre_deg"] < R and r["rte"] < t


def summarise(items):
    """items: (pair, result) list -> the metrics of one group."""
    n = len(items)
    if n == 0:
        return None
    succ = [(p, r) for p, r in items if r["success"]]
    times = [r["time_s"] for _, r in items if r["time_s"] is not None]
    irs = [r["ir"] for _, r in items]
    return {
        "n": n,
        "successes": len(succ),
        "rr": len(succ) / n,
        "rre_deg": statistics.mean(r["rre_deg"] for _, r in succ) if succ else None,
        "rte": statistics.mean(r["rte"] for _, r in succ) if succ else None,
        "ir": statistics.mean(irs),
        "fmr": sum(1 for x in irs if x > FMR_TAU) / n,
        "confirmed": sum(1 for _, r in items if r["valid"] and r["success"]),
        "agree": sum(1 for _, r in items if r["valid"] == r["success"]) / n,
        "false_valid": sum(1 for _, r in items if r["valid"] and not r["success"]),
        "errors": sum(1 for _, r in items if r["status"] != "ok"),
        "timeouts": sum(1 for _, r in items if r["status"] == "timeout"),
        "time_med_s": statistics.median(times) if times else None,
    }


def groups_of(pairs):
    """(group name, predicate) in report order; empty groups are dropped later."""
    g = [("real: all", lambda p: p.source == "real")]
    for k in ("indoor", "indoor-lidar", "object", "outdoor"):
        g.append((f"real: {k}", lambda p, k=k: p.source == "real" and p.kind == k))
    for c, _, _ in CLASSES:
        g.append((f"real: {c}", lambda p, c=c: p.source == "real" and p.ov_class() == c))
    for pose in ("upright", "reposed"):
        g.append((f"synth {pose}: all", lambda p, pose=pose: p.source == "synth" and p.pose == pose))
        for c, _, _ in CLASSES:
            g.append((f"synth {pose}: {c}",
                      lambda p, pose=pose, c=c: p.source == "synth" and p.pose == pose and p.ov_class() == c))
    for pose in ("upright", "reposed"):
        g.append((f"synth far {pose}: all", lambda p, pose=pose: p.source == "synth-far" and p.pose == pose))
    for pose in ("upright", "reposed"):
        g.append((f"synth object {pose}: all", lambda p, pose=pose: p.source == "synth-object" and p.pose == pose))
    g.append(("DECISION SET (real + synth reposed)", lambda p: p.source == "real" or p.pose == "reposed"))
    return g


def decide(a, metrics, methods, weights_err, limited):
    D = "DECISION SET (real + synth reposed)"

    def score(m):
        s = metrics.get(D, {}).get(m)
        return (s["successes"], s["ir"]) if s else None

    def beats(x, y):
        if x is None or y is None:
            return False
        if x[0] != y[0]:
            return x[0] > y[0]
        return x[1] > y[1] + a.ir_margin

    cand = score("candidate")
    ref_name = "shipped" if "shipped" in methods else "random-init"
    ref = score(ref_name)
    rnd = score("random-init")
    d = {"reference": ref_name, "candidate_score": cand, "reference_score": ref, "random_init_score": rnd,
         "rule": f"(successes, mean IR) on real + synth reposed, lexicographic, IR margin {a.ir_margin}; "
                 "and no fewer real successes, no more real false valids, no more false valids on the decision set; "
                 "and hybrid with it no fewer decision-set successes and no more false valids there than hybrid-shipped"}
    if methods.get("shipped_identical"):
        d.update(wins=False, why="the candidate is byte-identical to the shipped file")
        return d
    w = beats(cand, ref)
    reasons = []
    if not w:
        reasons.append(f"does not beat {ref_name}: {fmt_score(cand)} vs {fmt_score(ref)}")
    # The real pairs are few but they are what users have: a candidate that registers fewer of them, or confirms
    # more wrong poses on them, than the reference does not win on the synthetic pairs' strength.
    R = "real: all"
    rc, rr = metrics.get(R, {}).get("candidate"), metrics.get(R, {}).get(ref_name)
    if rc and rr and (rc["successes"] < rr["successes"] or rc["false_valid"] > rr["false_valid"]):
        w = False
        reasons.append(f"worse than {ref_name} on the real pairs: {rc['successes']} successes / {rc['false_valid']} "
                       f"false valid vs {rr['successes']} / {rr['false_valid']}")
    # A pose flagged valid is what users act on: a candidate that confirms more wrong poses on the decision set
    # than the reference does not win on recall or inlier ratio (object4, session 25: IR 0.255 vs 0.228 at equal
    # successes, with 3 false valids against 1).
    dc, dr = metrics.get(D, {}).get("candidate"), metrics.get(D, {}).get(ref_name)
    if dc and dr and dc.get("false_valid", 0) > dr.get("false_valid", 0):
        w = False
        reasons.append(f"more false valids than {ref_name} on the decision set: {dc['false_valid']} vs "
                       f"{dr['false_valid']}")
    # Every shipped preset defaults to hybrid (learned, FPFH where that pose is not valid), so the candidate must
    # not make the default path worse than the shipped file makes it: fewer decision-set successes or more
    # confirmed wrong poses there (soup50, session 26: learned 31 vs 30 successes, hybrid 32 vs 32 with 1 false
    # valid against 0) lose. Checked only when both hybrids ran.
    hc, hr = metrics.get(D, {}).get("hybrid"), metrics.get(D, {}).get("hybrid-shipped")
    if ref_name == "shipped" and hc and hr and (hc["successes"] < hr["successes"]
                                                or hc.get("false_valid", 0) > hr.get("false_valid", 0)):
        w = False
        reasons.append(f"the default path (hybrid) is worse with it on the decision set: {hc['successes']} "
                       f"successes / {hc.get('false_valid', 0)} false valid vs {hr['successes']} / "
                       f"{hr.get('false_valid', 0)} with {ref_name}")
    d["real_pairs"] = {"candidate": rc and [rc["successes"], rc["false_valid"]],
                       ref_name: rr and [rr["successes"], rr["false_valid"]]}
    if ref_name != "random-init" and not beats(cand, rnd):
        reasons.append(f"does not beat random-init: {fmt_score(cand)} vs {fmt_score(rnd)}")
    if weights_err:
        reasons.append("weights errors (CLI exit 3) on the candidate")
    if limited and not a.allow_limited_promote:
        reasons.append("evaluated with --limit (not eligible for promotion without --allow-limited-promote)")
    d["wins"] = w and not weights_err and (ref_name == "random-init" or beats(cand, rnd))
    d["eligible"] = d["wins"] and not (limited and not a.allow_limited_promote)
    d["why"] = "; ".join(reasons) if reasons else (
        f"beats {ref_name}: {fmt_score(cand)} vs {fmt_score(ref)}" +
        (f" (random-init {fmt_score(rnd)})" if ref_name != "random-init" else ""))
    return d


def fmt_score(s):
    return "n/a" if s is None else f"{s[0]} successes, IR {s[1]:.4f}"


# ------------------------------------------------------------------------------------------------ report
def f3(x, nd=3):
    return "-" if x is None else f"{x:.{nd}f}"


def markdown(info, metrics, method_names, decision):
    L = []
    L.append(f"# Gate report: {info['kind']} model")
    L.append("")
    L.append(f"- date: {info['date']}, git {info['git']}, CLI `{info['register']}` "
             f"(sha256 {info['register_sha'][:12]})")
    L.append(f"- candidate: `{info['candidate']}` sha256 {info['candidate_sha'][:16]}, iterations "
             f"{info['candidate_meta'].get('igasa.iterations', '?')}, dataset "
             f"\"{info['candidate_meta'].get('igasa.dataset', '?')}\", dtypes {','.join(info['candidate_dtypes'])}")
    shipped = f"`{info['shipped']}` sha256 {info['shipped_sha'][:16]}" if info["shipped"] else "none"
    L.append(f"- shipped: {shipped}")
    L.append(f"- pairs: real {info['n_real']} ({info['real_root'] or 'absent'}; "
             f"kinds {', '.join(info['real_kinds'])}), "
             f"synthetic {info['n_synth']} x (upright, re-posed), seed {info['synth_seed']}"
             + (f", far {info['n_far']} x (upright, re-posed) (seed {info['synth_seed'] + 2}, scans 20-40 m apart)"
                if info.get('n_far') else "")
             + (f", objects {info['n_objects']} x (upright, re-posed) (seed {info['synth_seed'] + 4})"
                if info.get('n_objects') else "")
             + (f", --limit {info['limit']}" if info['limit'] else "") +
             f"; per-pair timeout {info['timeout_s']} s, {info['threads']} thread(s); "
             f"{info['cached_runs']} of {info['total_runs']} runs from the cache")
    L.append("- configuration per kind (the shipped config/*.yaml; --features, --weights, --voxel override it): " +
             ", ".join(f"{k} `config/{v}`" for k, v in KIND_CONFIG.items()))
    L.append("- success: indoor RRE < 15 deg & RTE < 0.3 m; object RRE < 15 deg & RTE < 0.03 m; outdoor RRE < 5 deg "
             "& RTE < 2 m. IR = mean gt_inlier_ratio of the candidate correspondences (0 for failed runs); "
             "FMR = pairs with IR > 5 %; confirmed = valid and right; agree = valid flag equals success; "
             "FV = valid but wrong; "
             "err = errors + timeouts; t = median pipeline seconds.")
    L.append("")
    L.append("## Summary (RR = registration recall)")
    L.append("")
    cols = [("real: all", "real"), ("synth upright: all", "syn upright"), ("synth reposed: all", "syn re-posed"),
            ("synth far upright: all", "syn far upright"), ("synth far reposed: all", "syn far re-posed"),
            ("synth object upright: all", "syn object upright"), ("synth object reposed: all", "syn object re-posed"),
            ("DECISION SET (real + synth reposed)", "decision set")]
    cols = [c for c in cols if c[0] in metrics]
    L.append("| method | " + " | ".join(f"RR {n}" for _, n in cols) + " | " +
             " | ".join(f"IR {n}" for _, n in cols) + " | confirmed decision set | t med s |")
    L.append("|---" * (1 + 2 * len(cols) + 2) + "|")
    for m in method_names:
        rr = []
        ir = []
        for g, _ in cols:
            s = metrics[g].get(m)
            rr.append(f"{s['successes']}/{s['n']} ({100 * s['rr']:.0f}%)" if s else "-")
            ir.append(f3(s["ir"]) if s else "-")
        tall = metrics.get("ALL", {}).get(m)
        dset = metrics.get("DECISION SET (real + synth reposed)", {}).get(m)
        conf = f"{dset['confirmed']}/{dset['n']}" if dset else "-"
        L.append(f"| {m} | " + " | ".join(rr) + " | " + " | ".join(ir) +
                 f" | {conf} | {f3(tall and tall['time_med_s'], 2)} |")
    L.append("")
    L.append("## Per group")
    L.append("")
    L.append("| group | method | n | RR | RRE deg | RTE m | IR | FMR | agree | FV | err | t s |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for g, per in metrics.items():
        if g == "ALL":
            continue
        for m in method_names:
            s = per.get(m)
            if not s:
                continue
            L.append(f"| {g} | {m} | {s['n']} | {100 * s['rr']:.1f}% | {f3(s['rre_deg'], 2)} | {f3(s['rte'], 3)} | "
                     f"{f3(s['ir'])} | {100 * s['fmr']:.0f}% | {100 * s['agree']:.0f}% | {s['false_valid']} | "
                     f"{s['errors']} | {f3(s['time_med_s'], 2)} |")
    L.append("")
    L.append("## Decision")
    L.append("")
    L.append(f"- rule: {decision['rule']}; reference: {decision['reference']}")
    L.append(f"- candidate: {fmt_score(decision.get('candidate_score'))}; reference: "
             f"{fmt_score(decision.get('reference_score'))}; "
             f"random-init: {fmt_score(decision.get('random_init_score'))}")
    L.append(f"- **{'WINS' if decision.get('wins') else 'does not win'}**: {decision.get('why')}")
    L.append(f"- promotion: {decision.get('promotion', 'not requested (--promote)')}")
    L.append("")
    return "\n".join(L)


def model_card(info, metrics, decision):
    """The weights/README.md entry for the candidate (filled from this gate)."""
    meta = info["candidate_meta"]
    D = "DECISION SET (real + synth reposed)"
    lines = [f"### `{info['dest_name']}` (candidate sha256 `{info['candidate_sha']}`)",
             f"- data: {meta.get('igasa.dataset', '?')}",
             f"- iterations: {meta.get('igasa.iterations', '?')}; git {meta.get('igasa.git_sha', '?')}",
             f"- configuration: `{meta.get('igasa.model_config', '?')}`",
             f"- gate ({info['date']}, {info['n_real']} real + {info['n_synth']} synthetic pairs"
             + (f" + {info['n_far']} far" if info.get('n_far') else "")
             + (f" + {info['n_objects']} object" if info.get('n_objects') else "")
             + (f", --limit {info['limit']}" if info['limit'] else "") + "):"]
    for g in ("real: all", "synth upright: all", "synth reposed: all", "synth far upright: all",
              "synth far reposed: all", "synth object upright: all", "synth object reposed: all", D):
        s = metrics.get(g, {}).get("candidate")
        if s:
            lines.append(f"  - {g}: RR {s['successes']}/{s['n']}, IR {s['ir']:.3f}, FMR {100 * s['fmr']:.0f}%")
    lines.append(f"- decision: {'wins' if decision.get('wins') else 'does not win'} ({decision.get('why')})")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------- main
def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--candidate", required=True, help="weights file to judge (.safetensors)")
    ap.add_argument("--shipped", default=None, help="default weights/igasa_<kind>.safetensors when present")
    ap.add_argument("--kind", default="auto", choices=["auto", "indoor", "outdoor", "object"],
                    help="model kind (auto: outdoor when the model voxel is >= 0.2 m, else indoor; object: a file "
                         "for config/object.yaml, judged on the object pairs, --shipped defaults to igasa_object)")
    ap.add_argument("--promote", action="store_true", help="copy the candidate over the shipped file if it wins")
    ap.add_argument("--allow-limited-promote", action="store_true", help="let a --limit run promote")
    ap.add_argument("--limit", type=int, default=0,
                    help="quick run: N synthetic pairs (overlap classes interleaved; each upright and re-posed) "
                         "and at most N real pairs (0 = all)")
    ap.add_argument("--threads", type=int, default=1, help="threads of every CLI run (and of igasa_synth)")
    ap.add_argument("--timeout", type=float, default=240.0, help="per-run wall-clock limit (s)")
    ap.add_argument("--nice", type=int, default=10, help="niceness added to this process (children inherit)")
    ap.add_argument("--nice-children", type=int, default=0, help="extra niceness for each CLI run")
    ap.add_argument("--methods", default="candidate,shipped,random-init,fpfh,hybrid,hybrid-shipped",
                    help="comma-separated subset of candidate,shipped,random-init,fpfh,hybrid,hybrid-shipped")
    ap.add_argument("--real-data", default=None,
                    help="real pairs folder (default $IGASA_SHARED_DATA or <repo>/../shared/data); 'none' = skip")
    ap.add_argument("--real-kinds", default=None, help="comma-separated kinds (default: indoor,object / outdoor)")
    ap.add_argument("--synth-pairs", type=int, default=40)
    ap.add_argument("--synth-far", type=int, default=16,
                    help="far pairs (outdoor only: scans 20-40 m apart, overlap 0.25-0.5), upright and re-posed "
                         "(the re-posed copies in the decision set); 0 = none")
    ap.add_argument("--synth-objects", type=int, default=16,
                    help="indoor model only: synthetic object pairs (seed --synth-seed + 4), upright and re-posed")
    ap.add_argument("--synth-seed", type=int, default=909090)
    ap.add_argument("--no-synth", action="store_true")
    ap.add_argument("--gate-dir", default=None, help="default training/data_cache/gate_<kind>")
    ap.add_argument("--register", default=None, help="igasa_register (default build-gate/apps/, else newest build*/)")
    ap.add_argument("--synth", default=None, help="igasa_synth (default build-gate/apps/, else newest build*/)")
    venv = os.environ.get("IGASA_PYTHON") or "/root/.cache/igasa/venv/bin/python"
    ap.add_argument("--python", default=venv if os.path.isfile(venv) else sys.executable,
                    help="python with torch, for export.py --random-init (default $IGASA_PYTHON or the venv's)")
    ap.add_argument("--report", default=os.path.join(HERE, "gate_report.md"))
    ap.add_argument("--json-out", default=os.path.join(HERE, "gate_report.json"))
    ap.add_argument("--weights-dir", default=os.path.join(REPO, "weights"))
    ap.add_argument("--log-md", default=os.path.join(HERE, "LOG.md"), help="where --promote records its decision")
    ap.add_argument("--ir-margin", type=float, default=0.005)
    ap.add_argument("--no-cache", action="store_true")
    ap.add_argument("--keep-json", default=None,
                    help="also write each run's full CLI JSON to DIR/<method>/<pair>.json (runs not from the cache)")
    return ap.parse_args(argv)


GATE_HEAD = "## Gate decisions (appended by gate.py --promote)"


def add_gate_entry(text: str, entry: str) -> str:
    """LOG.md text with `entry` (one "- ..." line) as the last line of its "Gate decisions" section, which is
    created at the end when missing; the sections after it (the log goes on past it) stay where they are."""
    entry = entry.rstrip("\n") + "\n"
    start = text.find(GATE_HEAD + "\n")
    if start < 0:
        return text.rstrip("\n") + "\n\n" + GATE_HEAD + "\n" + entry
    end = text.find("\n## ", start + len(GATE_HEAD))
    if end < 0:
        return text.rstrip("\n") + "\n" + entry
    section = text[:end].rstrip("\n") + "\n"
    return section + entry + "\n" + text[end + 1:]


def main(argv=None):
    a = parse_args(argv)
    if a.nice:
        try:
            os.nice(a.nice)
        except OSError:
            pass
    t_start = time.time()
    cand_src = os.path.abspath(a.candidate)
    if not os.path.isfile(cand_src):
        raise SystemExit(f"no candidate file {cand_src}")
    meta, dtypes = read_metadata(cand_src)
    cfg_json = meta.get("igasa.model_config")
    if not cfg_json:
        raise SystemExit(f"{cand_src}: no igasa.model_config metadata")
    cfg = json.loads(cfg_json)
    kind = a.kind if a.kind != "auto" else ("outdoor" if float(cfg["voxel_size"]) >= 0.2 else "indoor")
    if "gate_" in meta.get("igasa.dataset", ""):
        raise SystemExit(f"the candidate's dataset ({meta['igasa.dataset']}) names a gate folder: it was trained on "
                         "held-out pairs and cannot be judged on them")
    gate_dir = os.path.abspath(a.gate_dir or os.path.join(HERE, "data_cache", f"gate_{kind}"))
    os.makedirs(gate_dir, exist_ok=True)

    # Snapshot the candidate (it may be rewritten by a running training job while the gate runs).
    cand_sha = sha256_file(cand_src)
    cand = os.path.join(gate_dir, "weights", f"candidate_{cand_sha[:16]}.safetensors")
    os.makedirs(os.path.dirname(cand), exist_ok=True)
    if not os.path.isfile(cand):
        shutil.copyfile(cand_src, cand + ".tmp")
        os.replace(cand + ".tmp", cand)
    if sha256_file(cand) != cand_sha:
        raise SystemExit(f"{cand_src} changed while it was copied: run the gate again")

    dest_name = f"igasa_{kind}.safetensors"
    shipped = a.shipped or os.path.join(a.weights_dir, dest_name)
    shipped = os.path.abspath(shipped) if os.path.isfile(shipped) else None
    if a.shipped and not shipped:
        raise SystemExit(f"no shipped file {a.shipped}")
    shipped_sha = sha256_file(shipped) if shipped else ""

    register = find_binary(a.register, "igasa_register", ".")
    register_sha = sha256_file(register)
    config_sha = {k: sha256_file(kind_config(k))[:16] for k in KIND_CONFIG}
    wanted = [m.strip() for m in a.methods.split(",") if m.strip()]
    bad = set(wanted) - {"candidate", "shipped", "random-init", "fpfh", "hybrid", "hybrid-shipped"}
    if bad or "candidate" not in wanted:
        raise SystemExit(f"--methods must include candidate; unknown {sorted(bad)}")

    # Random-init twin of the candidate (same config, seed 1).
    rnd = None
    if "random-init" in wanted:
        cfg_hash = hashlib.sha256(cfg_json.encode()).hexdigest()[:16]
        rnd = os.path.join(gate_dir, "weights", f"random_init_seed1_{cfg_hash}.safetensors")
        if not os.path.isfile(rnd):
            with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
                f.write(cfg_json)
                cfg_file = f.name
            try:
                r = subprocess.run([a.python, os.path.join(HERE, "export.py"), "--random-init", "--seed", "1",
                                    "--config", cfg_file, "--out", rnd], capture_output=True, text=True,
                                   env=dict(os.environ, OMP_NUM_THREADS="1"))
            finally:
                os.unlink(cfg_file)
            if r.returncode != 0:
                raise SystemExit(f"export.py --random-init failed:\n{r.stdout}\n{r.stderr}")
            log(r.stdout.strip())
    methods = {"candidate": ("learned", cand)}
    identical = False
    if "shipped" in wanted and shipped:
        if shipped_sha == cand_sha:
            identical = True
        else:
            methods["shipped"] = ("learned", shipped)
    if rnd:
        methods["random-init"] = ("learned", rnd)
    if "fpfh" in wanted:
        methods["fpfh"] = ("fpfh", None)
    if "hybrid" in wanted:
        methods["hybrid"] = ("hybrid", cand)
    if "hybrid-shipped" in wanted and shipped and not identical:
        methods["hybrid-shipped"] = ("hybrid", shipped)

    # ---- pairs
    real_root = None
    if a.real_data != "none":
        cands = [a.real_data] if a.real_data else [os.environ.get("IGASA_SHARED_DATA", ""),
                                                    os.path.join(REPO, "..", "shared", "data")]
        for c in cands:
            if c and os.path.isdir(c):
                real_root = os.path.abspath(c)
                break
        if a.real_data and not real_root:
            raise SystemExit(f"no real-data folder {a.real_data}")
    real_kinds = a.real_kinds.split(",") if a.real_kinds else MODEL_REAL_KINDS[kind]
    reals = real_pairs(real_root, real_kinds) if real_root else []
    if a.limit and len(reals) > a.limit:
        reals = select_limited(sorted(reals, key=lambda p: p.id), a.limit)
    synth_up = []
    if not a.no_synth:
        seeds = training_seeds(os.path.join(HERE, "data_cache"))
        if a.synth_seed in seeds:
            raise SystemExit(f"gate seed {a.synth_seed} is a training pool's seed ({seeds[a.synth_seed]}): "
                             "pick another")
        synth_bin = find_binary(a.synth, "igasa_synth", "synth")
        synth_up = select_limited(ensure_synthetic(a, synth_bin, gate_dir, kind), a.limit)
    synth_rep = [reposed_copy(p, gate_dir, a.synth_seed + 1, int(p.id)) for p in synth_up]
    far = []
    if not a.no_synth and kind in FAR_OVERLAP and a.synth_far > 0:
        if a.synth_seed + 2 in seeds:
            raise SystemExit(f"far-set seed {a.synth_seed + 2} is a training pool's seed: pick another --synth-seed")
        far_up = ensure_far(a, synth_bin, gate_dir, kind)
        far = far_up + [reposed_copy(p, gate_dir, a.synth_seed + 3, int(p.id), "far_reposed") for p in far_up]
    objects = []
    if not a.no_synth and kind in OBJECT_MODELS and a.synth_objects > 0:
        if a.synth_seed + 4 in seeds:
            raise SystemExit(f"object-set seed {a.synth_seed + 4} is a training pool's seed: pick another --synth-seed")
        obj_up = select_limited(ensure_objects(a, synth_bin, gate_dir, kind), a.limit)
        objects = obj_up + [reposed_copy(p, gate_dir, a.synth_seed + 5, int(p.id), "object_reposed") for p in obj_up]
    pairs = reals + synth_up + synth_rep + far + objects
    if not pairs:
        raise SystemExit("no pairs to evaluate")
    log(f"{kind} model; {len(reals)} real, {len(synth_up)} synthetic x 2 poses, {len(far) // 2} far x 2 poses, "
        f"{len(objects) // 2} objects x 2 poses; "
        f"methods {', '.join(methods)}; CLI {register}")

    # ---- runs (cached)
    cache_path = os.path.join(gate_dir, "results.json")
    cache = {}
    if not a.no_cache and os.path.isfile(cache_path):
        try:
            cache = json.load(open(cache_path))
        except ValueError:
            cache = {}
    wsha = {cand: cand_sha, shipped: shipped_sha, rnd: sha256_file(rnd) if rnd else ""}
    pair_sha = {p.key(): p.content_sha() for p in pairs}
    runs = []
    weights_err = False
    cached_runs = 0
    total = len(pairs) * len(methods)
    k = 0
    for p in pairs:
        for m, (features, w) in methods.items():
            k += 1
            key = "|".join([register_sha[:16], features, wsha.get(w, "-")[:16] if w else "-", p.key(),
                            repr(p.voxel), str(a.threads), config_sha[p.kind], pair_sha[p.key()]])
            hit = cache.get(key)
            if hit and hit["status"] == "timeout" and hit.get("timeout_s", 0) < a.timeout:
                hit = None  # a longer limit now: try again
            if hit:
                r = dict(hit)
                r["cached"] = True
                cached_runs += 1
            else:
                r = dict(run_one(a, register, p, features, w), timeout_s=a.timeout)
                j = r.pop("_json", None)
                if a.keep_json and j is not None:
                    # The CLI's whole answer, for studies of fields the report does not carry (validation ratios).
                    d = os.path.join(a.keep_json, m)
                    os.makedirs(d, exist_ok=True)
                    atomic_json(os.path.join(d, p.key().replace("/", "__") + ".json"), j)
                cache[key] = r
                if not a.no_cache and k % 5 == 0:
                    atomic_json(cache_path, cache)
                r = dict(r, cached=False)
            r["success"] = is_success(p, r)
            if m == "candidate" and r["status"] == "weights_error":
                weights_err = True
            runs.append((p, m, r))
            log(f"[{k}/{total}] {p.key():<45} {m:<11} {r['status']:<7} "
                f"{'OK ' if r['success'] else 'bad'} valid={int(r['valid'])} "
                f"RRE {f3(r['rre_deg'], 1):>6} RTE {f3(r['rte'], 3):>6} IR {r['ir']:.3f} "
                f"t {f3(r['time_s'], 1)}{' (cached)' if r['cached'] else ''}")
    if not a.no_cache:
        atomic_json(cache_path, cache)

    # ---- metrics
    method_names = list(methods)
    metrics = {}
    for g, pred in groups_of(pairs) + [("ALL", lambda p: True)]:
        per = {}
        for m in method_names:
            s = summarise([(p, r) for p, mm, r in runs if mm == m and pred(p)])
            if s:
                per[m] = s
        if per:
            metrics[g] = per
    methods_info = {"shipped_identical": identical}
    limited = a.limit > 0
    decision = decide(a, metrics, {**{m: 1 for m in methods}, **methods_info}, weights_err, limited)
    info = {"kind": kind, "date": _dt.datetime.now().strftime("%Y-%m-%d %H:%M"), "git": git_state(),
            "register": show_path(register), "register_sha": register_sha,
            "candidate": show_path(cand_src), "candidate_sha": cand_sha, "candidate_meta": meta,
            "candidate_dtypes": dtypes, "shipped": show_path(shipped) if shipped else None,
            "shipped_sha": shipped_sha, "n_real": len(reals), "real_root": real_root, "real_kinds": real_kinds,
            "n_synth": len(synth_up), "n_far": len(far) // 2, "n_objects": len(objects) // 2, "synth_seed": a.synth_seed, "limit": a.limit, "timeout_s": a.timeout,
            "threads": a.threads, "cached_runs": cached_runs, "total_runs": total, "dest_name": dest_name,
            "elapsed_s": round(time.time() - t_start, 1)}

    # ---- promotion
    if a.promote:
        dest = os.path.join(a.weights_dir, dest_name)
        if decision.get("eligible"):
            os.makedirs(a.weights_dir, exist_ok=True)
            shutil.copyfile(cand, dest + ".tmp")
            os.replace(dest + ".tmp", dest)
            decision["promotion"] = f"PROMOTED: copied to {show_path(dest)} (sha256 {cand_sha[:16]})"
            decision["promoted"] = True
        else:
            decision["promotion"] = f"NOT promoted: {decision.get('why')}"
            decision["promoted"] = False
    md = markdown(info, metrics, method_names, decision)
    md += "\n## Model card entry (for weights/README.md)\n\n" + model_card(info, metrics, decision) + "\n"
    print(md)
    if a.report:
        with open(a.report + ".tmp", "w") as f:
            f.write(md)
        os.replace(a.report + ".tmp", a.report)
    if a.json_out:
        atomic_json(a.json_out, {
            "info": info, "decision": decision, "metrics": metrics,
            "runs": [{"pair": p.key(), "kind": p.kind, "overlap": p.overlap, "class": p.ov_class(), "method": m,
                      **r} for p, m, r in runs]})
    if a.promote and a.log_md:
        entry = (f"- {info['date']} gate `{info['candidate']}` (sha256 {cand_sha[:16]}, iterations "
                 f"{meta.get('igasa.iterations', '?')}) vs {decision['reference']}: "
                 f"{decision['promotion']} [{fmt_score(decision.get('candidate_score'))} vs "
                 f"{fmt_score(decision.get('reference_score'))}; "
                 f"report {show_path(os.path.abspath(a.report)) if a.report else '-'}]\n")
        text = open(a.log_md).read() if os.path.isfile(a.log_md) else "# Training log\n"
        with open(a.log_md + ".tmp", "w") as f:
            f.write(add_gate_entry(text, entry))
        os.replace(a.log_md + ".tmp", a.log_md)
    log(f"done in {time.time() - t_start:.0f} s: {'WINS' if decision.get('wins') else 'does not win'} "
        f"({decision.get('why')})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
