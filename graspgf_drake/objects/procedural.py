"""Procedural object categories sized for a ShadowHand grasp, built upright with z up.

Instance parameters come from `np.random.default_rng([seed, crc32(category), index])`, so
"cylinder_007" is the same shape on every machine for a given seed. Graspable widths are 4-9 cm,
heights 5-20 cm. Shapes that cannot stand (capsule) are built lying along x; ellipsoids have their
shortest semi-axis vertical so that the identity pose is a stable rest.
"""
from __future__ import annotations

import zlib
from typing import Callable

import numpy as np
import trimesh

SECTIONS = 48


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _box(rng):
    p = {"x": _u(rng, 0.04, 0.09), "y": _u(rng, 0.04, 0.09), "z": _u(rng, 0.05, 0.20)}
    return p, trimesh.creation.box(extents=[p["x"], p["y"], p["z"]])


def _cylinder(rng):
    p = {"radius": _u(rng, 0.02, 0.045), "height": _u(rng, 0.05, 0.20)}
    return p, trimesh.creation.cylinder(radius=p["radius"], height=p["height"], sections=SECTIONS)


def _sphere(rng):
    p = {"radius": _u(rng, 0.02, 0.045)}
    return p, trimesh.creation.icosphere(subdivisions=3, radius=p["radius"])


def _capsule(rng):
    p = {"radius": _u(rng, 0.02, 0.035), "length": _u(rng, 0.08, 0.18)}
    mesh = trimesh.creation.capsule(height=p["length"] - 2 * p["radius"], radius=p["radius"], count=[24, 24])
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))  # lying along x
    return p, mesh


def _ellipsoid(rng):
    a, b = _u(rng, 0.02, 0.045), _u(rng, 0.02, 0.045)
    p = {"a": a, "b": b, "c": _u(rng, 0.02, min(a, b))}
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    mesh.apply_scale([p["a"], p["b"], p["c"]])
    return p, mesh


def _cone(rng):
    p = {"radius": _u(rng, 0.025, 0.045), "height": _u(rng, 0.06, 0.15)}
    return p, trimesh.creation.cone(radius=p["radius"], height=p["height"], sections=SECTIONS)


def _bottle(rng):
    r, h = _u(rng, 0.025, 0.045), _u(rng, 0.10, 0.20)
    p = {"radius": r, "height": h, "neck_radius": max(0.01, _u(rng, 0.3, 0.5) * r),
         "neck_length": _u(rng, 0.15, 0.25) * h, "shoulder_length": _u(rng, 0.10, 0.20) * h}
    body_top = h - p["neck_length"] - p["shoulder_length"]
    t = np.linspace(0.0, 1.0, 7)[1:-1]
    shoulder = np.c_[p["neck_radius"] + (r - p["neck_radius"]) * np.cos(t * np.pi / 2),
                     body_top + p["shoulder_length"] * np.sin(t * np.pi / 2)]
    profile = np.vstack([[0, 0], [r, 0], [r, body_top], shoulder,
                         [p["neck_radius"], h - p["neck_length"]], [p["neck_radius"], h], [0, h]])
    return p, trimesh.creation.revolve(profile, sections=SECTIONS)


def _mug(rng):
    r, h = _u(rng, 0.03, 0.045), _u(rng, 0.07, 0.12)
    p = {"radius": r, "height": h, "wall": _u(rng, 0.004, 0.007),
         "handle_minor": _u(rng, 0.005, 0.008)}
    p["handle_major"] = _u(rng, 0.25, 0.40) * h
    p["handle_major"] = min(p["handle_major"], h / 2 - p["handle_minor"] - 0.003)
    outer = trimesh.creation.cylinder(radius=r, height=h, sections=SECTIONS)
    outer.apply_translation([0, 0, h / 2])
    cavity = trimesh.creation.cylinder(radius=r - p["wall"], height=h, sections=SECTIONS)
    cavity.apply_translation([0, 0, h / 2 + p["wall"]])
    handle = trimesh.creation.torus(major_radius=p["handle_major"], minor_radius=p["handle_minor"],
                                    major_sections=32, minor_sections=12)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([r, 0, h / 2])
    mug = trimesh.boolean.difference([trimesh.boolean.union([outer, handle]), cavity])
    return p, mug


def _bowl(rng):
    rt, h = _u(rng, 0.05, 0.07), _u(rng, 0.04, 0.07)
    p = {"top_radius": rt, "height": h, "base_radius": _u(rng, 0.4, 0.6) * rt, "wall": _u(rng, 0.003, 0.006)}
    rb, w = p["base_radius"], p["wall"]
    a = np.linspace(0, np.pi / 2, 9)
    outer = np.c_[rb + (rt - rb) * np.sin(a), h * (1 - np.cos(a))]
    inner = np.c_[rb - w + (rt - rb) * np.sin(a), w + (h - w) * (1 - np.cos(a))][::-1]
    profile = np.vstack([[0, 0], outer, inner, [0, w]])
    return p, trimesh.creation.revolve(profile, sections=SECTIONS)


GENERATORS: dict[str, Callable[[np.random.Generator], tuple[dict, trimesh.Trimesh]]] = {
    "box": _box, "cylinder": _cylinder, "sphere": _sphere, "capsule": _capsule,
    "ellipsoid": _ellipsoid, "cone": _cone, "bottle": _bottle, "mug": _mug, "bowl": _bowl,
}
CONCAVE_CATEGORIES = frozenset({"bottle", "mug", "bowl"})
CATEGORIES = tuple(GENERATORS)


def instance_rng(seed: int, category: str, index: int) -> np.random.Generator:
    """The generator for one instance; stable across Python runs (no salted hash())."""
    return np.random.default_rng([int(seed), zlib.crc32(category.encode()), int(index)])


def make_procedural(category: str, index: int, seed: int) -> tuple[dict, trimesh.Trimesh]:
    """(parameters, mesh in metres, upright) for instance `index` of `category`."""
    if category not in GENERATORS:
        raise ValueError(f"unknown procedural category {category!r}; known: {sorted(GENERATORS)}")
    if index < 0:
        raise ValueError(f"instance index must be >= 0, got {index}")
    return GENERATORS[category](instance_rng(seed, category, index))
