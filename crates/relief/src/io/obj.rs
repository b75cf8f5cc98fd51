//! Wavefront OBJ: reading and writing.
//!
//! Reads `v` (an optional `w` is ignored), `vt`, `vn`, `f` with the corner
//! forms `v`, `v/vt`, `v//vn`, `v/vt/vn`, negative (relative) indices, and
//! smoothing groups (`s N`, `s off`, `s 0`), materials (`usemtl`, and the
//! `mtllib` names, which an OBJ output repeats); polygons are fan-triangulated
//! from their first corner. Faces before any `usemtl` of a file that has
//! some get the material "default". Other statements (`o`, `g`, `l`, `p`,
//! ...) are skipped. Normal indices in a file with no `vn` at all are
//! ignored (the normals are then made from smoothing groups or the crease
//! angle).
//!
//! Written by hand rather than with `obj-rs` or `tobj`: errors must name the
//! line, and none of those crates reports line numbers (CRATES.md).
//!
//! Output: `mtllib`, `v`, `vt`, `vn`, `usemtl` where the material changes,
//! and `f p/t/n`, numbers in the shortest form that reads back to the same
//! `f32` (ryu).

use std::io::Write;
use std::path::Path;

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::Document;
use crate::error::{Error, Result};
use crate::mesh::{Corner, Mesh, NONE};

/// Reads an OBJ file's mesh.
pub fn read(path: &Path) -> Result<Mesh> {
    read_document(path).map(|d| d.mesh)
}

/// Reads an OBJ file with its material names and libraries.
pub fn read_document(path: &Path) -> Result<Document> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_in_chunks(&bytes, chunk_bytes()).map_err(|(line, message)| Error::Parse {
        path: path.to_path_buf(),
        line,
        message,
    })
}

/// A parse failure: the 1-based line and what was wrong.
type ParseError = (usize, String);

/// Parses OBJ text.
pub fn parse(text: &str) -> Result<Mesh, ParseError> {
    parse_document(text).map(|d| d.mesh)
}

/// Parses OBJ text with its material names and libraries.
pub fn parse_document(text: &str) -> Result<Document, ParseError> {
    parse_in_chunks(text.as_bytes(), chunk_bytes())
}

/// [`CHUNK_BYTES`], or the whole text on one thread, where the counting
/// pass and the joins would cost without a second core to share the work
/// (the result is the same: a test parses with chunks from 1 byte up).
fn chunk_bytes() -> usize {
    match rayon::current_num_threads() {
        1 => usize::MAX,
        _ => CHUNK_BYTES,
    }
}

/// About how much text one task parses. The text is cut at line ends into
/// chunks parsed in parallel, each knowing how many vertices, UVs and
/// normals come before it (counted first, also in parallel), so indices,
/// relative ones too, resolve as they do in one pass; the smoothing group
/// and material a chunk starts in are its predecessor's, filled in as the
/// chunks are joined. One pass was most of reading a million-triangle
/// OBJ (~1 s for 70 MB).
const CHUNK_BYTES: usize = 1 << 20;

