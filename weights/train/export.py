"""A run's weights written as the engine reads them (docs/model.md section 1): F16 safetensors
with the metadata, UGF's training gain folded into the weights, and a UTM's BatchNorm statistics
measured again with dropout off (`recalibrate`), as the engine runs it by default; or an exported
checkpoint re-measured so (`reexport`)."""
import argparse
import json
import os

import torch

from datasets import Datasets, parse_data, radar_scale, short
from frames import RADAR_RESIZE
from model import BN_MOMENTUM, DROPOUT_RATE, scale_fused_readers
from nets import (FUSED_SCALE, TOD_INPUT, checkpoint_anchors, checkpoint_kind, hold_frozen, learnt_part, make_model, model_input,
                  read_checkpoint, run_dropout_rate)
from batches import fused_gain_at, preparer, sized_batch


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
    if a["model"] != "tod" and ck.get("max_range"):
        # The depth scale the radar channel learnt, so the engine can warn of a calibration with another.
        meta["max_range"] = f"{ck['max_range']:g}"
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
    scale = radar_scale(data_specs)
    if "max_range" not in meta and scale:
        # Exported before the key existed: the scale of the data it was measured on, which it trained on.
        meta["max_range"] = f"{scale:g}"
    if kind == "ugf" and "fused_scale" not in meta:
        # Exported before the key existed: the same network, which the engine now keeps at its
        # trained magnitude at other input sizes too (exactly as before at the training size).
        meta["fused_scale"] = FUSED_SCALE
        print(f"{src} had no fused_scale: the re-export declares `{FUSED_SCALE}`, as this recipe's UGF exports do")
    save_file(f16_state(model), path, metadata=meta)
    print(f"wrote {path}: {src} with BatchNorm measured again")
