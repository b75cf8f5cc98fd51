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
//! every seam would open into a crack when displaced. The writers split
//! them again, one vertex per distinct (position, UV, normal).
//!
//! Every output goes to a temporary file beside the target and is renamed
//! over it only once complete, so a failed run never leaves a partial file.

pub mod gltf;
pub mod obj;
pub mod ply;

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use glam::Vec3;
use rustc_hash::FxHashMap;

use crate::error::{Error, Result};
use crate::mesh::{Corner, Mesh};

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

/// One vertex per distinct corner (position, UV, normal), for formats that
/// store attributes per vertex: the corners of each vertex in first-seen
/// order, and each triangle's three vertex indices.
///
/// A position has few corners (one per UV seam side and crease side), so
/// each position keeps a chain of its vertices, searched linearly: two flat
/// arrays instead of a hash map of every corner, which took most of the
/// PLY and GLB writers' time and memory.
pub fn split_vertices(mesh: &Mesh) -> (Vec<Corner>, Vec<[u32; 3]>) {
    const NONE: u32 = u32::MAX;
    let mut first = vec![NONE; mesh.positions.len()];
    let mut next: Vec<u32> = Vec::new();
    let mut vertices: Vec<Corner> = Vec::new();
    let mut find = |c: Corner| {
        let mut v = first[c.position as usize];
        let mut last = NONE;
        while v != NONE {
            if vertices[v as usize] == c {
                return v;
            }
            (last, v) = (v, next[v as usize]);
        }
        let id = vertices.len() as u32;
        vertices.push(c);
        next.push(NONE);
        match last {
            NONE => first[c.position as usize] = id,
            _ => next[last as usize] = id,
        }
        id
    };
    let triangles = mesh.triangles.iter().map(|tri| tri.map(&mut find)).collect();
    (vertices, triangles)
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
