"""Pictures of pose estimates, written as PNG: what ``coordar demo`` and ``coordar track`` show.

- :func:`draw_pose_box`: an object's 3D bounding box projected through a pose onto an image
  (predicted red, ground truth green by convention, :data:`PRED_COLOR` / :data:`GT_COLOR`).
- :func:`roc_to_rgb`: a ROC map (normalised coordinates, about [0, 1]^3) as a colour image,
  x -> red, y -> green, z -> blue; background dark grey.
- :func:`trace_generation` and :func:`token_step_grid`: the masked-AR sampler re-run pass by
  pass (the same loop as :meth:`coordar.nn.mar.MaskedARDecoder.generate`), every intermediate
  token grid decoded, and drawn as a row of panels: the token map filling in step by step.
- :func:`plot_tracking`: error over time of a tracked sequence (matplotlib, Agg backend).
- Layout helpers: :func:`caption`, :func:`hstack`, :func:`grid`, :func:`zoom_to_mask`,
  :func:`save_png`.

Images are HxWx3 uint8 RGB everywhere (OpenCV is used for drawing; :func:`save_png` converts to
BGR on write). Nothing here changes an estimate.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np

from coordar.errors import InputError
from coordar.geometry.camera import project
from coordar.geometry.transforms import transform_points
from coordar.validation import check_intrinsics, check_transform

#: RGB colour of the predicted pose / of the ground-truth pose.
PRED_COLOR = (235, 45, 45)
GT_COLOR = (40, 205, 70)
#: Grey of ROC-map background pixels.
ROC_BACKGROUND_GREY = 40

#: The 12 edges of a box whose corners are indexed by bits (x, y, z) = (i & 1, i >> 1 & 1, i >> 2).
BOX_EDGES = ((0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7),
             (0, 4), (1, 5), (2, 6), (3, 7))


# ------------------------------------------------------------------------------ 3D boxes
def box_corners(points_obj: np.ndarray) -> np.ndarray:
    """(8, 3) corners of the axis-aligned bounding box of (N, 3) object-frame points (metres);
    corner ``i`` takes the max along x, y, z where bits 0, 1, 2 of ``i`` are set."""
    pts = np.asarray(points_obj, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise InputError(f"points_obj: expected (N, 3) points, got shape {pts.shape}")
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return np.array([[hi[0] if i & 1 else lo[0], hi[1] if i & 2 else lo[1],
                      hi[2] if i & 4 else lo[2]] for i in range(8)])


def draw_pose_box(rgb: np.ndarray, T_cam_obj: np.ndarray, K: np.ndarray,
                  corners_obj: np.ndarray, color: tuple[int, int, int] = PRED_COLOR,
                  thickness: int = 2, axes: bool = True) -> np.ndarray:
    """A copy of ``rgb`` with the box ``corners_obj`` (8, 3) drawn at pose ``T_cam_obj``.

    Args:
        rgb: HxWx3 uint8 image of the camera with intrinsics ``K`` (3x3, pixels).
        T_cam_obj: 4x4 object pose in that camera (metres).
        corners_obj: (8, 3) object-frame corners, e.g. from :func:`box_corners`.
        color: RGB line colour. thickness: line width in pixels.
        axes: also draw the object's x/y/z axes from the box centre (red/green/blue tips
            shaded by ``color``), so a pose turned by a box symmetry still looks different.

    Edges behind the camera are skipped; nothing is clipped silently otherwise (OpenCV clips
    lines at the image border).
    """
    img = np.ascontiguousarray(np.asarray(rgb, dtype=np.uint8).copy())
    T_cam_obj = check_transform(T_cam_obj, "T_cam_obj")
    K = check_intrinsics(K)
    corners = np.asarray(corners_obj, dtype=np.float64)
    if corners.shape != (8, 3):
        raise InputError(f"corners_obj: expected (8, 3), got {corners.shape}")
    uv, z = project(transform_points(T_cam_obj, corners), K)
    for a, b in BOX_EDGES:
        if z[a] > 0 and z[b] > 0:
            cv2.line(img, _pt(uv[a]), _pt(uv[b]), color, thickness, cv2.LINE_AA)
    if axes:
        centre = corners.mean(axis=0)
        half = 0.5 * (corners.max(axis=0) - corners.min(axis=0))
        ends = np.vstack([centre, centre + np.diag(half)])  # (4, 3): centre, x, y, z tips
        uv_a, z_a = project(transform_points(T_cam_obj, ends), K)
        tint = np.asarray(color, dtype=np.float64)
        for k, base in enumerate(((255, 60, 60), (60, 255, 60), (60, 120, 255))):
            if z_a[0] > 0 and z_a[k + 1] > 0:
                c = tuple(int(v) for v in 0.5 * np.asarray(base) + 0.5 * tint)
                cv2.line(img, _pt(uv_a[0]), _pt(uv_a[k + 1]), c, max(1, thickness - 1),
                         cv2.LINE_AA)
    return img


def _pt(uv: np.ndarray) -> tuple[int, int]:
    return int(round(float(np.clip(uv[0], -1e5, 1e5)))), int(round(float(np.clip(uv[1], -1e5,
                                                                                  1e5))))


def zoom_to_mask(rgb: np.ndarray, mask: np.ndarray, margin: float = 2.5, size: int = 320
                 ) -> np.ndarray:
    """A ``size`` x ``size`` close-up of ``rgb`` around ``mask`` (a square ``margin`` times the
    mask box, clamped to the image); the whole image resized when the mask is empty."""
    mask = np.asarray(mask, dtype=bool)
    H, W = mask.shape
    if not mask.any():
        return cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)
    v, u = np.nonzero(mask)
    cu, cv_ = (u.min() + u.max()) / 2.0, (v.min() + v.max()) / 2.0
    side = int(np.clip(margin * max(u.max() - u.min() + 1, v.max() - v.min() + 1), 16,
                       min(H, W)))
    u0 = int(np.clip(round(cu - side / 2), 0, W - side))
    v0 = int(np.clip(round(cv_ - side / 2), 0, H - side))
    crop = rgb[v0:v0 + side, u0:u0 + side]
    interp = cv2.INTER_AREA if side > size else cv2.INTER_LINEAR
    return cv2.resize(crop, (size, size), interpolation=interp)


# ------------------------------------------------------------------------------ ROC maps
def roc_to_rgb(roc: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """HxWx3 ROC map (normalised coordinates) -> HxWx3 uint8 colours (clipped to [0, 1]).

    Args:
        roc: HxWx3 float.
        valid: HxW bool object pixels; default: pixels where any coordinate is non-zero
            (ROC maps hold exactly 0 at the background).
    """
    roc = np.asarray(roc, dtype=np.float32)
    if roc.ndim != 3 or roc.shape[2] != 3:
        raise InputError(f"roc: expected an HxWx3 map, got shape {roc.shape}")
    if valid is None:
        valid = np.any(roc != 0, axis=-1)
    valid = np.asarray(valid, dtype=bool)
    if valid.shape != roc.shape[:2]:
        raise InputError(f"valid: shape {valid.shape} does not match roc {roc.shape[:2]}")
    img = np.full(roc.shape, ROC_BACKGROUND_GREY, np.uint8)
    img[valid] = (np.clip(roc[valid], 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    return img


def roc_error_to_rgb(roc_pred: np.ndarray, roc_gt: np.ndarray, valid: np.ndarray,
                     max_error: float = 0.2) -> np.ndarray:
    """Per-pixel distance between two ROC maps (normalised units, 1 = the reference's estimated
    diameter) as a colour map, 0 black to ``max_error`` and above yellow-white (inferno)."""
    err = np.linalg.norm(np.asarray(roc_pred, np.float32) - np.asarray(roc_gt, np.float32),
                         axis=-1)
    scaled = (np.clip(err / max_error, 0.0, 1.0) * 255).astype(np.uint8)
    img = cv2.cvtColor(cv2.applyColorMap(scaled, cv2.COLORMAP_INFERNO), cv2.COLOR_BGR2RGB)
    img[~np.asarray(valid, dtype=bool)] = ROC_BACKGROUND_GREY
    return img


# ---------------------------------------------------------------------------- layout
def caption(img: np.ndarray, text: str | Sequence[str], height: int | None = None,
            scale: float = 0.45) -> np.ndarray:
    """``img`` with a dark caption bar on top holding ``text`` (one line per string)."""
    lines = [text] if isinstance(text, str) else list(text)
    line_h = int(round(22 * scale / 0.45))
    bar_h = height if height is not None else line_h * len(lines) + 6
    bar = np.full((bar_h, img.shape[1], 3), 25, np.uint8)
    for i, line in enumerate(lines):
        cv2.putText(bar, line, (5, line_h * (i + 1) - 4), cv2.FONT_HERSHEY_SIMPLEX, scale,
                    (235, 235, 235), 1, cv2.LINE_AA)
    return np.concatenate([bar, np.asarray(img, dtype=np.uint8)], axis=0)


def _fit_height(img: np.ndarray, height: int) -> np.ndarray:
    if img.shape[0] == height:
        return img
    w = max(1, int(round(img.shape[1] * height / img.shape[0])))
    interp = cv2.INTER_NEAREST if img.shape[0] < height else cv2.INTER_AREA
    return cv2.resize(img, (w, height), interpolation=interp)


def hstack(images: Sequence[np.ndarray], pad: int = 4, height: int | None = None) -> np.ndarray:
    """Images side by side, scaled to a common height (the first one's by default)."""
    if not images:
        raise InputError("images: expected at least one image")
    height = height or images[0].shape[0]
    parts = []
    for i, img in enumerate(images):
        if i:
            parts.append(np.full((height, pad, 3), 255, np.uint8))
        parts.append(_fit_height(np.asarray(img, dtype=np.uint8), height))
    return np.concatenate(parts, axis=1)


def grid(images: Sequence[np.ndarray], cols: int, pad: int = 4) -> np.ndarray:
    """Equal-sized images in rows of ``cols`` (the last row padded with white)."""
    if not images:
        raise InputError("images: expected at least one image")
    h, w = images[0].shape[:2]
    blank = np.full((h, w, 3), 255, np.uint8)
    rows = []
    for r in range(0, len(images), cols):
        row = [cv2.resize(im, (w, h)) if im.shape[:2] != (h, w) else im
               for im in images[r:r + cols]]
        row += [blank] * (cols - len(row))
        rows.append(hstack(row, pad=pad, height=h))
    sep = np.full((pad, rows[0].shape[1], 3), 255, np.uint8)
    out = [rows[0]]
    for row in rows[1:]:
        out += [sep, row]
    return np.concatenate(out, axis=0)


def save_png(path: str | os.PathLike, rgb: np.ndarray) -> str:
    """Write an RGB uint8 image as PNG (folders created); returns the path."""
    path = os.fspath(path)
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    if not cv2.imwrite(path, cv2.cvtColor(np.asarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2BGR)):
        raise OSError(f"path: could not write {path}")
    return path


# ------------------------------------------------------------------- generation trace
@dataclass
class GenerationStep:
    """The token grid after one pass of the masked-AR sampler, for one pair.

    Attributes:
        step: pass number, 1-based. steps: passes in all.
        known: (g, g) bool, tokens committed after this pass.
        new: (g, g) bool, tokens committed by this pass.
        ids: (g, g) int64 committed token ids (-1 where not yet committed).
        probability: (g, g) float32 confidence of the committed tokens (0 elsewhere).
        preview_roc: (R, R, 3) float32, the ROC map decoded from the committed tokens plus
            the current best guess at the uncommitted ones (background 0).
        preview_mask: (R, R) bool, where that decoded map says "object".
    """

    step: int
    steps: int
    known: np.ndarray
    new: np.ndarray
    ids: np.ndarray
    probability: np.ndarray
    preview_roc: np.ndarray
    preview_mask: np.ndarray


def trace_generation(net, reference_crops: Sequence, query_crop, steps: int = 8,
                     schedule: str = "cosine", order: str = "random", temperature: float = 0.0,
                     seed: int = 0) -> list[list[GenerationStep]]:
    """Re-run the network's token generation pass by pass and decode every intermediate grid.

    It runs :meth:`coordar.nn.mar.MaskedARDecoder.generate` itself with an ``on_step`` hook, so
    with the same arguments the last step's ids equal what
    :meth:`coordar.nn.model.CoordARNet.predict_views` returns for the same batch
    (``tests/demo/test_viz_and_tracking.py`` checks it).

    Args:
        net: a :class:`~coordar.nn.model.CoordARNet` with the token head.
        reference_crops: cropped reference views (``coordar.views.crops.CroppedView``), one per
            pair. query_crop: the cropped query, shared by every pair.
        steps, schedule, order, temperature, seed: as for ``predict_views``.

    Returns:
        One list of :class:`GenerationStep` (``steps`` long) per reference, in input order.

    Raises:
        InputError: a network without the token head, or no reference.
    """
    import torch

    from coordar.nn.mar import ORDERS, reveal_counts

    if getattr(getattr(net, "config", None), "head", None) != "tokens":
        raise InputError("net: the generation trace needs a CoordARNet with the token head")
    if not reference_crops:
        raise InputError("reference_crops: expected at least one cropped reference")
    if order not in ORDERS:
        raise InputError(f"order: expected one of {ORDERS}, got {order!r}")
    dec, tok = net.decoder, net.tokenizer
    g = net.config.tokenizer.grid
    was_training = net.training
    net.eval()
    try:
        with torch.no_grad():
            cond, _ = net.encode_views(list(reference_crops), [query_crop])  # (B, T, C)
            B = cond.shape[0]
            gen = torch.Generator(device=cond.device).manual_seed(int(seed))
            n_steps = len(reveal_counts(dec.num_tokens, steps, schedule))
            trace: list[list[GenerationStep]] = [[] for _ in range(B)]

            def record(s, ids, probs, known, new, pick):
                preview_ids = torch.where(known, ids, pick)  # (B, T)
                roc, mask_logit = tok.decode_ids(preview_ids)  # (B, 3, R, R), (B, 1, R, R)
                mask = torch.sigmoid(mask_logit.float())[:, 0] > 0.5  # (B, R, R)
                roc = roc.float().permute(0, 2, 3, 1) * mask[..., None]  # (B, R, R, 3)
                for b in range(B):
                    trace[b].append(GenerationStep(  # copies: the loop keeps writing in place
                        step=s + 1, steps=n_steps,
                        known=known[b].view(g, g).cpu().numpy().copy(),
                        new=new[b].view(g, g).cpu().numpy(),
                        ids=torch.where(known[b], ids[b], -1).view(g, g).cpu().numpy(),
                        probability=torch.where(known[b], probs[b], 0.0).view(g, g).cpu().numpy(),
                        preview_roc=roc[b].cpu().numpy(), preview_mask=mask[b].cpu().numpy()))

            dec.generate(cond, tok.codebook, steps=steps, schedule=schedule, order=order,
                         temperature=temperature, generator=gen, on_step=record)
    finally:
        net.train(was_training)
    return trace


def token_step_panel(step: GenerationStep, size: int = 192) -> np.ndarray:
    """One pass as a picture: committed tokens in their decoded ROC colours, uncommitted ones
    dimmed, the ones committed by this pass outlined in yellow; ``size`` pixels square."""
    R = step.preview_roc.shape[0]
    g = step.known.shape[0]
    cell = R // g
    img = roc_to_rgb(step.preview_roc, step.preview_mask).astype(np.float32)
    known_px = np.kron(step.known, np.ones((cell, cell), bool))  # (R, R)
    img[~known_px] = 0.25 * img[~known_px] + 0.75 * 70.0
    img = cv2.resize(img.astype(np.uint8), (size, size), interpolation=cv2.INTER_NEAREST)
    c = size / g
    for i in range(g + 1):  # the token grid
        x = int(round(i * c))
        cv2.line(img, (x, 0), (x, size), (90, 90, 90), 1)
        cv2.line(img, (0, x), (size, x), (90, 90, 90), 1)
    for r, col in zip(*np.nonzero(step.new)):
        cv2.rectangle(img, (int(round(col * c)), int(round(r * c))),
                      (int(round((col + 1) * c)) - 1, int(round((r + 1) * c)) - 1),
                      (255, 220, 0), 2)
    return img


def token_step_grid(trace: Sequence[GenerationStep], cols: int = 4, size: int = 192
                    ) -> np.ndarray:
    """All passes of one pair's trace, captioned ``pass s/S: n/T tokens``, in rows of ``cols``."""
    if not trace:
        raise InputError("trace: expected at least one GenerationStep")
    panels = []
    for st in trace:
        n, total = int(st.known.sum()), st.known.size
        text = f"pass {st.step}/{st.steps}: {n}/{total} tokens (+{int(st.new.sum())})"
        panels.append(caption(token_step_panel(st, size), text))
    return grid(panels, cols=min(cols, len(panels)))


# --------------------------------------------------------------------------- plots
def plot_tracking(frames: Sequence[int], add_over_diameter: Sequence[float],
                  rot_err_deg: Sequence[float], trans_err_mm: Sequence[float],
                  angle_from_reference_deg: Sequence[float], path: str | os.PathLike,
                  title: str = "first-frame pose tracking", threshold: float = 0.1) -> str:
    """Write a PNG of the error over a sequence: ADD / diameter (with the ``threshold`` line),
    rotation and translation errors, and the camera's rotation away from the reference frame.
    Frames without an estimate are NaN / inf and drawn as crosses on the top edge."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    f = np.asarray(frames, dtype=np.float64)
    add = np.asarray(add_over_diameter, dtype=np.float64)
    rot = np.asarray(rot_err_deg, dtype=np.float64)
    trans = np.asarray(trans_err_mm, dtype=np.float64)
    ang = np.asarray(angle_from_reference_deg, dtype=np.float64)
    missing = ~np.isfinite(add)
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 7.0), sharex=True)
    ax = axes[0]
    top = max(0.5, float(np.nanmax(np.where(missing, np.nan, add), initial=0.0)) * 1.1)
    ax.plot(f[~missing], add[~missing], "o-", color="tab:red", ms=3, label="ADD / diameter")
    if missing.any():
        ax.plot(f[missing], np.full(missing.sum(), top), "x", color="black", label="no estimate")
    ax.axhline(threshold, color="tab:green", ls="--", lw=1,
               label=f"{threshold:g} d (correct below)")
    ax.set_ylim(0, top * 1.05)
    ax.set_ylabel("ADD / d")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title)
    axes[1].plot(f[~missing], rot[~missing], "o-", ms=3, color="tab:purple",
                 label="rotation error (deg)")
    ax2 = axes[1].twinx()
    ax2.plot(f[~missing], trans[~missing], "s-", ms=3, color="tab:orange",
             label="translation error (mm)")
    axes[1].set_ylabel("rotation error (deg)", color="tab:purple")
    ax2.set_ylabel("translation error (mm)", color="tab:orange")
    axes[2].plot(f, ang, "-", color="tab:blue")
    axes[2].set_ylabel("camera rotation from\nreference frame (deg)")
    axes[2].set_xlabel("frame")
    for a in axes:
        a.grid(alpha=0.3)
    fig.tight_layout()
    path = os.fspath(path)
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
