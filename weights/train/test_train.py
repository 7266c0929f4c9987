"""The training recipe's data handling and a tiny mixed run, on the CPU.

    UTM_CLI=target/debug/utm python -m pytest weights/train/test_train.py

Needs the recipe's requirements (requirements.txt: torch, numpy, safetensors, opencv) and a built
`utm` (UTM_CLI, else target/debug/utm); skipped where torch is absent. CI does not install torch
(several GB), so run this by hand after changing the recipe.
"""

import json
import math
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
import batches  # noqa: E402
import datasets  # noqa: E402
import export  # noqa: E402
import found_by_distance  # noqa: E402
import widen_radar  # noqa: E402
import nets  # noqa: E402
import people_radar  # noqa: E402
import radar_spread  # noqa: E402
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
    images, labels, names, rects = datasets.load_dataset(str(folder), 160, cache_dir=str(tmp_path))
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
    data = datasets.Datasets.__new__(datasets.Datasets)
    data.arrange([wide, square], [0.5, 0.5], seed=0)
    assert data.shape == (160, 160)
    seen = []
    images, labels, rects, area, empty = data.batch([(0, 1), (1, 2), (0, 4)],
                                                    lambda im, lab, rc: seen.append(im.shape) or (rc, im[:, 0, 0, 0] == 9))
    assert sorted(seen) == [(1, 3, 160, 160), (2, 3, 96, 160)], "each shape prepared apart, before padding"
    assert images.shape == (3, 3, 160, 160) and (images[0, :, 32:128] == 7).all() and (images[0, :, :32] == 114).all()
    assert empty.tolist() == [False, True, False], "what prepare says of each frame, in batch order"
    assert area.tolist() == [[32, 0, 96, 160], [0, 0, 160, 160], [32, 0, 96, 160]] and rects[0].tolist() == [32, 0, 0, 0]
    assert np.isclose(labels[0][0, 3] * 160, 0.5 * 96 + 32) and np.isclose(labels[0][0, 5] * 160, 0.2 * 96)
    assert np.allclose(data.label_sizes(), [[16, 19.2]] * 5 + [[16, 32]] * 3)
    valid = datasets.valid_positions(area, data.shape)
    assert valid.shape == (3, 1, 20, 20) and valid[0, 0, 4:16].all() and not valid[0, 0, :4].any() and valid[1].all()
    v = torch.randn(3, 4, 20, 20)
    masked = softmax_hw(v, torch.from_numpy(valid))
    alone = softmax_hw(v[:1, :, 4:16])
    assert torch.allclose(masked[:1, :, 4:16], alone, atol=1e-6) and (masked[0, :, :4] == 0).all()
    assert not torch.allclose(softmax_hw(v)[:1, :, 4:16], alone, atol=1e-3), "the plain softmax differs on a padded frame"


def test_a_multi_scale_step_letterboxes_each_frame_down_and_its_people_move_with_it() -> None:
    """`--multi-scale LO`: a step's size is a multiple of 32 from LO * imgsz to imgsz, fixed by the
    seed and the step; at that size each frame's content is letterboxed down (aspect kept, radar
    by nearest depth) and centred, its labels still on its people, and UGF's gain scales as the
    engine scales F."""
    import scales
    assert {scales.step_size(0, s, 1.0, 320) for s in range(50)} == {320}
    drawn = [scales.step_size(0, s, 0.5, 320) for s in range(200)]
    assert set(drawn) == set(range(160, 321, 32)) and drawn == [scales.step_size(0, s, 0.5, 320) for s in range(200)]
    wide = np.full((1, 3, 96, 160), 20, np.uint8)
    wide[0, 1:, 40:56, 60:76] = 200  # a warm person, 16 px square, centred at (68, 48)
    wide[0, 0] = 0
    wide[0, 0, 10, 10], wide[0, 0, 11, 11] = 50, 30  # two radar returns a pixel apart
    person = np.array([[0, 0, 68 / 160, 48 / 96, 16 / 160, 16 / 96]], np.float32)
    square = (np.full((1, 3, 160, 160), 9, np.uint8), np.zeros((0, 6), np.float32), np.array([[0, 0, 160, 160]], np.int32))
    data = datasets.Datasets.__new__(datasets.Datasets)
    data.arrange([(wide, person, np.array([[0, 0, 96, 160]], np.int32)), square], [0.5, 0.5], seed=0)
    batch = data.batch([(0, 0), (1, 0)], lambda im, lab, rc: (rc, np.zeros(len(im), bool)))[:4]
    assert scales.rescale(*batch, 160)[0] is batch[0], "the loaded size is left as it is"
    images, labels, rects, area = scales.rescale(*batch, 96)
    assert images.shape == (2, 3, 96, 96)
    assert area.tolist() == [[16, 0, 64, 96], [0, 0, 96, 96]] and rects.tolist() == [[19, 0, 58, 96], [0, 0, 96, 96]]
    cx, cy, bw, bh = labels[0][0, 2:] * 96
    ky = 58 / 96  # the content's 96 rows became 58
    assert np.isclose(cx, 68 * 0.6) and np.isclose(cy, 19 + 48 * ky) and np.isclose(bw, 16 * 0.6) and np.isclose(bh, 16 * ky)
    assert images[0, 1, round(cy), round(cx)] == 200 and images[0, 1, round(cy + bh), round(cx)] == 20, "the box is on the person"
    assert (images[0, :, :19] == 114).all() and (images[0, :, 77:] == 114).all(), "padding outside the content"
    radar = images[0, 0, 19:77]
    assert set(np.unique(radar)) == {0, 30}, "the two returns fall on one pixel; the nearer depth wins, nothing is blended"
    assert (images[1] == 9).all() and len(labels[1]) == 0
    valid = datasets.valid_positions(area, images.shape[2:])
    assert valid.shape == (2, 1, 12, 12) and valid[0, 0, 2:10].all() and not valid[0, 0, :2].any() and valid[1].all()
    assert np.isclose(scales.gain_at(1600.0, (256, 320), 160), 400.0) and scales.gain_at(1600.0, (256, 320), 320) == 1600.0


def test_a_ugf_fine_tuned_at_another_size_starts_with_the_gain_the_engine_gives_it_there() -> None:
    """From a checkpoint that folded gain 1600 at 320, training at 320 unfolds 1600; at 640 it
    trains with 6400, the engine's F at 640 ((640 / 320)^2 times), not with 1600."""
    for imgsz, want in ((320, 1600.0), (640, 6400.0)):
        model = nets.make_model("ugf", None)
        nets.set_fused_gain(model, imgsz, {"fused_gain": 1600.0, "imgsz": 320})
        assert model.fused_gain == want


