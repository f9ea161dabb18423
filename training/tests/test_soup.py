"""Weight averaging (training/soup.py): the coefficients' mean of the tensors, checked configurations."""
import pytest
import torch

import soup as S
from igasa import config as C
from igasa import export as X
from igasa.model import IGASA


def _write(tmp_path, name, seed, cfg):
    p = str(tmp_path / name)
    X.export_weights(p, IGASA(cfg, seed=seed).state_dict(), cfg, dataset="unit", iterations=seed, sha="abc")
    return p


def test_weighted_mean_of_tensors(tmp_path):
    cfg = C.load("tiny")
    a, b = _write(tmp_path, "a.safetensors", 1, cfg), _write(tmp_path, "b.safetensors", 2, cfg)
    out = str(tmp_path / "s.safetensors")
    meta = S.soup([a, b], [3.0, 1.0], out, fp16=False)
    sa, _, _ = X.load_weights(a)
    sb, _, _ = X.load_weights(b)
    so, meta2, cfg2 = X.load_weights(out, IGASA(cfg))
    assert cfg2 == cfg and meta2 == meta
    assert meta["igasa.iterations"] == "2"
    assert "soup" in meta["igasa.dataset"]
    differ = 0
    for k in sa:
        assert torch.allclose(so[k], 0.75 * sa[k] + 0.25 * sb[k], atol=1e-6), k
        differ += int(not torch.equal(sa[k], sb[k]))
    assert differ > 0  # the two ingredients are different networks


def test_one_file_soup_is_the_file(tmp_path):
    cfg = C.load("tiny")
    a = _write(tmp_path, "a.safetensors", 4, cfg)
    out = str(tmp_path / "s.safetensors")
    S.soup([a], None, out, fp16=False)
    sa, _, _ = X.load_weights(a)
    so, _, _ = X.load_weights(out)
    assert all(torch.equal(sa[k], so[k]) for k in sa)


def test_rejects_mixed_configurations_and_bad_coefficients(tmp_path):
    cfg = C.load("tiny")
    other = dict(cfg)
    other["voxel_size"] = cfg["voxel_size"] * 2
    a = _write(tmp_path, "a.safetensors", 1, cfg)
    b = _write(tmp_path, "b.safetensors", 1, C.validate(other))
    out = str(tmp_path / "s.safetensors")
    with pytest.raises(X.WeightsError):
        S.soup([a, b], None, out)
    with pytest.raises(ValueError):
        S.soup([a, a], [1.0], out)
    with pytest.raises(ValueError):
        S.soup([a, a], [1.0, -1.0], out)
    assert S.main(["--weights", a, b, "--out", out]) == 2
