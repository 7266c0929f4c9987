"""The training data: `--data` folders read and letterboxed as the engine letterboxes them (a
`utm simulate` folder as pseudo-RGB, any other YOLO folder as thermal-only frames with an empty
radar channel), cached, and drawn into batches that mix frames of different shapes, each padded
into the canvas with its own area recorded for UGF's fusion."""
import hashlib
import json
import os
import re

import cv2
import numpy as np

import palette
from frames import PAD, letterbox


def parse_data(spec):
    """`PATH[:WEIGHT]` as (path, weight); a path may itself hold colons."""
    path, _, weight = spec.rpartition(":")
    if path and re.fullmatch(r"[0-9]*\.?[0-9]+", weight):
        return path, float(weight)
    return spec, 1.0


def is_simulated(folder):
    return os.path.isdir(os.path.join(folder, "meta")) or os.path.exists(os.path.join(folder, "calib.json"))


def radar_scale(specs):
    """The `max_range` (metres read as a full radar channel) of the calibrations of the simulated
    folders among `specs` (`calib.json`), which must agree; None where no folder has one."""
    found = {}
    for spec in specs:
        path = os.path.join(parse_data(spec)[0], "calib.json")
        if os.path.exists(path):
            found[spec] = float(json.load(open(path))["max_range"])
    if len(set(found.values())) > 1:
        raise SystemExit("the --data folders' calibrations scale depth differently (max_range "
                         + ", ".join(f"{s}: {m:g}" for s, m in found.items()) + "): one network reads one scale")
    return next(iter(found.values()), None)


def person_class(folder):
    """The class index of `person` in a YOLO folder's data.yaml (0 without one)."""
    path = os.path.join(folder, "data.yaml")
    if not os.path.exists(path):
        return 0
    for line in open(path):
        if line.strip().startswith("names:"):
            names = [n.strip(" '\"") for n in line.split(":", 1)[1].strip().strip("[]").split(",")]
            if "person" not in names:
                raise SystemExit(f"{path}: no `person` among the names {names}")
            return names.index("person")
    return 0


PICTURES = (".png", ".jpg", ".jpeg", ".tif", ".tiff")


def load_dataset(folder, size, cache_dir=None):
    """All images letterboxed as the engine does, uint8 (N, 3, H, W), the labels (image, class, cx,
    cy, w, h) normalised to the letterboxed frame, the names and each frame's content rectangle
    (top, left, height, width). Simulated folders are pseudo-RGB (R radar); others are thermal-only:
    a false-colour picture turned back into grey through its palette (palette.py), into G and B, R
    empty, their `person` boxes as class 0. Cached as .npz in `cache_dir` (default: the folder)."""
    sim = is_simulated(folder)
    key = f"{os.path.basename(os.path.normpath(folder))}-{hashlib.sha1(os.path.abspath(folder).encode()).hexdigest()[:8]}-" if cache_dir else ""
    cache = os.path.join(cache_dir or folder, f"{key}cache2_{size}_{'sim' if sim else 'thermal'}.npz")
    if os.path.exists(cache):
        z = np.load(cache)
        return z["images"], z["labels"], list(z["names"]), z["rects"]
    person = 0 if sim else person_class(folder)
    files = sorted(f for f in os.listdir(os.path.join(folder, "images")) if f.lower().endswith(PICTURES))
    names = [os.path.splitext(f)[0] for f in files]
    images, labels, rects = [], [], np.zeros((len(files), 4), np.int32)
    for i, (f, n) in enumerate(zip(files, names)):
        im = cv2.imread(os.path.join(folder, "images", f), cv2.IMREAD_COLOR)[:, :, ::-1]
        if not sim:
            g = palette.to_grey(np.ascontiguousarray(im))
            im = np.stack([np.zeros_like(g), g, g], 2)
        out, (top, left, nh, nw) = letterbox(np.ascontiguousarray(im), size, sim)
        if images and out.shape[:2] != images[0].shape[1:]:
            raise SystemExit(f"{folder}: {f} letterboxes to {out.shape[:2]}, the folder's first frame to {images[0].shape[1:]}")
        images.append(out.transpose(2, 0, 1))
        rects[i] = (top, left, nh, nw)
        ph, pw = out.shape[:2]
        path = os.path.join(folder, "labels", n + ".txt")
        for line in open(path).read().split("\n") if os.path.exists(path) else []:
            if line.strip():
                c, cx, cy, bw, bh = map(float, line.split()[:5])
                if int(c) != person:
                    continue
                labels.append([i, 0, (cx * nw + left) / pw, (cy * nh + top) / ph, bw * nw / pw, bh * nh / ph])
        if i % 500 == 0:
            print(f"loaded {i}/{len(names)}", flush=True)
    images = np.stack(images)
    labels = np.array(labels, np.float32).reshape(-1, 6)
    tmp = f"{cache}.{os.getpid()}.tmp.npz"
    np.savez(tmp, images=images, labels=labels, names=np.array(names), rects=rects)
    os.replace(tmp, cache)  # processes of one torchrun write the same cache; the last one wins whole
    return images, labels, names, rects


def pad_into(canvas, slots, images, labels, rects):
    """Frames (N, 3, h, w) written centred into `canvas` (B, 3, H, W, already padding) at batch
    positions `slots`; their per-frame labels and content rectangles moved with them, and each
    frame's own area (top, left, h, w) in the canvas."""
    n, _, h, w = images.shape
    H, W = canvas.shape[2:]
    dy, dx = (H - h) // 2, (W - w) // 2
    canvas[slots, :, dy:dy + h, dx:dx + w] = images
    moved = []
    for t in labels:
        t = t.copy()
        t[:, 2], t[:, 3] = (t[:, 2] * w + dx) / W, (t[:, 3] * h + dy) / H
        t[:, 4], t[:, 5] = t[:, 4] * w / W, t[:, 5] * h / H
        moved.append(t)
    return moved, rects + np.array([dy, dx, 0, 0], np.int32), np.tile(np.array([dy, dx, h, w], np.int32), (n, 1))


