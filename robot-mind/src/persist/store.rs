//! Where a robot keeps its files: a directory on disk for a robot process, memory for the
//! simulator, which tears and flips their bytes the way a crash or a bad disk would.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{ErrorKind, Write};
use std::path::{Path, PathBuf};

/// The few file operations a journal needs, each named by a file name within the robot's
/// directory.
pub trait Store {
    /// The file's bytes; `None` when it does not exist.
    fn read(&self, name: &str) -> std::io::Result<Option<Vec<u8>>>;
    /// Appends `bytes` to the file (made if missing) in one write.
    fn append(&mut self, name: &str, bytes: &[u8]) -> std::io::Result<()>;
    /// Replaces the file with `bytes` so that, killed at any point, it holds either the old
    /// bytes or the new ones: written aside, synced, renamed into place.
    fn replace(&mut self, name: &str, bytes: &[u8]) -> std::io::Result<()>;
    /// Renames `from` to `to` (replacing `to`); a missing `from` is no error.
    fn rename(&mut self, from: &str, to: &str) -> std::io::Result<()>;
    /// Where the file is, for messages.
    fn path_of(&self, name: &str) -> PathBuf;
}

/// A robot's directory on disk.
#[derive(Debug)]
pub struct DirStore {
    dir: PathBuf,
    /// The file appended to last, kept open: an append is then one `write`.
    appending: Option<(String, File)>,
}

impl DirStore {
    /// The directory `dir`, made if missing.
    pub fn open(dir: &Path) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            appending: None,
        })
    }

    /// The directory `dir` as it is, for reading: nothing is made.
    pub fn at(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
            appending: None,
        }
    }

    fn sync_dir(&self) -> std::io::Result<()> {
        File::open(&self.dir)?.sync_all()
    }
}

impl Store for DirStore {
    fn read(&self, name: &str) -> std::io::Result<Option<Vec<u8>>> {
        match std::fs::read(self.dir.join(name)) {
            Ok(bytes) => Ok(Some(bytes)),
            Err(e) if e.kind() == ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e),
        }
    }

    fn append(&mut self, name: &str, bytes: &[u8]) -> std::io::Result<()> {
        let open = matches!(&self.appending, Some((n, _)) if n == name);
        if !open {
            let file = OpenOptions::new()
                .create(true)
                .append(true)
                .open(self.dir.join(name))?;
            self.appending = Some((name.to_string(), file));
        }
        match &mut self.appending {
            Some((_, file)) => file.write_all(bytes),
            None => Err(std::io::Error::other("no file open for appending")),
        }
    }

    fn replace(&mut self, name: &str, bytes: &[u8]) -> std::io::Result<()> {
        // the handle appends to the file being replaced: it must not outlive it
        if matches!(&self.appending, Some((n, _)) if n == name) {
            self.appending = None;
        }
        let tmp = self.dir.join(format!("{name}.tmp"));
        {
            let mut f = File::create(&tmp)?;
            f.write_all(bytes)?;
            f.sync_all()?;
        }
        std::fs::rename(&tmp, self.dir.join(name))?;
        self.sync_dir()
    }

    fn rename(&mut self, from: &str, to: &str) -> std::io::Result<()> {
        if matches!(&self.appending, Some((n, _)) if n == from || n == to) {
            self.appending = None;
        }
        match std::fs::rename(self.dir.join(from), self.dir.join(to)) {
            Ok(()) => self.sync_dir(),
            Err(e) if e.kind() == ErrorKind::NotFound => Ok(()),
            Err(e) => Err(e),
        }
    }

    fn path_of(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }
}

/// A robot's files in memory, for the simulator: it can cut the next append short, as a
/// process killed in the middle of its write leaves it.
#[derive(Debug, Clone, Default)]
pub struct MemStore {
    files: BTreeMap<String, Vec<u8>>,
    /// Bytes the next append writes before the process "dies"; `None`: it writes them all.
    cut_next_append: Option<usize>,
    /// Every append since the log was last taken (of a cut one, what reached the file), for
    /// the simulator's account of what was written.
    appended: Vec<Vec<u8>>,
}

/// The error a [`MemStore`] returns when it cut an append short: the process died there.
pub const KILLED_MID_WRITE: &str = "killed in the middle of a write (simulated)";

