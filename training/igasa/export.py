"""The weights file of MODEL_SPEC.md section 8 (safetensors), written and read without the safetensors package
(the package is used by the tests to prove the files are standard).

Layout: u64 little-endian header length n, n bytes of JSON (padded with spaces so that 8 + n is a multiple of 8),
then the data section. Tensor order: F32 tensors, then F16 tensors, each group by name (keeps every tensor aligned
to its element size). `igasa.data_crc32` = zlib.crc32 of the whole data section, 8 lowercase hex digits.
"""
from __future__ import annotations

import json
import os
import struct
import subprocess
import zlib
from typing import Dict, Optional, Tuple

import numpy as np
import torch

from . import config as C

FORMAT_VERSION = "1"
_DT = {torch.float32: "F32", torch.float16: "F16", torch.int32: "I32", torch.int64: "I64", torch.uint8: "U8",
       torch.bfloat16: "BF16", torch.float64: "F64", torch.int8: "I8", torch.int16: "I16", torch.bool: "BOOL"}
_NP = {"F32": np.float32, "F16": np.float16, "I32": np.int32, "I64": np.int64, "U8": np.uint8, "F64": np.float64,
       "I8": np.int8, "I16": np.int16, "BOOL": np.bool_}
_SIZE = {"F64": 8, "I64": 8, "F32": 4, "I32": 4, "F16": 2, "BF16": 2, "I16": 2, "U8": 1, "I8": 1, "BOOL": 1}

# Tensors kept in float32 inside --fp16 files (tiny, and frozen geometry).
KEEP_F32_SUFFIXES = ("kernel_points",)


class WeightsError(RuntimeError):
    pass


def git_sha(repo: Optional[str] = None) -> str:
    repo = repo or os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
    try:
        sha = subprocess.run(["git", "-C", repo, "rev-parse", "HEAD"], capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", repo, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True).stdout.strip()
        return sha + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def write_safetensors(path: str, tensors: Dict[str, torch.Tensor], metadata: Optional[Dict[str, str]] = None,
                      crc_key: Optional[str] = None) -> Dict[str, str]:
    """Writes a standard safetensors file; if `crc_key` is given, metadata[crc_key] = crc32 of the data section.
    Returns the metadata written."""
    items = []
    for name, t in tensors.items():
        t = t.detach().cpu().contiguous()
        if t.dtype not in _DT:
            raise TypeError(f"{name}: unsupported dtype {t.dtype}")
        items.append((name, t))
    items.sort(key=lambda it: (-_SIZE[_DT[it[1].dtype]], it[0]))
    header: Dict[str, object] = {}
    chunks = []
    off = 0
    for name, t in items:
        b = t.numpy().tobytes() if t.dtype != torch.bfloat16 else t.view(torch.int16).numpy().tobytes()
        header[name] = {"dtype": _DT[t.dtype], "shape": list(t.shape), "data_offsets": [off, off + len(b)]}
        chunks.append(b)
        off += len(b)
    data = b"".join(chunks)
    meta = dict(metadata or {})
    if crc_key:
        meta[crc_key] = f"{zlib.crc32(data) & 0xFFFFFFFF:08x}"
    if meta:
        header = {"__metadata__": {k: str(v) for k, v in meta.items()}, **header}
    hjson = json.dumps(header, separators=(",", ":")).encode("utf-8")
    pad = (8 - (8 + len(hjson)) % 8) % 8
    hjson += b" " * pad
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(hjson)))
        f.write(hjson)
        f.write(data)
    os.replace(tmp, path)
    return meta


def read_safetensors(path: str) -> Tuple[Dict[str, torch.Tensor], Dict[str, str], bytes]:
    """(tensors in their stored dtype, metadata, raw data section)."""
    with open(path, "rb") as f:
        raw = f.read()
    if len(raw) < 8:
        raise WeightsError(f"{path}: too short for a safetensors file")
    (n,) = struct.unpack("<Q", raw[:8])
    if n > len(raw) - 8 or n > 100 * 1024 * 1024:
        raise WeightsError(f"{path}: header length {n} exceeds the file")
    header = json.loads(raw[8:8 + n].decode("utf-8"))
    data = raw[8 + n:]
    meta = header.pop("__metadata__", {}) or {}
    out = {}
    for name, info in header.items():
        b0, b1 = info["data_offsets"]
        if not 0 <= b0 <= b1 <= len(data):
            raise WeightsError(f"{path}: tensor {name} outside the data section")
        dt = info["dtype"]
        if dt == "BF16":
            arr = np.frombuffer(data[b0:b1], dtype=np.int16).reshape(info["shape"])
            out[name] = torch.from_numpy(arr.copy()).view(torch.bfloat16)
        else:
            arr = np.frombuffer(data[b0:b1], dtype=_NP[dt]).reshape(info["shape"])
            out[name] = torch.from_numpy(arr.copy())
    return out, meta, data


