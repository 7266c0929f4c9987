"""Which labelled people a checkpoint finds on a simulated split, by their distance and by the
radar returns their body gave: the table of HISTORY.md's look at the far pair and of stage 25.

    utm detect --device cpu --size 640 --source SPLIT/images --save-txt-dir PRED
    python3 weights/train/found_by_distance.py SPLIT PRED [PRED ...] [--conf 0.25] [--iou 0.5]

A person (an entry of `people` in SPLIT/meta/*.json, the split's labels) counts as found where a
detection of PRED (YOLO txt with a confidence column, as `--save-txt-dir` writes) with at least
`--conf` overlaps its box at IoU `--iou` or more. Each PRED gets a column; with two, the last
columns count the people the first misses though the radar returned from them, and how many of
those the second finds.
"""

import argparse
import glob
import json
import os

BINS = [(0, 6), (6, 12), (12, 20), (20, 30), (30, 60), (20, 60)]


def iou(a, b):
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def predictions(path, width, height, conf):
    """Corner boxes in pixels of the detections at or above `conf` in one YOLO txt file."""
    if not os.path.exists(path):
        return []
    boxes = []
    for n, line in enumerate(open(path), 1):
        v = line.split()
        if not v:
            continue
        if len(v) != 6:
            raise SystemExit(f"{path}:{n}: expected class cx cy w h confidence, got {line.strip()!r}")
        cx, cy, w, h, c = (float(x) for x in v[1:])
        if c >= conf:
            boxes.append((width * (cx - w / 2), height * (cy - h / 2), width * (cx + w / 2), height * (cy + h / 2)))
    return boxes


def records(split):
    """(frame stem, its `meta/` record) for every frame of the split, in name order."""
    metas = sorted(glob.glob(os.path.join(split, "meta", "*.json")))
    if not metas:
        raise SystemExit(f"{split}/meta holds no frame records: not a split `utm simulate` wrote")
    for m in metas:
        yield os.path.splitext(os.path.basename(m))[0], json.load(open(m))


def people(split):
    """(frame stem, person) for every labelled person of the split."""
    return [(stem, p) for stem, meta in records(split) for p in meta["people"]]


def found(split, pred, everyone, conf, threshold):
    """Per person, whether a detection of `pred` finds it."""
    width, height = json.load(open(os.path.join(split, "calib.json")))["image_size"]
    cache, hits = {}, []
    for stem, p in everyone:
        if stem not in cache:
            cache[stem] = predictions(os.path.join(pred, stem + ".txt"), width, height, conf)
        hits.append(any(iou(p["box"], b) >= threshold for b in cache[stem]))
    return hits


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("split")
    ap.add_argument("pred", nargs="+")
    ap.add_argument("--conf", type=float, default=0.25)
    ap.add_argument("--iou", type=float, default=0.5)
    a = ap.parse_args()
    everyone = people(a.split)
    hits = [found(a.split, d, everyone, a.conf, a.iou) for d in a.pred]
    names = [os.path.basename(os.path.normpath(d)) for d in a.pred]
    head = ["distance", "people", "1+ returns", "5+ returns"] + [f"{n} finds" for n in names]
    if len(hits) == 2:
        head += [f"missed by {names[0]}, radar saw", f"of those, {names[1]} finds"]
    print(" | ".join(head))
    for lo, hi in BINS:
        idx = [i for i, (_, p) in enumerate(everyone) if lo <= p["distance"] < hi]
        n = len(idx)
        share = lambda ok: f"{sum(ok) / n:.2f}" if n else "-"
        row = [f"{lo}-{hi} m", str(n), share([everyone[i][1]["radar_points"] >= 1 for i in idx]),
               share([everyone[i][1]["radar_points"] >= 5 for i in idx])]
        row += [share([h[i] for i in idx]) for h in hits]
        if len(hits) == 2:
            seen = [i for i in idx if not hits[0][i] and everyone[i][1]["radar_points"] >= 1]
            row += [str(len(seen)), str(sum(hits[1][i] for i in seen))]
        print(" | ".join(row))


if __name__ == "__main__":
    main()
