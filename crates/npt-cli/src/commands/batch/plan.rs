//! Planning `npt batch`: the pose sources its arguments name (files, folders, globs), each one's
//! output and the other inputs it would clash with, this shard's share, and where the summary goes.

use super::args::Args;
use super::shard::Shard;
use super::summary::{Unlisted, SUMMARY_NAME};
use crate::convert::Layout;
use anyhow::{bail, Context, Result};
use npt_mesh::extension_of;
use std::path::{Path, PathBuf};

const MESH_EXTENSIONS: [&str; 3] = ["obj", "gltf", "glb"];

fn is_mesh(p: &Path) -> bool {
    MESH_EXTENSIONS.contains(&extension_of(p).as_str())
}

/// One pose source and the name of its output, relative to the output folder, without extension.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Source {
    pub path: PathBuf,
    /// The file stem, under the sub-folders it was found in below a folder argument (so
    /// `poses/a/walk.glb` and `poses/b/walk.glb` from `--poses poses --recursive` stay apart).
    pub name: PathBuf,
}

/// The pose sources a job found, and the sub-folders it could not look into.
#[derive(Debug)]
pub struct Collected {
    pub sources: Vec<Source>,
    pub unlisted: Vec<Unlisted>,
}

/// Expands files, folders and globs into a sorted, de-duplicated list of pose sources. A folder
/// or pattern that yields no mesh file, or a folder argument that cannot be listed, is an error
/// (a job that would do nothing); a sub-folder that cannot be listed is only reported.
pub fn collect_sources(args: &[PathBuf], recursive: bool) -> Result<Collected> {
    let mut out = Vec::new();
    let mut unlisted = Vec::new();
    for a in args {
        let s = a.to_string_lossy();
        let before = out.len();
        if s.contains(['*', '?', '[']) {
            let mut found = Vec::new();
            glob_into(a, &mut found)?;
            out.extend(found.into_iter().map(|p| Source {
                name: stem(&p),
                path: p,
            }));
            if out.len() == before {
                bail!("{} matches no mesh file", a.display());
            }
        } else if a.is_dir() {
            let mut found = Vec::new();
            let unlisted_before = unlisted.len();
            walk(a, recursive, &list_dir, &mut found, &mut unlisted)?;
            out.extend(found.into_iter().map(|p| {
                let rel = p.strip_prefix(a).unwrap_or(&p);
                let name = rel.parent().unwrap_or(Path::new("")).join(stem(&p));
                Source { path: p, name }
            }));
            if out.len() == before {
                let hint = match unlisted[unlisted_before..].first() {
                    Some(u) => format!("; cannot list {}: {}", u.folder.display(), u.error),
                    None if recursive => String::new(),
                    None => "; --recursive looks into sub-folders".into(),
                };
                bail!(
                    "{} holds no mesh file (.obj, .gltf, .glb){hint}",
                    a.display()
                );
            }
        } else {
            // Missing files are kept: they fail as items, reported in the summary.
            out.push(Source {
                name: stem(a),
                path: a.clone(),
            });
        }
    }
    out.sort();
    out.dedup_by(|a, b| a.path == b.path);
    Ok(Collected {
        sources: out,
        unlisted,
    })
}

fn stem(p: &Path) -> PathBuf {
    PathBuf::from(
        p.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "pose".into()),
    )
}

/// For each source, the other sources whose output would land on the same path. Computed over
/// the whole item list before sharding, so every shard sees the same clashes and fails them the
/// same way instead of one shard skipping or overwriting another's output.
fn output_clashes(items: &[Item]) -> Vec<Vec<usize>> {
    let mut by_key: std::collections::HashMap<PathBuf, Vec<usize>> = Default::default();
    for (k, it) in items.iter().enumerate() {
        by_key.entry(it.layout.key()).or_default().push(k);
    }
    items
        .iter()
        .enumerate()
        .map(|(k, it)| {
            by_key[&it.layout.key()]
                .iter()
                .copied()
                .filter(|&j| j != k)
                .collect()
        })
        .collect()
}

/// A folder's entries, each with whether it is a folder (following links).
type Lister = dyn Fn(&Path) -> std::io::Result<Vec<(PathBuf, bool)>>;

