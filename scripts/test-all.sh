#!/usr/bin/env bash
# Every test of the workspace, on a fresh machine too: installs what the tests need when it is
# missing (the thumbv7em-none-eabihf Rust target, qemu-system-arm, chromium, a C compiler), then runs
# formatting, lints, the microcontroller builds and the workspace tests (which include the
# Cortex-M4F-under-QEMU digest check and the C ABI test).
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n== %s\n' "$*"; }
as_root() { if [ "$(id -u)" = 0 ]; then "$@"; else sudo "$@"; fi; }
apt_updated=0
apt_install() {
  if [ "$apt_updated" = 0 ]; then as_root apt-get update -qq; apt_updated=1; fi
  DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq "$@" >/dev/null
}

step "prerequisites"
if ! rustup target list --installed | grep -qx thumbv7em-none-eabihf; then
  rustup target add thumbv7em-none-eabihf
fi
command -v qemu-system-arm >/dev/null || apt_install qemu-system-arm
# The report test (host-sim/tests/report.rs) opens report.html in headless Chromium. A test
# whose tool is missing fails rather than skips (docs/DESIGN.md, "Policy for external tools").
command -v chromium >/dev/null || apt_install chromium
command -v cc >/dev/null || apt_install gcc libc6-dev
rustup component list --installed | grep -q '^rustfmt' || rustup component add rustfmt
rustup component list --installed | grep -q '^clippy' || rustup component add clippy
qemu-system-arm --version | head -n 1

step "format"
cargo fmt --all --check

step "lints"
cargo clippy --workspace --all-targets --locked -- -D warnings

step "core and C library for the Cortex-M4F (no_std, no alloc)"
cargo build --locked -p rollover-core --target thumbv7em-none-eabihf
cargo build --locked --release -p rollover-capi --target thumbv7em-none-eabihf

step "workspace tests (host, QEMU digest, C ABI)"
cargo test --workspace --locked
