//! The harness of the end-to-end tests: finding the workspace's programs and giving each test
//! a directory of its own.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};

use anyhow::{Context, bail};

/// The directory the workspace's programs are built into (`target/debug` for `cargo test`).
pub fn bin_dir() -> anyhow::Result<PathBuf> {
    // a test executable lives in target/<profile>/deps/
    let exe = std::env::current_exe().context("locating the test executable")?;
    let deps = exe.parent().context("test executable has no directory")?;
    let dir = if deps.ends_with("deps") {
        deps.parent().context("deps has no parent")?
    } else {
        deps
    };
    Ok(dir.to_path_buf())
}

/// A command for the workspace program `name`, with a clear error when it has not been built.
pub fn program(name: &str) -> anyhow::Result<Command> {
    let path = bin_dir()?.join(name);
    if !path.is_file() {
        bail!(
            "{} is missing: build the programs first (scripts/test.sh does, or `cargo build --workspace --bins`)",
            path.display()
        );
    }
    Ok(Command::new(path))
}

/// A fresh, empty directory for one test, removed when dropped (also when the test fails).
pub struct Scratch {
    path: PathBuf,
}

impl Scratch {
    /// A new directory under the system's temporary directory, named after `tag`.
    pub fn new(tag: &str) -> anyhow::Result<Self> {
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let path = std::env::temp_dir().join(format!("cirba-{tag}-{}-{n}", std::process::id()));
        if path.exists() {
            std::fs::remove_dir_all(&path)
                .with_context(|| format!("clearing {}", path.display()))?;
        }
        std::fs::create_dir_all(&path).with_context(|| format!("creating {}", path.display()))?;
        Ok(Self { path })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}
