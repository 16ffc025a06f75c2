"""Paired comparison of two evaluation runs: the same episodes, two methods (or two configurations).

Every method evaluated at the same seed sees the same trajectories and targets (``plan``), so two
runs of ``python -m graspgf_drake.evaluate`` over the same grasp files can be compared episode by
episode: only the episodes where exactly one side succeeded carry information, and the exact
McNemar test (a two-sided binomial test of those discordant pairs at 1/2) says whether they lean one
way more than chance would. This is more sensitive than comparing two Wilson intervals, which at 80
episodes are about +-11 points wide near 50 % and so overlap for differences up to ~20 points.

    python -m graspgf_drake.evaluation.compare out/eval_accurate:scripted docs/results/rl120_outcomes:scripted
    python -m graspgf_drake.evaluation.compare RUN_A:residual RUN_B:residual --markdown cmp.md

Each side is ``PATH[:METHOD]``: PATH a run folder (its ``episodes.jsonl``) or a results file; METHOD
one of its methods (without it: every method the two runs share, each paired with itself).
Episodes pair by (split, seed, object, round); a pair whose target grasp differs means the runs did
not use the same grasp files and is refused.

Each episode record names the checkpoint that made it (``checkpoint_sha256``; in a run folder's
``episodes.jsonl`` a record without one takes its policy's checkpoint from the folder's run.json,
which every record there was made with). ``--a-checkpoint`` / ``--b-checkpoint`` (a checkpoint
file or a sha256 prefix) keep one side's episodes of that checkpoint only: this picks one
generation of a retrained policy out of the ``episodes.replaced.jsonl`` that ``evaluate --replace``
fills, and a side holding an episode from more than one checkpoint is refused without it.

    python -m graspgf_drake.evaluation.compare docs/results/episodes.replaced.jsonl:residual docs/results:residual \
        --a-checkpoint checkpoints/residual_120_warm/policy.pt
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from graspgf_drake.atomic_file import sha256
from graspgf_drake.evaluation.plan import EpisodeKey
from graspgf_drake.evaluation.stats import wilson_interval
from graspgf_drake.evaluation.store import ResultsError, load_records


class CompareError(ValueError):
    """Inputs that cannot be compared (the message names the file or the method)."""


def read_records(path: Path | str) -> list[dict]:
    """The episode records of a run folder or a results file, read only (``store.load_records``:
    a torn last line of a killed run is skipped, never cut off)."""
    p = Path(path)
    if p.is_dir():
        p = p / "episodes.jsonl"
    if not p.is_file():
        raise CompareError(f"{path}: no results file (expected a run folder with episodes.jsonl, or the file)")
    try:
        records = load_records(p)
    except ResultsError as e:
        raise CompareError(str(e)) from None
    for r in records:
        if "success" not in r:
            raise CompareError(f"{p}: an episode record without 'success' ({EpisodeKey.from_record(r).id})")
    run_json = p.with_name("run.json")
    if p.name == "episodes.jsonl" and run_json.is_file():  # not episodes.replaced.jsonl: older weights
        try:
            made_with = {pol: v[1] for pol, v in json.loads(run_json.read_text()).get("checkpoints", {}).items()}
        except (ValueError, TypeError, IndexError, AttributeError) as e:
            raise CompareError(f"{run_json}: not an evaluation's run.json ({type(e).__name__}: {e})") from None
        records = [r if "checkpoint_sha256" in r or r.get("policy") not in made_with
                   else {**r, "checkpoint_sha256": made_with[r["policy"]]} for r in records]
    return records


def episode_of(r: dict) -> tuple:
    """(split, seed, object, round): the episode a record is, whichever method ran it (what pairs runs)."""
    return r["split"], int(r["seed"]), r["object"], int(r["round"])


def checkpoint_prefix(text: str) -> str:
    """A ``--a-checkpoint`` / ``--b-checkpoint`` value as a sha256 prefix: a file's own digest, or
    a prefix of at least 6 hex digits."""
    if Path(text).is_file():
        return sha256(text)
    if not re.fullmatch(r"[0-9a-fA-F]{6,64}", text):
        raise CompareError(f"checkpoint {text!r}: neither a file nor a sha256 prefix (6 to 64 hex digits)")
    return text.lower()


def _shas(records: list[dict], method: str) -> str:
    counts: dict[str, int] = {}
    for r in records:
        if r["method"] == method:
            k = (r.get("checkpoint_sha256") or "none")[:12]
            counts[k] = counts.get(k, 0) + 1
    return ", ".join(f"{k} ({n})" for k, n in sorted(counts.items())) or "none"


def of_checkpoint(records: list[dict], method: str, prefix: str | None, side: str, pick: str) -> list[dict]:
    """``records`` with the episodes of ``method`` narrowed to the checkpoint ``prefix`` (None: all,
    which must then come from one checkpoint per episode). ``side`` names the records in an error,
    ``pick`` says how to choose a checkpoint."""
    mine = [r for r in records if r["method"] == method]
    if prefix is not None:
        keep = [r for r in mine if str(r.get("checkpoint_sha256") or "").startswith(prefix)]
        if mine and not keep:
            raise CompareError(f"{side} has no episodes of {method!r} made with checkpoint {prefix[:12]} "
                               f"(its episodes name: {_shas(records, method)})")
        return [r for r in records if r["method"] != method] + keep
    seen: dict[tuple, str | None] = {}
    for r in mine:
        k = episode_of(r)
        if k in seen and seen[k] != r.get("checkpoint_sha256"):
            raise CompareError(f"{side} holds episodes of {method!r} from more than one checkpoint "
                               f"({_shas(records, method)}): pick one with {pick}")
        seen[k] = r.get("checkpoint_sha256")
    return records


def _made_with(records: list[dict], method: str) -> str:
    shas = {r.get("checkpoint_sha256") for r in records if r["method"] == method}
    return "" if shas == {None} else f", checkpoint {_shas(records, method)}"


def exact_mcnemar_p(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p: P(a split at least this uneven) under Binomial(only_a + only_b, 1/2)."""
    n = only_a + only_b
    if n == 0:
        return 1.0
    k = min(only_a, only_b)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


