"""pack_pool: a size-capped, voxelized subset of pair pools that train.py reads like any pool."""
import os

import numpy as np

import pack_pool
from igasa import data as D
from igasa import preprocess as pp
from igasa import procedural


def test_pack_is_capped_voxelized_and_keeps_ground_truth(tmp_path):
    a, b, out = str(tmp_path / "a"), str(tmp_path / "b"), str(tmp_path / "out")
    procedural.generate(a, 3, seed=1)
    procedural.generate(b, 2, seed=2)
    n_all, used_all = pack_pool.pack([a, b], out, 1000.0, 0.05, fmt="pcd")
    assert n_all == 5
    refs = D.list_pair_dirs(out)
    names = [r.name for r in refs]
    assert sum(x.startswith("a_") for x in names) == 3 and sum(x.startswith("b_") for x in names) == 2
    src_by_name = {r.name: r for r in D.list_pair_dirs(a)}
    for r in refs:
        if not r.name.startswith("a_"):
            continue
        s, t, T = r.load()
        s0, t0, T0 = src_by_name[r.name[2:]].load()
        np.testing.assert_allclose(T, T0, atol=1e-12)
        np.testing.assert_allclose(s, pp.voxel_downsample(s0, 0.05), atol=1e-6)
        assert len(s) < len(s0)
    # a budget of about two pairs' worth stops early, taking the pools in turn
    out2 = str(tmp_path / "out2")
    n2, used2 = pack_pool.pack([a, b], out2, 2.5 * used_all / n_all / 2**20, 0.05, fmt="pcd")
    assert 1 <= n2 < n_all and used2 <= 2.5 * used_all / n_all
    names2 = sorted(r.name for r in D.list_pair_dirs(out2))
    assert names2[0].startswith("a_") and (n2 < 2 or any(x.startswith("b_") for x in names2))
    assert os.path.isfile(os.path.join(out2, names2[0], "packed.json"))
    on_disk = sum(os.path.getsize(os.path.join(dp, f)) for dp, _, fs in os.walk(out2) for f in fs)
    assert on_disk == used2


def test_packed_format_is_compact_and_within_half_a_quantum(tmp_path):
    a, out_pcd, out_npz = str(tmp_path / "a"), str(tmp_path / "pcd"), str(tmp_path / "npz")
    procedural.generate(a, 2, seed=4)
    n1, used_pcd = pack_pool.pack([a], out_pcd, 1000.0, 0.025, fmt="pcd")
    n2, used_npz = pack_pool.pack([a], out_npz, 1000.0, 0.025)
    assert n1 == n2 == 2 and used_npz < 0.5 * used_pcd
    for rp, rn in zip(D.list_pair_dirs(out_pcd), D.list_pair_dirs(out_npz)):
        assert rn.src.endswith("src.npz") and rp.name == rn.name
        sp, tp, Tp = rp.load()
        sn, tn, Tn = rn.load()
        np.testing.assert_array_equal(Tp, Tn)
        assert sp.shape == sn.shape and tp.shape == tn.shape
        assert np.abs(sp - sn).max() <= D.PACKED_QUANTUM / 2 + 1e-6
        assert np.abs(tp - tn).max() <= D.PACKED_QUANTUM / 2 + 1e-6
    # a cloud far from the origin and an empty one round-trip too
    far = np.array([[1000.0, -2000.0, 5.0], [1000.5, -1999.25, 4.0]])
    D.write_packed(str(tmp_path / "far.npz"), far)
    np.testing.assert_allclose(D.read_points(str(tmp_path / "far.npz")), far, atol=D.PACKED_QUANTUM / 2 + 1e-4)
    D.write_packed(str(tmp_path / "empty.npz"), np.zeros((0, 3)))
    assert D.read_points(str(tmp_path / "empty.npz")).shape == (0, 3)
