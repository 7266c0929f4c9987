"""A copy of a dataset folder with every picture redrawn, what `widen_radar.py` and
`people_radar.py` share: `labels/` and `meta/` are linked, `calib.json` and `data.yaml` copied (a
caller may write its own afterwards), and files of `images/` that are not pictures (the
simulator's index.csv) copied as they are.
"""

import os
import shutil

import cv2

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