def test_a_multi_scale_run_measures_its_batchnorm_over_its_sizes() -> None:
    """`recalibrate` of a `--multi-scale` run feeds batches at the sizes training drew, each with
    UGF's gain at that size, and leaves the gain as it was."""
    rng = np.random.default_rng(2)
    frames = (rng.integers(0, 255, (8, 3, 64, 96), dtype=np.uint8), np.zeros((0, 6), np.float32), np.tile(np.array([[0, 0, 64, 96]], np.int32), (8, 1)))
    data = datasets.Datasets.__new__(datasets.Datasets)
    data.arrange([frames], [1.0], seed=0)
    model = nets.make_model("ugf", None)
    model.fused_gain = 96.0
    seen = []
    model.model[0].register_forward_hook(lambda m, i, o: seen.append((tuple(i[0].shape[2:]), model.fused_gain)))
    a = {"batch": 4, "seed": 0, "radar_dropout": 0.0, "augment": False, "model": "ugf", "multi_scale": 0.5}
    export.recalibrate(model, data, a, 12)
    assert set(seen) == {((64, 96), 96.0), ((64, 64), 96.0 * (64 / 96) ** 2)} and model.fused_gain == 96.0
    seen.clear()
    export.recalibrate(model, data, a | {"multi_scale": None}, 3)
    assert set(seen) == {((64, 96), 96.0)}, "a run without it is measured at its one size"


def test_export_measures_batchnorm_on_the_network_with_dropout_off() -> None:
    """`recalibrate` leaves every BatchNorm with the mean and unbiased variance of its input over
    the batches, measured with MC dropout off; with dropout on they would differ."""
    import argparse
    import copy
    rng = np.random.default_rng(1)
    frames = (rng.integers(0, 255, (8, 3, 64, 96), dtype=np.uint8), np.zeros((0, 6), np.float32), np.zeros((8, 4), np.int32))
    data = datasets.Datasets.__new__(datasets.Datasets)
    data.arrange([frames], [1.0], seed=0)
    a = {"batch": 4, "seed": 0, "radar_dropout": 0.5, "augment": False, "model": "ugf"}
    torch.manual_seed(0)
    model = nets.make_model("ugf", None)
    clean, noisy = copy.deepcopy(model), copy.deepcopy(model)
    export.recalibrate(model, data, a, 2)
    assert not model.training and not model.mc_on()

    def measured(net, mc):
        net.set_mc(mc)
        net.train()
        seen = {}
        norms = {m: name for name, m in net.named_modules() if isinstance(m, torch.nn.BatchNorm2d)}
        hooks = [m.register_forward_hook(lambda m, i, o: seen.setdefault(norms[m], []).append(
            (i[0].mean((0, 2, 3)), i[0].transpose(0, 1).flatten(1).var(1)))) for m in norms]
        with torch.no_grad():
            for step in range(2):
                batch, _, _, _, _ = data.batch(data.picks(step, 0, step, 4), batches.preparer(argparse.Namespace(**a), step))
                net(nets.model_input("ugf", batch))
        for h in hooks:
            h.remove()
        return {n: [torch.stack(v).mean(0) for v in zip(*stats)] for n, stats in seen.items()}

    got = {name: (m.running_mean, m.running_var) for name, m in model.named_modules() if isinstance(m, torch.nn.BatchNorm2d)}
    want, dropped = measured(clean, False), measured(noisy, True)
    assert got.keys() == want.keys() and len(got) > 50
    for name, (mean, var) in got.items():
        assert torch.allclose(mean, want[name][0], rtol=1e-4, atol=1e-5), name
        assert torch.allclose(var, want[name][1], rtol=1e-4, atol=1e-5), name
    assert any(not torch.allclose(got[n][1], dropped[n][1], rtol=1e-2) for n in got if ".4." in n), "dropout on measures otherwise"


def test_ugf_trains_with_a_gain_on_its_fused_feature_that_the_export_folds_into_the_weights() -> None:
    """A UGF computes the same with F times a gain once the weights reading F are divided by it
    (`scale_fused_readers`, the export's fold) or, for a network trained without one, once the gain
    is adopted (`adopt_fused_gain`); the readers are layer 5's conv and the first convs of layer 17."""
    import copy
    from model import adopt_fused_gain, fused_readers, scale_fused_readers
    torch.manual_seed(0)
    plain = nets.make_model("ugf", None)
    plain.set_mc(False)
    with torch.no_grad():  # running statistics that are not the defaults, as a trained network has
        for m in plain.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.1, 0.1)
                m.running_var.uniform_(1e-6, 1e-5 if m is plain.model[5].bn else 2.0)
    plain.eval()
    readers = fused_readers(plain)
    expected = [(plain.model[5], slice(None)), (plain.model[17].cv1, slice(64, 128)), (plain.model[17].cv2, slice(64, 128))]
    assert len(readers) == 3 and all(c is e and p == q for (c, p), (e, q) in zip(readers, expected))
    x = torch.rand(2, 3, 64, 96)

    def run(net):
        """The detection maps and the outputs of layers 5 and 17, the readers' layers."""
        seen = []
        hooks = [net.model[i].register_forward_hook(lambda m, i, o: seen.append(o.flatten())) for i in (5, 17)]
        with torch.no_grad():
            out = torch.cat([t.flatten() for t in net(x)] + seen)
        for h in hooks:
            h.remove()
        return out

    want = run(plain)
    adopted = copy.deepcopy(plain)
    adopt_fused_gain(adopted, 1600.0)
    assert torch.allclose(run(adopted), want, rtol=1e-4, atol=1e-4)
    folded = copy.deepcopy(adopted)
    scale_fused_readers(folded, folded.fused_gain)
    folded.fused_gain = 1.0
    assert torch.allclose(run(folded), want, rtol=1e-4, atol=1e-4)
    unfolded = copy.deepcopy(adopted)
    unfolded.fused_gain = 1.0
    assert (run(unfolded) - want).abs().max() > 1e-2, "the gain matters"


def tod_with_statistics(seed: int):
    """A fresh TOD (seeded) whose BatchNorm running statistics are not the defaults, as a trained one's."""
    torch.manual_seed(seed)
    tod = nets.make_model("tod", None)
    with torch.no_grad():
        for m in tod.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.1, 0.1)
                m.running_var.uniform_(0.5, 2.0)
    return tod


