//! Opening files under a sandbox: where a path really leads, whether that lies under the
//! allowed folders, and writing without ever following a symbolic link.
//!
//! The rule the scripting layer applies to every file it opens (see the book's
//! "Reliability" chapter): a name is first turned into the place it leads to
//! ([`resolved`]: every symbolic link followed, `.` and `..` applied), and that place must
//! lie under one of the allowed folders ([`inside`]). The decision never depends on
//! whether the file exists, so a script cannot learn anything about files outside its
//! folders. Writes go through [`write_replacing`] or [`create_replacing`], which refuse a
//! name that is a symbolic link and never write through one.

use crate::{Error, Result};
use std::ffi::OsString;
use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Symbolic links followed before a path counts as a loop (Linux's limit too).
const MAX_LINKS: usize = 40;

/// The place `path` leads to: absolute, every symbolic link followed (a dangling one
/// too, to where it points), `.` and `..` applied. Where a component does not exist, the
/// rest is applied as written. For an existing file this is `std::fs::canonicalize`; for
/// a missing one it is where the file would be, so that a sandbox decides the same way
/// whether a file exists or not.
pub fn resolved(path: &Path) -> PathBuf {
    let start = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir().unwrap_or_default().join(path)
    };
    // Components still to apply, the next one last.
    let mut todo: Vec<OsString> = Vec::new();
    push_components(&mut todo, &start);
    let mut out = PathBuf::new();
    let mut links = 0;
    while let Some(c) = todo.pop() {
        let comp = Path::new(&c);
        match comp.components().next() {
            Some(Component::Prefix(_)) => out = PathBuf::from(&c),
            Some(Component::RootDir) => {
                // The start of an absolute path (or of an absolute link's target), on the
                // same drive on Windows.
                let mut root = PathBuf::new();
                if let Some(p @ Component::Prefix(_)) = out.components().next() {
                    root.push(p.as_os_str());
                }
                root.push(&c);
                out = root;
            }
            Some(Component::CurDir) | None => {}
            Some(Component::ParentDir) => {
                out.pop();
            }
            Some(Component::Normal(name)) => {
                let next = out.join(name);
                let link = std::fs::symlink_metadata(&next)
                    .map(|m| m.file_type().is_symlink())
                    .unwrap_or(false);
                if link && links < MAX_LINKS {
                    links += 1;
                    if let Ok(target) = std::fs::read_link(&next) {
                        // A relative target is taken from the link's folder (`out`).
                        push_components(&mut todo, &target);
                        continue;
                    }
                }
                out = next;
            }
        }
    }
    out
}

/// Queue the components of `p` so that its first one is popped next.
fn push_components(todo: &mut Vec<OsString>, p: &Path) {
    let comps: Vec<OsString> = p
        .components()
        .map(|c| c.as_os_str().to_os_string())
        .collect();
    todo.extend(comps.into_iter().rev());
}

/// Whether the resolved place `path` lies under one of the (resolved) folders `roots`.
pub fn is_inside(path: &Path, roots: &[PathBuf]) -> bool {
    roots.iter().any(|r| path.starts_with(r))
}

/// The place `path` leads to, if it lies under one of `roots`; else
/// [`Error::AccessDenied`] naming that place. Existence is not looked at: the answer for
/// a file outside the roots is the same whether it exists or not.
pub fn inside(path: &Path, roots: &[PathBuf]) -> Result<PathBuf> {
    let place = resolved(path);
    if is_inside(&place, roots) {
        Ok(place)
    } else {
        Err(denied(&place, roots))
    }
}

/// The error for a place outside `roots`.
pub fn denied(place: &Path, roots: &[PathBuf]) -> Error {
    Error::AccessDenied {
        path: place.to_path_buf(),
        allowed: roots
            .iter()
            .map(|r| r.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
    }
}

/// The file beside `path` with extension `ext` (an SRDF beside its URDF), if there is
/// one. With `roots`, a companion that is a symbolic link leading outside them is
/// [`Error::AccessDenied`] (whether its target exists or not); one that leads to a
/// missing file inside is no companion. The path returned is the resolved one.
pub fn companion(path: &Path, ext: &str, roots: Option<&[PathBuf]>) -> Result<Option<PathBuf>> {
    let beside = path.with_extension(ext);
    let Some(roots) = roots else {
        return Ok(beside.is_file().then_some(beside));
    };
    if std::fs::symlink_metadata(&beside).is_err() {
        return Ok(None);
    }
    let place = inside(&beside, roots)?;
    Ok(place.is_file().then_some(place))
}

/// An error when `path` is a symbolic link (dangling or not).
pub fn refuse_link(path: &Path) -> io::Result<()> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!(
                "{} is a symbolic link; Strata never writes through links (remove it or choose another name)",
                path.display()
            ),
        )),
        _ => Ok(()),
    }
}

