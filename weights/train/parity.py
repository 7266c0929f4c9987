"""Check that the engine computes what PyTorch computes for an exported checkpoint: `model.py` (dropout
off) and `utm detect --dump` run on the same letterboxed frame, and their decoded outputs (boxes in
input pixels, objectness, class scores) are compared value for value.

    python3 weights/train/parity.py weights/utm-ugf-far.safetensors --size 640
    python3 weights/train/parity.py my-export.safetensors --size 320 --device cpu --image frame.png

It prints the largest difference and the largest value, and exits 1 where the difference is over
`--tolerance` times the largest value (float32 rounding in two different orders of summation stays
near 1e-5 of it; a wrong gain, layer or input channel is far above). Needs torch and safetensors
(requirements.txt) and a built `utm` (`--cli`, else UTM_CLI, else target/release/utm).
"""
import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))


def engine_dump(cli, weights, image, size, device, out):
    """`utm detect --dump` of `image`: the network input and the decoded output, as tensors."""
    from safetensors.torch import load_file
    cmd = [cli, "detect", "--image", str(image), "--weights", str(weights), "--device", device, "--size", str(size), "--dump", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"utm detect failed: {done.stderr.strip()}")
    return load_file(str(out))


def fused_gain(meta, x):
    """What the engine multiplies UGF's fused feature by at the input `x` (docs/model.md section 3):
    with `fused_scale` `input_area`, (long side / imgsz)^2; else nothing."""
    if meta.get("fused_scale") != "input_area":
        return 1.0
    import scales
    imgsz = int(meta["imgsz"])
    return scales.gain_at(1.0, (imgsz, imgsz), max(x.shape[2:]))


def torch_output(weights, x):
    """`model.py`'s decoded output for the engine's network input `x`, dropout off."""
    import torch
    import nets
    meta, state = nets.read_checkpoint(str(weights))
    kind = nets.checkpoint_kind(meta)
    if kind not in ("ugf", "va", "tod"):
        raise SystemExit(f"{weights}: {kind}, not a checkpoint train.py exports (ugf, va or tod)")
    model = nets.make_model(kind, nets.checkpoint_anchors(meta), float(meta.get("dropout_rate", 0.2)))
    missing, unexpected = model.load_state_dict(state, strict=False)
    missing = [k for k in missing if not k.endswith("anchors")]
    if missing or unexpected:
        raise SystemExit(f"{weights}: keys model.py does not match: missing {missing[:3]}, unexpected {unexpected[:3]}")
    model.eval()
    if kind == "tod":
        x = x[:, nets.TOD_INPUT]
    else:
        model.set_mc(False)
        model.fused_gain = fused_gain(meta, x)
    with torch.no_grad():
        return model.model[-1].decode(model(x))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("weights", help="an exported .safetensors checkpoint")
    ap.add_argument("--size", type=int, default=320, help="letterbox size (default 320)")
    ap.add_argument("--device", default="reference", help="utm's backend: reference (default), cpu or gpu")
    ap.add_argument("--image", default=str(ROOT / "weights" / "example" / "images" / "example.png"), help="the frame (default: the example frame)")
    ap.add_argument("--tolerance", type=float, default=1e-4, help="largest difference allowed, as a share of the largest value (default 1e-4)")
    ap.add_argument("--cli", default=os.environ.get("UTM_CLI") or str(ROOT / "target" / "release" / "utm"), help="the utm binary")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        dump = engine_dump(a.cli, a.weights, a.image, a.size, a.device, Path(tmp) / "dump.safetensors")
    x, ref = dump["input"].float(), dump["raw"].float()
    out = torch_output(a.weights, x)
    if out.shape != ref.shape:
        raise SystemExit(f"outputs of different shapes: PyTorch {tuple(out.shape)}, utm {tuple(ref.shape)}")
    diff, top = (out - ref).abs().max().item(), ref.abs().max().item()
    ok = diff <= a.tolerance * top
    print(f"{a.weights} at {a.size} (input {x.shape[3]}x{x.shape[2]}, utm --device {a.device}): largest difference "
          f"{diff:.2g} of values up to {top:.4g} ({diff / top:.2g} of it): {'ok' if ok else 'OVER the tolerance'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
