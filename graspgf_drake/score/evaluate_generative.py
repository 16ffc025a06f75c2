"""Generative check of a trained GraspGF: sample grasp joints from noise, verify them in Drake.

    python -m graspgf_drake.score.evaluate_generative --grasps data/grasps/unseen_category.npz \
        --checkpoint checkpoints/graspgf_primitive_1592.pt --objects 10 --samples 2

For held-out (o, b) pairs (each verified grasp's object cloud and wrist pose), joints are sampled
with the probability-flow ODE from t = 1 to 0 and lift-tested twice with the same verifier that
built the data set. The pass rate says how often the learned distribution p(J | o, b) produces a
working grasp for a wrist pose that is graspable; the data set's own J* pass by construction.
A reference row verifies the mean training posture at the same wrist poses (a "no model" baseline).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from graspgf_drake.model_paths import PRIMITIVE_CHECKPOINT


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--grasps", type=Path, required=True, help="held-out verified grasp set (o, b pairs)")
    ap.add_argument("--checkpoint", type=Path, default=PRIMITIVE_CHECKPOINT,
                    help="score network checkpoint (default: the committed primitive, graspgf_drake.model_paths)")
    ap.add_argument("--objects", type=int, default=10)
    ap.add_argument("--samples", type=int, default=2, help="sampled joint vectors per (o, b)")
    ap.add_argument("--steps", type=int, default=100, help="ODE steps")
    ap.add_argument("--mean-posture-from", type=Path, default=None,
                    help="training set whose mean joints give the baseline row (default: skip)")
    ap.add_argument("--cache-dir", type=Path, default=Path(".cache/objects"))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    import torch
    from tqdm import tqdm

    from graspgf_drake.grasps.dataset import load
    from systems.grasp_verifier import GraspVerifier
    from graspgf_drake.objects import ObjectLibrary
    from graspgf_drake.score.checkpoint import load_score_model
    from graspgf_drake.score.sampling import sample_joints

    torch.set_num_threads(1)
    ds = load(args.grasps)
    model, _ = load_score_model(args.checkpoint)
    lib = ObjectLibrary(cache_dir=args.cache_dir)
    mean_q = load(args.mean_posture_from).joints.mean(axis=0) if args.mean_posture_from else None
    rng = np.random.default_rng(args.seed)
    passed = tested = base_passed = base_tested = 0
    t0 = time.perf_counter()
    names = [str(n) for n in ds.object_names[:args.objects]]
    for name in tqdm(names, desc="objects", file=sys.stderr):
        g = int(ds.grasps_of(name)[0])
        obj = lib.get(name)
        verifier = GraspVerifier(obj)
        q = sample_joints(model, obj.cloud, ds.wrist_pos[g], ds.wrist_quat[g], n=args.samples, steps=args.steps,
                          seed=args.seed + g)
        for joints in q:
            ok, _ = verifier.verify(joints, ds.wrist_pos[g], ds.wrist_quat[g], rng=rng)
            passed += ok
            tested += 1
        if mean_q is not None:
            ok, _ = verifier.verify(mean_q, ds.wrist_pos[g], ds.wrist_quat[g], rng=rng)
            base_passed += ok
            base_tested += 1
    from graspgf_drake.evaluation.stats import wilson_interval

    lo, hi = wilson_interval(passed, tested)
    print(f"{args.grasps.name}: sampled grasps passing the lift test twice: {passed}/{tested} "
          f"({passed / max(tested, 1):.1%}, 95 % Wilson [{lo:.1%}, {hi:.1%}]) over {len(names)} objects, "
          f"{time.perf_counter() - t0:.0f} s")
    if mean_q is not None:
        lo, hi = wilson_interval(base_passed, base_tested)
        print(f"baseline (mean training posture at the same wrist poses): {base_passed}/{base_tested} "
              f"({base_passed / max(base_tested, 1):.1%}, 95 % Wilson [{lo:.1%}, {hi:.1%}])")


if __name__ == "__main__":
    main()
