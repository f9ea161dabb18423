"""Model configuration (MODEL_SPEC.md section 1): defaults, loading from yaml/json, validation, derived sizes."""
from __future__ import annotations

import copy
import json
import math
import os
from typing import Any, Dict

ARCH = "igasa-v1"

# Key order of MODEL_SPEC.md section 1; the exported `igasa.model_config` JSON uses exactly these keys.
CONFIG_KEYS = (
    "arch", "voxel_size", "num_levels", "minor_level", "kernel_size", "init_radius", "init_sigma",
    "neighbor_limits", "input_dim", "init_dim", "hidden_dim", "num_heads", "num_blocks", "sigma_d", "sigma_a",
    "angle_k", "sgira_sigma", "saiga_alpha_init", "coarse_dim", "fine_dim", "igar_sigma", "igar_tau", "max_points",
)
# Optional keys (spec section 1) with their defaults: absent = default, and to_json() omits a key at its default, so
# the files written before the key existed stay valid (and byte-identical when re-exported).
OPTIONAL_KEYS = {"kpconv_frame": "global", "overlap_head": False}
KPCONV_FRAMES = ("global", "lrf")

# The shipped indoor model (spec section 1, column "shipped indoor").
INDOOR: Dict[str, Any] = {
    "arch": ARCH,
    "voxel_size": 0.05,
    "num_levels": 4,
    "minor_level": 2,
    "kernel_size": 15,
    "init_radius": 0.125,
    "init_sigma": 0.1,
    "neighbor_limits": [24, 24, 24, 24],
    "input_dim": 1,
    "init_dim": 32,
    "hidden_dim": 128,
    "num_heads": 4,
    "num_blocks": 3,
    "sigma_d": 0.4,
    "sigma_a": 15.0,
    "angle_k": 3,
    "sgira_sigma": 2.0,
    "saiga_alpha_init": 0.25,
    "coarse_dim": 128,
    "fine_dim": 32,
    "igar_sigma": 0.05,
    "igar_tau": 0.10,
    "max_points": 30000,
    "kpconv_frame": "global",
}

# Paper-scale model (spec section 1, column "paper-scale"); trained elsewhere on a GPU.
PAPER: Dict[str, Any] = dict(INDOOR, voxel_size=0.025, init_radius=0.0625, init_sigma=0.05,
                             neighbor_limits=[26, 21, 22, 25], init_dim=64, hidden_dim=256, sigma_d=0.2,
                             sgira_sigma=1.0, saiga_alpha_init=1.0, coarse_dim=256)

# The parity-fixture model (test/data/parity): small but every spec feature present.
TINY: Dict[str, Any] = dict(INDOOR, neighbor_limits=[16, 16, 16, 16], init_dim=8, hidden_dim=32, num_heads=2,
                            num_blocks=2, coarse_dim=16, fine_dim=8, max_points=0)

# KPConv in local reference frames (spec 2.5): rotation invariant by construction.
INDOOR_LRF: Dict[str, Any] = dict(INDOOR, kpconv_frame="lrf")
TINY_LRF: Dict[str, Any] = dict(TINY, kpconv_frame="lrf")

# Metric keys (m) of the configuration: scaling all of them by s (and the learned metric tensors, see
# scale_state_dict) gives a network that computes on an s-times larger world what the original computes on this one.
LENGTH_KEYS = ("voxel_size", "init_radius", "init_sigma", "sigma_d", "sgira_sigma", "igar_sigma", "igar_tau")


def scaled(cfg: Dict[str, Any], s: float) -> Dict[str, Any]:
    """A copy of `cfg` with every length (LENGTH_KEYS, metres) multiplied by `s` (unitless), and the initial SAIGA
    distance weight (1/m^2) divided by s^2."""
    out = dict(cfg)
    for k in LENGTH_KEYS:
        out[k] = float(f"{cfg[k] * s:.12g}")  # 0.05 * 6 -> 0.3, not 0.30000000000000004
    out["saiga_alpha_init"] = float(f"{cfg['saiga_alpha_init'] / (s * s):.12g}")  # 1/m^2
    return out


# Outdoor LiDAR (voxel 0.3 m, spec section 1): the indoor LRF model at 6x the length scale, so that it can start
# from the indoor weights (scale_state_dict) and be fine-tuned on outdoor scans.
OUTDOOR_LRF: Dict[str, Any] = scaled(INDOOR_LRF, 6.0)

PRESETS = {"indoor": INDOOR, "paper": PAPER, "tiny": TINY, "indoor_lrf": INDOOR_LRF, "tiny_lrf": TINY_LRF,
           "outdoor_lrf": OUTDOOR_LRF}


