//! Helpers shared by the test modules: the `coop` binary, the shipped scenarios, scratch
//! directories and checked outputs.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `coop` binary under test.
pub fn coop() -> Command {
    Command::new(env!("CARGO_BIN_EXE_coop"))
}

/// `scenarios/<name>` of the repository.
pub fn scenario(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name)
}

/// The suite's scratch directory `<tmp>/coop-<suite>-<pid>`, created if missing.
fn suite_dir(suite: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("coop-{suite}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A fresh, empty scratch directory `<tmp>/coop-<suite>-<pid>/<name>`.
pub fn tmp_dir(suite: &str, name: &str) -> PathBuf {
    let dir = suite_dir(suite).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A path `<tmp>/coop-<suite>-<pid>/<name>` for a scratch file.
pub fn tmp_file(suite: &str, name: &str) -> PathBuf {
    suite_dir(suite).join(name)
}

/// The stdout of a command that must have succeeded (else a panic with both streams).
pub fn ok(out: Output) -> String {
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "exit {:?}\nstdout:\n{stdout}\nstderr:\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// A JSON file's content.
pub fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}
