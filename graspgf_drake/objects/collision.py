"""Collision geometry as a few convex pieces (Drake's point contact needs convex meshes).

Convex shapes get their convex hull; concave ones (mugs, bowls, concave scans) get an approximate
convex decomposition from CoACD, capped in pieces and search effort to keep builds to seconds.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import trimesh

log = logging.getLogger(__name__)

CONCAVE_SOLIDITY = 0.85  # volume / hull volume below this: treat as concave


@dataclass(frozen=True)
class CoacdOptions:
    """CoACD settings: coarse on purpose (grasp contact needs the shape, not fine detail)."""

    threshold: float = 0.1
    max_convex_hull: int = 8
    mcts_iterations: int = 30
    mcts_nodes: int = 10
    mcts_max_depth: int = 2
    resolution: int = 500
    preprocess_resolution: int = 30
    seed: int = 0


def is_concave(mesh: trimesh.Trimesh, watertight: bool) -> bool:
    """Concave if the solid fills too little of its hull; unknown (not watertight) counts as concave."""
    if not watertight:
        return True
    return float(mesh.volume) / float(mesh.convex_hull.volume) < CONCAVE_SOLIDITY


def convex_pieces(
    mesh: trimesh.Trimesh, concave: bool, options: CoacdOptions = CoacdOptions()
) -> tuple[list[trimesh.Trimesh], str, float]:
    """Return (pieces, method, seconds); method is "convex_hull" or "coacd"."""
    start = time.perf_counter()
    if not concave:
        return [mesh.convex_hull], "convex_hull", time.perf_counter() - start
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)),
        threshold=options.threshold,
        max_convex_hull=options.max_convex_hull,
        mcts_iterations=options.mcts_iterations,
        mcts_nodes=options.mcts_nodes,
        mcts_max_depth=options.mcts_max_depth,
        resolution=options.resolution,
        preprocess_resolution=options.preprocess_resolution,
        seed=options.seed,
    )
    pieces = []
    for vertices, faces in parts:
        piece = trimesh.Trimesh(vertices, faces, process=True)
        if len(piece.faces) >= 4 and piece.volume > 1e-12:
            pieces.append(piece.convex_hull)
    seconds = time.perf_counter() - start
    if not pieces:
        log.warning("coacd returned no usable piece; using the convex hull")
        return [mesh.convex_hull], "convex_hull", seconds
    return pieces, "coacd", seconds