@dataclass
class Paired:
    """One split's paired outcome counts of side A against side B."""

    split: str
    pairs: int
    a_success: int
    b_success: int
    only_a: int
    only_b: int
    unpaired_a: int
    unpaired_b: int

    @property
    def p(self) -> float:
        return exact_mcnemar_p(self.only_a, self.only_b)

    def row(self) -> dict:
        la, ha = wilson_interval(self.a_success, self.pairs)
        lb, hb = wilson_interval(self.b_success, self.pairs)
        return {"split": self.split, "pairs": self.pairs,
                "a_rate": self.a_success / self.pairs if self.pairs else float("nan"), "a_low": la, "a_high": ha,
                "b_rate": self.b_success / self.pairs if self.pairs else float("nan"), "b_low": lb, "b_high": hb,
                "only_a": self.only_a, "only_b": self.only_b, "p": self.p,
                "unpaired_a": self.unpaired_a, "unpaired_b": self.unpaired_b}


def _by_key(records: list[dict], method: str) -> dict[tuple, dict]:
    out = {}
    for r in records:
        if r["method"] == method:
            out.setdefault(episode_of(r), r)
    return out


def pair(records_a: list[dict], method_a: str, records_b: list[dict], method_b: str) -> list[Paired]:
    """Per split (and 'all'), the paired counts of ``method_a`` in A against ``method_b`` in B."""
    a, b = _by_key(records_a, method_a), _by_key(records_b, method_b)
    if not a:
        raise CompareError(f"side A has no episodes of method {method_a!r}")
    if not b:
        raise CompareError(f"side B has no episodes of method {method_b!r}")
    common = sorted(a.keys() & b.keys())
    for k in common:
        ga, gb = a[k].get("grasp"), b[k].get("grasp")
        if ga is not None and gb is not None and int(ga) != int(gb):
            raise CompareError(f"episode {k}: target grasp {ga} in A, {gb} in B: the runs used different "
                               f"grasp files (or different --rounds), their episodes are not the same")
    splits = sorted({k[0] for k in a.keys() | b.keys()})
    out = []
    for split in [*splits, "all"]:
        keys = [k for k in common if split == "all" or k[0] == split]
        sa = [bool(a[k]["success"]) for k in keys]
        sb = [bool(b[k]["success"]) for k in keys]
        out.append(Paired(split, len(keys), sum(sa), sum(sb),
                          sum(x and not y for x, y in zip(sa, sb)), sum(y and not x for x, y in zip(sa, sb)),
                          sum(1 for k in a if (split == "all" or k[0] == split) and k not in b),
                          sum(1 for k in b if (split == "all" or k[0] == split) and k not in a)))
    return out


