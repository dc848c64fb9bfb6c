#!/usr/bin/env bash
# What a user sees: replays a checked-in dump into an .rrd, opens it in the real Rerun
# viewer (the pinned rerun-sdk) with vgyro's blueprint, headless on Mesa's software Vulkan,
# and saves a screenshot.
#
#   scripts/rerun_screenshot.sh [OUT.png] [DUMP CONFIG]
#
# Default: docs/rerun/replay.png from 20 minutes of the demo board (config/demo.toml,
# static, N = 3) simulated here, replayed with online identification so the Allan and
# noise panels have data (viewer feed at 10 Hz, so the viewer loads it quickly). With DUMP and CONFIG, that dump is replayed instead. Needs
#   pip install "rerun-sdk==0.36.3"; apt-get install -y libvulkan1 mesa-vulkan-drivers
# (no X server needed). The viewer renders at twice --window-size. Traps (from
# ../shared/notes/rerun.md): a busy port makes the viewer hand over and exit without a
# screenshot, so a dedicated port is used; `rerun` on PATH may be a Python shim that
# outlives its child, so the real binary is run.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-docs/rerun/replay.png}
dump=${2:-}
config=${3:-}
port=${RERUN_SCREENSHOT_PORT:-19878}

bin=$(python3 -c 'import os, rerun_cli; print(os.path.join(os.path.dirname(rerun_cli.__file__), "rerun"))')
[ -x "$bin" ] || { echo "no rerun binary at $bin (pip install rerun-sdk==0.36.3)" >&2; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
export XDG_CONFIG_HOME=$tmp/config XDG_DATA_HOME=$tmp/data XDG_CACHE_HOME=$tmp/cache
"$bin" analytics disable >/dev/null 2>&1 || true

vgyro=${VGYRO_BIN:-${CARGO_TARGET_DIR:-target}/release/vgyro}
[ -x "$vgyro" ] || cargo build --release
if [ -z "$dump" ]; then
  dump=$tmp/demo.bin
  config=$tmp/demo.toml
  cp config/demo.toml "$config"
  printf '\n[online]\nmin_stationary_s = 300\nretune_period_s = 60\n' >> "$config"
  printf '\n[rerun]\nvisual_rate_hz = 10.0\n' >> "$config"
  "$vgyro" simulate --config "$config" --duration-s 1200 --out "$dump"
fi
"$vgyro" replay "$dump" --config "$config" --rrd "$tmp/replay.rrd"

mkdir -p "$(dirname "$out")"
out_abs=$(realpath -m "$out")
# The viewer opens the file headless; the screenshot is requested over its gRPC port
# once the start-up notifications have faded (--screenshot-to would catch them).
"$bin" --headless --bind 127.0.0.1 --port "$port" --hide-welcome-screen \
  --window-size 1280x800 "$tmp/replay.rrd" >"$tmp/viewer.log" 2>&1 &
viewer=$!
trap 'kill $viewer 2>/dev/null || true; rm -rf "$tmp"' EXIT
sleep "${RERUN_SCREENSHOT_WAIT_S:-15}"
python3 - "$port" "$out_abs" <<'PY'
import sys, time
from rerun.experimental import ViewerClient
c = ViewerClient.connect(f"rerun+http://127.0.0.1:{sys.argv[1]}/proxy")
c.save_screenshot(sys.argv[2])
time.sleep(2)
PY
kill $viewer 2>/dev/null || true
wait $viewer 2>/dev/null || true
[ -s "$out" ] || { echo "no screenshot written; viewer log: $(cat "$tmp/viewer.log")" >&2; exit 1; }
echo "screenshot: $out"
