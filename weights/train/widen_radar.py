"""A copy of a dataset folder whose pseudo-RGB frames draw each radar return as a rectangle
instead of one pixel: stage 27's question (does the radar branch find far people when a return
covers the patch its angle noise spreads it over?).

    python3 weights/train/widen_radar.py SRC DST [--width 5] [--height 11]

Every pixel of the R channel (the radar depth) within the `width` x `height` rectangle centred on
a return takes that return's depth, the nearest where rectangles overlap (as the engine keeps the
nearest return of a pixel); empty pixels stay 0, G and B (the thermal frame) are unchanged.
`labels/`, `meta/` and `calib.json` are linked or copied as they are. The engine does not draw
radar this way: a frame widened here is for training and evaluating the question only.
"""

import argparse

import cv2
import numpy as np

import redraw

EMPTY = 256  # above any 8-bit depth: an empty pixel while the nearest depth is taken


def widen(bgr, width, height):
    """The frame with its R channel's returns drawn as `width` x `height` rectangles."""
    r = bgr[:, :, 2].astype(np.uint16)
    depth = np.where(r > 0, r, EMPTY).astype(np.uint16)
    nearest = cv2.erode(depth, cv2.getStructuringElement(cv2.MORPH_RECT, (width, height)))
    out = bgr.copy()
    out[:, :, 2] = np.where(nearest == EMPTY, 0, nearest).astype(np.uint8)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--width", type=int, default=5)
    ap.add_argument("--height", type=int, default=11)
    a = ap.parse_args()
    if a.width < 1 or a.height < 1 or a.width % 2 == 0 or a.height % 2 == 0:
        raise SystemExit("--width and --height must be odd and positive (a rectangle centred on its return)")
    redraw.redraw_folder(a.src, a.dst, lambda _, frame: widen(frame, a.width, a.height))


if __name__ == "__main__":
    main()
