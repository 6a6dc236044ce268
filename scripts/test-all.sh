#!/usr/bin/env bash
# Every test of the workspace, on a fresh machine too: installs what the tests need when it is
# missing (the thumbv7em-none-eabihf Rust target, qemu-system-arm, chromium, a C compiler; the
# thumbv6m, thumbv8m.main and riscv32imac targets and qemu-system-riscv32; MuJoCo and numpy
# from PyPI in a venv), then
# runs formatting, lints, the microcontroller builds and the workspace tests (which include the
# on-target digest checks under QEMU and the C ABI test).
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
# Cortex-M0+ (thumbv6m), Cortex-M33 (thumbv8m.main) and RISC-V (riscv32imac), whose
# scenario images run under QEMU in tests/tests/more_targets.rs.
for t in thumbv6m-none-eabi thumbv8m.main-none-eabihf riscv32imac-unknown-none-elf; do
  rustup target list --installed | grep -qx "$t" || rustup target add "$t"
done
command -v qemu-system-riscv32 >/dev/null || apt_install qemu-system-misc
# The report test (host-sim/tests/report.rs) opens report.html in headless Chromium. A test
# whose tool is missing fails rather than skips (docs/DESIGN.md, "Policy for external tools").
command -v chromium >/dev/null || apt_install chromium
command -v cc >/dev/null || apt_install gcc libc6-dev
# The MuJoCo twin's tests (host-sim/tests/mujoco_twin.rs, joint_damping.rs) load the exported
# model in MuJoCo from PyPI, in the venv scripts/mujoco-bench.py makes and reuses (pinned).
command -v python3 >/dev/null || apt_install python3 python3-venv
python3 scripts/mujoco-bench.py --install-only
rustup component list --installed | grep -q '^rustfmt' || rustup component add rustfmt
rustup component list --installed | grep -q '^clippy' || rustup component add clippy
qemu-system-arm --version | head -n 1
qemu-system-riscv32 --version | head -n 1

step "format"
cargo fmt --all --check

step "lints"
cargo clippy --workspace --all-targets --locked -- -D warnings

step "core and C library for the Cortex-M4F (no_std, no alloc)"
cargo build --locked -p rollover-core --target thumbv7em-none-eabihf
cargo build --locked --release -p rollover-capi --target thumbv7em-none-eabihf

step "core, C library and images for Cortex-M0+, Cortex-M33 and RISC-V"
# In the images' target directory, so that tests/tests/more_targets.rs finds them built. An
# image links only if no panic path remains (firmware-api/m4f/src/semihosting.rs). The C
# library's build compiles the core and the firmware API for each target.
more_targets=(--target thumbv6m-none-eabi --target thumbv8m.main-none-eabihf --target riscv32imac-unknown-none-elf)
CARGO_TARGET_DIR=target/m4f cargo build --locked --release -p rollover-capi "${more_targets[@]}"
CARGO_TARGET_DIR=target/m4f cargo build --locked --release -p rollover-m4f \
  --target thumbv6m-none-eabi --target thumbv8m.main-none-eabihf
CARGO_TARGET_DIR=target/m4f cargo build --locked --release -p rollover-rv32 \
  --target riscv32imac-unknown-none-elf

step "workspace tests (host, QEMU digest, C ABI)"
cargo test --workspace --locked
