"""An independent computation of the paper's metrics for tests/eval.rs, written from the reference
algorithms' own structure (numpy): YOLOv5 val's `process_batch` matching (np.unique on the pairs
sorted by IoU), ranking with a stable sort on confidence, pycocotools' 101-point AP (searchsorted
on the recall thresholds) and YOLOv5's `compute_ap` (np.interp + trapezoid). It draws a random case
and writes it with the expected values to metrics_random.json:

    python3 tests/data/metrics_reference.py
"""
import json

import numpy as np

IOUV = np.linspace(0.5, 0.95, 10)


def box_iou(a, b):
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.clip(rb - lt, 0, None).prod(2)
    area = lambda x: (x[:, 2] - x[:, 0]) * (x[:, 3] - x[:, 1])
    return inter / (area(a)[:, None] + area(b)[None] - inter)


def process_batch(dets, labels):
    """dets (n, 6) xyxy conf cls sorted by conf desc; labels (m, 5) cls xyxy."""
    correct = np.zeros((len(dets), len(IOUV)), bool)
    if len(dets) == 0 or len(labels) == 0:
        return correct
    iou = box_iou(labels[:, 1:], dets[:, :4])
    same = labels[:, 0:1] == dets[:, 5]
    for i, t in enumerate(IOUV):
        x = np.where((iou >= t) & same)
        if x[0].shape[0]:
            matches = np.concatenate((np.stack(x, 1), iou[x[0], x[1]][:, None]), 1)
            if x[0].shape[0] > 1:
                # highest IoU first; equal IoUs by detection then label index (as the engine documents)
                order = np.lexsort((matches[:, 0], matches[:, 1], -matches[:, 2]))
                matches = matches[order]
                matches = matches[np.unique(matches[:, 1], return_index=True)[1]]
                matches = matches[np.unique(matches[:, 0], return_index=True)[1]]
            correct[matches[:, 1].astype(int), i] = True
    return correct


def coco_ap(recall, precision):
    rec_thrs = np.linspace(0.0, 1.00, 101)
    pr = precision.tolist()
    for i in range(len(pr) - 1, 0, -1):
        if pr[i] > pr[i - 1]:
            pr[i - 1] = pr[i]
    inds = np.searchsorted(recall, rec_thrs - 1e-12, side="left")
    q = np.zeros(101)
    for ri, pi in enumerate(inds):
        if pi < len(pr):
            q[ri] = pr[pi]
    return q.mean()


def yolov5_ap(recall, precision):
    mrec = np.concatenate(([0.0], recall, [1.0]))
    mpre = np.concatenate(([1.0], precision, [0.0]))
    mpre = np.flip(np.maximum.accumulate(np.flip(mpre)))
    x = np.linspace(0, 1, 101)
    y = np.interp(x, mrec, mpre)
    return float(((y[1:] + y[:-1]) / 2 * np.diff(x)).sum())


def metrics(images):
    stats = []
    for labels, dets in images:
        dets = dets[np.argsort(-dets[:, 4], kind="stable")] if len(dets) else dets
        stats.append((process_batch(dets, labels), dets[:, 4] if len(dets) else np.zeros(0),
                      dets[:, 5] if len(dets) else np.zeros(0), labels[:, 0] if len(labels) else np.zeros(0)))
    tp, conf, pcls, tcls = (np.concatenate(s, 0) for s in zip(*stats))
    order = np.argsort(-conf, kind="stable")
    tp, conf, pcls = tp[order], conf[order], pcls[order]
    out = {k: [] for k in ("coco", "yolov5", "f1", "p", "r")}
    for c in np.unique(tcls):
        sel = pcls == c
        nl = (tcls == c).sum()
        tpc = tp[sel].cumsum(0)
        fpc = (1 - tp[sel]).cumsum(0)
        recall = tpc / nl
        precision = tpc / np.maximum(tpc + fpc, 1)
        f1 = np.where(precision + recall > 0, 2 * precision * recall / np.maximum(precision + recall, 1e-300), 0)
        out["coco"].append([coco_ap(recall[:, j], precision[:, j]) if sel.any() else 0.0 for j in range(10)])
        out["yolov5"].append([yolov5_ap(recall[:, j], precision[:, j]) if sel.any() else 0.0 for j in range(10)])
        out["f1"].append([f1[:, j].max() if sel.any() else 0.0 for j in range(10)])
        best = int(np.argmax(f1[:, 0])) if sel.any() else None
        out["p"].append(precision[best, 0] if best is not None and f1[best, 0] > 0 else 0.0)
        out["r"].append(recall[best, 0] if best is not None and f1[best, 0] > 0 else 0.0)
    return {k: np.mean(np.array(v), 0).tolist() for k, v in out.items()}


def random_case(seed=7, n_images=80, n_classes=3):
    rng = np.random.default_rng(seed)
    images = []
    for _ in range(n_images):
        m = rng.integers(0, 6)
        xy = rng.uniform(0, 500, (m, 2))
        wh = rng.uniform(10, 150, (m, 2))
        labels = np.concatenate((rng.integers(0, n_classes, (m, 1)), xy, xy + wh), 1)
        dets = []
        for l in labels:  # noisy copies, some duplicates, some class errors
            for _ in range(rng.integers(0, 3)):
                jitter = rng.normal(0, 0.08, 4) * np.array([wh.mean()] * 4)
                cls = l[0] if rng.random() > 0.1 else rng.integers(0, n_classes)
                dets.append([*(l[1:] + jitter), round(rng.uniform(0.001, 1), 2), cls])
        for _ in range(rng.integers(0, 4)):  # false alarms
            p = rng.uniform(0, 500, 2)
            dets.append([*p, *(p + rng.uniform(10, 100, 2)), round(rng.uniform(0.001, 1), 2), rng.integers(0, n_classes)])
        dets = np.array(dets, float).reshape(-1, 6)
        if len(dets):  # valid boxes only
            dets[:, 2:4] = np.maximum(dets[:, 2:4], dets[:, 0:2] + 1)
        images.append((labels.astype(float), dets))
    return images


if __name__ == "__main__":
    images = random_case()
    expected = metrics(images)
    case = [{"labels": l.tolist(), "preds": d.tolist()} for l, d in images]
    with open(__file__.replace("metrics_reference.py", "metrics_random.json"), "w") as f:
        json.dump({"images": case, "expected": expected}, f)
    print({k: np.round(v, 4).tolist() for k, v in expected.items()})
