"""A copy of a dataset folder whose pseudo-RGB frames draw each radar return as a rectangle
instead of one pixel: stage 27's question (does the radar branch find far people when a return
covers the patch its angle noise spreads it over?) and stage 32's (do far returns become
detections when each is drawn as large as a person at its depth?).

    python3 weights/train/widen_radar.py SRC DST [--width 5] [--height 11]
    python3 weights/train/widen_radar.py SRC DST --person [--standing] [--beyond 12] [--max-range 12]

Every pixel of the R channel (the radar depth) within the rectangle centred on a return takes that
return's depth, the nearest where rectangles overlap (as the engine keeps the nearest return of a
pixel); empty pixels stay 0, G and B (the thermal frame) are unchanged. The rectangle is `width`
x `height` pixels, or with `--person` the box a 0.5 x 1.7 m person at the return's depth spans
through the calibration's focal lengths, for returns at `--beyond` metres or more (nearer ones
stay one pixel, where a body gives tens of returns): SRC is then best written with `--max-range
50`, so that depths beyond 12 m are told apart, and DST's depths are written again at
`--max-range` (clamped at 1.0; its `calib.json` says so). With `--standing` (stage 35's question:
is it the elevation noise that undoes a far return?) that box stands on the ground beneath the
return, placed by the camera's height and pitch that SRC's `meta/` records, so only the return's
range and azimuth say where it is. `labels/` and `meta/` are linked as they are. The engine
does not draw radar this way: a frame widened here is for training and evaluating the question
only.
"""

import argparse
import math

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


def camera_pose(meta):
    """(height in metres, pitch below the horizon in radians) of the camera that made a frame, as
    `utm simulate` records them in `meta/`."""
    if "camera_pitch" not in meta:
        raise SystemExit("meta/ records no camera_pitch: simulate the split again with a utm that records it")
    return meta["camera_height"], math.radians(meta["camera_pitch"])


def ground_point(k, pose, u, v, d):
    """(X, F): the world position across and forward on the ground beneath the point seen at pixel
    (u, v) at camera depth `d`, for a camera at `pose` (height, pitch)."""
    fx, fy, cx, cy = k[0][0], k[1][1], k[0][2], k[1][2]
    s, c = math.sin(pose[1]), math.cos(pose[1])
    down = (v - cy) / fy * d  # the camera's y (down the image) and z (forward) in world axes
    return (u - cx) / fx * d, -s * down + c * d


def pixel(k, pose, x, y, f):
    """(u, v): where the world point `x` across, `y` up from the ground and `f` forward projects."""
    fx, fy, cx, cy = k[0][0], k[1][1], k[0][2], k[1][2]
    s, c = math.sin(pose[1]), math.cos(pose[1])
    up = y - pose[0]
    z = -s * up + c * f
    return fx * x / z + cx, fy * (-c * up - s * f) / z + cy


def standing_box(k, pose, u, v, d, size=PERSON):
    """(x0, y0, x1, y1), inclusive pixel indices: the box a `size` (width, height) person spans
    standing on the ground beneath the point seen at pixel (u, v), depth `d`; None where that
    ground is not ahead of the camera."""
    x, f = ground_point(k, pose, u, v, d)
    if f <= 0.5:
        return None
    corners = [pixel(k, pose, x + dx, y, f) for dx in (-size[0] / 2, size[0] / 2) for y in (0.0, size[1])]
    us, vs = [p[0] for p in corners], [p[1] for p in corners]
    return round(min(us)), round(min(vs)), round(max(us)), round(max(vs))


def person_box(k, pose, x, y, d):
    """(x0, y0, x1, y1), inclusive pixel indices: the box `person_sized` draws a far return at
    pixel (x, y) as: a `PERSON` at its depth centred on it, or standing beneath it with `pose`."""
    if pose is not None:
        box = standing_box(k, pose, x, y, d)
        if box is not None:
            return box
    w, h = max(1, round(k[0][0] * PERSON[0] / d)), max(1, round(k[1][1] * PERSON[1] / d))
    return x - w // 2, y - h // 2, x - w // 2 + w - 1, y - h // 2 + h - 1


def person_sized(bgr, k, src_range, dst_range, beyond, pose=None):
    """The frame with each return of its R channel (depths at `src_range`) at `beyond` metres or
    more drawn as the box a `PERSON` at its depth spans (focal lengths from `k`; standing on the
    ground for a camera `pose`, (height, pitch), else centred on the return), the others as one
    pixel, the nearest depth winning, written again at `dst_range`."""
    depth = redraw.radar_depth(bgr, src_range)
    nearest = np.full(depth.shape, np.inf)
    ys, xs = np.nonzero(depth)
    h_img, w_img = depth.shape
    for y, x, d in zip(ys, xs, depth[ys, xs]):
        x0, y0, x1, y1 = person_box(k, pose, x, y, d) if d >= beyond else (x, y, x, y)
        x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w_img, x1 + 1), min(h_img, y1 + 1)
        if x0 < x1 and y0 < y1:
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
    ap.add_argument("--standing", action="store_true", help="with --person, stand each far return's box on the ground beneath it")
    ap.add_argument("--beyond", type=float, default=12.0, help="metres from which --person draws a return large")
    ap.add_argument("--max-range", type=float, default=12.0, help="the depth scale --person writes DST at")
    a = ap.parse_args()
    if a.width < 1 or a.height < 1 or a.width % 2 == 0 or a.height % 2 == 0:
        raise SystemExit("--width and --height must be odd and positive (a rectangle centred on its return)")
    if a.standing and not a.person:
        raise SystemExit("--standing draws --person boxes: give both")
    if not a.person:
        redraw.redraw_folder(a.src, a.dst, lambda _, frame: widen(frame, a.width, a.height))
        return

    def draw(stem, frame, calib):
        pose = camera_pose(redraw.frame_meta(a.src, stem)) if a.standing else None
        return person_sized(frame, calib["K"], calib["max_range"], a.max_range, a.beyond, pose)

    redraw.rescaled_folder(a.src, a.dst, a.max_range, draw)


if __name__ == "__main__":
    main()
