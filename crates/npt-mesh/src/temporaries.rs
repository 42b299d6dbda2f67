//! Temporary files and folders beside outputs, and cleaning up after killed runs.
//!
//! Every output is written to a hidden sibling and renamed into place ([`super::write_atomic`]); a
//! folder output replaces the old one by moving it aside first. Both names carry the host and the
//! process that made them, `.NAME.tmp-HOST-PID` and `.NAME.old-HOST-PID`, so a later run can tell a
//! leftover of a killed process (same host, process gone) from the work of a live job, here or on
//! another machine sharing the folder (never touched: its processes cannot be checked from here).

use std::path::{Path, PathBuf};

/// The kind of leftover a name marks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Leftover {
    /// A file or folder being written (`.NAME.tmp-HOST-PID`).
    Temporary,
    /// A previous folder output moved aside while its replacement is renamed in (`.NAME.old-HOST-PID`).
    MovedAside,
}

/// This machine's name as it appears in temporary names: letters, digits and `-` only (anything
/// else becomes `-`), `host` when the system gives none.
pub fn host_tag() -> String {
    let raw = gethostname::gethostname().to_string_lossy().into_owned();
    let tag: String = raw
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '-'
            }
        })
        .collect();
    if tag.is_empty() {
        "host".into()
    } else {
        tag
    }
}

fn sibling(path: &Path, kind: &str) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(
        ".{name}.{kind}-{}-{}",
        host_tag(),
        std::process::id()
    ))
}

/// `.NAME.tmp-HOST-PID` beside `path`: hidden, and unique per process and machine so parallel
/// shards never share it.
pub fn temporary_sibling(path: &Path) -> PathBuf {
    sibling(path, "tmp")
}

/// `.NAME.old-HOST-PID` beside `path`: where a folder output is moved while its replacement is
/// renamed into place.
pub fn moved_aside_sibling(path: &Path) -> PathBuf {
    sibling(path, "old")
}

/// What a leftover's name says about it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LeftoverName<'a> {
    pub kind: Leftover,
    /// The output it belongs to (the name without the leading `.` and the suffix).
    pub original: &'a str,
    /// `None` in names of earlier versions (`.NAME.tmp-PID`).
    pub host: Option<&'a str>,
    pub pid: u32,
}

/// Reads a leftover's file name, `None` for any other name.
pub fn parse_leftover(file_name: &str) -> Option<LeftoverName<'_>> {
    let rest = file_name.strip_prefix('.')?;
    let (kind, at, len) = [
        (".tmp-", Leftover::Temporary),
        (".old-", Leftover::MovedAside),
    ]
    .into_iter()
    .find_map(|(marker, kind)| rest.rfind(marker).map(|at| (kind, at, marker.len())))?;
    let (original, tail) = (&rest[..at], &rest[at + len..]);
    if original.is_empty() {
        return None;
    }
    let (host, pid) = match tail.rsplit_once('-') {
        Some((host, pid)) if !host.is_empty() => (Some(host), pid),
        Some(_) => return None,
        None => (None, tail),
    };
    Some(LeftoverName {
        kind,
        original,
        host,
        pid: pid.parse().ok()?,
    })
}

/// Whether process `pid` runs on this machine. `None` where this platform cannot tell (then
/// nothing is ever taken for dead).
pub fn process_alive(pid: u32) -> Option<bool> {
    if pid == std::process::id() {
        return Some(true);
    }
    #[cfg(target_os = "linux")]
    {
        Some(Path::new("/proc").join(pid.to_string()).exists())
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = pid;
        None
    }
}

/// Leftovers of dead processes of this machine in `dir` (not its sub-folders): names that
/// [`parse_leftover`] reads, with this host (or no host: earlier versions) and a process that is
/// no longer alive. A folder that cannot be listed has none.
pub fn stale_leftovers(dir: &Path) -> Vec<PathBuf> {
    let here = host_tag();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut found: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .filter(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(l) = parse_leftover(&name) else {
                return false;
            };
            l.host.is_none_or(|h| h == here) && process_alive(l.pid) == Some(false)
        })
        .map(|e| e.path())
        .collect();
    found.sort();
    found
}

/// What [`clean_stale_leftovers`] did.
#[derive(Debug, Default)]
pub struct Cleaned {
    pub removed: Vec<PathBuf>,
    /// Previous folder outputs that a killed run had moved aside and not replaced: renamed back
    /// (from, to).
    pub restored: Vec<(PathBuf, PathBuf)>,
    pub failed: Vec<(PathBuf, std::io::Error)>,
}

