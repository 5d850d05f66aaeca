//! How the bridge reads its input files, and how it echoes input back.
//!
//! Only regular files are read (a FIFO, a device or a directory is refused
//! at once instead of blocking the command forever), each under a size cap
//! stated here and in the README's "Resource limits". The refusal names the
//! key or option that gave the file (`reference.file`, `--csv`, the
//! experiment file itself).

use std::fs::File;
use std::io::Read;
use std::path::Path;

use piezolab_core::ConfigError;

/// The largest experiment file read, bytes (4 MiB). An inline
/// `reference.values_um` longer than a few hundred thousand values belongs
/// in a `reference.file` CSV; the cap keeps the parser's peak memory (about
/// 40 bytes a value in the TOML tree) under about 200 MB.
pub const MAX_EXPERIMENT_BYTES: u64 = 4 << 20;

/// The largest CSV read (`reference.file`, `identify --csv`), bytes (256 MiB):
/// about 10 M samples of `t_s,y_d_um` or `t_s,u_v,y_um` text.
pub const MAX_CSV_BYTES: u64 = 256 << 20;

/// Reads the regular file `path` as UTF-8 text of at most `cap` bytes. `key`
/// names what gave the file (`reference.file`, `--csv`, or the file's own
/// name for an experiment file) in the refusal.
pub fn read_text(path: &Path, key: &str, cap: u64) -> Result<String, ConfigError> {
    let shown = echo(&path.display().to_string());
    // The file itself as the key (an experiment file) is not named twice.
    let refuse = |why: String| {
        if key == shown {
            ConfigError::invalid(key, why)
        } else {
            ConfigError::invalid(key, format!("{shown}: {why}"))
        }
    };
    let file = open_regular(path).map_err(refuse)?;
    let mut bytes = Vec::new();
    file.take(cap + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| refuse(e.to_string()))?;
    if bytes.len() as u64 > cap {
        return Err(refuse(format!(
            "larger than {} MiB, the most this command reads (see the README's resource limits)",
            cap >> 20
        )));
    }
    String::from_utf8(bytes).map_err(|e| {
        refuse(format!(
            "not UTF-8 text (byte {})",
            e.utf8_error().valid_up_to()
        ))
    })
}

/// Opens `path` without blocking (`O_NONBLOCK`: opening a FIFO with no writer
/// would otherwise wait forever) and keeps it only if it is a regular file,
/// checked on the open file itself so that nothing can swap it in between.
fn open_regular(path: &Path) -> Result<File, String> {
    use std::os::unix::fs::OpenOptionsExt;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(nix::libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| e.to_string())?;
    let meta = file.metadata().map_err(|e| e.to_string())?;
    if !meta.is_file() {
        let what = if meta.is_dir() {
            "a directory"
        } else {
            "not a regular file (a FIFO, socket or device)"
        };
        return Err(format!("{what}: only regular files are read"));
    }
    Ok(file)
}

/// `s` made safe to print on a terminal in one line: control characters
/// escaped (`\n`, `\u{1b}`) and cut after
/// [`MAX_ECHO_CHARS`](piezolab_core::error::MAX_ECHO_CHARS) characters.
pub use piezolab_core::error::echo;

/// `s` cut after `max` characters, "…" marking the cut.
pub fn cut(s: &str, max: usize) -> String {
    match s.char_indices().nth(max) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s.to_string(),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn temp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("hw-bridge-input-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    /// A FIFO is refused at once (it would block a plain read forever), naming the key.
    #[test]
    fn fifo_refused_without_blocking() {
        let p = temp("fifo");
        let _ = std::fs::remove_file(&p);
        nix::unistd::mkfifo(&p, nix::sys::stat::Mode::S_IRWXU).unwrap();
        let e = read_text(&p, "reference.file", MAX_CSV_BYTES).unwrap_err();
        assert_eq!(e.path(), "reference.file");
        assert!(e.to_string().contains("not a regular file"), "{e}");
        let _ = std::fs::remove_file(&p);
    }

    /// A directory is refused; a file over the cap is refused with the cap.
    #[test]
    fn directory_and_size_cap() {
        let e = read_text(&std::env::temp_dir(), "--csv", MAX_CSV_BYTES).unwrap_err();
        assert!(e.to_string().contains("a directory"), "{e}");
        let p = temp("big.csv");
        std::fs::write(&p, vec![b'1'; (1 << 20) + 1]).unwrap();
        let e = read_text(&p, "--csv", 1 << 20).unwrap_err();
        assert_eq!(e.path(), "--csv");
        assert!(e.to_string().contains("larger than 1 MiB"), "{e}");
        std::fs::write(&p, b"1\n2\n").unwrap();
        assert_eq!(read_text(&p, "--csv", 1 << 20).unwrap(), "1\n2\n");
    }

    /// Echoed input is one line, without raw control characters, and short.
    #[test]
    fn echo_escapes_and_cuts() {
        assert_eq!(echo("a\nb\u{1b}[2J"), "a\\nb\\u{1b}[2J");
        let long = "k".repeat(10_000);
        assert_eq!(
            echo(&long).chars().count(),
            piezolab_core::error::MAX_ECHO_CHARS + 1
        );
    }
}
