#!/usr/bin/env bash
# Browser test of the live dashboard: runs `sismo rt` on the twin with --dashboard,
# loads the page in headless Chromium twice, two seconds apart, and saves both
# screenshots; then reads the page's DOM. It fails if the page does not load, if a
# screenshot is empty, if the two are the same picture (the traces did not move),
# or if a plot's y axis shows fewer than three distinct labelled ticks (an axis
# that reads only "0" has no scale).
#
#   bash tools/dashboard-browser-test.sh [SISMO_BINARY] [OUT_DIR]
#
# Needs Debian's chromium (`apt-get install -y chromium`; tools/setup-browser.sh).
set -euo pipefail
bin=${1:-target/release/sismo}
out=${2:-target/dashboard-browser-test}
browser=$(command -v chromium || command -v chromium-browser || true)
if [ -z "$browser" ]; then
  echo "no chromium on this machine; install it with tools/setup-browser.sh" >&2
  exit 2
fi
rm -rf "$out" && mkdir -p "$out"
log="$out/rt.log"
"$bin" rt --io twin --reference elcentro --time-scale 0.5 --duration 20 \
  --overruns record --dashboard 127.0.0.1:0 --out "$out/run" >"$log" 2>&1 &
pid=$!
trap 'kill $pid 2>/dev/null || true' EXIT
url=""
for _ in $(seq 1 300); do
  url=$(grep -o 'http://127.0.0.1:[0-9]*/?token=[0-9a-f]*' "$log" || true)
  [ -n "$url" ] && break
  sleep 0.1
done
if [ -z "$url" ]; then
  echo "the dashboard's address was never printed:" >&2
  cat "$log" >&2
  exit 1
fi
shot() {
  "$browser" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --user-data-dir="$out/profile" --window-size=1400,1000 \
    --virtual-time-budget=3000 --screenshot="$1" "$url" >/dev/null 2>&1
}
sleep 2
shot "$out/dashboard-1.png"
sleep 2
shot "$out/dashboard-2.png"
for f in "$out/dashboard-1.png" "$out/dashboard-2.png"; do
  if [ ! -s "$f" ] || [ "$(stat -c %s "$f")" -lt 20000 ]; then
    echo "$f is missing or nearly empty" >&2
    exit 1
  fi
done
if cmp -s "$out/dashboard-1.png" "$out/dashboard-2.png"; then
  echo "the two screenshots are identical: the traces did not move" >&2
  exit 1
fi
# Every y axis with a scale: the page writes each plot's labelled ticks on its panel.
"$browser" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
  --disable-background-networking --disable-component-update --disable-sync \
  --user-data-dir="$out/profile" --window-size=1400,1000 \
  --virtual-time-budget=3000 --dump-dom "$url" >"$out/dom.html" 2>/dev/null
for panel in c-acc c-disp c-valve c-p; do
  tag=$(grep -o "<div id=\"$panel\"[^>]*>" "$out/dom.html" | head -n 1)
  ticks=$(printf '%s' "$tag" | sed -n 's/.*data-ticks="\([0-9]*\)".*/\1/p')
  labels=$(printf '%s' "$tag" | sed -n 's/.*data-labels="\([^"]*\)".*/\1/p')
  if [ -z "$ticks" ] || [ "$ticks" -lt 3 ]; then
    echo "the $panel plot's y axis has ${ticks:-no} labelled ticks (${labels:-none}): it shows no scale" >&2
    exit 1
  fi
  echo "$panel: $ticks y ticks ($labels)"
done
wait $pid || true
trap - EXIT
echo "dashboard browser test: 2 screenshots in $out (they differ: the traces move); every y axis has a scale"
