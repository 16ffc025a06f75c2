#!/usr/bin/env bash
# The committed grasp data set's synthesis campaign (issue 13): resumable, one worker per call.
# Rerun it to continue where it stopped; WORKERS=2 on an idle machine. Held-out splits first so a
# short run covers all three splits; then the rest of each split.
set -euo pipefail
cd "$(dirname "$0")/.."
W="${WORKERS:-1}"
for spec in "unseen_category 20" "seen_unseen 40" "unseen_category 40" "train 200" "seen_unseen 96" "unseen_category 142" "train 375"; do
  set -- $spec
  python -m graspgf_drake.grasps.synthesize --split "$1" --objects "$2" --workers "$W" --out "datasets/grasps/$1.npz"
done
