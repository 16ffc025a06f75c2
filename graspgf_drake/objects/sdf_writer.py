"""SDFormat text for one object: a single link "object" with convex collision pieces."""
from __future__ import annotations

from xml.sax.saxutils import escape

import numpy as np

MU = 0.8


def object_sdf(
    model_name: str, mass: float, inertia: np.ndarray, visual_uri: str, collision_uris: list[str],
    support_centres: np.ndarray | None = None, support_radius: float = 1e-3, mu: float = MU,
) -> str:
    """SDF 1.9 model; URIs are relative to the SDF file so the cache folder can be moved."""
    inertia = np.asarray(inertia, dtype=np.float64)
    if inertia.shape != (3, 3):
        raise ValueError(f"inertia must be (3, 3), got {inertia.shape}")
    if not collision_uris:
        raise ValueError(f"model {model_name!r}: at least one collision mesh is needed")
    i = inertia
    friction = f"""
        <drake:proximity_properties>
          <drake:mu_dynamic>{mu:g}</drake:mu_dynamic>
          <drake:mu_static>{mu:g}</drake:mu_static>
        </drake:proximity_properties>"""
    supports = np.zeros((0, 3)) if support_centres is None else np.asarray(support_centres, dtype=np.float64)
    collisions = "".join(
        f"""
      <collision name="collision_{k:03d}">
        <geometry><mesh><uri>{escape(uri)}</uri><drake:declare_convex/></mesh></geometry>{friction}
      </collision>"""
        for k, uri in enumerate(collision_uris)
    ) + "".join(
        f"""
      <collision name="support_{k:03d}">
        <pose>{c[0]:.9g} {c[1]:.9g} {c[2]:.9g} 0 0 0</pose>
        <geometry><sphere><radius>{support_radius:g}</radius></sphere></geometry>{friction}
      </collision>"""
        for k, c in enumerate(supports)
    )
    return f"""<?xml version="1.0"?>
<!-- Written by graspgf_drake/objects; frame = object frame O (origin at the centre of mass). -->
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="{escape(model_name)}">
    <link name="object">
      <inertial>
        <pose>0 0 0 0 0 0</pose>
        <mass>{mass:.9g}</mass>
        <inertia>
          <ixx>{i[0, 0]:.9g}</ixx><ixy>{i[0, 1]:.9g}</ixy><ixz>{i[0, 2]:.9g}</ixz>
          <iyy>{i[1, 1]:.9g}</iyy><iyz>{i[1, 2]:.9g}</iyz><izz>{i[2, 2]:.9g}</izz>
        </inertia>
      </inertial>
      <visual name="visual">
        <geometry><mesh><uri>{escape(visual_uri)}</uri></mesh></geometry>
      </visual>{collisions}
    </link>
  </model>
</sdf>
"""
