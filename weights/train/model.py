"""UTM and YOLOv5 (v6.0) in PyTorch, exactly as the engine's docs/model.md defines them.

State-dict keys match the reference implementation: `model.{i}.*` for the YOLOv5 graph,
`aux_encoder.{i}.*` for UTM's radar branch (layers 0-4), `query_conv.*` / `att_conv.*` for the
attention fusions. BatchNorm eps is 1e-3; MC dropout sits between a conv2d and its BatchNorm.
"""
import math

import torch
import torch.nn as nn
import torch.nn.functional as F

BN_EPS = 1e-3
BN_MOMENTUM = 0.03
DROPOUT_RATE = 0.2  # the paper's MC dropout rate p


def mc_dropout(y, p):
    """Inverted dropout with a byte-wide mask (p quantised to 1/256: 0.2 -> 51/256): several times
    cheaper on the CPU than torch's Bernoulli sampling, which dominated a training step."""
    keep = torch.empty(y.shape, dtype=torch.uint8).random_() >= round(p * 256)
    return torch.where(keep, y * (1.0 / (1.0 - p)), 0.0)


class Conv(nn.Module):
    """conv2d (no bias) -> [MC dropout] -> BatchNorm -> SiLU."""

    def __init__(self, c1, c2, k=1, s=1, p=None):
        super().__init__()
        self.conv = nn.Conv2d(c1, c2, k, s, k // 2 if p is None else p, bias=False)
        self.bn = nn.BatchNorm2d(c2, eps=BN_EPS, momentum=BN_MOMENTUM)
        self.drop_p = 0.0  # set on the dropout layers; active while `mc` is on

    def forward(self, x):
        y = self.conv(x)
        if self.drop_p > 0 and getattr(self, "mc", False):
            y = mc_dropout(y, self.drop_p)
        return F.silu(self.bn(y))


class Bottleneck(nn.Module):
    def __init__(self, c1, c2, shortcut=True):
        super().__init__()
        self.cv1 = Conv(c1, c2, 1)
        self.cv2 = Conv(c2, c2, 3)
        self.add = shortcut and c1 == c2

    def forward(self, x):
        y = self.cv2(self.cv1(x))
        return x + y if self.add else y


class C3(nn.Module):
    def __init__(self, c1, c2, n=1, shortcut=True):
        super().__init__()
        c_ = c2 // 2
        self.cv1 = Conv(c1, c_, 1)
        self.cv2 = Conv(c1, c_, 1)
        self.cv3 = Conv(2 * c_, c2, 1)
        self.m = nn.Sequential(*(Bottleneck(c_, c_, shortcut) for _ in range(n)))

    def forward(self, x):
        return self.cv3(torch.cat((self.m(self.cv1(x)), self.cv2(x)), 1))


class SPPF(nn.Module):
    def __init__(self, c1, c2, k=5):
        super().__init__()
        c_ = c1 // 2
        self.cv1 = Conv(c1, c_, 1)
        self.cv2 = Conv(c_ * 4, c2, 1)
        self.k = k

    def forward(self, x):
        x = self.cv1(x)
        y1 = F.max_pool2d(x, self.k, 1, self.k // 2)
        y2 = F.max_pool2d(y1, self.k, 1, self.k // 2)
        y3 = F.max_pool2d(y2, self.k, 1, self.k // 2)
        return self.cv2(torch.cat((x, y1, y2, y3), 1))


class Upsample(nn.Module):
    def forward(self, x):
        return F.interpolate(x, scale_factor=2, mode="nearest")


class Concat(nn.Module):
    def forward(self, xs):
        return torch.cat(xs, 1)


class Detect(nn.Module):
    def __init__(self, nc, anchors, ch, strides):
        super().__init__()
        self.nc, self.no = nc, nc + 5
        self.nl, self.na = len(anchors), len(anchors[0]) // 2
        a = torch.tensor(anchors, dtype=torch.float32).view(self.nl, -1, 2)
        self.register_buffer("anchors", a / torch.tensor(strides, dtype=torch.float32).view(-1, 1, 1))
        self.stride = strides
        self.m = nn.ModuleList(nn.Conv2d(c, self.no * self.na, 1) for c in ch)
        for mi, s in zip(self.m, strides):  # YOLOv5's prior biases
            b = mi.bias.view(self.na, -1)
            b.data[:, 4] += math.log(8 / (640 / s) ** 2)
            b.data[:, 5:] += math.log(0.6 / (nc - 0.99)) if nc > 1 else 0.0

    def forward(self, xs):
        """Raw per-level maps (bs, na, ny, nx, no) for the loss."""
        out = []
        for i, x in enumerate(xs):
            y = self.m[i](x)
            bs, _, ny, nx = y.shape
            out.append(y.view(bs, self.na, self.no, ny, nx).permute(0, 1, 3, 4, 2).contiguous())
        return out

    def decode(self, raw):
        """docs/model.md section 4: (bs, rows, no) in input pixels."""
        rows = []
        for i, p in enumerate(raw):
            bs, na, ny, nx, no = p.shape
            s = self.stride[i]
            gy, gx = torch.meshgrid(torch.arange(ny), torch.arange(nx), indexing="ij")
            grid = torch.stack((gx, gy), -1).view(1, 1, ny, nx, 2).float()
            y = p.sigmoid()
            xy = (y[..., :2] * 2 - 0.5 + grid) * s
            wh = (y[..., 2:4] * 2) ** 2 * self.anchors[i].view(1, na, 1, 1, 2) * s
            rows.append(torch.cat((xy, wh, y[..., 4:]), -1).view(bs, -1, no))
        return torch.cat(rows, 1)


def width(c, w):
    return math.ceil(c * w / 8) * 8


def build_layers(cfg, ch_in=3, upto=None):
    """The YOLOv5 graph of `cfg` (the model yaml as a dict): modules, their `from`, output channels."""
    nc, gd, gw = cfg["nc"], cfg["depth_multiple"], cfg["width_multiple"]
    rows = cfg["backbone"] + cfg["head"]
    if upto is not None:
        rows = rows[:upto]
    strides = [8, 16, 32]
    layers, froms, chs = [], [], []
    for i, (f, n, m, args) in enumerate(rows):
        n = max(round(n * gd), 1) if n > 1 else n
        cin = ch_in if i == 0 else chs[f if isinstance(f, int) else f[0]] if f != -1 else chs[-1]
        if m == "Conv":
            c2 = width(args[0], gw)
            mod = Conv(cin, c2, *args[1:])
        elif m == "C3":
            c2 = width(args[0], gw)
            mod = C3(cin, c2, n, *args[1:])
        elif m == "SPPF":
            c2 = width(args[0], gw)
            mod = SPPF(cin, c2, *args[1:])
        elif m == "nn.Upsample":
            c2, mod = cin, Upsample()
        elif m == "Concat":
            c2 = sum(chs[j] if j != -1 else chs[-1] for j in f)
            mod = Concat()
        elif m == "Detect":
            mod = Detect(nc, cfg["anchors"], [chs[j] for j in f], strides)
            c2 = 0
        else:
            raise ValueError(f"module {m}")
        layers.append(mod)
        froms.append(f)
        chs.append(c2)
    return nn.Sequential(*layers), froms, chs


def run_layers(layers, froms, x, start=0, outputs=None, replace=None):
    """Run layers[start:] on x; `outputs` holds earlier layer outputs; `replace` swaps a layer's output."""
    outputs = outputs if outputs is not None else {}
    for i in range(start, len(layers)):
        f = froms[i]
        if isinstance(f, int):
            inp = x if f == -1 else outputs[f]
        else:
            inp = [x if j == -1 else outputs[j] for j in f]
        x = layers[i](inp)
        if replace is not None and i in replace:
            x = replace[i](x)
        outputs[i] = x
    return x


class YOLOv5(nn.Module):
    """A plain YOLOv5 detector (the paper's TOD / SOD baselines)."""

    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        self.model, self.froms, _ = build_layers(cfg)

    def forward(self, x):
        return run_layers(self.model, self.froms, x)


class UTM(nn.Module):
    """UTM: thermal main branch `model.0..4`, radar `aux_encoder.0..4`, MC dropout on `dropout_on_layer`,
    mean and unbiased variance over T passes, fusion, then `model.5..` on the fused feature."""

    FUSIONS = ("spatial_variance_self_guidence", "vanilla_addition")

    def __init__(self, cfg, fusion="spatial_variance_self_guidence", p=DROPOUT_RATE, layers=(3, 4), T=5):
        super().__init__()
        assert fusion in self.FUSIONS, fusion
        self.cfg, self.fusion, self.p, self.drop_layers, self.T = cfg, fusion, p, tuple(layers), T
        self.model, self.froms, self.chs = build_layers(cfg)
        self.aux_encoder, _, _ = build_layers(cfg, upto=5)
        self.fused_gain = 1.0  # training only: see `fused_readers`
        for seq in (self.model, self.aux_encoder):
            for i in self.drop_layers:
                for m in seq[i].modules():
                    if isinstance(m, Conv):
                        m.drop_p = p
        self.set_mc(True)

    def set_mc(self, on):
        for m in self.modules():
            if isinstance(m, Conv):
                m.mc = on

    def mc_on(self):
        return any(getattr(m, "mc", False) and m.drop_p > 0 for m in self.modules() if isinstance(m, Conv))

    def branch(self, seq, x):
        """Layers 0-4 T times (layers before the first dropout layer once): mean and unbiased variance."""
        first = min(self.drop_layers)
        for i in range(first):
            x = seq[i](x)
        T = self.T if self.mc_on() else 1
        bs = x.shape[0]
        y = x.repeat(T, 1, 1, 1) if T > 1 else x
        for i in range(first, 5):
            y = seq[i](y)
        y = y.view(T, bs, *y.shape[1:])
        mean = y.mean(0)
        # unbiased variance, written out: torch.var is ten times slower here on the CPU
        var = ((y - mean) ** 2).sum(0) / (T - 1) if T > 1 else torch.zeros_like(mean)
        return mean, var

    def forward(self, x, return_maps=False, valid=None):
        """`valid` (bs, 1, h, w) bool at the fused feature's resolution (stride 8), or None: the
        positions of each frame's own letterbox inside a larger batch canvas, so that UGF's
        softmax over positions runs over the frame alone, as the engine computes it."""
        main_in = x[:, 2:3].expand(-1, 3, -1, -1)
        aux_in = x[:, 0:1].expand(-1, 3, -1, -1)
        mm, vm = self.branch(self.model, main_in)
        ma, va = self.branch(self.aux_encoder, aux_in)
        if self.fusion == "vanilla_addition":
            fused = mm + ma
        else:
            fused = softmax_hw(vm, valid) * mm + softmax_hw(va, valid) * ma
            if self.fused_gain != 1.0:
                fused = fused * self.fused_gain
        outputs = {4: fused}
        out = run_layers(self.model, self.froms, fused, start=5, outputs=outputs)
        return (out, {"main_var": vm, "aux_var": va}) if return_maps else out


def fused_readers(utm):
    """(Conv, input channels) of every convolution that reads UTM's fused feature F, the output of
    layer 4: the next layer's conv, and cv1 and cv2 of the C3 after each Concat that takes layer 4
    (in the v6.0 graph layer 5, and layer 17 on the last channels of layer 16's Concat).

    UGF's F is a softmax over the h*w positions times the features, about 1/(h*w) of them (1/1280
    for a 320x256 frame). Trained as is, layer 5's conv output falls far below BatchNorm's eps and
    the skip into the stride-8 head is nearly unused: the weights that read F would have to be about
    h*w times their neighbours. Training therefore runs F times a constant `fused_gain` and the
    export multiplies these readers' weights by it: the engine's graph (docs/model.md section 3) is
    unchanged and computes what was trained."""
    readers = []
    for i in range(5, len(utm.model)):
        f = utm.froms[i]
        srcs = [i - 1 if j == -1 else j for j in (f if isinstance(f, list) else [f])]
        if 4 not in srcs:
            continue
        layer = utm.model[i]
        if isinstance(layer, Conv):
            readers.append((layer, slice(None)))
        elif isinstance(layer, Concat) and isinstance(utm.model[i + 1], C3) and utm.froms[i + 1] == -1:
            start = sum(utm.chs[j] for j in srcs[:srcs.index(4)])
            part = slice(start, start + utm.chs[4])
            readers += [(utm.model[i + 1].cv1, part), (utm.model[i + 1].cv2, part)]
        else:
            raise ValueError(f"layer {i} reads the fused feature and is neither a Conv nor a Concat before a C3")
    return readers


@torch.no_grad()
def scale_fused_readers(utm, factor):
    """Multiply the weights that read F (`fused_readers`) by `factor`: with F divided by `factor`,
    the network computes the same."""
    for conv, part in fused_readers(utm):
        conv.conv.weight[:, part] *= factor


@torch.no_grad()
def adopt_fused_gain(utm, gain):
    """Make a UGF trained with F unscaled compute the same with F times `gain`: a reader of all of
    F keeps its weights (they are at their natural size) and its BatchNorm takes the larger output
    (statistics scaled, its scale corrected for eps); a reader of part of its input has the
    weights on F divided by `gain`."""
    for conv, part in fused_readers(utm):
        if part == slice(None):
            bn = conv.bn
            v = bn.running_var.clone()
            bn.weight *= torch.sqrt((gain * gain * v + bn.eps) / (gain * gain * (v + bn.eps)))
            bn.running_mean *= gain
            bn.running_var *= gain * gain
        else:
            conv.conv.weight[:, part] /= gain
    utm.fused_gain = gain


def softmax_hw(v, valid=None):
    """UGF's weights: softmax over the h x w positions of each channel of sigmoid(v); with `valid`
    (bs, 1, h, w) bool, over the valid positions only, the others weighted 0."""
    s = torch.sigmoid(v)
    if valid is not None:
        s = s.masked_fill(~valid, float("-inf"))
    b, c, h, w = s.shape
    return torch.softmax(s.view(b, c, h * w), -1).view(b, c, h, w)


def yolov5_config(nc=1, depth=0.33, width_mult=0.25, anchors=None):
    """The yolov5{n,s,...}.yaml v6.0 graph as a dict."""
    return {
        "nc": nc, "depth_multiple": depth, "width_multiple": width_mult,
        "anchors": anchors or [[10, 13, 16, 30, 33, 23], [30, 61, 62, 45, 59, 119], [116, 90, 156, 198, 373, 326]],
        "backbone": [[-1, 1, "Conv", [64, 6, 2, 2]], [-1, 1, "Conv", [128, 3, 2]], [-1, 3, "C3", [128]],
                     [-1, 1, "Conv", [256, 3, 2]], [-1, 6, "C3", [256]], [-1, 1, "Conv", [512, 3, 2]],
                     [-1, 9, "C3", [512]], [-1, 1, "Conv", [1024, 3, 2]], [-1, 3, "C3", [1024]],
                     [-1, 1, "SPPF", [1024, 5]]],
        "head": [[-1, 1, "Conv", [512, 1, 1]], [-1, 1, "nn.Upsample", ["None", 2, "nearest"]],
                 [[-1, 6], 1, "Concat", [1]], [-1, 3, "C3", [512, False]], [-1, 1, "Conv", [256, 1, 1]],
                 [-1, 1, "nn.Upsample", ["None", 2, "nearest"]], [[-1, 4], 1, "Concat", [1]],
                 [-1, 3, "C3", [256, False]], [-1, 1, "Conv", [256, 3, 2]], [[-1, 14], 1, "Concat", [1]],
                 [-1, 3, "C3", [512, False]], [-1, 1, "Conv", [512, 3, 2]], [[-1, 10], 1, "Concat", [1]],
                 [-1, 3, "C3", [1024, False]], [[17, 20, 23], 1, "Detect", ["nc", "anchors"]]],
    }
