#!/usr/bin/env bash
# Build the page into web/dist: the library and its bindings for wasm32 (the WGSL kernels on
# WebGPU, the CPU reference as the fallback), the JS glue wasm-bindgen writes, the page, and the
# example frame as the sample. Serve it with any static server:
#     python3 -m http.server -d web/dist 8000     # then open http://localhost:8000
# Needs the wasm32 target (rustup target add wasm32-unknown-unknown) and wasm-bindgen's CLI at
# the version web/Cargo.toml pins (cargo install wasm-bindgen-cli --version 0.2.130).
set -euo pipefail
cd "$(dirname "$0")/.."
want=$(sed -n 's/^wasm-bindgen = "=\(.*\)"/\1/p' web/Cargo.toml)
have=$(wasm-bindgen --version 2>/dev/null | awk '{print $2}' || true)
if [ "$have" != "$want" ]; then
    echo "web/build.sh: needs wasm-bindgen $want (found: ${have:-none}); cargo install wasm-bindgen-cli --version $want" >&2
    exit 1
fi
cargo build --release --target wasm32-unknown-unknown -p utm-web
rm -rf web/dist
mkdir -p web/dist/pkg web/dist/sample
wasm-bindgen --target web --out-dir web/dist/pkg target/wasm32-unknown-unknown/release/utm_web.wasm
cp web/www/index.html web/www/app.js web/www/style.css web/dist/
cp weights/example/thermal/example.png web/dist/sample/thermal.png
cp weights/example/radar/example.csv web/dist/sample/radar.csv
cp weights/example/calib.json web/dist/sample/calib.json
cp weights/example/images/example.png web/dist/sample/pseudo-rgb.png
echo "built web/dist ($(du -sh web/dist | cut -f1)); serve it: python3 -m http.server -d web/dist 8000"
