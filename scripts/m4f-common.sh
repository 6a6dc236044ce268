# Sourced by scripts/m4f-insns.sh and scripts/m4f-profile.sh: builds a QEMU plugin and the
# Cortex-M4F image, finds marker addresses, and runs the scenario under the plugin.
# After `m4f_build SRC NAME`: $plugin (absolute .so path) and $elf (absolute image path).
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target/m4f}"

m4f_build() {
  plugin="$CARGO_TARGET_DIR/$2"
  mkdir -p "$CARGO_TARGET_DIR"
  gcc -shared -fPIC -O2 -o "$plugin" "$1"
  cargo build --quiet --release -p rollover-m4f --target thumbv7em-none-eabihf
  elf="$CARGO_TARGET_DIR/thumbv7em-none-eabihf/release/rollover-m4f"
  plugin=$(realpath "$plugin")
  elf=$(realpath "$elf")
}

# Address of a marker function. Thumb function symbols carry the low bit; the plugin wants
# the even address.
addr() {
  local hex
  hex=$(nm "$elf" | awk -v s="[0-9]$1(17h[0-9a-f]+E)?$" '$3 ~ s { print $1; exit }')
  [ -n "$hex" ] || { echo "marker $1 not found in $elf" >&2; exit 1; }
  printf '0x%x\n' $(( 0x$hex & ~1 ))
}

# Runs the scenario under the plugin with arguments $1; QEMU's output goes to file $2.
m4f_run() {
  local work
  work=$(dirname "$2")
  (cd "$work" && qemu-system-arm -cpu cortex-m4 -machine mps2-an386 -nographic \
    -semihosting-config enable=on,target=native -icount shift=0,align=off,sleep=off \
    -plugin "$plugin,$1" -d plugin -kernel "$elf") >"$2" 2>&1 || true
}
