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


@pytest.mark.parametrize("factor", [2, 3])
@pytest.mark.parametrize("modes", [dict(gse_mode="exact", rpe_mode="exact"), dict()])
def test_widened_network_computes_the_same(pair, factor, modes):
    cfg, S, T = pair
    m = _perturbed(2, cfg)
    sd, wcfg = W.widen_state_dict(m.state_dict(), m.cfg, factor, seed=4)
    assert wcfg["hidden_dim"] == factor * cfg["hidden_dim"] and wcfg["coarse_dim"] == factor * cfg["coarse_dim"]
    wide = Mo.IGASA(wcfg)
    wide.load_state_dict(sd)
    a, b = _outputs(m, S, T, **modes), _outputs(wide, S, T, **modes)
    for x, y in zip(a, b):
        assert (x - y).abs().max() < 2e-4
    # a model widened without the query rescale would not (the test can fail)
    bad = {k: (v * factor ** 0.5 if k.endswith(("sgira.q.weight", "sgira.q.bias")) else v) for k, v in sd.items()}
    wide.load_state_dict(bad)
    assert (_outputs(wide, S, T, **modes)[0] - a[0]).abs().max() > 1e-3


def test_copies_get_different_gradients(pair):
    cfg, S, T = pair
    m = _perturbed(3, cfg)
    sd, wcfg = W.widen_state_dict(m.state_dict(), m.cfg, 2, seed=0)
    wide = Mo.IGASA(wcfg)
    wide.load_state_dict(sd)
    o = wide(S, T)
    (o["src"]["phi"] @ o["tgt"]["phi"].t()).pow(2).sum().backward()
    gw = wide.hcla.in_proj_minor.weight.grad
    assert (gw[0::2] - gw[1::2]).abs().max() > 1e-6 * gw.abs().max()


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
