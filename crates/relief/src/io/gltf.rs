//! glTF 2.0 (`.gltf` with its buffers, and `.glb`): reading through `gltf`,
//! writing through `gltf-json`.
//!
//! Reading: every triangle primitive (triangles, strips, fans) of every mesh
//! in the default scene (or, without one, every scene), with `TEXCOORD_n`
//! (`uv_set`), `NORMAL` and its material. Node transforms are applied, so
//! positions are in world space, where `--strength` is meant (normals by the
//! inverse transpose, winding flipped under a mirroring transform).
//! Vertices are welded at equal world positions across primitives, so
//! neither UV seams nor material borders crack. glTF's UV origin is the top
//! left, Relief's the bottom left: `v` becomes `1 - v` (and back on
//! output). Primitives without the UV set are kept unchanged
//! ([`Document::unchanged`]); points and lines are dropped, with a note.
//!
//! Writing: one node (identity transform, as positions are in world space)
//! with one mesh, one primitive per material; `POSITION` (with min/max),
//! `NORMAL`, `TEXCOORD_0` and `u32` indices in one buffer (the `.glb`'s
//! binary chunk, or `NAME.bin` beside a `.gltf`). A glTF input's materials,
//! textures and samplers are copied, and its images are embedded in the
//! buffer so the output does not depend on files beside the input. The
//! buffer is laid out first and then written view by view straight from
//! the mesh, so it never exists whole in memory.

use std::path::Path;

use base64::Engine;
use glam::{Mat3, Mat4, Vec2, Vec3};
use gltf_json as json;
use json::validation::{Checked::Valid, USize64};

use super::{put_words, weld, write_records, Document};
use crate::error::{Error, Result};
use crate::mesh::{Corner, Mesh, VertexList, NONE};

/// A glTF input's materials and what they refer to.
#[derive(Clone, Debug, Default)]
pub struct Materials {
    pub materials: Vec<json::Material>,
    pub textures: Vec<json::Texture>,
    pub samplers: Vec<json::texture::Sampler>,
    pub images: Vec<Image>,
    pub extensions_used: Vec<String>,
    pub extensions_required: Vec<String>,
}

/// One image's encoded bytes (PNG or JPEG).
#[derive(Clone, Debug)]
pub struct Image {
    pub name: Option<String>,
    pub mime_type: String,
    pub bytes: Vec<u8>,
}

/// Extensions about geometry encoding: the output's geometry is plain, so
/// they are not passed on.
const GEOMETRY_EXTENSIONS: [&str; 3] =
    ["KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_mesh_quantization"];

/// Reads a `.gltf` or `.glb` file, placing the map by `TEXCOORD_<uv_set>`.
pub fn read(path: &Path, uv_set: u32) -> Result<Document> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    read_from(&bytes, Some(path.parent().unwrap_or(Path::new("."))), &name, uv_set)
}

/// Reads a `.glb` (or a `.gltf` whose buffers and images are data URIs)
/// held in memory; `name` names it in errors.
pub fn from_bytes(bytes: &[u8], name: &str, uv_set: u32) -> Result<Document> {
    read_from(bytes, None, name, uv_set)
}

/// `base`: the folder external URIs are relative to (none: only data URIs).
fn read_from(bytes: &[u8], base: Option<&Path>, name: &str, uv_set: u32) -> Result<Document> {
    let fail = |message: String| Error::mesh(name, message);
    let gltf = parse(bytes).map_err(|e| fail(format!("not a readable glTF file: {e}")))?;
    let buffers = gltf::import_buffers(&gltf.document, base, gltf.blob.clone())
        .map_err(|e| fail(format!("cannot load its buffers: {e}")))?;
    let mut reader = Reader { uv_set, buffers: &buffers, parts: Vec::new(), notes: Vec::new() };
    let scenes: Vec<gltf::Scene> = match gltf.document.default_scene() {
        Some(scene) => vec![scene],
        None => gltf.document.scenes().collect(),
    };
    for scene in &scenes {
        for node in scene.nodes() {
            reader.node(&node, Mat4::IDENTITY).map_err(fail)?;
        }
    }
    let materials = materials(&gltf, &buffers, base).map_err(fail)?;
    let mut names: Vec<String> = gltf
        .document
        .materials()
        .map(|m| m.name().map_or_else(|| format!("material_{}", m.index().unwrap_or(0)), str::to_string))
        .collect();
    names.push("default".to_string());
    let (mesh, mut unchanged) = reader.assemble(names.len() as u32 - 1);
    if mesh.triangles.is_empty() {
        let why = if unchanged.triangles.is_empty() { "no triangles" } else { "no triangles with UVs" };
        return Err(fail(format!("the scene has {why} (TEXCOORD_{uv_set})")));
    }
    crate::normals::complete(&mut unchanged, 30f32.to_radians());
    if !unchanged.triangles.is_empty() {
        let n = unchanged.triangles.len();
        reader.notes.push(format!("{n} triangles have no TEXCOORD_{uv_set}: they are written unchanged"));
    }
    Ok(Document {
        mesh,
        materials: names,
        unchanged,
        gltf: Some(materials),
        notes: reader.notes,
        ..Document::default()
    })
}

