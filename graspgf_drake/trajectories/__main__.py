"""Command line: ``python -m graspgf_drake.trajectories {generate,plot}``."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from .patterns import DEFAULT_PATTERN_FILE, PatternSet, generate_patterns, pattern_statistics


def _print_stats(title: str, stats: dict[str, float]) -> None:
    print(title)
    for key, value in stats.items():
        print(f"  {key:28s} {value:.4f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m graspgf_drake.trajectories",
                                     description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    gen = sub.add_parser("generate", help="synthesise a pattern set and write it (.npz)")
    gen.add_argument("--out", default=str(DEFAULT_PATTERN_FILE), help="output .npz path")
    gen.add_argument("--n", type=int, default=200, help="number of patterns")
    gen.add_argument("--n-train", type=int, default=150, help="patterns in the training split")
    gen.add_argument("--seed", type=int, default=0)
    plot = sub.add_parser("plot", help="plot sampled trajectories (PNG) and print statistics")
    plot.add_argument("--out", required=True, help="output .png path")
    plot.add_argument("--patterns", default=str(DEFAULT_PATTERN_FILE), help="pattern .npz file")
    plot.add_argument("--split", choices=("train", "test"), default="train")
    plot.add_argument("--n", type=int, default=12, help="number of trajectories")
    plot.add_argument("--seed", type=int, default=0)
    plot.add_argument("--no-mix", action="store_true", help="one pattern per episode (evaluation)")
    args = parser.parse_args(argv)

    if args.command == "generate":
        pattern_set = generate_patterns(args.n, args.n_train, args.seed)
        path = pattern_set.save(args.out)
        print(f"wrote {path}: train {pattern_set.train.shape}, test {pattern_set.test.shape}, "
              f"rotation_change {pattern_set.rotation_change.shape}")
        both = np.concatenate([pattern_set.train, pattern_set.test])
        _print_stats("pattern statistics (normalised; times as fraction of the window):",
                     pattern_statistics(both))
        deg = np.rad2deg(np.abs(pattern_set.rotation_change))
        print(f"  |rotation change| deg mean (roll, pitch, yaw) {np.round(deg.mean(axis=0), 1)}, "
              f"fraction in 10-60 deg {np.mean((deg >= 10) & (deg <= 60)):.3f}")
        return 0

    from .plot import plot_pattern_set  # matplotlib only when plotting

    pattern_set = PatternSet.load(args.patterns)
    path, stats = plot_pattern_set(pattern_set, args.out, args.n, args.seed, args.split,
                                   not args.no_mix)
    print(f"wrote {path}")
    _print_stats("sampled trajectory statistics:", stats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
