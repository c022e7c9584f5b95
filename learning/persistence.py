"""save/load for every learner: arrays in one .npz, the hyperparameters and kind as a JSON string inside it.

Never pickle: np.load(..., allow_pickle=False). `kind` guards against loading one learner's file as another.
"""

from __future__ import annotations

import json

import numpy as np


def save_npz(path: str, kind: str, meta: dict, arrays: dict[str, np.ndarray] | None = None,
             **more: np.ndarray) -> None:
    """One learner's (meta, arrays) -- a learner's to_arrays() -- into `path`."""
    arrays = {**(arrays or {}), **more}
    payload = json.dumps({"kind": kind, **meta})
    with open(path, "wb") as fh:  # a file object: numpy must not append .npz to the user's path
        np.savez(fh, __meta__=np.array(payload), **arrays)


def load_npz(path: str, kind: str) -> tuple[dict, dict[str, np.ndarray]]:
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["__meta__"]))
            arrays = {k: z[k].copy() for k in z.files if k != "__meta__"}
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f"{path}: not a murk learner file ({exc})") from None
    if meta.get("kind") != kind:
        raise ValueError(f"{path} holds a {meta.get('kind')!r} learner, not {kind!r}")
    return meta, arrays