/// [`parse_document`] of `bytes` (invalid UTF-8 replaced, as
/// `String::from_utf8_lossy` does) with chunks of about `chunk_bytes`.
/// Each chunk is made text on its own, in parallel: a line end is never
/// inside a character, so the chunks' texts join into the whole's.
fn parse_in_chunks(bytes: &[u8], chunk_bytes: usize) -> Result<Document, ParseError> {
    let pieces = split_lines(bytes, chunk_bytes);
    let texts: Vec<std::borrow::Cow<str>> = pieces.par_iter().map(|p| String::from_utf8_lossy(p)).collect();
    let chunks: Vec<&str> = texts.iter().map(|t| t.as_ref()).collect();
    let counts: Vec<[usize; 4]> = match chunks.len() {
        1 => vec![[0; 4]],
        _ => chunks.par_iter().map(|c| count_statements(c)).collect(),
    };
    // Before each chunk: lines, positions, UVs and normals.
    let before: Vec<[usize; 4]> = counts
        .iter()
        .scan([0; 4], |sum, c| {
            let here = *sum;
            (0..4).for_each(|k| sum[k] += c[k]);
            Some(here)
        })
        .collect();
    let parsed: Vec<Result<Parser, ParseError>> = chunks
        .par_iter()
        .zip(&before)
        .map(|(chunk, b)| {
            let mut parser = Parser { before: [b[1], b[2], b[3]], ..Parser::default() };
            for (i, line) in chunk.lines().enumerate() {
                parser.line(line).map_err(|message| (b[0] + i + 1, message))?;
            }
            Ok(parser)
        })
        .collect();
    // One chunk is the whole file's parse already: no copy into a join.
    let parser = match parsed.len() {
        1 => parsed.into_iter().next().expect("one chunk")?,
        _ => {
            let mut joined = Parser::default();
            for chunk in parsed {
                joined.join(chunk?);
            }
            joined
        }
    };
    if parser.corners.is_empty() {
        let lines: usize = chunks.iter().map(|c| c.lines().count()).sum();
        return Err((lines.max(1), "the file has no faces".to_string()));
    }
    let mut mesh = parser.mesh;
    mesh.set_corners(&parser.corners);
    if parser.saw_smoothing {
        mesh.smoothing = Some(parser.groups);
    }
    let mut materials = parser.material_names;
    if !materials.is_empty() {
        // Faces before the first `usemtl`.
        let default = materials.len() as u32;
        if parser.materials.contains(&NONE) {
            materials.push("default".to_string());
        }
        mesh.material = Some(parser.materials.iter().map(|&m| if m == NONE { default } else { m }).collect());
    }
    Ok(Document { mesh, materials, material_libraries: parser.libraries, ..Document::default() })
}

/// `bytes` cut into pieces of about `size` bytes, each ending at a line
/// end (the last at the end).
fn split_lines(bytes: &[u8], size: usize) -> Vec<&[u8]> {
    let mut out = Vec::new();
    let mut rest = bytes;
    while rest.len() > size {
        let Some(end) = rest[size..].iter().position(|&b| b == b'\n') else {
            break;
        };
        let (chunk, tail) = rest.split_at(size + end + 1);
        out.push(chunk);
        rest = tail;
    }
    out.push(rest);
    out
}

/// A chunk's lines, `v`, `vt` and `vn` statements (what [`Parser::line`]
/// adds one of each for).
fn count_statements(chunk: &str) -> [usize; 4] {
    let mut counts = [0; 4];
    for line in chunk.lines() {
        counts[0] += 1;
        match statement(line).1.next() {
            Some("v") => counts[1] += 1,
            Some("vt") => counts[2] += 1,
            Some("vn") => counts[3] += 1,
            _ => {}
        }
    }
    counts
}

/// One pass's state over a chunk of the file, or, joined, over the file.
struct Parser {
    mesh: Mesh,
    /// Positions, UVs and normals before this chunk.
    before: [usize; 3],
    groups: Vec<u32>,
    group: u32,
    /// Triangles made before this chunk's first `s` (theirs is the group
    /// the chunk starts in), `None` before it.
    group_set: Option<usize>,
    saw_smoothing: bool,
    materials: Vec<u32>,
    material: u32,
    /// Triangles made before this chunk's first `usemtl`, as `group_set`.
    material_set: Option<usize>,
    material_names: Vec<String>,
    libraries: Vec<String>,
    polygon: Vec<Corner>,
    /// The triangles, corner by corner, indexed into the mesh at the end.
    corners: Vec<[Corner; 3]>,
}

impl Default for Parser {
    fn default() -> Self {
        Parser {
            mesh: Mesh::default(),
            before: [0; 3],
            groups: Vec::new(),
            group: 0,
            group_set: None,
            saw_smoothing: false,
            materials: Vec::new(),
            material: NONE,
            material_set: None,
            material_names: Vec::new(),
            libraries: Vec::new(),
            polygon: Vec::new(),
            corners: Vec::new(),
        }
    }
}