def valid_positions(area, shape, stride=8):
    """(N, 1, H/stride, W/stride) bool: each frame's own letterbox area in the canvas, at the
    resolution of UGF's fusion (letterbox sizes are multiples of 32, so the area falls on cells)."""
    H, W = shape
    valid = np.zeros((len(area), 1, H // stride, W // stride), bool)
    for bi, (top, left, h, w) in enumerate(area):
        valid[bi, 0, top // stride:(top + h) // stride, left // stride:(left + w) // stride] = True
    return valid


class Datasets:
    """The training datasets, each letterboxed as the engine does, and how batches draw them.
    Datasets of different letterbox shapes share batches, each frame padded into the largest
    shape (the canvas) after its augmentation; the batch records each frame's own area so that
    UGF's fusion, a softmax over every position of the feature map (docs/model.md section 3), runs over
    the frame alone, as the engine computes it (`valid_positions`)."""

    def __init__(self, specs, size, seed, cache_dir):
        parts, weights = [], []
        for spec in specs:
            path, weight = parse_data(spec)
            images, labels, _, rects = load_dataset(path, size, cache_dir)
            parts.append((images, labels, rects))
            weights.append(weight)
            print(f"{path}: {len(images)} frames {images.shape[3]}x{images.shape[2]}, {len(labels)} people, weight {weight}", flush=True)
        self.arrange(parts, weights, seed)

    def arrange(self, parts, weights, seed):
        """Hold loaded datasets `parts` ((images, labels, rects) each) with their weights."""
        self.parts, self.weights, self.seed = parts, weights, seed
        self.shape = tuple(max(p[0].shape[k] for p in parts) for k in (2, 3))
        self.n = sum(len(p[0]) for p in parts)

    def label_sizes(self):
        """Every box's width and height in pixels of its own letterboxed frame."""
        return np.concatenate([p[1][:, 4:6] * np.array([p[0].shape[3], p[0].shape[2]], np.float32) for p in self.parts])

    def picks(self, step, epoch, k, size):
        """(dataset, frame) of each frame of a batch. One dataset: an epoch's seeded permutation,
        as before datasets could be mixed; several: a dataset chosen by weight, then a frame
        uniformly, seeded by the step."""
        if len(self.parts) == 1:
            idx = np.random.default_rng(self.seed * 1000 + epoch).permutation(len(self.parts[0][0]))[k * size:(k + 1) * size]
            return [(0, j) for j in idx]
        rng = np.random.default_rng([self.seed, step])
        p = np.array(self.weights) / sum(self.weights)
        return [(d, rng.integers(len(self.parts[d][0]))) for d in rng.choice(len(self.parts), size, p=p)]

    def batch(self, picks, prepare):
        """The frames of `picks` in the canvas: images, per-frame labels, content rectangles, each
        frame's own area, and whether its radar channel is empty. `prepare(images, labels, rects)`
        (modality dropout, augmentation) runs on the frames of each shape before they are padded,
        and returns their rectangles and which have an empty radar channel."""
        n = len(picks)
        images = np.full((n, 3, *self.shape), PAD, np.uint8)
        labels, rects, area = [None] * n, np.zeros((n, 4), np.int32), np.zeros((n, 4), np.int32)
        empty = np.zeros(n, bool)
        shapes = [self.parts[d][0].shape[2:] for d, _ in picks]
        for shape in sorted(set(shapes)):
            idx = [i for i in range(n) if shapes[i] == shape]
            im = np.stack([self.parts[picks[i][0]][0][picks[i][1]] for i in idx])
            lab = [self.parts[d][1][self.parts[d][1][:, 0] == j].copy() for d, j in (picks[i] for i in idx)]
            rc, empty[idx] = prepare(im, lab, np.stack([self.parts[picks[i][0]][2][picks[i][1]] for i in idx]))
            lab, rects[idx], area[idx] = pad_into(images, idx, im, lab, rc)
            for i, t in zip(idx, lab):
                labels[i] = t
        return images, labels, rects, area, empty


def drop_radar(batch, rects, p, rng):
    """Empty the radar channel (R) inside each frame's content with probability `p`."""
    for bi in np.nonzero(rng.random(len(batch)) < p)[0]:
        top, left, h, w = rects[bi]
        batch[bi, 0, top:top + h, left:left + w] = 0


def radar_empty(batch, rects):
    """Whether each frame's radar channel holds no return inside its content rectangle."""
    return np.array([not batch[bi, 0, top:top + h, left:left + w].any() for bi, (top, left, h, w) in enumerate(rects)], bool)


def data_name(path):
    """The name of a `--data` folder, as `--distill-on` gives it."""
    return os.path.basename(os.path.normpath(path))


SPLIT_NAMES = ("train", "val", "valid", "test")


def recorded_name(path):
    """A `--data` folder as the checkpoint records it: its name, or `parent/name` where the name
    is only a split's (`hit/train`, not `train`), so that the metadata says which data it was."""
    name = data_name(path)
    parent = os.path.basename(os.path.dirname(os.path.normpath(path)))
    return f"{parent}/{name}" if name in SPLIT_NAMES and parent else name


def short(spec):
    """A `--data` spec as the checkpoint records it: the folder's name and weight, not its path."""
    path, weight = parse_data(spec)
    return f"{recorded_name(path)}:{weight:g}"
