//! Reading the files that assets name, safely: only regular files, never
//! more bytes than a stated cap, and (for URIs inside a glTF file) only
//! inside the folder of the file that names them unless the caller allows
//! more.
//!
//! Used by the glTF loader (the file itself, its buffers and images) and by
//! the texture loader (scene files' maps). A device file (`/dev/zero`), a
//! FIFO, a socket or a directory is refused before it is opened; a file is
//! read through [`read_capped`], which stops at the cap whatever the file's
//! metadata says, so neither a lying length nor an endless stream can run
//! memory out.
//!
//! Writing goes the other way: [`write_atomic`] replaces a file whole or not
//! at all (the bake cache, the command line's PNGs, benchmark reports).

use std::ffi::OsString;
use std::fs::{self, File, OpenOptions};
use std::io::{self, Read, Write};
use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use thiserror::Error;

/// Why a file was not read.
#[derive(Debug, Error)]
pub enum FileError {
    /// The path exists but is not a regular file.
    #[error("\"{path}\" is not a regular file (it is a {kind}); only regular files are read")]
    NotRegular {
        /// The path.
        path: String,
        /// What it is instead.
        kind: &'static str,
    },
    /// More bytes than the cap.
    #[error("\"{path}\" is larger than the limit of {cap} bytes")]
    TooLarge {
        /// The path.
        path: String,
        /// The cap.
        cap: u64,
    },
    /// The path resolves outside the folder that may be read.
    #[error(
        "\"{uri}\" resolves to \"{resolved}\", outside the folder \"{folder}\" of the file that \
         names it; such URIs are refused unless allowed (loader option \
         `GltfLoadOptions::allow_outside_folder`, command line `--allow-outside-folder`)"
    )]
    OutsideFolder {
        /// The URI as written (percent-decoded).
        uri: String,
        /// Where it leads, symlinks followed.
        resolved: String,
        /// The folder it must stay in.
        folder: String,
    },
    /// An I/O error (missing file, permissions).
    #[error("\"{path}\": {message}")]
    Io {
        /// The path.
        path: String,
        /// The operating system's message.
        message: String,
    },
}

fn io_error(path: &Path, e: std::io::Error) -> FileError {
    FileError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// What a non-regular file is, for messages.
fn kind_of(meta: &std::fs::Metadata) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        let t = meta.file_type();
        if t.is_char_device() {
            return "character device";
        }
        if t.is_block_device() {
            return "block device";
        }
        if t.is_fifo() {
            return "FIFO";
        }
        if t.is_socket() {
            return "socket";
        }
    }
    if meta.is_dir() {
        "directory"
    } else {
        "special file"
    }
}

/// Reads at most `cap` bytes from `reader`. With `exact_cap_is_error`, a
/// reader with more than `cap` bytes is an error ([`FileError::TooLarge`]);
/// without it the first `cap` bytes are returned. `size_hint` (e.g. the
/// file's metadata length) only sizes the first allocation, never beyond the
/// cap: the buffer's capacity never exceeds `cap`.
pub fn read_capped(
    mut reader: impl Read,
    cap: u64,
    size_hint: u64,
    exact_cap_is_error: bool,
    path: &Path,
) -> Result<Vec<u8>, FileError> {
    const CHUNK: u64 = 1 << 16;
    let mut buf: Vec<u8> = Vec::new();
    buf.reserve_exact(size_hint.min(cap) as usize);
    loop {
        let len = buf.len() as u64;
        if len == cap {
            break;
        }
        if buf.capacity() as u64 == len {
            buf.reserve_exact(CHUNK.min(cap - len) as usize);
        }
        let room = (buf.capacity() as u64).min(cap) - len;
        let start = buf.len();
        buf.resize(start + room as usize, 0);
        let n = loop {
            match reader.read(&mut buf[start..]) {
                Ok(n) => break n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(io_error(path, e)),
            }
        };
        buf.truncate(start + n);
        if n == 0 {
            return Ok(buf);
        }
    }
    if exact_cap_is_error {
        let mut probe = [0u8; 1];
        let more = loop {
            match reader.read(&mut probe) {
                Ok(n) => break n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(io_error(path, e)),
            }
        };
        if more > 0 {
            return Err(FileError::TooLarge {
                path: path.display().to_string(),
                cap,
            });
        }
    }
    Ok(buf)
}

