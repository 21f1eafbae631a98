//! The repository's RON files of one folder (hands, scenarios, configurations), for tests
//! that check every shipped file.

use std::path::PathBuf;

use super::paths::repo_path;

/// Every `.ron` file in the repository folder `dir`, sorted by name.
pub fn ron_files(dir: &str) -> Vec<PathBuf> {
    let dir = repo_path(dir);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    files.sort();
    files
}
