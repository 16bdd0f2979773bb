//! What a PNS process checks before it trusts iceoryx2's files, and the
//! one-system-per-prefix claim.
//!
//! iceoryx2 0.10 keeps its files in two places: the root directory of its
//! configuration (node registry, service descriptions, event sockets) and
//! `/dev/shm` (data segments, 0600, and one node counter per domain,
//! `<domain><hash>_node.<version>.global_mgmt`, which it creates with mode
//! 0666 and never removes). A file another local user can write is a way
//! into every PNS process: an emptied node counter makes node creation wait
//! forever, a scribbled one makes it fail. So, before a node is created:
//!
//! - the root directory and its `nodes` and `services` folders, when they
//!   exist, must be directories owned by this user and writable by nobody
//!   else;
//! - the domain's node counter, when it exists, must be a regular file
//!   owned by this user, of the size iceoryx2 gives it; once the node
//!   exists, PNS takes the other users' access to it away (0600).
//!
//! Anything else is refused at once, naming the file, its owner and mode,
//! and what to do (`docs/deployment.md`, "What PNS trusts").
//!
//! Two systems under one service prefix would read each other's samples.
//! The supervisor therefore holds an exclusive lock on a file of the root
//! directory, taken before it creates anything and held for the run; the
//! kernel releases it when the process ends, however it ends, so a killed
//! system never blocks the next.

use crate::IpcError;
use std::fs::{File, Metadata, OpenOptions};
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// Where iceoryx2 0.10 keeps shared memory on Linux.
const SHM_DIR: &str = "/dev/shm";

/// Size of iceoryx2 0.10's node counter (a storage header and a `u32`).
const NODE_COUNTER_BYTES: u64 = 16;

/// Permission bits that let other users change a file or folder.
const WRITABLE_BY_OTHERS: u32 = 0o022;

fn untrusted(path: &Path, reason: String) -> IpcError {
    IpcError::Untrusted {
        path: path.to_path_buf(),
        reason,
    }
}

fn effective_uid() -> u32 {
    nix::unistd::geteuid().as_raw()
}

/// The owner and mode of `meta`, as a message says them.
fn owner_and_mode(meta: &Metadata) -> String {
    format!(
        "owner uid {}, mode {:04o}",
        meta.uid(),
        meta.permissions().mode() & 0o7777
    )
}

/// "belongs to another user (…)" when `meta` is not this process's.
fn foreign_owner(meta: &Metadata) -> Option<String> {
    let me = effective_uid();
    (meta.uid() != me).then(|| {
        format!(
            "belongs to another user ({}; this process runs as uid {me})",
            owner_and_mode(meta)
        )
    })
}

/// Checks iceoryx2's root directory and its two folders: each, when it
/// exists, a directory of this user that nobody else can write. A missing
/// root is created private (0700; iceoryx2 would let the group read it).
pub fn check_root(root: &Path) -> Result<(), IpcError> {
    if !root.exists() {
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o700)
            .create(root)
            .map_err(|e| untrusted(root, format!("cannot create it: {e}")))?;
    }
    for dir in [
        root.to_path_buf(),
        root.join("nodes"),
        root.join("services"),
    ] {
        let meta = match std::fs::metadata(&dir) {
            Ok(meta) => meta,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => return Err(untrusted(&dir, e.to_string())),
        };
        if !meta.is_dir() {
            return Err(untrusted(&dir, "is not a directory".to_owned()));
        }
        if let Some(foreign) = foreign_owner(&meta) {
            return Err(untrusted(
                &dir,
                format!(
                    "{foreign}: give PNS a root directory of its own ([ipc] iceoryx2_config, root-path)"
                ),
            ));
        }
        if meta.permissions().mode() & WRITABLE_BY_OTHERS != 0 {
            return Err(untrusted(
                &dir,
                format!(
                    "other users can write it ({}): chmod 0700 it",
                    owner_and_mode(&meta)
                ),
            ));
        }
    }
    Ok(())
}

