"""A copy of a dataset folder whose pseudo-RGB frames draw each radar return as a rectangle
instead of one pixel: stage 27's question (does the radar branch find far people when a return
covers the patch its angle noise spreads it over?) and stage 32's (do far returns become
detections when each is drawn as large as a person at its depth?).

    python3 weights/train/widen_radar.py SRC DST [--width 5] [--height 11]
    python3 weights/train/widen_radar.py SRC DST --person [--beyond 12] [--max-range 12]

Every pixel of the R channel (the radar depth) within the rectangle centred on a return takes that
return's depth, the nearest where rectangles overlap (as the engine keeps the nearest return of a
pixel); empty pixels stay 0, G and B (the thermal frame) are unchanged. The rectangle is `width`
x `height` pixels, or with `--person` the box a 0.5 x 1.7 m person at the return's depth spans
through the calibration's focal lengths, for returns at `--beyond` metres or more (nearer ones
stay one pixel, where a body gives tens of returns): SRC is then best written with `--max-range
50`, so that depths beyond 12 m are told apart, and DST's depths are written again at
`--max-range` (clamped at 1.0; its `calib.json` says so). `labels/` and `meta/` are linked as
they are. The engine does not draw radar this way: a frame widened here is for training and
evaluating the question only.
"""

import argparse

import cv2
import numpy as np

import redraw

EMPTY = 256  # above any 8-bit depth: an empty pixel while the nearest depth is taken
PERSON = (0.5, 1.7)  # metres: the width and height `--person` draws a return as, at its depth


def widen(bgr, width, height):
    """The frame with its R channel's returns drawn as `width` x `height` rectangles."""
    r = bgr[:, :, 2].astype(np.uint16)
    depth = np.where(r > 0, r, EMPTY).astype(np.uint16)
    nearest = cv2.erode(depth, cv2.getStructuringElement(cv2.MORPH_RECT, (width, height)))
    out = bgr.copy()
    out[:, :, 2] = np.where(nearest == EMPTY, 0, nearest).astype(np.uint8)
    return out


def person_sized(bgr, k, src_range, dst_range, beyond):
    """The frame with each return of its R channel (depths at `src_range`) at `beyond` metres or
    more drawn as the box a `PERSON` at its depth spans (focal lengths from `k`), the others as one
    pixel, the nearest depth winning, written again at `dst_range`."""
    fx, fy = k[0][0], k[1][1]
    depth = redraw.radar_depth(bgr, src_range)
    nearest = np.full(depth.shape, np.inf)
    ys, xs = np.nonzero(depth)
    h_img, w_img = depth.shape
    for y, x, d in zip(ys, xs, depth[ys, xs]):
        w, h = (max(1, round(fx * PERSON[0] / d)), max(1, round(fy * PERSON[1] / d))) if d >= beyond else (1, 1)
        y0, x0 = max(0, y - h // 2), max(0, x - w // 2)
        y1, x1 = min(h_img, y - h // 2 + h), min(w_img, x - w // 2 + w)
        np.minimum(nearest[y0:y1, x0:x1], d, out=nearest[y0:y1, x0:x1])
    found = np.isfinite(nearest)
    return redraw.with_radar_depth(bgr, np.where(found, nearest, 0.0), found, dst_range)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--width", type=int, default=5)
    ap.add_argument("--height", type=int, default=11)
    ap.add_argument("--person", action="store_true", help="draw each far return as large as a person at its depth")
    ap.add_argument("--beyond", type=float, default=12.0, help="metres from which --person draws a return large")
    ap.add_argument("--max-range", type=float, default=12.0, help="the depth scale --person writes DST at")
    a = ap.parse_args()
    if a.width < 1 or a.height < 1 or a.width % 2 == 0 or a.height % 2 == 0:
        raise SystemExit("--width and --height must be odd and positive (a rectangle centred on its return)")
    if not a.person:
        redraw.redraw_folder(a.src, a.dst, lambda _, frame: widen(frame, a.width, a.height))
        return
    redraw.rescaled_folder(a.src, a.dst, a.max_range, lambda _, frame, calib: person_sized(frame, calib["K"], calib["max_range"], a.max_range, a.beyond))


if __name__ == "__main__":
    main()
