//! Readers and writers of mesh files, and the safe way to write any output.
//!
//! Input: a path; the format is told by its extension (`.obj`, `.ply`,
//! `.gltf`, `.glb`). Output: a [`Document`] — the mesh to displace plus what
//! a writer needs to keep (material names, an OBJ's material libraries, a
//! glTF's materials and images, triangles that cannot be displaced).
//!
//! Formats that store attributes per vertex (PLY, glTF) split vertices at
//! UV seams and creases; the readers weld vertices at bit-identical
//! positions back into one position with per-corner UVs and normals, or
//! every seam would open into a crack when displaced. The mesh's vertices
//! are its distinct (position, UV, normal) corners ([`crate::Mesh`]), which
//! the writers write as they are.
//!
//! Every output goes to a temporary file beside the target and is renamed
//! over it only once complete, so a failed run never leaves a partial file.

pub mod gltf;
pub mod obj;
pub mod ply;

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use glam::Vec3;
use rayon::prelude::*;
use rustc_hash::FxHashMap;

use crate::error::{Error, Result};
use crate::mesh::Mesh;

/// A mesh file's contents.
#[derive(Clone, Debug, Default)]
pub struct Document {
    /// The triangles to displace.
    pub mesh: Mesh,
    /// Material names; `mesh.material` (and `unchanged.material`) index them.
    pub materials: Vec<String>,
    /// OBJ material libraries (`mtllib`), named again in an OBJ output.
    pub material_libraries: Vec<String>,
    /// Triangles that cannot be displaced (a glTF primitive without the UV
    /// set), written out as they came.
    pub unchanged: Mesh,
    /// A glTF input's materials, textures and images, for a glTF output.
    pub gltf: Option<gltf::Materials>,
    /// What the reader skipped or changed, for the user.
    pub notes: Vec<String>,
}

impl Document {
    /// A document holding only `mesh`.
    pub fn from_mesh(mesh: Mesh) -> Document {
        Document { mesh, ..Document::default() }
    }

    /// The same document around another mesh (the displaced one).
    pub fn with_mesh(&self, mesh: Mesh) -> Document {
        Document {
            mesh,
            materials: self.materials.clone(),
            material_libraries: self.material_libraries.clone(),
            unchanged: self.unchanged.clone(),
            gltf: self.gltf.clone(),
            notes: self.notes.clone(),
        }
    }

    /// The displaced and the unchanged triangles as one mesh.
    pub fn combined(&self) -> std::borrow::Cow<'_, Mesh> {
        if self.unchanged.triangles.is_empty() {
            return std::borrow::Cow::Borrowed(&self.mesh);
        }
        let mut all = self.mesh.clone();
        all.append(&self.unchanged);
        std::borrow::Cow::Owned(all)
    }
}

/// The mesh formats, by extension.
const FORMATS: &str = ".obj, .ply, .gltf, .glb";

/// Reads a mesh file, its format told by the extension.
pub fn read(path: &Path, options: &ReadOptions) -> Result<Document> {
    match extension(path).as_str() {
        "obj" => obj::read_document(path),
        "ply" => ply::read(path),
        "gltf" | "glb" => gltf::read(path, options.uv_set),
        other => Err(unsupported(path, other, "reads")),
    }
}

/// Writes a mesh file (atomically), its format told by the extension.
pub fn write(path: &Path, document: &Document, options: &WriteOptions) -> Result<()> {
    match extension(path).as_str() {
        "obj" => obj::write_document(path, document),
        "ply" => ply::write(path, &document.combined(), options.ascii),
        "gltf" | "glb" => gltf::write(path, document),
        other => Err(unsupported(path, other, "writes")),
    }
}

/// Fails unless Relief can write `path`'s format (to check before any work).
pub fn check_writable(path: &Path) -> Result<()> {
    match extension(path).as_str() {
        "obj" | "ply" | "gltf" | "glb" => Ok(()),
        other => Err(unsupported(path, other, "writes")),
    }
}

fn unsupported(path: &Path, extension: &str, verb: &str) -> Error {
    Error::mesh(path.display().to_string(), format!("unsupported mesh format '.{extension}' (Relief {verb} {FORMATS})"))
}

/// Reader settings.
#[derive(Clone, Copy, Debug, Default)]
pub struct ReadOptions {
    /// glTF: which `TEXCOORD_n` holds the UVs the map is placed by.
    pub uv_set: u32,
}

