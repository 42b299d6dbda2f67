//! `cargo xtask deps`: the checks that keep the crate picture honest (ARCHITECTURE.md, "Allowed
//! dependencies"): every dependency between the workspace's crates that `cargo metadata` reports is
//! listed there and every listed one exists, and no two source files of a crate use each other.
//!
//! A file *uses* another when one of its own `use` declarations (not a `pub use` re-export), or a
//! `crate::`/`super::` path in its code, names an item the other file defines (a re-export is
//! followed to the file that defines the item). Two files that use each other are an import
//! circle: neither can be read, moved or tested without the other. `#[cfg(test)]` items are left
//! out (tests may reach anywhere in their crate).

use anyhow::{bail, Context, Result};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// One dependency between workspace crates: (from, to, dev).
pub type Edge = (String, String, bool);

/// The workspace's crate-to-crate dependencies, from `cargo metadata` (normal and build ones as
/// edges, dev-dependencies marked; a crate's dev-dependency on itself, for test features, left out).
pub fn crate_edges(root: &Path) -> Result<BTreeSet<Edge>> {
    let out = std::process::Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(root)
        .output()
        .context("cannot run cargo metadata")?;
    if !out.status.success() {
        bail!(
            "cargo metadata failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    let packages = meta["packages"].as_array().context("no packages")?;
    let members: BTreeSet<&str> = packages.iter().filter_map(|p| p["name"].as_str()).collect();
    let mut edges = BTreeSet::new();
    for p in packages {
        let from = p["name"].as_str().unwrap_or_default();
        for d in p["dependencies"].as_array().into_iter().flatten() {
            let to = d["name"].as_str().unwrap_or_default();
            if !members.contains(to) || to == from {
                continue;
            }
            let dev = d["kind"].as_str() == Some("dev");
            edges.insert((from.to_string(), to.to_string(), dev));
        }
    }
    // A crate that depends on another normally needs no dev edge to it as well.
    let normal: BTreeSet<(String, String)> = edges
        .iter()
        .filter(|e| !e.2)
        .map(|e| (e.0.clone(), e.1.clone()))
        .collect();
    edges.retain(|e| !e.2 || !normal.contains(&(e.0.clone(), e.1.clone())));
    Ok(edges)
}

/// The edges ARCHITECTURE.md allows: the lines `FROM -> TO` (or `FROM -> TO (dev)`) of the code
/// block under its "Allowed dependencies" heading.
pub fn allowed_edges(architecture: &str) -> Result<BTreeSet<Edge>> {
    let section = architecture
        .split("\n## ")
        .find(|s| s.starts_with("Allowed dependencies"))
        .context("ARCHITECTURE.md has no \"## Allowed dependencies\" section")?;
    let block = section
        .split("```")
        .nth(1)
        .context("the \"Allowed dependencies\" section has no code block")?;
    let mut edges = BTreeSet::new();
    // The fence's first line is its info string (`text`).
    for line in block
        .lines()
        .skip(1)
        .map(str::trim)
        .filter(|l| !l.is_empty())
    {
        let (edge, dev) = match line.strip_suffix("(dev)") {
            Some(e) => (e.trim(), true),
            None => (line, false),
        };
        let Some((from, tos)) = edge.split_once("->") else {
            bail!("not an edge in ARCHITECTURE.md's allowed dependencies: {line:?}");
        };
        for to in tos.split(',').map(str::trim).filter(|t| !t.is_empty()) {
            edges.insert((from.trim().to_string(), to.to_string(), dev));
        }
    }
    Ok(edges)
}

/// A module path inside one crate (`[]` is the crate root).
type ModPath = Vec<String>;

/// What one source file defines, re-exports and uses.
#[derive(Default)]
struct FileFacts {
    defines: BTreeSet<String>,
    /// Re-exported name -> the path it names (as written, relative to this module).
    reexports: BTreeMap<String, Vec<String>>,
    /// Paths this file names (as written).
    uses: Vec<Vec<String>>,
    /// Child modules declared here (`mod x;`).
    children: BTreeSet<String>,
}

/// The module path of each `.rs` file under `src`.
fn module_files(src: &Path) -> BTreeMap<ModPath, PathBuf> {
    let mut files = BTreeMap::new();
    for entry in walkdir::WalkDir::new(src).into_iter().flatten() {
        let path = entry.path();
        if path.extension().and_then(|e| e.to_str()) != Some("rs") {
            continue;
        }
        let Ok(rel) = path.strip_prefix(src) else {
            continue;
        };
        let mut parts: Vec<String> = rel
            .with_extension("")
            .components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect();
        if matches!(
            parts.last().map(String::as_str),
            Some("mod" | "lib" | "main")
        ) {
            parts.pop();
        }
        files.insert(parts, path.to_path_buf());
    }
    files
}

fn is_cfg_test(attrs: &[syn::Attribute]) -> bool {
    attrs.iter().any(|a| {
        a.path().is_ident("cfg")
            && a.meta
                .require_list()
                .is_ok_and(|l| l.tokens.to_string().contains("test"))
    })
}

fn item_attrs(item: &syn::Item) -> &[syn::Attribute] {
    use syn::Item::*;
    match item {
        Const(i) => &i.attrs,
        Enum(i) => &i.attrs,
        Fn(i) => &i.attrs,
        Impl(i) => &i.attrs,
        Macro(i) => &i.attrs,
        Mod(i) => &i.attrs,
        Static(i) => &i.attrs,
        Struct(i) => &i.attrs,
        Trait(i) => &i.attrs,
        Type(i) => &i.attrs,
        Union(i) => &i.attrs,
        Use(i) => &i.attrs,
        _ => &[],
    }
}

/// Every path of a use tree, with the name it binds (`self` binds the module's last segment).
fn use_paths(tree: &syn::UseTree, prefix: &mut Vec<String>, out: &mut Vec<(Vec<String>, String)>) {
    match tree {
        syn::UseTree::Path(p) => {
            prefix.push(p.ident.to_string());
            use_paths(&p.tree, prefix, out);
            prefix.pop();
        }
        syn::UseTree::Name(n) => {
            let name = n.ident.to_string();
            if name == "self" {
                if let Some(last) = prefix.last() {
                    out.push((prefix.clone(), last.clone()));
                }
            } else {
                let mut p = prefix.clone();
                p.push(name.clone());
                out.push((p, name));
            }
        }
        syn::UseTree::Rename(r) => {
            let mut p = prefix.clone();
            p.push(r.ident.to_string());
            out.push((p, r.rename.to_string()));
        }
        syn::UseTree::Glob(_) => {}
        syn::UseTree::Group(g) => {
            for t in &g.items {
                use_paths(t, prefix, out);
            }
        }
    }
}

/// `crate::`/`super::` paths in the code of a file.
struct PathCollector<'a>(&'a mut Vec<Vec<String>>);

impl<'ast> syn::visit::Visit<'ast> for PathCollector<'_> {
    fn visit_path(&mut self, p: &'ast syn::Path) {
        let segs: Vec<String> = p.segments.iter().map(|s| s.ident.to_string()).collect();
        if matches!(segs.first().map(String::as_str), Some("crate" | "super")) {
            self.0.push(segs);
        }
        syn::visit::visit_path(self, p);
    }

    fn visit_item_use(&mut self, u: &'ast syn::ItemUse) {
        // A `use` inside a function is a use; re-exports are not (top-level ones are read apart).
        if matches!(u.vis, syn::Visibility::Inherited) {
            let mut paths = Vec::new();
            use_paths(&u.tree, &mut Vec::new(), &mut paths);
            self.0.extend(paths.into_iter().map(|(p, _)| p));
        }
    }
}

