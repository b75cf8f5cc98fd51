//! PLY (Stanford polygon files), ASCII and binary: reading and writing,
//! through `serde-ply`.
//!
//! Reads the `vertex` element's `x y z`, normals `nx ny nz`, UVs under any
//! of the usual names (`s t`, `u v`, `texture_u texture_v`, `texture_s
//! texture_t`), and the `face` element's `vertex_indices` (or
//! `vertex_index`) lists, fan-triangulated, with per-face UV lists
//! (`texcoord`, MeshLab's wedge UVs) when present. Other elements and
//! properties are skipped. Vertices are welded at equal positions (see the
//! module doc of [`crate::io`]).
//!
//! Writes `x y z nx ny nz s t` per vertex (Blender's names) and
//! `vertex_indices` per triangle, binary little-endian unless ASCII is
//! asked for. PLY has no materials: they are dropped.

use std::io::BufReader;
use std::path::Path;

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize, Serializer};

use super::{put_words, weld, write_records, Document, Items};
use crate::error::{Error, Result};
use crate::mesh::{Corner, Mesh, VertexList, NONE};

#[derive(Deserialize)]
struct InVertex {
    x: f32,
    y: f32,
    z: f32,
    #[serde(default)]
    nx: Option<f32>,
    #[serde(default)]
    ny: Option<f32>,
    #[serde(default)]
    nz: Option<f32>,
    #[serde(default, alias = "s", alias = "texture_u", alias = "texture_s")]
    u: Option<f32>,
    #[serde(default, alias = "t", alias = "texture_v", alias = "texture_t")]
    v: Option<f32>,
}

#[derive(Deserialize)]
struct InFace {
    #[serde(alias = "vertex_index")]
    vertex_indices: Vec<i64>,
    #[serde(default)]
    texcoord: Option<Vec<f32>>,
}

/// Reads a PLY file.
pub fn read(path: &Path) -> Result<Document> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    read_from(BufReader::with_capacity(1 << 20, file), &path.display().to_string())
}

/// Reads PLY bytes held in memory; `name` names them in errors.
pub fn from_bytes(bytes: &[u8], name: &str) -> Result<Document> {
    read_from(std::io::Cursor::new(bytes), name)
}

fn read_from(input: impl std::io::BufRead, name: &str) -> Result<Document> {
    let fail = |message: String| Error::mesh(name, message);
    let mut reader =
        serde_ply::PlyReader::from_reader(input).map_err(|e| fail(format!("not a readable PLY header: {e}")))?;
    let (mut vertices, mut faces) = (None, None);
    while let Some(element) = reader.current_element() {
        let name = element.name.clone();
        let failed = |e: serde_ply::DeserializeError| fail(format!("element '{name}': {e}"));
        match name.as_str() {
            "vertex" if vertices.is_none() => vertices = Some(reader.next_element::<Vec<InVertex>>().map_err(failed)?),
            "face" if faces.is_none() => faces = Some(reader.next_element::<Vec<InFace>>().map_err(failed)?),
            _ => drop(reader.next_element::<Vec<serde::de::IgnoredAny>>().map_err(failed)?),
        }
    }
    let vertices = vertices.ok_or_else(|| fail("the file has no 'vertex' element".into()))?;
    let faces = faces.filter(|f| !f.is_empty()).ok_or_else(|| fail("the file has no faces".into()))?;
    let mesh = build(&vertices, &faces).map_err(fail)?;
    Ok(Document::from_mesh(mesh))
}

/// The mesh of PLY vertices and faces: positions welded, UVs and normals
/// per corner.
fn build(vertices: &[InVertex], faces: &[InFace]) -> Result<Mesh, String> {
    let raw: Vec<Vec3> = vertices.iter().map(|v| Vec3::new(v.x, v.y, v.z)).collect();
    let (positions, remap) = weld(&raw);
    let vertex_uvs = vertices.iter().all(|v| v.u.is_some() && v.v.is_some());
    let normals: Vec<Vec3> = match vertices.iter().all(|v| v.nx.is_some() && v.ny.is_some() && v.nz.is_some()) {
        true => vertices.iter().map(|v| Vec3::new(v.nx.unwrap(), v.ny.unwrap(), v.nz.unwrap())).collect(),
        false => Vec::new(),
    };
    let mut uvs: Vec<Vec2> = match vertex_uvs {
        true => vertices.iter().map(|v| Vec2::new(v.u.unwrap(), v.v.unwrap())).collect(),
        false => Vec::new(),
    };
    let mut triangles = Vec::with_capacity(faces.len());
    for (f, face) in faces.iter().enumerate() {
        let n = face.vertex_indices.len();
        if n < 3 {
            return Err(format!("face {f} has {n} corners (a face needs at least 3)"));
        }
        let mut corners = Vec::with_capacity(n);
        for (k, &i) in face.vertex_indices.iter().enumerate() {
            if i < 0 || i as usize >= raw.len() {
                return Err(format!("face {f}: vertex index {i} is out of range (there are {})", raw.len()));
            }
            let uv = match (&face.texcoord, vertex_uvs) {
                (Some(t), _) if t.len() == 2 * n => {
                    uvs.push(Vec2::new(t[2 * k], t[2 * k + 1]));
                    uvs.len() as u32 - 1
                }
                (Some(t), _) => return Err(format!("face {f}: {} texcoord values for {n} corners", t.len())),
                (None, true) => i as u32,
                (None, false) => NONE,
            };
            let normal = if normals.is_empty() { NONE } else { i as u32 };
            corners.push(Corner::new(remap[i as usize], uv, normal));
        }
        triangles.extend((1..n - 1).map(|k| [corners[0], corners[k], corners[k + 1]]));
    }
    Ok(Mesh::from_corners(positions, uvs, normals, &triangles))
}

