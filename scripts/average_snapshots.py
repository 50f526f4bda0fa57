"""Average a training run's last snapshots into one checkpoint (weight averaging).

    python scripts/average_snapshots.py RUN --from-step 6205 --out runs/averaged

``RUN`` is a ``coordar train`` folder trained with ``--snapshot-minutes``; every
``RUN/snapshots/stepN`` with ``N >= --from-step`` (and, with ``--to-step``, ``N <= --to-step``),
and with ``--with-model`` the run's last model, goes into the mean
(:func:`coordar.checkpoint.average_checkpoints`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from coordar.checkpoint import average_checkpoints, load_checkpoint_config
from coordar.errors import CheckpointError


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run", type=Path, help="a training run's folder")
    parser.add_argument("--from-step", type=int, required=True)
    parser.add_argument("--to-step", type=int, default=0, help="0: the last snapshot")
    parser.add_argument("--with-model", action="store_true",
                        help="also the run's last model (RUN/model), after the snapshots")
    parser.add_argument("--out", required=True, help="the averaged checkpoint's name")
    args = parser.parse_args()
    # each snapshot's step as its meta records it, as the trainer and the learning curve read them
    steps = sorted((int(load_checkpoint_config(js)["meta"]["step"]), js.with_suffix(""))
                   for js in (args.run / "snapshots").glob("step*.json"))
    chosen = [p for s, p in steps
              if s >= args.from_step and (not args.to_step or s <= args.to_step)]
    if not chosen:
        print(f"error: no snapshot of {args.run} in the steps asked", file=sys.stderr)
        return 2
    if args.with_model:
        chosen.append(args.run / "model")
    try:
        weights, _ = average_checkpoints(chosen, args.out)
    except CheckpointError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"averaged {len(chosen)} snapshots ({', '.join(p.name for p in chosen)}) -> {weights}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