impl Parser {
    /// Appends the next chunk's parse: its triangles before its first `s`
    /// and `usemtl` take this state's group and material, and its
    /// material names are numbered among this state's.
    fn join(&mut self, chunk: Parser) {
        let Parser { mesh, groups, group_set, materials, material_set, material_names, corners, .. } = chunk;
        let ids: Vec<u32> = material_names.iter().map(|name| self.material_id(name)).collect();
        let inherit = |set: Option<usize>| set.unwrap_or(groups.len());
        self.groups
            .extend(groups.iter().enumerate().map(|(t, &g)| if t < inherit(group_set) { self.group } else { g }));
        let material = |t: usize, m: u32| match t < inherit(material_set) {
            true => self.material,
            false if m == NONE => NONE,
            false => ids[m as usize],
        };
        let joined: Vec<u32> = materials.iter().enumerate().map(|(t, &m)| material(t, m)).collect();
        self.materials.extend(joined);
        if group_set.is_some() {
            self.group = chunk.group;
        }
        if material_set.is_some() {
            self.material = ids[chunk.material as usize];
        }
        self.saw_smoothing |= chunk.saw_smoothing;
        self.libraries.extend(chunk.libraries);
        self.mesh.positions.extend_from_slice(&mesh.positions);
        self.mesh.uvs.extend_from_slice(&mesh.uvs);
        self.mesh.normals.extend_from_slice(&mesh.normals);
        self.corners.extend_from_slice(&corners);
    }

    /// The number of material `name`, added if new.
    fn material_id(&mut self, name: &str) -> u32 {
        match self.material_names.iter().position(|n| n == name) {
            Some(m) => m as u32,
            None => {
                self.material_names.push(name.to_string());
                self.material_names.len() as u32 - 1
            }
        }
    }
}

impl Parser {
    fn line(&mut self, line: &str) -> Result<(), String> {
        let (line, mut tokens) = statement(line);
        match tokens.next() {
            Some("v") => {
                let [x, y, z] = numbers::<3>(&mut tokens, 3, "vertex")?;
                self.mesh.positions.push(Vec3::new(x, y, z));
            }
            Some("vt") => {
                let [u, v] = numbers::<2>(&mut tokens, 1, "texture coordinate")?;
                self.mesh.uvs.push(Vec2::new(u, v));
            }
            Some("vn") => {
                let [x, y, z] = numbers::<3>(&mut tokens, 3, "normal")?;
                self.mesh.normals.push(Vec3::new(x, y, z));
            }
            Some("f") => self.face(tokens)?,
            Some("s") => {
                self.saw_smoothing = true;
                self.group_set.get_or_insert(self.corners.len());
                self.group = match tokens.next() {
                    None | Some("off") => 0,
                    Some(g) => g.parse().map_err(|_| format!("bad smoothing group '{g}'"))?,
                };
            }
            Some("usemtl") => {
                self.material_set.get_or_insert(self.corners.len());
                self.material = self.material_id(rest_of_line(line, "usemtl"));
            }
            Some("mtllib") => self.libraries.push(rest_of_line(line, "mtllib").to_string()),
            _ => {}
        }
        Ok(())
    }

