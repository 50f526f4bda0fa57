"""``coordar contact-sheet``: a PNG grid of sample pairs from a pair dataset.

Each row is one pair: reference RGB, reference mask, reference depth, query RGB, query mask,
query depth, with the pair's relative rotation, visible fraction and object name written on it.

Example::

    coordar contact-sheet --data data/train --out sheet.png --rows 16
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, help="pair dataset folder")
    parser.add_argument("--out", required=True, help="PNG file to write")
    parser.add_argument("--rows", type=int, default=12, help="number of pairs shown")
    parser.add_argument("--seed", type=int, default=0, help="which pairs: random sample seed")
    parser.add_argument("--first", action="store_true", help="show the first pairs instead")


def _depth_to_color(depth, mask):
    import cv2
    import numpy as np

    valid = depth > 0
    out = np.zeros(depth.shape + (3,), np.uint8)
    if valid.any():
        ref = depth[valid & mask] if (valid & mask).any() else depth[valid]
        lo, hi = np.percentile(ref, 1), np.percentile(ref, 99)
        span = max(hi - lo, 1e-3)
        lo, hi = lo - 0.5 * span, hi + 0.5 * span
        scaled = np.clip((depth - lo) / (hi - lo), 0, 1)
        out = cv2.applyColorMap((255 * (1 - scaled)).astype(np.uint8), cv2.COLORMAP_TURBO)[..., ::-1]
        out[~valid] = 0
    return out


def run(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from coordar.data.pairs import PairDataset

    ds = PairDataset(args.data)
    n = len(ds)
    if n == 0:
        print(f"error: {args.data} holds no pairs")
        return 2
    rows = min(args.rows, n)
    idx = (np.arange(rows) if args.first else
           np.sort(np.random.default_rng(args.seed).choice(n, rows, replace=False)))
    tiles = []
    for i in idx:
        p = ds[int(i)]
        name = ds.objects.get(p.object_id, {}).get("name", str(p.object_id))
        cells = [p.ref_rgb, np.repeat(p.ref_mask[..., None] * 255, 3, 2).astype(np.uint8),
                 _depth_to_color(p.ref_depth, p.ref_mask), p.qry_rgb,
                 np.repeat(p.qry_mask[..., None] * 255, 3, 2).astype(np.uint8),
                 _depth_to_color(p.qry_depth, p.qry_mask)]
        row = np.concatenate([np.pad(c, ((1, 1), (1, 1), (0, 0))) for c in cells], axis=1)
        label = f"#{i} {name} rot {p.rot_deg:.0f} deg visib {p.visib_fract:.2f}"
        bar = np.full((16, row.shape[1], 3), 255, np.uint8)
        cv2.putText(bar, label, (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1,
                    cv2.LINE_AA)
        tiles.append(np.concatenate([bar, row], axis=0))
    sheet = np.concatenate(tiles, axis=0)
    header = np.full((18, sheet.shape[1], 3), 230, np.uint8)
    cv2.putText(header, "ref rgb | ref mask | ref depth | query rgb | query mask | query depth",
                (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    sheet = np.concatenate([header, sheet], axis=0)
    if not cv2.imwrite(args.out, sheet[..., ::-1]):
        print(f"error: could not write {args.out}")
        return 2
    print(f"wrote {args.out} ({rows} pairs of {n})")
    return 0
