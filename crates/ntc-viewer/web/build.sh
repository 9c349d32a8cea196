#!/usr/bin/env bash
# Builds the web viewer into a static folder (default target/web-viewer): the wasm32 build of
# ntc-viewer, its JavaScript bindings (wasm-bindgen-cli at the wasm-bindgen version in
# Cargo.lock) and the page. Serve the folder over HTTP and open index.html in a browser with
# WebGPU, e.g. `python3 -m http.server -d target/web-viewer 8000`.
#
# Needs: rustup target add wasm32-unknown-unknown
#        cargo install wasm-bindgen-cli --version "$(the wasm-bindgen version in Cargo.lock)"
set -euo pipefail
cd "$(dirname "$0")/../../.."
out="${1:-target/web-viewer}"
profile="${NTC_WEB_PROFILE:-release}"

want=$(grep -A1 '^name = "wasm-bindgen"$' Cargo.lock | sed -n 's/^version = "\(.*\)"$/\1/p')
have=$(wasm-bindgen --version 2>/dev/null | awk '{print $2}') || true
if [ "$have" != "$want" ]; then
  echo "error: wasm-bindgen-cli $want is needed (found: ${have:-none});" \
    "install it with: cargo install wasm-bindgen-cli --version $want" >&2
  exit 1
fi

cargo build --locked -p ntc-viewer --bin ntc-viewer --target wasm32-unknown-unknown \
  --profile "$profile"
dir=$profile; [ "$profile" = dev ] && dir=debug
mkdir -p "$out"
wasm-bindgen --target web --no-typescript --out-dir "$out" \
  "target/wasm32-unknown-unknown/$dir/ntc-viewer.wasm"
cp crates/ntc-viewer/web/index.html "$out/"
echo "built $out (serve it over HTTP and open index.html)"
