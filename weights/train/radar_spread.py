"""Where a person's radar returns land against their box, by distance: how well the radar alone
could place each labelled person of a simulated split (HISTORY.md's look before stage 31).

    python3 weights/train/radar_spread.py SPLIT [--sigmas 2] [--depth 1.5]

SPLIT is a `utm simulate` folder best written with `--max-range 50`, so that depths beyond 12 m
are told apart. A person's returns are the R-channel pixels that `people_radar.py` would keep for
them alone: within their box grown by `--sigmas` of the frame's angle noise and within `--depth`
metres of their depth. Per distance band, over the people with at least one such return: their
median box, how many pixels of returns, the share of those inside the box, the median offset of
the returns' centroid from the box's centre (in box widths and heights), and the IoU of a box of
the person's own size centred on that centroid: what a detector that knew each person's size and
read their position from the radar alone would reach (`IoU >= 0.5` and `>= 0.1`: the share of
people it would find at those matches); and, where `meta/` records the camera's pitch, the IoU of
that box standing on the ground beneath the centroid instead (its column and depth from the
radar, its height on the image from the camera's height and pitch: the look before stage 35).
"""

import argparse
import json
import os

import cv2
import numpy as np

import people_radar
import redraw
import widen_radar
from found_by_distance import BINS, records


def shifted_iou(w, h, dx, dy):
    """The IoU of a w x h box with itself moved by (dx, dy)."""
    inter = max(0.0, w - abs(dx)) * max(0.0, h - abs(dy))
    return inter / (2 * w * h - inter)


def spread(person, depth, k, noise, sigmas, tolerance, pose=None):
    """(pixels of returns, share inside the box, dx / w, dy / h, IoU of the own-size box at their
    centroid, IoU of that box standing beneath the centroid for a camera `pose` (NaN without one))
    for one person, or None where none of their returns is in the frame."""
    keep = people_radar.person_mask(depth.shape, [person], k, sigmas, tolerance, depth, noise)
    ys, xs = np.nonzero(keep)
    if len(xs) == 0:
        return None
    x0, y0, x1, y1 = person["box"]
    w, h = x1 - x0, y1 - y0
    u, v = xs.mean() + 0.5, ys.mean() + 0.5
    dx, dy = u - (x0 + x1) / 2, v - (y0 + y1) / 2
    inside = ((xs + 0.5 >= x0) & (xs + 0.5 <= x1) & (ys + 0.5 >= y0) & (ys + 0.5 <= y1)).mean()
    grounded = float("nan")
    if pose is not None:
        x, f = widen_radar.ground_point(k, pose, u - 0.5, v - 0.5, depth[ys, xs].mean())
        if f > 0.5:
            foot = widen_radar.pixel(k, pose, x, 0.0, f)[1] + 0.5
            grounded = shifted_iou(w, h, dx, foot - h / 2 - (y0 + y1) / 2)
    return len(xs), inside, dx / w, dy / h, shifted_iou(w, h, dx, dy), grounded


def share(ious, at):
    """The share of `ious` at `at` or more, or "n/a" where the split records no camera pitch."""
    return "n/a" if np.isnan(ious).all() else f"{np.mean(ious >= at):.2f}"


def rows(split, sigmas, tolerance):
    """(distance, box w, box h, spread(...)) for every labelled person with a return."""
    calib = json.load(open(os.path.join(split, "calib.json")))
    out = []
    for stem, meta in records(split):
        frame = cv2.imread(os.path.join(split, "images", stem + ".png"), cv2.IMREAD_COLOR)
        if frame is None:
            raise SystemExit(f"{split}/images/{stem}.png cannot be read")
        depth = redraw.radar_depth(frame, calib["max_range"])
        noise = people_radar.angle_noise(meta)
        pose = widen_radar.camera_pose(meta) if "camera_pitch" in meta else None
        for p in meta["people"]:
            s = spread(p, depth, calib["K"], noise, sigmas, tolerance, pose)
            if s is not None:
                x0, y0, x1, y1 = p["box"]
                out.append((p["distance"], x1 - x0, y1 - y0) + s)
    return np.array(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("split")
    ap.add_argument("--sigmas", type=float, default=2.0)
    ap.add_argument("--depth", type=float, default=1.5)
    a = ap.parse_args()
    t = rows(a.split, a.sigmas, a.depth)
    print("distance | people with returns | box (px) | pixels of returns | inside the box | centroid off by "
          "(w, h) | own-size box at the centroid: IoU >= 0.5 | IoU >= 0.1 | standing beneath it: IoU >= 0.5 | IoU >= 0.1")
    for lo, hi in BINS:
        s = t[(t[:, 0] >= lo) & (t[:, 0] < hi)] if len(t) else t
        if not len(s):
            continue
        med = lambda c: np.median(s[:, c])
        print(f"{lo}-{hi} m | {len(s)} | {med(1):.0f} x {med(2):.0f} | {med(3):.0f} | {med(4):.2f} | "
              f"{np.median(abs(s[:, 5])):.2f}, {np.median(abs(s[:, 6])):.2f} | {np.mean(s[:, 7] >= 0.5):.2f} | "
              f"{np.mean(s[:, 7] >= 0.1):.2f} | {share(s[:, 8], 0.5)} | {share(s[:, 8], 0.1)}")


if __name__ == "__main__":
    main()
