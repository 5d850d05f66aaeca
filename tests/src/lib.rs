//! Helpers shared by the integration tests in `tests/tests/`.

use std::path::PathBuf;

/// The repository's root folder.
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The repository's `examples/` folder: the experiment format's examples
/// (`docs/experiment-format.md`), part of the repository.
pub fn spec_examples() -> PathBuf {
    repo_root().join("examples")
}