/// One output vertex.
#[derive(Serialize)]
struct OutVertex {
    x: f32,
    y: f32,
    z: f32,
    nx: f32,
    ny: f32,
    nz: f32,
    s: f32,
    t: f32,
}

/// A triangle's index list, serialised as a PLY list (serde-ply has no
/// fixed-size arrays).
struct Indices([u32; 3]);

impl Serialize for Indices {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_seq(self.0.iter())
    }
}

#[derive(Serialize)]
struct OutFace {
    vertex_indices: Indices,
}

/// Elements serialised straight from the mesh, without a copy.
struct Lazy<'a, I: Items + ?Sized, F: Fn(I::Item) -> R, R>(&'a I, F);

impl<I: Items + ?Sized, F: Fn(I::Item) -> R, R: Serialize> Serialize for Lazy<'_, I, F, R> {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_seq((0..self.0.count()).map(|i| (self.1)(self.0.item(i))))
    }
}

/// Writes `mesh` as PLY (atomically): its vertices and triangles.
pub fn write(path: &Path, mesh: &Mesh, ascii: bool) -> Result<()> {
    let size = (!ascii).then(|| binary_size(mesh));
    super::write_atomically_sized(path, size, |w| write_to(w, mesh, ascii))
}

/// Writes `mesh` as PLY to `w`.
pub fn write_to(w: &mut (impl std::io::Write + Send), mesh: &Mesh, ascii: bool) -> std::io::Result<()> {
    let vertex = |c: &Corner| out_vertex(mesh, c);
    match ascii {
        true => serialise(w, &mesh.vertices, &mesh.triangles, vertex, true),
        false => write_binary(w, mesh, vertex),
    }
}

/// A vertex's properties as written (absent UVs and normals as zeros).
fn out_vertex(mesh: &Mesh, c: &Corner) -> OutVertex {
    let p = mesh.positions[c.position as usize];
    let n = mesh.normals.get(c.normal as usize).copied().unwrap_or(Vec3::ZERO);
    let t = mesh.uvs.get(c.uv as usize).copied().unwrap_or(Vec2::ZERO);
    OutVertex { x: p.x, y: p.y, z: p.z, nx: n.x, ny: n.y, nz: n.z, s: t.x, t: t.y }
}

/// The elements through `serde_ply`.
fn serialise(
    w: &mut impl std::io::Write,
    vertices: &VertexList,
    triangles: &[[u32; 3]],
    vertex: impl Fn(&Corner) -> OutVertex,
    ascii: bool,
) -> std::io::Result<()> {
    #[derive(Serialize)]
    struct File<V: Serialize, F: Serialize> {
        vertex: V,
        face: F,
    }
    let file = File {
        vertex: Lazy(vertices, |c: Corner| vertex(&c)),
        face: Lazy(triangles, |t: [u32; 3]| OutFace { vertex_indices: Indices(t) }),
    };
    serde_ply::to_writer(&file, serde_options(ascii), w).map_err(std::io::Error::other)
}

/// The serialiser's settings: ASCII or binary little-endian, with the
/// writer's comment.
fn serde_options(ascii: bool) -> serde_ply::SerializeOptions {
    let options = match ascii {
        true => serde_ply::SerializeOptions::ascii(),
        false => serde_ply::SerializeOptions::binary_le(),
    };
    options.with_comments(vec![format!("written by relief {}", env!("CARGO_PKG_VERSION"))])
}

/// A binary vertex record: eight floats.
const VERTEX_BYTES: usize = 32;

/// A binary face record: a count byte and three `u32`.
const FACE_BYTES: usize = 13;

/// The binary file's header, which gives its element counts.
fn binary_header(mesh: &Mesh) -> String {
    let properties: String =
        ["x", "y", "z", "nx", "ny", "nz", "s", "t"].map(|p| format!("property float {p}\n")).concat();
    format!(
        "ply\nformat binary_little_endian 1.0\ncomment written by relief {}\nelement vertex {}\n{properties}\
         element face {}\nproperty list uint8 uint32 vertex_indices\nend_header\n",
        env!("CARGO_PKG_VERSION"),
        mesh.vertices.len(),
        mesh.triangles.len()
    )
}