/// Reads a regular file (symlinks followed) of at most `cap` bytes; a larger
/// file is [`FileError::TooLarge`], anything but a regular file is
/// [`FileError::NotRegular`] and is never opened (a FIFO would block).
pub fn read_regular(path: &Path, cap: u64) -> Result<Vec<u8>, FileError> {
    read_regular_inner(path, cap, true)
}

/// The first `len` bytes of a regular file (fewer if it is shorter): for
/// glTF buffers, whose files may be longer than their `byteLength`.
pub fn read_regular_prefix(path: &Path, len: u64) -> Result<Vec<u8>, FileError> {
    read_regular_inner(path, len, false)
}

fn read_regular_inner(path: &Path, cap: u64, whole: bool) -> Result<Vec<u8>, FileError> {
    let not_regular = |meta: &std::fs::Metadata| FileError::NotRegular {
        path: path.display().to_string(),
        kind: kind_of(meta),
    };
    let meta = std::fs::metadata(path).map_err(|e| io_error(path, e))?;
    if !meta.is_file() {
        return Err(not_regular(&meta));
    }
    let file = std::fs::File::open(path).map_err(|e| io_error(path, e))?;
    // The path may have been swapped between the check and the open.
    let meta = file.metadata().map_err(|e| io_error(path, e))?;
    if !meta.is_file() {
        return Err(not_regular(&meta));
    }
    read_capped(file, cap, meta.len(), whole, path)
}

/// Decodes `%XX` escapes (invalid escapes are kept as written).
pub fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%'
            && i + 2 < b.len()
            && let (Some(h), Some(l)) = (
                (b[i + 1] as char).to_digit(16),
                (b[i + 2] as char).to_digit(16),
            )
        {
            out.push((h * 16 + l) as u8);
            i += 3;
            continue;
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// The file a relative URI names, resolved against `folder` after
/// percent-decoding. Unless `allow_outside`, the result (symlinks followed)
/// must lie inside `folder` (symlinks followed too); a URI that does not
/// exist is resolved lexically, so the caller's read reports it missing.
pub fn resolve_in_folder(
    folder: &Path,
    uri: &str,
    allow_outside: bool,
) -> Result<PathBuf, FileError> {
    let decoded = percent_decode(uri);
    let joined = folder.join(&decoded);
    if allow_outside {
        return Ok(joined);
    }
    let base = std::fs::canonicalize(if folder.as_os_str().is_empty() {
        Path::new(".")
    } else {
        folder
    })
    .map_err(|e| io_error(folder, e))?;
    let resolved = match std::fs::canonicalize(&joined) {
        Ok(p) => p,
        // Missing: judge the path as written (no symlinks to follow).
        Err(_) => lexical_normal(&base.join(&decoded)),
    };
    if resolved.starts_with(&base) {
        Ok(joined)
    } else {
        Err(FileError::OutsideFolder {
            uri: decoded,
            resolved: resolved.display().to_string(),
            folder: base.display().to_string(),
        })
    }
}

/// `a/b/../c` -> `a/c` without touching the file system.
fn lexical_normal(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
}

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes `bytes` to `path` atomically: readers see either the old file or
/// the whole new one, never a partial write.
///
/// Writes a temporary file `.<stem>.<pid>.<counter>.tmp` in the same
/// directory (created exclusively, so never someone else's), flushes and
/// fsyncs it, then renames it onto `path` (atomic on POSIX; replaces an
/// existing file) and, on Unix, fsyncs the directory (best effort). On any
/// error the temporary file is removed. The parent directory must exist.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let stem = path.file_stem().ok_or_else(|| {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{}: not a file path", path.display()),
        )
    })?;
    let mut attempts = 0;
    let (tmp, file) = loop {
        let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut name = OsString::from(".");
        name.push(stem);
        name.push(format!(".{}.{n}.tmp", std::process::id()));
        let tmp = dir.join(name);
        match OpenOptions::new().write(true).create_new(true).open(&tmp) {
            Ok(f) => break (tmp, f),
            // A stale file of an earlier process with the same pid.
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists && attempts < 16 => attempts += 1,
            Err(e) => return Err(e),
        }
    };
    if let Err(e) = write_sync_rename(file, &tmp, path, bytes) {
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    sync_dir(dir);
    Ok(())
}