fn file_facts(text: &str) -> Result<FileFacts> {
    use syn::visit::Visit;
    let file = syn::parse_file(text)?;
    let mut f = FileFacts::default();
    let items: Vec<&syn::Item> = file
        .items
        .iter()
        .filter(|i| !is_cfg_test(item_attrs(i)))
        .collect();
    for item in &items {
        let ident = match item {
            syn::Item::Const(i) => Some(&i.ident),
            syn::Item::Enum(i) => Some(&i.ident),
            syn::Item::Fn(i) => Some(&i.sig.ident),
            syn::Item::Macro(i) => i.ident.as_ref(),
            syn::Item::Static(i) => Some(&i.ident),
            syn::Item::Struct(i) => Some(&i.ident),
            syn::Item::Trait(i) => Some(&i.ident),
            syn::Item::Type(i) => Some(&i.ident),
            syn::Item::Union(i) => Some(&i.ident),
            syn::Item::Mod(m) => {
                if m.content.is_none() {
                    f.children.insert(m.ident.to_string());
                }
                None
            }
            _ => None,
        };
        if let Some(i) = ident {
            f.defines.insert(i.to_string());
        }
        if let syn::Item::Use(u) = item {
            let mut paths = Vec::new();
            use_paths(&u.tree, &mut Vec::new(), &mut paths);
            let reexport = !matches!(u.vis, syn::Visibility::Inherited);
            for (path, name) in paths {
                if reexport {
                    f.reexports.insert(name, path);
                } else {
                    f.uses.push(path);
                }
            }
        } else {
            PathCollector(&mut f.uses).visit_item(item);
        }
    }
    Ok(f)
}

