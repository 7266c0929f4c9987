"""Train UTM (or a baseline) on datasets written by `utm simulate` and on real thermal frames, on
the CPU or GPUs, resumably, and export the checkpoint format of docs/model.md section 1.

    python3 weights/train/train.py --data DATA/train --out runs/utm-ugf --model ugf --epochs 8
    python3 weights/train/train.py --data DATA/train:0.8 --data MY/frames:0.2 --radar-dropout 0.2 \
        --init weights/utm-ugf.safetensors --out runs/ugf-tuned
    torchrun --nproc_per_node 4 weights/train/train.py --data DATA/train --out runs/utm-ugf
    python3 weights/train/train.py --out runs/utm-ugf --export weights/utm-ugf.safetensors
    python3 weights/train/train.py --init old-ugf.safetensors --data DATA/train --export ugf.safetensors

`--data PATH[:WEIGHT]` may be repeated: each batch draws its frames from the datasets in proportion
to their weights. A folder `utm simulate` wrote (it has `meta/` or `calib.json`) is read as
pseudo-RGB; any other YOLO folder (`images/`, `labels/`, optionally `data.yaml` naming a `person`
class, whose boxes are the ones kept) as real thermal-only frames: converted to grey, entering UTM
with an empty radar channel as a deployed UTM sees a frame when the radar has nothing; a
false-colour picture is turned back into grey through its palette (palette.py, the engine's rule). Every dataset
is letterboxed as the engine letterboxes it (the radar channel by nearest depth, so a point stays
one pixel of its depth at every size: the `radar_resize` metadata `nearest_depth` the export
writes); datasets of different shapes share batches, each frame padded into the largest shape,
and UGF's fusion (a softmax over positions) runs over each frame's own area. Frames are augmented (augment.py: flip, scale and shift, the
thermal camera's gain, gamma, blur and noise; `--no-augment` flips only). `--radar-dropout P`
empties the radar channel of
a frame with probability P (modality dropout, so UTM keeps working without radar); `--distill TOD`
adds a loss on every frame whose radar channel is empty (the dropped ones and the real ones) that
pulls a UTM's outputs towards those of a fixed TOD checkpoint on the same frame (loss.py
`distillation`), so that without radar it learns to be at least that detector. `--init`
fine-tunes from an exported checkpoint of the same model (its anchors and weights); a UTM can also
start from a `tod` checkpoint: its thermal branch and head take the TOD weights and the radar
branch (fresh, or `--init-radar` a UTM checkpoint's) starts contributing zero, so training begins
from what the TOD computes and adds what the radar brings. Under
`torchrun` each process takes its share of every batch (DistributedDataParallel; NCCL on GPUs, Gloo
on CPUs); only rank 0 writes the run folder. A plain run is unchanged.

Models: `ugf` (UTM, the paper's uncertainty-guided fusion), `va` (UTM with vanilla addition),
`tod` (plain YOLOv5 on the thermal channel only). MC dropout as in the paper: p 0.2 on layers 3
and 4 (`--dropout-rate` sets p, the paper's ablation ran 0.05 to 0.25), T 5 passes in training.
UGF's fused feature is trained times a constant gain that the export folds into the weights
reading it (model.py `fused_readers` says why); `--export` also measures a UTM's BatchNorm
statistics again with dropout off on its training data (`recalibrate`), as the engine runs it by
default. The run folder holds `last.pt` (written every `--save-every` steps and at each epoch's
end; a rerun of the same command resumes from it) and `log.csv`.
"""
import argparse
import contextlib
import hashlib
import json
import math
import os
import random
import re
import time
from typing import NamedTuple

import cv2
import numpy as np
import torch

import palette
from augment import augment
from frames import PAD, RADAR_RESIZE, letterbox
from loss import YoloLoss, distillation
from model import BN_MOMENTUM, DROPOUT_RATE, UTM, YOLOv5, adopt_fused_gain, scale_fused_readers, yolov5_config
from scales import gain_at, rescale, step_size

# The thermal channel the TOD baseline reads (the pseudo-RGB's channel 2, as UTM's main branch).
TOD_INPUT = [2, 2, 2]


def parse_data(spec):
    """`PATH[:WEIGHT]` as (path, weight); a path may itself hold colons."""
    path, _, weight = spec.rpartition(":")
    if path and re.fullmatch(r"[0-9]*\.?[0-9]+", weight):
        return path, float(weight)
    return spec, 1.0


def is_simulated(folder):
    return os.path.isdir(os.path.join(folder, "meta")) or os.path.exists(os.path.join(folder, "calib.json"))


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


def fusion_mask(kind, area, shape):
    """UGF's `valid` mask for a batch (`valid_positions`), or None where the model has no softmax
    over positions or every frame fills the canvas."""
    if kind != "ugf":
        return None
    valid = valid_positions(area, shape)
    return None if valid.all() else valid


