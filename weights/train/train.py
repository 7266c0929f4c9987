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
`distillation`), so that without radar it learns to be at least that detector; a `tod` run with
`--distill` is held so on every frame (it reads no radar), to its own starting checkpoint, say, so
that a fine-tune on new scenes keeps what it found before (learning without forgetting). `--init`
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

This file is the command and the training loop; the recipe's parts are `datasets.py` (the `--data`
folders and how batches draw them), `nets.py` (the networks and where they start), `batches.py`
(what one step feeds the network), `export.py` (`--export`), over `model.py`, `loss.py`,
`augment.py`, `frames.py`, `scales.py` and `palette.py`.
"""
import argparse
import math
import os
import time

import numpy as np
import torch

from datasets import Datasets, radar_scale
from export import export, reexport
from loss import YoloLoss
from model import DROPOUT_RATE
from nets import (freeze_thermal, hold_frozen, init_from, kmeans_anchors, learnt_part, make_model, model_input, radar_branch_of,
                  run_dropout_rate, set_fused_gain, start_from_thermal, start_misreads, teacher_of)
from batches import distill_sources, distilled, distilled_frames, dropout_off_step, fused_gain_at, preparer, sized_batch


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


def run_steps(steps_per_epoch, epochs, steps=None):
    """A run's steps: `--steps` where given (a budget that stays fixed when datasets are added),
    else `--epochs` passes of the frames."""
    return steps if steps else steps_per_epoch * epochs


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
    max_range = radar_scale(a.data) if a.model != "tod" else None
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
        which, radar = ("every frame", "") if a.model == "tod" else ("frames", " with an empty radar channel")
        print(f"distilling from {a.distill} on {which}{where}{radar}, weight {a.distill_weight:g}")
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
                 "elapsed": elapsed, "anchors": anchors, "args": vars(a), "n_images": n, "max_range": max_range}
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
        held_on = distilled_frames(a.model, empty, taught[[d for d, _ in picks]], side, a.distill_max_side)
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
                   help="on every frame whose radar channel is empty, also pull the outputs towards those of this "
                        "tod checkpoint on the frame's thermal channel (the same anchors); a tod, which reads no radar, "
                        "on every frame (its own starting checkpoint, say, so a fine-tune keeps what it found)")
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