/// The length of the binary file [`write_binary`] writes.
fn binary_size(mesh: &Mesh) -> u64 {
    let records = mesh.vertices.len() * VERTEX_BYTES + mesh.triangles.len() * FACE_BYTES;
    (binary_header(mesh).len() + records) as u64
}

/// Binary PLY by hand, byte for byte what `serde_ply` writes for the same
/// elements (a test compares them): its per-field serialisation ran at
/// ~215 MB/s, below the disk, while the layout is fixed — eight floats per
/// vertex, a count byte and three `u32` per face — so plain little-endian
/// records, formatted in parallel, do it several times faster.
fn write_binary(
    w: &mut (impl std::io::Write + Send),
    mesh: &Mesh,
    vertex: impl Fn(&Corner) -> OutVertex + Sync,
) -> std::io::Result<()> {
    w.write_all(binary_header(mesh).as_bytes())?;
    write_records(w, &mesh.vertices, VERTEX_BYTES, |c, out| {
        let v = vertex(&c);
        put_words(out, [v.x, v.y, v.z, v.nx, v.ny, v.nz, v.s, v.t].map(f32::to_bits));
    })?;
    write_records(w, &mesh.triangles[..], FACE_BYTES, |t, out| {
        out[0] = 3;
        put_words(&mut out[1..], t);
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Document> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.ply");
        std::fs::write(&path, text).unwrap();
        read(&path)
    }

    const HEADER: &str = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
        property float z\nproperty float s\nproperty float t\nelement face 1\n\
        property list uchar int vertex_indices\nend_header\n";

    #[test]
    fn the_binary_writer_matches_the_serialiser_byte_for_byte() {
        let doc = parse(&format!("{HEADER}0 0 0 0 0\n1 0 0 1 0\n1 1 0 1 1\n0 1 0 0.5 1\n4 0 1 2 3\n")).unwrap();
        let mut mesh = doc.mesh;
        mesh.normals = vec![Vec3::new(0.0, 0.6, 0.8)];
        mesh.vertices.listed_mut().iter_mut().for_each(|c| c.normal = 0);
        let mut ours = Vec::new();
        write_to(&mut ours, &mesh, false).unwrap();
        let mut theirs = Vec::new();
        serialise(&mut theirs, &mesh.vertices, &mesh.triangles, |c| out_vertex(&mesh, c), false).unwrap();
        assert_eq!(ours, theirs);
        assert_eq!(from_bytes(&ours, "t.ply").unwrap().mesh.triangles.len(), 2);
        // The length reserved before writing is the length written.
        assert_eq!(binary_size(&mesh), ours.len() as u64);
    }

    #[test]
    fn reads_a_quad_with_st_uvs_and_welds_nothing_distinct() {
        let doc = parse(&format!("{HEADER}0 0 0 0 0\n1 0 0 1 0\n1 1 0 1 1\n0 1 0 0 1\n4 0 1 2 3\n")).unwrap();
        assert_eq!(doc.mesh.triangles.len(), 2);
        assert_eq!(doc.mesh.positions.len(), 4);
        assert_eq!(doc.mesh.uvs[2], Vec2::ONE);
        assert!(doc.mesh.normals.is_empty());
    }

    #[test]
    fn welds_seam_vertices_into_one_position_with_two_uvs() {
        let doc = parse(&format!("{HEADER}0 0 0 0 0\n1 0 0 1 0\n0 1 0 0 1\n1 0 0 0.5 0.5\n4 0 1 2 3\n")).unwrap();
        assert_eq!(doc.mesh.positions.len(), 3);
        let [a, _, c] = doc.mesh.corners(1);
        assert_eq!((a.position, c.position), (0, 1));
        assert_ne!(a.uv, c.uv);
    }

    #[test]
    fn bad_indices_and_short_faces_are_named() {
        let e = parse(&format!("{HEADER}0 0 0 0 0\n1 0 0 1 0\n1 1 0 1 1\n0 1 0 0 1\n3 0 1 9\n")).unwrap_err();
        assert!(e.to_string().contains("face 0: vertex index 9 is out of range"), "{e}");
        let e = parse(&format!("{HEADER}0 0 0 0 0\n1 0 0 1 0\n1 1 0 1 1\n0 1 0 0 1\n2 0 1\n")).unwrap_err();
        assert!(e.to_string().contains("face 0 has 2 corners"), "{e}");
        let e = parse(&format!("{HEADER}0 0 0 0 0\n1 0 zero 1 0\n")).unwrap_err();
        assert!(e.to_string().contains("element 'vertex'"), "{e}");
        assert!(parse("ply\nformat ascii 1.0\nend_head").is_err());
    }
}