    fn face<'a>(&mut self, tokens: impl Iterator<Item = &'a str>) -> Result<(), String> {
        self.polygon.clear();
        for token in tokens {
            let corner = self.corner(token)?;
            self.polygon.push(corner);
        }
        if self.polygon.len() < 3 {
            return Err(format!("a face needs at least 3 corners, this one has {}", self.polygon.len()));
        }
        for k in 1..self.polygon.len() - 1 {
            self.corners.push([self.polygon[0], self.polygon[k], self.polygon[k + 1]]);
            self.groups.push(self.group);
            self.materials.push(self.material);
        }
        Ok(())
    }

    fn corner(&self, token: &str) -> Result<Corner, String> {
        let mut parts = Fields(Some(token));
        let [positions, uvs, normals] = self.before;
        let position = index(parts.next(), positions + self.mesh.positions.len(), "vertex", token)?;
        let uv = index(parts.next(), uvs + self.mesh.uvs.len(), "texture coordinate", token)?;
        // Files without any `vn` (exporters that write normal indices and
        // no normals, like OpenSubdiv's test meshes) get their normals made
        // later; indices into normals that do exist must be valid.
        let normals = normals + self.mesh.normals.len();
        let normal = match parts.next() {
            Some(_) if normals == 0 => NONE,
            field => index(field, normals, "normal", token)?,
        };
        if position == NONE || parts.next().is_some() {
            return Err(format!("bad face corner '{token}'"));
        }
        Ok(Corner::new(position, uv, normal))
    }
}

/// A face corner's fields, as `token.split('/')` gives them: by a byte
/// search, where the general pattern searcher's set-up for each short
/// token was 15% of reading a large OBJ (`perf record`).
struct Fields<'a>(Option<&'a str>);

impl<'a> Iterator for Fields<'a> {
    type Item = &'a str;

    fn next(&mut self) -> Option<&'a str> {
        let rest = self.0?;
        match rest.bytes().position(|b| b == b'/') {
            Some(i) => {
                self.0 = Some(&rest[i + 1..]);
                Some(&rest[..i])
            }
            None => {
                self.0 = None;
                Some(rest)
            }
        }
    }
}

/// What follows the statement `tag` on `line` (names may hold spaces).
fn rest_of_line<'a>(line: &'a str, tag: &str) -> &'a str {
    let line = line.trim_start();
    line.strip_prefix(tag).unwrap_or(line).trim()
}

/// A line without its comment, and its words (the first is the
/// statement): one rule for the parser and the chunks' counting pass,
/// whose counts must match what the parser adds.
fn statement(line: &str) -> (&str, std::str::SplitAsciiWhitespace<'_>) {
    let line = strip_comment(line);
    (line, line.split_ascii_whitespace())
}

/// The line before a `#` that starts a word: MSVC writes NaN as `1.#IND`,
/// which must read as a bad number, not as `1.` and a comment.
fn strip_comment(line: &str) -> &str {
    let bytes = line.as_bytes();
    let start = (0..bytes.len()).find(|&i| bytes[i] == b'#' && (i == 0 || bytes[i - 1].is_ascii_whitespace()));
    start.map_or(line, |i| &line[..i])
}

/// Reads up to `N` numbers, at least `required`; missing ones are 0.
fn numbers<'a, const N: usize>(
    tokens: &mut impl Iterator<Item = &'a str>,
    required: usize,
    what: &str,
) -> Result<[f32; N], String> {
    let mut out = [0.0f32; N];
    for (k, slot) in out.iter_mut().enumerate() {
        match tokens.next() {
            Some(t) => {
                let x: f32 = t.parse().map_err(|_| format!("bad number '{t}' in {what}"))?;
                if !x.is_finite() {
                    return Err(format!("{what} has a coordinate that is not a finite number ('{t}')"));
                }
                *slot = x;
            }
            None if k < required => return Err(format!("{what} needs {required} numbers")),
            None => break,
        }
    }
    Ok(out)
}

/// Resolves one OBJ index (1-based, or negative: relative to the end) into
/// a 0-based index, `NONE` when the field is absent or empty.
fn index(field: Option<&str>, count: usize, what: &str, token: &str) -> Result<u32, String> {
    let Some(field) = field.filter(|f| !f.is_empty()) else {
        return Ok(NONE);
    };
    let i: i64 = field.parse().map_err(|_| format!("bad {what} index in '{token}'"))?;
    let resolved = match i {
        0 => return Err(format!("{what} index 0 in '{token}' (OBJ indices start at 1)")),
        i if i > 0 => i - 1,
        i => count as i64 + i,
    };
    if resolved < 0 || resolved >= count as i64 {
        return Err(format!("{what} index {i} in '{token}' is out of range (there are {count})"));
    }
    Ok(resolved as u32)
}

