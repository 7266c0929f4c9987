"""The networks a run builds and where they start: a UGF, VA or TOD from scratch (anchors fitted
to the boxes), from an exported checkpoint of the same kind, or a UTM from a TOD (its thermal path
the TOD's, the radar's part grown from zero); a TOD as a fixed teacher; UGF's fused gain; the
thermal path held frozen."""
import json
from typing import NamedTuple

import numpy as np
import torch

from model import DROPOUT_RATE, UTM, YOLOv5, adopt_fused_gain, scale_fused_readers, yolov5_config


# The thermal channel the TOD baseline reads (the pseudo-RGB's channel 2, as UTM's main branch).
TOD_INPUT = [2, 2, 2]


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


def fused_positions(hw, stride=8):
    """The positions of UTM's fused feature (stride 8) for a frame or canvas of shape `hw` (H, W)."""
    return (hw[0] // stride) * (hw[1] // stride)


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


def start_misreads(shapes, canvas):
    """{(H, W): factor} for each frame shape in `shapes` on which a UGF started from a TOD for the
    `canvas` shape (`start_from_thermal`) does not compute the TOD: with V = 0 its fused feature is
    the branch sum times `fused_gain / n`, n the frame's own positions (the softmax runs over the
    frame alone), and the readers were scaled for the canvas's, so the head reads the thermal
    feature times canvas positions / n. Empty when every shape fills the canvas."""
    return {tuple(hw): fused_positions(canvas) / fused_positions(hw) for hw in shapes
            if fused_positions(hw) != fused_positions(canvas)}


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