/// Writer settings.
#[derive(Clone, Copy, Debug, Default)]
pub struct WriteOptions {
    /// PLY: ASCII rather than binary little-endian.
    pub ascii: bool,
}

/// Welds bit-identical positions (0.0 and -0.0 alike): returns the distinct
/// positions in first-seen order and, for each input position, its index
/// among them.
pub fn weld(positions: &[Vec3]) -> (Vec<Vec3>, Vec<u32>) {
    let key = |p: Vec3| p.to_array().map(|x| if x == 0.0 { 0 } else { x.to_bits() });
    let mut first: FxHashMap<[u32; 3], u32> = FxHashMap::default();
    let mut unique = Vec::new();
    let remap = positions
        .iter()
        .map(|&p| {
            *first.entry(key(p)).or_insert_with(|| {
                unique.push(p);
                unique.len() as u32 - 1
            })
        })
        .collect();
    (unique, remap)
}

/// `words` as little-endian `u32`s at the start of `out`, 4 bytes each: how
/// the binary writers store indices, and floats by their bits. Of a size
/// known when compiled, the copies are plain stores, where a loop over a
/// slice called `memcpy` for every 4 bytes (3% of the CPU samples of a
/// uniform level-6 job writing PLY).
#[inline]
pub(crate) fn put_words<const N: usize>(out: &mut [u8], words: [u32; N]) {
    for (i, w) in words.iter().enumerate() {
        out[4 * i..4 * i + 4].copy_from_slice(&w.to_le_bytes());
    }
}

/// The output file's buffer, in bytes.
const WRITE_BUFFER: usize = 1 << 20;

/// What [`write_records`] formats: items taken by index, from a slice or
/// from a mesh's vertices (some of which are made by rule, not listed).
pub(crate) trait Items: Sync {
    type Item;
    fn count(&self) -> usize;
    fn item(&self, i: usize) -> Self::Item;
    /// Items `range`, in order, to `f`: in a run, not looked up one by one.
    fn each(&self, range: std::ops::Range<usize>, f: impl FnMut(Self::Item));
}

impl<T: Copy + Sync> Items for [T] {
    type Item = T;
    fn count(&self) -> usize {
        self.len()
    }
    fn item(&self, i: usize) -> T {
        self[i]
    }
    fn each(&self, range: std::ops::Range<usize>, f: impl FnMut(T)) {
        self[range].iter().copied().for_each(f);
    }
}

impl Items for crate::mesh::VertexList {
    type Item = crate::mesh::Corner;
    fn count(&self) -> usize {
        self.len()
    }
    fn item(&self, i: usize) -> crate::mesh::Corner {
        self.get(i as u32)
    }
    fn each(&self, range: std::ops::Range<usize>, f: impl FnMut(crate::mesh::Corner)) {
        crate::mesh::VertexList::each(self, range, f);
    }
}

/// Items written as records of `size` bytes, `put(item, record)` filling
/// every byte of each: blocks of records are formatted in parallel, and
/// each is written while the next is formatted (serial, formatting and
/// writing took 27-39 ms of the PLY writer's ~110 ms on the Blender peer
/// job).
pub(crate) fn write_records<I: Items + ?Sized>(
    w: &mut (impl Write + Send),
    items: &I,
    size: usize,
    put: impl Fn(I::Item, &mut [u8]) + Sync,
) -> std::io::Result<()> {
    // Records per block: 2 MiB of them, at least the output's buffer
    // ([`WRITE_BUFFER`]), which a block then bypasses. Blocks of 2^16
    // records, 0.8 MiB of PLY faces and of every glTF view, were copied
    // into it first (callgrind, Suzanne uniform level 6 to PLY: 51 M of
    // `memcpy`'s 58 M instructions).
    let block = (2 * WRITE_BUFFER / size.max(1)).max(1);
    // Records per parallel task.
    const TASK: usize = 1 << 12;
    let mut buffers: [Vec<u8>; 2] = Default::default();
    let count = items.count();
    let blocks = (0..count).step_by(block).map(|first| Some(first..(first + block).min(count)));
    for block in blocks.chain([None]) {
        let [next, ready] = &mut buffers;
        let (written, ()) = rayon::join(
            || w.write_all(ready),
            || {
                // `put` writes every byte of its record: the buffer's last
                // contents are kept rather than cleared (a memset of 2 MiB
                // a block).
                match block {
                    None => next.clear(),
                    Some(block) => {
                        next.resize(block.len() * size, 0);
                        next.par_chunks_mut(TASK * size).enumerate().for_each(|(task, out)| {
                            let first = block.start + task * TASK;
                            let mut records = out.chunks_exact_mut(size);
                            let n = records.len();
                            items.each(first..first + n, |item| put(item, records.next().expect("a record each")));
                        });
                    }
                }
            },
        );
        written?;
        buffers.swap(0, 1);
    }
    Ok(())
}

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