def split_side(text: str) -> tuple[Path, str | None]:
    """``PATH[:METHOD]`` -> (path, method or None). A method name may hold ':' itself
    (``primitive:nocoll``), so the path is the shortest prefix before a ':' that exists."""
    if Path(text).exists():
        return Path(text), None
    cuts = [i for i, c in enumerate(text) if c == ":"]
    for i in cuts:
        if i and Path(text[:i]).exists():
            return Path(text[:i]), text[i + 1:] or None
    return (Path(text[:cuts[0]]), text[cuts[0] + 1:] or None) if cuts and cuts[0] else (Path(text), None)


def markdown(name_a: str, name_b: str, rows: list[Paired]) -> str:
    lines = [f"| split | paired episodes | A: {name_a} | B: {name_b} | only A / only B won | exact p |",
             "|---|---|---|---|---|---|"]
    for p in rows:
        r = p.row()
        if not p.pairs:
            lines.append(f"| {p.split} | 0 | - | - | - | - |")
            continue
        lines.append(f"| {p.split} | {p.pairs} | {100 * r['a_rate']:.1f} % [{100 * r['a_low']:.1f}, "
                     f"{100 * r['a_high']:.1f}] | {100 * r['b_rate']:.1f} % [{100 * r['b_low']:.1f}, "
                     f"{100 * r['b_high']:.1f}] | {p.only_a} / {p.only_b} | {p.p:.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m graspgf_drake.evaluation.compare",
                                 description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n\n".join(__doc__.split("\n\n")[1:]))
    ap.add_argument("a", help="side A: RUN_FOLDER_OR_JSONL[:METHOD]")
    ap.add_argument("b", help="side B: RUN_FOLDER_OR_JSONL[:METHOD]")
    ap.add_argument("--markdown", type=Path, default=None, help="also write the table(s) to this file")
    ap.add_argument("--a-checkpoint", default=None, metavar="FILE_OR_SHA",
                    help="keep only side A's episodes made with this checkpoint (a file, or a sha256 prefix)")
    ap.add_argument("--b-checkpoint", default=None, metavar="FILE_OR_SHA",
                    help="keep only side B's episodes made with this checkpoint (a file, or a sha256 prefix)")
    ap.add_argument("--allow-unpaired", action="store_true",
                    help="compare the common episodes even when one side has episodes the other lacks")
    args = ap.parse_args(argv)
    try:
        (pa, ma), (pb, mb) = split_side(args.a), split_side(args.b)
        ra, rb = read_records(pa), read_records(pb)
        if ma is None and mb is None:
            methods = sorted({r["method"] for r in ra} & {r["method"] for r in rb})
            if not methods:
                raise CompareError(f"{pa} and {pb} share no method; name one per side as PATH:METHOD")
            pairs = [(m, m) for m in methods]
        elif ma is None or mb is None:
            m = ma or mb
            pairs = [(m, m)]
        else:
            pairs = [(ma, mb)]
        ka = checkpoint_prefix(args.a_checkpoint) if args.a_checkpoint else None
        kb = checkpoint_prefix(args.b_checkpoint) if args.b_checkpoint else None
        blocks = []
        for m_a, m_b in pairs:
            sa = of_checkpoint(ra, m_a, ka, "side A", "--a-checkpoint")
            sb = of_checkpoint(rb, m_b, kb, "side B", "--b-checkpoint")
            rows = pair(sa, m_a, sb, m_b)
            total = rows[-1]
            if (total.unpaired_a or total.unpaired_b) and not args.allow_unpaired:
                raise CompareError(f"{m_a} in {pa}: {total.unpaired_a} episodes without a partner in {pb}, "
                                   f"{total.unpaired_b} the other way: the runs did not cover the same "
                                   f"episodes (pass --allow-unpaired to compare the {total.pairs} common ones)")
            blocks.append(f"### {m_a} ({pa}{_made_with(sa, m_a)}) vs {m_b} ({pb}{_made_with(sb, m_b)})\n\n"
                          + markdown(f"{m_a}", f"{m_b}", rows))
    except CompareError as e:
        print(f"compare: {e}", file=sys.stderr)
        return 2
    text = "\n\n".join(blocks) + "\n"
    print(text, end="")
    if args.markdown:
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
