"""The grasp example data set (J*, o*, b*): one versioned ``.npz`` file per split.

Format version 1. Per grasp i (N grasps), per object k (M objects):

==================  ============  =========  ===============================================
field               shape         dtype      meaning
==================  ============  =========  ===============================================
format_version      ()            int64      1
joints              (N, 18)       float64    actuated joints, radians, ACTUATED_JOINTS order
joints_normalised   (N, 18)       float64    the same mapped to (-1, 1) by the joint limits
wrist_pos           (N, 3)        float64    rh_wrist position in the object frame O
wrist_quat          (N, 4)        float64    rh_wrist orientation in O, unit quaternion wxyz
object_index        (N,)          int64      row into the per-object arrays below
object_names        (M,)          str        ObjectAsset.name
object_pose         (M, 7)        float64    pose of O in the world when the grasp was verified
                                             (resting on the table): [x, y, z, qw, qx, qy, qz]
clouds              (M, 1024, 3)  float32    the object's surface cloud in O
==================  ============  =========  ===============================================

Wrist poses are in the object frame so a grasp transfers to any placement of the object: the
world wrist pose is ``X_WO * X_O_wrist``. Files are written atomically (temporary file + rename), so
a killed writer leaves either the old file or the new one, never a torn one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graspgf_drake import hand_description as hd
from graspgf_drake.atomic_file import atomic_write
from graspgf_drake.objects.asset import CLOUD_POINTS

FORMAT_VERSION = 1
N_JOINTS = len(hd.ACTUATED_JOINTS)


class DatasetError(ValueError):
    """A grasp data set file that is missing, malformed or inconsistent (the message names the field)."""


@dataclass
class GraspDataset:
    joints: np.ndarray
    wrist_pos: np.ndarray
    wrist_quat: np.ndarray
    object_index: np.ndarray
    object_names: np.ndarray
    object_pose: np.ndarray
    clouds: np.ndarray

    def __post_init__(self) -> None:
        def arr(value, dtype, empty_shape):
            a = np.asarray(value, dtype=dtype)
            return a.reshape(empty_shape) if a.size == 0 else a

        self.joints = arr(self.joints, np.float64, (0, N_JOINTS))
        self.wrist_pos = arr(self.wrist_pos, np.float64, (0, 3))
        self.wrist_quat = arr(self.wrist_quat, np.float64, (0, 4))
        self.object_index = arr(self.object_index, np.int64, (0,))
        self.object_names = arr(self.object_names, str, (0,))
        self.object_pose = arr(self.object_pose, np.float64, (0, 7))
        self.clouds = arr(self.clouds, np.float32, (0, CLOUD_POINTS, 3))
        validate(self)

    def __len__(self) -> int:
        return len(self.joints)

    @property
    def joints_normalised(self) -> np.ndarray:
        return hd.normalise_joints(self.joints)

    def cloud_of(self, i: int) -> np.ndarray:
        return self.clouds[self.object_index[i]]

    def grasps_of(self, name: str) -> np.ndarray:
        """Indices of the grasps of object ``name``."""
        k = np.flatnonzero(self.object_names == name)
        if len(k) == 0:
            return np.zeros(0, dtype=np.int64)
        return np.flatnonzero(self.object_index == k[0])

    def names_with_grasps(self) -> list[str]:
        """The names of the objects that have at least one grasp, in the file's order (the order evaluation,
        training and their ``--objects`` / ``--objects-from`` selections use)."""
        return [str(n) for n in self.object_names if len(self.grasps_of(str(n)))]

    @classmethod
    def empty(cls) -> "GraspDataset":
        return cls(np.zeros((0, N_JOINTS)), np.zeros((0, 3)), np.zeros((0, 4)), np.zeros(0, np.int64),
                   np.zeros(0, str), np.zeros((0, 7)), np.zeros((0, CLOUD_POINTS, 3), np.float32))

    def extend(self, other: "GraspDataset") -> "GraspDataset":
        """A new data set with ``other``'s grasps appended (objects merged by name)."""
        names = list(self.object_names)
        poses = list(self.object_pose)
        clouds = list(self.clouds)
        remap = np.zeros(len(other.object_names), dtype=np.int64)
        for k, name in enumerate(other.object_names):
            if name in names:
                remap[k] = names.index(name)
            else:
                remap[k] = len(names)
                names.append(name)
                poses.append(other.object_pose[k])
                clouds.append(other.clouds[k])
        return GraspDataset(
            np.concatenate([self.joints, other.joints]), np.concatenate([self.wrist_pos, other.wrist_pos]),
            np.concatenate([self.wrist_quat, other.wrist_quat]),
            np.concatenate([self.object_index, remap[other.object_index]]), np.array(names, dtype=str),
            np.array(poses).reshape(-1, 7), np.array(clouds, dtype=np.float32).reshape(-1, CLOUD_POINTS, 3))


