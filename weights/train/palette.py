"""False-colour thermal pictures back to grey, as the engine does (src/pre/palette.rs): the palettes
of src/pre/palettes.json sampled at 256 positions, each colour quantised to 5 bits a channel and
mapped to the nearest sample's position; grey pictures and colour pictures no palette explains are
read as sRGB luma."""
import json
import os

import numpy as np

PALETTES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "src", "pre", "palettes.json")
# A picture whose channels differ by less than this on average is grey.
GREY_CHROMA = 10.0
# A colour picture whose G and B lie this close on average, and whose R is at most SPARSE_R on half
# its pixels or more, is a pseudo-RGB frame (R radar depth, G = B thermal).
PSEUDO_GB = 2.0
SPARSE_R = 8
# The largest mean distance (RGB units) from a picture's colours to a palette it is read in.
MAX_FIT = 25.0


def samples(colours):
    """The palette at 256 evenly spaced positions, linear between its control colours."""
    c = np.asarray(colours, np.float64)
    t = np.arange(256, dtype=np.float64) / 255.0 * (len(c) - 1)
    i = np.minimum(np.floor(t).astype(int), len(c) - 2)
    f = (t - i)[:, None]
    return c[i] * (1.0 - f) + c[i + 1] * f


def tables(colours):
    """(grey, distance) over the 32^3 quantised colours (index (r>>3)*1024 + (g>>3)*32 + (b>>3)),
    each quantum's centre 8q + 4 mapped to its nearest sample."""
    s = samples(colours)
    q = np.arange(32, dtype=np.float64) * 8 + 4
    centres = np.stack(np.meshgrid(q, q, q, indexing="ij"), -1).reshape(-1, 3)
    d2 = ((centres[:, None, :] - s[None, :, :]) ** 2).sum(2)
    grey = d2.argmin(1)
    return grey.astype(np.uint8), np.sqrt(d2[np.arange(len(grey)), grey])


_TABLES = {}


def palette_tables():
    if not _TABLES:
        for name, p in json.load(open(PALETTES))["palettes"].items():
            _TABLES[name] = tables(p["colours"])
    return _TABLES


def luma(rgb):
    grey = rgb.astype(np.float32) @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    return np.clip(np.round(grey), 0, 255).astype(np.uint8)


def mean_chroma(rgb):
    """The mean over a picture's pixels of how far apart their channels lie."""
    c = rgb.astype(np.int16)
    return np.abs(c.max(2) - c.min(2)).mean()


def detect(rgb):
    """The palette a picture (H, W, 3 uint8 RGB) is in: a name of palettes.json, or "grey"."""
    if mean_chroma(rgb) < GREY_CHROMA:
        return "grey"
    key = quantise(rgb)
    fits = {name: dist[key].mean() for name, (_, dist) in palette_tables().items()}
    best = min(fits, key=fits.get)
    return best if fits[best] <= MAX_FIT else "grey"


def quantise(rgb):
    r, g, b = (rgb[..., k].astype(np.int32) >> 3 for k in range(3))
    return r * 1024 + g * 32 + b


def pseudo_rgb(rgb):
    """Whether a picture is a pseudo-RGB frame (R radar depth, mostly empty; G = B thermal), as
    the engine's `palette.rs` decides: colour, G and B within 2 on average, R <= 8 on half the
    pixels or more."""
    c = rgb.astype(np.int16)
    return mean_chroma(rgb) >= GREY_CHROMA and np.abs(c[..., 1] - c[..., 2]).mean() < PSEUDO_GB and (c[..., 0] <= SPARSE_R).mean() >= 0.5


def to_grey(rgb, palette="auto"):
    """A thermal picture as 8-bit grey: through `palette` ("auto": the one `detect` finds; a
    pseudo-RGB frame: its thermal channel G)."""
    if palette == "auto" and pseudo_rgb(rgb):
        return rgb[..., 1].copy()
    if palette == "auto":
        palette = detect(rgb)
    if palette == "grey":
        return luma(rgb)
    return palette_tables()[palette][0][quantise(rgb)]