/// Writes `mesh` as OBJ to `path` (atomically).
pub fn write(path: &Path, mesh: &Mesh) -> Result<()> {
    super::write_atomically(path, |w| write_to(w, mesh))
}

/// Writes a document as OBJ to `path` (atomically): its material libraries
/// and names, and the displaced and unchanged triangles.
pub fn write_document(path: &Path, document: &Document) -> Result<()> {
    let mesh = document.combined();
    super::write_atomically(path, |w| write_parts(w, &mesh, &document.materials, &document.material_libraries))
}

/// Writes `mesh` as OBJ text to `w`.
pub fn write_to(w: &mut impl Write, mesh: &Mesh) -> std::io::Result<()> {
    write_parts(w, mesh, &[], &[])
}

/// Writes a mesh, with material names and libraries, as OBJ text to `w`.
/// Lines are formatted in parallel, in chunks written in order, so the
/// bytes do not depend on the thread count.
fn write_parts(w: &mut impl Write, mesh: &Mesh, names: &[String], libraries: &[String]) -> std::io::Result<()> {
    writeln!(w, "# written by relief {}", env!("CARGO_PKG_VERSION"))?;
    for library in libraries {
        writeln!(w, "mtllib {library}")?;
    }
    // One set of chunk buffers for every section (see `write_parallel`).
    let texts = &mut vec![Vec::new(); CHUNKS];
    write_parallel(w, texts, &mesh.positions, |out, f, _, p| put_numbers(out, f, "v", &p.to_array()))?;
    write_parallel(w, texts, &mesh.uvs, |out, f, _, t| put_numbers(out, f, "vt", &t.to_array()))?;
    write_parallel(w, texts, &mesh.normals, |out, f, _, n| put_numbers(out, f, "vn", &n.to_array()))?;
    match &mesh.material {
        None => write_parallel(w, texts, &mesh.triangles, |out, _, i, tri| face(out, i, mesh, tri)),
        Some(materials) => {
            // One run of faces per stretch of equal material.
            let mut start = 0;
            while start < materials.len() {
                let m = materials[start];
                let end = materials[start..].iter().position(|&x| x != m).map_or(materials.len(), |n| start + n);
                let name = names.get(m as usize).map_or("default", String::as_str);
                writeln!(w, "usemtl {name}")?;
                write_parallel(w, texts, &mesh.triangles[start..end], |out, _, i, tri| face(out, i, mesh, tri))?;
                start = end;
            }
            Ok(())
        }
    }
}

/// Items formatted by one task.
const CHUNK: usize = 1 << 14;

/// Chunks formatted at once: a batch bounds the memory held by formatted
/// text.
const CHUNKS: usize = 16;

/// Formats `items` with `line` in parallel chunks and writes them in
/// order; `texts` holds one buffer per chunk of a batch, [`CHUNKS`] of
/// them. The buffers are kept from batch to batch and section to section:
/// made anew, each was fresh memory from the system (~650 KB, over the
/// allocator's mapping threshold), faulted in page by page: the bundled
/// example to OBJ took 26-32.5 K page faults, now 20-21 K, and its write
/// stage 240.9 -> 199.6 ms (medians of 10 alternating runs, the same
/// bytes).
fn write_parallel<T: Sync>(
    w: &mut impl Write,
    texts: &mut [Vec<u8>],
    items: &[T],
    line: impl Fn(&mut Vec<u8>, &mut ryu::Buffer, &mut itoa::Buffer, &T) + Sync,
) -> std::io::Result<()> {
    for batch in items.chunks(CHUNK * texts.len()) {
        texts.par_iter_mut().zip(batch.par_chunks(CHUNK)).for_each(|(out, chunk)| {
            let (mut f, mut i) = (ryu::Buffer::new(), itoa::Buffer::new());
            out.clear();
            out.reserve(chunk.len() * 40);
            chunk.iter().for_each(|x| line(out, &mut f, &mut i, x));
        });
        let used = batch.len().div_ceil(CHUNK);
        texts[..used].iter().try_for_each(|t| w.write_all(t))?;
    }
    Ok(())
}

