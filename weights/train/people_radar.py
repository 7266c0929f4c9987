"""A copy of a simulated dataset folder whose radar channel keeps only the returns that lie on a
labelled person: stage 28's question (can this graph turn a few returns at range into a detection
when nothing else in the radar channel competes with them?). An oracle, for that question only:
it reads the labels, so no real radar could draw such a frame.

    python3 weights/train/people_radar.py SRC DST [--max-range 12] [--sigmas 2] [--depth 1.5]

SRC is a `utm simulate` folder (`images/`, `labels/`, `meta/`, `calib.json`), best written with
`--max-range 50` so that depths beyond 12 m are still told apart. A pixel of the R channel (the
radar depth) is kept where it lies within a person's box grown by `sigmas` times the frame's
radar angle noise (its `radar_angle_noise` in `meta/`, else the modelled radars' 1.2 degrees in
azimuth and 3 in elevation, through the calibration's focal lengths) and its depth is within `depth` metres of that person's camera depth (the person's
`distance` in `meta/` along the ray through the box's centre); every other return is removed.
The kept depths are written again at the scale `--max-range` (clamped at 1.0), and DST's
`calib.json` says so. G and B (the thermal frame), `labels/` and `meta/` are unchanged.
"""

import argparse
import math
import os

import numpy as np

import redraw

ANGLE_NOISE = (1.2, 3.0)  # degrees, azimuth and elevation: both modelled radars' (src/sim/radar.rs)


def angle_noise(meta):
    """One sigma of a frame's radar angle noise, radians (azimuth, elevation): what `utm simulate
    --radar-angle-noise` recorded in its `meta/`, else the modelled radars'."""
    return tuple(math.radians(v) for v in meta.get("radar_angle_noise", ANGLE_NOISE))


def person_mask(shape, people, k, sigmas, tolerance, depth, noise=None):
    """Which pixels hold a return on one of `people` (meta boxes and distances): `depth` is the
    frame's radar depth in metres (0 where empty), `noise` its angle noise in radians (default
    the modelled radars')."""
    fx, fy, cx, cy = k[0][0], k[1][1], k[0][2], k[1][2]
    keep = np.zeros(shape, bool)
    az, el = noise or angle_noise({})
    mx, my = sigmas * az * fx, sigmas * el * fy
    for p in people:
        x0, y0, x1, y1 = p["box"]
        u, v = (x0 + x1) / 2, (y0 + y1) / 2
        z = p["distance"] / math.sqrt(1 + ((u - cx) / fx) ** 2 + ((v - cy) / fy) ** 2)
        c0, c1 = max(0, int(x0 - mx)), min(shape[1], int(math.ceil(x1 + mx)) + 1)
        r0, r1 = max(0, int(y0 - my)), min(shape[0], int(math.ceil(y1 + my)) + 1)
        window = depth[r0:r1, c0:c1]
        keep[r0:r1, c0:c1] |= (window > 0) & (np.abs(window - z) <= tolerance)
    return keep


def people_only(bgr, meta, k, src_range, dst_range, sigmas, tolerance):
    """The frame with its R channel holding only the returns on labelled people, at `dst_range`."""
    depth = redraw.radar_depth(bgr, src_range)
    keep = person_mask(depth.shape, meta["people"], k, sigmas, tolerance, depth, angle_noise(meta))
    return redraw.with_radar_depth(bgr, depth, keep, dst_range)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--max-range", type=float, default=12.0, help="the depth scale DST is written at")
    ap.add_argument("--sigmas", type=float, default=2.0, help="how many angle-noise sigmas a box grows by")
    ap.add_argument("--depth", type=float, default=1.5, help="metres a return may lie from the person's depth")
    a = ap.parse_args()
    if not os.path.isdir(os.path.join(a.src, "meta")):
        raise SystemExit(f"{a.src} has no meta/ folder (a `utm simulate` folder is needed)")

    def draw(stem, frame, calib):
        return people_only(frame, redraw.frame_meta(a.src, stem), calib["K"], calib["max_range"], a.max_range, a.sigmas, a.depth)

    redraw.rescaled_folder(a.src, a.dst, a.max_range, draw)


if __name__ == "__main__":
    main()
