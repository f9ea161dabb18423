"""Readers (PCD ascii/binary/binary_compressed, PLY, gt.log), augmentation and ground truth."""
import os
import struct

import numpy as np
import pytest

from igasa import config as C
from igasa import data as D
from igasa import losses as Lo
from igasa import preprocess as pp


def _lzf_literals(b: bytes) -> bytes:
    out = bytearray()
    for i in range(0, len(b), 32):
        chunk = b[i:i + 32]
        out.append(len(chunk) - 1)
        out += chunk
    return bytes(out)


def _write_pcd(path, pts, mode, extra_field=True):
    n = len(pts)
    fields = "x y z intensity" if extra_field else "x y z"
    cols = np.hstack([pts, np.arange(n, dtype=np.float32)[:, None]]) if extra_field else pts
    k = cols.shape[1]
    head = (f"# test\nVERSION 0.7\nFIELDS {fields}\nSIZE {' '.join(['4'] * k)}\nTYPE {' '.join(['F'] * k)}\n"
            f"COUNT {' '.join(['1'] * k)}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {mode}\n")
    with open(path, "wb") as f:
        f.write(head.encode())
        if mode == "ascii":
            f.write("\n".join(" ".join(f"{v:.9g}" for v in r) for r in cols).encode())
        elif mode == "binary":
            f.write(cols.astype("<f4").tobytes())
        else:
            raw = np.ascontiguousarray(cols.T).astype("<f4").tobytes()   # field-major
            comp = _lzf_literals(raw)
            f.write(struct.pack("<II", len(comp), len(raw)) + comp)


@pytest.mark.parametrize("mode", ["ascii", "binary", "binary_compressed"])
def test_pcd_modes(tmp_path, mode):
    pts = np.random.default_rng(0).normal(size=(57, 3)).astype(np.float32)
    p = str(tmp_path / "a.pcd")
    _write_pcd(p, pts, mode)
    assert np.allclose(D.read_pcd(p), pts, atol=1e-6)


def test_pcd_writer_roundtrip_and_nan(tmp_path):
    pts = np.random.default_rng(1).normal(size=(40, 3)).astype(np.float32)
    pts[5] = np.nan
    p = str(tmp_path / "b.pcd")
    D.write_pcd(p, pts)
    got = D.read_pcd(p)
    assert got.shape == (39, 3) and np.array_equal(got, np.delete(pts, 5, 0))


def test_lzf_backreference():
    # "abcabcabcabc": 3 literals, then a back-reference of length 9 at distance 3
    comp = bytes([2]) + b"abc" + bytes([(7 << 5) | 0, 9 - 2 - 7, 2])
    assert D._lzf_decompress(comp, 12) == b"abcabcabcabc"


