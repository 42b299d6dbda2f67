//! Where the apps find the body kit when none is named. The kit (22 MB) is too big to build into
//! the binary as the weights are, so an installed `npt` looks for it in a few places, in order:
//!
//! 1. `$NPT_KIT`, a file: taken as given, as `--kit` is;
//! 2. `$NPT_HOME/anny_kit.safetensors`;
//! 3. `anny_kit.safetensors` beside the executable (a folder unpacked from an archive);
//! 4. the platform's data folder, `npt/anny_kit.safetensors` in it (the `directories` crate:
//!    `$XDG_DATA_HOME` or `~/.local/share` on Linux, `~/Library/Application Support` on macOS,
//!    `{FOLDERID_RoamingAppData}\npt\data` on Windows);
//! 5. `assets/kit/anny_kit.safetensors` under the current folder (a checkout);
//! 6. the source tree: the checkout the executable was built in, only while the executable lies
//!    inside it (`target/...`), and the checkout `cargo run` / `cargo test` run it in
//!    (`$CARGO_MANIFEST_DIR`), so an installed or copied binary never finds a kit by its build
//!    path.
//!
//! The first file that exists wins; when none does, [`KitNotFound`] names every place looked in
//! and how to get the file there.

use std::ffi::OsString;
use std::fmt;
use std::path::{Path, PathBuf};

/// The kit's file name in every folder it is looked for in.
pub const KIT_FILE_NAME: &str = "anny_kit.safetensors";

/// The kit's path inside an npt checkout.
pub const KIT_IN_CHECKOUT: &str = "assets/kit/anny_kit.safetensors";

/// One place the kit is looked for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KitPlace {
    /// What the place is, for a person: "$NPT_HOME", "beside the executable", ...
    pub what: &'static str,
    /// The file looked for; `None` when the place is not set (an unset variable, no data
    /// folder on this system).
    pub path: Option<PathBuf>,
}

impl fmt::Display for KitPlace {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.path {
            Some(p) => write!(f, "{} ({})", p.display(), self.what),
            None => write!(f, "{} (not set)", self.what),
        }
    }
}

/// No kit in any of the places [`locate_kit`] looks in.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KitNotFound {
    /// Every place looked in, in order.
    pub looked: Vec<KitPlace>,
}

impl std::error::Error for KitNotFound {}

impl KitNotFound {
    /// How to get the kit into one of the places looked in.
    pub fn help(&self) -> String {
        let mut s = format!(
            "get it from an npt checkout ({KIT_IN_CHECKOUT}, 22 MB) and copy it to one of the \
             folders above"
        );
        // The data folder is the usual home of an installed binary's files: spell out the copy.
        if let Some(dir) = self
            .looked
            .iter()
            .find(|p| p.what == DATA_FOLDER)
            .and_then(|p| p.path.as_deref()?.parent())
        {
            s.push_str(&format!(
                " (e.g. mkdir -p \"{0}\" && cp {KIT_IN_CHECKOUT} \"{0}\")",
                dir.display()
            ));
        }
        s.push_str(", or set NPT_KIT to its path, or pass --kit");
        s
    }
}

impl fmt::Display for KitNotFound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "cannot find the body kit {KIT_FILE_NAME}; looked in, in order:"
        )?;
        for p in &self.looked {
            writeln!(f, "  {p}")?;
        }
        write!(f, "{}", self.help())
    }
}

const DATA_FOLDER: &str = "the data folder";

/// What the lookup reads from the process, gathered once so the order is testable.
#[derive(Debug, Clone, Default)]
struct Environment {
    npt_kit: Option<OsString>,
    npt_home: Option<OsString>,
    exe_dir: Option<PathBuf>,
    data_dir: Option<PathBuf>,
    cwd: Option<PathBuf>,
    /// Checkouts to look in last ("the source tree"), each with why.
    source_trees: Vec<(&'static str, PathBuf)>,
}

impl Environment {
    fn current() -> Self {
        let exe = std::env::current_exe()
            .ok()
            .and_then(|e| e.canonicalize().ok());
        let mut source_trees = Vec::new();
        // Built in this checkout and still inside it (`target/...`): a developer's binary.
        let built_in = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        if let (Ok(root), Some(exe)) = (built_in.canonicalize(), &exe) {
            if exe.starts_with(&root) {
                source_trees.push(("the source tree it was built in", root));
            }
        }
        // Run by cargo (`cargo run`, `cargo test`): the package's checkout, which a target folder
        // shared between checkouts does not lie in. Every package that links this is in `crates/`.
        if let Some(dir) = std::env::var_os("CARGO_MANIFEST_DIR").filter(|d| !d.is_empty()) {
            let root = PathBuf::from(dir).join("../..");
            let root = root.canonicalize().unwrap_or(root);
            if !source_trees.iter().any(|(_, r)| *r == root) {
                source_trees.push(("the source tree cargo runs it in", root));
            }
        }
        Self {
            npt_kit: std::env::var_os("NPT_KIT"),
            npt_home: std::env::var_os("NPT_HOME"),
            exe_dir: exe.as_deref().and_then(Path::parent).map(Path::to_path_buf),
            data_dir: directories::ProjectDirs::from("", "", "npt")
                .map(|d| d.data_dir().to_path_buf()),
            cwd: std::env::current_dir().ok(),
            source_trees,
        }
    }