/// Cleans the leftovers [`stale_leftovers`] finds in `dir`. A moved-aside folder whose output is
/// gone (the run was killed between its two renames) is the only copy of that output: it is renamed
/// back, never removed.
pub fn clean_stale_leftovers(dir: &Path) -> Cleaned {
    let mut done = Cleaned::default();
    for p in stale_leftovers(dir) {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let Some(l) = parse_leftover(&name) else {
            continue;
        };
        let original = p.with_file_name(l.original);
        let r = if l.kind == Leftover::MovedAside && !original.exists() {
            std::fs::rename(&p, &original).map(|()| done.restored.push((p.clone(), original)))
        } else if p.is_dir() {
            std::fs::remove_dir_all(&p).map(|()| done.removed.push(p.clone()))
        } else {
            std::fs::remove_file(&p).map(|()| done.removed.push(p.clone()))
        };
        if let Err(e) = r {
            done.failed.push((p, e));
        }
    }
    done
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_carry_host_and_process_and_parse_back() {
        let t = temporary_sibling(Path::new("out/walk.glb"));
        let name = t.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.starts_with(".walk.glb.tmp-"), "{name}");
        let host = host_tag();
        assert_eq!(
            parse_leftover(&name),
            Some(LeftoverName {
                kind: Leftover::Temporary,
                original: "walk.glb",
                host: Some(host.as_str()),
                pid: std::process::id()
            })
        );
        let o = moved_aside_sibling(Path::new("frames"));
        let name = o.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(parse_leftover(&name).unwrap().kind, Leftover::MovedAside);
        // Earlier versions' names, and names that are not leftovers.
        let legacy = parse_leftover(".a.obj.tmp-123").unwrap();
        assert_eq!(
            (legacy.original, legacy.host, legacy.pid),
            ("a.obj", None, 123)
        );
        let other = parse_leftover(".my-file.tmp-box-7-42").unwrap();
        assert_eq!(
            (other.original, other.host, other.pid),
            ("my-file", Some("box-7"), 42)
        );
        for other in [
            "a.obj",
            ".a.obj",
            ".a.tmp-",
            ".a.tmp-x",
            "a.obj.tmp-12",
            ".a.tmp--12",
        ] {
            assert_eq!(parse_leftover(other), None, "{other}");
        }
    }

    #[test]
    fn only_dead_processes_of_this_host_are_stale() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        // A process that has exited: its PID is free (reuse within the test is vanishingly rare).
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let host = host_tag();
        let live = std::process::id();
        let names = [
            format!(".a.obj.tmp-{host}-{dead}"),
            format!(".b.obj.tmp-{host}-{live}"),
            format!(".c.obj.tmp-other-machine-{dead}"),
            format!(".frames.old-{host}-{dead}"),
            format!(".d.obj.tmp-{dead}"),
            "e.obj".to_string(),
        ];
        for n in &names {
            if n.contains(".old-") {
                std::fs::create_dir(d.join(n)).unwrap();
                std::fs::write(d.join(n).join("frame_00000.obj"), b"x").unwrap();
            } else {
                std::fs::write(d.join(n), b"x").unwrap();
            }
        }
        if process_alive(dead).is_none() {
            return; // this platform cannot tell; nothing is ever removed
        }
        // `frames` exists: its moved-aside copy is stale and removed. `walk` is gone: its
        // moved-aside copy is the only one and comes back.
        std::fs::create_dir(d.join("frames")).unwrap();
        std::fs::create_dir(d.join(format!(".walk.old-{host}-{dead}"))).unwrap();
        let cleaned = clean_stale_leftovers(d);
        assert!(cleaned.failed.is_empty(), "{:?}", cleaned.failed);
        assert_eq!(cleaned.restored.len(), 1, "{:?}", cleaned.restored);
        assert!(d.join("walk").is_dir(), "restored");
        let removed: Vec<String> = cleaned
            .removed
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        let mut want = vec![names[0].clone(), names[3].clone(), names[4].clone()];
        want.sort();
        assert_eq!(removed, want);
        for keep in [&names[1], &names[2], &names[5]] {
            assert!(d.join(keep).exists(), "{keep} kept");
        }
    }
}