/// The domain's node counters in `/dev/shm` (one per iceoryx2 version and
/// root directory that used the domain).
fn node_counters(file_prefix: &str, suffix: &str) -> Vec<PathBuf> {
    let is_counter = |name: &str| {
        name.strip_prefix(file_prefix)
            .and_then(|rest| rest.strip_suffix(suffix))
            .and_then(|rest| rest.split_once("_node."))
            .is_some_and(|(hash, version)| {
                hash.len() == 40
                    && hash.bytes().all(|b| b.is_ascii_hexdigit())
                    && version.bytes().all(|b| b.is_ascii_digit() || b == b'_')
            })
    };
    std::fs::read_dir(SHM_DIR)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_name().to_str().is_some_and(is_counter))
        .map(|e| e.path())
        .collect()
}

/// Checks the domain's node counters: regular files of this user, of the
/// size iceoryx2 gives them; then takes the other users' access to them
/// away ([`tighten_node_counter`]). Returns their paths.
pub fn check_node_counters(file_prefix: &str, suffix: &str) -> Result<Vec<PathBuf>, IpcError> {
    let counters = node_counters(file_prefix, suffix);
    let remove = format!(
        "remove it when no PNS system runs in the domain \"{file_prefix}\", or use another --domain"
    );
    for path in &counters {
        let meta = std::fs::symlink_metadata(path).map_err(|e| untrusted(path, e.to_string()))?;
        if !meta.file_type().is_file() {
            return Err(untrusted(path, format!("is not a regular file: {remove}")));
        }
        if let Some(foreign) = foreign_owner(&meta) {
            return Err(untrusted(
                path,
                format!("iceoryx2's node counter {foreign}: {remove}"),
            ));
        }
        if meta.len() != NODE_COUNTER_BYTES {
            return Err(untrusted(
                path,
                format!(
                    "iceoryx2's node counter has {} bytes, not {NODE_COUNTER_BYTES}: it was changed; {remove}",
                    meta.len()
                ),
            ));
        }
        tighten_node_counter(path);
    }
    Ok(counters)
}

/// Takes other users' access to a node counter away (iceoryx2 creates it
/// 0666). This does not revoke a handle another user opened before: it
/// narrows the window to the moment between iceoryx2 creating the file and
/// the first PNS process of the domain checking it. Only the owner can; a
/// failure is left to the next check.
pub fn tighten_node_counter(path: &Path) {
    if let Ok(meta) = std::fs::symlink_metadata(path)
        && meta.file_type().is_file()
        && meta.uid() == effective_uid()
        && meta.permissions().mode() & 0o077 != 0
    {
        let _ = std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600));
    }
}

/// The exclusive claim of a service prefix in a domain, held while the
/// value lives; its lock file is removed when it is dropped.
#[derive(Debug)]
pub struct PrefixClaim {
    file: File,
    path: PathBuf,
}

