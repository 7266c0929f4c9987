"""The training recipe sees frames as the engine does: weights/train/palette.py turns false-colour
pictures into the grey `utm` makes of them, and weights/train/frames.py pools the radar channel
as a `radar_resize: nearest_depth` checkpoint's letterbox does. Both are compared, value for value,
with the network input `utm detect --dump` writes. numpy only (the recipe's torch and OpenCV are
not needed); run as test_utm.py is.
"""

import json
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

from test_utm import cli

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "weights" / "train"))
import frames  # noqa: E402
import palette  # noqa: E402


def read_safetensors(path: Path) -> tuple[dict, dict]:
    """(tensors as float32 arrays, metadata) of a safetensors file with F32 tensors."""
    raw = path.read_bytes()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8:8 + n])
    meta = header.pop("__metadata__", {})
    out = {}
    for name, t in header.items():
        assert t["dtype"] == "F32", name
        a, b = t["data_offsets"]
        out[name] = np.frombuffer(raw[8 + n + a:8 + n + b], np.float32).reshape(t["shape"])
    return out, meta


def with_metadata(src: Path, dst: Path, extra: dict) -> None:
    """A copy of a safetensors checkpoint with metadata keys added."""
    raw = src.read_bytes()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8:8 + n])
    header.setdefault("__metadata__", {}).update(extra)
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 8)
    dst.write_bytes(struct.pack("<Q", len(text)) + text + raw[8 + n:])


def dumped_input(tmp_path: Path, *args: str) -> np.ndarray:
    dump = tmp_path / "dump.safetensors"
    subprocess.run([cli(), "detect", *args, "--device", "cpu", "--dump", str(dump)], check=True, capture_output=True)
    return read_safetensors(dump)[0]["input"][0]


def test_false_colour_pictures_turn_into_the_engines_grey(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    # Colours along the Spectra palette with a little noise, as a camera's JPEG leaves them.
    colours = palette.samples(json.loads(Path(palette.PALETTES).read_text())["palettes"]["spectra"]["colours"])
    idx = rng.integers(0, 256, (128, 256))
    picture = np.clip(np.round(colours[idx] + rng.normal(0, 6, (128, 256, 3))), 0, 255).astype(np.uint8)
    Image.fromarray(picture).save(tmp_path / "spectra.png")
    assert palette.detect(picture) == "spectra"
    x = dumped_input(tmp_path, "--thermal", str(tmp_path / "spectra.png"), "--size", "256")
    assert x.shape == (3, 128, 256)
    assert (x[0] == 0).all(), "no radar: the channel is empty"
    engine = np.round(x[1] * 255).astype(np.uint8)
    assert (engine == palette.to_grey(picture)).all()
    assert (engine == np.round(x[2] * 255)).all()
    # A grey picture is read as stored by both.
    grey = rng.integers(0, 256, (64, 96, 3), dtype=np.uint8)
    grey[:, :, 1] = grey[:, :, 2] = grey[:, :, 0]
    assert palette.detect(grey) == "grey" and (palette.to_grey(grey) == grey[:, :, 0]).all()


def test_radar_points_pool_as_the_engine_pools_them(tmp_path: Path) -> None:
    weights = ROOT / "weights" / "utm-ugf.safetensors"
    pooled = tmp_path / "pooled.safetensors"
    with_metadata(weights, pooled, {"radar_resize": "nearest_depth"})
    rng = np.random.default_rng(9)
    frame = np.zeros((512, 640, 3), np.uint8)
    frame[:, :, 1] = frame[:, :, 2] = rng.integers(0, 256, (512, 640))
    ys, xs = rng.integers(0, 512, 3000), rng.integers(0, 640, 3000)
    frame[ys, xs, 0] = rng.integers(1, 256, 3000)
    Image.fromarray(frame).save(tmp_path / "frame.png")
    for size in (320, 416, 640):
        x = dumped_input(tmp_path, "--weights", str(pooled), "--image", str(tmp_path / "frame.png"), "--size", str(size))
        _, (nw, nh), (pw, ph) = frames.letterbox_size(640, 512, size)
        top, left = round((ph - nh) / 2 - 0.1), round((pw - nw) / 2 - 0.1)
        engine = np.round(x[0, top:top + nh, left:left + nw] * 255).astype(np.uint8)
        ours = frames.pool_radar(frame[:, :, 0], nw, nh) if (nw, nh) != (640, 512) else frame[:, :, 0]
        assert (engine == ours).all(), size
        assert np.count_nonzero(ours) > 0.8 * min(3000, nw * nh // 4), "points survive as points"
