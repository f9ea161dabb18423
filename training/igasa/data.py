"""Point-cloud I/O, pair datasets and the training sample builder (augmentation + preprocessing + ground truth).

Pair layout (the one `igasa_synth` and igasa/procedural.py write, and ../shared/data uses):
    <dir>/<pair>/{src.pcd, tgt.pcd, gt.txt}    gt.txt: 4x4 row-major, maps src into the tgt frame.
Also: 3DMatch-style fragment folders with gt.log, and KITTI odometry (sequences/, poses/).
"""
from __future__ import annotations

import glob
import json
import math
import os
import struct
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import config as C
from . import preprocess as pp
from .geometry import rotation_matrix, uniform_so3  # noqa: F401  (D.rotation_matrix, D.uniform_so3)

# ---------------------------------------------------------------------------------------------------------------
# PCD / PLY / misc readers


def _lzf_decompress(data: bytes, out_len: int) -> bytes:
    """LZF decompression (the PCD binary_compressed codec)."""
    out = bytearray(out_len)
    ip = op = 0
    n = len(data)
    while ip < n:
        ctrl = data[ip]
        ip += 1
        if ctrl < 32:
            ln = ctrl + 1
            out[op:op + ln] = data[ip:ip + ln]
            ip += ln
            op += ln
        else:
            ln = ctrl >> 5
            ref = op - ((ctrl & 0x1F) << 8) - 1
            if ln == 7:
                ln += data[ip]
                ip += 1
            ref -= data[ip]
            ip += 1
            ln += 2
            for _ in range(ln):          # byte-wise: the reference may overlap the output
                out[op] = out[ref]
                op += 1
                ref += 1
    if op != out_len:
        raise ValueError("corrupt LZF stream in PCD")
    return bytes(out)


_PCD_TYPES = {("F", 4): np.float32, ("F", 8): np.float64, ("I", 1): np.int8, ("I", 2): np.int16,
              ("I", 4): np.int32, ("I", 8): np.int64, ("U", 1): np.uint8, ("U", 2): np.uint16,
              ("U", 4): np.uint32, ("U", 8): np.uint64}


def read_pcd(path: str) -> np.ndarray:
    """x, y, z of a PCD file (ascii, binary or binary_compressed) as (N, 3) float32; NaN rows dropped."""
    with open(path, "rb") as f:
        raw = f.read()
    header: Dict[str, List[str]] = {}
    pos = 0
    while True:
        end = raw.index(b"\n", pos)
        line = raw[pos:end].decode("ascii", "replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        header[key.upper()] = vals
        if key.upper() == "DATA":
            break
    fields = header["FIELDS"]
    sizes = [int(s) for s in header.get("SIZE", ["4"] * len(fields))]
    types = header.get("TYPE", ["F"] * len(fields))
    counts = [int(c) for c in header.get("COUNT", ["1"] * len(fields))]
    npts = int(header.get("POINTS", [str(int(header["WIDTH"][0]) * int(header.get("HEIGHT", ["1"])[0]))])[0])
    mode = header["DATA"][0].lower()
    names = []
    dts = []
    for fi, (nm, sz, ty, ct) in enumerate(zip(fields, sizes, types, counts)):
        base = _PCD_TYPES[(ty.upper(), sz)]
        nm = nm if nm != "_" else f"_pad{fi}"
        names.append(nm)
        dts.append((nm, base, (ct,)) if ct > 1 else (nm, base))
    if mode == "ascii":
        txt = raw[pos:].decode("ascii", "replace").split()
        ncols = sum(counts)
        arr = np.asarray(txt[: npts * ncols], dtype=np.float64).reshape(npts, ncols)
        col = {}
        c0 = 0
        for nm, ct in zip(names, counts):
            col[nm] = arr[:, c0]
            c0 += ct
        xyz = np.stack([col["x"], col["y"], col["z"]], 1)
    elif mode == "binary":
        dt = np.dtype(dts)
        rec = np.frombuffer(raw, dtype=dt, count=npts, offset=pos)
        xyz = np.stack([rec["x"], rec["y"], rec["z"]], 1)
    elif mode == "binary_compressed":
        csize, usize = struct.unpack("<II", raw[pos:pos + 8])
        data = _lzf_decompress(raw[pos + 8:pos + 8 + csize], usize)
        # Field-major layout: all values of field 0, then field 1, ...
        col = {}
        off = 0
        for nm, sz, ty, ct in zip(names, sizes, types, counts):
            n_bytes = npts * sz * ct
            col[nm] = np.frombuffer(data, dtype=_PCD_TYPES[(ty.upper(), sz)], count=npts * ct, offset=off)
            off += n_bytes
        xyz = np.stack([col["x"][:npts], col["y"][:npts], col["z"][:npts]], 1)
    else:
        raise ValueError(f"{path}: unsupported PCD DATA {mode}")
    xyz = np.asarray(xyz, dtype=np.float32)
    return np.ascontiguousarray(xyz[np.isfinite(xyz).all(1)])


def write_pcd(path: str, points: np.ndarray) -> None:
    """Binary PCD v0.7 with fields x y z float32."""
    p = np.ascontiguousarray(np.asarray(points, dtype=np.float32).reshape(-1, 3))
    n = p.shape[0]
    head = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
            f"COUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n")
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(head.encode("ascii"))
        f.write(p.astype("<f4").tobytes())
    os.replace(tmp, path)