impl PrefixClaim {
    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for PrefixClaim {
    fn drop(&mut self) {
        // Removed while still locked: a claimant that opened it meanwhile
        // sees that the file it tried is no longer the one at the path.
        let _ = std::fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

/// The lock file of `service_prefix` in `file_prefix` under `root`; the
/// service prefix in hexadecimal, since it may hold any character.
pub fn claim_path(root: &Path, file_prefix: &str, service_prefix: &str) -> PathBuf {
    use std::fmt::Write as _;
    let mut name = format!("{file_prefix}pns-");
    for b in service_prefix.bytes() {
        let _ = write!(name, "{b:02x}");
    }
    name.push_str(".lock");
    root.join(name)
}

/// Whether `file` is still the file at `path` (not one removed since).
fn still_at(file: &File, path: &Path) -> bool {
    match (file.metadata(), std::fs::symlink_metadata(path)) {
        (Ok(open), Ok(now)) => open.dev() == now.dev() && open.ino() == now.ino(),
        _ => false,
    }
}

/// Claims `service_prefix` in the domain `file_prefix`: checks `root`
/// ([`check_root`]) and takes the lock without waiting. `Ok(None)`:
/// another live process holds it.
pub fn claim(
    root: &Path,
    file_prefix: &str,
    service_prefix: &str,
) -> Result<Option<PrefixClaim>, IpcError> {
    check_root(root)?;
    let path = claim_path(root, file_prefix, service_prefix);
    // A holder that ends removes the file: the lock that counts, taken or
    // refused, is the one on the file still at the path.
    for _ in 0..8 {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .custom_flags(nix::fcntl::OFlag::O_NOFOLLOW.bits())
            .open(&path)
            .map_err(|e| untrusted(&path, format!("cannot open the prefix lock: {e}")))?;
        match file.try_lock() {
            Ok(()) if still_at(&file, &path) => {
                let meta = file
                    .metadata()
                    .map_err(|e| untrusted(&path, e.to_string()))?;
                if let Some(foreign) = foreign_owner(&meta) {
                    return Err(untrusted(&path, format!("the prefix lock {foreign}")));
                }
                return Ok(Some(PrefixClaim { file, path }));
            }
            Err(std::fs::TryLockError::WouldBlock) if still_at(&file, &path) => return Ok(None),
            Ok(()) | Err(std::fs::TryLockError::WouldBlock) => {}
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(untrusted(&path, format!("cannot lock it: {e}")));
            }
        }
    }
    Err(untrusted(
        &path,
        "the prefix lock keeps being replaced while it is taken".to_owned(),
    ))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("pns-trust-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn a_prefix_is_claimed_once_and_free_again_when_dropped() {
        let root = scratch("claim");
        let first = claim(&root, "d_", "walk/").unwrap().unwrap();
        assert!(first.path().exists());
        assert!(claim(&root, "d_", "walk/").unwrap().is_none());
        // Another prefix or domain is another claim.
        let other = claim(&root, "d_", "walk2/").unwrap().unwrap();
        let elsewhere = claim(&root, "e_", "walk/").unwrap().unwrap();
        let path = first.path().to_path_buf();
        drop(first);
        assert!(!path.exists(), "the lock file is removed");
        assert!(claim(&root, "d_", "walk/").unwrap().is_some());
        drop((other, elsewhere));
        assert_eq!(std::fs::read_dir(&root).unwrap().count(), 0);
        assert_eq!(
            std::fs::metadata(&root).unwrap().permissions().mode() & 0o777,
            0o700
        );
        std::fs::remove_dir(&root).unwrap();
    }

    #[test]
    fn a_root_others_can_write_is_refused() {
        let root = scratch("open-root");
        std::fs::create_dir_all(root.join("nodes")).unwrap();
        std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o700)).unwrap();
        std::fs::set_permissions(root.join("nodes"), std::fs::Permissions::from_mode(0o777))
            .unwrap();
        let e = claim(&root, "d_", "p/").unwrap_err().to_string();
        assert!(
            e.contains("nodes") && e.contains("other users can write it"),
            "{e}"
        );
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn the_lock_name_keeps_prefixes_apart() {
        let root = Path::new("/r");
        assert_ne!(claim_path(root, "d_", "a/"), claim_path(root, "d_", "a_"));
        assert_eq!(
            claim_path(root, "d_", "a/"),
            Path::new("/r/d_pns-612f.lock")
        );
    }

    #[test]
    fn only_the_domains_node_counter_is_found() {
        let domain = format!("pnstrust{}x", std::process::id());
        let suffix = ".global_mgmt";
        let hash = "9204dd183d1c4d8e1ff592a30766ffa6765aa8b5";
        let counter = Path::new(SHM_DIR).join(format!("{domain}{hash}_node.0_10_0{suffix}"));
        let longer = Path::new(SHM_DIR).join(format!("{domain}9{hash}_node.0_10_0{suffix}"));
        // Removed however the test ends.
        struct Remove(Vec<PathBuf>);
        impl Drop for Remove {
            fn drop(&mut self) {
                for p in &self.0 {
                    let _ = std::fs::remove_file(p);
                }
            }
        }
        let _remove = Remove(vec![counter.clone(), longer.clone()]);
        std::fs::write(&longer, [0u8; 16]).unwrap();
        assert_eq!(
            check_node_counters(&domain, suffix).unwrap(),
            Vec::<PathBuf>::new()
        );
        std::fs::write(&counter, [0u8; 3]).unwrap();
        let e = check_node_counters(&domain, suffix)
            .unwrap_err()
            .to_string();
        assert!(e.contains("has 3 bytes, not 16"), "{e}");
        std::fs::write(&counter, [0u8; 16]).unwrap();
        std::fs::set_permissions(&counter, std::fs::Permissions::from_mode(0o666)).unwrap();
        // The check itself takes the others' access away.
        assert_eq!(
            check_node_counters(&domain, suffix).unwrap(),
            std::slice::from_ref(&counter)
        );
        assert_eq!(
            std::fs::metadata(&counter).unwrap().permissions().mode() & 0o777,
            0o600
        );
    }
}