fn write_sync_rename(mut file: File, tmp: &Path, path: &Path, bytes: &[u8]) -> io::Result<()> {
    file.write_all(bytes)?;
    file.flush()?;
    file.sync_all()?;
    drop(file);
    fs::rename(tmp, path)
}

/// Makes a rename durable (best effort; not possible on every platform).
fn sync_dir(dir: &Path) {
    #[cfg(unix)]
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    #[cfg(not(unix))]
    let _ = dir;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reader that never ends and counts what it handed out.
    struct Endless(u64);
    impl Read for Endless {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            buf.fill(7);
            self.0 += buf.len() as u64;
            Ok(buf.len())
        }
    }

    #[test]
    fn the_capped_reader_never_returns_or_allocates_more_than_its_cap() {
        let p = Path::new("endless");
        for cap in [0u64, 1, 1000, 65_536, 65_537, 300_000] {
            // An endless stream: an error at the cap, having read cap + 1.
            let mut r = Endless(0);
            let e = read_capped(&mut r, cap, u64::MAX, true, p).unwrap_err();
            assert!(
                matches!(e, FileError::TooLarge { cap: c, .. } if c == cap),
                "{e}"
            );
            assert_eq!(r.0, cap + 1, "bytes read for cap {cap}");
            // Prefix mode: exactly cap bytes, capacity within the cap,
            // whatever the (lying) size hint says.
            for hint in [0, cap / 2, u64::MAX] {
                let v = read_capped(Endless(0), cap, hint, false, p).unwrap();
                assert_eq!(v.len() as u64, cap);
                assert!(
                    v.capacity() as u64 <= cap,
                    "capacity {} > cap {cap}",
                    v.capacity()
                );
            }
        }
        // Short input: all of it, and no error.
        let v = read_capped(&b"hello"[..], 10, 0, true, p).unwrap();
        assert_eq!(v, b"hello");
        assert!(v.capacity() <= 10);
        let v = read_capped(&b"hello"[..], 5, 5, true, p).unwrap();
        assert_eq!(v, b"hello");
        assert!(read_capped(&b"hello!"[..], 5, 5, true, p).is_err());
    }

    #[test]
    fn device_files_and_directories_are_refused_unopened() {
        let e = read_regular(Path::new("/dev/zero"), 1 << 20).unwrap_err();
        assert!(e.to_string().contains("character device"), "{e}");
        let e = read_regular(Path::new("/"), 1 << 20).unwrap_err();
        assert!(e.to_string().contains("directory"), "{e}");
        let e = read_regular(Path::new("/no/such/file"), 1).unwrap_err();
        assert!(matches!(e, FileError::Io { .. }), "{e}");
    }

    #[test]
    fn percent_escapes_decode() {
        assert_eq!(percent_decode("a%20b"), "a b");
        assert_eq!(percent_decode("%2e%2E/x"), "../x");
        assert_eq!(percent_decode("100%"), "100%");
        assert_eq!(percent_decode("%zz"), "%zz");
        assert_eq!(percent_decode("%4"), "%4");
    }

    #[test]
    fn uris_stay_in_their_folder_unless_allowed() {
        let dir = std::env::temp_dir().join(format!("phong-files-{}", std::process::id()));
        let inner = dir.join("asset");
        std::fs::create_dir_all(&inner).unwrap();
        std::fs::write(dir.join("secret.bin"), b"x").unwrap();
        std::fs::write(inner.join("ok.bin"), b"x").unwrap();
        assert!(resolve_in_folder(&inner, "ok.bin", false).is_ok());
        assert!(resolve_in_folder(&inner, "sub/../ok.bin", false).is_ok());
        for bad in [
            "../secret.bin",
            "%2e%2e/secret.bin",
            "../../../../etc/passwd",
            "../missing",
        ] {
            let e = resolve_in_folder(&inner, bad, false).unwrap_err();
            assert!(matches!(e, FileError::OutsideFolder { .. }), "{bad}: {e}");
            assert!(e.to_string().contains("--allow-outside-folder"), "{e}");
            assert!(
                resolve_in_folder(&inner, bad, true).is_ok(),
                "{bad} allowed"
            );
        }
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink(dir.join("secret.bin"), inner.join("link.bin")).unwrap();
            let e = resolve_in_folder(&inner, "link.bin", false).unwrap_err();
            assert!(matches!(e, FileError::OutsideFolder { .. }), "{e}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