def read_ply(path: str) -> np.ndarray:
    """Vertices x, y, z of a PLY file (ascii or binary little/big endian) as (N, 3) float32."""
    with open(path, "rb") as f:
        raw = f.read()
    end = raw.index(b"end_header") + len(b"end_header")
    end = raw.index(b"\n", end) + 1
    lines = raw[:end].decode("ascii", "replace").splitlines()
    fmt = "ascii"
    elements = []
    for ln in lines:
        t = ln.split()
        if not t:
            continue
        if t[0] == "format":
            fmt = t[1]
        elif t[0] == "element":
            elements.append([t[1], int(t[2]), []])
        elif t[0] == "property":
            elements[-1][2].append(t[1:])
    tmap = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
            "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
            "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
    if fmt == "ascii":
        body = raw[end:].decode("ascii", "replace").split("\n")
        for name, count, props in elements:
            if name == "vertex":
                pn = [p[-1] for p in props]
                rows = np.asarray([r.split()[: len(pn)] for r in body[:count]], dtype=np.float64)
                return np.ascontiguousarray(rows[:, [pn.index("x"), pn.index("y"), pn.index("z")]].astype(np.float32))
            body = body[count:]
        raise ValueError(f"{path}: no vertex element")
    endian = "<" if fmt == "binary_little_endian" else ">"
    off = end
    for name, count, props in elements:
        if any(p[0] == "list" for p in props):
            if name == "vertex":
                raise ValueError(f"{path}: list properties in vertex element")
            break  # vertices come first in practice; stop at faces
        dt = np.dtype([(p[1], endian + tmap[p[0]]) for p in props])
        if name == "vertex":
            rec = np.frombuffer(raw, dtype=dt, count=count, offset=off)
            xyz = np.stack([rec["x"], rec["y"], rec["z"]], 1).astype(np.float32)
            return np.ascontiguousarray(xyz)
        off += dt.itemsize * count
    raise ValueError(f"{path}: no vertex element")


PACKED_QUANTUM = 0.001  # m: packed clouds keep coordinates to 1 mm, under a tenth of the fragments' noise


def write_packed(path: str, points: np.ndarray, quantum: float = PACKED_QUANTUM) -> None:
    """A cloud as a compact .npz (pack_pool.py): coordinates on a @p quantum grid (m) from their minimum,
    successive differences in file order, one axis after another, zlib-compressed (about 4x smaller than float32
    PCD for voxel-ordered fragments). read_points() reads it back to within quantum / 2 per coordinate."""
    p = np.asarray(points, dtype=np.float64)[:, :3]
    origin = p.min(0) if len(p) else np.zeros(3)
    q = np.round((p - origin) / quantum).astype(np.int64)
    if len(q) and q.max() >= 2**31:
        raise ValueError(f"{path}: the cloud spans more than {quantum * 2**31:g} m at a {quantum:g} m quantum")
    d = np.diff(q, axis=0, prepend=np.zeros((1, 3), np.int64)).astype(np.int32)
    with open(path, "wb") as f:  # a file object: np.savez_compressed would append ".npz" to a bare name
        np.savez_compressed(f, delta=np.ascontiguousarray(d.T), origin=origin, quantum=np.float64(quantum))


