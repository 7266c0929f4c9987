"""Train UTM (or a baseline) on a dataset written by `utm simulate`, on the CPU, resumably, and
export the checkpoint format of MODEL.md section 1.

    python3 weights/train/train.py --data DATA/train --out runs/utm-ugf --model ugf --epochs 8
    python3 weights/train/train.py --out runs/utm-ugf --export weights/utm-ugf.safetensors

Models: `ugf` (UTM, the paper's uncertainty-guided fusion), `va` (UTM with vanilla addition),
`tod` (plain YOLOv5 on the thermal channel only). MC dropout as in the paper: p 0.2 on layers 3
and 4, T 5 passes in training. The run folder holds `last.pt` (written every `--save-every`
steps and at each epoch's end; a rerun of the same command resumes from it) and `log.csv`.
"""
import argparse
import json
import math
import os
import time

import cv2
import numpy as np
import torch

from loss import YoloLoss
from model import UTM, YOLOv5, yolov5_config

# The thermal channel the TOD baseline reads (the pseudo-RGB's channel 2, as UTM's main branch).
TOD_INPUT = [2, 2, 2]


def letterbox_size(w, h, size, stride=32):
    """The engine's letterbox (MODEL.md 5): resized size and padded size."""
    r = min(size / h, size / w)
    nw, nh = round(w * r), round(h * r)
    pw, ph = math.ceil(nw / stride) * stride, math.ceil(nh / stride) * stride
    return r, (nw, nh), (pw, ph)


def load_dataset(folder, size):
    """All images letterboxed as the engine does (cv2 INTER_LINEAR, pad 114), uint8 (N, 3, H, W),
    and labels (image, class, cx, cy, w, h) normalised to the letterboxed frame. Cached as .npz."""
    cache = os.path.join(folder, f"cache_{size}.npz")
    if os.path.exists(cache):
        z = np.load(cache)
        return z["images"], z["labels"], list(z["names"])
    names = sorted(f[:-4] for f in os.listdir(os.path.join(folder, "images")) if f.endswith(".png"))
    images, labels = None, []
    for i, n in enumerate(names):
        im = cv2.imread(os.path.join(folder, "images", n + ".png"), cv2.IMREAD_COLOR)[:, :, ::-1]
        h, w = im.shape[:2]
        r, (nw, nh), (pw, ph) = letterbox_size(w, h, size)
        if (nw, nh) != (w, h):
            im = cv2.resize(im, (nw, nh), interpolation=cv2.INTER_LINEAR)
        out = np.full((ph, pw, 3), 114, np.uint8)
        top, left = round((ph - nh) / 2 - 0.1), round((pw - nw) / 2 - 0.1)
        out[top:top + nh, left:left + nw] = im
        if images is None:
            images = np.zeros((len(names), 3, ph, pw), np.uint8)
        images[i] = out.transpose(2, 0, 1)
        path = os.path.join(folder, "labels", n + ".txt")
        for line in open(path).read().split("\n"):
            if line.strip():
                c, cx, cy, bw, bh = map(float, line.split())
                labels.append([i, c, (cx * nw + left) / pw, (cy * nh + top) / ph, bw * nw / pw, bh * nh / ph])
        if i % 500 == 0:
            print(f"loaded {i}/{len(names)}", flush=True)
    labels = np.array(labels, np.float32).reshape(-1, 6)
    np.savez(cache, images=images, labels=labels, names=np.array(names))
    return images, labels, names


def kmeans_anchors(labels, shape, k=9, iters=50, seed=0):
    """Anchors (pixels of the training input) by k-means on the label sizes with 1 - IoU distance."""
    wh = labels[:, 4:6] * np.array([shape[1], shape[0]], np.float32)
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


class EMA:
    """Exponential moving average of the weights (YOLOv5's ModelEMA, decay ramped up)."""

    def __init__(self, model, decay=0.998, tau=200):
        import copy
        self.ema = copy.deepcopy(model).eval()
        self.decay, self.tau, self.updates = decay, tau, 0
        for p in self.ema.parameters():
            p.requires_grad_(False)

    def update(self, model):
        self.updates += 1
        d = self.decay * (1 - math.exp(-self.updates / self.tau))
        with torch.no_grad():
            msd = model.state_dict()
            for k, v in self.ema.state_dict().items():
                if v.dtype.is_floating_point:
                    v.mul_(d).add_(msd[k].detach(), alpha=1 - d)
                else:
                    v.copy_(msd[k])


def make_model(kind, anchors):
    cfg = yolov5_config(nc=1, anchors=anchors)
    if kind == "tod":
        return YOLOv5(cfg)
    return UTM(cfg, fusion={"ugf": "spatial_variance_self_guidence", "va": "vanilla_addition"}[kind])


def model_input(kind, batch):
    x = torch.from_numpy(batch).float() / 255.0
    return x[:, TOD_INPUT] if kind == "tod" else x


