"""Export a small inference checkpoint (config + EMA weights, fp16) from a training checkpoint.

    python -m graspgf_drake.score.export out/score/last.pt checkpoints/graspgf_primitive_1592.pt
"""

from __future__ import annotations

from pathlib import Path

from graspgf_drake.score.checkpoint import export_inference_checkpoint


def main(argv=None) -> None:
    import argparse
    ap = argparse.ArgumentParser(description="Export a small inference checkpoint (EMA weights only).")
    ap.add_argument("src", type=Path, help="training checkpoint (last.pt)")
    ap.add_argument("dst", type=Path, help="output file, e.g. checkpoints/graspgf_primitive_1592.pt")
    ap.add_argument("--fp32", action="store_true", help="keep fp32 weights (twice the size)")
    args = ap.parse_args(argv)
    out = export_inference_checkpoint(args.src, args.dst, half=not args.fp32)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
