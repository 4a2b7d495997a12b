//! The Python that runs the interop peers (tests/interop/*.py): the project's virtual
//! environment, which `./run-tests` creates with the pinned packages of
//! `tests/interop/requirements.txt`. Never a system `python3`: that one lacks the packages (and
//! Debian's refuses `pip install`), so a test using it would fail for the wrong reason.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The variable `./run-tests` sets to the virtual environment's interpreter.
pub const PYTHON_VAR: &str = "FGMPC_PYTHON";

/// `$FGMPC_PYTHON` if set, else `<repo>/.venv/bin/python` if it exists.
///
/// The path is made absolute but not canonicalised: a venv's `bin/python` is a symlink, and
/// only the link's own path makes Python use the venv's packages.
///
/// # Panics
/// If neither is there, with what to run (a test precondition, never a silent skip).
pub fn python_path() -> PathBuf {
    let setup = "run ./run-tests (it creates .venv/ with tests/interop/requirements.txt)";
    if let Some(value) = std::env::var_os(PYTHON_VAR) {
        let path = PathBuf::from(&value);
        let path = if path.is_absolute() {
            path
        } else {
            // Peers run with another current directory; a relative path would change meaning.
            std::env::current_dir()
                .expect("current directory")
                .join(path)
        };
        assert!(
            path.is_file(),
            "{PYTHON_VAR}={} is not a file: {setup}, or point {PYTHON_VAR} at a Python that has \
             those packages",
            Path::new(&value).display()
        );
        return path;
    }
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("repository root");
    let venv = repo.join(".venv/bin/python");
    assert!(
        venv.is_file(),
        "no Python for the interop tests: {PYTHON_VAR} is not set and {} does not exist; {setup}",
        venv.display()
    );
    venv
}

/// A command that runs [`python_path`].
///
/// # Panics
/// As [`python_path`].
pub fn python() -> Command {
    Command::new(python_path())
}
