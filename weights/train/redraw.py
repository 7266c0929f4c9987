"""A copy of a dataset folder with every picture redrawn, what `widen_radar.py` and
`people_radar.py` share: `labels/` and `meta/` are linked, `calib.json` and `data.yaml` copied (or
`calib.json` written at another depth scale, `rescaled_folder`), and files of `images/` that are
not pictures (the simulator's index.csv) copied as they are; a frame's `meta/` record; and the
radar channel read as metres and written back at a depth scale, what they and `radar_spread.py`
share.
"""

import json
import os
import shutil

import cv2
import numpy as np

PICTURES = (".png", ".jpg", ".jpeg", ".tif", ".tiff")


def redraw_folder(src, dst, draw):
    """Copy the folder `src` to `dst`, each picture `images/STEM.EXT` written as `draw(STEM, frame)`
    (frames in OpenCV's BGR order)."""
    images = os.path.join(src, "images")
    if not os.path.isdir(images):
        raise SystemExit(f"{src} has no images/ folder")
    os.makedirs(os.path.join(dst, "images"), exist_ok=True)
    for sub in ("labels", "meta"):
        if os.path.isdir(os.path.join(src, sub)) and not os.path.exists(os.path.join(dst, sub)):
            os.symlink(os.path.abspath(os.path.join(src, sub)), os.path.join(dst, sub))
    for f in ("calib.json", "data.yaml"):
        if os.path.exists(os.path.join(src, f)):
            shutil.copy(os.path.join(src, f), os.path.join(dst, f))
    for name in sorted(os.listdir(images)):
        stem, ext = os.path.splitext(name)
        if ext.lower() not in PICTURES:
            shutil.copy(os.path.join(images, name), os.path.join(dst, "images", name))
            continue
        frame = cv2.imread(os.path.join(images, name), cv2.IMREAD_COLOR)
        if frame is None:
            raise SystemExit(f"{os.path.join(images, name)} is not a picture OpenCV reads")
        cv2.imwrite(os.path.join(dst, "images", name), draw(stem, frame))


def frame_meta(src, stem):
    """The `meta/` record `utm simulate` wrote for the frame STEM of the folder `src`."""
    with open(os.path.join(src, "meta", stem + ".json")) as f:
        return json.load(f)


def radar_depth(bgr, max_range):
    """The R channel (the radar depth) of a frame in OpenCV's BGR order, in metres at the
    calibration's `max_range` (0 where empty)."""
    return bgr[:, :, 2].astype(np.float64) / 255.0 * max_range


def with_radar_depth(bgr, depth, keep, max_range):
    """The frame with its R channel holding `depth` (metres) where `keep`, at the scale
    `max_range` (clamped at 1.0, and at least 1 so a kept return is never taken for empty), and
    empty elsewhere."""
    out = bgr.copy()
    scaled = np.clip(np.round(depth / max_range * 255.0), 1, 255)
    out[:, :, 2] = np.where(keep, scaled, 0).astype(np.uint8)
    return out


def rescaled_folder(src, dst, max_range, draw):
    """`redraw_folder` with `draw(STEM, frame, calib)` given `src`'s calibration, and `dst`'s
    `calib.json` saying the depth scale `max_range` the redrawn frames are written at."""
    with open(os.path.join(src, "calib.json")) as f:
        calib = json.load(f)
    redraw_folder(src, dst, lambda stem, frame: draw(stem, frame, calib))
    with open(os.path.join(dst, "calib.json"), "w") as f:
        json.dump(dict(calib, max_range=max_range), f, indent=2)
