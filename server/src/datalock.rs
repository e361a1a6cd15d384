//! One server per data directory: `serve` holds an exclusive advisory lock
//! (`flock`) on `DIR/rockcut.lock` for its whole life, with its pid and bind
//! address written inside, so a second `serve` on the same directory refuses to
//! start and names the holder. The kernel drops the lock when the process
//! ends, however it ends (kill -9 included), so a stale file never blocks.
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

pub struct DataLock {
    file: File,
    path: PathBuf,
}

impl DataLock {
    /// Take the lock of `dir` or say who holds it.
    pub fn acquire(dir: &Path, bind: &str) -> Result<DataLock, String> {
        let path = dir.join("rockcut.lock");
        let err = |e: std::io::Error| format!("{}: {e}", path.display());
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(err)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                return Err(format!(
                    "data directory {} is in use by another rockcut-server ({}); stop it or use another --data",
                    dir.display(),
                    holder.trim()
                ));
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(err(e)),
        }
        let mut lock = DataLock { file, path };
        lock.note_bind(bind)?;
        Ok(lock)
    }

    /// Record the address actually bound (port 0 picks one).
    pub fn note_bind(&mut self, bind: &str) -> Result<(), String> {
        let text = format!("pid {}, bind {bind}\n", std::process::id());
        let f = &mut self.file;
        f.set_len(0)
            .and_then(|_| f.seek(SeekFrom::Start(0)))
            .and_then(|_| f.write_all(text.as_bytes()))
            .and_then(|_| f.sync_data())
            .map_err(|e| format!("{}: {e}", self.path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// flock locks belong to the open file description, so a second open in
    /// the same process conflicts just as a second process would.
    #[test]
    fn a_second_holder_is_refused_and_named() {
        let dir = std::env::temp_dir().join(format!("rockcut-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut first = DataLock::acquire(&dir, "127.0.0.1:0").unwrap();
        first.note_bind("127.0.0.1:4242").unwrap();
        let e = DataLock::acquire(&dir, "127.0.0.1:9").err().unwrap();
        assert!(e.contains("in use by another rockcut-server"), "{e}");
        assert!(
            e.contains(&format!("pid {}", std::process::id())) && e.contains("127.0.0.1:4242"),
            "{e}"
        );
        drop(first);
        DataLock::acquire(&dir, "127.0.0.1:9").unwrap();
        let _ = std::fs::remove_dir_all(&dir);
    }
}
