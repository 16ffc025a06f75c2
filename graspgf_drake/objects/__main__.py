"""CLI: list split members or pre-build the cache.

    python -m graspgf_drake.objects --list train
    python -m graspgf_drake.objects --build 20 --split train
    python -m graspgf_drake.objects --build 1000 --workers 2   # a fresh machine: every object, on 2 cores
    python -m graspgf_drake.objects --folder my_meshes --units mm --no-procedural --no-ycb --build 100

Each built line says the units a folder mesh was read as, its resting pose and its drop test.
Why pre-build: every command builds the objects it meets on first use, one at a time, and a fresh
machine has none (the splits' grasp files name 511 objects; on a 2-core machine they took over
half an hour, most of it the concave ones' convex decomposition). ``--workers N`` builds them in N processes;
the cache's writes are atomic, so a second command building the same object meanwhile is safe.
"""
from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

from graspgf_drake.objects.asset import MeshError
from graspgf_drake.objects.cli_options import (add_folder_arguments, build_line, check_folder_arguments,
                                              library_kwargs)
from graspgf_drake.objects.library import SPLITS, ObjectLibrary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m graspgf_drake.objects", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cache-dir", type=Path, default=Path(".cache/objects"), help="where built objects live")
    parser.add_argument("--seed", type=int, default=0, help="procedural parameters and split seed")
    parser.add_argument("--instances", type=int, default=60, help="procedural instances per category")
    add_folder_arguments(parser)
    parser.add_argument("--no-ycb", action="store_true", help="leave out the YCB meshes")
    parser.add_argument("--no-procedural", action="store_true", help="leave out the procedural objects")
    parser.add_argument("--list", metavar="SPLIT", help="print the names in SPLIT (a split, 'all' or --split-name)")
    parser.add_argument("--build", metavar="N", type=int, help="build and cache the first N objects of --split")
    parser.add_argument("--split", default="all", help="split used by --build (a split, 'all' or --split-name)")
    parser.add_argument("--workers", type=int, default=1, help="build in N processes (default 1)")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    parser.error = lambda message: parser.exit(2, f"{parser.prog}: error: {message} (see --help)\n")  # one line
    args = parser.parse_args(argv)
    if args.build is not None and args.build < 0:
        parser.error(f"--build {args.build}: the number of objects must be >= 0")
    if args.workers < 1:
        parser.error(f"--workers {args.workers}: must be >= 1")
    if args.instances < 0:
        parser.error(f"--instances {args.instances}: must be >= 0")
    check_folder_arguments(parser, args)
    known_splits = SPLITS + ("all",) + ((args.split_name,) if args.split_name else ())
    for option, value in (("--list", args.list), ("--split", args.split)):
        if value is not None and value not in known_splits:
            parser.error(f"{option} {value!r}: expected one of {', '.join(known_splits)}")
    if args.list is None and args.build is None:
        parser.print_help()
        return 0
    try:
        lib = ObjectLibrary(args.cache_dir, seed=args.seed, instances_per_category=args.instances,
                            include_ycb=not args.no_ycb, include_procedural=not args.no_procedural,
                            **library_kwargs(args))
    except (ValueError, OSError) as exc:
        if args.debug:
            raise
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 1

    def names(split: str) -> list[str]:
        return lib.all_names() if split == "all" else lib.names(split)

    if args.list is not None:
        for name in names(args.list):
            print(f"{name}\t{lib.category_of(name)}\t{lib.split_of(name)}")
    if args.build is not None:
        from tqdm import tqdm

        todo = names(args.split)[: args.build]
        failed = 0
        bar = tqdm(total=len(todo), desc="objects", file=sys.stderr)
        for line, ok in _build_all(lib, todo, args.workers):
            failed += not ok
            tqdm.write(line, file=sys.stdout)
            bar.update()
        bar.close()
        return 1 if failed else 0
    return 0


def _build_all(lib: ObjectLibrary, names: list[str], workers: int):
    """(report line, built?) per object, in this process or in ``workers`` processes (as they finish)."""
    if workers == 1:
        yield from (_build_one(lib, name) for name in names)
        return
    # spawn: each worker a clean interpreter, whatever this one has imported
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn"), initializer=_init_worker,
                             initargs=(lib.config(),)) as pool:
        yield from (f.result() for f in as_completed([pool.submit(_build_in_worker, n) for n in names]))


def _build_one(lib: ObjectLibrary, name: str) -> tuple[str, bool]:
    """Build (or load) one object; its report line and whether it built."""
    start = time.perf_counter()
    try:
        asset = lib.get(name)
    except MeshError as exc:
        return f"FAILED {name}: {exc}", False
    info = lib.build_info(name)
    return (f"{name}: {time.perf_counter() - start:.2f} s (built in {info['build_seconds']:.2f} s, "
            f"{info['collision']} x{info['n_collision_pieces']}, mass {asset.mass:.3f} kg, "
            f"{100 * max(asset.extents):.1f} cm; {build_line(info)})"), True


_WORKER_LIBRARY: ObjectLibrary | None = None


def _init_worker(kwargs: dict) -> None:
    global _WORKER_LIBRARY
    _WORKER_LIBRARY = ObjectLibrary(**kwargs)


def _build_in_worker(name: str) -> tuple[str, bool]:
    return _build_one(_WORKER_LIBRARY, name)


if __name__ == "__main__":
    sys.exit(main())
