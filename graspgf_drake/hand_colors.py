"""The ShadowHand's colours (RGBA), one per finger, the thumb and the palm, so a viewer tells them apart.

Read by the model writer (the committed SDF's primitive visuals) and by :mod:`graspgf_drake.visuals`
(the optional mesh visuals).
"""

from __future__ import annotations

from graspgf_drake import hand_description as hd

PALM_COLOR = (0.36, 0.46, 0.62, 1.0)
WRIST_COLOR = (0.55, 0.57, 0.60, 1.0)
FINGER_COLORS = {
    "ff": (0.93, 0.47, 0.18, 1.0),  # first finger: orange
    "mf": (0.93, 0.78, 0.20, 1.0),  # middle: yellow
    "rf": (0.30, 0.70, 0.36, 1.0),  # ring: green
    "lf": (0.25, 0.68, 0.85, 1.0),  # little: cyan
    "th": (0.82, 0.28, 0.58, 1.0),  # thumb: magenta
}


def _lighter(c, k: float = 0.35):
    return tuple(round(x + k * (1.0 - x), 4) for x in c[:3]) + (c[3],)


def link_color(link_name: str) -> tuple[float, float, float, float]:
    """The RGBA of a hand link's visuals (primitive or mesh)."""
    s = link_name[len(hd.PREFIX):] if link_name.startswith(hd.PREFIX) else link_name
    if s == "wrist":
        return WRIST_COLOR
    if s in ("palm", "lfmetacarpal"):
        return PALM_COLOR
    finger = s[:2]
    if finger in FINGER_COLORS:
        if s.endswith("knuckle"):
            return PALM_COLOR
        return _lighter(FINGER_COLORS[finger]) if s.endswith("distal") else FINGER_COLORS[finger]
    return PALM_COLOR
