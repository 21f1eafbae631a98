//! Paths of the repository's own files (hands, scenarios, configurations, calibrations).

use std::path::{Path, PathBuf};

/// `relative` under the repository root (the manifest directory).
pub fn repo_path(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}