fn list_dir(dir: &Path) -> std::io::Result<Vec<(PathBuf, bool)>> {
    std::fs::read_dir(dir)?
        .map(|e| e.map(|e| e.path()).map(|p| (p.clone(), p.is_dir())))
        .collect()
}

/// The mesh files in `top` (and below it with `recursive`). Linked folders are followed once:
/// a link back up the tree would otherwise recurse until the path is too long. `top` itself must
/// be listable; a sub-folder that is not goes to `unlisted` and the walk goes on.
fn walk(
    top: &Path,
    recursive: bool,
    list: &Lister,
    out: &mut Vec<PathBuf>,
    unlisted: &mut Vec<Unlisted>,
) -> Result<()> {
    let canonical = |d: &Path| std::fs::canonicalize(d).unwrap_or_else(|_| d.to_path_buf());
    let mut seen = std::collections::HashSet::from([canonical(top)]);
    let mut todo = vec![top.to_path_buf()];
    while let Some(dir) = todo.pop() {
        let entries = match list(&dir) {
            Ok(entries) => entries,
            Err(e) if dir == top => {
                return Err(e).with_context(|| format!("cannot list {}", dir.display()))
            }
            Err(e) => {
                unlisted.push(Unlisted {
                    folder: dir,
                    error: e.to_string(),
                });
                continue;
            }
        };
        for (p, is_dir) in entries {
            if is_dir {
                if recursive && seen.insert(canonical(&p)) {
                    todo.push(p);
                }
            } else if is_mesh(&p) {
                out.push(p);
            }
        }
    }
    Ok(())
}

/// Globs with `*`, `?` and `[...]` in the last path component (shells usually expand these
/// already; quoting them lets npt do it, which also works on Windows).
fn glob_into(pattern: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    let dir = pattern
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let pat = pattern
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if dir.to_string_lossy().contains(['*', '?', '[']) {
        bail!(
            "{}: wildcards only work in the file name",
            pattern.display()
        );
    }
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))?;
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        // Only mesh files, as a folder argument takes; hidden files (such as npt's own
        // `.NAME.tmp-PID` outputs in progress) only when the pattern asks for them.
        let hidden = name.starts_with('.') && !pat.starts_with('.');
        if p.is_file() && is_mesh(&p) && !hidden && wildcard(pat.as_bytes(), name.as_bytes()) {
            out.push(p);
        }
    }
    Ok(())
}

fn wildcard(p: &[u8], s: &[u8]) -> bool {
    match (p.first(), s.first()) {
        (None, None) => true,
        (Some(b'*'), _) => wildcard(&p[1..], s) || (!s.is_empty() && wildcard(p, &s[1..])),
        (Some(b'?'), Some(_)) => wildcard(&p[1..], &s[1..]),
        (Some(b'['), Some(&c)) => match p.iter().position(|&x| x == b']') {
            Some(end) if end > 1 => {
                let set = &p[1..end];
                let hit = set.contains(&c)
                    || set
                        .windows(3)
                        .any(|w| w[1] == b'-' && w[0] <= c && c <= w[2]);
                hit && wildcard(&p[end + 1..], &s[1..])
            }
            _ => c == b'[' && wildcard(&p[1..], &s[1..]),
        },
        (Some(&a), Some(&b)) => a == b && wildcard(&p[1..], &s[1..]),
        _ => false,
    }
}

/// One input of the whole job and the output it makes.
#[derive(Clone)]
pub(super) struct Item {
    pub(super) input: PathBuf,
    pub(super) layout: Layout,
}