@pytest.mark.parametrize("kind", ["ugf", "va"])
def test_a_utm_started_from_a_tod_computes_what_the_tod_computes_until_the_radar_learns(kind: str) -> None:
    """`start_from_thermal`: the main branch and head take the TOD weights, the radar branch the
    given ones with its output zeroed, UGF's readers scaled for its gain; with dropout off the
    detections equal the TOD's on any radar input, and one training step makes the radar count."""
    tod = tod_with_statistics(0).eval()
    donor = nets.make_model(kind, None)
    with torch.no_grad():  # a trained radar branch: its BatchNorm shifts are not zero
        for m in donor.aux_encoder.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.bias.uniform_(-0.5, 0.5)
    radar = {k: v for k, v in donor.state_dict().items() if k.startswith("aux_encoder.")}
    utm = nets.make_model(kind, None)
    nets.start_from_thermal(utm, tod.state_dict(), radar, (64, 96), 160)
    assert torch.equal(utm.aux_encoder[1].conv.weight, donor.aux_encoder[1].conv.weight)
    assert utm.fused_gain == (1.0 if kind == "va" else 400.0)
    utm.set_mc(False)
    utm.eval()
    x = torch.rand(2, 3, 64, 96)
    with torch.no_grad():
        want = torch.cat([t.flatten() for t in tod(x[:, nets.TOD_INPUT])])
        got = torch.cat([t.flatten() for t in utm(x)])
        other_radar = torch.cat([t.flatten() for t in utm(torch.cat([torch.rand(2, 1, 64, 96), x[:, 1:]], 1))])
    assert torch.allclose(got, want, rtol=1e-4, atol=1e-5) and torch.allclose(other_radar, want, rtol=1e-4, atol=1e-5)
    utm.train()
    sum(t.square().sum() for t in utm(x)).backward()
    assert utm.aux_encoder[4].cv3.bn.weight.grad.abs().max() > 0, "the radar's part grows from zero"
    wrong = nets.make_model(kind, None)
    with pytest.raises(SystemExit, match="does not fit"):
        nets.start_from_thermal(wrong, {"model.0.conv.weight": torch.zeros(1), "extra": torch.zeros(1)}, None, (64, 96), 160)


def test_a_ugf_started_from_a_tod_reads_a_smaller_frame_of_a_larger_canvas_scaled() -> None:
    """`start_misreads`: on a 320x256 frame of a 320x320 canvas the started UGF is the TOD with its
    layer-4 feature times 1600/1280, and exactly the TOD on a frame that fills the canvas."""
    assert nets.start_misreads([(256, 320), (320, 320)], (320, 320)) == {(256, 320): 1.25}
    assert nets.start_misreads([(256, 320)], (256, 320)) == {}
    torch.manual_seed(2)
    tod = nets.make_model("tod", None).eval()
    utm = nets.make_model("ugf", None)
    nets.start_from_thermal(utm, tod.state_dict(), None, (64, 64), 160)
    utm.set_mc(False)
    utm.eval()
    x = torch.rand(1, 3, 32, 64)
    from model import run_layers
    with torch.no_grad():
        got = torch.cat([t.flatten() for t in utm(x)])
        f4 = run_layers(tod.model[:5], tod.froms[:5], x[:, nets.TOD_INPUT])
        k = nets.start_misreads([(32, 64)], (64, 64))[(32, 64)]
        want = torch.cat([t.flatten() for t in run_layers(tod.model, tod.froms, f4 * k, start=5, outputs={4: f4 * k})])
    assert k == 2.0 and torch.allclose(got, want, rtol=1e-4, atol=1e-5)


def test_a_frozen_thermal_path_stays_the_tods_while_the_radar_branch_learns() -> None:
    """`freeze_thermal`: training steps change the radar branch and nothing of the main branch and
    head, weights and BatchNorm statistics alike, and the EMA of the held part is the part itself."""
    torch.manual_seed(1)
    tod = nets.make_model("tod", None)
    utm = nets.make_model("ugf", None)
    nets.start_from_thermal(utm, tod.state_dict(), None, (64, 96), 160)
    nets.freeze_thermal(utm)
    utm.set_mc(False)
    before = {k: v.clone() for k, v in utm.state_dict().items()}
    ema = train.EMA(utm)
    opt = torch.optim.AdamW([p for p in utm.parameters() if p.requires_grad], lr=0.01)
    utm.train()
    nets.hold_frozen(utm, True)
    for _ in range(3):
        opt.zero_grad()
        sum(t.square().sum() for t in utm(torch.rand(2, 3, 64, 96))).backward()
        opt.step()
        ema.update(utm)
    after, averaged = utm.state_dict(), ema.ema.state_dict()
    thermal = [k for k in before if not k.startswith("aux_encoder.")]
    assert all(torch.equal(before[k], after[k]) and torch.equal(before[k], averaged[k]) for k in thermal)
    assert not torch.equal(before["aux_encoder.4.cv3.bn.weight"], after["aux_encoder.4.cv3.bn.weight"]), "the radar learns"
    assert not torch.equal(before["aux_encoder.0.bn.running_mean"], after["aux_encoder.0.bn.running_mean"])
    assert not torch.equal(before["aux_encoder.4.cv3.bn.weight"], averaged["aux_encoder.4.cv3.bn.weight"])


def test_radar_dropout_empties_only_the_frame_content() -> None:
    batch = np.full((4, 3, 8, 8), 200, np.uint8)
    rects = np.array([[2, 1, 4, 6]] * 4)
    datasets.drop_radar(batch, rects, 1.0, np.random.default_rng(0))
    assert (batch[:, 0, 2:6, 1:7] == 0).all() and (batch[:, 0, 0] == 200).all() and (batch[:, 1:] == 200).all()


def test_a_step_knows_which_frames_enter_with_an_empty_radar_channel() -> None:
    """`preparer` reads emptiness after modality dropout and before augmentation: a real frame
    (radar 0) and a dropped one are empty, a frame with a return is not, padding (114) aside."""
    import argparse
    images = np.full((3, 3, 8, 8), 114, np.uint8)
    images[:, :, 2:6] = 0
    images[1, 0, 3, 4] = 40
    images[2, 0, 3, 4] = 40
    rects = np.array([[2, 0, 4, 8]] * 3, np.int32)
    a = argparse.Namespace(seed=0, radar_dropout=0.0, model="ugf", augment=True)
    _, empty = batches.preparer(a, 0)(images.copy(), [np.zeros((0, 6), np.float32)] * 3, rects)
    assert empty.tolist() == [True, False, False]
    a.radar_dropout = 1.0
    _, empty = batches.preparer(a, 0)(images.copy(), [np.zeros((0, 6), np.float32)] * 3, rects)
    assert empty.tolist() == [True, True, True]


