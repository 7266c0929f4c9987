"""The training recipe's data handling and a tiny mixed run, on the CPU.

    UTM_CLI=target/debug/utm python -m pytest weights/train/test_train.py

Needs the recipe's requirements (requirements.txt: torch, numpy, safetensors, opencv) and a built
`utm` (UTM_CLI, else target/debug/utm); skipped where torch is absent. CI does not install torch
(several GB), so run this by hand after changing the recipe.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

np = pytest.importorskip("numpy")
torch = pytest.importorskip("torch")
cv2 = pytest.importorskip("cv2")

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import train  # noqa: E402

ROOT = HERE.parents[1]


def cli() -> str:
    exe = os.environ.get("UTM_CLI") or str(ROOT / "target" / "debug" / "utm")
    if not Path(exe).exists():
        pytest.skip("no utm binary: build it or set UTM_CLI")
    return exe


def real_folder(path: Path) -> Path:
    """Two colour 'thermal' frames in YOLO layout with a dog and a person each."""
    (path / "images").mkdir(parents=True)
    (path / "labels").mkdir()
    (path / "data.yaml").write_text("nc: 2\nnames: ['dog', 'person']\n")
    for i in range(2):
        im = np.zeros((120, 200, 3), np.uint8)
        im[20:100, 40 + 60 * i:70 + 60 * i] = (40, 200, 250)
        cv2.imwrite(str(path / "images" / f"f{i}.jpg"), im)
        (path / "labels" / f"f{i}.txt").write_text("0 0.8 0.8 0.1 0.1\n1 0.4 0.5 0.15 0.66\n")
    return path


def test_real_frames_enter_as_grey_with_an_empty_radar_and_only_people(tmp_path: Path) -> None:
    folder = real_folder(tmp_path / "real")
    images, labels, names, rects = train.load_dataset(str(folder), 160, cache_dir=str(tmp_path))
    assert images.shape == (2, 3, 96, 160) and names == ["f0", "f1"]
    top, left, h, w = rects[0]
    inside = images[:, :, top:top + h, left:left + w]
    assert (inside[:, 0] == 0).all(), "the radar channel is empty"
    assert (inside[:, 1] == inside[:, 2]).all() and inside[:, 1].max() > 100, "thermal in G and B"
    assert len(labels) == 2 and (labels[:, 1] == 0).all(), "the person boxes only, as class 0"


def test_frames_of_two_shapes_share_a_batch_and_ugf_weighs_each_over_its_own_area() -> None:
    """UGF's softmax over positions, run over a frame's area in a padded canvas, is the softmax
    over the frame alone (what the engine computes); padding without the mask would change it."""
    from model import softmax_hw
    wide = (np.full((5, 3, 96, 160), 7, np.uint8), np.array([[j, 0, 0.5, 0.5, 0.1, 0.2] for j in range(5)], np.float32), np.zeros((5, 4), np.int32))
    square = (np.full((3, 3, 160, 160), 9, np.uint8), np.array([[j, 0, 0.5, 0.5, 0.1, 0.2] for j in range(3)], np.float32), np.zeros((3, 4), np.int32))
    data = train.Datasets.__new__(train.Datasets)
    data.arrange([wide, square], [0.5, 0.5], seed=0)
    assert data.shape == (160, 160)
    seen = []
    images, labels, rects, area = data.batch([(0, 1), (1, 2), (0, 4)], lambda im, lab, rc: seen.append(im.shape) or rc)
    assert sorted(seen) == [(1, 3, 160, 160), (2, 3, 96, 160)], "each shape prepared apart, before padding"
    assert images.shape == (3, 3, 160, 160) and (images[0, :, 32:128] == 7).all() and (images[0, :, :32] == 114).all()
    assert area.tolist() == [[32, 0, 96, 160], [0, 0, 160, 160], [32, 0, 96, 160]] and rects[0].tolist() == [32, 0, 0, 0]
    assert np.isclose(labels[0][0, 3] * 160, 0.5 * 96 + 32) and np.isclose(labels[0][0, 5] * 160, 0.2 * 96)
    assert np.allclose(data.label_sizes(), [[16, 19.2]] * 5 + [[16, 32]] * 3)
    valid = train.valid_positions(area, data.shape)
    assert valid.shape == (3, 1, 20, 20) and valid[0, 0, 4:16].all() and not valid[0, 0, :4].any() and valid[1].all()
    v = torch.randn(3, 4, 20, 20)
    masked = softmax_hw(v, torch.from_numpy(valid))
    alone = softmax_hw(v[:1, :, 4:16])
    assert torch.allclose(masked[:1, :, 4:16], alone, atol=1e-6) and (masked[0, :, :4] == 0).all()
    assert not torch.allclose(softmax_hw(v)[:1, :, 4:16], alone, atol=1e-3), "the plain softmax differs on a padded frame"


def test_radar_dropout_empties_only_the_frame_content() -> None:
    batch = np.full((4, 3, 8, 8), 200, np.uint8)
    rects = np.array([[2, 1, 4, 6]] * 4)
    train.drop_radar(batch, rects, 1.0, np.random.default_rng(0))
    assert (batch[:, 0, 2:6, 1:7] == 0).all() and (batch[:, 0, 0] == 200).all() and (batch[:, 1:] == 200).all()


def test_data_specs_take_a_weight_after_the_last_colon() -> None:
    assert train.parse_data("data/train:0.8") == ("data/train", 0.8)
    assert train.parse_data("data/train") == ("data/train", 1.0)
    assert train.parse_data("C:/frames") == ("C:/frames", 1.0)


def test_a_mixed_run_exports_a_checkpoint_utm_reads_and_init_checks_the_model(tmp_path: Path) -> None:
    sim = tmp_path / "sim"
    subprocess.run([cli(), "simulate", "--out", str(sim), "--count", "8", "--seed", "3"], check=True, capture_output=True)
    real = real_folder(tmp_path / "real")
    run, out = tmp_path / "run", tmp_path / "run.safetensors"
    args = [sys.executable, str(HERE / "train.py"), "--data", f"{sim}:0.5", "--data", f"{real}:0.5", "--model", "ugf",
            "--epochs", "1", "--batch", "4", "--imgsz", "160", "--radar-dropout", "0.5"]
    subprocess.run(args + ["--out", str(run)], check=True, capture_output=True)
    subprocess.run([sys.executable, str(HERE / "train.py"), "--out", str(run), "--export", str(out)], check=True, capture_output=True)
    info = subprocess.run([cli(), "info", "--weights", str(out)], check=True, capture_output=True, text=True)
    assert "trained at letterbox size 160" in info.stdout
    tuned = subprocess.run(args + ["--out", str(tmp_path / "tuned"), "--init", str(out)], capture_output=True, text=True)
    assert tuned.returncode == 0 and "initialised from" in tuned.stdout
    wrong = subprocess.run(args[:-6] + ["--model", "tod", "--out", str(tmp_path / "wrong"), "--init", str(out)], capture_output=True, text=True)
    assert wrong.returncode != 0 and "is a ugf checkpoint, not tod" in wrong.stderr