def read_packed(path: str) -> np.ndarray:
    with np.load(path) as z:
        q = np.cumsum(z["delta"].T.astype(np.int64), axis=0)
        return np.ascontiguousarray((q * float(z["quantum"]) + z["origin"]).astype(np.float32))


def read_points(path: str) -> np.ndarray:
    ext = os.path.splitext(path)[1].lower()
    if ext == ".pcd":
        return read_pcd(path)
    if ext == ".npz":
        return read_packed(path)
    if ext == ".ply":
        return read_ply(path)
    if ext == ".npy":
        return np.ascontiguousarray(np.load(path)[:, :3].astype(np.float32))
    if ext == ".bin":  # KITTI velodyne: x y z intensity float32
        return np.ascontiguousarray(np.fromfile(path, dtype=np.float32).reshape(-1, 4)[:, :3])
    if ext in (".pth", ".pt"):
        import torch
        obj = torch.load(path, map_location="cpu", weights_only=False)
        arr = obj if not isinstance(obj, dict) else obj.get("points", obj.get("pcd", next(iter(obj.values()))))
        return np.ascontiguousarray(np.asarray(arr)[:, :3].astype(np.float32))
    if ext in (".txt", ".xyz"):
        return np.ascontiguousarray(np.loadtxt(path)[:, :3].astype(np.float32))
    raise ValueError(f"unsupported point file {path}")


def meta_overlap(meta) -> Optional[float]:
    """A pair's overlap as its meta.json states it: `overlap` as a number, or its "src@2v" entry (igasa_synth and
    the shared real pairs); None when absent."""
    o = meta.get("overlap") if isinstance(meta, dict) else None
    if isinstance(o, dict):
        o = o.get("src@2v")
    return float(o) if isinstance(o, (int, float)) and not isinstance(o, bool) else None


def read_meta_overlap(pair_dir: str) -> Optional[float]:
    """meta_overlap of <pair_dir>/meta.json; None when the file is missing or unreadable."""
    path = os.path.join(pair_dir, "meta.json")
    try:
        with open(path, "r", encoding="utf-8") as f:
            return meta_overlap(json.load(f))
    except (OSError, ValueError):
        return None


def read_matrix(path: str) -> np.ndarray:
    m = np.loadtxt(path, dtype=np.float64).reshape(4, 4)
    return project_rigid(m)


def project_rigid(T: np.ndarray) -> np.ndarray:
    """Nearest rigid transform (rotation part projected by SVD; printed gt files have limited precision)."""
    T = np.array(T, dtype=np.float64)
    U, _, Vt = np.linalg.svd(T[:3, :3])
    R = U @ Vt
    if np.linalg.det(R) < 0:
        U[:, -1] *= -1
        R = U @ Vt
    out = np.eye(4)
    out[:3, :3] = R
    out[:3, 3] = T[:3, 3]
    return out


