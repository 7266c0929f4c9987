"""The same network in PyTorch (eager) and ONNX Runtime on the same cores as utm, for the CPU
rows of BENCHMARKS.md. The network is built by the project's own training code
(weights/train/model.py) and loaded with the checkpoint utm runs; before anything is timed, its
decoded output on utm's own network input (`utm detect --dump`) must equal utm's.

Needs torch, onnx, onnxruntime, numpy and safetensors from PyPI (not installed by CI):

    cargo build --release --examples
    python3 benches/ort_pytorch.py --utm target/release/utm --threads 2 \\
        --checkpoint weights/utm-ugf.safetensors --size 320 [--mc 5] \\
        [--frame target/release/examples/cpu_frame [--reference]]

Prints one JSON object: the agreement with utm, and the median (and least) latency of PyTorch and
ONNX Runtime (with --mc: PyTorch also with MC dropout on, T passes, as the paper's code runs it).
With --frame, utm's fast CPU backend (and with --reference the CPU reference) is timed in the same
run on the same threads, before and after the others, by `examples/cpu_frame`.
"""

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "weights" / "train"))
import model as recipe  # noqa: E402

EXAMPLE = ROOT / "weights" / "example" / "images" / "example.png"


class Decoded(torch.nn.Module):
    """The network with its Detect decode, as utm runs it: (1, rows, no) in input pixels."""

    def __init__(self, net):
        super().__init__()
        self.net = net

    def forward(self, x):
        return self.net.model[-1].decode(self.net(x))


def read_checkpoint(path):
    """A utm checkpoint's metadata and float weights (as weights/train/train.py reads them,
    without the training-only imports that module needs)."""
    from safetensors import safe_open
    with safe_open(path, "pt") as f:
        meta = dict(f.metadata() or {})
        state = {k: f.get_tensor(k) for k in f.keys()}
    return meta, {k: v.float() if v.is_floating_point() else v for k, v in state.items()}


def load(path):
    meta, state = read_checkpoint(path)
    cfg = json.loads(meta["config"])
    if "fusion_method" in meta:
        net = recipe.UTM(cfg, meta["fusion_method"], float(meta.get("dropout_rate", 0.2)), json.loads(meta.get("dropout_on_layer", "[3, 4]")), int(meta.get("dropout_T", 5)))
    else:
        net = recipe.YOLOv5(cfg)
    missing, _ = net.load_state_dict(state, strict=False)
    missing = [k for k in missing if not k.endswith("num_batches_tracked")]
    if missing:
        raise SystemExit(f"{path}: the recipe's model has no weights for {missing[:5]}")
    return net.eval(), meta


def utm_dump(utm, checkpoint, size, tmp):
    dump = Path(tmp) / "dump.safetensors"
    subprocess.run([utm, "detect", "--device", "reference", "--weights", str(checkpoint), "--size", str(size), "--image", str(EXAMPLE), "--dump", str(dump)], check=True, capture_output=True)
    from safetensors.numpy import load_file
    return load_file(str(dump))


def timed_ms(run, reps):
    """(median, least) of `reps` warm runs, in milliseconds."""
    run()
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        run()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times), min(times)


def utm_frame(frame, checkpoint, size, shape, mc, threads, reps, reference):
    """utm's warm frame times from examples/cpu_frame: {device: (median, least)} in ms."""
    w, h = shape[3], shape[2]
    cmd = [frame, str(checkpoint), f"{w}x{h}", str(mc or 1), str(reps)] + (["--reference"] if reference else [])
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, env={**os.environ, "UTM_THREADS": str(threads)}).stdout
    found = {}
    for line in out.splitlines():
        m = re.match(r"(.+?)\s+best\s+([\d.]+) ms\s+median\s+([\d.]+) ms", line)
        if m:
            found["utm_reference" if m.group(1).startswith("reference") else "utm_fast_cpu"] = (float(m.group(3)), float(m.group(2)))
    return found


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--utm", required=True)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--size", type=int, required=True)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--mc", type=int, default=0, help="PyTorch (and utm) with MC dropout on and this many passes")
    ap.add_argument("--frame", help="examples/cpu_frame, to time utm in the same run")
    ap.add_argument("--reference", action="store_true", help="with --frame: the CPU reference too")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    net, meta = load(a.checkpoint)
    with tempfile.TemporaryDirectory() as tmp:
        dumped = utm_dump(a.utm, a.checkpoint, a.size, tmp)
        x = torch.from_numpy(dumped["input"].astype(np.float32))
        want = dumped["raw"].astype(np.float32)
        decoded = Decoded(net)
        if hasattr(net, "set_mc"):
            net.set_mc(False)
        with torch.no_grad():
            got = decoded(x).numpy()
        scale = float(np.abs(want).max())
        err = float(np.abs(got - want).max())
        out = {"checkpoint": str(a.checkpoint), "input": list(x.shape), "threads": a.threads,
               "max_abs_diff_vs_utm": err, "relative_to_max": err / scale}
        if err / scale > 1e-4:
            out["error"] = "the recipe's network does not compute what utm computes; not timed"
            print(json.dumps(out))
            raise SystemExit(1)
        def record(name, times):
            out[f"{name}_ms"], out[f"{name}_least_ms"] = round(times[0], 2), round(times[1], 2)

        def utm_run(tag):
            if a.frame:
                for name, times in utm_frame(a.frame, a.checkpoint, a.size, list(x.shape), a.mc, a.threads, a.reps, a.reference and tag == "before").items():
                    record(f"{name}_{tag}", times)

        utm_run("before")
        with torch.no_grad():
            record("pytorch", timed_ms(lambda: decoded(x), a.reps))
        if a.mc:
            net.set_mc(True)
            net.T = a.mc
            with torch.no_grad():
                record(f"pytorch_mc{a.mc}", timed_ms(lambda: decoded(x), max(3, a.reps // 4)))
            net.set_mc(False)
        import onnxruntime as ort
        onnx_path = Path(tmp) / "net.onnx"
        torch.onnx.export(decoded, x, str(onnx_path), opset_version=17, input_names=["x"], output_names=["rows"], dynamo=False)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = a.threads
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        sess = ort.InferenceSession(str(onnx_path), opts, providers=["CPUExecutionProvider"])
        xn = x.numpy()
        ort_rows = sess.run(None, {"x": xn})[0]
        out["ort_max_abs_diff_vs_utm"] = float(np.abs(ort_rows - want).max())
        record("onnxruntime", timed_ms(lambda: sess.run(None, {"x": xn}), a.reps))
        utm_run("after")
        out["versions"] = {"torch": torch.__version__, "onnxruntime": ort.__version__}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
