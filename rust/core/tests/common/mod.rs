//! Helpers shared by the integration tests (each test file is its own crate and includes this
//! module with `mod common;`).

use std::path::PathBuf;

/// The real data directory: `$VIVIDEX_DATA`, else `../shared/vividex-data` beside the checkout;
/// `None` when it is not there (the tests that need it then skip).
pub fn data_dir() -> Option<PathBuf> {
    let p = std::env::var("VIVIDEX_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/vividex-data")));
    p.is_dir().then_some(p)
}