/// Every input of the whole job with its output layout (mirroring sub-folders), the inputs each
/// output clashes with, and which of them this shard takes.
pub(super) fn plan_items(
    a: &Args,
    output: &Path,
    shard: Option<Shard>,
    sources: Vec<Source>,
) -> (Vec<Item>, Vec<(usize, Vec<usize>)>) {
    let all: Vec<Item> = sources
        .into_iter()
        .map(|s| {
            let layout = if a.split {
                Layout::Split {
                    dir: output.join(&s.name),
                    ext: a.format.clone(),
                }
            } else {
                let mut file = output.join(&s.name).into_os_string();
                file.push(format!(".{}", a.format));
                Layout::File(file.into())
            };
            Item {
                input: s.path,
                layout,
            }
        })
        .collect();
    // Clashes are found over the whole sorted list, before sharding: every shard agrees.
    let mine = output_clashes(&all)
        .into_iter()
        .enumerate()
        .filter(|(k, _)| shard.is_none_or(|s| k % s.count == s.index))
        .collect();
    (all, mine)
}

/// `--summary`, else `OUTDIR/npt-batch-summary[-shard-I-of-N].json`.
pub(super) fn summary_path(a: &Args, output: &Path, shard: Option<Shard>) -> PathBuf {
    a.summary.clone().unwrap_or_else(|| {
        output.join(match shard {
            Some(s) => format!("npt-batch-summary-shard-{}-of-{}.json", s.index, s.count),
            None => SUMMARY_NAME.into(),
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wildcards_match_like_a_shell() {
        assert!(wildcard(b"*.obj", b"a.obj"));
        assert!(!wildcard(b"*.obj", b"a.glb"));
        assert!(wildcard(b"pose_??.glb", b"pose_07.glb"));
        assert!(wildcard(b"pose_[0-4].obj", b"pose_3.obj"));
        assert!(!wildcard(b"pose_[0-4].obj", b"pose_7.obj"));
        assert!(wildcard(b"*", b""));
    }

    #[test]
    fn walk_reports_an_unlistable_sub_folder_and_goes_on() {
        // A fake tree: root holds a.obj, notes.txt and folders good/ and locked/ (which fails to
        // list, as a folder without read permission does for a user who is not root).
        let list = |d: &Path| -> std::io::Result<Vec<(PathBuf, bool)>> {
            match d.to_str() {
                Some("root") => Ok(vec![
                    ("root/a.obj".into(), false),
                    ("root/notes.txt".into(), false),
                    ("root/good".into(), true),
                    ("root/locked".into(), true),
                ]),
                Some("root/good") => Ok(vec![("root/good/b.glb".into(), false)]),
                _ => Err(std::io::Error::from(std::io::ErrorKind::PermissionDenied)),
            }
        };
        let (mut found, mut unlisted) = (Vec::new(), Vec::new());
        walk(Path::new("root"), true, &list, &mut found, &mut unlisted).unwrap();
        found.sort();
        assert_eq!(
            found,
            [
                PathBuf::from("root/a.obj"),
                PathBuf::from("root/good/b.glb")
            ]
        );
        assert_eq!(unlisted.len(), 1);
        assert_eq!(unlisted[0].folder, Path::new("root/locked"));
        // Without --recursive no sub-folder is listed, so none fails.
        let (mut found, mut unlisted) = (Vec::new(), Vec::new());
        walk(Path::new("root"), false, &list, &mut found, &mut unlisted).unwrap();
        assert_eq!(found, [PathBuf::from("root/a.obj")]);
        assert!(unlisted.is_empty());
        // The folder argument itself failing is an error: the job would do nothing.
        let err = walk(Path::new("locked"), true, &list, &mut found, &mut unlisted).unwrap_err();
        assert!(format!("{err:#}").contains("cannot list locked"), "{err:#}");
    }

    #[cfg(unix)]
    #[test]
    fn walk_follows_a_link_back_up_the_tree_once() {
        let dir = std::env::temp_dir().join(format!("npt-walk-loop-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("sub")).unwrap();
        std::fs::write(dir.join("sub/pose.obj"), "v 0 0 0\n").unwrap();
        std::os::unix::fs::symlink(&dir, dir.join("sub/loop")).unwrap();
        let c = collect_sources(std::slice::from_ref(&dir), true);
        let _ = std::fs::remove_dir_all(&dir);
        let c = c.unwrap();
        assert_eq!(c.sources.len(), 1, "{:?}", c.sources);
        assert_eq!(c.sources[0].name, Path::new("sub/pose"));
        assert!(c.unlisted.is_empty(), "{:?}", c.unlisted);
    }
}
