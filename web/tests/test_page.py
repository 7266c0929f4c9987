"""The page in a real browser: headless Chromium (WebGPU on SwiftShader, a CPU fallback adapter)
driven over WebDriver by chromedriver, against a static server of web/dist. The sample frame's
detections must equal `utm detect --json` on the same files (scores within 1e-3, corners within
0.5 px, the tolerances of the native GPU tests), and a damaged file must show an error, not an
empty scene. Needs `web/build.sh` run first, `chromium` and `chromedriver`; skipped without them
unless UTM_REQUIRE_BROWSER=1 (CI), when their absence fails."""

import base64
import functools
import http.server
import json
import os
import pathlib
import shutil
import socket
import subprocess
import threading
import time
import urllib.error
import urllib.request

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
DIST = ROOT / "web" / "dist"
EXAMPLE = ROOT / "weights" / "example"
SAMPLES = 5  # the page's default MC passes
BENCH = os.environ.get("UTM_WEB_BENCH")  # write the frame times here (benches/web.sh)


def need(what, ok):
    if not ok:
        if os.environ.get("UTM_REQUIRE_BROWSER") == "1":
            pytest.fail(f"{what} is missing (UTM_REQUIRE_BROWSER=1)")
        pytest.skip(f"{what} is missing")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cli():
    for p in [os.environ.get("UTM_CLI"), ROOT / "target/release/utm", ROOT / "target/debug/utm"]:
        if p and pathlib.Path(p).exists():
            return str(p)
    return None


class Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass

    def guess_type(self, path):
        # wasm must be served as application/wasm for streaming compilation.
        return "application/wasm" if str(path).endswith(".wasm") else super().guess_type(path)