fn put_numbers(out: &mut Vec<u8>, f: &mut ryu::Buffer, tag: &str, xs: &[f32]) {
    out.extend_from_slice(tag.as_bytes());
    for &x in xs {
        out.push(b' ');
        // "-0" reads back the same but looks odd in a text file.
        let x = if x == 0.0 { 0.0 } else { x };
        out.extend_from_slice(f.format_finite(x).as_bytes());
    }
    out.push(b'\n');
}

/// Triangle `tri` of `mesh` as an `f` line.
fn face(out: &mut Vec<u8>, i: &mut itoa::Buffer, mesh: &Mesh, tri: &[u32; 3]) {
    out.push(b'f');
    for c in mesh.vertex_table().corners(tri) {
        out.push(b' ');
        out.extend_from_slice(i.format(c.position + 1).as_bytes());
        out.push(b'/');
        if c.uv != NONE {
            out.extend_from_slice(i.format(c.uv + 1).as_bytes());
        }
        if c.normal != NONE {
            out.push(b'/');
            out.extend_from_slice(i.format(c.normal + 1).as_bytes());
        }
    }
    out.push(b'\n');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_every_corner_form_and_negative_indices() {
        let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n\
                    f 1/1/1 2/2/1 3/3/1\nf -4/-3 -2/-1 -1/-1\nf 1//1 3//1 4//1\nf 1 2 3\n";
        let mesh = parse(text).unwrap();
        assert_eq!(mesh.triangles.len(), 4);
        assert_eq!(mesh.corners(1)[0], Corner::new(0, 0, NONE));
        assert_eq!(mesh.corners(1)[2], Corner::new(3, 2, NONE));
        assert_eq!(mesh.corners(2)[1], Corner::new(2, NONE, 0));
        assert_eq!(mesh.corners(3)[2], Corner::new(2, NONE, NONE));
        assert!(mesh.smoothing.is_none());
    }

    #[test]
    fn fan_triangulates_polygons_and_keeps_smoothing_groups() {
        let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv -1 1 0\nvt 0 0\n\
                    s 2\nf 1/1 2/1 3/1 4/1 5/1\ns off\nf 1/1 2/1 3/1\ns 0\nf 1/1 3/1 4/1\ns 7\nf 1/1 4/1 5/1\n";
        let mesh = parse(text).unwrap();
        let fan: Vec<[u32; 3]> = mesh.corner_triangles().take(3).map(|t| t.map(|c| c.position)).collect();
        assert_eq!(fan, vec![[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
        assert_eq!(mesh.smoothing, Some(vec![2, 2, 2, 0, 0, 7]));
    }

    #[test]
    fn errors_name_the_line() {
        let cases = [
            ("v 0 0 0\nv 1 0 0\nf 1 2 3\n", 3, "out of range"),
            ("v 0 0 0\nv 1 0 nan\n", 2, "not a finite number"),
            ("v 0 0 0\nv 1 0 1.#IND\n", 2, "bad number"),
            ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 0 1 2\n", 4, "index 0"),
            ("v 0 0 0\nv 1 0 0\nf 1 2\n", 3, "at least 3"),
            ("v 0 0 0\n", 1, "no faces"),
        ];
        for (text, line, needle) in cases {
            let (l, message) = parse(text).unwrap_err();
            assert_eq!(l, line, "{text}");
            assert!(message.contains(needle), "{message}");
        }
    }

    /// An OBJ text with every statement whose state crosses lines:
    /// relative indices, normals that appear only after some faces,
    /// smoothing groups, materials and libraries, comments, CRLF ends.
    fn stateful_text() -> String {
        let mut text = String::from("mtllib a.mtl\n# start\n");
        for i in 0..60 {
            text += &format!("v {i} {} 0\r\nv {i} 1 {}\nvt 0.{i} 0.5\n", i % 7, i % 3);
            if i == 20 {
                text += "vn 0 0 1\n";
            }
            match i % 9 {
                0 => text += &format!("usemtl m{}\n", i % 4),
                4 => text += &format!("s {}\n", i % 5),
                7 => text += "s off\nmtllib b.mtl\n",
                _ => {}
            }
            if i > 0 {
                text += &format!("f -1/-1/1 -2/-1/1 -3/{}/1 # a quad's half\n", i);
                text += &format!("f {}/1 -1/-1 -2/1 {}/1\n", 2 * i - 1, 2 * i + 2);
            }
        }
        text
    }

    #[test]
    fn chunks_parse_as_one_pass_does() {
        let text = stateful_text();
        let whole = parse_in_chunks(text.as_bytes(), usize::MAX).unwrap();
        assert!(whole.materials.len() == 4 && whole.mesh.smoothing.is_some() && whole.material_libraries.len() > 2);
        let normals = whole.mesh.corner_triangles().filter(|t| t[0].normal != NONE).count();
        assert!(normals > 0 && normals < whole.mesh.triangles.len());
        for size in [1, 7, 64, 500, 4096] {
            let chunked = parse_in_chunks(text.as_bytes(), size).unwrap();
            assert!(split_lines(text.as_bytes(), size).len() > text.len() / (size + 80), "{size}");
            assert_eq!(chunked.mesh, whole.mesh, "{size}");
            assert_eq!(
                (&chunked.materials, &chunked.material_libraries),
                (&whole.materials, &whole.material_libraries)
            );
        }
        // Bytes that are not UTF-8 read as the whole text's replacement.
        let mut bytes = text.replace("usemtl m1", "usemtl m\u{1}1").into_bytes();
        bytes.iter_mut().filter(|b| **b == 1).for_each(|b| *b = 0xff);
        let lossy = parse_document(&String::from_utf8_lossy(&bytes)).unwrap();
        assert!(lossy.materials.iter().any(|m| m.contains('\u{fffd}')));
        for size in [1, 64, 4096] {
            let chunked = parse_in_chunks(&bytes, size).unwrap();
            assert_eq!((chunked.mesh, chunked.materials), (lossy.mesh.clone(), lossy.materials.clone()), "{size}");
        }
        // The bundled edge cases (some of them errors), chunk by chunk.
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../relief-cli/tests/data/obj-edge-cases");
        for entry in std::fs::read_dir(dir).unwrap() {
            let bytes = std::fs::read(entry.unwrap().path()).unwrap();
            let whole = parse_in_chunks(&bytes, usize::MAX).map(|d| (d.mesh, d.materials));
            for size in [1, 16, 256] {
                assert_eq!(parse_in_chunks(&bytes, size).map(|d| (d.mesh, d.materials)), whole, "{size}");
            }
        }
        // An error late in the file names its line whatever the chunks.
        let bad = text.replace("f 79/1 -1/-1 -2/1 82/1", "f 79/1 -1/-1 -2/1 9999/1");
        let line = bad.lines().position(|l| l.contains("9999")).unwrap() + 1;
        for size in [1, 64, usize::MAX] {
            let (l, message) = parse_in_chunks(bad.as_bytes(), size).unwrap_err();
            assert_eq!(l, line, "{size}");
            assert!(message.contains("out of range"), "{message}");
        }
    }

    #[test]
    fn write_then_read_is_exact() {
        let text = "v 0.1 -2.5e-8 3\nv 1 0 0\nv 0 1 0\nvt 0.3 0.7\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1\n";
        let mesh = parse(text).unwrap();
        let mut out = Vec::new();
        write_to(&mut out, &mesh).unwrap();
        let again = parse(std::str::from_utf8(&out).unwrap()).unwrap();
        assert_eq!(again.positions, mesh.positions);
        assert_eq!(again.uvs, mesh.uvs);
        assert_eq!(again.triangles, mesh.triangles);
    }
}
