"""The YOLOv5 (v6.0) detection loss: targets assigned to anchors within a 4x shape ratio in the cell
and its two nearest neighbours, CIoU box loss, objectness BCE with the IoU as target (balanced
4 / 1 / 0.4 over P3-P5), class BCE when there is more than one class."""
import math

import torch
import torch.nn as nn
import torch.nn.functional as F


def ciou(box1, box2, eps=1e-7):
    """Complete IoU of (n, 4) boxes in (cx, cy, w, h)."""
    b1x1, b1x2 = box1[:, 0] - box1[:, 2] / 2, box1[:, 0] + box1[:, 2] / 2
    b1y1, b1y2 = box1[:, 1] - box1[:, 3] / 2, box1[:, 1] + box1[:, 3] / 2
    b2x1, b2x2 = box2[:, 0] - box2[:, 2] / 2, box2[:, 0] + box2[:, 2] / 2
    b2y1, b2y2 = box2[:, 1] - box2[:, 3] / 2, box2[:, 1] + box2[:, 3] / 2
    inter = (torch.min(b1x2, b2x2) - torch.max(b1x1, b2x1)).clamp(0) * (torch.min(b1y2, b2y2) - torch.max(b1y1, b2y1)).clamp(0)
    w1, h1 = box1[:, 2], box1[:, 3] + eps
    w2, h2 = box2[:, 2], box2[:, 3] + eps
    union = w1 * h1 + w2 * h2 - inter + eps
    iou = inter / union
    cw = torch.max(b1x2, b2x2) - torch.min(b1x1, b2x1)
    ch = torch.max(b1y2, b2y2) - torch.min(b1y1, b2y1)
    c2 = cw ** 2 + ch ** 2 + eps
    rho2 = ((box2[:, 0] - box1[:, 0]) ** 2 + (box2[:, 1] - box1[:, 1]) ** 2)
    v = (4 / math.pi ** 2) * torch.pow(torch.atan(w2 / h2) - torch.atan(w1 / h1), 2)
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps)).clamp(min=eps)  # 0, not 0/0, for two equal boxes
    return iou - (rho2 / c2 + v * alpha)


class YoloLoss:
    def __init__(self, detect, imgsz, anchor_t=4.0):
        self.na, self.nl, self.nc = detect.na, detect.nl, detect.nc
        self.anchors = detect.anchors  # (nl, na, 2) in stride units
        self.balance = [4.0, 1.0, 0.4]
        self.box_gain = 0.05 * 3 / self.nl
        self.obj_gain = 1.0 * (imgsz / 640) ** 2 * 3 / self.nl
        self.cls_gain = 0.5 * self.nc / 80 * 3 / self.nl
        self.anchor_t = anchor_t
        self.bce = nn.BCEWithLogitsLoss()

    def build_targets(self, p, targets):
        """targets (nt, 6): image, class, cx, cy, w, h (normalised)."""
        na, nt = self.na, targets.shape[0]
        tbox, indices, anch, tcls = [], [], [], []
        dev = targets.device
        gain = torch.ones(7, device=dev)
        ai = torch.arange(na, device=dev).float().view(na, 1).repeat(1, nt)
        targets = torch.cat((targets.repeat(na, 1, 1), ai[:, :, None]), 2)
        g = 0.5
        off = torch.tensor([[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1]], device=dev).float() * g
        for i in range(self.nl):
            anchors, shape = self.anchors[i], p[i].shape
            gain[2:6] = torch.tensor(shape, device=dev)[[3, 2, 3, 2]].float()
            t = targets * gain
            if nt:
                r = t[..., 4:6] / anchors[:, None]
                j = torch.max(r, 1 / r).max(2)[0] < self.anchor_t
                t = t[j]
                gxy = t[:, 2:4]
                gxi = gain[[2, 3]] - gxy
                j, k = ((gxy % 1 < g) & (gxy > 1)).T
                l, m = ((gxi % 1 < g) & (gxi > 1)).T
                j = torch.stack((torch.ones_like(j), j, k, l, m))
                t = t.repeat((5, 1, 1))[j]
                offsets = (torch.zeros_like(gxy)[None] + off[:, None])[j]
            else:
                t = targets[0]
                offsets = 0
            b, c = t[:, :2].long().T
            gxy, gwh = t[:, 2:4], t[:, 4:6]
            gij = (gxy - offsets).long()
            gi, gj = gij.T
            a = t[:, 6].long()
            indices.append((b, a, gj.clamp_(0, shape[2] - 1), gi.clamp_(0, shape[3] - 1)))
            tbox.append(torch.cat((gxy - gij, gwh), 1))
            anch.append(anchors[a])
            tcls.append(c)
        return tcls, tbox, indices, anch

    def __call__(self, p, targets):
        dev = p[0].device
        lbox, lobj, lcls = torch.zeros(1, device=dev), torch.zeros(1, device=dev), torch.zeros(1, device=dev)
        tcls, tbox, indices, anch = self.build_targets(p, targets)
        for i, pi in enumerate(p):
            b, a, gj, gi = indices[i]
            tobj = torch.zeros_like(pi[..., 0])
            if b.shape[0]:
                ps = pi[b, a, gj, gi]
                pxy = ps[:, :2].sigmoid() * 2 - 0.5
                pwh = (ps[:, 2:4].sigmoid() * 2) ** 2 * anch[i]
                iou = ciou(torch.cat((pxy, pwh), 1), tbox[i])
                lbox = lbox + (1.0 - iou).mean()
                tobj[b, a, gj, gi] = iou.detach().clamp(0).type(tobj.dtype)
                if self.nc > 1:
                    t = torch.zeros_like(ps[:, 5:])
                    t[range(b.shape[0]), tcls[i]] = 1.0
                    lcls = lcls + self.bce(ps[:, 5:], t)
            lobj = lobj + self.bce(pi[..., 4], tobj) * self.balance[i]
        bs = p[0].shape[0]
        loss = lbox * self.box_gain + lobj * self.obj_gain + lcls * self.cls_gain
        return loss * bs, torch.cat((lbox, lobj, lcls)).detach()


