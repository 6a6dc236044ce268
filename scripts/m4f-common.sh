# Sourced by scripts/m4f-insns.sh, m4f-profile.sh and m4f-size.sh: picks the image by $MCU,
# builds a QEMU plugin and the image, finds marker addresses, and runs the scenario under QEMU.
# MCU (default m4f) is one of
#   m4f   thumbv7em-none-eabihf (Cortex-M4F) on qemu-system-arm -machine mps2-an386
#   m33   thumbv8m.main-none-eabihf (Cortex-M33, FPU) on -machine mps2-an505
#   v6m   thumbv6m-none-eabi (ARMv6-M, no FPU) on -machine mps2-an385: thumbv6m code executed
#         by a Cortex-M3 core (QEMU has no Cortex-M0+ board with enough RAM), not an M0+ part
#   rv32  riscv32imac-unknown-none-elf (no FPU) on qemu-system-riscv32 -machine virt
# After `m4f_build SRC NAME`: $plugin (absolute .so path) and $elf (absolute image path).
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target/m4f}"
MCU="${MCU:-m4f}"
case "$MCU" in
  m4f) triple=thumbv7em-none-eabihf package=rollover-m4f
    qemu=(qemu-system-arm -cpu cortex-m4 -machine mps2-an386) ;;
  m33) triple=thumbv8m.main-none-eabihf package=rollover-m4f
    qemu=(qemu-system-arm -cpu cortex-m33 -machine mps2-an505) ;;
  v6m) triple=thumbv6m-none-eabi package=rollover-m4f
    qemu=(qemu-system-arm -cpu cortex-m3 -machine mps2-an385) ;;
  rv32) triple=riscv32imac-unknown-none-elf package=rollover-rv32
    qemu=(qemu-system-riscv32 -machine virt -bios none) ;;
  *) echo "MCU=$MCU: expected m4f, m33, v6m or rv32" >&2; exit 2 ;;
esac
image_path="$CARGO_TARGET_DIR/$triple/release/$package"

# Builds the scenario image of $MCU; sets $elf.
image_build() {
  cargo build --quiet --release -p "$package" --bin "$package" --target "$triple"
  elf=$(realpath "$image_path")
}

m4f_build() {
  plugin="$CARGO_TARGET_DIR/$2"
  mkdir -p "$CARGO_TARGET_DIR"
  gcc -shared -fPIC -O2 -o "$plugin" "$1"
  image_build
  plugin=$(realpath "$plugin")
}

# Address of a marker function. Thumb function symbols carry the low bit; the plugin wants
# the even address (RISC-V addresses are even already).
addr() {
  local hex
  hex=$(nm "$elf" | awk -v s="[0-9]$1(17h[0-9a-f]+E)?$" '$3 ~ s { print $1; exit }')
  [ -n "$hex" ] || { echo "marker $1 not found in $elf" >&2; exit 1; }
  printf '0x%x\n' $(( 0x$hex & ~1 ))
}

# Runs the scenario in directory $1 (where an Arm image writes its trace) with extra QEMU
# arguments $3...; QEMU's output goes to file $2.
image_run() {
  local work="$1" out="$2"
  shift 2
  (cd "$work" && "${qemu[@]}" -nographic -semihosting-config enable=on,target=native "$@" \
    -kernel "$elf") >"$out" 2>&1 || true
}

# Runs the scenario under the plugin with arguments $1; QEMU's output goes to file $2.
m4f_run() {
  image_run "$(dirname "$2")" "$2" -icount shift=0,align=off,sleep=off \
    -plugin "$plugin,$1" -d plugin
}
