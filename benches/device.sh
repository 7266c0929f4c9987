#!/usr/bin/env bash
# The device check: on a machine with a hardware GPU, build the benchmarks, confirm that wgpu
# sees a hardware adapter (and say plainly what it sees if not), run the end-to-end frame and the
# kernel yardstick, and append a BENCHMARKS.md section named after the adapter. Under 5 minutes
# on a warm build: each step has its own time limit.
#
#   bash benches/device.sh            (from the repository root)
#   UTM_DEVICE_OUT=dir bash benches/device.sh   also copies the section and raw logs to dir
#   UTM_DEVICE_ALLOW_SOFTWARE=1 ...             runs on a software adapter too (to try the script)
#   UTM_DEVICE_NO_BUILD=1 ...                   uses the binaries already in target/release (a machine
#                                               that cannot fetch crates: build here, carry target/)
set -euo pipefail
cd "$(dirname "$0")/.."
out="${UTM_DEVICE_OUT:-}"
log=$(mktemp -d)
export UTM_CACHE_DIR="${UTM_CACHE_DIR:-$log/cache}"

if [ "${UTM_DEVICE_NO_BUILD:-0}" != 1 ]; then
    echo "== building (release)"
    timeout 240 cargo build --release --example adapters --example frame_time --bench kernels 2>&1 | tail -3
fi

echo "== adapters"
if ! timeout 30 ./target/release/examples/adapters > "$log/adapters.txt"; then
    cat "$log/adapters.txt"
    if [ "${UTM_DEVICE_ALLOW_SOFTWARE:-0}" != 1 ]; then
        echo "device check stopped: no hardware GPU adapter is visible to wgpu (see above); nothing was benchmarked"
        exit 2
    fi
    echo "no hardware adapter; UTM_DEVICE_ALLOW_SOFTWARE=1: benchmarking the first software one"
    adapter=$(grep -E "Vulkan|Metal|Dx12" "$log/adapters.txt" | head -1 | sed 's/ (.*//')
else
    cat "$log/adapters.txt"
    adapter=$(grep -E "DiscreteGpu|IntegratedGpu|VirtualGpu" "$log/adapters.txt" | head -1 | sed 's/ (.*//')
fi
export WGPU_ADAPTER_NAME="$adapter"

echo "== end to end: UTM-s 640x512 T=5, tuned f32 and f16, CPU reference in the same run"
timeout 240 env UTM_FRAME_FIXED=0 ./target/release/examples/frame_time 640x512 5 3 | tee "$log/frame.txt"

echo "== kernels: the same-run yardstick table"
bench=$(ls -t target/release/deps/kernels-* 2>/dev/null | grep -v '\.d$' | head -1)
timeout 150 env UTM_BENCH_TABLE_ONLY=1 "$bench" --bench | grep -v "^Gnuplot" | tee "$log/kernels.txt"

section="$log/section.md"
{
    echo
    echo "## $adapter ($(date -u +%Y-%m-%d), benches/device.sh)"
    echo
    echo "Adapters wgpu saw:"
    echo
    echo '```'
    cat "$log/adapters.txt"
    echo '```'
    echo
    echo "End to end (examples/frame_time, warm frames, wall clock; the CPU reference on this machine's cores):"
    echo
    echo '```'
    cat "$log/frame.txt"
    echo '```'
    echo
    echo "Kernels (benches/kernels.rs table: GPU time per dispatch, least of 3 runs):"
    echo
    echo '```'
    cat "$log/kernels.txt"
    echo '```'
} > "$section"
cat "$section" >> BENCHMARKS.md
echo "== appended to BENCHMARKS.md"
if [ -n "$out" ]; then
    mkdir -p "$out"
    cp "$section" "$log"/*.txt "$out"/
fi
