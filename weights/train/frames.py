"""The engine's letterbox for training (src/pre/letterbox.rs, docs/model.md section 5): the size rule,
cv2's INTER_LINEAR resize (which the engine matches), and the radar channel resized by nearest
depth (the `radar_resize` metadata `nearest_depth` the export writes). numpy only, but for the
resize itself (cv2, imported when needed)."""
import math

import numpy as np

PAD = 114
# The `radar_resize` metadata value naming what `pool_radar` does (docs/model.md knows only bilinear).
RADAR_RESIZE = "nearest_depth"


def letterbox_size(w, h, size, stride=32):
    """Scale, resized size and padded size of a `w` x `h` frame at nominal `size`."""
    r = min(size / h, size / w)
    nw, nh = round(w * r), round(h * r)
    pw, ph = math.ceil(nw / stride) * stride, math.ceil(nh / stride) * stride
    return r, (nw, nh), (pw, ph)


def pool_radar(depth, nw, nh):
    """The radar channel (H, W uint8, 0 empty) at `nw` x `nh`: each non-empty pixel (x, y) moves
    to (floor((x + 0.5) nw / w), floor((y + 0.5) nh / h)) and the nearest depth (the smallest
    non-zero value) wins, so a radar point stays one pixel of its own depth at every input size."""
    h, w = depth.shape
    ys, xs = np.nonzero(depth)
    return nearest_returns((nh, nw), ((2 * ys + 1) * nh) // (2 * h), ((2 * xs + 1) * nw) // (2 * w), depth[ys, xs])


def nearest_returns(shape, rows, cols, depths):
    """A radar channel of `shape` (uint8, 0 empty) holding each 8-bit depth at its (row, col), the
    nearest depth (the smallest value) winning where returns meet: how the letterbox and the
    augmentation draw moved returns."""
    out = np.full(shape, 256, np.int32)  # above any depth: empty while the nearest is taken
    np.minimum.at(out, (rows, cols), depths.astype(np.int32))
    out[out == 256] = 0
    return out.astype(np.uint8)


def letterbox(im, size, radar):
    """An (H, W, 3) RGB frame letterboxed: resized (the radar channel R pooled by `pool_radar`
    when `radar`), padded with 114, content centred; with the content rectangle (top, left,
    height, width)."""
    import cv2
    h, w = im.shape[:2]
    _, (nw, nh), (pw, ph) = letterbox_size(w, h, size)
    small = cv2.resize(im, (nw, nh), interpolation=cv2.INTER_LINEAR) if (nw, nh) != (w, h) else im.copy()
    if radar:
        small[:, :, 0] = pool_radar(im[:, :, 0], nw, nh)
    out = np.full((ph, pw, 3), PAD, np.uint8)
    top, left = round((ph - nh) / 2 - 0.1), round((pw - nw) / 2 - 0.1)
    out[top:top + nh, left:left + nw] = small
    return out, (top, left, nh, nw)