def test_distillation_is_nothing_where_the_student_is_the_teacher_and_pulls_it_back_otherwise() -> None:
    """loss.py `distillation`: a UGF started from a TOD (dropout off, radar empty) computes the TOD,
    so the loss is zero to rounding; moved away, the loss is positive, its gradient reaches the
    student alone, and a step along it brings the student back towards the teacher."""
    from loss import YoloLoss, distillation
    tod = tod_with_statistics(3)
    with torch.no_grad():
        for m in tod.model[-1].m:  # a teacher that sees people about: objectness near 1/2, not the prior's
            m.bias.view(tod.model[-1].na, -1)[:, 4] = 0.0
    teacher = nets.fixed_teacher(tod)
    utm = nets.make_model("ugf", None)
    nets.start_from_thermal(utm, tod.state_dict(), None, (64, 96), 160)
    utm.set_mc(False)
    utm.eval()
    yolo = YoloLoss(utm.model[-1], 160)
    x = torch.rand(2, 3, 64, 96)
    x[:, 0] = 0
    with torch.no_grad():
        q = teacher(x[:, nets.TOD_INPUT])
        same, _ = distillation(utm(x), q, yolo)
    assert same.abs().item() < 1e-5
    with torch.no_grad():
        utm.model[-1].m[0].bias.add_(0.5)
    far, parts = distillation(utm(x), q, yolo)
    assert far.item() > 1e-3 and parts[0] > 0 and parts[1] > 0, "objectness and boxes both moved"
    far.backward()
    assert utm.model[-1].m[0].bias.grad.abs().max() > 0 and all(p.grad is None for p in teacher.parameters())
    with torch.no_grad():
        grads = [p for p in utm.parameters() if p.grad is not None]
        norm = torch.sqrt(sum(p.grad.square().sum() for p in grads))
        for p in grads:
            p.sub_(1e-2 * p.grad / norm)
        nearer, _ = distillation(utm(x), q, yolo)
    assert nearer.item() < far.item()


def test_distillation_covers_the_named_folders_or_every_one() -> None:
    specs = ["runs/simout:0.3", "data/real-train:0.2", "hit/train"]
    assert batches.distill_sources(specs, []).tolist() == [True, True, True]
    assert batches.distill_sources(specs, ["real-train", "simout"]).tolist() == [True, True, False]
    with pytest.raises(SystemExit, match="no --data folder of that name"):
        batches.distill_sources(specs, ["hit"])


def test_a_checkpoint_records_a_split_folder_with_its_parent() -> None:
    assert datasets.short("runs/hit/train:0.2") == "hit/train:0.2"
    assert datasets.short("data/simout:0.3") == "simout:0.3"
    assert datasets.short("train") == "train:1"


def test_a_tod_is_distilled_on_every_frame_of_the_taught_folders() -> None:
    empty, taught = np.array([True, False, False]), np.array([True, True, False])
    assert batches.distilled_frames("ugf", empty, taught, 320, None).tolist() == [True, False, False]
    assert batches.distilled_frames("tod", empty, taught, 320, None).tolist() == [True, True, False]
    assert not batches.distilled_frames("tod", empty, taught, 640, 384).any()


def test_distillation_stops_above_the_largest_side_asked() -> None:
    assert batches.distills_at(640, None)
    assert batches.distills_at(384, 384) and batches.distills_at(320, 384)
    assert not batches.distills_at(416, 384)


def test_a_run_is_its_steps_where_given_else_its_epochs_of_frames() -> None:
    assert train.run_steps(163, 2) == 326
    assert train.run_steps(200, 2, 326) == 326


def test_a_run_reads_one_depth_scale_from_its_simulated_folders(tmp_path: Path) -> None:
    for name, m in (("near", 12.0), ("far", 50.0)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "calib.json").write_text(json.dumps({"max_range": m}))
    (tmp_path / "real").mkdir()
    assert datasets.radar_scale([str(tmp_path / "near"), f"{tmp_path / 'real'}:0.5"]) == 12.0
    assert datasets.radar_scale([str(tmp_path / "real")]) is None
    with pytest.raises(SystemExit, match="scale depth differently"):
        datasets.radar_scale([str(tmp_path / "near"), str(tmp_path / "far")])


