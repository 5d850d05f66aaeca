//! Helpers shared by the integration tests in `tests/tests/`.

use std::path::PathBuf;

/// The repository's root folder.
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The shared spec examples folder (`../shared/spec/examples` beside the repository).
pub fn spec_examples() -> PathBuf {
    repo_root()
        .join("..")
        .join("shared")
        .join("spec")
        .join("examples")
}