/// Parses and validates glTF (or GLB) bytes.
fn parse(bytes: &[u8]) -> std::result::Result<gltf::Gltf, String> {
    // gltf 1.4.1 subtracts the 12-byte header from a GLB's stated length
    // unchecked: a length under 12 overflows (a panic where overflow is
    // checked, found by fuzzing).
    if let Some(length) = bytes.strip_prefix(b"glTF").and_then(|rest| rest.get(4..8)) {
        let length = u32::from_le_bytes(length.try_into().expect("four bytes"));
        if length < 12 {
            return Err(format!("its GLB header gives a length of {length} bytes, less than the header's 12"));
        }
    }
    let raw = gltf::Gltf::from_slice_without_validation(bytes).map_err(|e| e.to_string())?;
    let root = raw.document.into_json();
    // gltf-json 1.4.1's validation indexes a primitive's POSITION accessor
    // before checking it exists, and panics on a bad index (found by
    // fuzzing): check that first.
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, primitive) in mesh.primitives.iter().enumerate() {
            if let Some(bad) = primitive.attributes.values().find(|a| a.value() >= root.accessors.len()) {
                return Err(format!("mesh {m} primitive {p}: accessor {} does not exist", bad.value()));
            }
        }
    }
    // Its sparse accessors' index readers reach `unreachable!()` on a
    // non-integer index type.
    for (a, accessor) in root.accessors.iter().enumerate() {
        use json::accessor::ComponentType as C;
        let Some(sparse) = &accessor.sparse else { continue };
        if !matches!(sparse.indices.component_type, Valid(json::accessor::IndexComponentType(C::U8 | C::U16 | C::U32)))
        {
            return Err(format!("accessor {a}: sparse indices must be unsigned integers"));
        }
    }
    // An image needs a mime type with a buffer view, else a URI: gltf's
    // `Image::source` unwraps both (found by fuzzing).
    for (i, image) in root.images.iter().enumerate() {
        if image.buffer_view.is_some() && image.mime_type.is_none() {
            return Err(format!("image {i} is in a buffer view but has no mimeType"));
        }
        if image.buffer_view.is_none() && image.uri.is_none() {
            return Err(format!("image {i} has neither a buffer view nor a URI"));
        }
    }
    let document = gltf::Document::from_json(root).map_err(|e| e.to_string())?;
    Ok(gltf::Gltf { document, blob: raw.blob })
}

/// The triangles of one primitive in world space, before welding.
struct Part {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    uvs: Vec<Vec2>,
    triangles: Vec<[u32; 3]>,
    material: u32,
}

struct Reader<'a> {
    uv_set: u32,
    buffers: &'a [gltf::buffer::Data],
    parts: Vec<Part>,
    notes: Vec<String>,
}

