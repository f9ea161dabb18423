"""training/widen.py: the widened network computes what the original computes, and its copies can drift apart."""
import numpy as np
import pytest
import torch

import widen as W
from igasa import config as C
from igasa import export as X
from igasa import model as Mo
from igasa import preprocess as pp
from igasa import procedural


@pytest.fixture(scope="module")
def pair():
    rng = np.random.default_rng(5)
    src, tgt, _, _ = procedural.make_pair(rng)
    cfg = C.load("tiny_lrf")
    return cfg, Mo.pyramid_to_torch(pp.build_pyramid(src, cfg)), Mo.pyramid_to_torch(pp.build_pyramid(tgt, cfg))


def _outputs(model, S, T, **kw):
    with torch.no_grad():
        o = model(S, T, **kw)
    return o["src"]["phi"] @ o["tgt"]["phi"].t(), o["src"]["delta"], o["tgt"]["delta"]


def _perturbed(seed, cfg):
    # a random-init model whose norms, gates and SAIGA terms are not at their init values (those are symmetric)
    m = Mo.IGASA(cfg, seed=seed)
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for k, p in m.named_parameters():
            if not k.startswith("backbone."):
                p.add_(torch.randn(p.shape, generator=g) * 0.2)
    return m


def _widened(m, factor, **kw):
    sd, wcfg = W.widen_state_dict(m.state_dict(), m.cfg, factor, **kw)
    wide = Mo.IGASA(wcfg)
    wide.load_state_dict(sd)
    return wide, sd, wcfg


@pytest.mark.parametrize("factor", [2, 3])
@pytest.mark.parametrize("modes", [dict(gse_mode="exact", rpe_mode="exact"), dict()])
def test_widened_network_computes_the_same(pair, factor, modes):
    cfg, S, T = pair
    m = _perturbed(2, cfg)
    wide, sd, wcfg = _widened(m, factor, seed=4)
    assert wcfg["hidden_dim"] == factor * cfg["hidden_dim"] and wcfg["coarse_dim"] == factor * cfg["coarse_dim"]
    a, b = _outputs(m, S, T, **modes), _outputs(wide, S, T, **modes)
    for x, y in zip(a, b):
        assert (x - y).abs().max() < 2e-4
    # a model widened without the query rescale would not (the test can fail)
    bad = {k: (v * factor ** 0.5 if k.endswith(("sgira.q.weight", "sgira.q.bias")) else v) for k, v in sd.items()}
    wide.load_state_dict(bad)
    assert (_outputs(wide, S, T, **modes)[0] - a[0]).abs().max() > 1e-3


def _copy_grads(pair, tie_noise):
    cfg, S, T = pair
    m = _perturbed(3, cfg)
    wide, _, _ = _widened(m, 2, seed=0, tie_noise=tie_noise)
    o = wide(S, T)
    (o["src"]["phi"] @ o["tgt"]["phi"].t()).pow(2).sum().backward()
    old = dict(m.named_parameters())
    out = {}
    for k, p in wide.named_parameters():
        if p.dim() == 2 and p.shape[0] == 2 * old[k].shape[0]:     # row-copied tensors
            g = p.grad
            out[k] = float((g[0::2] - g[1::2]).abs().max() / g.abs().max().clamp(min=1e-30))
    return out


def test_copies_train_apart_only_with_tie_noise(pair):
    plain = _copy_grads(pair, 0.0)
    tied = {k for k in plain if W._TIED.search(k)}
    assert "hcla.sgira.q.weight" in tied and "coarse_proj.weight" in tied and "blocks.0.self.p.weight" in tied
    for k, d in plain.items():   # the split unties everything but the dot-product copies, which stay tied
        if k in tied:
            assert d < 1e-5, k
        else:
            assert d > 1e-4, k
    noisy = _copy_grads(pair, 0.01)
    assert all(d > 1e-4 for d in noisy.values()), {k: d for k, d in noisy.items() if d <= 1e-4}


def test_tie_noise_changes_the_outputs_little(pair):
    cfg, S, T = pair
    m = _perturbed(2, cfg)
    wide, _, _ = _widened(m, 2, seed=4, tie_noise=0.01)
    a, b = _outputs(m, S, T), _outputs(wide, S, T)
    assert 1e-6 < float((a[0] - b[0]).abs().max()) < 0.05


def test_file_round_trip_and_refusals(tmp_path):
    cfg = C.load("tiny_lrf")
    m = _perturbed(1, cfg)
    src = str(tmp_path / "a.safetensors")
    X.export_weights(src, m.state_dict(), cfg, dataset="unit", iterations=7)
    out = str(tmp_path / "b.safetensors")
    assert W.main(["--weights", src, "--out", out, "--factor", "2"]) == 0
    sd, meta, wcfg = X.load_weights(out, Mo.IGASA(dict(cfg, hidden_dim=64, coarse_dim=32)))
    assert wcfg["hidden_dim"] == 64 and meta["igasa.iterations"] == "7"
    with pytest.raises(ValueError):
        W.widen_state_dict(m.state_dict(), cfg, 0)
    bad = dict(m.state_dict())
    bad.pop("coarse_proj.bias")
    with pytest.raises(X.WeightsError):
        W.widen_state_dict(bad, cfg, 2)