def transform(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return (p.astype(np.float64) @ T[:3, :3].T + T[:3, 3]).astype(np.float32)


# ---------------------------------------------------------------------------------------------------------------
# Pair sources


@dataclass
class PairRef:
    name: str
    src: str                    # file path (or "" when `loader` is used)
    tgt: str
    T: Optional[np.ndarray]     # src -> tgt; None: read from gt_path
    gt_path: str = ""
    object_voxel: float = 0.0   # > 0: an object pair (meta.json kind "object") made for this pipeline voxel (m)

    def load(self, model_voxel: Optional[float] = None):
        """(src, tgt, T). With @p model_voxel (the network's level-0 voxel, m), an object pair is scaled by
        model_voxel / object_voxel, as the C++ runtime scales object clouds (config/object.yaml) before the network."""
        src = read_points(self.src)
        tgt = read_points(self.tgt)
        T = self.T if self.T is not None else read_matrix(self.gt_path)
        if model_voxel and self.object_voxel > 0:
            k = float(model_voxel) / self.object_voxel
            src, tgt, T = src * k, tgt * k, T.copy()
            T[:3, 3] *= k
        return src, tgt, T


def object_voxel_of(pair_dir: str) -> float:
    """The recommended voxel of an object pair (meta.json "kind": "object"), 0 for any other pair or no meta."""
    try:
        with open(os.path.join(pair_dir, "meta.json"), "r", encoding="utf-8") as f:
            m = json.load(f)
    except (OSError, ValueError):
        return 0.0
    if not isinstance(m, dict) or m.get("kind") != "object":
        return 0.0
    v = m.get("voxel")
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 else 0.0


def list_pair_dirs(root: str) -> List[PairRef]:
    """Every <root>/<pair>/ (also one level deeper, <root>/<set>/<pair>/) holding src.pcd, tgt.pcd, gt.txt (or the
    packed src.npz, tgt.npz of pack_pool.py)."""
    out = []
    for gt in sorted(glob.glob(os.path.join(root, "*", "gt.txt")) + glob.glob(os.path.join(root, "*", "*", "gt.txt"))):
        d = os.path.dirname(gt)
        for ext in (".pcd", ".npz"):
            s, t = os.path.join(d, "src" + ext), os.path.join(d, "tgt" + ext)
            if os.path.isfile(s) and os.path.isfile(t):
                out.append(PairRef(os.path.relpath(d, root), s, t, None, gt, object_voxel_of(d)))
                break
    return out


def read_gt_log(path: str) -> List[Tuple[int, int, np.ndarray]]:
    """3DMatch gt.log: blocks of 'i j n' + 4x4. The matrix maps fragment j into fragment i's frame."""
    with open(path) as f:
        toks = [ln.split() for ln in f if ln.strip()]
    out = []
    for b in range(0, len(toks) - 4, 5):
        i, j = int(toks[b][0]), int(toks[b][1])
        T = np.asarray([[float(x) for x in toks[b + r]] for r in range(1, 5)])
        out.append((i, j, project_rigid(T)))
    return out


def list_3dmatch(root: str) -> List[PairRef]:
    """3DMatch fragment layout: <root>/<scene>/cloud_bin_<k>.{ply,pcd,npy,pth} with gt.log either in the scene
    folder or in <root>/<scene>-evaluation/ (the benchmark's layout). A log entry 'i j' gives the pair
    src = fragment j, tgt = fragment i, gt = the matrix (maps j into i)."""
    out = []
    for scene in sorted(d for d in glob.glob(os.path.join(root, "*")) if os.path.isdir(d)):
        if scene.endswith("-evaluation"):
            continue
        log = os.path.join(scene, "gt.log")
        if not os.path.isfile(log):
            log = scene + "-evaluation/gt.log"
        if not os.path.isfile(log):
            continue

        def frag(k):
            for ext in (".ply", ".pcd", ".npy", ".pth"):
                p = os.path.join(scene, f"cloud_bin_{k}{ext}")
                if os.path.isfile(p):
                    return p
            return None

        for i, j, T in read_gt_log(log):
            fi, fj = frag(i), frag(j)
            if fi and fj:
                out.append(PairRef(f"{os.path.basename(scene)}/{j}_{i}", fj, fi, T))
    return out


def _kitti_calib_tr(path: str) -> np.ndarray:
    T = np.eye(4)
    with open(path) as f:
        for ln in f:
            if ln.startswith("Tr:"):
                T[:3, :4] = np.asarray([float(x) for x in ln.split()[1:13]]).reshape(3, 4)
    return T


def list_kitti(root: str, sequences: Sequence[int] = (0, 1, 2, 3, 4, 5), min_dist: float = 10.0) -> List[PairRef]:
    """KITTI odometry (<root>/sequences/<ss>/velodyne/*.bin, calib.txt; <root>/poses/<ss>.txt). Pairs of frames
    at least `min_dist` m apart (each frame with the next such frame). gt (src = frame i -> tgt = frame j) is
    Tr^-1 P_j^-1 P_i Tr from the dataset poses (camera-0 frames, Tr: velodyne -> camera); these poses are noisy at
    the centimetre level, refine with ICP for precise fine-level labels."""
    out = []
    for s in sequences:
        seq = os.path.join(root, "sequences", f"{s:02d}")
        pose_file = os.path.join(root, "poses", f"{s:02d}.txt")
        if not (os.path.isdir(seq) and os.path.isfile(pose_file)):
            continue
        Tr = _kitti_calib_tr(os.path.join(seq, "calib.txt"))
        Tri = np.linalg.inv(Tr)
        P = np.loadtxt(pose_file).reshape(-1, 3, 4)
        poses = np.tile(np.eye(4), (len(P), 1, 1))
        poses[:, :3, :4] = P
        pos = poses[:, :3, 3]
        i = 0
        while i < len(P):
            d = np.linalg.norm(pos[i + 1:] - pos[i], axis=1)
            nxt = np.nonzero(d >= min_dist)[0]
            if not len(nxt):
                break
            j = i + 1 + int(nxt[0])
            T = Tri @ np.linalg.inv(poses[j]) @ poses[i] @ Tr
            f = lambda k: os.path.join(seq, "velodyne", f"{k:06d}.bin")
            if os.path.isfile(f(i)) and os.path.isfile(f(j)):
                out.append(PairRef(f"kitti{s:02d}/{i}_{j}", f(i), f(j), project_rigid(T)))
            i = j
    return out


def list_pairs(root: str, kind: str = "auto") -> List[PairRef]:
    if kind == "pairs" or (kind == "auto" and list_pair_dirs(root)):
        return list_pair_dirs(root)
    if kind == "3dmatch" or (kind == "auto" and glob.glob(os.path.join(root, "*", "gt.log")) +
                             glob.glob(os.path.join(root, "*-evaluation", "gt.log"))):
        return list_3dmatch(root)
    if kind == "kitti" or (kind == "auto" and os.path.isdir(os.path.join(root, "sequences"))):
        return list_kitti(root)
    return []


# ---------------------------------------------------------------------------------------------------------------
# Augmentation


DEFAULT_AUG = {
    "rotation": "so3",       # so3 | yaw | small | none: applied to src and tgt independently
    "small_deg": 30.0,       # 'small': uniform axis, angle U(0, small_deg); 'yaw': roll/pitch U(+-tilt_deg)
    "tilt_deg": 1.0,
    "scale": [0.9, 1.1],     # isotropic scale of both clouds (None = off)
    "jitter": 0.0025,        # uniform +-jitter (m) per coordinate, per point
    "prob": 1.0,             # probability of applying the rotation part
}


def random_rotation(rng, mode: str, aug) -> np.ndarray:
    if mode == "so3":
        return uniform_so3(rng)
    if mode == "yaw":
        t = math.radians(aug.get("tilt_deg", 1.0))
        R = rotation_matrix([0, 0, 1], rng.uniform(-math.pi, math.pi))
        R = R @ rotation_matrix([1, 0, 0], rng.uniform(-t, t)) @ rotation_matrix([0, 1, 0], rng.uniform(-t, t))
        return R
    if mode == "small":
        ax = rng.normal(size=3)
        return rotation_matrix(ax, math.radians(rng.uniform(0, aug.get("small_deg", 30.0))))
    return np.eye(3)


def augment(src, tgt, T, rng: np.random.Generator, aug=None):
    """Random rigid re-posing of both clouds (about their centroids), isotropic scale, jitter; T kept consistent:
    returns (src', tgt', T') with tgt' ~ T' src'."""
    aug = dict(DEFAULT_AUG, **(aug or {}))
    A = np.eye(4)
    B = np.eye(4)
    if aug["rotation"] != "none" and rng.uniform() < aug.get("prob", 1.0):
        for M, P in ((A, src), (B, tgt)):
            R = random_rotation(rng, aug["rotation"], aug)
            c = P.mean(0).astype(np.float64)
            M[:3, :3] = R
            M[:3, 3] = c - R @ c
    s = 1.0
    if aug.get("scale"):
        s = rng.uniform(*aug["scale"])
    S = np.diag([s, s, s, 1.0])
    A, B = S @ A, S @ B
    src2 = transform(A, src)
    tgt2 = transform(B, tgt)
    T2 = B @ T @ np.linalg.inv(A)   # still rigid: the scales cancel in the rotation part
    T2 = project_rigid(T2)
    j = aug.get("jitter", 0.0)
    if j:
        src2 = src2 + rng.uniform(-j, j, size=src2.shape).astype(np.float32)
        tgt2 = tgt2 + rng.uniform(-j, j, size=tgt2.shape).astype(np.float32)
    return src2, tgt2, T2


# ---------------------------------------------------------------------------------------------------------------
# Ground truth for the losses


DEFAULT_GT = {
    "overlap_radius": 2.0,   # x v0: a level-0 point has a GT correspondence within this distance
    "fine_pos": 1.0,         # x v1: positive radius of level-1 correspondences
    "fine_neg": 1.5,         # x v1: negatives beyond this radius (ambiguous band in between)
    "fine_k": 32,            # candidate window: nearest level-1 points of the other cloud around T p
    "fine_max_anchors": 1024,
}


def node_overlap(src: pp.Pyramid, tgt: pp.Pyramid, T: np.ndarray, cfg, radius: float) -> np.ndarray:
    """Patch overlap O (N_ms, N_mt) between minor nodes. Level-0 points belong to the minor node reached through
    the up maps (the hierarchy the fine stage uses). O_ab = (c_ab / |a| + c'_ab / |b|) / 2 where c_ab counts src
    points of patch a whose nearest tgt point (under T) lies within `radius` and in patch b, c'_ab the same from
    tgt to src."""
    m = cfg["minor_level"]
    ps, pt = src.points[0], tgt.points[0]
    a_of = pp.compose_up(src, 0, m)
    b_of = pp.compose_up(tgt, 0, m)
    ns, nt = len(src.points[m]), len(tgt.points[m])
    size_a = np.bincount(a_of, minlength=ns).astype(np.float64)
    size_b = np.bincount(b_of, minlength=nt).astype(np.float64)
    ps_t = transform(T, ps)
    Ti = np.linalg.inv(T)
    pt_s = transform(Ti, pt)
    r2 = radius * radius
    O = np.zeros((ns, nt), dtype=np.float64)
    idx, d = pp.knn(ps_t, pt, 1)
    ok = (idx[:, 0] >= 0) & (d[:, 0] < r2)
    np.add.at(O, (a_of[ok], b_of[idx[ok, 0]]), 1.0 / np.maximum(size_a[a_of[ok]], 1))
    idx2, d2 = pp.knn(pt_s, ps, 1)
    ok2 = (idx2[:, 0] >= 0) & (d2[:, 0] < r2)
    np.add.at(O, (a_of[idx2[ok2, 0]], b_of[ok2]), 1.0 / np.maximum(size_b[b_of[ok2]], 1))
    return (0.5 * O).astype(np.float32)


def _kabsch(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """4x4 rigid transform minimizing |R p + t - q| (float64)."""
    cp, cq = p.mean(0), q.mean(0)
    U, _, Vt = np.linalg.svd((p - cp).T @ (q - cq))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, cq - R @ cp
    return T


def half_turn_poses(src: pp.Pyramid, tgt: pp.Pyramid, T: np.ndarray, radius: float, min_fit: float = 0.5,
                    n_sample: int = 500, iters: int = 10):
    """The ground truth's half-turns that the geometry nearly fits, the wrong poses a low-overlap pair is most
    often registered at (training/LOG.md sessions 19-37): T turned 180 deg about each principal axis of its
    overlap (through the overlap's centroid), pulled in by point-to-point ICP on <= n_sample level-1 source points
    (capture 2 radius), kept when it ends >= 45 deg from T and brings >= min_fit times T's count of those points
    within radius. Level 1 is the fine stage's grid. Returns a list of 4x4 float64 poses (possibly empty)."""
    ps, pt = src.points[1].astype(np.float64), tgt.points[1].astype(np.float64)
    if len(ps) < 10 or len(pt) < 10:
        return []
    step = max(1, len(ps) // n_sample)
    sub = ps[::step][:n_sample]
    r2 = radius * radius

    def near(Tx, cap2):
        q = transform(Tx, sub).astype(np.float64)
        idx, d2 = pp.knn(q, pt, 1)
        ok = (idx[:, 0] >= 0) & (d2[:, 0] < cap2)
        return q, idx[:, 0], ok

    q, _, ok = near(T, r2)
    n_true = int(ok.sum())
    if n_true < 10:
        return []
    Q = q[ok]
    c = Q.mean(0)
    _, vecs = np.linalg.eigh(np.cov((Q - c).T))
    out = []
    for k in range(3):
        a = vecs[:, k]
        F = np.eye(4)
        F[:3, :3] = 2.0 * np.outer(a, a) - np.eye(3)
        F[:3, 3] = c - F[:3, :3] @ c
        Tk = F @ T
        for _ in range(iters):
            _, idx, okk = near(Tk, 4.0 * r2)
            if okk.sum() < 3:
                break
            Tk = _kabsch(transform(Tk, sub[okk]).astype(np.float64), pt[idx[okk]]) @ Tk
        R = Tk[:3, :3] @ T[:3, :3].T
        ang = np.degrees(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
        _, _, okk = near(Tk, r2)
        if ang >= 45.0 and okk.sum() >= min_fit * n_true:
            out.append(Tk)
    return out


def sample_half_turns(sample, cfg, min_fit: float = 0.5):
    """half_turn_poses of a sample at the ground-truth overlap radius, cached on it per min_fit (the loss and the
    metrics of one sample share them)."""
    cache = sample.__dict__.setdefault("_half_turns", {})
    if float(min_fit) not in cache:
        cache[float(min_fit)] = half_turn_poses(sample.src, sample.tgt, sample.T,
                                                DEFAULT_GT["overlap_radius"] * cfg["voxel_size"], min_fit)
    return cache[float(min_fit)]


def flip_negatives(sample, cfg, thr: float, min_fit: float = 0.5) -> np.ndarray:
    """(N_ms, N_mt) bool: node pairs whose patches overlap (O > thr) under one of the ground truth's fitting
    half-turns (sample_half_turns) but not at all under the truth: matches that would vote for the wrong pose.
    Cached on the sample per (thr, min_fit), as the turns are."""
    cache = sample.__dict__.setdefault("_flip_negatives", {})
    key = (float(thr), float(min_fit))
    if key not in cache:
        r = DEFAULT_GT["overlap_radius"] * cfg["voxel_size"]
        neg = np.zeros(sample.overlap.shape, dtype=bool)
        for Tk in sample_half_turns(sample, cfg, min_fit):
            neg |= node_overlap(sample.src, sample.tgt, Tk, cfg, r) > thr
        cache[key] = neg & (sample.overlap <= 0)
    return cache[key]


def fine_candidates(p_src: np.ndarray, p_tgt: np.ndarray, T: np.ndarray, k: int, r_pos: float, r_neg: float,
                    max_anchors: int, rng: np.random.Generator):
    """For level-1 src points with a GT match: the k nearest tgt level-1 points around T p, positive mask
    (d < r_pos), valid mask (positives and d > r_neg). Returns (anchor idx (A,), cand (A, k), pos (A, k),
    valid (A, k))."""
    k = min(k, len(p_tgt))
    q = transform(T, p_src)
    idx, d2 = pp.knn(q, p_tgt, k)
    pos = (idx >= 0) & (d2 < r_pos * r_pos)
    neg = (idx >= 0) & (d2 > r_neg * r_neg)
    keep = np.nonzero(pos.any(1) & neg.any(1))[0]
    if len(keep) > max_anchors:
        keep = np.sort(rng.choice(keep, max_anchors, replace=False))
    cand = np.where(idx[keep] >= 0, idx[keep], 0)
    return keep.astype(np.int64), cand.astype(np.int64), pos[keep], (pos | neg)[keep]


@dataclass
class Sample:
    name: str
    src: pp.Pyramid
    tgt: pp.Pyramid
    T: np.ndarray                   # src -> tgt, float64
    overlap: np.ndarray             # (N_ms, N_mt)
    fine_st: tuple                  # fine_candidates(src -> tgt)
    fine_ts: tuple                  # fine_candidates(tgt -> src)
    raw_sizes: tuple = (0, 0)


def crop_pair(p0s: np.ndarray, p0t: np.ndarray, T: np.ndarray, n: int, rng: np.random.Generator,
              overlap_radius: float = 0.1):
    """Training-time bound on the cost: if a level-0 cloud has more than n points, keep its n points nearest to
    one centre drawn among the overlapping points (the same world point for both clouds). Cropping level-0 points
    keeps the voxel grid (and so the density) of the full cloud."""
    if n <= 0 or (len(p0s) <= n and len(p0t) <= n):
        return p0s, p0t
    idx, d2 = pp.knn(transform(T, p0s), p0t, 1)
    ov = np.nonzero((idx[:, 0] >= 0) & (d2[:, 0] < overlap_radius ** 2))[0]
    i = int(rng.choice(ov)) if len(ov) else int(rng.integers(len(p0s)))
    cs = p0s[i:i + 1]
    ct = transform(T, cs)
    out = []
    for P, c in ((p0s, cs), (p0t, ct)):
        if len(P) > n:
            keep, _ = pp.knn(c, P, n)
            P = np.ascontiguousarray(P[np.sort(keep[0][keep[0] >= 0])])
        out.append(P)
    return out[0], out[1]


def self_pair(cloud: np.ndarray):
    """A pair of one cloud with itself (src, copy, identity ground truth). make_sample() re-poses the two copies
    independently and voxelizes each on its own grid, so such a pair asks for descriptors that do not depend on
    the pose of the voxel grid: what `learned.ensemble` buys at inference by averaging over re-voxelized copies."""
    return cloud, np.array(cloud, dtype=np.float32, copy=True), np.eye(4)


def make_sample(src_raw, tgt_raw, T, cfg, rng: np.random.Generator, aug=None, gt=None, name="",
                crop_points: int = 0) -> Sample:
    gt = dict(DEFAULT_GT, **(gt or {}))
    if aug is not False:
        src_raw, tgt_raw, T = augment(src_raw, tgt_raw, T, rng, aug)
    p0s, p0t = pp.level0(src_raw, cfg), pp.level0(tgt_raw, cfg)
    p0s, p0t = crop_pair(p0s, p0t, T, crop_points, rng, gt["overlap_radius"] * cfg["voxel_size"])
    ps = pp.build_pyramid(p0s, cfg, is_level0=True)
    pt = pp.build_pyramid(p0t, cfg, is_level0=True)
    v0, v1 = cfg["voxel_size"], C.voxel(cfg, 1)
    O = node_overlap(ps, pt, T, cfg, gt["overlap_radius"] * v0)
    fst = fine_candidates(ps.points[1], pt.points[1], T, gt["fine_k"], gt["fine_pos"] * v1, gt["fine_neg"] * v1,
                          gt["fine_max_anchors"], rng)
    fts = fine_candidates(pt.points[1], ps.points[1], np.linalg.inv(T), gt["fine_k"], gt["fine_pos"] * v1,
                          gt["fine_neg"] * v1, gt["fine_max_anchors"], rng)
    return Sample(name, ps, pt, T, O, fst, fts, (len(src_raw), len(tgt_raw)))


def prepare_pair(ref: PairRef, cfg, rng: np.random.Generator, aug=None, p_self: float = 0.0,
                 crop_points: int = 0) -> Sample:
    """The training sample of one drawn pair: loaded at the model's scale, with probability @p p_self replaced
    by its src cloud against itself (the draw is made only when enabled, so runs without it keep their data
    trajectory), augmented and prepared from @p rng."""
    s, t, T = ref.load(cfg["voxel_size"])
    name = ref.name
    if p_self > 0 and rng.uniform() < p_self:
        s, t, T = self_pair(s)
        name = ref.name + "#self"
    return make_sample(s, t, T, cfg, rng, aug, name=name, crop_points=crop_points)


class PairPool:
    """Training pairs drawn from a directory pool (re-scanned every epoch so a running generator can add pairs).
    The order is a seeded permutation per epoch; (epoch, position) is the resumable state."""

    def __init__(self, roots: Sequence[str], kind: str = "auto", exclude: Sequence[str] = (), seed: int = 0,
                 on_growth=None):
        self.roots = list(roots)
        self.on_growth = on_growth  # called with (pairs, epoch) when a re-scan finds more pairs than the last
        self.kind = kind
        self.exclude = set(exclude)
        self.seed = seed
        self.epoch = 0
        self.pos = 0
        self._order: List[PairRef] = []
        self._rescan()

    def _scan(self) -> List[PairRef]:
        refs = []
        for r in self.roots:
            refs += [p for p in list_pairs(r, self.kind) if p.name not in self.exclude]
        return refs

    def _rescan(self):
        refs = self._scan()
        if not refs:
            raise RuntimeError(f"no training pairs under {self.roots}")
        if self._order and len(refs) > len(self._order) and self.on_growth:
            self.on_growth(len(refs), self.epoch)
        perm = np.random.default_rng((self.seed, self.epoch)).permutation(len(refs))
        self._order = [refs[i] for i in perm]

    def __len__(self):
        return len(self._order)

    def next(self) -> PairRef:
        if self.pos >= len(self._order):
            self.epoch += 1
            self.pos = 0
            self._rescan()
        ref = self._order[self.pos]
        self.pos += 1
        return ref

    def state(self):
        return {"epoch": self.epoch, "pos": self.pos}

    def restore(self, st):
        self.epoch, self.pos = int(st["epoch"]), int(st["pos"])
        self._rescan()