def test_data_specs_take_a_weight_after_the_last_colon() -> None:
    assert datasets.parse_data("data/train:0.8") == ("data/train", 0.8)
    assert datasets.parse_data("data/train") == ("data/train", 1.0)
    assert datasets.parse_data("C:/frames") == ("C:/frames", 1.0)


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
    assert "trained at letterbox size 160" in info.stdout and "fused_scale input_area" in info.stdout
    again = tmp_path / "again.safetensors"
    subprocess.run([sys.executable, str(HERE / "train.py"), "--init", str(out), "--data", str(sim), "--recalibrate-bn", "3",
                    "--export", str(again)], check=True, capture_output=True)
    from safetensors.torch import load_file
    before, after = load_file(str(out)), load_file(str(again))
    assert before.keys() == after.keys() and torch.equal(before["model.0.conv.weight"], after["model.0.conv.weight"])
    assert not torch.equal(before["model.4.cv1.bn.running_var"], after["model.4.cv1.bn.running_var"]), "measured on other batches"
    from safetensors.torch import save_file
    # A UGF exported before fused_scale existed gets the key on re-export; one that has it keeps it.
    old = tmp_path / "old.safetensors"
    save_file(before, str(old), metadata={k: v for k, v in nets.read_checkpoint(str(out))[0].items() if k != "fused_scale"})
    renewed = tmp_path / "renewed.safetensors"
    said = subprocess.run([sys.executable, str(HERE / "train.py"), "--init", str(old), "--data", str(sim), "--recalibrate-bn", "2",
                           "--export", str(renewed)], check=True, capture_output=True, text=True)
    assert "had no fused_scale" in said.stdout and nets.read_checkpoint(str(renewed))[0]["fused_scale"] == "input_area"
    assert nets.read_checkpoint(str(again))[0]["fused_scale"] == "input_area"
    meta = {k: v for k, v in nets.read_checkpoint(str(out))[0].items() if k != "radar_resize"}
    bilinear = tmp_path / "bilinear.safetensors"
    save_file(before, str(bilinear), metadata=meta)
    refused = subprocess.run([sys.executable, str(HERE / "train.py"), "--init", str(bilinear), "--data", str(sim),
                              "--export", str(tmp_path / "no.safetensors")], capture_output=True, text=True)
    assert refused.returncode != 0 and "`bilinear`" in refused.stderr, refused.stderr
    assert nets.read_checkpoint(str(out))[0]["dropout_rate"] == "0.2"
    tuned = subprocess.run(args + ["--out", str(tmp_path / "tuned"), "--init", str(out), "--dropout-rate", "0.1",
                                   "--dropout-off-share", "0.5"],
                           capture_output=True, text=True)
    assert tuned.returncode == 0 and "initialised from" in tuned.stdout
    tuned_out = tmp_path / "tuned.safetensors"
    subprocess.run([sys.executable, str(HERE / "train.py"), "--out", str(tmp_path / "tuned"), "--export", str(tuned_out)],
                   check=True, capture_output=True)
    tuned_meta = nets.read_checkpoint(str(tuned_out))[0]
    assert tuned_meta["dropout_rate"] == "0.1" and json.loads(tuned_meta["training"])["dropout_rate"] == 0.1
    assert json.loads(tuned_meta["training"])["dropout_off_share"] == 0.5
    no_dropout = subprocess.run(args[:-6] + ["--model", "tod", "--out", str(tmp_path / "t"), "--dropout-rate", "0.1"],
                                capture_output=True, text=True)
    assert no_dropout.returncode != 0 and "tod has no dropout" in no_dropout.stderr
    no_share = subprocess.run(args[:-6] + ["--model", "tod", "--out", str(tmp_path / "t"), "--dropout-off-share", "0.5"],
                              capture_output=True, text=True)
    assert no_share.returncode != 0 and "tod has no dropout" in no_share.stderr
    wrong = subprocess.run(args[:-6] + ["--model", "tod", "--out", str(tmp_path / "wrong"), "--init", str(out)], capture_output=True, text=True)
    assert wrong.returncode != 0 and "is a ugf checkpoint, not tod" in wrong.stderr
    tod_run, tod_out = tmp_path / "tod", tmp_path / "tod.safetensors"
    subprocess.run(["tod" if v == "ugf" else v for v in args] + ["--out", str(tod_run)], check=True, capture_output=True)
    subprocess.run([sys.executable, str(HERE / "train.py"), "--out", str(tod_run), "--export", str(tod_out)], check=True, capture_output=True)
    start = args + ["--out", str(tmp_path / "started"), "--init", str(tod_out), "--init-radar", str(out)]
    started = subprocess.run(start, capture_output=True, text=True)
    assert started.returncode == 0 and f"initialised from thermal-only {tod_out}, radar branch from {out}" in started.stdout
    resumed = subprocess.run(start, capture_output=True, text=True)
    assert resumed.returncode == 0 and "resumed at step" in resumed.stdout, resumed.stderr
    # The radar branch alone trained on a frozen TOD (VA: no gain is folded into the readers of F,
    # so the export holds the TOD's own values): nothing of the thermal path moves, export included.
    frozen_run, frozen_out = tmp_path / "frozen", tmp_path / "frozen.safetensors"
    frozen = subprocess.run(["va" if v == "ugf" else v for v in args] + ["--out", str(frozen_run), "--init", str(tod_out),
                                                                         "--freeze-thermal"], capture_output=True, text=True)
    assert frozen.returncode == 0 and "thermal path frozen" in frozen.stdout, frozen.stderr
    subprocess.run([sys.executable, str(HERE / "train.py"), "--out", str(frozen_run), "--export", str(frozen_out)], check=True,
                   capture_output=True)
    tod_state, frozen_state = load_file(str(tod_out)), load_file(str(frozen_out))
    assert all(torch.equal(frozen_state[k], v) for k, v in tod_state.items()), "the TOD's weights and statistics, unchanged"
    assert frozen_state["aux_encoder.4.cv3.bn.weight"].abs().max() > 0, "the radar branch learnt from zero"
    assert json.loads(nets.read_checkpoint(str(frozen_out))[0]["training"])["freeze_thermal"] is True
    unfrozen = subprocess.run(args + ["--out", str(tmp_path / "u"), "--init", str(out), "--freeze-thermal"], capture_output=True, text=True)
    assert unfrozen.returncode != 0 and "--freeze-thermal goes with --init of a tod checkpoint" in unfrozen.stderr
    # Distillation from the TOD on radar-less frames: recorded in the export; a teacher that is not a TOD is refused.
    held_run, held_out = tmp_path / "held", tmp_path / "held.safetensors"
    held = subprocess.run(args + ["--out", str(held_run), "--init", str(out), "--distill", str(tod_out)], capture_output=True, text=True)
    assert held.returncode == 0 and f"distilling from {tod_out}" in held.stdout and " distill box " in held.stdout, held.stderr
    assert (held_run / "log.csv").read_text().splitlines()[0].endswith(",distill_box,distill_obj")
    subprocess.run([sys.executable, str(HERE / "train.py"), "--out", str(held_run), "--export", str(held_out)], check=True,
                   capture_output=True)
    held_meta = json.loads(nets.read_checkpoint(str(held_out))[0]["training"])
    assert held_meta["distill"] == "tod.safetensors" and held_meta["distill_weight"] == 1.0
    not_tod = subprocess.run(args + ["--out", str(tmp_path / "n"), "--init", str(out), "--distill", str(out)], capture_output=True, text=True)
    assert not_tod.returncode != 0 and "is a ugf checkpoint, not tod" in not_tod.stderr
    # Distillation on one folder's frames only: recorded; a folder name that is no --data's is refused.
    only_run, only_out = tmp_path / "only", tmp_path / "only.safetensors"
    only = subprocess.run(args + ["--out", str(only_run), "--init", str(out), "--distill", str(tod_out), "--distill-on", "real"],
                          capture_output=True, text=True)
    assert only.returncode == 0 and "on frames of real with an empty radar channel" in only.stdout, only.stderr
    subprocess.run([sys.executable, str(HERE / "train.py"), "--out", str(only_run), "--export", str(only_out)], check=True,
                   capture_output=True)
    assert json.loads(nets.read_checkpoint(str(only_out))[0]["training"])["distill_on"] == ["real"]
    no_such = subprocess.run(args + ["--out", str(tmp_path / "ns"), "--init", str(out), "--distill", str(tod_out),
                                     "--distill-on", "streets"], capture_output=True, text=True)
    assert no_such.returncode != 0 and "--distill-on streets: no --data folder" in no_such.stderr, no_such.stderr
    untaught = subprocess.run(args + ["--out", str(tmp_path / "ut"), "--distill-on", "real"], capture_output=True, text=True)
    assert untaught.returncode != 0 and "--distill-on goes with --distill" in untaught.stderr
    # A TOD held to its own starting checkpoint (it reads no radar: every frame of the named folders).
    tod_taught = subprocess.run(["tod" if v == "ugf" else v for v in args] + ["--out", str(tmp_path / "tt"), "--init", str(tod_out),
                                                                          "--distill", str(tod_out), "--distill-on", "real"],
                                capture_output=True, text=True)
    assert tod_taught.returncode == 0 and "on every frame of real, weight 1" in tod_taught.stdout, tod_taught.stderr
    assert " distill box " in tod_taught.stdout
    radar_of_tod = subprocess.run(args + ["--out", str(tmp_path / "r"), "--init", str(tod_out), "--init-radar", str(tod_out)],
                                  capture_output=True, text=True)
    assert radar_of_tod.returncode != 0 and "has no radar branch" in radar_of_tod.stderr


