//! Claims on outputs: while one job works on an output, another job pointed at the same folder
//! (two shards given the same index, a rerun started while the first still runs) leaves it alone.
//!
//! A claim is an advisory exclusive lock (`flock` on Unix, `LockFileEx` on Windows, through
//! [`std::fs::File::try_lock`]) on `.NAME.lock` beside the output. The operating system drops the
//! lock when its process ends, however it ends, so a job killed with SIGKILL leaves no claim
//! behind that a later run must guess about (at most the empty-ish file, which the next claim
//! reuses and removes). The file holds the claimer's host and process, for the message of a job
//! that finds it taken.
//!
//! Protocol, for outputs written by [`super::write_atomic`]: claim, then check whether the output
//! is finished (another job may have finished it a moment ago), write, rename, release. The
//! release removes the file while still holding the lock, so a job that opens the name afterwards
//! makes a fresh file, claims it, and finds the output finished.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use super::temporaries::host_tag;

/// Why an output could not be claimed.
#[derive(Debug, thiserror::Error)]
pub enum ClaimError {
    /// Another live process holds it.
    #[error("{output} is being written by another job ({holder})")]
    Held { output: PathBuf, holder: String },
    #[error("cannot claim {output} (lock file {lock}): {source}")]
    Io {
        output: PathBuf,
        lock: PathBuf,
        source: std::io::Error,
    },
}

/// An output claimed by this process; released (and its lock file removed) on drop.
#[derive(Debug)]
pub struct Claim {
    file: Option<File>,
    lock: PathBuf,
}

/// `.NAME.lock` beside `output`.
pub fn lock_path(output: &Path) -> PathBuf {
    let name = output
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    output.with_file_name(format!(".{name}.lock"))
}

/// Claims `output` (a file or folder that need not exist; its folder must). Fails with
/// [`ClaimError::Held`] at once, without waiting, when another process holds it.
pub fn claim(output: &Path) -> Result<Claim, ClaimError> {
    let lock = lock_path(output);
    let io = |source| ClaimError::Io {
        output: output.to_path_buf(),
        lock: lock.clone(),
        source,
    };
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&lock)
        .map_err(io)?;
    match file.try_lock() {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => {
            let mut holder = String::new();
            let _ = file.read_to_string(&mut holder);
            let holder = match holder.split_whitespace().collect::<Vec<_>>()[..] {
                [host, pid] => format!("host {host}, process {pid}"),
                _ => "a process that has not said which".into(),
            };
            return Err(ClaimError::Held {
                output: output.to_path_buf(),
                holder,
            });
        }
        Err(TryLockError::Error(e)) => return Err(io(e)),
    }
    // Who holds it, for the message of a job that finds it taken; best effort (the lock is
    // what counts).
    let _ = file.set_len(0).and_then(|()| {
        file.rewind()?;
        writeln!(file, "{} {}", host_tag(), std::process::id())
    });
    Ok(Claim {
        file: Some(file),
        lock,
    })
}

impl Claim {
    /// The lock file.
    pub fn lock_file(&self) -> &Path {
        &self.lock
    }
}

impl Drop for Claim {
    fn drop(&mut self) {
        // Removed while still locked (see the module docs), then unlocked by closing.
        let _ = std::fs::remove_file(&self.lock);
        drop(self.file.take());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_claim_at_a_time_and_none_left_behind() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("walk.glb");
        let first = claim(&out).unwrap();
        assert_eq!(first.lock_file(), dir.path().join(".walk.glb.lock"));
        // A second open file description conflicts like another process would.
        match claim(&out) {
            Err(ClaimError::Held { output, holder }) => {
                assert_eq!(output, out);
                assert!(holder.contains(&std::process::id().to_string()), "{holder}");
            }
            other => panic!("claimed twice: {other:?}"),
        }
        drop(first);
        assert!(
            !lock_path(&out).exists(),
            "the lock file stays after release"
        );
        let again = claim(&out).unwrap();
        drop(again);
        // A lock file left by a killed process (no lock held) is taken over.
        std::fs::write(lock_path(&out), "elsewhere 1\n").unwrap();
        drop(claim(&out).unwrap());
        assert!(!lock_path(&out).exists());
    }

    #[test]
    fn a_missing_folder_is_an_error_naming_the_output() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("no/such/walk.glb");
        let e = claim(&out).unwrap_err();
        assert!(matches!(e, ClaimError::Io { .. }));
        assert!(e.to_string().contains("walk.glb"), "{e}");
    }
}
