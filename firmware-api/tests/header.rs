//! `include/rollover.h` must be what cbindgen generates from the current sources.
//! Regenerate it with `ROLLOVER_BLESS=1 cargo test -p rollover-firmware-api --test header`.

use std::path::Path;

#[test]
fn c_header_is_up_to_date() {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config =
        cbindgen::Config::from_file(crate_dir.join("cbindgen.toml")).expect("cbindgen.toml");
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_crate(crate_dir)
        .with_config(config)
        .generate()
        .expect("cbindgen failed")
        .write(&mut generated);
    let generated = String::from_utf8(generated).expect("utf-8 header");
    let path = crate_dir.join("include").join("rollover.h");
    if std::env::var_os("ROLLOVER_BLESS").is_some() {
        std::fs::write(&path, &generated).expect("writing the header");
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "include/rollover.h is stale: regenerate it with \
         `ROLLOVER_BLESS=1 cargo test -p rollover-firmware-api --test header`"
    );
}