impl MemStore {
    /// An empty store.
    pub fn new() -> Self {
        Self::default()
    }

    /// The next append writes only its first `bytes` bytes and fails with
    /// [`KILLED_MID_WRITE`].
    pub fn cut_next_append(&mut self, bytes: usize) {
        self.cut_next_append = Some(bytes);
    }

    /// Whether an append is armed to be cut short.
    pub fn armed(&self) -> bool {
        self.cut_next_append.is_some()
    }

    /// Disarms a cut armed with [`MemStore::cut_next_append`].
    pub fn disarm(&mut self) {
        self.cut_next_append = None;
    }

    /// The bytes of every append since the last call, in order.
    pub fn take_appended(&mut self) -> Vec<Vec<u8>> {
        std::mem::take(&mut self.appended)
    }

    /// The file `name`, for the simulator to damage.
    pub fn file_mut(&mut self, name: &str) -> Option<&mut Vec<u8>> {
        self.files.get_mut(name)
    }

    /// The file `name`.
    pub fn file(&self, name: &str) -> Option<&[u8]> {
        self.files.get(name).map(Vec::as_slice)
    }

    /// Every file, by name.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.files.keys().map(String::as_str)
    }
}

impl Store for MemStore {
    fn read(&self, name: &str) -> std::io::Result<Option<Vec<u8>>> {
        Ok(self.files.get(name).cloned())
    }

    fn append(&mut self, name: &str, bytes: &[u8]) -> std::io::Result<()> {
        let file = self.files.entry(name.to_string()).or_default();
        match self.cut_next_append.take() {
            Some(cut) => {
                let written = &bytes[..cut.min(bytes.len())];
                file.extend_from_slice(written);
                self.appended.push(written.to_vec());
                Err(std::io::Error::other(KILLED_MID_WRITE))
            }
            None => {
                file.extend_from_slice(bytes);
                self.appended.push(bytes.to_vec());
                Ok(())
            }
        }
    }

    fn replace(&mut self, name: &str, bytes: &[u8]) -> std::io::Result<()> {
        self.files.insert(name.to_string(), bytes.to_vec());
        Ok(())
    }

    fn rename(&mut self, from: &str, to: &str) -> std::io::Result<()> {
        if let Some(bytes) = self.files.remove(from) {
            self.files.insert(to.to_string(), bytes);
        }
        Ok(())
    }

    fn path_of(&self, name: &str) -> PathBuf {
        PathBuf::from("(memory)").join(name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn exercise(store: &mut dyn Store) {
        assert_eq!(store.read("a").unwrap(), None);
        store.append("a", b"12").unwrap();
        store.append("a", b"34").unwrap();
        assert_eq!(store.read("a").unwrap().as_deref(), Some(&b"1234"[..]));
        store.replace("a", b"x").unwrap();
        store.append("a", b"y").unwrap();
        assert_eq!(store.read("a").unwrap().as_deref(), Some(&b"xy"[..]));
        store.rename("a", "b").unwrap();
        assert_eq!(store.read("a").unwrap(), None);
        assert_eq!(store.read("b").unwrap().as_deref(), Some(&b"xy"[..]));
        store.rename("missing", "c").unwrap();
        assert_eq!(store.read("c").unwrap(), None);
    }

    #[test]
    fn a_directory_and_memory_behave_alike() {
        let dir = std::env::temp_dir().join(format!("cirba-store-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut disk = DirStore::open(&dir).unwrap();
        exercise(&mut disk);
        assert!(!dir.join("a.tmp").exists(), "nothing is left aside");
        std::fs::remove_dir_all(&dir).unwrap();
        exercise(&mut MemStore::new());
    }

    #[test]
    fn a_cut_append_writes_a_prefix_and_fails_once() {
        let mut m = MemStore::new();
        m.append("j", b"head").unwrap();
        m.cut_next_append(2);
        let e = m.append("j", b"abcdef").unwrap_err();
        assert_eq!(e.to_string(), KILLED_MID_WRITE);
        assert_eq!(m.file("j"), Some(&b"headab"[..]));
        m.append("j", b"z").unwrap();
        assert_eq!(m.file("j"), Some(&b"headabz"[..]));
    }
}
