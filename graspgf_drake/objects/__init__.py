"""Object library: procedural, YCB and folder meshes -> simulation-ready `ObjectAsset`s.

See `library.py` for the split rule and `builder.py` for the cache layout.
"""
from graspgf_drake.objects.asset import MeshError, ObjectAsset
from graspgf_drake.objects.library import DEFAULT_UNSEEN, SPLITS, ObjectLibrary, quick_object_names

__all__ = ["MeshError", "ObjectAsset", "ObjectLibrary", "SPLITS", "DEFAULT_UNSEEN", "quick_object_names"]
