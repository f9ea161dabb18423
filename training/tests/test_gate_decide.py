"""gate.py's decision: a candidate that beats the shipped file on the decision set still loses when it registers
fewer real pairs, or confirms more wrong poses on them or on the decision set, or leaves the default path (hybrid)
with fewer successes or more confirmed wrong poses there than the shipped file's hybrid."""
from types import SimpleNamespace

import gate as G

D = "DECISION SET (real + synth reposed)"


def metrics(cand_ds, ref_ds, cand_real, ref_real):
    def m(s, ir, fv=0):
        return {"successes": s, "ir": ir, "false_valid": fv}
    return {D: {"candidate": m(*cand_ds), "shipped": m(*ref_ds), "random-init": m(5, 0.03)},
            "real: all": {"candidate": m(cand_real[0], 0.3, cand_real[1]), "shipped": m(ref_real[0], 0.3, ref_real[1]),
                          "random-init": m(0, 0.03)}}


ARGS = SimpleNamespace(ir_margin=0.005, allow_limited_promote=False)
METHODS = {"candidate": 1, "shipped": 1, "random-init": 1}


def test_a_win_on_the_decision_set_with_the_real_pairs_held_wins():
    d = G.decide(ARGS, metrics((32, 0.26), (30, 0.23), (4, 0), (4, 0)), METHODS, False, False)
    assert d["wins"] and d["eligible"]


def test_a_lost_real_pair_or_a_real_false_valid_loses():
    lost = G.decide(ARGS, metrics((32, 0.26), (30, 0.23), (3, 1), (4, 0)), METHODS, False, False)
    assert not lost["wins"] and "real pairs" in lost["why"]
    fv = G.decide(ARGS, metrics((32, 0.26), (30, 0.23), (4, 1), (4, 0)), METHODS, False, False)
    assert not fv["wins"] and "false valid" in fv["why"]


def test_more_false_valids_on_the_decision_set_loses():
    more = G.decide(ARGS, metrics((30, 0.255, 3), (30, 0.228, 1), (4, 0), (4, 0)), METHODS, False, False)
    assert not more["wins"] and "decision set" in more["why"]
    level = G.decide(ARGS, metrics((30, 0.255, 1), (30, 0.228, 1), (4, 0), (4, 0)), METHODS, False, False)
    assert level["wins"]


def test_a_default_path_made_worse_loses():
    def with_hybrid(h, hs):
        m = metrics((31, 0.244, 0), (30, 0.228, 0), (4, 0), (4, 0))
        m[D]["hybrid"] = {"successes": h[0], "ir": 0.24, "false_valid": h[1]}
        m[D]["hybrid-shipped"] = {"successes": hs[0], "ir": 0.23, "false_valid": hs[1]}
        return m
    more_fv = G.decide(ARGS, with_hybrid((32, 1), (32, 0)), METHODS, False, False)
    assert not more_fv["wins"] and "default path" in more_fv["why"]
    fewer = G.decide(ARGS, with_hybrid((31, 0), (32, 0)), METHODS, False, False)
    assert not fewer["wins"] and "default path" in fewer["why"]
    held = G.decide(ARGS, with_hybrid((33, 0), (32, 0)), METHODS, False, False)
    assert held["wins"]
