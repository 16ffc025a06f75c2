#!/usr/bin/env bash
# The committed grasp data set's synthesis campaign (issue 13): resumable, one worker per call.
# Rerun it to continue where it stopped; WORKERS=2 on an idle machine. Held-out splits first so a
# short run covers all three splits; then the rest of each split, train before unseen_category's
# remaining objects (mostly cones: 3.4 kept grasps per 84 worker-s, against 4.6 per 55 s for train's
# remaining mugs, spheres and ellipsoids).
set -euo pipefail
cd "$(dirname "$0")/.."
W="${WORKERS:-1}"
for spec in "unseen_category 20" "seen_unseen 40" "unseen_category 40" "train 200" "seen_unseen 96" "unseen_category 71" "train 375" "unseen_category 142"; do
  set -- $spec
  python -m graspgf_drake.grasps.synthesize --split "$1" --objects "$2" --workers "$W" --out "datasets/grasps/$1.npz"
done