def test_ply_binary(tmp_path):
    pts = np.random.default_rng(2).normal(size=(20, 3)).astype(np.float32)
    p = str(tmp_path / "c.ply")
    with open(p, "wb") as f:
        f.write(b"ply\nformat binary_little_endian 1.0\nelement vertex 20\nproperty float x\nproperty float y\n"
                b"property float z\nproperty uchar red\nend_header\n")
        rec = np.zeros(20, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1")])
        rec["x"], rec["y"], rec["z"] = pts.T
        f.write(rec.tobytes())
    assert np.array_equal(D.read_ply(p), pts)


def test_3dmatch_layout(tmp_path):
    scene = tmp_path / "kitchen"
    scene.mkdir()
    rng = np.random.default_rng(3)
    a = rng.uniform(size=(300, 3)).astype(np.float32)
    R = D.rotation_matrix([0, 0, 1], 0.3)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, [0.1, 0.2, 0.3]
    b = D.transform(np.linalg.inv(T), a)          # fragment 1 seen in its own frame; T maps it into fragment 0
    D.write_pcd(str(scene / "cloud_bin_0.pcd"), a)
    D.write_pcd(str(scene / "cloud_bin_1.pcd"), b)
    with open(scene / "gt.log", "w") as f:
        f.write("0\t1\t2\n" + "\n".join("\t".join(f"{v:.12f}" for v in r) for r in T) + "\n")
    refs = D.list_pairs(str(tmp_path))
    assert len(refs) == 1
    src, tgt, Tg = refs[0].load()
    assert np.abs(D.transform(Tg, src) - tgt).max() < 1e-5


def test_augment_keeps_ground_truth():
    rng = np.random.default_rng(4)
    src = rng.uniform(size=(500, 3)).astype(np.float32) * 3
    T = np.eye(4)
    T[:3, :3] = D.uniform_so3(rng)
    T[:3, 3] = [1, -2, 0.5]
    tgt = D.transform(T, src)
    for mode in ("so3", "yaw", "small", "none"):
        s2, t2, T2 = D.augment(src, tgt, T, rng, {"rotation": mode, "jitter": 0.0})
        assert np.abs(D.transform(T2, s2) - t2).max() < 1e-4
        assert np.allclose(T2[:3, :3] @ T2[:3, :3].T, np.eye(3), atol=1e-9)
    s2, t2, T2 = D.augment(src, tgt, T, rng, {"rotation": "yaw", "scale": [1.1, 1.1], "jitter": 0.0})
    assert np.linalg.norm(s2[0] - s2[1]) == pytest.approx(1.1 * np.linalg.norm(src[0] - src[1]), rel=1e-5)


def test_overlap_labels_identical_clouds():
    rng = np.random.default_rng(5)
    src = rng.uniform(0, 3, size=(20000, 3)).astype(np.float32)
    src[:, 2] *= 0.05
    cfg = C.load("tiny")
    smp = D.make_sample(src, src.copy(), np.eye(4), cfg, rng, aug=False)
    O = smp.overlap
    assert O.shape[0] == O.shape[1]
    assert np.allclose(np.diag(O), 1.0, atol=1e-6)      # each patch fully overlaps itself
    pos, w, neg = Lo.coarse_labels(O, 0.1, "mutual")
    assert (np.nonzero(pos)[0] == np.nonzero(pos)[1]).all() and pos.sum() == len(O)
    a, cand, p, valid = smp.fine_st
    assert len(a) > 0 and p.any(1).all() and (p <= valid).all()


def test_self_pair_is_one_cloud_on_two_voxel_grids():
    rng = np.random.default_rng(6)
    cloud = rng.uniform(0, 3, size=(20000, 3)).astype(np.float32)
    cloud[:, 2] *= 0.05
    s, t, T = D.self_pair(cloud)
    assert np.array_equal(T, np.eye(4)) and t is not s and np.array_equal(s, t)
    cfg = C.load("tiny")
    smp = D.make_sample(s, t, T, cfg, rng, aug={"rotation": "so3", "jitter": 0.0})
    assert not np.allclose(smp.T[:3, :3], np.eye(3), atol=1e-3)    # the copies were posed apart
    p0s, p0t = smp.src.points[0], smp.tgt.points[0]
    mapped = D.transform(smp.T, p0s)
    idx, d2 = pp.knn(mapped, p0t, 1)
    v0 = cfg["voxel_size"]
    # the grids differ (voxel centroids do not coincide) but every point has a partner within a voxel
    assert np.median(np.sqrt(d2[:, 0])) > 1e-3 * v0 and np.sqrt(d2[:, 0]).max() < 1.5 * v0
    # patches of the two grids split the surface differently, yet each is covered (the src-side half of O_ab sums
    # to 1 over b) and most get a mutual coarse positive
    assert smp.overlap.sum(1).min() >= 0.5 - 1e-5
    pos, _, _ = Lo.coarse_labels(smp.overlap, 0.1, "mutual")
    assert pos.any(1).mean() > 0.6
    a, cand, p, valid = smp.fine_st
    assert len(a) > 0.5 * len(smp.src.points[1]) and p.any(1).all()


def test_meta_overlap_forms(tmp_path):
    # igasa_synth and the shared real pairs write a dict (src@2v); a plain number is accepted; anything else is None.
    assert D.meta_overlap({"overlap": {"src@2v": 0.25, "tgt@2v": 0.1}}) == 0.25
    assert D.meta_overlap({"overlap": 0.4}) == 0.4
    assert D.meta_overlap({"overlap": {"tgt@2v": 0.1}}) is None
    assert D.meta_overlap({"overlap": True}) is None
    assert D.meta_overlap({}) is None
    (tmp_path / "meta.json").write_text('{"overlap": {"src@2v": 0.125}}')
    assert D.read_meta_overlap(str(tmp_path)) == 0.125
    (tmp_path / "meta.json").write_text("{not json")
    assert D.read_meta_overlap(str(tmp_path)) is None
    assert D.read_meta_overlap(str(tmp_path / "missing")) is None


def test_object_pairs_are_scaled_to_the_model_voxel_on_load(tmp_path):
    """An object pair (meta kind "object", voxel 0.005) loads at model scale: clouds and gt translation times
    model_voxel / 0.005, rotation unchanged; other pairs and a load without model voxel are untouched."""
    import json
    rng = np.random.default_rng(3)
    R = D.uniform_so3(rng)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, [0.01, -0.02, 0.03]
    src = rng.uniform(-0.1, 0.1, (50, 3)).astype(np.float32)
    for name, kind in (("obj", "object"), ("room", "indoor")):
        d = tmp_path / name / "000000"
        d.mkdir(parents=True)
        D.write_pcd(str(d / "src.pcd"), src)
        D.write_pcd(str(d / "tgt.pcd"), D.transform(T, src).astype(np.float32))
        np.savetxt(str(d / "gt.txt"), T)
        (d / "meta.json").write_text(json.dumps({"kind": kind, "voxel": 0.005}))
    (obj,) = D.list_pair_dirs(str(tmp_path / "obj"))
    (room,) = D.list_pair_dirs(str(tmp_path / "room"))
    assert obj.object_voxel == 0.005 and room.object_voxel == 0.0
    s, t, Ts = obj.load(0.05)
    np.testing.assert_allclose(s, 10.0 * src, rtol=1e-5)
    np.testing.assert_allclose(Ts[:3, :3], R, atol=1e-9)
    np.testing.assert_allclose(Ts[:3, 3], 10.0 * T[:3, 3], atol=1e-9)
    np.testing.assert_allclose(D.transform(Ts, s), t, atol=1e-4)   # still the pair's gt at the new scale
    s0, _, T0 = obj.load()
    np.testing.assert_allclose(s0, src) and np.testing.assert_allclose(T0, T)
    s1, _, T1 = room.load(0.05)
    np.testing.assert_allclose(s1, src)
    np.testing.assert_allclose(T1, T, atol=1e-12)
