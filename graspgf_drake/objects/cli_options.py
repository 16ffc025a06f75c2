"""The mesh-folder options shared by the objects, synthesis and evaluation CLIs.

    --folder DIR [--units {m,cm,mm,auto} | --scale S] [--category-per {folder,file}] [--split-name NAME]
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from graspgf_drake.objects.library import CATEGORY_PER, SPLIT_NAME
from graspgf_drake.objects.mesh_processing import SIZE_RANGE, UNIT_CHOICES


def add_folder_arguments(ap: argparse.ArgumentParser, split_name: bool = True, category: bool = True) -> None:
    """--folder (repeatable), --units / --scale, and optionally --category-per and --split-name."""
    ap.add_argument("--folder", type=Path, action="append", default=[], metavar="DIR",
                    help="a folder of your own meshes (OBJ/STL/PLY/OFF/GLB; repeatable); objects are named "
                         "'folder_<relative path>'")
    add_units_arguments(ap)
    if category:
        ap.add_argument("--category-per", choices=CATEGORY_PER, default=None,
                        help="one category per subfolder (files directly in DIR: DIR's name) or per file "
                             "(default: the subfolder for files in one, else the file)")
    if split_name:
        ap.add_argument("--split-name", default=None, metavar="NAME",
                        help="put every folder mesh in this split of your own (e.g. held_out)")


def add_units_arguments(ap: argparse.ArgumentParser) -> None:
    """--units / --scale (mutually exclusive): what the folder meshes' numbers are."""
    lo, hi = (100 * x for x in SIZE_RANGE)
    units = ap.add_mutually_exclusive_group()
    units.add_argument("--units", choices=UNIT_CHOICES, default="auto",
                       help=f"what the folder meshes' numbers are (default auto: metres if that gives a graspable "
                            f"size of {lo:g}-{hi:g} cm, else cm or mm, with a warning naming the file; a size "
                            f"outside {lo:g}-{hi:g} cm is refused)")
    units.add_argument("--scale", type=float, default=None, metavar="S",
                       help="metres per unit of the folder meshes (e.g. 0.0254 for inches); overrides --units")


def check_folder_arguments(ap: argparse.ArgumentParser, args) -> None:
    """parser.error (one line, exit 2) on a bad --scale / --split-name / --folder."""
    check_units_arguments(ap, args)
    name = getattr(args, "split_name", None)
    if name is not None and not SPLIT_NAME.match(name):
        ap.error(f"--split-name {name!r}: use letters, digits, '_', '-' or '.' (starting with a letter or digit)")
    for folder in args.folder:
        if not folder.is_dir():
            ap.error(f"--folder {folder}: no such directory")


def check_units_arguments(ap: argparse.ArgumentParser, args) -> None:
    """parser.error (one line, exit 2) on a bad --scale."""
    if args.scale is not None and not (math.isfinite(args.scale) and args.scale > 0):
        ap.error(f"--scale {args.scale:g}: must be a finite number > 0 (metres per mesh unit)")


def library_kwargs(args) -> dict:
    """ObjectLibrary keyword arguments for the folder options."""
    return {"folders": list(args.folder), "units": args.units, "scale": args.scale,
            "category_per": getattr(args, "category_per", None), "folder_split": getattr(args, "split_name", None)}


def build_line(info: dict) -> str:
    """Units, resting pose and drop test of a built object, from its meta.json."""
    parts = []
    if info.get("units_guessed"):
        note = next((n for n in info.get("notes", []) if n.startswith("units guessed")), "units guessed")
        parts.append(f"{info.get('source_path')}: {note}")
    elif info.get("source") == "folder":
        parts.append(f"read as {info.get('units', 'm')}")
    rest = info.get("rest_pose") or {}
    if rest.get("source") == "stable_pose" or rest.get("tilt_from_file", 0) > 1e-6:
        parts.append(f"rest pose {rest.get('source')}, turned {rest.get('tilt_from_file', 0):.2f} rad")
    drop = rest.get("drop_test")
    if drop:
        parts.append(f"drop test {'passed' if drop['passed'] else 'FAILED'} ({1e3 * drop['shift']:.1f} mm, "
                     f"{drop['tilt']:.3f} rad)")
    return "; ".join(parts)