def test_a_multi_scale_run_exports_a_checkpoint_that_records_it(tmp_path: Path) -> None:
    sim = tmp_path / "sim"
    subprocess.run([cli(), "simulate", "--out", str(sim), "--count", "6", "--seed", "4"], check=True, capture_output=True)
    run, out = tmp_path / "run", tmp_path / "run.safetensors"
    subprocess.run([sys.executable, str(HERE / "train.py"), "--data", str(sim), "--model", "ugf", "--steps", "4", "--batch", "2",
                    "--imgsz", "160", "--multi-scale", "0.5", "--out", str(run)], check=True, capture_output=True)
    subprocess.run([sys.executable, str(HERE / "train.py"), "--out", str(run), "--export", str(out)], check=True, capture_output=True)
    subprocess.run([cli(), "info", "--weights", str(out)], check=True, capture_output=True)
    from safetensors import safe_open
    with safe_open(str(out), "pt") as f:
        meta = f.metadata()
    assert meta["imgsz"] == "160" and json.loads(meta["training"])["multi_scale"] == 0.5
    assert meta["max_range"] == "12", "the depth scale of the simulator's calibration, for the engine to check"
    bad = subprocess.run([sys.executable, str(HERE / "train.py"), "--data", str(sim), "--out", str(run), "--multi-scale", "0"],
                         capture_output=True, text=True)
    assert bad.returncode != 0 and "--multi-scale" in bad.stderr


def test_parity_finds_the_engine_and_pytorch_agree_on_an_export_at_its_size_and_another_and_few_boxes_are_refused(tmp_path: Path) -> None:
    import parity
    few = tmp_path / "few"
    subprocess.run([cli(), "simulate", "--out", str(few), "--count", "2", "--seed", "5"], check=True, capture_output=True)
    args = [sys.executable, str(HERE / "train.py"), "--model", "ugf", "--steps", "2", "--batch", "2", "--imgsz", "160"]
    refused = subprocess.run(args + ["--data", str(few), "--out", str(tmp_path / "few-run")], capture_output=True, text=True)
    assert refused.returncode != 0 and "fitting 9 anchors needs at least 9" in refused.stderr, refused.stderr
    sim = tmp_path / "sim"
    subprocess.run([cli(), "simulate", "--out", str(sim), "--count", "6", "--seed", "4"], check=True, capture_output=True)
    run, out = tmp_path / "run", tmp_path / "run.safetensors"
    subprocess.run(args + ["--data", str(sim), "--out", str(run)], check=True, capture_output=True)
    subprocess.run([sys.executable, str(HERE / "train.py"), "--out", str(run), "--export", str(out)], check=True, capture_output=True)
    image = next((sim / "images").iterdir())
    for size in ("160", "224"):
        assert parity.main([str(out), "--size", size, "--image", str(image), "--cli", cli()]) == 0
    tiny = torch.zeros(1, 3, 256, 320)
    assert parity.fused_gain({"fused_scale": "input_area", "imgsz": "640"}, tiny) == 0.25
    assert parity.fused_gain({"imgsz": "640"}, tiny) == 1.0


def test_dropout_off_steps_are_a_share_fixed_by_seed_and_step() -> None:
    """`--dropout-off-share`: which steps run with MC dropout off depends on the seed and the step
    only (a resumed run and every torchrun process agree), and about the share asked for do."""
    steps = [batches.dropout_off_step(0, s, 0.3) for s in range(2000)]
    assert steps == [batches.dropout_off_step(0, s, 0.3) for s in range(2000)]
    assert 0.27 < sum(steps) / len(steps) < 0.33
    assert steps != [batches.dropout_off_step(1, s, 0.3) for s in range(2000)]
    assert not any(batches.dropout_off_step(0, s, 0.0) for s in range(100))
    assert all(batches.dropout_off_step(0, s, 1.0) for s in range(100))


def test_a_pseudo_rgb_frame_reads_as_its_thermal_channel_as_the_engine_reads_it() -> None:
    import palette
    x = np.arange(32, dtype=np.uint8)[None, :].repeat(8, 0)
    t = (40 + 6 * x).astype(np.uint8)
    r = np.where((x + np.arange(8)[:, None]) % 9 == 0, 200, 0).astype(np.uint8)
    frame = np.stack([r, t, t], 2)
    assert palette.pseudo_rgb(frame)
    assert (palette.to_grey(frame) == t).all()
    grey = np.stack([t, t, t], 2)
    red = np.stack([np.full_like(t, 250), t, t], 2)
    assert not palette.pseudo_rgb(grey) and not palette.pseudo_rgb(red)


