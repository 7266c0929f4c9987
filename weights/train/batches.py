"""What one training step feeds the network and asks of it: the batch at the step's size (modality
dropout, augmentation, UGF's valid mask and gain at that size), whether MC dropout is off, and the
distillation towards a TOD on the frames whose radar channel is empty. Each decided by the seed and
the step alone, so a resumed run and every torchrun process agree."""
import contextlib
import random

import numpy as np
import torch

from augment import augment
from datasets import data_name, drop_radar, parse_data, radar_empty, valid_positions
from loss import distillation
from nets import model_input
from scales import gain_at, rescale, step_size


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


def sized_batch(data, picks, prepare, kind, seed, step, lo):
    """The batch of `picks` (`Datasets.batch`) at step `step`'s size (`scales.step_size`: the
    canvas as loaded unless `lo` < 1), with UGF's valid mask at that size: images, per-frame
    labels, which frames have an empty radar channel, the mask (or None), the canvas' long side."""
    batch, labels, rects, area, empty = data.batch(picks, prepare)
    side = step_size(seed, step, lo, max(data.shape))
    batch, labels, _, area = rescale(batch, labels, rects, area, side)
    return batch, labels, empty, fusion_mask(kind, area, batch.shape[2:]), side


def fusion_mask(kind, area, shape):
    """UGF's `valid` mask for a batch (`valid_positions`), or None where the model has no softmax
    over positions or every frame fills the canvas."""
    if kind != "ugf":
        return None
    valid = valid_positions(area, shape)
    return None if valid.all() else valid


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


def dropout_off_step(seed, step, share):
    """Whether training step `step` runs a UTM with its MC dropout off, as the engine runs it by
    default (for UGF: uniform fusion weights), in about `share` of the steps. Decided by the seed
    and the step alone, so a resumed run and every torchrun process agree."""
    return random.Random(seed * 1_000_003 + step).random() < share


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


def distilled_frames(kind, empty, taught, side, max_side):
    """Which frames of a batch are distilled: those of the `taught` folders (`distill_sources`,
    per frame) whose radar channel is `empty`, at steps whose canvas side `distills_at`. A tod
    reads no radar, so to it every frame's channel is empty: it is held to its teacher on every
    frame of those folders."""
    seen_empty = np.ones_like(empty) if kind == "tod" else empty
    return seen_empty & taught & distills_at(side, max_side)


def distilled(out, teacher, batch, held, yolo, device):
    """The distillation loss (loss.py `distillation`) of the model outputs `out` on the frames of
    `batch` marked `held` (`distilled_frames`), towards the `teacher` TOD on their thermal channel;
    and its parts (zero where no frame is held)."""
    idx = np.nonzero(held)[0]
    if not len(idx):
        return None, torch.zeros(3)
    with torch.no_grad():
        q = teacher(model_input("tod", batch[idx]).to(device))
    pick = torch.from_numpy(idx).to(device)
    return distillation([o.index_select(0, pick) for o in out], q, yolo)