impl Reader<'_> {
    fn node(&mut self, node: &gltf::Node, parent: Mat4) -> Result<(), String> {
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(mesh) = node.mesh() {
            for primitive in mesh.primitives() {
                let what = format!(
                    "mesh {} primitive {}",
                    mesh.name().unwrap_or(&mesh.index().to_string()),
                    primitive.index()
                );
                self.primitive(&primitive, world).map_err(|e| format!("{what}: {e}"))?;
            }
        }
        for child in node.children() {
            self.node(&child, world)?;
        }
        Ok(())
    }

    fn primitive(&mut self, primitive: &gltf::Primitive, world: Mat4) -> Result<(), String> {
        use gltf::accessor::{DataType as D, Dimensions};
        use gltf::mesh::Mode;
        use gltf::Semantic;
        // gltf's readers assume each accessor has the type the spec says
        // and reach `unreachable!()` otherwise (found by fuzzing): check
        // every accessor this reads first.
        let position = primitive.get(&Semantic::Positions).ok_or("it has no POSITION")?;
        check_accessor(&position, "POSITION", &[D::F32], Dimensions::Vec3, self.buffers)?;
        if let Some(normal) = primitive.get(&Semantic::Normals) {
            check_accessor(&normal, "NORMAL", &[D::F32], Dimensions::Vec3, self.buffers)?;
        }
        if let Some(uv) = primitive.get(&Semantic::TexCoords(self.uv_set)) {
            check_accessor(&uv, "TEXCOORD", &[D::F32, D::U8, D::U16], Dimensions::Vec2, self.buffers)?;
        }
        if let Some(indices) = primitive.indices() {
            check_accessor(&indices, "indices", &[D::U8, D::U16, D::U32], Dimensions::Scalar, self.buffers)?;
        }
        let reader = primitive.reader(|b| self.buffers.get(b.index()).map(|d| d.0.as_slice()));
        let positions: Vec<Vec3> =
            reader.read_positions().ok_or("its POSITION cannot be read")?.map(Vec3::from).collect();
        let indices: Vec<u32> = match reader.read_indices() {
            Some(i) => i.into_u32().collect(),
            None => (0..positions.len() as u32).collect(),
        };
        if let Some(&bad) = indices.iter().find(|&&i| i as usize >= positions.len()) {
            return Err(format!("index {bad} is out of range (there are {} vertices)", positions.len()));
        }
        let mut triangles = match primitive.mode() {
            Mode::Triangles => indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
            Mode::TriangleStrip => strip(&indices),
            Mode::TriangleFan => {
                (1..indices.len().saturating_sub(1)).map(|k| [indices[0], indices[k], indices[k + 1]]).collect()
            }
            other => {
                self.notes.push(format!("skipped a primitive of {other:?}: only triangles are displaced"));
                return Ok(());
            }
        };
        let normal_matrix = Mat3::from_mat4(world).inverse().transpose();
        if world.determinant() < 0.0 {
            triangles.iter_mut().for_each(|t| t.swap(1, 2));
        }
        let normals = reader
            .read_normals()
            .map(|n| n.map(|n| (normal_matrix * Vec3::from(n)).normalize_or_zero()).collect())
            .unwrap_or_default();
        let uvs = match reader.read_tex_coords(self.uv_set) {
            Some(t) => t.into_f32().map(|[u, v]| Vec2::new(u, 1.0 - v)).collect(),
            None => Vec::new(),
        };
        let positions = positions.iter().map(|&p| world.transform_point3(p)).collect();
        let material = primitive.material().index().map_or(NONE, |m| m as u32);
        self.parts.push(Part { positions, normals, uvs, triangles, material });
        Ok(())
    }

    /// The parts with UVs as one welded mesh, and those without as another.
    fn assemble(&self, default_material: u32) -> (Mesh, Mesh) {
        let (with, without): (Vec<&Part>, Vec<&Part>) = self.parts.iter().partition(|p| !p.uvs.is_empty());
        (merge(&with, default_material), merge(&without, default_material))
    }
}

/// Fails unless `accessor` has one of `types`, the dimensions `dims`, at
/// least one element, no sparse storage, and a layout that stays inside its
/// buffer view and the buffer (gltf's readers assert on short slices).
fn check_accessor(
    accessor: &gltf::Accessor,
    what: &str,
    types: &[gltf::accessor::DataType],
    dims: gltf::accessor::Dimensions,
    buffers: &[gltf::buffer::Data],
) -> Result<(), String> {
    let bad = |why: &str| Err(format!("accessor {} ({what}) {why}", accessor.index()));
    if !types.contains(&accessor.data_type()) || accessor.dimensions() != dims {
        return bad(&format!("is {:?} {:?}, which {what} cannot be", accessor.data_type(), accessor.dimensions()));
    }
    if accessor.count() == 0 {
        return bad("is empty");
    }
    if accessor.sparse().is_some() {
        return bad("is sparse, which Relief does not read");
    }
    let Some(view) = accessor.view() else {
        return bad("has no buffer view");
    };
    let size = accessor.size();
    let stride = view.stride().unwrap_or(size);
    let data = buffers.get(view.buffer().index()).map_or(0, |d| d.0.len());
    let end = (stride as u128) * (accessor.count() as u128 - 1) + size as u128 + accessor.offset() as u128;
    if stride < size || end > view.length() as u128 || view.offset() as u128 + view.length() as u128 > data as u128 {
        return bad("reaches past its buffer view or buffer");
    }
    Ok(())
}