def distillation(p, q, yolo, floor=0.01):
    """How far a student's raw outputs `p` are from a teacher's `q` on the same frames (per level
    (n, na, ny, nx, no), the same anchors), in the units of `yolo` (a YoloLoss) so that a frame
    weighs as much here as in the detection loss. Objectness: the binary KL divergence from the
    teacher's probability at every position (0 where they agree), balanced over the levels as the
    detection loss; boxes: 1 - CIoU between the two decoded boxes at the positions the teacher
    gives at least `floor`, weighted by its objectness; classes likewise when there is more than
    one. Returns the loss times the frames and its (box, obj, cls) parts."""
    dev = p[0].device
    lbox, lobj, lcls = torch.zeros(1, device=dev), torch.zeros(1, device=dev), torch.zeros(1, device=dev)
    for i, (ps, qs) in enumerate(zip(p, q)):
        t = qs[..., 4].sigmoid()
        kl = F.binary_cross_entropy_with_logits(ps[..., 4], t) - F.binary_cross_entropy_with_logits(qs[..., 4], t)
        lobj = lobj + kl * yolo.balance[i]
        keep = t > floor
        if not keep.any():
            continue
        w, sp, sq = t[keep], ps[keep], qs[keep]
        anchors = yolo.anchors[i].view(1, -1, 1, 1, 2).expand(*ps.shape[:4], 2)[keep]
        box = [torch.cat((r[:, :2].sigmoid() * 2 - 0.5, (r[:, 2:4].sigmoid() * 2) ** 2 * anchors), 1) for r in (sp, sq)]
        lbox = lbox + (w * (1.0 - ciou(*box))).sum() / w.sum()
        if yolo.nc > 1:
            tc = sq[:, 5:].sigmoid()
            cls = F.binary_cross_entropy_with_logits(sp[:, 5:], tc, reduction="none") - \
                F.binary_cross_entropy_with_logits(sq[:, 5:], tc, reduction="none")
            lcls = lcls + (w[:, None] * cls).sum() / (w.sum() * yolo.nc)
    loss = lbox * yolo.box_gain + lobj * yolo.obj_gain + lcls * yolo.cls_gain
    return loss * p[0].shape[0], torch.cat((lbox, lobj, lcls)).detach()
