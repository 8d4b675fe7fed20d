//! What a script may touch: operation, depth and size limits, and the folders it may
//! read files from.

use std::path::{Path, PathBuf};
use strata_core::{Error, Result};

/// Limits applied to every script.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Rhai operations before a script is stopped as runaway.
    pub max_operations: u64,
    /// Nested function calls.
    pub max_call_depth: usize,
    /// Nesting of expressions (global, inside functions).
    pub max_expr_depth: (usize, usize),
    /// Characters in one string.
    pub max_string_size: usize,
    /// Elements in one array.
    pub max_array_size: usize,
    /// Entries in one object map.
    pub max_map_size: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_operations: 50_000_000,
            max_call_depth: 64,
            max_expr_depth: (128, 64),
            max_string_size: 1 << 20,
            max_array_size: 1 << 20,
            max_map_size: 1 << 16,
        }
    }
}

impl Limits {
    /// Apply the limits to an engine.
    pub fn apply(&self, engine: &mut rhai::Engine) {
        engine
            .set_max_operations(self.max_operations)
            .set_max_call_levels(self.max_call_depth)
            .set_max_expr_depths(self.max_expr_depth.0, self.max_expr_depth.1)
            .set_max_string_size(self.max_string_size)
            .set_max_array_size(self.max_array_size)
            .set_max_map_size(self.max_map_size);
    }
}

/// The folders a script may read: its own folder, the project's `robots/` folder, and
/// folders the user names (`--path`). Relative names are looked up in the script's
/// folder, then its parent, then the current folder.
#[derive(Debug, Clone, Default)]
pub struct FileAccess {
    roots: Vec<PathBuf>,
    bases: Vec<PathBuf>,
}

fn canonical(p: &Path) -> Option<PathBuf> {
    std::fs::canonicalize(p).ok()
}

impl FileAccess {
    /// Access for a script in `script_dir`, plus the extra folders `paths`.
    pub fn for_script(script_dir: &Path, paths: &[PathBuf]) -> Self {
        let mut a = FileAccess::default();
        let cwd = std::env::current_dir().unwrap_or_default();
        let script_dir = if script_dir.as_os_str().is_empty() {
            cwd.clone()
        } else {
            script_dir.to_path_buf()
        };
        a.add_root(&script_dir);
        for base in [script_dir.clone(), script_dir.join(".."), cwd.clone()] {
            a.add_root(&base.join("robots"));
            if let Some(b) = canonical(&base) {
                if !a.bases.contains(&b) {
                    a.bases.push(b);
                }
            }
        }
        if let Some(dir) = std::env::var_os("STRATA_ROBOTS") {
            a.add_root(Path::new(&dir));
        }
        for p in paths {
            a.add_root(p);
            if let Some(b) = canonical(p) {
                a.bases.push(b);
            }
        }
        a
    }

    /// Allow reading under `dir` (ignored when it does not exist).
    pub fn add_root(&mut self, dir: &Path) {
        if let Some(c) = canonical(dir) {
            if !self.roots.contains(&c) {
                self.roots.push(c);
            }
        }
    }

    /// The folders scripts may read.
    pub fn roots(&self) -> &[PathBuf] {
        &self.roots
    }

    /// Ok when `canonical` lies under an allowed folder; else access denied for `shown`.
    fn inside(&self, canonical: &Path, shown: &Path) -> Result<()> {
        if self.roots.iter().any(|r| canonical.starts_with(r)) {
            return Ok(());
        }
        let allowed = self
            .roots
            .iter()
            .map(|r| r.display().to_string())
            .collect::<Vec<_>>()
            .join(", ");
        Err(Error::AccessDenied {
            path: shown.to_path_buf(),
            allowed,
        })
    }

    /// Where a script may write `name`: relative to its folder, inside an allowed folder.
    pub fn writable(&self, name: &str) -> Result<PathBuf> {
        let p = Path::new(name);
        let base = self.bases.first().cloned().unwrap_or_default();
        let full = if p.is_absolute() {
            p.to_path_buf()
        } else {
            base.join(p)
        };
        let parent = full.parent().and_then(canonical).ok_or_else(|| {
            Error::Invalid(format!("cannot write `{name}`: its folder does not exist"))
        })?;
        self.inside(&parent, &full)?;
        Ok(parent.join(full.file_name().unwrap_or_default()))
    }

    /// The file a script means by `name`, if it exists and lies under an allowed folder.
    pub fn resolve(&self, name: &str) -> Result<PathBuf> {
        let p = Path::new(name);
        let candidates: Vec<PathBuf> = if p.is_absolute() {
            vec![p.to_path_buf()]
        } else {
            self.bases.iter().map(|b| b.join(p)).collect()
        };
        let Some(found) = candidates
            .iter()
            .find_map(|c| canonical(c).filter(|c| c.is_file()))
        else {
            let looked: Vec<String> = candidates.iter().map(|c| c.display().to_string()).collect();
            return Err(Error::Invalid(format!(
                "file `{name}` not found (looked at {})",
                looked.join(", ")
            )));
        };
        self.inside(&found, &found)?;
        Ok(found)
    }
}
