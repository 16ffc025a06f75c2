"""Object library: procedural, YCB and folder meshes -> simulation-ready `ObjectAsset`s.

See `library.py` for the split rule and `builder.py` for the cache layout. The library (and with it
trimesh) loads on first use of its names, so modules that only need `asset` (the grasp data set
format, hence score-network training on a machine with just numpy and torch) do not pull it in.
"""
from graspgf_drake.objects.asset import MeshError, ObjectAsset

__all__ = ["MeshError", "ObjectAsset", "ObjectLibrary", "SPLITS", "DEFAULT_UNSEEN", "quick_object_names"]
_FROM_LIBRARY = ("ObjectLibrary", "SPLITS", "DEFAULT_UNSEEN", "quick_object_names")


def __getattr__(name: str):
    if name in _FROM_LIBRARY:
        from graspgf_drake.objects import library
        return getattr(library, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
