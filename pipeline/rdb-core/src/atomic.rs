use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use crate::{Error, Result};

/// Writes `path` through a temporary file in the same folder and renames it
/// into place once `write` has succeeded, so readers never see a partial file
/// and a failed run leaves the previous good file untouched.
pub fn write_atomic<T, E>(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> Result<T, E>,
) -> Result<T, E>
where
    E: From<Error>,
{
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let io = |op, source| Error::Io {
        op,
        path: path.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(|e| Error::Io {
        op: "create folder",
        path: dir.to_path_buf(),
        source: e,
    })?;
    let tmp = tempfile::Builder::new()
        .prefix(PARTIAL_PREFIX)
        .tempfile_in(dir)
        .map_err(|e| Error::Io {
            op: "create a temporary file in",
            path: dir.to_path_buf(),
            source: e,
        })?;
    let file = tmp.reopen().map_err(|e| io("write", e))?;
    let mut w = BufWriter::new(file);
    let value = write(&mut w)?;
    w.flush().map_err(|e| io("write", e))?;
    w.get_ref().sync_all().map_err(|e| io("write", e))?;
    publish_permissions(tmp.path()).map_err(|e| io("set permissions of", e))?;
    tmp.persist(path).map_err(|e| io("rename into", e.error))?;
    Ok(value)
}

/// Removes the temporary files that [`write_atomic`] left in `dir` when its
/// process was killed mid-write (a lost node, a killed run): the one run
/// that owns `dir` calls it before it writes there again.
pub fn remove_partials(dir: &Path) -> Result<()> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => {
            return Err(Error::Io {
                op: "list",
                path: dir.to_path_buf(),
                source: e,
            });
        }
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let partial = entry
            .file_name()
            .to_string_lossy()
            .starts_with(PARTIAL_PREFIX);
        if partial && path.is_file() {
            std::fs::remove_file(&path).map_err(|e| Error::Io {
                op: "remove",
                path: path.clone(),
                source: e,
            })?;
        }
    }
    Ok(())
}

/// The name prefix of [`write_atomic`]'s temporary files.
pub const PARTIAL_PREFIX: &str = ".rdb-partial-";

/// Temporary files are created private (0600); outputs are for everyone to
/// read, like any file the user's tools write.
pub fn publish_permissions(path: &Path) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o644))?;
    }
    #[cfg(not(unix))]
    let _ = path;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        std::fs::write(&path, "good").unwrap();
        let r: Result<(), Error> = write_atomic(&path, |w| {
            w.write_all(b"half").unwrap();
            Err(Error::SingularHomography { det: 0.0 })
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "good");
        let leftovers: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(leftovers.len(), 1, "the temporary file is removed");
    }

    #[test]
    fn a_killed_writers_temporary_files_are_removed_and_nothing_else() {
        let dir = tempfile::tempdir().unwrap();
        let left = dir.path().join(format!("{PARTIAL_PREFIX}x1"));
        std::fs::write(&left, "half").unwrap();
        std::fs::write(dir.path().join("state.json"), "{}").unwrap();
        std::fs::create_dir(dir.path().join(".epoch-3.partial")).unwrap();
        remove_partials(dir.path()).unwrap();
        assert!(!left.exists());
        assert!(dir.path().join("state.json").exists());
        assert!(dir.path().join(".epoch-3.partial").exists());
        remove_partials(&dir.path().join("absent")).unwrap();
    }

    #[test]
    fn successful_write_replaces() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sub/out.txt");
        write_atomic::<_, Error>(&path, |w| {
            w.write_all(b"new").unwrap();
            Ok(())
        })
        .unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
    }
}
