"""D's training data (PLAN.md): train.npz, the grasps of the first evaluation set's unseen-category objects and
the extra cones' grasp files.

    python docs/results/category_coverage/make_data.py OUT.npz [EXTRA.npz ...]

The first set evaluates the first 40 objects with grasps of unseen_category.npz, in the file's order (as
graspgf_drake.evaluate selects them); the fresh set starts at object 40, so none of its objects is in OUT.
"""
import sys
from pathlib import Path

import numpy as np

from graspgf_drake.grasps import dataset as gds
from graspgf_drake.score.train import subset_objects

REPO = Path(__file__).resolve().parents[3]
FIRST_SET_OBJECTS = 40

out = Path(sys.argv[1])
train = gds.load(REPO / "datasets/grasps/train.npz")
unseen = gds.load(REPO / "datasets/grasps/unseen_category.npz")
with_grasps = [k for k, n in enumerate(unseen.object_names) if len(unseen.grasps_of(str(n)))]
first = subset_objects(unseen, np.array(with_grasps[:FIRST_SET_OBJECTS]))
extra = gds.GraspDataset.empty()
for path in sys.argv[2:]:
    extra = extra.extend(gds.load(path))
evaluated = set(map(str, unseen.object_names))
overlap = evaluated & set(map(str, extra.object_names))
if overlap:
    raise SystemExit(f"extra files hold objects of unseen_category.npz: {sorted(overlap)}")
gds.save(train.extend(first).extend(extra), out)
cats = {}
for n in first.object_names:
    c = str(n).rsplit("_", 1)[0] if not str(n).startswith("ycb_") else "ycb"
    cats[c] = cats.get(c, 0) + len(first.grasps_of(str(n)))
print(f"{out}: {len(train)} train grasps + {len(first)} of {len(first.object_names)} unseen-category objects "
      f"({', '.join(f'{c} {k}' for c, k in sorted(cats.items()))}) + {len(extra)} of "
      f"{len(extra.object_names)} extra objects")