/// Write `bytes` to `path`, replacing it, without following a symbolic link: refused when
/// `path` is a link; written to a new file in the same folder (created exclusively, which
/// never follows a link) and renamed over `path`, so a link or hard link put there in the
/// meantime is replaced, not written through, and a reader never sees half a file.
pub fn write_replacing(path: &Path, bytes: &[u8]) -> io::Result<()> {
    refuse_link(path)?;
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path.file_name().ok_or_else(|| {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{} names no file", path.display()),
        )
    })?;
    let mut tmp_name = OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(
        ".{}.{}.tmp",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let tmp = path.with_file_name(tmp_name);
    let written = (|| {
        let mut f = OpenOptions::new().write(true).create_new(true).open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// Create `path` for writing (a recording streamed as it runs), replacing a regular file
/// there, without following a symbolic link: refused when `path` is a link; an existing
/// file is removed (so a hard link elsewhere keeps its content) and a new one created
/// exclusively (`O_CREAT | O_EXCL`, which never follows a link: a link put there in the
/// meantime makes it fail). A character device or a pipe there (`/dev/null`, a named
/// pipe a viewer reads) is written into as it is.
pub fn create_replacing(path: &Path) -> io::Result<File> {
    clear_for_writing(path)?;
    if is_stream(path) {
        return OpenOptions::new().write(true).open(path);
    }
    OpenOptions::new().write(true).create_new(true).open(path)
}

/// Whether `path` is, itself (not through a link), a character device or a named pipe.
fn is_stream(path: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        std::fs::symlink_metadata(path).is_ok_and(|m| {
            let t = m.file_type();
            t.is_char_device() || t.is_fifo()
        })
    }
    #[cfg(not(unix))]
    {
        let _ = path;
        false
    }
}

/// Make way for a new file at `path`, for a writer that opens it itself: refused when
/// `path` is a symbolic link; a regular file there is removed (so a hard link elsewhere
/// keeps its content).
pub fn clear_for_writing(path: &Path) -> io::Result<()> {
    refuse_link(path)?;
    if std::fs::symlink_metadata(path).is_ok_and(|m| m.is_file()) {
        std::fs::remove_file(path)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("strata-fs-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::canonicalize(d).unwrap()
    }

    /// A recording can stream into `/dev/null` (the benches do); a regular file is
    /// replaced, not appended to.
    #[cfg(unix)]
    #[test]
    fn devices_are_written_into_and_files_replaced() {
        let mut f = create_replacing(Path::new("/dev/null")).unwrap();
        f.write_all(b"nothing").unwrap();
        let d = scratch("devices");
        let p = d.join("run.mcap");
        std::fs::write(&p, "old content").unwrap();
        create_replacing(&p).unwrap().write_all(b"new").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
    }

    #[test]
    fn resolved_matches_canonicalize_and_places_missing_files() {
        let d = scratch("resolved");
        std::fs::create_dir_all(d.join("a/b")).unwrap();
        std::fs::write(d.join("a/b/f"), "x").unwrap();
        let f = d.join("a/./b/../b/f");
        assert_eq!(resolved(&f), std::fs::canonicalize(&f).unwrap());
        assert_eq!(resolved(&d.join("a/missing/../b/g")), d.join("a/b/g"));
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink("a/b", d.join("l")).unwrap();
            std::os::unix::fs::symlink("/nowhere/at/all", d.join("dangling")).unwrap();
            assert_eq!(resolved(&d.join("l/f")), d.join("a/b/f"));
            assert_eq!(resolved(&d.join("l/../b")), d.join("a/b"));
            assert_eq!(
                resolved(&d.join("dangling/x")),
                Path::new("/nowhere/at/all/x")
            );
            std::os::unix::fs::symlink("loop", d.join("loop")).unwrap();
            let _ = resolved(&d.join("loop/x"));
        }
        let _ = std::fs::remove_dir_all(&d);
    }

    #[cfg(unix)]
    #[test]
    fn writes_never_follow_links() {
        let d = scratch("write");
        let victim = d.join("victim.txt");
        std::fs::write(&victim, "keep").unwrap();
        std::os::unix::fs::symlink(&victim, d.join("link")).unwrap();
        assert!(write_replacing(&d.join("link"), b"bad").is_err());
        assert!(create_replacing(&d.join("link")).is_err());
        std::fs::hard_link(&victim, d.join("hard")).unwrap();
        write_replacing(&d.join("hard"), b"new").unwrap();
        drop(create_replacing(&d.join("hard")).unwrap());
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");
        write_replacing(&d.join("plain"), b"one").unwrap();
        write_replacing(&d.join("plain"), b"two").unwrap();
        assert_eq!(std::fs::read_to_string(d.join("plain")).unwrap(), "two");
        let left: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(left.is_empty(), "no temporary file left");
        let _ = std::fs::remove_dir_all(&d);
    }
}