/// A triangle strip's triangles, every other one turned to keep the winding.
fn strip(indices: &[u32]) -> Vec<[u32; 3]> {
    (0..indices.len().saturating_sub(2))
        .map(|k| {
            let [a, b, c] = [indices[k], indices[k + 1], indices[k + 2]];
            if k % 2 == 0 {
                [a, b, c]
            } else {
                [b, a, c]
            }
        })
        .collect()
}

/// Parts joined into one mesh, positions welded; UVs and normals stay per
/// glTF vertex.
fn merge(parts: &[&Part], default_material: u32) -> Mesh {
    let raw: Vec<Vec3> = parts.iter().flat_map(|p| p.positions.iter().copied()).collect();
    let (positions, remap) = weld(&raw);
    let mut mesh = Mesh { positions, material: Some(Vec::new()), ..Mesh::default() };
    let mut triangles = Vec::new();
    let mut first = 0u32;
    for part in parts {
        let (uv0, n0) = (mesh.uvs.len() as u32, mesh.normals.len() as u32);
        mesh.uvs.extend_from_slice(&part.uvs);
        mesh.normals.extend_from_slice(&part.normals);
        let has_normals = part.normals.len() == part.positions.len();
        for t in &part.triangles {
            let corner = |i: u32| {
                let uv = if part.uvs.is_empty() { NONE } else { uv0 + i };
                Corner::new(remap[(first + i) as usize], uv, if has_normals { n0 + i } else { NONE })
            };
            triangles.push(t.map(corner));
        }
        let material = if part.material == NONE { default_material } else { part.material };
        mesh.material.as_mut().unwrap().resize(triangles.len(), material);
        first += part.positions.len() as u32;
    }
    mesh.set_corners(&triangles);
    mesh
}

/// The input's materials, textures, samplers and image bytes.
fn materials(gltf: &gltf::Gltf, buffers: &[gltf::buffer::Data], base: Option<&Path>) -> Result<Materials, String> {
    // Only the arrays kept are copied, not the whole document (its
    // accessors and meshes can be large).
    let root = gltf.document.as_json();
    let keep = |list: &[String]| list.iter().filter(|e| !GEOMETRY_EXTENSIONS.contains(&e.as_str())).cloned().collect();
    let mut images = Vec::new();
    for image in gltf.document.images() {
        let (bytes, mime) = match image.source() {
            gltf::image::Source::View { view, mime_type } => {
                let data = buffers.get(view.buffer().index()).map_or(&[][..], |d| d.0.as_slice());
                let bytes = data.get(view.offset()..view.offset() + view.length());
                let bytes = bytes.ok_or_else(|| format!("image {}: its buffer view is out of range", image.index()))?;
                (bytes.to_vec(), mime_type.to_string())
            }
            gltf::image::Source::Uri { uri, mime_type } => {
                let bytes = uri_bytes(uri, base).map_err(|e| format!("image {}: {e}", image.index()))?;
                (bytes, mime_type.map_or_else(|| guess_mime(uri), str::to_string))
            }
        };
        images.push(Image { name: image.name().map(str::to_string), mime_type: mime, bytes });
    }
    Ok(Materials {
        materials: root.materials.clone(),
        textures: root.textures.clone(),
        samplers: root.samplers.clone(),
        images,
        extensions_used: keep(&root.extensions_used),
        extensions_required: keep(&root.extensions_required),
    })
}

/// The bytes a URI names: a `data:` URI's payload, or a file beside the input.
fn uri_bytes(uri: &str, base: Option<&Path>) -> Result<Vec<u8>, String> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (_, payload) = rest.split_once(";base64,").ok_or("a data URI that is not base64")?;
        return base64::engine::general_purpose::STANDARD.decode(payload).map_err(|e| e.to_string());
    }
    let base = base.ok_or("an external image, and the file was read from memory")?;
    let relative = urlencoding::decode(uri).map_err(|e| e.to_string())?;
    let path = base.join(relative.as_ref());
    std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))
}

fn guess_mime(uri: &str) -> String {
    let lower = uri.to_ascii_lowercase();
    if lower.ends_with(".jpg") || lower.ends_with(".jpeg") { "image/jpeg" } else { "image/png" }.to_string()
}