def export(run, path):
    """The EMA weights as F16 safetensors, state_dict keys unchanged, MODEL.md metadata added."""
    from safetensors.torch import save_file
    ck = torch.load(os.path.join(run, "last.pt"), weights_only=False)
    a = ck["args"]
    model = make_model(a["model"], ck["anchors"])
    model.load_state_dict(ck["ema"])
    tensors = {}
    for k, v in model.state_dict().items():
        tensors[k] = v.detach().clone().contiguous() if not v.dtype.is_floating_point else v.detach().half().contiguous()
    meta = {
        "config": json.dumps(model.cfg),
        "stride": "[8, 16, 32]",
        "names": json.dumps(["person"]),
        "imgsz": str(a["imgsz"]),
        "training": json.dumps({k: a[k] for k in ("model", "epochs", "batch", "imgsz", "seed", "lr")} | {
            "images": ck["n_images"], "steps": ck["step"], "hours": round(ck["elapsed"] / 3600, 3)}),
    }
    if a["model"] == "tod":
        meta["input_channels"] = json.dumps(TOD_INPUT)
    else:
        meta.update({"fusion_method": model.fusion, "dropout_rate": str(model.p),
                     "dropout_on_layer": json.dumps(list(model.drop_layers)), "dropout_T": str(model.T)})
    save_file(tensors, path, metadata=meta)
    print(f"exported {path}: {sum(v.numel() for v in tensors.values())} values, step {ck['step']}")


def train(a):
    torch.set_num_threads(a.threads)
    os.makedirs(a.out, exist_ok=True)
    images, labels, names = load_dataset(a.data, a.imgsz)
    n, shape = len(images), images.shape[2:]
    last = os.path.join(a.out, "last.pt")
    ck = torch.load(last, weights_only=False) if os.path.exists(last) else None
    anchors = ck["anchors"] if ck else kmeans_anchors(labels, shape, seed=a.seed)
    torch.manual_seed(a.seed)
    model = make_model(a.model, anchors)
    detect = model.model[-1]
    loss_fn = YoloLoss(detect, a.imgsz)
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        (decay if p.ndim == 4 else no_decay).append(p)
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": 5e-4}, {"params": no_decay, "weight_decay": 0.0}],
                            lr=a.lr, betas=(0.937, 0.999))
    ema = EMA(model)
    steps_per_epoch = n // a.batch
    total = steps_per_epoch * a.epochs
    step, elapsed = 0, 0.0
    if ck:
        model.load_state_dict(ck["model"])
        ema.ema.load_state_dict(ck["ema"])
        ema.updates = ck["step"]
        opt.load_state_dict(ck["opt"])
        step, elapsed = ck["step"], ck["elapsed"]
        print(f"resumed at step {step}/{total}")
    log = open(os.path.join(a.out, "log.csv"), "a")
    if step == 0:
        log.write("epoch,step,loss,box,obj,lr,seconds\n")

    def save():
        state = {"model": model.state_dict(), "ema": ema.ema.state_dict(), "opt": opt.state_dict(), "step": step,
                 "elapsed": elapsed, "anchors": anchors, "args": vars(a), "n_images": n}
        torch.save(state, last + ".tmp")
        os.replace(last + ".tmp", last)

    model.train()
    warmup = min(300, total // 5)
    t0 = time.time()
    running = None
    while step < total:
        epoch, k = divmod(step, steps_per_epoch)
        order = np.random.default_rng(a.seed * 1000 + epoch).permutation(n)
        idx = order[k * a.batch:(k + 1) * a.batch]
        batch = images[idx]
        flip = np.random.default_rng(a.seed * 7919 + step).random(len(idx)) < 0.5
        batch = batch.copy()
        batch[flip] = batch[flip][..., ::-1]
        sel = [labels[labels[:, 0] == j].copy() for j in idx]
        for bi, t in enumerate(sel):
            t[:, 0] = bi
            if flip[bi]:
                t[:, 2] = 1.0 - t[:, 2]
        targets = torch.from_numpy(np.concatenate(sel)) if sel else torch.zeros((0, 6))
        lr = a.lr * (step + 1) / warmup if step < warmup else \
            a.lr * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * (step - warmup) / max(1, total - warmup))))
        for g in opt.param_groups:
            g["lr"] = lr
        out = model(model_input(a.model, batch))
        loss, parts = loss_fn(out, targets)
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
        if step % 20 == 0 or step == total:
            print(f"epoch {epoch} step {step}/{total} box {running[0]:.4f} obj {running[1]:.4f} lr {lr:.5f} "
                  f"{elapsed / 60:.1f} min", flush=True)
            log.write(f"{epoch},{step},{loss.item():.5f},{running[0]:.5f},{running[1]:.5f},{lr:.6f},{elapsed:.1f}\n")
            log.flush()
        if step % a.save_every == 0 or step % steps_per_epoch == 0 or step == total:
            save()
    print(f"done: {step} steps, {elapsed / 3600:.2f} h")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", help="dataset folder written by `utm simulate` (training split)")
    p.add_argument("--out", required=True, help="run folder (checkpoints, log)")
    p.add_argument("--model", choices=["ugf", "va", "tod"], default="ugf")
    p.add_argument("--epochs", type=int, default=6)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--imgsz", type=int, default=320)
    p.add_argument("--lr", type=float, default=0.002)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--save-every", type=int, default=50)
    p.add_argument("--export", help="write the run's EMA weights to this .safetensors and exit")
    a = p.parse_args()
    if a.export:
        export(a.out, a.export)
    else:
        train(a)


if __name__ == "__main__":
    main()
