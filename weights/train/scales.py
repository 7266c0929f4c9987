"""Multi-scale training (`train.py --multi-scale LO`): each step's batch at its own size, drawn
from LO * imgsz up to imgsz, so that one checkpoint sees people at the sizes both a small and a
large letterbox make of them. Frames are loaded at imgsz, the largest size; each frame's content
is letterboxed again at the step's size as the engine would (cv2 INTER_LINEAR for the thermal
channels, `pool_radar` for the radar channel) and centred in the step's smaller canvas. Labels
are normalised to the canvas and move with the content."""
import math
import random

import numpy as np

from frames import PAD, pool_radar

STRIDE = 32


def step_size(seed, step, lo, imgsz):
    """The long side of step `step`'s canvas: imgsz, or one of the multiples of 32 from lo * imgsz
    to imgsz drawn uniformly by the seed and the step alone (a resumed run and every torchrun
    process agree). lo 1 (the default) keeps every step at imgsz."""
    sizes = sorted(set(range(math.ceil(lo * imgsz / STRIDE) * STRIDE, imgsz + 1, STRIDE)) | {imgsz})
    return sizes[0] if len(sizes) == 1 else random.Random(seed * 1_000_033 + step * 7 + 3).choice(sizes)


def up32(v):
    """The multiple of 32 at or above `v`, at least 32 (the engine pads a letterbox so)."""
    return max(STRIDE, math.ceil(v / STRIDE) * STRIDE)


def rescale(images, labels, rects, area, side):
    """The batch of `Datasets.batch` (canvas images (N, 3, H, W) uint8, per-frame labels (image,
    class, cx, cy, w, h normalised to the canvas), content rectangles and frames' own areas in the
    canvas) with the canvas' long side `side`: with r = side / max(H, W), each frame's area
    becomes r times its size rounded up to multiples of 32 (as the engine pads a letterbox), and
    its content, resized by r with its aspect kept, sits at r times its offset there, centred as
    the engine centres a letterbox; the areas are centred in the new canvas. Returns the same four things; `side` equal to the long side returns them as they are."""
    n, _, H, W = images.shape
    if side == max(H, W):
        return images, labels, rects, area
    import cv2
    r = side / max(H, W)
    nH, nW = up32(H * r), up32(W * r)
    out = np.full((n, 3, nH, nW), PAD, np.uint8)
    new_rects, new_area, new_labels = np.zeros_like(rects), np.zeros_like(area), []
    for i in range(n):
        top, left, h, w = area[i]
        nh, nw = min(up32(h * r), nH), min(up32(w * r), nW)
        atop, aleft = (nH - nh) // 2, (nW - nw) // 2
        ct, cl, ch, cw = rects[i]
        nch, ncw = min(max(1, round(ch * r)), nh), min(max(1, round(cw * r)), nw)
        # r times the content's offset in the frame's area, that area centred in its padded one
        nct = atop + min(max(0, round((ct - top) * r + (nh - h * r) / 2)), nh - nch)
        ncl = aleft + min(max(0, round((cl - left) * r + (nw - w * r) / 2)), nw - ncw)
        if ch > 0 and cw > 0:
            content = np.ascontiguousarray(images[i, :, ct:ct + ch, cl:cl + cw].transpose(1, 2, 0))
            small = cv2.resize(content, (ncw, nch), interpolation=cv2.INTER_LINEAR).reshape(nch, ncw, 3)
            small[:, :, 0] = pool_radar(content[:, :, 0], ncw, nch)
            out[i, :, nct:nct + nch, ncl:ncl + ncw] = small.transpose(2, 0, 1)
        t = labels[i].copy()
        if len(t):
            ky, kx = nch / max(ch, 1), ncw / max(cw, 1)
            t[:, 2] = ((t[:, 2] * W - cl) * kx + ncl) / nW
            t[:, 3] = ((t[:, 3] * H - ct) * ky + nct) / nH
            t[:, 4] = t[:, 4] * W * kx / nW
            t[:, 5] = t[:, 5] * H * ky / nH
        new_labels.append(t)
        new_rects[i] = (nct, ncl, nch, ncw)
        new_area[i] = (atop, aleft, nh, nw)
    return out, new_labels, new_rects, new_area


def gain_at(gain, shape, side):
    """UGF's fused-feature training gain for a canvas of long side `side` made from one of `shape`
    (H, W): the gain times (side / max(H, W))^2, what the engine's `fused_scale` `input_area` does
    to F at that size, so that every size trains the network the engine runs."""
    return gain * (side / max(shape)) ** 2