class WebDriver:
    """The few WebDriver commands the test needs, over chromedriver's HTTP endpoint."""

    def __init__(self, port):
        self.base = f"http://127.0.0.1:{port}"
        caps = {"capabilities": {"alwaysMatch": {"browserName": "chrome", "goog:chromeOptions": {
            "binary": shutil.which("chromium") or shutil.which("chromium-browser"),
            "args": ["--headless=new", "--no-sandbox", "--enable-unsafe-webgpu", "--disable-dev-shm-usage"],
        }}}}
        self.session = self.call("POST", "/session", caps)["sessionId"]
        self.call("POST", f"/session/{self.session}/timeouts", {"script": 900_000, "pageLoad": 120_000})

    def call(self, method, path, body=None):
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(self.base + path, data=data, method=method, headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(req, timeout=1000) as r:
                return json.loads(r.read())["value"]
        except urllib.error.HTTPError as e:
            raise AssertionError(f"WebDriver {method} {path}: {e.read().decode()[:2000]}") from None

    def open(self, url):
        self.call("POST", f"/session/{self.session}/url", {"url": url})

    def run(self, script):
        """Run async `script` (its body awaits; it returns a JSON-able value) in the page."""
        wrapped = "const done = arguments[arguments.length - 1];\n(async () => {" + script + "})()" \
                  ".then((v) => done({ok: true, value: v}), (e) => done({ok: false, error: String(e && e.message || e)}));"
        return self.call("POST", f"/session/{self.session}/execute/async", {"script": wrapped, "args": []})

    def quit(self):
        try:
            self.call("DELETE", f"/session/{self.session}")
        except Exception:
            pass


@pytest.fixture(scope="module")
def page():
    need("web/dist (run web/build.sh)", (DIST / "index.html").exists() and (DIST / "pkg").exists())
    need("chromium", shutil.which("chromium") or shutil.which("chromium-browser"))
    need("chromedriver", shutil.which("chromedriver"))
    port = free_port()
    server = http.server.ThreadingHTTPServer(("127.0.0.1", port), functools.partial(Quiet, directory=str(DIST)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    dport = free_port()
    driver = subprocess.Popen(["chromedriver", f"--port={dport}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(100):
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{dport}/status", timeout=1)
                break
            except OSError:
                time.sleep(0.1)
        wd = WebDriver(dport)
        wd.open(f"http://127.0.0.1:{port}/index.html")
        started = wd.run("const d = await window.utmPage.ready; return {backend: d.backend, onGpu: d.onGpu, notice: d.notice || null};")
        assert started["ok"], f"the page did not start: {started.get('error')}"
        yield wd, started["value"]
        wd.quit()
    finally:
        driver.kill()
        server.shutdown()


SENSORS = ["--thermal", str(EXAMPLE / "thermal/example.png"), "--radar", str(EXAMPLE / "radar/example.csv"), "--calib", str(EXAMPLE / "calib.json")]


def native_detections(frame=SENSORS):
    """`utm detect --json` on `frame` (CLI arguments) with the page's default settings."""
    exe = cli()
    need("the utm CLI (cargo build)", exe)
    args = [exe, "detect", *frame, "--mc", "--samples", str(SAMPLES), "--device", "cpu", "--json"]
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def assert_same_people(page_dets, want):
    """The page's detections are the CLI's, within the native GPU tests' tolerances."""
    assert want, "the CLI found nobody: the comparison would prove nothing"
    assert len(page_dets) == len(want), f"page {len(page_dets)} detections, CLI {len(want)}"
    for w in want:
        best = max(page_dets, key=lambda p: iou(p, w))
        assert best["name"] == w["name"]
        assert abs(best["score"] - w["score"]) <= 1e-3, (best, w)
        for k in ("x1", "y1", "x2", "y2"):
            assert abs(best[k] - w[k]) <= 0.5, (k, best, w)


def iou(a, b):
    ix = max(0.0, min(a["x2"], b["x2"]) - max(a["x1"], b["x1"]))
    iy = max(0.0, min(a["y2"], b["y2"]) - max(a["y1"], b["y1"]))
    inter = ix * iy
    area = lambda d: (d["x2"] - d["x1"]) * (d["y2"] - d["y1"])
    return inter / (area(a) + area(b) - inter)


def test_sample_frame_matches_the_cli(page):
    wd, started = page
    assert started["onGpu"], f"the page fell back to the CPU: {started['notice']}"
    got = wd.run("const out = await window.utmPage.loadSample(); return {dets: out.detections, maps: Object.keys(out.maps || {}),"
                 " shown: !document.getElementById('outputs').hidden, rows: document.querySelectorAll('#detections tbody tr').length};")
    assert got["ok"], got.get("error")
    want = native_detections()
    assert_same_people(got["value"]["dets"], want)
    v = got["value"]
    assert v["shown"] and v["rows"] == len(want)
    assert {"thermal_variance", "radar_variance", "fused"} <= set(v["maps"])
    if BENCH:
        times = wd.run("const t = []; for (let i = 0; i < 5; i++) { const t0 = performance.now();"
                       " await window.utmPage.run(); t.push(performance.now() - t0); } return t;")
        assert times["ok"], times.get("error")
        pathlib.Path(BENCH).write_text(json.dumps({"adapter": started["backend"], "frame_ms": times["value"], "samples": SAMPLES}))


def test_dropped_pseudo_rgb_frame_matches_the_cli(page):
    """A pseudo-RGB picture dropped alone is recognised as one (the page's "auto") and detected
    as `utm detect --image` does."""
    wd, _ = page
    got = wd.run("await window.utmPage.ready; const r = await fetch('sample/pseudo-rgb.png');"
                 " const out = await window.utmPage.handleFiles([new File([await r.arrayBuffer()], 'example.png')]);"
                 " return out.detections;")
    assert got["ok"], got.get("error")
    assert_same_people(got["value"], native_detections(["--image", str(EXAMPLE / "images/example.png")]))


def test_a_calibration_on_another_depth_scale_is_warned_of(page):
    """The sample frame as shipped gets no warning; with its calibration's max_range set to 50 m
    the page says the checkpoint learnt 12 m, and still detects."""
    wd, _ = page
    calib = json.loads((EXAMPLE / "calib.json").read_text())
    calib["max_range"] = 50.0
    script = ("await window.utmPage.loadSample(); const w = document.getElementById('warning'); const plain = !w.hidden;"
              " const get = async (n) => new File([await (await fetch(n)).arrayBuffer()], n.split('/').pop());"
              " const out = await window.utmPage.handleFiles([await get('sample/thermal.png'), await get('sample/radar.csv'),"
              " new File([" + json.dumps(json.dumps(calib)) + "], 'calib.json')]);"
              " return {plain, shown: !w.hidden, text: w.textContent, found: out.detections.length,"
              " maxRange: window.utmPage.detector().maxRange};")
    got = wd.run(script)
    assert got["ok"], got.get("error")
    v = got["value"]
    assert not v["plain"] and v["maxRange"] == 12, v
    assert v["shown"] and "max_range 12 m" in v["text"] and "50 m" in v["text"] and v["found"] > 0, v


def test_damaged_file_is_an_error_not_an_empty_scene(page):
    wd, _ = page
    png = (EXAMPLE / "thermal/example.png").read_bytes()[:300]
    script = ("const bytes = new Uint8Array(" + json.dumps(list(png)) + ");"
              " let rejected = null; try { await window.utmPage.handleFiles([new File([bytes], 'broken.png')]); }"
              " catch (e) { rejected = String(e.message); }"
              " const err = document.getElementById('error');"
              " return {rejected, shown: !err.hidden, text: err.textContent, outputs: !document.getElementById('outputs').hidden,"
              " result: window.utmResult === null};")
    got = wd.run(script)
    assert got["ok"], got.get("error")
    v = got["value"]
    assert v["rejected"] and "broken.png" in v["rejected"], v
    assert v["shown"] and "broken.png" in v["text"] and not v["outputs"] and v["result"], v


# Page script: the bindings, and the sample's thermal picture alone as `f` (radar channel empty).
THERMAL_FRAME = ("const { Detector, Frame } = await import('./pkg/utm_web.js'); await window.utmPage.ready;"
                 " const r = await fetch('sample/thermal.png'); const f = Frame.fromThermal(new Uint8Array(await r.arrayBuffer()), 'thermal.png');")


def test_reference_fallback_matches_the_cli(page):
    """`?device=reference`: the CPU reference the page falls back to without WebGPU, in wasm."""
    wd, _ = page
    got = wd.run(THERMAL_FRAME + " const d = await Detector.create(undefined, 'reference');"
                 " const out = await d.detect(f, {}); return {onGpu: d.onGpu, dets: out.detections};")
    assert got["ok"], got.get("error")
    assert not got["value"]["onGpu"]
    exe = cli()
    need("the utm CLI (cargo build)", exe)
    args = [exe, "detect", "--thermal", str(EXAMPLE / "thermal/example.png"), "--device", "reference", "--json"]
    want = json.loads(subprocess.run(args, check=True, capture_output=True, text=True).stdout)
    page_dets = got["value"]["dets"]
    assert len(page_dets) == len(want) and want
    for p, w in zip(page_dets, want):
        assert abs(p["score"] - w["score"]) <= 1e-4 and all(abs(p[k] - w[k]) <= 0.1 for k in ("x1", "y1", "x2", "y2")), (p, w)


def test_dropped_checkpoints_replace_the_model_or_are_errors(page):
    """A dropped checkpoint replaces the built-in one (the shipped bytes again, so the sample's
    people stay the CLI's); a damaged one is an error naming the file, and the old model stays."""
    wd, _ = page
    shipped = (ROOT / "weights/utm-ugf.safetensors").read_bytes()
    got = wd.run("await window.utmPage.ready; const b64 = " + json.dumps(base64.b64encode(shipped[:4096]).decode()) + ";"
                 " const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0)); let rejected = null;"
                 " try { await window.utmPage.handleFiles([new File([bytes], 'cut.safetensors')]); } catch (e) { rejected = String(e.message); }"
                 " const out = await window.utmPage.loadSample(); return {rejected, text: document.getElementById('error').textContent,"
                 " backend: document.getElementById('backend').textContent, dets: out.detections};")
    assert got["ok"], got.get("error")
    v = got["value"]
    assert v["rejected"] and "cut.safetensors" in v["rejected"], v
    assert v["backend"].startswith("The built-in UTM"), v["backend"]
    assert_same_people(v["dets"], native_detections())
    got = wd.run("const b64 = " + json.dumps(base64.b64encode(shipped).decode()) + ";"
                 " const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));"
                 " await window.utmPage.handleFiles([new File([bytes], 'mine.safetensors')]);"
                 " const out = await window.utmPage.loadSample();"
                 " return {backend: document.getElementById('backend').textContent, dets: out.detections};")
    assert got["ok"], got.get("error")
    assert got["value"]["backend"].startswith("mine.safetensors"), got["value"]["backend"]
    assert_same_people(got["value"]["dets"], native_detections())


def test_bad_settings_are_errors(page):
    wd, _ = page
    got = wd.run(THERMAL_FRAME + " const d = window.utmPage.detector();"
                 " const errs = []; for (const o of [{conf: 2}, {samples: 3}, {precision: 'f64'}]) {"
                 " try { await d.detect(f, o); errs.push(null); } catch (e) { errs.push(String(e.message)); } } return errs;")
    assert got["ok"], got.get("error")
    conf, samples, precision = got["value"]
    assert conf and "conf" in conf
    assert samples and "MC" in samples
    assert precision and "precision" in precision