def sized_batch(data, picks, prepare, kind, seed, step, lo):
    """The batch of `picks` (`Datasets.batch`) at step `step`'s size (`scales.step_size`: the
    canvas as loaded unless `lo` < 1), with UGF's valid mask at that size: images, per-frame
    labels, which frames have an empty radar channel, the mask (or None), the canvas' long side."""
    batch, labels, rects, area, empty = data.batch(picks, prepare)
    side = step_size(seed, step, lo, max(data.shape))
    batch, labels, _, area = rescale(batch, labels, rects, area, side)
    return batch, labels, empty, fusion_mask(kind, area, batch.shape[2:]), side


@contextlib.contextmanager
def fused_gain_at(model, kind, shape, side):
    """Within the block, a UGF's fused gain is `scales.gain_at` the canvas' long side `side` (a
    canvas loaded at `shape`); after it, the gain the model had. Other models are left alone."""
    if kind != "ugf":
        yield
        return
    base = model.fused_gain
    model.fused_gain = gain_at(base, shape, side)
    try:
        yield
    finally:
        model.fused_gain = base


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


def preparer(a, step):
    """What a training step does to the frames of one shape before they are padded (see
    `Datasets.batch`): modality dropout, then augmentation (else flips), seeded by the step. Which
    frames have an empty radar channel (real ones, and those dropout emptied) is read before the
    augmentation, which only moves radar returns."""
    rng_drop, rng_aug = np.random.default_rng([a.seed, step, 1]), np.random.default_rng([a.seed, step, 2])
    rng_flip = np.random.default_rng(a.seed * 7919 + step)

    def prepare(images, labels, rects):
        if a.radar_dropout > 0 and a.model != "tod":
            drop_radar(images, rects, a.radar_dropout, rng_drop)
        empty = radar_empty(images, rects)
        if a.augment:
            return augment(images, labels, rects, rng_aug), empty
        flip = rng_flip.random(len(images)) < 0.5
        images[flip] = images[flip][..., ::-1]
        for bi in np.nonzero(flip)[0]:
            labels[bi][:, 2] = 1.0 - labels[bi][:, 2]
        return rects, empty
    return prepare


