//! Readers and writers of mesh files, and the safe way to write any output.
//!
//! Every output goes to a temporary file beside the target and is renamed
//! over it only once complete, so a failed run never leaves a partial file.

pub mod obj;

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::error::{Error, Result};

/// Temporary files being written right now, so that an interrupted
/// program can remove them ([`remove_temporary_files`]).
static IN_PROGRESS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// Removes the temporary files of writes in progress (for a Ctrl-C
/// handler: targets are only ever replaced by complete files, so after this
/// nothing partial is left).
pub fn remove_temporary_files() {
    let files = IN_PROGRESS.lock().map(|f| f.clone()).unwrap_or_default();
    for f in files {
        let _ = std::fs::remove_file(f);
    }
}

/// Writes `path` through `body`, atomically: on any error the target is left
/// untouched and the temporary file is removed.
pub fn write_atomically(path: &Path, body: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>) -> Result<()> {
    // Renaming over a device or a folder would replace it: refuse.
    if path.exists() && !path.metadata().map(|m| m.is_file()).unwrap_or(false) {
        let e = std::io::Error::other("exists and is not a regular file");
        return Err(Error::io(path, e));
    }
    let tmp = temporary_name(path);
    if let Ok(mut files) = IN_PROGRESS.lock() {
        files.push(tmp.clone());
    }
    let result = File::create(&tmp).and_then(|file| {
        let mut writer = BufWriter::with_capacity(1 << 20, file);
        body(&mut writer)?;
        writer.flush()?;
        writer.into_inner().map_err(|e| e.into_error())?.sync_all()
    });
    let result = result.and_then(|()| std::fs::rename(&tmp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    if let Ok(mut files) = IN_PROGRESS.lock() {
        files.retain(|f| f != &tmp);
    }
    result.map_err(|e| Error::io(path, e))
}

/// `dir/.name.relief-tmp.PID`: hidden, in the same folder so that the rename
/// stays on one file system.
fn temporary_name(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.relief-tmp.{}", std::process::id()))
}

/// The lower-cased extension of `path`, or "".
pub fn extension(path: &Path) -> String {
    path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default()
}
