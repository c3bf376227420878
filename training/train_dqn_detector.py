"""Train the DQN on the HPID cropped at the face detector's boxes (issue 16), in the lookup backend.

``python training/train_dqn_detector.py --hpid ../shared/hpid [--preset default] [--fallback keep] [--out DIR]
[--total-steps N] [--eval-every N]``

The same run as ``train_dqn.py`` (the preset's config, its Table III, best checkpoint on the train split), on
``load_hpid(crop="detector")``: every frame cropped at dlib's box, frames without a face taking the fallback.
Score it with ``mjfrontal evaluate --crop detector --backend lookup --agent DIR/best.safetensors``.
"""
import argparse
import json
import sys

from mjfrontal.arguments import count
from mjfrontal.data.crops import FALLBACKS
from mjfrontal.data.hpid import load_hpid
from mjfrontal.training.config import PRESETS, get_preset
from mjfrontal.training.dqn import train_dqn


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="train_dqn_detector.py", description=__doc__.splitlines()[0])
    p.add_argument("--hpid", required=True, metavar="PATH", help="the HPID folder (or an HPID-layout export)")
    p.add_argument("--preset", choices=sorted(PRESETS), default="default")
    p.add_argument("--fallback", choices=FALLBACKS, default="keep")
    p.add_argument("--total-steps", type=count, metavar="N", help="stop after N steps (the preset's schedule kept)")
    p.add_argument("--eval-every", type=count, metavar="N", help="steps between checkpoints + evaluations")
    p.add_argument("--cache-dir", metavar="PATH")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--out", metavar="DIR", help="run folder (default runs/dqn-<preset>-detector)")
    args = p.parse_args(argv)
    faces = load_hpid(args.hpid, args.cache_dir, crop="detector", fallback=args.fallback)
    overrides = {k: v for k, v in (("total_steps", args.total_steps), ("eval_every", args.eval_every)) if v}
    summary = train_dqn(get_preset(args.preset, **overrides), faces, args.out or f"runs/dqn-{args.preset}-detector",
                        resume=args.resume)
    print(json.dumps({k: summary[k] for k in ("out_dir", "steps", "best", "table3", "seconds")}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
