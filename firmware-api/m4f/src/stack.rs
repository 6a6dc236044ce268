//! Peak stack use by painting, for every image: the free stack is filled with a pattern, and a
//! later scan finds the lowest word the run overwrote. (`src/main.rs` declares it as a module,
//! `firmware-api/rv32/src/main.rs` by path.)

/// The word the free stack is painted with before the run.
const STACK_PAINT: u32 = 0x57AC_C0DE;
/// Bytes below the painting function's own stack pointer that are left unpainted (its
/// frame, and a margin for the loop).
const PAINT_MARGIN: usize = 256;

// The stack's bounds, from the runtime's linker script: the lowest address the stack may grow
// down to (the end of .bss/.uninit, or of riscv-rt's empty heap) and the initial stack pointer
// (the end of RAM).
#[cfg(target_arch = "arm")]
unsafe extern "C" {
    static _stack_end: u32;
    static _stack_start: u32;
}
#[cfg(target_arch = "riscv32")]
unsafe extern "C" {
    #[link_name = "__estack"]
    static _stack_end: u32;
    static _stack_start: u32;
}

/// The current stack pointer.
#[inline(always)]
fn stack_pointer() -> usize {
    #[cfg(target_arch = "arm")]
    let sp = cortex_m::register::msp::read() as usize;
    #[cfg(target_arch = "riscv32")]
    let sp = {
        let sp: usize;
        // SAFETY: copies the stack pointer into a register; no memory is touched.
        unsafe { core::arch::asm!("mv {0}, sp", out(reg) sp, options(nomem, nostack)) };
        sp
    };
    sp
}

/// Fills the free stack (from its lowest address up to a little below the current stack
/// pointer) with [`STACK_PAINT`], so that [`peak_bytes`] can find how deep the run went.
/// Called first thing in `main`; nothing below the stack pointer is live then.
#[inline(never)]
pub fn paint() {
    let bottom = (&raw const _stack_end) as usize;
    let top = stack_pointer().saturating_sub(PAINT_MARGIN) & !3;
    let mut p = bottom;
    while p < top {
        // SAFETY: [bottom, top) is RAM between the end of the static data and the live
        // stack (top is below the stack pointer minus a margin, and no interrupt runs),
        // so no live object is overwritten; the address is 4-byte aligned.
        unsafe { core::ptr::write_volatile(p as *mut u32, STACK_PAINT) };
        p += 4;
    }
}

/// Peak stack use in bytes: from the initial stack pointer down to the lowest word that
/// no longer holds [`STACK_PAINT`] (the whole run, `main`'s own frame included).
pub fn peak_bytes() -> usize {
    let bottom = (&raw const _stack_end) as usize;
    let top = (&raw const _stack_start) as usize;
    let mut p = bottom;
    // SAFETY: reads 4-byte aligned RAM words in [bottom, top), the stack region.
    while p < top && unsafe { core::ptr::read_volatile(p as *const u32) } == STACK_PAINT {
        p += 4;
    }
    top - p
}