def validate(cfg: Dict[str, Any]) -> Dict[str, Any]:
    """Checks a configuration and returns a normalised copy (all spec keys, plain Python types)."""
    missing = [k for k in CONFIG_KEYS if k not in cfg]
    if missing:
        raise ValueError(f"model config lacks keys {missing}")
    extra = [k for k in cfg if k not in CONFIG_KEYS and k not in OPTIONAL_KEYS]
    if extra:
        raise ValueError(f"model config has unknown keys {extra}")
    c = {k: copy.deepcopy(cfg[k]) for k in CONFIG_KEYS}
    for k, v in OPTIONAL_KEYS.items():
        c[k] = copy.deepcopy(cfg.get(k, v))
    if not isinstance(c["overlap_head"], bool):
        raise ValueError(f"overlap_head must be true or false, got {c['overlap_head']!r}")
    if c["kpconv_frame"] not in KPCONV_FRAMES:
        raise ValueError(f"kpconv_frame must be one of {KPCONV_FRAMES}, got {c['kpconv_frame']!r}")
    if c["arch"] != ARCH:
        raise ValueError(f"arch must be {ARCH!r}, got {c['arch']!r}")
    for k in ("num_levels", "minor_level", "kernel_size", "input_dim", "init_dim", "hidden_dim", "num_heads",
              "num_blocks", "angle_k", "coarse_dim", "fine_dim", "max_points"):
        c[k] = int(c[k])
    for k in ("voxel_size", "init_radius", "init_sigma", "sigma_d", "sigma_a", "sgira_sigma", "saiga_alpha_init",
              "igar_sigma", "igar_tau"):
        c[k] = float(c[k])
    c["neighbor_limits"] = [int(h) for h in c["neighbor_limits"]]
    L = c["num_levels"]
    if L < 3:
        raise ValueError("num_levels must be >= 3 (fine level 1 < minor < primary L-1)")
    if not 1 <= c["minor_level"] <= L - 2:
        raise ValueError("minor_level must be in [1, num_levels-2]")
    if len(c["neighbor_limits"]) != L or min(c["neighbor_limits"]) < 1:
        raise ValueError("neighbor_limits needs num_levels positive entries")
    d, h = c["hidden_dim"], c["num_heads"]
    if d % h or d % 2:
        raise ValueError("hidden_dim must be even and divisible by num_heads")
    for ch in widths(c) + [c["init_dim"]] + [w // 4 for w in widths(c)]:
        g = min(32, ch)
        if ch % g:
            raise ValueError(f"channel count {ch} not divisible by its GroupNorm group count {g}")
    if c["init_dim"] % 2:
        raise ValueError("init_dim must be even")
    return c


def widths(cfg: Dict[str, Any]):
    """Backbone widths C_l (spec: C_0 = 2c, C_l = c 2^(l+1))."""
    return [cfg["init_dim"] * 2 ** (l + 1) for l in range(cfg["num_levels"])]


def voxel(cfg, level: int) -> float:
    return cfg["voxel_size"] * 2.0 ** level


def radius(cfg, level: int) -> float:
    return cfg["init_radius"] * 2.0 ** level


def sigma(cfg, level: int) -> float:
    return cfg["init_sigma"] * 2.0 ** level


def load(path_or_name: str | None) -> Dict[str, Any]:
    """A preset name (indoor, paper, tiny, indoor_lrf, tiny_lrf, outdoor_lrf) or a .json/.yaml/.yml file. A file may hold the full config or only
    overrides on top of `base` (default indoor): {"base": "indoor", "hidden_dim": 64}."""
    if path_or_name is None:
        return validate(INDOOR)
    if path_or_name in PRESETS:
        return validate(PRESETS[path_or_name])
    with open(path_or_name, "r", encoding="utf-8") as f:
        text = f.read()
    ext = os.path.splitext(path_or_name)[1].lower()
    if ext in (".yaml", ".yml"):
        try:
            import yaml  # type: ignore
        except ImportError as e:  # pragma: no cover
            raise RuntimeError("PyYAML is needed for yaml configs (pip install pyyaml), or use json") from e
        raw = yaml.safe_load(text) or {}
    else:
        raw = json.loads(text)
    if "model" in raw and isinstance(raw["model"], dict):
        raw = raw["model"]
    base = raw.pop("base", "indoor") if not set(CONFIG_KEYS) <= set(raw) else None
    cfg = dict(PRESETS[base]) if base else {}
    cfg.update(raw)
    return validate(cfg)


def to_json(cfg: Dict[str, Any]) -> str:
    """The `igasa.model_config` string: compact JSON, keys in spec order; optional keys only when not at their
    default (a "global" model's string is the same as before kpconv_frame existed)."""
    c = validate(cfg)
    d = {k: c[k] for k in CONFIG_KEYS}
    d.update({k: c[k] for k, v in OPTIONAL_KEYS.items() if c[k] != v})
    return json.dumps(d, separators=(",", ":"))


def softplus_inverse(y: float) -> float:
    return math.log(math.expm1(y))


def scale_state_dict(sd: Dict[str, Any], s: float) -> Dict[str, Any]:
    """The learned metric tensors of a state dict moved to an s-times larger length scale (see `scaled`): kernel
    points (m) times s, SAIGA's distance-bias weight alpha (1/m^2) divided by s^2 (through its softplus). Every
    other tensor is unitless and kept."""
    import torch
    import torch.nn.functional as F
    out = dict(sd)
    for k, v in sd.items():
        if k.endswith("kernel_points"):
            out[k] = v * s
        elif k.endswith("alpha_raw"):
            alpha = F.softplus(v.float()) / (s * s)
            out[k] = torch.log(torch.expm1(alpha)).to(v.dtype)  # softplus inverse; alpha stays > 0
    return out