/// Whether [`write_atomically`] waits for the bytes to reach the disk
/// (`fsync`) before the rename puts them in place ([`set_sync`]).
static SYNC: AtomicBool = AtomicBool::new(false);

/// Makes every later write durable against a power cut (`relief --sync`):
/// the rename then follows an `fsync`, which waits for the disk (45-80 ms
/// for the Blender peer job's 41 MB here, a sixth of its whole process).
/// Off by default, as in the DCC tools Relief stands beside: without it a
/// target is still only ever replaced by a complete file when the process
/// fails or is stopped, since the rename comes after the last byte is
/// written; on ext4, by default, replacing a file by a rename also flushes
/// the new file's data before the rename is committed.
pub fn set_sync(on: bool) {
    SYNC.store(on, Ordering::Relaxed);
}

/// Writes `path` through `body`, atomically: on any error the target is left
/// untouched and the temporary file is removed.
pub fn write_atomically(path: &Path, body: impl FnOnce(&mut BufWriter<Output>) -> std::io::Result<()>) -> Result<()> {
    write_atomically_sized(path, None, body)
}

/// [`write_atomically`] for an output of `size` bytes, known beforehand
/// (binary PLY, GLB and glTF buffers): the file system reserves its blocks
/// in one call (Linux's `fallocate`) instead of page by page as the bytes
/// arrive. On the Blender peer job's 41 MB of PLY here the write stage went
/// 31 -> 24 ms (medians of 11 interleaved runs), most of it in the rename
/// (18-36 -> 3-20 ms), which then has no blocks left to allocate. Only a hint: where
/// it fails (another file system, a full disk) the writes go on as usual
/// and report any error themselves, and a body that writes another length
/// leaves the file at the length it wrote.
pub fn write_atomically_sized(
    path: &Path,
    size: Option<u64>,
    body: impl FnOnce(&mut BufWriter<Output>) -> std::io::Result<()>,
) -> Result<()> {
    // Renaming over a device or a folder would replace it: refuse.
    if path.exists() && !path.metadata().map(|m| m.is_file()).unwrap_or(false) {
        let e = std::io::Error::other("exists and is not a regular file");
        return Err(Error::io(path, e));
    }
    let tmp = temporary_name(path);
    if let Ok(mut files) = IN_PROGRESS.lock() {
        files.push(tmp.clone());
    }
    let sync = SYNC.load(Ordering::Relaxed);
    let result = File::create(&tmp).and_then(|file| {
        let reserved = size.is_some_and(|n| reserve(&file, n));
        let mut writer = BufWriter::with_capacity(WRITE_BUFFER, Output { file, sync, written: 0, writeback_from: 0 });
        body(&mut writer)?;
        writer.flush()?;
        let output = writer.into_inner().map_err(|e| e.into_error())?;
        if reserved && size != Some(output.written) {
            output.file.set_len(output.written)?;
        }
        if sync {
            output.file.sync_all()?;
        }
        close(output.file)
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

/// Reserves `size` bytes of blocks for the empty `file` (which then has
/// that length); false where that did not happen.
fn reserve(file: &File, size: u64) -> bool {
    #[cfg(target_os = "linux")]
    {
        use std::os::fd::AsRawFd;
        let Ok(length) = libc::off_t::try_from(size) else {
            return false;
        };
        // SAFETY: the descriptor is this open file's, and fallocate reads
        // no memory of ours.
        length > 0 && unsafe { libc::fallocate(file.as_raw_fd(), 0, 0, length) } == 0
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = (file, size);
        false
    }
}

/// Closes `file`, reporting what the close reports: without an `fsync`,
/// some file systems (NFS, quotas) tell of a failed write only there, and
/// dropping a `File` ignores it.
fn close(file: File) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use std::os::fd::IntoRawFd;
        // SAFETY: the descriptor was just taken out of `file`, so it is
        // open and nothing else closes it.
        if unsafe { libc::close(file.into_raw_fd()) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    #[cfg(not(unix))]
    drop(file);
    Ok(())
}

/// The temporary file being written, which, when the write ends in an
/// `fsync` ([`set_sync`]), starts writing its pages to the disk every
/// [`WRITEBACK`] bytes (Linux's `sync_file_range`, which does
/// not wait), so that the `fsync` before the rename waits for the last few
/// megabytes only: on the Blender peer job (41 MB of PLY) the `fsync` went
/// from 16-20 ms to 2.5-4 ms, the writing itself no slower.
pub struct Output {
    file: File,
    /// Whether the write ends in an `fsync` (the early writeback is for it).
    sync: bool,
    written: u64,
    /// Where the bytes whose writeback has not been started begin.
    writeback_from: u64,
}

/// Bytes written between two starts of writeback.
const WRITEBACK: u64 = 8 << 20;

impl Write for Output {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.written += n as u64;
        if self.sync && self.written - self.writeback_from >= WRITEBACK {
            self.start_writeback();
            self.writeback_from = self.written;
        }
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

impl Output {
    /// Starts writing the bytes since the last start to the disk. Only a
    /// hint: the `fsync` at the end is what makes them durable, so a
    /// failure here changes nothing.
    fn start_writeback(&self) {
        #[cfg(target_os = "linux")]
        {
            use std::os::fd::AsRawFd;
            let offset = self.writeback_from as libc::off64_t;
            let length = (self.written - self.writeback_from) as libc::off64_t;
            // SAFETY: the descriptor is this open file's, and
            // sync_file_range reads no memory of ours.
            unsafe {
                libc::sync_file_range(self.file.as_raw_fd(), offset, length, libc::SYNC_FILE_RANGE_WRITE);
            }
        }
    }
}

/// Encodes `image` as `format` and writes it atomically (derivative maps,
/// pictures).
pub fn write_image(path: &Path, image: &image::DynamicImage, format: image::ImageFormat) -> Result<()> {
    let mut bytes = std::io::Cursor::new(Vec::new());
    image
        .write_to(&mut bytes, format)
        .map_err(|e| Error::Image { path: path.to_path_buf(), message: format!("cannot encode the image: {e}") })?;
    write_atomically(path, |w| w.write_all(bytes.get_ref()))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vertex_runs_are_the_vertices_listed_or_made() {
        use crate::mesh::{Corner, VertexList};
        let listed = (0..5).map(|p| Corner::new(p, p, 0)).collect();
        let vertices = VertexList { listed, made: 6, next: Corner::new(5, 9, 1) };
        let all: Vec<Corner> = vertices.iter().collect();
        for (a, b) in [(0, 11), (0, 3), (2, 5), (3, 8), (5, 5), (5, 9), (7, 11), (11, 11)] {
            let mut run = Vec::new();
            vertices.each(a..b, |c| run.push(c));
            assert_eq!(run, all[a..b], "{a}..{b}");
        }
        // Records of every vertex, across blocks and tasks, in order.
        let mut out = Vec::new();
        write_records(&mut out, &vertices, 4, |c, r| r.copy_from_slice(&c.uv.to_le_bytes())).unwrap();
        let uvs: Vec<u32> = out.chunks_exact(4).map(|r| u32::from_le_bytes(r.try_into().unwrap())).collect();
        assert_eq!(uvs, all.iter().map(|c| c.uv).collect::<Vec<_>>());
    }

    #[test]
    fn a_sized_write_holds_what_was_written_whatever_the_size_said() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.bin");
        let bytes: Vec<u8> = (0..10_000u32).map(|i| (i % 251) as u8).collect();
        // Too large a size must not leave reserved zeros at the end, too
        // small a one must not cut the file short.
        for size in [None, Some(10_000), Some(1 << 20), Some(16), Some(0)] {
            write_atomically_sized(&path, size, |w| w.write_all(&bytes)).unwrap();
            assert_eq!(std::fs::read(&path).unwrap(), bytes, "size {size:?}");
        }
        // Nothing is left beside the target.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