/// The file (module) that defines what `path`, written in module `from`, names; `None` for names
/// outside the crate or not found.
fn resolve(
    facts: &BTreeMap<ModPath, FileFacts>,
    from: &ModPath,
    path: &[String],
    depth: usize,
) -> Option<ModPath> {
    let (mut module, rest): (ModPath, &[String]) = match path.first().map(String::as_str) {
        Some("crate") => (Vec::new(), &path[1..]),
        Some("self") => (from.clone(), &path[1..]),
        Some("super") => {
            let mut m = from.clone();
            let mut rest = path;
            while rest.first().map(String::as_str) == Some("super") {
                m.pop();
                rest = &rest[1..];
            }
            (m, rest)
        }
        Some(first) if facts.get(from).is_some_and(|f| f.children.contains(first)) => {
            (from.clone(), path)
        }
        _ => return None,
    };
    let mut i = 0;
    while i < rest.len() {
        let mut next = module.clone();
        next.push(rest[i].clone());
        if !facts.contains_key(&next) {
            break;
        }
        module = next;
        i += 1;
    }
    let name = rest.get(i)?;
    let f = facts.get(&module)?;
    if f.defines.contains(name) {
        return Some(module);
    }
    match f.reexports.get(name) {
        Some(target) if depth < 8 => resolve(facts, &module, target, depth + 1),
        _ => None,
    }
}

/// The import circles of one crate's sources: pairs of files (paths under `src`) that use each
/// other.
pub fn file_circles(src: &Path) -> Result<Vec<(String, String)>> {
    let files = module_files(src);
    let mut facts = BTreeMap::new();
    for (module, path) in &files {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let f = file_facts(&text).with_context(|| format!("cannot parse {}", path.display()))?;
        facts.insert(module.clone(), f);
    }
    let mut edges: BTreeSet<(ModPath, ModPath)> = BTreeSet::new();
    for (module, f) in &facts {
        for path in &f.uses {
            if let Some(target) = resolve(&facts, module, path, 0) {
                if &target != module {
                    edges.insert((module.clone(), target));
                }
            }
        }
    }
    let name = |m: &ModPath| -> String {
        files
            .get(m)
            .and_then(|p| p.strip_prefix(src).ok())
            .map_or_else(|| m.join("/"), |p| p.display().to_string())
    };
    Ok(edges
        .iter()
        .filter(|(a, b)| a < b && edges.contains(&(b.clone(), a.clone())))
        .map(|(a, b)| (name(a), name(b)))
        .collect())
}

