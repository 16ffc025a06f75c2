"""Grasp files for the deployment: .npz or .json with the grasp's joints and optional wrist pose."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def load_grasp_file(path) -> dict:
    """A grasp file: .npz or .json with ``joints`` (18, rad, ACTUATED_JOINTS order) and optionally
    ``wrist_pos`` (3) and ``wrist_quat`` (4, wxyz) of rh_wrist in the object frame.
    ValueError (or OSError for an unreadable file) names the file and what is wrong."""
    path = Path(path)
    try:
        if path.suffix == ".json":
            data = json.loads(path.read_text())
            if not isinstance(data, dict):
                raise ValueError("the JSON must be an object with 'joints'")
        else:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
    except OSError as e:
        raise OSError(f"{path}: cannot read the grasp file ({e.strerror or e})") from e
    except ValueError as e:
        raise ValueError(f"{path}: not a grasp file ({e})") from e
    if "joints" not in data:
        raise ValueError(f"{path}: a grasp file needs 'joints' (18 values)")
    try:
        joints = np.asarray(data["joints"], dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{path}: 'joints' must be 18 numbers") from None
    if joints.shape != (18,) or not np.all(np.isfinite(joints)):
        raise ValueError(f"{path}: 'joints' must be 18 finite radians, got shape {joints.shape}")
    out = {"joints": joints}
    for k, n in (("wrist_pos", 3), ("wrist_quat", 4)):
        if k in data:
            try:
                v = np.asarray(data[k], dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"{path}: '{k}' must be {n} numbers") from None
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise ValueError(f"{path}: '{k}' must have {n} finite values, got shape {v.shape}")
            if k == "wrist_quat" and abs(np.linalg.norm(v) - 1.0) > 1e-3:
                raise ValueError(f"{path}: 'wrist_quat' must be a unit quaternion (wxyz), norm {np.linalg.norm(v):.4f}")
            out[k] = v
    return out
