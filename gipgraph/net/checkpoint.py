"""Checkpoint and weights files: tensors plus one JSON document, read with torch's
`weights_only=True`, so a file can carry no code (a pickle of other objects is refused).

Layout (a dict saved by torch.save): `format`, `version`, `meta` (JSON text: network and training
configs, sigma temperature, loss history, step, numpy generator state, ...), `model` (state
dict), `mean_pose` (24, 3, 3) tensor and, in training checkpoints, `opt`, `sched`, `torch_rng`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

FORMAT, VERSION = "gipgraph.weights", 2
TENSOR_KEYS = ("model", "opt", "sched", "torch_rng")  # stored as torch objects; the rest is JSON


class WeightsError(ValueError):
    """A weights file that cannot be used; the message names the file."""


def save_checkpoint(ck: dict, path: str | Path) -> None:
    """Write `ck` (as `load_checkpoint` returns it) to `path` atomically."""
    import torch

    from gipgraph.io.atomic import atomic_path

    meta = {k: v for k, v in ck.items() if k not in TENSOR_KEYS + ("mean_pose",)}
    doc = {"format": FORMAT, "version": VERSION, "meta": json.dumps(meta)}
    doc |= {k: ck[k] for k in TENSOR_KEYS if k in ck}
    if "mean_pose" in ck:
        doc["mean_pose"] = torch.as_tensor(np.asarray(ck["mean_pose"], dtype=np.float64))
    with atomic_path(path) as tmp:
        torch.save(doc, tmp)


def load_checkpoint(path: str | Path) -> dict:
    """The checkpoint at `path` as one dict (meta keys at the top, `mean_pose` as numpy).
    Raises FileNotFoundError when it is missing and WeightsError when it is not a weights file
    of this format (nothing in it is executed)."""
    import pickle

    import torch

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: network weights not found (train them with `gipgraph train -o {p}`)")
    try:
        doc = torch.load(p, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise WeightsError(f"{p}: not a gipgraph weights file (refused to load: {first[:160]})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise WeightsError(f"{p}: not a gipgraph weights file (no format={FORMAT!r} entry)")
    if doc.get("version") != VERSION:
        raise WeightsError(f"{p}: weights format version {doc.get('version')!r}, this gipgraph reads {VERSION}")
    try:
        ck = json.loads(doc["meta"])
    except (KeyError, TypeError, json.JSONDecodeError):
        raise WeightsError(f"{p}: meta: missing or not JSON") from None
    ck |= {k: doc[k] for k in TENSOR_KEYS if k in doc}
    if "model" not in ck or "net_config" not in ck:
        raise WeightsError(f"{p}: model / net_config: missing")
    if "mean_pose" in doc:
        ck["mean_pose"] = doc["mean_pose"].numpy()
    return ck