/// Every finding of the checks, one line each (empty: all is as ARCHITECTURE.md says).
pub fn check(root: &Path) -> Result<Vec<String>> {
    let architecture = std::fs::read_to_string(root.join("ARCHITECTURE.md"))
        .context("cannot read ARCHITECTURE.md")?;
    let allowed = allowed_edges(&architecture)?;
    let actual = crate_edges(root)?;
    let name = |e: &Edge| format!("{} -> {}{}", e.0, e.1, if e.2 { " (dev)" } else { "" });
    let mut findings = Vec::new();
    for e in actual.difference(&allowed) {
        findings.push(format!(
            "dependency not allowed by ARCHITECTURE.md: {}",
            name(e)
        ));
    }
    for e in allowed.difference(&actual) {
        findings.push(format!(
            "ARCHITECTURE.md allows a dependency that does not exist (stale picture): {}",
            name(e)
        ));
    }
    let mut crates: Vec<PathBuf> = std::fs::read_dir(root.join("crates"))?
        .flatten()
        .map(|e| e.path())
        .collect();
    crates.push(root.join("xtask"));
    crates.sort();
    for dir in crates {
        let src = dir.join("src");
        if !src.is_dir() {
            continue;
        }
        let krate = dir.file_name().map(|n| n.to_string_lossy().into_owned());
        for (a, b) in file_circles(&src)? {
            findings.push(format!(
                "import circle in {}: {a} <-> {b}",
                krate.as_deref().unwrap_or("?")
            ));
        }
    }
    Ok(findings)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_crates_and_files_are_as_architecture_md_says() {
        let findings = check(&crate::root()).unwrap();
        assert!(findings.is_empty(), "{}", findings.join("\n"));
    }

    #[test]
    fn a_circle_between_two_files_is_found() {
        let dir = tempfile_dir();
        let src = dir.join("src");
        std::fs::create_dir_all(src.join("a")).unwrap();
        std::fs::write(src.join("lib.rs"), "mod a;\nmod b;\nmod c;\n").unwrap();
        std::fs::write(
            src.join("a.rs"),
            "mod inner;\nuse crate::b::Bee;\npub struct Ay;\n",
        )
        .unwrap();
        // A child that uses its parent while the parent uses the child's item.
        std::fs::write(src.join("a/inner.rs"), "use super::Ay;\npub fn f() {}\n").unwrap();
        std::fs::write(
            src.join("b.rs"),
            "pub struct Bee;\nfn g() -> crate::a::Ay { todo!() }\n",
        )
        .unwrap();
        // A re-export is followed to the file that defines the item; it is not a use itself.
        std::fs::write(src.join("c.rs"), "pub use crate::b::Bee;\n").unwrap();
        assert_eq!(
            file_circles(&src).unwrap(),
            vec![("a.rs".to_string(), "b.rs".to_string())]
        );
        std::fs::write(
            src.join("a.rs"),
            "mod inner;\nuse inner::f;\nuse crate::c::Bee;\npub struct Ay;\n",
        )
        .unwrap();
        let mut found = file_circles(&src).unwrap();
        found.sort();
        assert_eq!(
            found,
            vec![
                ("a.rs".to_string(), "a/inner.rs".to_string()),
                ("a.rs".to_string(), "b.rs".to_string())
            ]
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn allowed_edges_are_read_from_the_code_block() {
        let doc = "# A\n\n## Allowed dependencies\n\ntext\n\n```text\nnpt-b -> npt-a, npt-c\nnpt-d -> npt-a (dev)\n```\n\n## Next\n";
        let e = allowed_edges(doc).unwrap();
        assert!(e.contains(&("npt-b".into(), "npt-a".into(), false)));
        assert!(e.contains(&("npt-b".into(), "npt-c".into(), false)));
        assert!(e.contains(&("npt-d".into(), "npt-a".into(), true)));
        assert_eq!(e.len(), 3);
        assert!(allowed_edges("# nothing\n").is_err());
    }

    fn tempfile_dir() -> PathBuf {
        let dir = std::env::temp_dir().join(format!("npt-xtask-deps-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        dir
    }
}
