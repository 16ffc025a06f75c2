"""Writes the SDFormat models in ``models/sdf/`` from the facts in :mod:`hand_description`.

The SDF files are committed so a user can read them and load them with any SDFormat tool; this
module is how they were made (``python -m graspgf_drake.model_writer`` rewrites them), and a test
checks the committed files still match what it writes.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from xml.sax.saxutils import escape

from graspgf_drake import hand_description as hd
from graspgf_drake.arm import ur10e_description
from graspgf_drake.model_paths import MODELS_DIR, SHADOW_HAND_SDF, TABLE_SDF, UR10E_SDF  # noqa: F401
from graspgf_drake.hand_colors import link_color


def _f(*v: float) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def _geometry_xml(geom) -> tuple[str, str]:
    """(pose, geometry) XML for a hand_description Capsule or Box."""
    if isinstance(geom, hd.Capsule):
        return (_f(*geom.center, 0, 0, 0),
                f"<capsule><radius>{geom.radius:.6g}</radius><length>{geom.cylinder_length:.6g}</length></capsule>")
    if isinstance(geom, hd.Box):
        return _f(*geom.center, 0, 0, 0), f"<box><size>{_f(*geom.size)}</size></box>"
    raise TypeError(f"unknown geometry {geom!r}")


def _link_xml(link: hd.Link, pose_xml: str, visuals: list[str] | None = None) -> str:
    """A link; ``visuals`` (<visual> elements), when given, replace its primitive visuals."""
    ixx, iyy, izz = link.inertia
    out = [f'    <link name="{link.name}">',
           f"      {pose_xml}",
           "      <inertial>",
           f"        <pose>{_f(*link.com, 0, 0, 0)}</pose>",
           f"        <mass>{link.mass:.6g}</mass>",
           f"        <inertia><ixx>{ixx:.6g}</ixx><iyy>{iyy:.6g}</iyy><izz>{izz:.6g}</izz>"
           "<ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>",
           "      </inertial>"]
    for k, geom in enumerate(link.geometry):
        pose, g = _geometry_xml(geom)
        out += [f'      <collision name="{link.name}_collision_{k}">', f"        <pose>{pose}</pose>",
                f"        <geometry>{g}</geometry>",
                "        <drake:proximity_properties>"
                f"<drake:mu_dynamic>{hd.HAND_FRICTION:.6g}</drake:mu_dynamic>"
                f"<drake:mu_static>{hd.HAND_FRICTION:.6g}</drake:mu_static></drake:proximity_properties>",
                "      </collision>"]
        if visuals is None:
            out += [f'      <visual name="{link.name}_visual_{k}">', f"        <pose>{pose}</pose>",
                    f"        <geometry>{g}</geometry>",
                    f"        <material><diffuse>{_f(*link_color(link.name))}</diffuse></material>", "      </visual>"]
    out += visuals or []
    out.append("    </link>")
    return "\n".join(out)


def _link_pose_xml() -> dict[str, str]:
    """Each link's <pose>: a child link sits at its joint origin, `relative_to` its parent link.

    So the zero configuration is exactly the kinematic description (joint frames = child frames).
    """
    poses = {hd.PREFIX + "wrist": "<pose>0 0 0 0 0 0</pose>"}
    for j in hd.JOINTS:
        poses[j.child] = f'<pose relative_to="{j.parent}">{_f(*j.xyz, *j.rpy)}</pose>'
    return poses


def shadow_hand_sdf(visual_overrides: dict[str, list[str]] | None = None) -> str:
    """The hand's SDF. ``visual_overrides`` (link -> <visual> XML, see graspgf_drake.visuals) replace
    those links' primitive visuals; collision is the same."""
    visual_overrides = visual_overrides or {}
    poses = _link_pose_xml()
    parts = ['<?xml version="1.0"?>',
             "<!-- Right ShadowHand (E-series), written by graspgf_drake/model_writer.py from",
             "     graspgf_drake/hand_description.py. Do not edit by hand. -->",
             '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">',
             '  <model name="shadow_hand">']
    parts += [_link_xml(link, poses[link.name], visual_overrides.get(link.name)) for link in hd.LINKS]
    for j in hd.JOINTS:
        if j.lower == j.upper:
            parts += [f'    <joint name="{j.name}" type="fixed">', f"      <parent>{j.parent}</parent>",
                      f"      <child>{j.child}</child>", "    </joint>"]
            continue
        parts += [f'    <joint name="{j.name}" type="revolute">',
                  f"      <parent>{j.parent}</parent>", f"      <child>{j.child}</child>",
                  "      <axis>", f"        <xyz>{_f(*j.axis)}</xyz>",
                  f"        <limit><lower>{j.lower:.6g}</lower><upper>{j.upper:.6g}</upper>"
                  f"<effort>{j.effort:.6g}</effort><velocity>{j.velocity:.6g}</velocity></limit>",
                  f"        <dynamics><damping>{j.damping:.6g}</damping></dynamics>",
                  "      </axis>", "    </joint>"]
    for group, members in hd.COLLISION_FILTER_GROUPS.items():
        parts.append(f'    <drake:collision_filter_group name="{escape(group)}">')
        parts += [f"      <drake:member>{m}</drake:member>" for m in members]
        parts.append(f"      <drake:ignored_collision_filter_group>{escape(group)}"
                     "</drake:ignored_collision_filter_group>")
        parts.append("    </drake:collision_filter_group>")
    parts += ["  </model>", "</sdf>", ""]
    return "\n".join(parts)


def table_sdf(size=(1.6, 1.2, 0.05)) -> str:
    """A fixed table whose top surface is the world plane z = 0."""
    sx, sy, sz = size
    geom = f"<box><size>{_f(sx, sy, sz)}</size></box>"
    return f"""<?xml version="1.0"?>
<!-- Table: top surface at z = 0 of the model frame. Written by graspgf_drake/model_writer.py. -->
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="table">
    <static>true</static>
    <link name="table_top">
      <collision name="table_top_collision">
        <pose>0 0 {-sz / 2:.6g} 0 0 0</pose>
        <geometry>{geom}</geometry>
        <surface><friction><ode><mu>0.8</mu><mu2>0.8</mu2></ode></friction></surface>
      </collision>
      <visual name="table_top_visual">
        <pose>0 0 {-sz / 2:.6g} 0 0 0</pose>
        <geometry>{geom}</geometry>
        <material><diffuse>0.72 0.6 0.45 1</diffuse></material>
      </visual>
    </link>
  </model>
</sdf>
"""


def write_all(out_dir: Path = MODELS_DIR) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for path, text in ((out_dir / SHADOW_HAND_SDF.name, shadow_hand_sdf()), (out_dir / TABLE_SDF.name, table_sdf())):
        path.write_text(text)
        written.append(path)
    path = out_dir / UR10E_SDF.name  # the UR10e's SDF text is built from its DH table in its own module
    path.write_text(ur10e_description.ur10e_sdf())
    written.append(path)
    return written


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description="Rewrite the SDFormat models in models/sdf/ from their descriptions.")
    ap.add_argument("--out", type=Path, default=MODELS_DIR, help="output folder (default: models/sdf)")
    args = ap.parse_args(argv)
    for p in write_all(args.out):
        print(f"wrote {p}")


if __name__ == "__main__":
    main()