def weights_metadata(cfg, dataset: str, iterations: int, sha: Optional[str] = None) -> Dict[str, str]:
    return {
        "igasa.format_version": FORMAT_VERSION,
        "igasa.arch": C.ARCH,
        "igasa.model_config": C.to_json(cfg),
        "igasa.dataset": dataset,
        "igasa.git_sha": sha if sha is not None else git_sha(),
        "igasa.iterations": str(int(iterations)),
    }


def export_weights(path: str, state_dict: Dict[str, torch.Tensor], cfg, dataset: str = "", iterations: int = 0,
                   fp16: bool = False, sha: Optional[str] = None) -> Dict[str, str]:
    """Writes the spec weights file from a model state_dict (float32 or, with fp16, float16 tensors)."""
    tensors = {}
    for k, v in state_dict.items():
        v = v.detach().float()
        if fp16 and not k.endswith(KEEP_F32_SUFFIXES):
            v = v.half()
        tensors[k] = v
    return write_safetensors(path, tensors, weights_metadata(cfg, dataset, iterations, sha), "igasa.data_crc32")


def load_weights(path: str, model=None):
    """Reads and checks a weights file (format version, checksum, and, with `model`, every tensor's name and shape:
    all mismatches reported at once). Returns (float32 state_dict, metadata, config)."""
    tensors, meta, data = read_safetensors(path)
    problems = []
    if meta.get("igasa.format_version") != FORMAT_VERSION:
        problems.append(f"format_version {meta.get('igasa.format_version')!r} != {FORMAT_VERSION!r}")
    if meta.get("igasa.arch") != C.ARCH:
        problems.append(f"arch {meta.get('igasa.arch')!r} != {C.ARCH!r}")
    crc = f"{zlib.crc32(data) & 0xFFFFFFFF:08x}"
    if meta.get("igasa.data_crc32") != crc:
        problems.append(f"data_crc32 {meta.get('igasa.data_crc32')!r} != computed {crc}")
    cfg = None
    try:
        cfg = C.validate(json.loads(meta.get("igasa.model_config", "{}")))
    except (ValueError, json.JSONDecodeError) as e:
        problems.append(f"model_config: {e}")
    sd = {}
    for k, v in tensors.items():
        if v.dtype not in (torch.float32, torch.float16):
            problems.append(f"{k}: dtype {v.dtype} (expected F32 or F16)")
        sd[k] = v.float()
    if model is not None:
        problems += state_dict_problems(sd, model)
    if problems:
        raise WeightsError(f"{path}: " + "; ".join(problems))
    return sd, meta, cfg


def state_dict_problems(sd: Dict[str, torch.Tensor], model) -> list:
    """Every tensor of `model` missing from `sd` or of another shape, and every tensor of `sd` it lacks."""
    problems = []
    ref = model.state_dict()
    for k, v in ref.items():
        if k not in sd:
            problems.append(f"missing tensor {k} {tuple(v.shape)}")
        elif tuple(sd[k].shape) != tuple(v.shape):
            problems.append(f"{k}: shape {tuple(sd[k].shape)} != expected {tuple(v.shape)}")
    problems += [f"unexpected tensor {k}" for k in sd if k not in ref]
    return problems


def check_state_dict(path: str, sd: Dict[str, torch.Tensor], model) -> None:
    """Raises WeightsError naming every mismatch between `sd` (read from `path`) and `model`."""
    problems = state_dict_problems(sd, model)
    if problems:
        raise WeightsError(f"{path}: " + "; ".join(problems))


def model_from_weights(path: str):
    """Builds the model from the file's own configuration and loads it."""
    from .model import IGASA
    _, meta, cfg = load_weights(path)
    model = IGASA(cfg)
    sd, _, _ = load_weights(path, model)
    model.load_state_dict(sd)
    return model, meta