def validate(ds: GraspDataset) -> None:
    """Raise DatasetError naming the first field that has the wrong shape, dtype or values."""
    n, m = len(ds.joints), len(ds.object_names)
    checks = [("joints", ds.joints, (n, N_JOINTS)), ("wrist_pos", ds.wrist_pos, (n, 3)),
              ("wrist_quat", ds.wrist_quat, (n, 4)), ("object_index", ds.object_index, (n,)),
              ("object_pose", ds.object_pose, (m, 7)), ("clouds", ds.clouds, (m, CLOUD_POINTS, 3))]
    for name, arr, shape in checks:
        if arr.shape != shape:
            raise DatasetError(f"field '{name}' has shape {arr.shape}, expected {shape}")
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            raise DatasetError(f"field '{name}' contains NaN or infinite values")
    if n and (ds.object_index.min() < 0 or ds.object_index.max() >= m):
        raise DatasetError(f"field 'object_index' points outside the {m} objects")
    if n and np.any(np.abs(np.linalg.norm(ds.wrist_quat, axis=1) - 1.0) > 1e-4):
        raise DatasetError("field 'wrist_quat' has quaternions that are not unit length")
    tol = 1e-6
    if n and (np.any(ds.joints < hd.ACTUATED_LOWER - tol) or np.any(ds.joints > hd.ACTUATED_UPPER + tol)):
        raise DatasetError("field 'joints' has values outside the ShadowHand joint limits")
    if len(set(ds.object_names.tolist())) != m:
        raise DatasetError("field 'object_names' has duplicate names")


def save(ds: GraspDataset, path: str | Path) -> Path:
    """Write atomically: a temporary file in the same folder, fsync, then rename over ``path``."""
    path = Path(path)
    validate(ds)
    with atomic_write(path, suffix=".tmp.npz") as f:
        np.savez_compressed(
            f, format_version=np.int64(FORMAT_VERSION), joints=ds.joints, joints_normalised=ds.joints_normalised,
            wrist_pos=ds.wrist_pos, wrist_quat=ds.wrist_quat, object_index=ds.object_index,
            object_names=ds.object_names, object_pose=ds.object_pose,
            clouds=ds.clouds.astype(np.float16))  # +-3e-5 m at 10 cm: half the size, well below the cloud's spacing
    return path


def load(path: str | Path) -> GraspDataset:
    """Read and validate a data set file; errors name the file and the field."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such grasp data set file")
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as e:  # noqa: BLE001 - any reader failure is a bad file
        raise DatasetError(f"{path}: cannot read as npz ({e})") from e
    with z:
        required = ("format_version", "joints", "wrist_pos", "wrist_quat", "object_index", "object_names",
                    "object_pose", "clouds")
        for key in required:
            if key not in z.files:
                raise DatasetError(f"{path}: missing field '{key}'")
        version = int(z["format_version"])
        if version != FORMAT_VERSION:
            raise DatasetError(f"{path}: field 'format_version' is {version}, this code reads {FORMAT_VERSION}")
        for key, kind in (("joints", "f"), ("wrist_pos", "f"), ("wrist_quat", "f"), ("object_index", "i"),
                          ("object_pose", "f"), ("clouds", "f")):
            if z[key].dtype.kind != kind:
                raise DatasetError(f"{path}: field '{key}' has dtype {z[key].dtype}, expected kind '{kind}'")
        try:
            return GraspDataset(z["joints"], z["wrist_pos"], z["wrist_quat"], z["object_index"], z["object_names"],
                                z["object_pose"], z["clouds"].astype(np.float32))
        except DatasetError as e:
            raise DatasetError(f"{path}: {e}") from e
