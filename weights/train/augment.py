"""Training augmentation on a batch of letterboxed frames (N, 3, H, W uint8; channel 0 radar,
1-2 thermal) and their labels (rows image, class, cx, cy, w, h normalised to the frame).

Geometry: a horizontal flip, and a random scale and shift of each frame's content (the radar
channel moved as the points it holds: each return stays one pixel at its depth, as the engine
draws a return at any size, rather than resampled, which at scales below 1 would drop returns and
above 1 would grow each into a block). Thermal
appearance: the camera's gain and level, a gamma, blur of the optics and sensor noise, so a model
does not learn one camera's grey levels. The padding (114) stays padding."""
import cv2
import numpy as np

from frames import PAD, nearest_returns


def flip(batch, labels, rects, rng):
    """Mirror half of the frames left to right."""
    w = batch.shape[3]
    for bi in np.nonzero(rng.random(len(batch)) < 0.5)[0]:
        batch[bi] = batch[bi][..., ::-1]
        labels[bi][:, 2] = 1.0 - labels[bi][:, 2]
        top, left, rh, rw = rects[bi]
        rects[bi] = (top, w - left - rw, rh, rw)


def moved_returns(radar, valid, m):
    """The radar channel (uint8, 0 where empty) with each return inside `valid` moved to the one
    pixel the affine `m` (2 x 3, pixel centres) takes its centre to, the nearest depth (the
    smallest value) winning where returns meet; returns taken outside the frame are dropped."""
    h, w = radar.shape
    ys, xs = np.nonzero((radar > 0) & valid)
    u = np.rint(m[0, 0] * xs + m[0, 1] * ys + m[0, 2]).astype(np.int64)
    v = np.rint(m[1, 0] * xs + m[1, 1] * ys + m[1, 2]).astype(np.int64)
    on = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    return nearest_returns((h, w), v[on], u[on], radar[ys[on], xs[on]])


def affine(batch, labels, rects, rng, scale=(0.6, 1.5), shift=0.15, p=0.7):
    """Scale each chosen frame's content about a random centre; boxes follow, those left with under
    40% of their area or 3 pixels are dropped."""
    _, _, h, w = batch.shape
    for bi in np.nonzero(rng.random(len(batch)) < p)[0]:
        s = float(np.exp(rng.uniform(np.log(scale[0]), np.log(scale[1]))))
        tx, ty = rng.uniform(-shift, shift) * w, rng.uniform(-shift, shift) * h
        cx, cy = w / 2, h / 2
        m = np.array([[s, 0, (1 - s) * cx + tx], [0, s, (1 - s) * cy + ty]], np.float32)
        top, left, rh, rw = rects[bi]
        frame = batch[bi].transpose(1, 2, 0)
        valid = np.zeros((h, w), np.uint8)
        valid[top:top + rh, left:left + rw] = 1
        thermal = cv2.warpAffine(np.ascontiguousarray(frame[:, :, 1:]), m, (w, h), flags=cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_CONSTANT, borderValue=(PAD, PAD))
        radar = moved_returns(frame[:, :, 0], valid.astype(bool), m)
        inside = cv2.warpAffine(valid, m, (w, h), flags=cv2.INTER_NEAREST, borderValue=0).astype(bool)
        out = np.full((h, w, 3), PAD, np.uint8)
        out[:, :, 0] = radar
        out[:, :, 1:] = thermal
        out[~inside] = PAD
        batch[bi] = out.transpose(2, 0, 1)
        # The content's new rectangle bounds what a box may keep.
        lx, ly = left * s + m[0, 2], top * s + m[1, 2]
        hx, hy = (left + rw) * s + m[0, 2], (top + rh) * s + m[1, 2]
        t = labels[bi]
        if len(t):
            x1 = ((t[:, 2] - t[:, 4] / 2) * w) * s + m[0, 2]
            x2 = ((t[:, 2] + t[:, 4] / 2) * w) * s + m[0, 2]
            y1 = ((t[:, 3] - t[:, 5] / 2) * h) * s + m[1, 2]
            y2 = ((t[:, 3] + t[:, 5] / 2) * h) * s + m[1, 2]
            area = (x2 - x1) * (y2 - y1)
            x1, x2 = np.clip(x1, max(0, lx), min(w, hx)), np.clip(x2, max(0, lx), min(w, hx))
            y1, y2 = np.clip(y1, max(0, ly), min(h, hy)), np.clip(y2, max(0, ly), min(h, hy))
            keep = ((x2 - x1) * (y2 - y1) > 0.4 * area) & (x2 - x1 > 3) & (y2 - y1 > 3)
            labels[bi] = np.stack([t[:, 0], t[:, 1], (x1 + x2) / 2 / w, (y1 + y2) / 2 / h,
                                   (x2 - x1) / w, (y2 - y1) / h], 1)[keep].astype(np.float32)
        rects[bi] = (max(0, round(ly)), max(0, round(lx)), round(min(h, hy) - max(0, ly)), round(min(w, hx) - max(0, lx)))


def thermal_look(batch, rects, rng, p=0.8):
    """Gain, level, gamma, blur and noise on the thermal channels inside each chosen frame's content."""
    for bi in np.nonzero(rng.random(len(batch)) < p)[0]:
        top, left, rh, rw = rects[bi]
        if rh <= 0 or rw <= 0:
            continue
        g = batch[bi, 1, top:top + rh, left:left + rw].astype(np.float32) / 255.0
        g = g ** np.exp(rng.uniform(-0.4, 0.4))
        g = g * rng.uniform(0.7, 1.2) + rng.uniform(-0.1, 0.1)
        if rng.random() < 0.3:
            g = cv2.GaussianBlur(g, (0, 0), rng.uniform(0.5, 1.5))
        if rng.random() < 0.5:
            g = g + rng.normal(0, rng.uniform(0.005, 0.03), g.shape).astype(np.float32)
        g = np.clip(np.round(g * 255.0), 0, 255).astype(np.uint8)
        batch[bi, 1, top:top + rh, left:left + rw] = g
        batch[bi, 2, top:top + rh, left:left + rw] = g


def augment(batch, labels, rects, rng):
    """All of the above, in place on `batch` and the per-frame `labels` list; `rects` copied."""
    rects = rects.copy()
    flip(batch, labels, rects, rng)
    affine(batch, labels, rects, rng)
    thermal_look(batch, rects, rng)
    return rects
