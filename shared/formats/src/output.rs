//! The one place that creates a run's output files and directories
//! (track.csv, summary.json, heading.csv, plots, `.pnsrec`, CSV v1
//! exports...): they are a person's location history, so they are created
//! with the modes of `[output]` (default [`DEFAULT_FILE_MODE`] and
//! [`DEFAULT_DIR_MODE`]: the owner reads and writes, its group reads,
//! others nothing). The process's umask still applies on top, as for any
//! file created on Unix.
//!
//! The modes are set once per process at start ([`set_modes`], from the
//! configuration); every writer then calls [`create_file`], [`write`] or
//! [`create_dir_all`] here instead of `std::fs`. A file that already exists
//! keeps its owner and is narrowed to the configured mode, never widened;
//! an existing directory (`--out /tmp`) is left as it is.

use std::fs::{DirBuilder, File, OpenOptions};
use std::io::Write as _;
use std::os::unix::fs::{DirBuilderExt as _, OpenOptionsExt as _, PermissionsExt as _};
use std::path::Path;
use std::sync::atomic::{AtomicU32, Ordering};

/// Mode of the output files unless configured: `rw-r-----`.
pub const DEFAULT_FILE_MODE: u32 = 0o640;
/// Mode of the output directories unless configured: `rwxr-x---`.
pub const DEFAULT_DIR_MODE: u32 = 0o750;

static FILE_MODE: AtomicU32 = AtomicU32::new(DEFAULT_FILE_MODE);
static DIR_MODE: AtomicU32 = AtomicU32::new(DEFAULT_DIR_MODE);

/// The permission bits a mode may carry (no set-id or sticky bits).
const PERMISSION_BITS: u32 = 0o777;

/// Sets the modes of every output file and directory this process creates
/// from now on (bits beyond `0o777` are dropped).
pub fn set_modes(file_mode: u32, dir_mode: u32) {
    FILE_MODE.store(file_mode & PERMISSION_BITS, Ordering::Relaxed);
    DIR_MODE.store(dir_mode & PERMISSION_BITS, Ordering::Relaxed);
}

/// The mode output files are created with (before the umask).
pub fn file_mode() -> u32 {
    FILE_MODE.load(Ordering::Relaxed)
}

/// The mode output directories are created with (before the umask).
pub fn dir_mode() -> u32 {
    DIR_MODE.load(Ordering::Relaxed)
}

/// Creates (or truncates) `path` for writing with the output file mode.
/// The error is the bare I/O error: callers name the path.
pub fn create_file(path: &Path) -> std::io::Result<File> {
    let mode = file_mode();
    let file = OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(mode)
        .open(path)?;
    // The mode applies only when the file is new: an older, wider file
    // (a previous run's 0644 track.csv) is narrowed.
    let permissions = file.metadata()?.permissions();
    let current = permissions.mode() & PERMISSION_BITS;
    if current & !mode != 0 {
        file.set_permissions(std::fs::Permissions::from_mode(current & mode))?;
    }
    Ok(file)
}

/// Writes `bytes` into `path` (created as [`create_file`]).
pub fn write(path: &Path, bytes: impl AsRef<[u8]>) -> std::io::Result<()> {
    create_file(path)?.write_all(bytes.as_ref())
}

/// Creates `dir` and its missing parents with the output directory mode
/// (existing ones are left as they are).
pub fn create_dir_all(dir: &Path) -> std::io::Result<()> {
    DirBuilder::new()
        .recursive(true)
        .mode(dir_mode())
        .create(dir)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn mode_of(path: &Path) -> u32 {
        std::fs::metadata(path).unwrap().permissions().mode() & 0o777
    }

    // One test: the modes are process-wide.
    #[test]
    fn files_and_directories_get_the_output_modes_and_old_files_are_narrowed() {
        let base = std::env::temp_dir().join(format!("pns-output-mode-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        std::fs::create_dir_all(&base).unwrap();
        // Whatever the umask of the test run, the new modes are at most the
        // configured ones, and the umask cannot add the bits they lack.
        let dir = base.join("a/b");
        create_dir_all(&dir).unwrap();
        assert_eq!(mode_of(&dir) & !DEFAULT_DIR_MODE, 0);
        let track = dir.join("track.csv");
        write(&track, "t_s\n").unwrap();
        assert_eq!(mode_of(&track) & !DEFAULT_FILE_MODE, 0);
        // A world-readable file of an older run is narrowed when written again.
        let old = base.join("old.csv");
        std::fs::write(&old, "x").unwrap();
        std::fs::set_permissions(&old, std::fs::Permissions::from_mode(0o666)).unwrap();
        write(&old, "y").unwrap();
        assert_eq!(mode_of(&old), 0o640);
        assert_eq!(std::fs::read_to_string(&old).unwrap(), "y");
        // Configured modes, owner only.
        set_modes(0o600, 0o700);
        let private = base.join("c");
        create_dir_all(&private).unwrap();
        assert_eq!(mode_of(&private) & !0o700, 0);
        write(&old, "z").unwrap();
        assert_eq!(mode_of(&old), 0o600);
        set_modes(DEFAULT_FILE_MODE, DEFAULT_DIR_MODE);
        std::fs::remove_dir_all(&base).unwrap();
    }
}