def recalibrate(model, data, a, batches):
    """BatchNorm's running statistics measured again with MC dropout off, over `batches` training
    batches prepared as in training (their cumulative mean). In training the convolutions of the
    dropout layers are followed by inverted dropout before their BatchNorm, so the running variance
    there, and UGF's fusion weights (uniform without dropout), describe the dropout-on network; the
    engine runs dropout off by default (docs/model.md section 3), and the statistics are then measured on
    that network. Weights are unchanged; so are the statistics of a thermal path frozen in training
    (`freeze_thermal`), which are the TOD's. A multi-scale run (`multi_scale`) is measured over its
    sizes, as it trained."""
    model.set_mc(False)
    frozen = a.get("freeze_thermal", False)
    norms = [m for m in learnt_part(model, frozen).modules() if isinstance(m, torch.nn.BatchNorm2d)]
    for m in norms:
        m.reset_running_stats()
        m.momentum = None  # a cumulative mean over the batches
    model.train()
    hold_frozen(model, frozen)
    args, per_epoch = argparse.Namespace(**a), max(1, data.n // a["batch"])
    with torch.no_grad():
        for step in range(batches):
            picks = data.picks(step, *divmod(step, per_epoch), a["batch"])
            # a multi-scale run is measured over the sizes it trained at, drawn as training drew them
            batch, _, _, valid, side = sized_batch(data, picks, preparer(args, step), a["model"], a["seed"], step,
                                                   a.get("multi_scale") or 1.0)
            x = model_input(a["model"], batch)
            with fused_gain_at(model, a["model"], data.shape, side):
                model(x) if valid is None else model(x, valid=torch.from_numpy(valid))
    for m in norms:
        m.momentum = BN_MOMENTUM
    model.eval()


def checkpoint_kind(meta):
    """`ugf`, `va` or `tod` from an exported checkpoint's metadata (else `another model`)."""
    fusion = {"spatial_variance_self_guidence": "ugf", "vanilla_addition": "va"}
    return "tod" if "input_channels" in meta else fusion.get(meta.get("fusion_method"), "another model")


def checkpoint_anchors(meta):
    """The anchors an exported checkpoint's metadata declares (its `config`)."""
    return json.loads(meta["config"])["anchors"]


def read_checkpoint(path):
    """An exported checkpoint's metadata and float weights."""
    from safetensors import safe_open
    with safe_open(path, "pt") as f:
        meta = dict(f.metadata() or {})
        state = {k: f.get_tensor(k) for k in f.keys()}
    return meta, {k: v.float() if v.is_floating_point() else v for k, v in state.items()}


class Start(NamedTuple):
    """An exported checkpoint a run starts from (`--init`)."""
    anchors: list
    state: dict  # float weights
    training: dict  # its `training` metadata
    kind: str  # ugf, va or tod


def init_from(path, kind):
    """The exported checkpoint `path` to start from: a `kind` model, or for a UTM also a
    thermal-only `tod` one (`start_from_thermal`)."""
    meta, state = read_checkpoint(path)
    found = checkpoint_kind(meta)
    if found != kind and not (found == "tod" and kind != "tod"):
        raise SystemExit(f"--init {path} is a {found} checkpoint, not {kind}")
    return Start(checkpoint_anchors(meta), state, json.loads(meta.get("training", "{}")), found)


def radar_branch_of(path, anchors):
    """The radar branch (`aux_encoder.*`) of the exported UTM checkpoint `path` (`--init-radar`)."""
    meta, state = read_checkpoint(path)
    if checkpoint_kind(meta) == "tod":
        raise SystemExit(f"--init-radar {path} is a tod checkpoint: it has no radar branch")
    if checkpoint_anchors(meta) != anchors:
        raise SystemExit(f"--init-radar {path} has other anchors than the --init checkpoint")
    return {k: v for k, v in state.items() if k.startswith("aux_encoder.")}


def teacher_of(path, anchors):
    """The tod checkpoint `path` (`--distill`) as a fixed network in inference mode; its anchors
    must be the student's, so that their raw outputs mean the same at every position."""
    meta, state = read_checkpoint(path)
    if checkpoint_kind(meta) != "tod":
        raise SystemExit(f"--distill {path} is a {checkpoint_kind(meta)} checkpoint, not tod")
    if checkpoint_anchors(meta) != anchors:
        raise SystemExit(f"--distill {path} has other anchors than the model it would teach")
    teacher = make_model("tod", anchors)
    teacher.load_state_dict(state)
    return fixed_teacher(teacher)


def fixed_teacher(tod):
    """A TOD that teaches: no gradient, BatchNorm on its running statistics."""
    for q in tod.parameters():
        q.requires_grad_(False)
    return tod.eval()


def distilled(out, teacher, batch, empty, yolo, device):
    """The distillation loss (loss.py `distillation`) of the model outputs `out` on the frames of
    `batch` whose radar channel is `empty`, towards the `teacher` TOD on their thermal channel; and
    its parts (zero where no frame is empty)."""
    idx = np.nonzero(empty)[0]
    if not len(idx):
        return None, torch.zeros(3)
    with torch.no_grad():
        q = teacher(model_input("tod", batch[idx]).to(device))
    pick = torch.from_numpy(idx).to(device)
    return distillation([o.index_select(0, pick) for o in out], q, yolo)


def fused_positions(hw, stride=8):
    """The positions of UTM's fused feature (stride 8) for a frame or canvas of shape `hw` (H, W)."""
    return (hw[0] // stride) * (hw[1] // stride)


@torch.no_grad()
def start_from_thermal(utm, thermal, radar, canvas, imgsz):
    """Start a UTM where a thermal-only detector is: its main branch and head take the TOD weights
    `thermal` (the same keys, `model.*`), its radar branch the weights `radar` (`aux_encoder.*` of
    a UTM checkpoint, or None for a fresh one), and the radar branch's last BatchNorm (scale and
    shift) is zeroed so its feature M_a is SiLU(0) = 0. With dropout off the UTM then computes what
    the TOD computes on frames of the `canvas` shape (H, W); training grows the radar's part from
    zero. UGF's fused feature with V = 0 is `fused_gain / (h*w)` times M_m, so the readers of F are
    scaled by the inverse."""
    own = {k: v for k, v in utm.state_dict().items() if not k.startswith("aux_encoder.")}
    misfits = [k for k in own if k not in thermal or thermal[k].shape != own[k].shape] + [k for k in thermal if k not in own]
    if misfits:
        raise SystemExit(f"the thermal checkpoint does not fit UTM's main branch and head: {', '.join(misfits[:3])}")
    utm.load_state_dict(thermal, strict=False)
    if radar is not None:
        utm.load_state_dict(radar, strict=False)
    last = utm.aux_encoder[4].cv3.bn
    last.weight.zero_()
    last.bias.zero_()
    if utm.fusion == "spatial_variance_self_guidence":
        utm.fused_gain = fused_gain_for(imgsz)
        scale_fused_readers(utm, fused_positions(canvas) / utm.fused_gain)


def learnt_part(model, frozen):
    """The modules of `model` that training changes: all of it, or with the thermal path frozen
    (`freeze_thermal`) the radar branch alone."""
    return model.aux_encoder if frozen else model


def freeze_thermal(utm):
    """Hold a UTM's thermal path (`model.*`: the main branch and the head) where it started: its
    weights get no gradient and its BatchNorm keeps its running statistics (`hold_frozen`). Started
    from a TOD (`start_from_thermal`), the UTM with its radar channel empty then computes the TOD
    plus what the radar branch makes of an empty channel, which training learns along with what
    it makes of a full one."""
    for p in utm.model.parameters():
        p.requires_grad_(False)


def hold_frozen(utm, frozen):
    """After `model.train()`: a frozen thermal path's BatchNorm runs on its running statistics, as
    at inference, and measures nothing."""
    if frozen:
        utm.model.eval()


def start_misreads(shapes, canvas):
    """{(H, W): factor} for each frame shape in `shapes` on which a UGF started from a TOD for the
    `canvas` shape (`start_from_thermal`) does not compute the TOD: with V = 0 its fused feature is
    the branch sum times `fused_gain / n`, n the frame's own positions (the softmax runs over the
    frame alone), and the readers were scaled for the canvas's, so the head reads the thermal
    feature times canvas positions / n. Empty when every shape fills the canvas."""
    return {tuple(hw): fused_positions(canvas) / fused_positions(hw) for hw in shapes
            if fused_positions(hw) != fused_positions(canvas)}


def kmeans_anchors(wh, k=9, iters=50, seed=0):
    """Anchors (pixels of the training input) by k-means on the boxes' pixel sizes `wh` with
    1 - IoU distance."""
    if len(wh) < k:
        raise SystemExit(f"the training frames hold {len(wh)} labelled boxes; fitting {k} anchors needs at least {k} "
                         "(add frames, or start from a checkpoint with --init, which brings its anchors)")
    rng = np.random.default_rng(seed)
    centres = wh[rng.choice(len(wh), k, replace=False)]
    for _ in range(iters):
        inter = np.minimum(wh[:, None], centres[None]).prod(2)
        iou = inter / (wh.prod(1)[:, None] + centres.prod(1)[None] - inter)
        nearest = iou.argmax(1)
        centres = np.array([np.median(wh[nearest == j], 0) if (nearest == j).any() else centres[j] for j in range(k)])
    centres = centres[np.argsort(centres.prod(1))]
    r = wh[:, None] / centres[None]
    best = np.minimum(r, 1 / r).min(2).max(1)
    print(f"anchors {np.round(centres).astype(int).tolist()}, best possible recall {(best > 0.25).mean():.4f}")
    return [[int(round(v)) for v in centres[3 * l:3 * l + 3].reshape(-1)] for l in range(3)]


class EMA:
    """Exponential moving average of the weights (YOLOv5's ModelEMA, decay ramped up)."""

    def __init__(self, model, decay=0.998, tau=200):
        import copy
        self.ema = copy.deepcopy(model).eval()
        self.decay, self.tau, self.updates = decay, tau, 0
        # Entries training does not change (a frozen thermal path) are copied, not averaged: an
        # average of equal values need not round back to the value.
        frozen = not all(p.requires_grad for p in model.parameters())
        learnt = {id(t) for t in learnt_part(model, frozen).state_dict(keep_vars=True).values()}
        self.held = {k for k, t in model.state_dict(keep_vars=True).items() if id(t) not in learnt}
        for p in self.ema.parameters():
            p.requires_grad_(False)

    def update(self, model):
        self.updates += 1
        d = self.decay * (1 - math.exp(-self.updates / self.tau))
        with torch.no_grad():
            msd = model.state_dict()
            for k, v in self.ema.state_dict().items():
                if v.dtype.is_floating_point and k not in self.held:
                    v.mul_(d).add_(msd[k].detach(), alpha=1 - d)
                else:
                    v.copy_(msd[k])


# The `fused_scale` metadata UGF exports carry: the engine multiplies F by (s / imgsz)^2 for an
# input of long side s, so that F of a scene at any size is what training (always at imgsz) saw.
FUSED_SCALE = "input_area"


def fused_gain_for(imgsz):
    """The constant UGF's fused feature is trained times: (imgsz/8)^2, 1600 at 320."""
    return float(fused_positions((imgsz, imgsz)))


def set_fused_gain(model, imgsz, trained):
    """Train UGF with its fused feature times the positions of a square frame at the training size
    (model.py `fused_readers` says why). From a checkpoint that folded a gain into its weights,
    that gain is unfolded; from one trained without a gain, the gain is adopted in a way that leaves
    what the network computes unchanged (`trained`: the checkpoint's training metadata; None for a
    network trained from scratch). A checkpoint trained at another size trains on with its gain
    times (imgsz / its size)^2, what the engine's `input_area` scaling gives F at imgsz, so the
    network starts where the checkpoint is at that size."""
    gain = fused_gain_for(imgsz)
    if trained is None:
        model.fused_gain = gain
    elif trained.get("fused_gain"):
        scale_fused_readers(model, 1.0 / trained["fused_gain"])
        model.fused_gain = float(trained["fused_gain"]) * (imgsz / int(trained.get("imgsz", imgsz))) ** 2
    else:
        adopt_fused_gain(model, gain)


def make_model(kind, anchors, dropout_rate=DROPOUT_RATE):
    cfg = yolov5_config(nc=1, anchors=anchors)
    if kind == "tod":
        return YOLOv5(cfg)
    return UTM(cfg, fusion={"ugf": "spatial_variance_self_guidence", "va": "vanilla_addition"}[kind], p=dropout_rate)


def run_dropout_rate(a):
    """The MC dropout rate of a run's arguments `a` (a dict; runs before `--dropout-rate` used the paper's)."""
    return DROPOUT_RATE if a.get("dropout_rate") is None else a["dropout_rate"]


def model_input(kind, batch):
    x = torch.from_numpy(batch).float() / 255.0
    return x[:, TOD_INPUT] if kind == "tod" else x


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


def distill_sources(specs, names):
    """Which of the datasets `specs` are distilled: those named in `names` (`--distill-on`), every
    one where none is named. A name that is no dataset's is an error, not a silent no-op."""
    have = [data_name(parse_data(d)[0]) for d in specs]
    unknown = sorted(set(names) - set(have))
    if unknown:
        raise SystemExit(f"--distill-on {', '.join(unknown)}: no --data folder of that name (there are {', '.join(have)})")
    return np.array([not names or h in names for h in have], bool)


def distills_at(side, max_side):
    """Whether a step whose canvas' long side is `side` is distilled (`--distill-max-side`: a
    teacher trained at one size misleads at sizes far from it; None: every step)."""
    return max_side is None or side <= max_side


def short(spec):
    """A `--data` spec as the checkpoint records it: the folder's name and weight, not its path."""
    path, weight = parse_data(spec)
    return f"{recorded_name(path)}:{weight:g}"


def recalibrate_on(model, a, specs, batches, cache_dir):
    """`recalibrate` on the datasets `specs`, which must exist."""
    for spec in specs:
        if not os.path.isdir(parse_data(spec)[0]):
            raise SystemExit(f"measuring BatchNorm again needs the training data, and {parse_data(spec)[0]} is not "
                             "there: give the data with --data, or --recalibrate-bn 0")
    recalibrate(model, Datasets(specs, a["imgsz"], a["seed"], cache_dir), a, batches)
    print(f"BatchNorm statistics measured with dropout off over {batches} batches")


def f16_state(model):
    return {k: v.detach().half().contiguous() if v.dtype.is_floating_point else v.detach().clone().contiguous()
            for k, v in model.state_dict().items()}


def export(run, path, recal_batches=100, data_specs=None):
    """The EMA weights as F16 safetensors, state_dict keys unchanged, docs/model.md metadata added. A UTM
    (dropout inside) has its BatchNorm statistics measured again with dropout off over
    `recal_batches` batches of its training data (`recalibrate`), or of `data_specs` if given."""
    from safetensors.torch import save_file
    ck = torch.load(os.path.join(run, "last.pt"), weights_only=False)
    a = ck["args"]
    model = make_model(a["model"], ck["anchors"], run_dropout_rate(a))
    model.load_state_dict(ck["ema"])
    gain = model.fused_gain = ck.get("fused_gain", 1.0) if a["model"] == "ugf" else 1.0
    recal_batches = recal_batches if a["model"] != "tod" else 0
    if recal_batches:
        recalibrate_on(model, a, data_specs or a["data"], recal_batches, os.path.join(run, "cache"))
    if gain != 1.0:  # fold the training gain of UGF's fused feature into the weights that read it
        scale_fused_readers(model, gain)
        model.fused_gain = 1.0
    meta = {
        "config": json.dumps(model.cfg),
        "stride": "[8, 16, 32]",
        "names": json.dumps(["person"]),
        "imgsz": str(a["imgsz"]),
        "training": json.dumps({k: a.get(k) for k in ("model", "epochs", "batch", "imgsz", "seed", "lr", "augment", "radar_dropout", "dropout_rate", "dropout_off_share", "freeze_thermal", "multi_scale")} | {
            "data": [short(d) for d in a.get("data") or []], "init": a.get("init") and os.path.basename(a["init"]),
            "images": ck["n_images"], "steps": ck["step"], "hours": round(ck["elapsed"] / 3600, 3),
            "bn_recalibrated_batches": recal_batches} | ({"fused_gain": gain} if gain != 1.0 else {})
            | ({"init_radar": os.path.basename(a["init_radar"])} if a.get("init_radar") else {})
            | ({"distill_max_side": a["distill_max_side"]} if a.get("distill_max_side") else {})
            | ({"distill": os.path.basename(a["distill"]), "distill_weight": a.get("distill_weight", 1.0)} if a.get("distill") else {})
            | ({"distill_on": a["distill_on"]} if a.get("distill") and a.get("distill_on") else {})),
    }
    if a["model"] == "tod":
        meta["input_channels"] = json.dumps(TOD_INPUT)
    else:
        meta.update({"fusion_method": model.fusion, "radar_resize": RADAR_RESIZE, "dropout_rate": str(model.p),
                     "dropout_on_layer": json.dumps(list(model.drop_layers)), "dropout_T": str(model.T)})
    if a["model"] == "ugf":
        # Trained at one size, F keeps its trained magnitude at every size (the engine scales it).
        meta["fused_scale"] = FUSED_SCALE
    tensors = f16_state(model)
    save_file(tensors, path, metadata=meta)
    print(f"exported {path}: {sum(v.numel() for v in tensors.values())} values, step {ck['step']}")


def reexport(src, path, recal_batches, data_specs):
    """An exported UTM checkpoint `src` written to `path` with its BatchNorm statistics measured
    again with dropout off on `data_specs` (its training data), prepared with the batch size,
    seed, radar dropout and augmentation its `training` metadata records. Weights are unchanged."""
    import tempfile
    from safetensors.torch import save_file
    meta, state = read_checkpoint(src)
    kind = checkpoint_kind(meta)
    if kind == "tod":
        raise SystemExit(f"{src} is a TOD checkpoint: it has no dropout, and its BatchNorm statistics need no new measurement")
    if meta.get("radar_resize") != RADAR_RESIZE:
        raise SystemExit(f"{src} was trained with its radar channel resized as `{meta.get('radar_resize', 'bilinear')}`, "
                         f"and this recipe prepares frames with `{RADAR_RESIZE}`: measuring its BatchNorm on them would "
                         "describe inputs it never sees")
    if not data_specs or recal_batches <= 0:
        raise SystemExit("--init CHECKPOINT --export OUT measures BatchNorm again: give the checkpoint's training data "
                         "with --data and a positive --recalibrate-bn")
    trained = json.loads(meta.get("training", "{}"))
    a = {"model": kind, "batch": trained.get("batch", 16), "seed": trained.get("seed", 0), "imgsz": int(meta.get("imgsz", 320)),
         "radar_dropout": trained.get("radar_dropout", 0.0), "freeze_thermal": trained.get("freeze_thermal", False),
         "augment": trained.get("augment", False)}  # a run that did not record it predates augment.py
    model = make_model(kind, checkpoint_anchors(meta), float(meta.get("dropout_rate", DROPOUT_RATE)))
    model.load_state_dict(state)
    with tempfile.TemporaryDirectory() as cache:
        recalibrate_on(model, a, data_specs, recal_batches, cache)
    meta["training"] = json.dumps(trained | {"bn_recalibrated_batches": recal_batches,
                                             "bn_recalibrated_on": [short(d) for d in data_specs]})
    if kind == "ugf" and "fused_scale" not in meta:
        # Exported before the key existed: the same network, which the engine now keeps at its
        # trained magnitude at other input sizes too (exactly as before at the training size).
        meta["fused_scale"] = FUSED_SCALE
        print(f"{src} had no fused_scale: the re-export declares `{FUSED_SCALE}`, as this recipe's UGF exports do")
    save_file(f16_state(model), path, metadata=meta)
    print(f"wrote {path}: {src} with BatchNorm measured again")


def run_steps(steps_per_epoch, epochs, steps=None):
    """A run's steps: `--steps` where given (a budget that stays fixed when datasets are added),
    else `--epochs` passes of the frames."""
    return steps if steps else steps_per_epoch * epochs


def dropout_off_step(seed, step, share):
    """Whether training step `step` runs a UTM with its MC dropout off, as the engine runs it by
    default (for UGF: uniform fusion weights), in about `share` of the steps. Decided by the seed
    and the step alone, so a resumed run and every torchrun process agree."""
    return random.Random(seed * 1_000_003 + step).random() < share


def distributed():
    """(rank, world size, device) under torchrun, else (0, 1, cpu)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world == 1:
        return 0, 1, torch.device("cpu")
    import torch.distributed as dist
    local = int(os.environ.get("LOCAL_RANK", "0"))
    gpu = torch.cuda.is_available()
    dist.init_process_group("nccl" if gpu else "gloo")
    if gpu:
        torch.cuda.set_device(local)
    return dist.get_rank(), world, torch.device(f"cuda:{local}" if gpu else "cpu")


def train(a):
    rank, world, device = distributed()
    if a.batch % world:
        raise SystemExit(f"--batch {a.batch} does not split over {world} processes")
    if rank == 0:
        os.makedirs(a.out, exist_ok=True)
    cache_dir = os.path.join(a.out, "cache")
    os.makedirs(cache_dir, exist_ok=True)
    data = Datasets(a.data, a.imgsz, a.seed, cache_dir)
    n = data.n
    last = os.path.join(a.out, "last.pt")
    ck = torch.load(last, weights_only=False) if os.path.exists(last) else None
    init = init_from(a.init, a.model) if a.init and not ck else None
    from_thermal = init is not None and init.kind != a.model  # a UTM started from a TOD
    if a.init_radar and not ck and not from_thermal:
        raise SystemExit("--init-radar goes with --init of a tod checkpoint, for a ugf or va model")
    if ck:  # a resumed run keeps the thermal path as it began (frozen or not) and its teacher
        a.freeze_thermal = ck["args"].get("freeze_thermal", False)
        a.distill, a.distill_weight = ck["args"].get("distill"), ck["args"].get("distill_weight", 1.0)
        a.distill_on = ck["args"].get("distill_on") or []
        a.distill_max_side = ck["args"].get("distill_max_side")
    elif a.freeze_thermal and not from_thermal:
        raise SystemExit("--freeze-thermal goes with --init of a tod checkpoint, for a ugf or va model")
    anchors = ck["anchors"] if ck else init.anchors if init else kmeans_anchors(data.label_sizes(), seed=a.seed)
    torch.manual_seed(a.seed)
    model = make_model(a.model, anchors, run_dropout_rate(vars(a)))
    if from_thermal:
        radar = radar_branch_of(a.init_radar, anchors) if a.init_radar else None
        start_from_thermal(model, init.state, radar, data.shape, a.imgsz)
        print(f"initialised from thermal-only {a.init}" + (f", radar branch from {a.init_radar}" if radar else ""))
        if a.model == "ugf":
            for (h, w), k in start_misreads([p[0].shape[2:] for p in data.parts], data.shape).items():
                print(f"note: on {w}x{h} frames this UGF starts as the TOD with its layer-4 feature times {k:.2f}, not as "
                      f"the TOD (its fused feature is over each frame's own positions; the start is exact on "
                      f"{data.shape[1]}x{data.shape[0]} frames)" + (": a frozen thermal path keeps that" if a.freeze_thermal else ""))
    elif init:
        model.load_state_dict(init.state)
        print(f"initialised from {a.init}")
    if a.model == "ugf" and not ck and not from_thermal:
        set_fused_gain(model, a.imgsz, init.training if init else None)
    if a.freeze_thermal:
        freeze_thermal(model)
        print("thermal path frozen: the radar branch alone is trained")
    model.to(device)
    teacher = teacher_of(a.distill, anchors).to(device) if a.distill else None
    taught = distill_sources(a.data, a.distill_on)
    if teacher is not None:
        where = f" of {', '.join(a.distill_on)}" if a.distill_on else ""
        print(f"distilling from {a.distill} on frames{where} with an empty radar channel, weight {a.distill_weight:g}")
    detect = model.model[-1]
    loss_fn = YoloLoss(detect, a.imgsz)
    decay, no_decay = [], []
    for p in model.parameters():
        if p.requires_grad:
            (decay if p.ndim == 4 else no_decay).append(p)
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": 5e-4}, {"params": no_decay, "weight_decay": 0.0}],
                            lr=a.lr, betas=(0.937, 0.999))
    ema = EMA(model)
    steps_per_epoch = n // a.batch
    total = run_steps(steps_per_epoch, a.epochs, a.steps)
    step, elapsed = 0, 0.0
    if ck:
        model.load_state_dict(ck["model"])
        ema.ema.load_state_dict(ck["ema"])
        model.fused_gain = ema.ema.fused_gain = ck.get("fused_gain", 1.0)
        ema.updates = ck["step"]
        opt.load_state_dict(ck["opt"])
        step, elapsed = ck["step"], ck["elapsed"]
        print(f"resumed at step {step}/{total}")
    log = open(os.path.join(a.out, "log.csv"), "a") if rank == 0 else None
    if log and step == 0:
        log.write("epoch,step,loss,box,obj,lr,seconds" + (",distill_box,distill_obj" if teacher is not None else "") + "\n")
    net = model
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)

    def save():
        if rank != 0:
            return
        state = {"model": model.state_dict(), "ema": ema.ema.state_dict(), "opt": opt.state_dict(), "step": step,
                 "fused_gain": getattr(model, "fused_gain", 1.0),
                 "elapsed": elapsed, "anchors": anchors, "args": vars(a), "n_images": n}
        torch.save(state, last + ".tmp")
        os.replace(last + ".tmp", last)

    model.train()
    hold_frozen(model, a.freeze_thermal)
    warmup = min(300, total // 5)
    t0 = time.time()
    running = None
    while step < total:
        epoch, k = divmod(step, steps_per_epoch)
        picks = data.picks(step, epoch, k, a.batch)
        batch, sel, empty, valid, side = sized_batch(data, picks, preparer(a, step), a.model, a.seed, step, a.multi_scale)
        held_on = empty & taught[[d for d, _ in picks]] & distills_at(side, a.distill_max_side)  # the frames distilled
        # This process's share of the batch (all of it without torchrun).
        share = slice(rank * (a.batch // world), (rank + 1) * (a.batch // world))
        batch, sel, held_on = batch[share], sel[share], held_on[share]
        if valid is not None:
            valid = torch.from_numpy(valid[share]).to(device)
        for bi, t in enumerate(sel):
            t[:, 0] = bi
        targets = (torch.from_numpy(np.concatenate(sel)) if sel else torch.zeros((0, 6))).to(device)
        lr = a.lr * (step + 1) / warmup if step < warmup else \
            a.lr * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * (step - warmup) / max(1, total - warmup))))
        for g in opt.param_groups:
            g["lr"] = lr
        x = model_input(a.model, batch).to(device)
        if a.dropout_off_share:
            model.set_mc(not dropout_off_step(a.seed, step, a.dropout_off_share))
        with fused_gain_at(model, a.model, data.shape, side):
            out = net(x, valid=valid) if valid is not None else net(x)
        loss, parts = loss_fn(out, targets)
        if teacher is not None:
            held, held_parts = distilled(out, teacher, batch, held_on, loss_fn, device)
            if held is not None:
                loss = loss + a.distill_weight * held
            parts = torch.cat((parts, held_parts[:2].to(parts.device)))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        opt.step()
        ema.update(model)
        step += 1
        now = time.time()
        elapsed += now - t0
        t0 = now
        running = parts if running is None else running * 0.95 + parts * 0.05
        if log and (step % 20 == 0 or step == total):
            held_text = f" distill box {running[3]:.4f} obj {running[4]:.4f}" if teacher is not None else ""
            print(f"epoch {epoch} step {step}/{total} box {running[0]:.4f} obj {running[1]:.4f}{held_text} lr {lr:.5f} "
                  f"{elapsed / 60:.1f} min", flush=True)
            held_csv = f",{running[3]:.5f},{running[4]:.5f}" if teacher is not None else ""
            log.write(f"{epoch},{step},{loss.item():.5f},{running[0]:.5f},{running[1]:.5f},{lr:.6f},{elapsed:.1f}{held_csv}\n")
            log.flush()
        if step % a.save_every == 0 or step % steps_per_epoch == 0 or step == total:
            save()
    print(f"done: {step} steps, {elapsed / 3600:.2f} h")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", action="append", default=[],
                   help="PATH[:WEIGHT], repeatable: a folder `utm simulate` wrote, or real thermal frames in YOLO layout")
    p.add_argument("--out", help="run folder (checkpoints, log)")
    p.add_argument("--model", choices=["ugf", "va", "tod"], default="ugf")
    p.add_argument("--epochs", type=int, default=6)
    p.add_argument("--steps", type=int, metavar="N",
                   help="train this many steps (batches), whatever the frames number; default --epochs passes of them")
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--imgsz", type=int, default=320)
    p.add_argument("--multi-scale", type=float, default=1.0, metavar="LO",
                   help="train each step at its own size, a multiple of 32 from LO * imgsz to imgsz drawn by the step "
                        "(frames load at imgsz and are letterboxed down); 1 keeps every step at imgsz")
    p.add_argument("--lr", type=float, default=0.002)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--save-every", type=int, default=50)
    p.add_argument("--init", help="start from this exported checkpoint of the same model (fine-tuning); for ugf "
                   "or va also a tod one: the thermal branch and head start from it, the radar's part from zero")
    p.add_argument("--init-radar", help="with --init of a tod checkpoint: the radar branch from this ugf or va checkpoint")
    p.add_argument("--freeze-thermal", action="store_true",
                   help="with --init of a tod checkpoint: train the radar branch alone; the thermal branch and head "
                        "stay the TOD's (weights and BatchNorm), so with its radar empty the UTM is the TOD plus what "
                        "its radar branch learnt to add for an empty channel")
    p.add_argument("--radar-dropout", type=float, default=0.0, help="probability of emptying a frame's radar channel")
    p.add_argument("--distill", metavar="TOD",
                   help="for ugf or va: on every frame whose radar channel is empty, also pull the outputs towards "
                        "those of this tod checkpoint on the frame's thermal channel (the same anchors)")
    p.add_argument("--distill-weight", type=float, default=1.0, metavar="W",
                   help="with --distill: that loss times W (1: a frame weighs as in the detection loss)")
    p.add_argument("--distill-on", action="append", default=[], metavar="NAME",
                   help="with --distill, repeatable: distil only the frames of the --data folders of these names (the "
                        "ones the teacher knows); default every folder")
    p.add_argument("--distill-max-side", type=int, metavar="N",
                   help="with --distill and --multi-scale: distil only at steps whose canvas' long side is at most N "
                        "(the teacher's own size, say); default every step")
    p.add_argument("--dropout-rate", type=float, help=f"a UTM's MC dropout rate p in training (default {DROPOUT_RATE}, "
                   "the paper's); the checkpoint records it for the engine's --mc")
    p.add_argument("--dropout-off-share", type=float, default=0.0, metavar="S",
                   help="run about this share of a UTM's training steps with MC dropout off, the mode utm detect and "
                        "eval run by default (UGF's fusion weights are uniform there and only there)")
    p.add_argument("--no-augment", dest="augment", action="store_false",
                   help="only flip frames (the recipe before augment.py): no scale, shift or thermal look")
    p.add_argument("--export", help="write the run's EMA weights to this .safetensors and exit; with --init, that "
                   "checkpoint with its BatchNorm statistics measured again on --data")
    p.add_argument("--recalibrate-bn", type=int, default=100, metavar="BATCHES",
                   help="with --export, a UTM's BatchNorm statistics measured again with dropout off over this many "
                        "batches of its training data (or of --data); 0 keeps the training statistics")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    if a.export and a.init:
        reexport(a.init, a.export, a.recalibrate_bn, a.data)
    elif a.export:
        if not a.out:
            p.error("--export needs the run folder (--out), or an exported checkpoint (--init)")
        export(a.out, a.export, a.recalibrate_bn, a.data)
    elif not a.data or not a.out:
        p.error("give --data and --out (or --export)")
    elif a.dropout_rate is not None and a.model == "tod":
        p.error("--dropout-rate is for ugf or va: tod has no dropout")
    elif a.dropout_off_share and a.model == "tod":
        p.error("--dropout-off-share is for ugf or va: tod has no dropout")
    elif not 0.0 <= a.dropout_off_share <= 1.0:
        p.error("--dropout-off-share is a share of the steps, from 0 to 1")
    elif a.distill and a.model == "tod":
        p.error("--distill is for ugf or va: it holds their radar-less outputs to a tod's")
    elif not 0.0 < a.multi_scale <= 1.0:
        p.error("--multi-scale is the smallest size as a share of --imgsz, above 0 and at most 1")
    elif a.steps is not None and a.steps < 1:
        p.error("--steps is a number of training steps, at least 1")
    elif a.distill_on and not a.distill:
        p.error("--distill-on goes with --distill")
    elif a.distill_max_side is not None and not a.distill:
        p.error("--distill-max-side goes with --distill")
    elif a.distill_weight < 0:
        p.error("--distill-weight is a loss weight, at least 0")
    elif a.dropout_rate is not None and not 0.0 <= a.dropout_rate < 1.0:
        p.error("--dropout-rate is a ugf or va model's p, at least 0 and below 1")
    else:
        train(a)


if __name__ == "__main__":
    main()
