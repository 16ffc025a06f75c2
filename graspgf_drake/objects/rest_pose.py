"""A stable resting pose for an object, and a Drake drop test that checks it.

A mesh's file orientation is kept when it is (nearly) a stable rest: some face of the convex hull
whose support polygon holds the centre of mass points down within `SNAP_ANGLE` (the mesh is then
turned by that small angle so the face is exactly flat). Otherwise the most probable stable pose
of `trimesh.poses.compute_stable_poses` (quasi-static toppling, centre of mass inside the resting
face) is used. Either way the rotation is the smallest one that takes the resting face's normal to
-z, so the object keeps as much of its file yaw as it can.

`drop_test` sets the built object 1 mm above the table, tipped by `DROP_NUDGE` (so that a
balanced but unstable rest, e.g. a cone on its tip, falls as a real one would), in a Drake plant
configured as the task's (1 ms, SAP, point contact), simulates `DROP_SECONDS` and measures where
it ends against its rest pose: one that moved more than `DROP_MAX_SHIFT` / `DROP_MAX_TILT` is not
a rest.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

SNAP_ANGLE = 0.2  # rad: a stable face this close to pointing down means the file pose is a rest (coarse round sides)
DROP_GAP = 1e-3  # m above the table at the start of the drop test
DROP_NUDGE = 0.02  # rad about a horizontal axis at the start
DROP_SECONDS = 1.0
DROP_MAX_SHIFT = 5e-3  # m
DROP_MAX_TILT = 0.1  # rad
MAX_CANDIDATES = 4  # stable poses tried (by probability) when the chosen one fails the drop test


@dataclass(frozen=True)
class RestCandidate:
    """A resting face: its outward normal in the mesh frame (points down at rest), how it was chosen."""

    normal: np.ndarray  # (3,) unit
    probability: float  # quasi-static probability of landing on it (trimesh)
    source: str  # "file" (the file orientation, snapped flat) | "stable_pose"

    def rotation(self) -> np.ndarray:
        return rotation_to_down(self.normal)


def rotation_to_down(normal: np.ndarray) -> np.ndarray:
    """The smallest rotation R (3x3) with R @ normal = (0, 0, -1)."""
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    down = np.array([0.0, 0.0, -1.0])
    axis = np.cross(n, down)
    s, c = np.linalg.norm(axis), float(np.dot(n, down))
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])  # upside down: half turn about x
    axis /= s
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    angle = np.arctan2(s, c)
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def rest_candidates(mesh: trimesh.Trimesh, com=(0.0, 0.0, 0.0)) -> list[RestCandidate]:
    """Resting faces, best first: the file orientation when it is a rest, then by probability."""
    transforms, probs = trimesh.poses.compute_stable_poses(mesh, center_mass=np.asarray(com, dtype=np.float64))
    normals = [np.linalg.inv(T)[:3, :3] @ np.array([0.0, 0.0, -1.0]) for T in transforms]
    out = [RestCandidate(n / np.linalg.norm(n), float(p), "stable_pose") for n, p in zip(normals, probs)]
    if not out:
        return []
    tilt = [float(np.arccos(np.clip(-c.normal[2], -1.0, 1.0))) for c in out]
    k = int(np.argmin(tilt))
    if tilt[k] <= SNAP_ANGLE:
        chosen = out.pop(k)
        out.insert(0, RestCandidate(chosen.normal, chosen.probability, "file"))
    return out


def file_pose_tilt(candidate: RestCandidate) -> float:
    """Angle (rad) the object turns from its file orientation to rest on `candidate`."""
    return float(np.arccos(np.clip(-candidate.normal[2], -1.0, 1.0)))


@dataclass(frozen=True)
class DropResult:
    shift: float  # m, horizontal distance moved by the origin of O
    sink: float  # m, |final z - rest_height|
    tilt: float  # rad, rotation from the start
    speed: float  # m/s at the end
    seconds: float  # wall time of the simulation

    @property
    def passed(self) -> bool:
        return self.shift <= DROP_MAX_SHIFT and self.sink <= DROP_MAX_SHIFT and self.tilt <= DROP_MAX_TILT

    def as_dict(self) -> dict:
        d = {k: round(float(v), 6) for k, v in asdict(self).items()}
        d["passed"] = bool(self.passed)
        return d

    def line(self) -> str:
        return (f"drop test {'passed' if self.passed else 'FAILED'}: moved {self.shift * 1e3:.1f} mm, "
                f"sank {self.sink * 1e3:.1f} mm, turned {self.tilt:.3f} rad in {DROP_SECONDS:g} s "
                f"(limits {DROP_MAX_SHIFT * 1e3:g} mm / {DROP_MAX_TILT:g} rad)")


def drop_test(sdf_path: Path | str, rest_height: float, radius: float = 0.1,
              seconds: float = DROP_SECONDS) -> DropResult:
    """Drop the object of `sdf_path` (frame O, resting pose = identity; `radius` its farthest point
    from the COM) on the table, nudged; how far it ends from its rest."""
    import time

    from pydrake.common.eigen_geometry import AngleAxis
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from graspgf_drake.model_paths import TABLE_SDF

    start = time.perf_counter()
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3, contact_model="point",
                                                      discrete_contact_approximation="sap"), builder)
    Parser(plant).AddModels(str(TABLE_SDF))
    instance = Parser(plant).AddModels(str(sdf_path))[0]
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    body = plant.GetBodyByName("object", instance)
    X_rest = RigidTransform([0.0, 0.0, rest_height])
    nudge = RotationMatrix(AngleAxis(DROP_NUDGE, np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)))
    plant.SetFreeBodyPose(plant_context, body, RigidTransform(
        nudge, [0.0, 0.0, rest_height + DROP_GAP + radius * np.sin(DROP_NUDGE)]))
    Simulator(diagram, context).AdvanceTo(seconds)
    X = plant.EvalBodyPoseInWorld(plant_context, body)
    v = plant.EvalBodySpatialVelocityInWorld(plant_context, body).translational()
    p = X.translation()
    tilt = float(X_rest.rotation().InvertAndCompose(X.rotation()).ToAngleAxis().angle())
    return DropResult(shift=float(np.hypot(p[0], p[1])), sink=abs(float(p[2]) - rest_height), tilt=tilt,
                      speed=float(np.linalg.norm(v)), seconds=time.perf_counter() - start)
