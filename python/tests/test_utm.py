"""The Python package against the CLI on the shipped example frame, and its errors.

Run after installing the built wheel (see .ci/run): `UTM_CLI=target/debug/utm pytest python/tests`.
UTM_CLI names the `utm` binary to compare with; without it the tests look in target/.
"""

import ast
import inspect
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import utm

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "weights" / "example"
IMAGE = EXAMPLE / "images" / "example.png"


def cli() -> str:
    if os.environ.get("UTM_CLI"):
        return os.environ["UTM_CLI"]
    for profile in ("debug", "release"):
        exe = ROOT / "target" / profile / "utm"
        if exe.exists():
            return str(exe)
    pytest.fail("no utm binary: build it (cargo build) or set UTM_CLI")


def cli_detections(*args: str) -> list:
    out = subprocess.run([cli(), "detect", *args, "--device", "cpu", "--json"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def assert_same(found: "utm.Detections", expected: list) -> None:
    assert len(expected) > 0, "the example frame has people"
    assert len(found) == len(expected)
    for d, e in zip(found, expected):
        assert d.class_id == e["class"] and d.name == e["name"]
        assert abs(d.score - e["score"]) < 1e-5
        for k in ("x1", "y1", "x2", "y2"):
            assert abs(getattr(d, k) - e[k]) < 1e-3, (k, getattr(d, k), e[k])


@pytest.fixture(scope="module")
def det() -> "utm.Detector":
    return utm.Detector(device="cpu")


def test_shipped_detector_describes_itself(det):
    assert det.is_utm and det.names == ["person"] and det.default_size == 320
    assert "CPU" in det.backend
    assert utm.__version__.count(".") == 2


def test_devices_and_threads_agree(det):
    expected = cli_detections("--image", str(IMAGE))
    one = utm.Detector(device="cpu", threads=1)
    assert one.backend == "CPU (1 thread)"
    assert_same(one.detect(IMAGE), expected)
    reference = utm.Detector(device="reference")
    assert "reference" in reference.backend
    assert_same(reference.detect(IMAGE), expected)
    with pytest.raises(ValueError, match="threads"):
        utm.Detector(device="cpu", threads=0)


def test_picture_path_and_array_match_the_cli(det):
    expected = cli_detections("--image", str(IMAGE))
    assert_same(det.detect(IMAGE), expected)
    assert_same(det.detect(str(IMAGE)), expected)
    pixels = np.asarray(Image.open(IMAGE).convert("RGB"))
    assert pixels.shape == (512, 640, 3) and pixels.dtype == np.uint8
    assert_same(det.detect(pixels), expected)
    # A view that is not contiguous in memory gives the same picture.
    assert_same(det.detect(np.ascontiguousarray(pixels[:, ::-1])[:, ::-1]), expected)


def test_sensor_arrays_match_the_cli(det):
    radar = EXAMPLE / "radar" / "example.csv"
    calib = EXAMPLE / "calib.json"
    points = np.loadtxt(radar, delimiter=",", skiprows=1, dtype=np.float32)
    for folder in ("thermal", "thermal8"):
        path = EXAMPLE / folder / "example.png"
        frame = np.asarray(Image.open(path))
        expected = cli_detections("--thermal", str(path), "--radar", str(radar), "--calib", str(calib))
        assert_same(det.detect_sensors(frame.astype(np.uint16 if folder == "thermal" else np.uint8), points, calib), expected)
        assert_same(det.detect_sensors(frame, points.astype(np.float64), json.loads(calib.read_text())), expected)
    # No radar: the same frame still runs, with an empty radar channel.
    assert isinstance(det.detect_sensors(frame, None, calib).detections, list)


def test_a_thermal_only_checkpoint_warns_that_it_does_not_read_radar_points(det, recwarn):
    radar = EXAMPLE / "radar" / "example.csv"
    calib = EXAMPLE / "calib.json"
    points = np.loadtxt(radar, delimiter=",", skiprows=1, dtype=np.float32)
    frame = np.asarray(Image.open(EXAMPLE / "thermal8" / "example.png"))
    det.detect_sensors(frame, points, calib)
    assert not recwarn.list, "a UTM checkpoint fuses the points"
    tod = utm.Detector(ROOT / "weights" / "tod.safetensors", device="cpu")
    assert not tod.is_utm
    alone = tod.detect_sensors(frame, None, calib)
    assert not recwarn.list, "no points, nothing to warn about"
    tod.detect_sensors(frame, np.zeros((0, 3), np.float32), calib)
    assert not recwarn.list, "an empty cloud is no radar either"
    with pytest.warns(UserWarning, match="thermal channel only and ignores the radar points"):
        fused = tod.detect_sensors(frame, points, calib)
    # It says so because it is true: the points change nothing.
    assert [(d.x1, d.y1, d.x2, d.y2, d.score) for d in fused] == [(d.x1, d.y1, d.x2, d.y2, d.score) for d in alone]


def test_a_calibration_on_another_depth_scale_than_the_checkpoint_warns(det, recwarn):
    calib = json.loads((EXAMPLE / "calib.json").read_text())
    points = np.loadtxt(EXAMPLE / "radar" / "example.csv", delimiter=",", skiprows=1, dtype=np.float32)
    frame = np.asarray(Image.open(EXAMPLE / "thermal8" / "example.png"))
    assert det.max_range == calib["max_range"] == 12.0
    det.detect_sensors(frame, points, calib)
    assert not recwarn.list, "the shipped checkpoint's own scale"
    with pytest.warns(UserWarning, match="trained with max_range 12 m and the calibration says 50 m"):
        det.detect_sensors(frame, points, calib | {"max_range": 50.0})


def test_thermal_alone_matches_the_cli_in_grey_and_in_false_colour(det, tmp_path):
    path = EXAMPLE / "thermal8" / "example.png"
    grey = np.asarray(Image.open(path))
    assert_same(det.detect_thermal(grey), cli_detections("--thermal", str(path)))
    # The frame as a Seek camera would save it, in the Spectra palette: read back through it.
    sys.path.insert(0, str(ROOT / "weights" / "train"))
    import palette  # the training recipe's palette tables (numpy only)

    spectra = json.loads(Path(palette.PALETTES).read_text())["palettes"]["spectra"]["colours"]
    colour = np.round(palette.samples(spectra)).astype(np.uint8)[grey]
    Image.fromarray(colour).save(tmp_path / "spectra.png")
    expected = cli_detections("--thermal", str(tmp_path / "spectra.png"))
    assert_same(det.detect_thermal(colour), expected)
    assert_same(det.detect_thermal(tmp_path / "spectra.png", palette="spectra"), expected)
    with pytest.raises(utm.UtmError, match="spectra"):
        det.detect_thermal(grey, palette="rainbow")


def test_mc_dropout_gives_uncertainty_maps(det):
    plain = det.detect(IMAGE)
    assert plain.thermal_variance.shape == (64, 32, 40) and not plain.thermal_variance.any()
    mc = det.detect(IMAGE, mc=True, samples=3, seed=7)
    assert mc.thermal_variance.dtype == np.float32 and mc.thermal_variance.max() > 0
    assert mc.radar_variance.shape == mc.fused.shape == (64, 32, 40)
    again = det.detect(IMAGE, mc=True, samples=3, seed=7)
    assert np.array_equal(mc.thermal_variance, again.thermal_variance), "seeded passes repeat"


def test_bad_checkpoint_raises_a_clear_error(tmp_path):
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00not json")
    with pytest.raises(utm.UtmError, match="safetensors"):
        utm.Detector(junk, device="cpu")
    with pytest.raises(utm.UtmError, match="missing.safetensors"):
        utm.Detector(tmp_path / "missing.safetensors", device="cpu")
    with pytest.raises(utm.UtmError, match="tpu"):
        utm.Detector(device="tpu")


def test_pt_training_checkpoints_load_as_their_import(tmp_path):
    pt = ROOT.parent / "shared" / "fixtures" / "reference" / "yolov5n.pt"
    if not pt.exists():
        pytest.skip("fixture reference/yolov5n.pt is absent")
    imported = tmp_path / "yolov5n.safetensors"
    subprocess.run([cli(), "import", str(pt), "-o", str(imported)], check=True, capture_output=True)
    bus = ROOT.parent / "shared" / "fixtures" / "bus.jpg"
    found = utm.Detector(pt, device="cpu").detect(bus)
    again = utm.Detector(imported, device="cpu").detect(bus)
    assert len(found) > 0 and len(found) == len(again)
    for a, b in zip(found, again):
        assert (a.class_id, a.score, a.x1, a.y2) == (b.class_id, b.score, b.x1, b.y2)
    cut = tmp_path / "cut.pt"
    cut.write_bytes(pt.read_bytes()[:1000])
    with pytest.raises(utm.UtmError, match="truncated"):
        utm.Detector(cut, device="cpu")


def test_bad_inputs_raise(det, tmp_path):
    with pytest.raises(TypeError, match="uint8"):
        det.detect(np.zeros((8, 8, 3), np.float32))
    with pytest.raises(ValueError, match="H, W, 3"):
        det.detect(np.zeros((8, 8, 4), np.uint8))
    with pytest.raises(utm.UtmError, match="nothing.png"):
        det.detect(tmp_path / "nothing.png")
    with pytest.raises(utm.UtmError, match="conf"):
        det.detect(IMAGE, conf=2.0)
    with pytest.raises(ValueError, match="mc=True"):
        det.detect(IMAGE, samples=3)
    with pytest.raises(utm.UtmError, match="640x512"):
        det.detect_sensors(np.zeros((256, 320), np.uint8), None, EXAMPLE / "calib.json")
    with pytest.raises(ValueError, match="N, 3"):
        det.detect_sensors(np.zeros((512, 640), np.uint8), np.zeros((5, 2), np.float32), EXAMPLE / "calib.json")
    with pytest.raises(utm.UtmError, match="calib"):
        det.detect_sensors(np.zeros((512, 640), np.uint8), None, {"K": 1})


def stub_defaults(method: str) -> dict:
    tree = ast.parse((Path(utm.__file__).parent / "_utm.pyi").read_text())
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "Detector")
    fn = next(n for n in cls.body if isinstance(n, ast.FunctionDef) and n.name == method)
    return {a.arg: ast.literal_eval(d) for a, d in zip(fn.args.kwonlyargs, fn.args.kw_defaults)}


def test_defaults_agree_with_the_stubs_and_the_cli():
    help_text = subprocess.run([cli(), "detect", "--help"], check=True, capture_output=True, text=True).stdout
    for method in ("detect", "detect_sensors", "detect_thermal"):
        runtime = {k: p.default for k, p in inspect.signature(getattr(utm.Detector, method)).parameters.items() if p.kind == p.KEYWORD_ONLY}
        assert runtime == stub_defaults(method), method
        for flag, key in (("--conf", "conf"), ("--iou", "iou"), ("--max-det", "max_det"), ("--seed", "seed"), ("--precision", "precision")):
            line = next(l for l in help_text.splitlines() if l.strip().startswith(flag + " "))
            block = help_text[help_text.index(line):]
            shown = block[block.index("[default: ") + 10 : block.index("]", block.index("[default: "))]
            assert str(runtime[key]) == shown, (flag, runtime[key], shown)
