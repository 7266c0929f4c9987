#!/usr/bin/env bash
# The page's frame time in headless Chromium beside the same frame natively, on this machine, in
# one run: the sample frame (shipped UTM, MC T=5) in the page (WebGPU: SwiftShader without a GPU)
# and through examples/sample_frame on the native GPU adapter, untuned as in the browser and
# tuned. Needs what web/tests needs (web/build.sh, chromium, chromedriver, pytest).
set -euo pipefail
cd "$(dirname "$0")/.."
bash web/build.sh >/dev/null
cargo build -q --release
out=target/web-bench.json
rm -f "$out"
UTM_WEB_BENCH="$PWD/$out" UTM_CLI="$PWD/target/release/utm" python3 -m pytest -q web/tests -k sample_frame >/dev/null
python3 - "$out" <<'PY'
import json, sys
b = json.load(open(sys.argv[1]))
t = sorted(b["frame_ms"])
print(f"page, {b['adapter']}: {len(t)} warm frames least {t[0]:.1f} ms, median {t[len(t) // 2]:.1f} ms (T={b['samples']})")
PY
UTM_TUNE=off cargo run -q --release --example sample_frame -- gpu 5 | sed 's/^/native, untuned: /'
cargo run -q --release --example sample_frame -- gpu 5 | sed 's/^/native, tuned:   /'