def test_found_by_distance_counts_a_person_found_only_at_the_overlap_and_confidence_asked(tmp_path: Path, capsys) -> None:
    split, pred = tmp_path / "split", tmp_path / "pred"
    (split / "meta").mkdir(parents=True)
    pred.mkdir()
    (split / "calib.json").write_text(json.dumps({"image_size": [640, 512]}))
    near = {"box": [100.0, 100.0, 140.0, 200.0], "distance": 4.0, "radar_points": 9}
    far = {"box": [400.0, 250.0, 404.0, 262.0], "distance": 35.0, "radar_points": 2}
    (split / "meta" / "f0.json").write_text(json.dumps({"people": [near, far]}))
    # The near person's box exactly at confidence 0.3; a box beside the far one (IoU 0) at 0.9.
    (pred / "f0.txt").write_text(f"0 {120 / 640} {150 / 512} {40 / 640} {100 / 512} 0.3\n0 {420 / 640} {256 / 512} {4 / 640} {12 / 512} 0.9\n")
    everyone = found_by_distance.people(str(split))
    assert found_by_distance.found(str(split), str(pred), everyone, 0.25, 0.5) == [True, False]
    assert found_by_distance.found(str(split), str(pred), everyone, 0.5, 0.5) == [False, False]
    sys.argv = ["found_by_distance.py", str(split), str(pred), str(pred)]
    found_by_distance.main()
    rows = {r.split(" | ")[0]: r.split(" | ")[1:] for r in capsys.readouterr().out.splitlines()[1:]}
    assert rows["0-6 m"] == ["1", "1.00", "1.00", "1.00", "1.00", "0", "0"]
    assert rows["30-60 m"] == ["1", "1.00", "0.00", "0.00", "0.00", "1", "0"]
    assert rows["6-12 m"][0] == "0"


def test_widened_radar_draws_each_return_as_a_rectangle_of_the_nearest_depth() -> None:
    frame = np.zeros((20, 20, 3), np.uint8)
    frame[:, :, 0] = frame[:, :, 1] = 77  # thermal (B, G in OpenCV's order)
    frame[5, 5, 2], frame[6, 7, 2], frame[15, 15, 2] = 200, 90, 255  # returns; 255: at or beyond max_range
    out = widen_radar.widen(frame, 3, 5)
    assert (out[:, :, :2] == 77).all(), "the thermal channels are untouched"
    assert out[3, 4, 2] == 200 and out[7, 6, 2] == 90 and out[7, 8, 2] == 90, "each return fills its 3x5 rectangle"
    assert out[5, 6, 2] == 90, "where rectangles overlap the nearest depth wins"
    assert out[13:18, 14:17, 2].min() == 255 and out[12, 15, 2] == 0, "a clamped return is kept, not taken for empty"
    assert (out[:, :, 2] > 0).sum() == 3 * 15 - 4, "nothing else is drawn (the first two rectangles share 4 pixels)"


def test_people_radar_keeps_only_the_returns_on_a_labelled_person_and_rescales_them() -> None:
    frame = np.zeros((40, 40, 3), np.uint8)
    frame[:, :, 0] = frame[:, :, 1] = 77
    k = [[100.0, 0, 20.0], [0, 100.0, 20.0], [0, 0, 1]]  # 2 sigmas: 4.2 px across, 10.5 px up and down
    meta = {"people": [{"box": [18, 18, 22, 22], "distance": 25.0}]}
    r = frame[:, :, 2]
    r[20, 20], r[19, 21], r[20, 25], r[20, 28], r[31, 20], r[5, 5] = 128, 204, 130, 128, 127, 20  # at 50 m: 25.1, 40, 25.5, ...
    same = people_radar.people_only(frame, meta, k, 50.0, 50.0, 2.0, 1.5)
    assert (same[:, :, :2] == 77).all(), "the thermal channels are untouched"
    kept = {tuple(p) for p in np.argwhere(same[:, :, 2] > 0)}
    assert kept == {(20, 20), (20, 25), (31, 20)}, "on the person, within the grown box and at its depth, and nothing else"
    assert same[20, 25, 2] == 130, "at the same scale a kept depth is unchanged"
    near = people_radar.people_only(frame, meta, k, 50.0, 12.0, 2.0, 1.5)
    assert near[20, 20, 2] == 255 and near[20, 25, 2] == 255, "beyond the new max_range a return is clamped at 1.0"


def test_people_radar_grows_a_box_by_the_frames_recorded_angle_noise() -> None:
    k = [[100.0, 0, 20.0], [0, 100.0, 20.0], [0, 0, 1]]
    depth = np.zeros((40, 40))
    depth[20, 28] = 25.0  # 6 px right of the box: beyond 2 sigmas of 1.2 degrees (4.2 px), within 2 of 2 degrees (7 px)
    person = [{"box": [18, 18, 22, 22], "distance": 25.0}]
    modelled = people_radar.person_mask(depth.shape, person, k, 2.0, 1.5, depth, people_radar.angle_noise({}))
    coarse = people_radar.person_mask(depth.shape, person, k, 2.0, 1.5, depth, people_radar.angle_noise({"radar_angle_noise": [2.0, 3.0]}))
    assert not modelled[20, 28] and coarse[20, 28]


def test_radar_spread_scores_where_a_persons_returns_land() -> None:
    assert radar_spread.shifted_iou(6, 20, 0, 0) == 1.0
    assert abs(radar_spread.shifted_iou(6, 20, 3, 0) - 1 / 3) < 1e-12, "half the width off: overlap 1/2, IoU 1/3"
    k = [[100.0, 0, 20.0], [0, 100.0, 20.0], [0, 0, 1]]
    depth = np.zeros((40, 40))
    person = {"box": [18.0, 10.0, 22.0, 30.0], "distance": 25.0}
    assert radar_spread.spread(person, depth, k, people_radar.angle_noise({}), 2.0, 1.5) is None, "no returns"
    depth[19, 19] = depth[19, 20] = 25.0  # inside the box
    depth[19, 23] = 25.0  # outside it, within its grown window, at the person's depth
    depth[19, 21] = 5.0  # at another depth: not theirs
    n, inside, dx, dy, iou, _ = radar_spread.spread(person, depth, k, people_radar.angle_noise({}), 2.0, 1.5)
    assert n == 3 and abs(inside - 2 / 3) < 1e-12
    u = (19 + 20 + 23) / 3 + 0.5  # pixel centres; the box's centre is (20, 20)
    assert abs(dx - (u - 20) / 4) < 1e-12 and abs(dy - (-0.5 / 20)) < 1e-12, (dx, dy)
    assert abs(iou - radar_spread.shifted_iou(4, 20, u - 20, -0.5)) < 1e-12


