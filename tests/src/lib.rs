//! Helpers shared by the integration tests in `tests/tests/`.

use std::path::PathBuf;

/// The repository's root folder.
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The shared spec examples folder: `$PIEZOLAB_EXAMPLES` if set, else
/// `../shared/spec/examples` beside the repository (as README says).
pub fn spec_examples() -> PathBuf {
    match std::env::var_os("PIEZOLAB_EXAMPLES") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => repo_root()
            .join("..")
            .join("shared")
            .join("spec")
            .join("examples"),
    }
}
