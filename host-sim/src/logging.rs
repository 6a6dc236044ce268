//! The host's logger: `env_logger` behind the `log` facade, filtered by `RUST_LOG`
//! (default `warn`, so a long run does not print a line per event; `RUST_LOG=info` shows the
//! controller's mode changes, `RUST_LOG=debug` everything).

/// Installs the logger once; later calls do nothing.
pub fn init() {
    let env = env_logger::Env::default().default_filter_or("warn");
    let _ = env_logger::Builder::from_env(env).format_timestamp(None).try_init();
}
