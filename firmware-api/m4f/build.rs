//! Puts the QEMU board's memory map on the linker path as `memory.x` and links with
//! cortex-m-rt's `link.x`, for the Cortex-M builds only (the host build of this crate is an
//! empty binary). thumbv8m.main runs on mps2-an505 (`memory-an505.x`); thumbv7em and thumbv6m
//! on mps2-an386 / mps2-an385, which share one map (`memory.x`).
use std::{env, fs, path::PathBuf};

fn main() {
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=memory-an505.x");
    println!("cargo:rerun-if-changed=build.rs");
    if env::var("CARGO_CFG_TARGET_OS").as_deref() != Ok("none") {
        return;
    }
    let out = PathBuf::from(env::var_os("OUT_DIR").unwrap_or_default());
    let map: &[u8] = if env::var("TARGET").is_ok_and(|t| t.starts_with("thumbv8m")) {
        include_bytes!("memory-an505.x")
    } else {
        include_bytes!("memory.x")
    };
    if let Err(e) = fs::write(out.join("memory.x"), map) {
        println!("cargo:warning=cannot write memory.x: {e}");
        std::process::exit(1);
    }
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rustc-link-arg-bins=-Tlink.x");
}
