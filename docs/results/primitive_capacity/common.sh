# Shared by run.sh and run_long.sh (source it from the repository root, .venv active): evaluate a primitive on
# both evaluation sets and pair it with the default primitive's records of the same episodes (made by earlier
# sessions; see docs/results_log.md). PREFIX names a variant's folders: $B/${PREFIX}first_nocoll, compare_${PREFIX}...
B=docs/results/primitive_capacity; C=docs/results/category_coverage

# train_as_default ARCH OUT STEPS: the default primitive's training command (train.npz, validation 10 % by object,
# split seed 0, batch 64, seed 0) for ARCH and STEPS into OUT (resumed if present).
train_as_default() {
  python -m graspgf_drake.score.train --data datasets/grasps/train.npz --val-fraction 0.1 --arch "$1" \
      --out "$2" --epochs 100000 --batch-size 64 --max-steps "$3" --checkpoint-every 500 --val-every 5 \
      --threads ${THREADS:-2} --seed 0
}

# evaluate_sets POLICY CHECKPOINT PREFIX TAG: POLICY on the first set (objects 0-39) and the fresh set (40..) into
# $B/${PREFIX}first_TAG and $B/${PREFIX}fresh_TAG.
evaluate_sets() {
  local set
  for set in "first --objects 40" "fresh --objects-from 40"; do
    python -m graspgf_drake.evaluate --policies "$1" --checkpoint "$2" --splits seen_unseen unseen_category \
        ${set#* } --seeds 0 --rounds 2 --workers 2 --no-progress --out $B/${3}${set%% *}_$4
  done
}

# pair_nocoll PREFIX: the variant's primitive:nocoll records against the default's (the fresh set per split).
pair_nocoll() {
  python -m graspgf_drake.evaluation.compare $B/${1}first_nocoll:primitive:nocoll \
      $C/first_nocoll_default:primitive:nocoll --markdown $B/compare_${1}first_nocoll.md
  python -m graspgf_drake.evaluation.compare $B/${1}fresh_nocoll:primitive:nocoll \
      $C/fresh_nocoll_default:primitive:nocoll --allow-unpaired --markdown $B/compare_${1}fresh_nocoll_unseen.md
  python -m graspgf_drake.evaluation.compare $B/${1}fresh_nocoll:primitive:nocoll \
      $C/fresh_nocoll_default_seen:primitive:nocoll --allow-unpaired --markdown $B/compare_${1}fresh_nocoll_seen.md
}

# pair_timed PREFIX: the variant's primitive_timed records against the default's.
pair_timed() {
  python -m graspgf_drake.evaluation.compare $B/${1}first_timed:primitive_timed docs/results:primitive_timed \
      --allow-unpaired --markdown $B/compare_${1}first_timed.md
  python -m graspgf_drake.evaluation.compare $B/${1}fresh_timed:primitive_timed \
      docs/results/fresh/main:primitive_timed --allow-unpaired --markdown $B/compare_${1}fresh_timed.md
}