    /// Every place after `$NPT_KIT`, in order.
    fn places(&self) -> Vec<KitPlace> {
        let set = |v: &Option<OsString>| v.clone().filter(|v| !v.is_empty()).map(PathBuf::from);
        let mut places = vec![
            KitPlace {
                what: "$NPT_HOME",
                path: set(&self.npt_home).map(|h| h.join(KIT_FILE_NAME)),
            },
            KitPlace {
                what: "beside the executable",
                path: self.exe_dir.as_ref().map(|d| d.join(KIT_FILE_NAME)),
            },
            KitPlace {
                what: DATA_FOLDER,
                path: self.data_dir.as_ref().map(|d| d.join(KIT_FILE_NAME)),
            },
            KitPlace {
                what: "the current folder",
                path: Some(match &self.cwd {
                    Some(cwd) => cwd.join(KIT_IN_CHECKOUT),
                    None => PathBuf::from(KIT_IN_CHECKOUT),
                }),
            },
        ];
        places.extend(self.source_trees.iter().map(|(what, root)| KitPlace {
            what,
            path: Some(root.join(KIT_IN_CHECKOUT)),
        }));
        places
    }

    fn locate(
        &self,
        explicit: Option<&Path>,
        is_file: impl Fn(&Path) -> bool,
    ) -> Result<PathBuf, KitNotFound> {
        if let Some(p) = explicit {
            return Ok(p.to_path_buf());
        }
        if let Some(p) = self.npt_kit.clone().filter(|p| !p.is_empty()) {
            return Ok(PathBuf::from(p));
        }
        let places = self.places();
        if let Some(found) = places
            .iter()
            .filter_map(|p| p.path.as_deref())
            .find(|p| is_file(p))
        {
            return Ok(found.to_path_buf());
        }
        let mut looked = vec![KitPlace {
            what: "$NPT_KIT",
            path: None,
        }];
        looked.extend(places);
        Err(KitNotFound { looked })
    }
}

/// The body kit to load: `explicit` (`--kit`), else the first of the places in this module's
/// list that holds the file. A path given (`explicit`, `$NPT_KIT`) is returned as it is: loading
/// it reports a missing file with its path.
pub fn locate_kit(explicit: Option<&Path>) -> Result<PathBuf, KitNotFound> {
    Environment::current().locate(explicit, Path::is_file)
}

// Unix paths in the expectations.
#[cfg(all(test, unix))]
mod tests {
    use super::*;
    use std::collections::HashSet;

    fn env() -> Environment {
        Environment {
            npt_kit: None,
            npt_home: Some("/home".into()),
            exe_dir: Some("/exe".into()),
            data_dir: Some("/data/npt".into()),
            cwd: Some("/cwd".into()),
            source_trees: vec![("the source tree it was built in", "/src".into())],
        }
    }

    fn find(env: &Environment, files: &[&str]) -> Result<PathBuf, KitNotFound> {
        let files: HashSet<PathBuf> = files.iter().map(PathBuf::from).collect();
        env.locate(None, |p| files.contains(p))
    }

    #[test]
    fn the_first_place_holding_the_kit_wins() {
        let all = [
            "/home/anny_kit.safetensors",
            "/exe/anny_kit.safetensors",
            "/data/npt/anny_kit.safetensors",
            "/cwd/assets/kit/anny_kit.safetensors",
            "/src/assets/kit/anny_kit.safetensors",
        ];
        for k in 0..all.len() {
            assert_eq!(find(&env(), &all[k..]).unwrap(), PathBuf::from(all[k]));
        }
    }

    #[test]
    fn a_named_kit_is_taken_as_given() {
        let mut e = env();
        e.npt_kit = Some("/elsewhere/kit.safetensors".into());
        assert_eq!(
            find(&e, &["/home/anny_kit.safetensors"]).unwrap(),
            PathBuf::from("/elsewhere/kit.safetensors"),
            "$NPT_KIT beats every folder, even when it names no file"
        );
        assert_eq!(
            e.locate(Some(Path::new("given.safetensors")), |_| true)
                .unwrap(),
            PathBuf::from("given.safetensors"),
            "--kit beats $NPT_KIT"
        );
    }

    #[test]
    fn not_found_names_every_place_and_how_to_get_the_kit() {
        let mut e = env();
        e.npt_home = Some("".into());
        let err = find(&e, &[]).unwrap_err();
        let whats: Vec<_> = err.looked.iter().map(|p| p.what).collect();
        assert_eq!(
            whats,
            [
                "$NPT_KIT",
                "$NPT_HOME",
                "beside the executable",
                "the data folder",
                "the current folder",
                "the source tree it was built in"
            ]
        );
        let msg = err.to_string();
        for needle in [
            "$NPT_KIT (not set)",
            "$NPT_HOME (not set)",
            "/exe/anny_kit.safetensors (beside the executable)",
            "/data/npt/anny_kit.safetensors (the data folder)",
            "/cwd/assets/kit/anny_kit.safetensors (the current folder)",
            "/src/assets/kit/anny_kit.safetensors (the source tree it was built in)",
            "mkdir -p \"/data/npt\" && cp assets/kit/anny_kit.safetensors \"/data/npt\"",
            "set NPT_KIT",
        ] {
            assert!(msg.contains(needle), "{needle:?} in {msg}");
        }
    }
}