def test_person_sized_radar_draws_a_far_return_as_large_as_a_person_at_its_depth() -> None:
    frame = np.zeros((60, 60, 3), np.uint8)
    frame[:, :, 0] = frame[:, :, 1] = 77
    k = [[100.0, 0, 30.0], [0, 100.0, 30.0], [0, 0, 1]]  # at 25 m a 0.5 x 1.7 m person is 2 x 7 px
    r = frame[:, :, 2]
    r[30, 30] = 128  # 25.1 m at a 50 m scale
    r[10, 10] = 51  # 10 m: nearer than --beyond, stays one pixel
    r[34, 30] = 204  # 40 m, below the first: 1 x 4 px (rows 32-35), the nearer depth wins where they overlap
    out = widen_radar.person_sized(frame, k, 50.0, 50.0, 12.0)
    assert (out[:, :, :2] == 77).all(), "the thermal channels are untouched"
    far = out[:, :, 2] == 128
    assert far.sum() == 2 * 7 and far[27:34, 29:31].all(), "the 25 m return fills a person's 2 x 7 px box around it"
    assert out[10, 10, 2] == 51 and (out[8:13, 8:13, 2] > 0).sum() == 1, "a near return stays one pixel"
    assert (out[:, :, 2] == 204).sum() == 2 and (out[34:36, 30, 2] == 204).all(), "the farther box shows only where the nearer does not cover it"
    near = widen_radar.person_sized(frame, k, 50.0, 12.0, 12.0)
    assert near[30, 30, 2] == 255 and near[10, 10, 2] == round(10 / 12 * 255), "written again at 12 m: far depths clamp at 1.0"


def test_standing_radar_puts_a_far_return_on_the_ground_beneath_it_whatever_its_elevation() -> None:
    k = [[100.0, 0, 30.0], [0, 100.0, 30.0], [0, 0, 1]]
    level = (2.0, 0.0)  # a camera 2 m up looking at the horizon: the ground 25 m ahead is 8 px below the centre
    for row in (5, 30, 50):  # the same range and azimuth at any elevation
        assert widen_radar.standing_box(k, level, 30, row, 25.0) == (29, 31, 31, 38), row
    pitched = (4.0, math.radians(15.0))
    for x, y, f in ((-3.0, 1.2, 30.0), (2.0, 0.0, 18.0), (0.5, 5.0, 40.0)):
        u, v = widen_radar.pixel(k, pitched, x, y, f)
        z = -math.sin(pitched[1]) * (y - pitched[0]) + math.cos(pitched[1]) * f  # the point's camera depth
        gx, gf = widen_radar.ground_point(k, pitched, u, v, z)
        assert abs(gx - x) < 1e-9 and abs(gf - f) < 1e-9, "a point's ground position is found again from its pixel and depth"
    assert widen_radar.standing_box(k, pitched, 30, 0, 0.3) is None, "ground behind or beneath the camera: nothing to stand on"
    frame = np.zeros((60, 60, 3), np.uint8)
    frame[5, 30, 2] = 128  # 25.1 m at a 50 m scale, high above the horizon (elevation noise)
    out = widen_radar.person_sized(frame, k, 50.0, 50.0, 12.0, level)
    drawn = np.argwhere(out[:, :, 2] > 0)
    assert drawn[:, 0].min() == 31 and drawn[:, 0].max() == 38 and drawn[:, 1].min() == 29 and drawn[:, 1].max() == 31, drawn
    with pytest.raises(SystemExit, match="camera_pitch"):
        widen_radar.camera_pose({"camera_height": 2.0})


def test_radar_spread_stands_the_centroids_box_on_the_ground_where_the_pitch_is_known() -> None:
    k = [[100.0, 0, 20.0], [0, 100.0, 20.0], [0, 0, 1]]
    level = (2.0, 0.0)  # the ground 25 m ahead at row 28 (projection), 28.5 in box coordinates
    depth = np.zeros((40, 40))
    person = {"box": [18.0, 15.5, 22.0, 28.5], "distance": 25.0}
    depth[10, 19] = depth[10, 20] = 25.0  # returns 10 rows above the body's middle: elevation noise
    *_, centred, grounded = radar_spread.spread(person, depth, k, people_radar.angle_noise({}), 4.0, 1.5, level)
    assert centred < 0.5 and abs(grounded - 1.0) < 1e-9, (centred, grounded)
    *_, none = radar_spread.spread(person, depth, k, people_radar.angle_noise({}), 4.0, 1.5)
    assert math.isnan(none) and radar_spread.share(np.array([none]), 0.5) == "n/a"


def test_augmentation_moves_radar_returns_as_points_keeping_each_one_pixel() -> None:
    import augment
    radar = np.zeros((20, 30), np.uint8)
    radar[4, 10], radar[4, 11], radar[10, 20], radar[19, 29], radar[0, 0] = 90, 60, 200, 30, 70
    valid = np.ones_like(radar, bool)
    valid[0, 0] = False  # padding that happens to hold a depth's value: not a return
    half = np.array([[0.5, 0, 0.9], [0, 0.5, 2.2]], np.float32)
    out = augment.moved_returns(radar, valid, half)
    assert out[4, 6] == 60, "(10, 4) and (11, 4) meet at (6, 4): the nearer depth wins"
    assert out[7, 11] == 200 and out[12, 15] == 30 and (out > 0).sum() == 3, "each return one pixel, padding not moved"
    grow = np.array([[2.0, 0, -1.0], [0, 2.0, 0.0]], np.float32)
    out = augment.moved_returns(radar, valid, grow)
    assert out[8, 19] == 90 and out[8, 21] == 60 and (out > 0).sum() == 2, "scaled up, returns stay single pixels; those pushed off the frame go"
    # Through `affine`, at any scale, isolated returns are all still there.
    rng = np.random.default_rng(3)
    frame = np.full((1, 3, 64, 64), 50, np.uint8)
    frame[0, 0] = 0
    pts = [(y, x) for y in range(20, 44, 4) for x in range(21, 45, 4)]  # resampled at 0.6, 24 of these 36 would go
    for y, x in pts:
        frame[0, 0, y, x] = 100
    labels, rects = [np.zeros((0, 6), np.float32)], [(0, 0, 64, 64)]
    augment.affine(frame, labels, rects, rng, scale=(0.6, 0.6), shift=0.0, p=1.0)
    assert (frame[0, 0] == 100).sum() == len(pts), "at scale 0.6 no isolated return is dropped"