/// Writes a document as `.gltf` (+ `.bin`) or `.glb`, atomically.
pub fn write(path: &Path, document: &Document) -> Result<()> {
    let mesh = document.combined();
    let binary = super::extension(path) == "glb";
    let bin_name = path.with_extension("bin");
    let bin_uri = bin_name.file_name().map(|n| n.to_string_lossy().into_owned());
    let (root, buffer) = build(&mesh, document, if binary { None } else { bin_uri });
    let json = json::serialize::to_vec(&root).map_err(|e| Error::io(path, std::io::Error::other(e)))?;
    if binary {
        let size = glb_length(&json, &buffer) as u64;
        super::write_atomically_sized(path, Some(size), |w| write_glb(w, &json, &buffer))
    } else {
        super::write_atomically_sized(&bin_name, Some(buffer.length as u64), |w| buffer.write(w))?;
        super::write_atomically(path, |w| std::io::Write::write_all(w, &json))
    }
}

/// A document as the bytes of a `.glb`.
pub fn glb_bytes(document: &Document) -> std::io::Result<Vec<u8>> {
    let mesh = document.combined();
    let (root, buffer) = build(&mesh, document, None);
    let json = json::serialize::to_vec(&root).map_err(std::io::Error::other)?;
    let mut out = Vec::new();
    write_glb(&mut out, &json, &buffer)?;
    Ok(out)
}

/// The GLB container: header, JSON chunk (padded with spaces), binary
/// chunk. Written here rather than by `gltf::binary::Glb`, which needs the
/// whole binary chunk in memory: streamed, the buffer never exists (at 10M
/// triangles it was 28 bytes per triangle on top of the mesh).
fn write_glb(w: &mut (impl std::io::Write + Send), json: &[u8], buffer: &Buffer) -> std::io::Result<()> {
    let json_length = pad4(json.len());
    let length = u32::try_from(glb_length(json, buffer))
        .map_err(|_| std::io::Error::other("the output exceeds GLB's 4 GiB limit"))?;
    w.write_all(b"glTF")?;
    w.write_all(&2u32.to_le_bytes())?;
    w.write_all(&length.to_le_bytes())?;
    w.write_all(&(json_length as u32).to_le_bytes())?;
    w.write_all(b"JSON")?;
    w.write_all(json)?;
    w.write_all(&b"   "[..json_length - json.len()])?;
    w.write_all(&(buffer.length as u32).to_le_bytes())?;
    w.write_all(b"BIN\0")?;
    buffer.write(w)
}

/// The GLB file's length: its header and two chunks, each with its own
/// header.
fn glb_length(json: &[u8], buffer: &Buffer) -> usize {
    12 + 8 + pad4(json.len()) + 8 + buffer.length
}

fn pad4(n: usize) -> usize {
    n.div_ceil(4) * 4
}

/// Builds the output's JSON and lays out its one buffer.
fn build<'a>(mesh: &'a Mesh, document: &'a Document, bin_uri: Option<String>) -> (json::Root, Buffer<'a>) {
    let mut out = Builder::default();
    let count = mesh.vertices.len();
    let (vec2, vec3) = (json::accessor::Type::Vec2, json::accessor::Type::Vec3);
    let bounds = position_bounds(mesh, &mesh.vertices);
    let positions = out.floats(View::Positions, count, vec3, Some(bounds));
    let normals = out.floats(View::Normals, count, vec3, None);
    let uvs = out.floats(View::Uvs, count, vec2, None);
    let gltf_materials = document.gltf.clone().unwrap_or_default();
    let groups = by_material(mesh);
    let primitives = groups
        .iter()
        .enumerate()
        .map(|(g, (material, tris))| {
            let indices = out.indices(g, tris.as_ref().map_or(mesh.triangles.len(), Vec::len));
            let material = material_index(*material, document, &gltf_materials, &mut out.root);
            let mut attributes = std::collections::BTreeMap::new();
            attributes.insert(Valid(json::mesh::Semantic::Positions), positions);
            attributes.insert(Valid(json::mesh::Semantic::Normals), normals);
            attributes.insert(Valid(json::mesh::Semantic::TexCoords(0)), uvs);
            json::mesh::Primitive {
                attributes,
                extensions: None,
                extras: Default::default(),
                indices: Some(indices),
                material,
                mode: Valid(json::mesh::Mode::Triangles),
                targets: None,
            }
        })
        .collect();
    out.copy_materials(&gltf_materials);
    let images = document.gltf.as_ref().map(|m| m.images.iter().map(|i| &i.bytes[..]).collect()).unwrap_or_default();
    let (root, views) = out.finish(primitives, bin_uri);
    (root, Buffer { mesh, groups, images, views: views.0, length: views.1 })
}

/// The bounds glTF requires on positions.
fn position_bounds(mesh: &Mesh, vertices: &VertexList) -> (Vec3, Vec3) {
    let mut bounds = (Vec3::INFINITY, Vec3::NEG_INFINITY);
    for c in vertices.iter() {
        let p = mesh.positions[c.position as usize];
        bounds = (bounds.0.min(p), bounds.1.max(p));
    }
    bounds
}

/// A vertex's output normal: unit, +Z for a missing or zero one.
fn normal(mesh: &Mesh, c: &Corner) -> Vec3 {
    mesh.normals.get(c.normal as usize).copied().filter(|n| n.length_squared() > 0.0).unwrap_or(Vec3::Z).normalize()
}

/// A vertex's output UV, with glTF's top-left origin.
fn uv(mesh: &Mesh, c: &Corner) -> Vec2 {
    let t = mesh.uvs.get(c.uv as usize).copied().unwrap_or(Vec2::ZERO);
    Vec2::new(t.x, 1.0 - t.y)
}

/// The triangles of each material, in material order, each in mesh order
/// (`None`: all of them, for a mesh without materials).
fn by_material(mesh: &Mesh) -> Vec<(u32, Option<Vec<u32>>)> {
    let Some(materials) = &mesh.material else {
        return vec![(NONE, None)];
    };
    let mut groups: std::collections::BTreeMap<u32, Vec<u32>> = Default::default();
    for (t, &m) in materials.iter().enumerate() {
        groups.entry(m).or_default().push(t as u32);
    }
    groups.into_iter().map(|(m, g)| (m, Some(g))).collect()
}

/// The output material of a document material: the glTF input's own, a
/// plain named one for other inputs' names, none for the default.
fn material_index(
    material: u32,
    document: &Document,
    gltf: &Materials,
    root: &mut json::Root,
) -> Option<json::Index<json::Material>> {
    if (material as usize) < gltf.materials.len() {
        return Some(json::Index::new(material));
    }
    if document.gltf.is_some() {
        return None;
    }
    let name = document.materials.get(material as usize)?;
    if let Some(i) = root.materials.iter().position(|m| m.name.as_deref() == Some(name.as_str())) {
        return Some(json::Index::new(i as u32));
    }
    Some(root.push(json::Material { name: Some(name.clone()), ..Default::default() }))
}

/// What a buffer view holds.
#[derive(Clone, Copy)]
enum View {
    Positions,
    Normals,
    Uvs,
    /// The indices of one material's triangles.
    Indices(usize),
    /// An embedded image of the input.
    Image(usize),
}

/// The output's one buffer, laid out but not yet made: its views are
/// written straight from the mesh, in order, each padded to 4 bytes.
struct Buffer<'a> {
    mesh: &'a Mesh,
    groups: Vec<(u32, Option<Vec<u32>>)>,
    images: Vec<&'a [u8]>,
    views: Vec<(View, usize)>,
    length: usize,
}

impl Buffer<'_> {
    /// The views in order, each padded to 4 bytes; vertex attributes and
    /// indices as records formatted in parallel ([`write_records`]).
    fn write(&self, w: &mut (impl std::io::Write + Send)) -> std::io::Result<()> {
        let (mesh, vertices) = (self.mesh, &self.mesh.vertices);
        for &(view, length) in &self.views {
            match view {
                View::Positions => write_records(w, vertices, 12, |c, out| {
                    floats(out, mesh.positions[c.position as usize].to_array())
                })?,
                View::Normals => write_records(w, vertices, 12, |c, out| floats(out, normal(mesh, &c).to_array()))?,
                View::Uvs => write_records(w, vertices, 8, |c, out| floats(out, uv(mesh, &c).to_array()))?,
                View::Indices(g) => match &self.groups[g].1 {
                    None => write_records(w, &mesh.triangles[..], 12, |t, out| put_words(out, t))?,
                    Some(group) => {
                        write_records(w, &group[..], 12, |t: u32, out| put_words(out, mesh.triangles[t as usize]))?
                    }
                },
                View::Image(i) => w.write_all(self.images[i])?,
            }
            w.write_all(&[0; 3][..pad4(length) - length])?;
        }
        Ok(())
    }
}

/// Little-endian floats into `out`.
fn floats<const N: usize>(out: &mut [u8], values: [f32; N]) {
    put_words(out, values.map(f32::to_bits));
}

#[derive(Default)]
struct Builder {
    root: json::Root,
    views: Vec<(View, usize)>,
    length: usize,
}

impl Builder {
    /// A buffer view of `length` bytes of `content` (4-byte aligned).
    fn view(
        &mut self,
        target: Option<json::buffer::Target>,
        content: View,
        length: usize,
    ) -> json::Index<json::buffer::View> {
        let offset = self.length;
        self.views.push((content, length));
        self.length += pad4(length);
        self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64::from(length),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            extensions: None,
            extras: Default::default(),
            name: None,
            target: target.map(Valid),
        })
    }

    /// An accessor of `count` float elements of `kind`, with their bounds
    /// when given (glTF requires them for positions).
    fn floats(
        &mut self,
        content: View,
        count: usize,
        kind: json::accessor::Type,
        bounds: Option<(Vec3, Vec3)>,
    ) -> json::Index<json::Accessor> {
        let length = count * kind.multiplicity() * 4;
        let view = self.view(Some(json::buffer::Target::ArrayBuffer), content, length);
        let (min, max) = match bounds {
            Some((lo, hi)) => {
                (Some(json::Value::from(lo.to_array().to_vec())), Some(json::Value::from(hi.to_array().to_vec())))
            }
            None => (None, None),
        };
        self.accessor(view, count, json::accessor::ComponentType::F32, kind, min, max)
    }

    /// The `u32` indices of material group `group`.
    fn indices(&mut self, group: usize, triangles: usize) -> json::Index<json::Accessor> {
        let target = Some(json::buffer::Target::ElementArrayBuffer);
        let view = self.view(target, View::Indices(group), triangles * 12);
        let scalar = json::accessor::Type::Scalar;
        self.accessor(view, triangles * 3, json::accessor::ComponentType::U32, scalar, None, None)
    }

    fn accessor(
        &mut self,
        view: json::Index<json::buffer::View>,
        count: usize,
        component: json::accessor::ComponentType,
        kind: json::accessor::Type,
        min: Option<json::Value>,
        max: Option<json::Value>,
    ) -> json::Index<json::Accessor> {
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(count),
            component_type: Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(kind),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    }

    /// The input's materials, textures and samplers as they were; its
    /// images embedded in the buffer.
    fn copy_materials(&mut self, materials: &Materials) {
        if materials.materials.is_empty() {
            return;
        }
        self.root.materials = materials.materials.clone();
        self.root.textures = materials.textures.clone();
        self.root.samplers = materials.samplers.clone();
        for (i, image) in materials.images.iter().enumerate() {
            let view = self.view(None, View::Image(i), image.bytes.len());
            self.root.push(json::Image {
                buffer_view: Some(view),
                mime_type: Some(json::image::MimeType(image.mime_type.clone())),
                name: image.name.clone(),
                uri: None,
                extensions: None,
                extras: Default::default(),
            });
        }
        self.root.extensions_used = materials.extensions_used.clone();
        self.root.extensions_required = materials.extensions_required.clone();
    }

    /// The JSON, and the views to write with the buffer's length.
    fn finish(
        mut self,
        primitives: Vec<json::mesh::Primitive>,
        bin_uri: Option<String>,
    ) -> (json::Root, (Vec<(View, usize)>, usize)) {
        self.root.push(json::Buffer {
            byte_length: USize64::from(self.length),
            extensions: None,
            extras: Default::default(),
            name: None,
            uri: bin_uri,
        });
        let mesh = self.root.push(json::Mesh {
            extensions: None,
            extras: Default::default(),
            name: Some("relief".to_string()),
            primitives,
            weights: None,
        });
        let node = self.root.push(json::Node { mesh: Some(mesh), ..Default::default() });
        let scene =
            self.root.push(json::Scene { extensions: None, extras: Default::default(), name: None, nodes: vec![node] });
        self.root.scene = Some(scene);
        self.root.asset.generator = Some(format!("relief {}", env!("CARGO_PKG_VERSION")));
        (self.root, (self.views, self.length))
    }
}
