//! Vertex normals: completing an input mesh's, and the output's.
//!
//! Input: a mesh (positions, triangles; smoothing groups if any).
//! Output: unit normals per corner, angle-weighted (a corner contributes
//! its face's unit normal times its angle there), so that sliver triangles
//! do not skew shading — the seed's "future work" on normals.
//!
//! For input meshes without normals, corners get the angle-weighted normal
//! of the faces around their position that are smooth with them: the same
//! smoothing group (OBJ `s`, 0 = flat), or, when the mesh has no smoothing
//! groups, faces whose normals lie within the crease angle of theirs.

use glam::Vec3;
use rayon::prelude::*;
use rustc_hash::FxHashMap;

use glam::{Mat2, Vec2, Vec4};

use crate::height_map::HeightMap;
use crate::lanes::Lanes3;
use crate::mesh::{Corner, Mesh, Vertices, NONE};
use crate::subdivide::Refined;

/// Unit face normal and the three corner angles of a triangle.
pub fn face_normal_and_angles(p: [Vec3; 3]) -> (Vec3, [f32; 3]) {
    // Edges scaled to about unit size: cross products of coordinates near
    // 1e20 would overflow, near 1e-20 underflow.
    let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
    let scale = e1.abs().max_element().max(e2.abs().max_element());
    if !(scale > 0.0 && scale.is_finite()) {
        return (Vec3::ZERO, [0.0; 3]);
    }
    let inverse = power_of_two_inverse(scale);
    let q = [Vec3::ZERO, e1 * inverse, e2 * inverse];
    let cross = q[1].cross(q[2]);
    // |a x b| at every corner is twice the area: one cross product serves
    // the normal and all three angles.
    let twice_area = cross.length();
    let normal = if twice_area > 0.0 { cross * (1.0 / twice_area) } else { Vec3::ZERO };
    let dots: [f32; 3] = std::array::from_fn(|k| {
        let a = q[(k + 1) % 3] - q[k];
        let b = q[(k + 2) % 3] - q[k];
        a.dot(b)
    });
    let angles = angles3(twice_area, dots);
    (normal, angles)
}

/// `atan2(y, x[k])` for `y >= 0` and a triangle's first two corners, and
/// the third as `pi` less those: the angles between their edges from twice
/// the triangle's area and the edges' dot products, within 4e-7 radians.
/// The third by subtraction saves one `atan2` of three in the lanes of
/// [`corner_terms4`] (normals stage at level 6, `--threads 1`, medians of
/// 7 interleaved runs: 0.231 -> 0.210 s), and its absolute error is the
/// others' (a sliver's tiny angle weighs its face tinily either way);
/// clamped at 0 against rounding below. Written here rather than
/// calling `f32::atan2`: this runs for every output triangle, and the
/// platform's atan2 (a libm call, not inlined) took a third of the normals
/// stage (`relief displace ... --refine uniform --max-level 6` on Suzanne,
/// 4M triangles); a polynomial is also the same on every platform, where
/// libm's last bits are not. The corners are a lane each of [`angle4`]
/// (derivative peer job, callgrind `--threads 1`: 3.63 -> 3.55 G).
#[inline]
fn angles3(y: f32, x: [f32; 3]) -> [f32; 3] {
    let r = angle4(Vec4::splat(y), Vec4::new(x[0], x[1], x[2], 1.0));
    [r.x, r.y, (std::f32::consts::PI - r.x - r.y).max(0.0)]
}

/// `atan2(y, x)` lane by lane for `y >= 0`: every lane does the scalar
/// [`angle`]'s operations (its branches become selects), so the same bits.
#[inline(always)]
fn angle4(y: Vec4, x: Vec4) -> Vec4 {
    use std::f32::consts::{FRAC_PI_2, PI};
    let ax = x.abs();
    let swap = y.cmpgt(ax);
    let (num, den) = (Vec4::select(swap, ax, y), Vec4::select(swap, y, ax));
    let t = num / den;
    let mut r = atan_unit4(t);
    r = Vec4::select(swap, Vec4::splat(FRAC_PI_2) - r, r);
    r = Vec4::select(x.cmplt(Vec4::ZERO), Vec4::splat(PI) - r, r);
    Vec4::select(den.cmpeq(Vec4::ZERO), Vec4::ZERO, r)
}

/// The corner terms of four triangles: corner `k`'s angle-weighted
/// normals (`normal * angle`) in `terms[k]`, a triangle per lane. Kept in
/// lanes to their sums, which read them a coordinate at a time: turned
/// back into points, four triangles' terms took 3 transposes and 36
/// scalar stores.
pub type Terms4 = [Lanes3; 3];

/// [`face_normal_and_angles`] of four triangles, a lane each, as each
/// corner's angle-weighted normal: the same bits, for about the price of
/// one triangle. One triangle's chain of square root and divisions is
/// long, and a loop over triangles overlapped little of the next one's:
/// the function was 13% of the derivative peer job's CPU samples (`perf
/// record`). Each lane does the scalar code's operations (glam's `Vec3`
/// is not SIMD: component by component, in its order); triangles with a
/// coordinate that is not finite, where `max` of a NaN would differ
/// between the two, take the scalar code.
pub fn corner_terms4(p: &[[Vec3; 3]; 4]) -> Terms4 {
    let (p0, p1, p2) = (Lanes3::corner(p, 0), Lanes3::corner(p, 1), Lanes3::corner(p, 2));
    if !Lanes3::all_finite([&p0, &p1, &p2]) {
        let terms = p.each_ref().map(|t| {
            let (n, angles) = face_normal_and_angles(*t);
            angles.map(|a| n * a)
        });
        return std::array::from_fn(|k| Lanes3::corner(&terms, k));
    }
    lane_terms([p0, p1, p2])
}

/// [`corner_terms4`] of the four triangles `triangles` makes of
/// `positions`, gathered coordinate by coordinate straight into lanes.
/// Gathered first into a `[[Vec3; 3]; 4]`, the corners were stored 12
/// bytes at a time and loaded back 16 at a time, across the stores, which
/// the processor cannot forward: normals stage at level 6, medians of
/// interleaved runs, 0.199 -> 0.124 s on 1 thread and 0.106 -> 0.080 s on
/// 2 (the same bits).
#[inline]
pub fn corner_terms4_of(positions: &[Vec3], triangles: &[[Corner; 3]; 4]) -> Terms4 {
    let position = |c: Corner| &positions[c.position as usize];
    // Element by element: `triangles.map(..)` was an outlined call here.
    let corner = |k: usize| {
        let [a, b, c, d] = triangles;
        Lanes3::gather([position(a[k]), position(b[k]), position(c[k]), position(d[k])])
    };
    let (p0, p1, p2) = (corner(0), corner(1), corner(2));
    if !Lanes3::all_finite([&p0, &p1, &p2]) {
        return corner_terms4(&triangles.map(|t| t.map(|c| *position(c))));
    }
    lane_terms([p0, p1, p2])
}

/// The corner terms of four triangles with finite corners in lanes.
/// Always inlined, with [`angle4`] and [`atan_unit4`]: called, it handed
/// its 144 bytes of terms back through the stack, to be copied again
/// (callgrind `--threads 1`, Suzanne uniform level 5: 558.6 -> 552.2 M
/// instructions; level 6 normals on 1 thread, fastest of 9 interleaved
/// runs, 0.109 -> 0.099 s).
#[inline(always)]
fn lane_terms([p0, p1, p2]: [Lanes3; 3]) -> Terms4 {
    let (e1, e2) = (p1.sub(&p0), p2.sub(&p0));
    // Differences of finite coordinates may overflow but are never NaN,
    // and `abs` makes no -0: the vector `max` picks what the scalar one
    // does.
    let scale = e1.abs().max_element().max(e2.abs().max_element());
    let usable = scale.cmpgt(Vec4::ZERO) & scale.cmplt(Vec4::INFINITY);
    let inverse = power_of_two_inverse4(scale);
    let q = [Lanes3::ZERO, e1.scale(inverse), e2.scale(inverse)];
    let cross = q[1].cross(&q[2]);
    let twice_area = cross.dot(&cross).map(f32::sqrt);
    let normal = cross.scale(Vec4::ONE / twice_area).select(twice_area.cmpgt(Vec4::ZERO) & usable);
    let corner = |k: usize| {
        let a = q[(k + 1) % 3].sub(&q[k]);
        let b = q[(k + 2) % 3].sub(&q[k]);
        angle4(twice_area, a.dot(&b))
    };
    // The third angle as `angles3` makes it.
    let (a0, a1) = (corner(0), corner(1));
    let angles = [a0, a1, (Vec4::splat(std::f32::consts::PI) - a0 - a1).max(Vec4::ZERO)];
    angles.map(|angle| normal.scale(Vec4::select(usable, angle, Vec4::ZERO)))
}

/// [`power_of_two_inverse`] lane by lane, and 0 where `scale` is 0 (the
/// lanes are positive or 0, and not NaN): its bit operations on the
/// vector. Lane by lane through an array, it was 5% of the normals'
/// instructions (callgrind, Suzanne uniform level 6).
#[inline(always)]
fn power_of_two_inverse4(scale: Vec4) -> Vec4 {
    let by_lane = || Vec4::from_array(scale.to_array().map(|s| if s > 0.0 { power_of_two_inverse(s) } else { 0.0 }));
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        // SAFETY: SSE2 is part of x86-64 itself: every CPU this code runs
        // on has these instructions (no memory is touched).
        let (exponent, small) = unsafe {
            let exponent = _mm_srli_epi32::<23>(_mm_castps_si128(scale.into()));
            (exponent, _mm_movemask_epi8(_mm_cmplt_epi32(exponent, _mm_set1_epi32(254))))
        };
        // Exponents of 254 and 255 (2^127 and up, infinity), where the
        // scalar code divides: rare, so lane by lane.
        if small != 0xFFFF {
            return by_lane();
        }
        // SAFETY: as above.
        let inverse = unsafe { _mm_castsi128_ps(_mm_slli_epi32::<23>(_mm_sub_epi32(_mm_set1_epi32(254), exponent))) };
        Vec4::select(scale.cmpgt(Vec4::ZERO), Vec4::from(inverse), Vec4::ZERO)
    }
    #[cfg(not(target_arch = "x86_64"))]
    by_lane()
}

/// A power of two near `1 / scale` (`scale` positive and finite): scaling
/// by it is exact and needs no division.
fn power_of_two_inverse(scale: f32) -> f32 {
    let exponent = scale.to_bits() >> 23;
    if exponent < 254 {
        f32::from_bits((254 - exponent) << 23)
    } else {
        1.0 / scale
    }
}

/// One corner of [`angles3`], one branch at a time: the reference its
/// lanes must equal, bit for bit.
#[cfg(test)]
fn angle(y: f32, x: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    let ax = x.abs();
    let (num, den) = if y > ax { (ax, y) } else { (y, ax) };
    if den == 0.0 {
        return 0.0;
    }
    let t = num / den;
    let mut r = atan_unit(t);
    if y > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    r
}

/// [`atan_unit`]'s coefficients, constant term first.
const ATAN_C: [f32; 8] = [
    0.999_999_34,
    -0.333_298_6,
    0.199_465_65,
    -0.139_086_28,
    0.096_421_94,
    -0.055_912_275,
    0.021_862_92,
    -0.004_054_556_6,
];

/// `atan(t)` for `t` in `[0, 1]`: an odd polynomial of degree 15 fitted to
/// minimise the largest error, evaluated by Estrin's scheme (pairs, then
/// pairs of pairs) rather than Horner's: three dependent steps instead of
/// seven, where the normals' lanes waited on each (normals stage at level
/// 6, `--threads 1`, medians of 7 interleaved runs: 0.206 -> 0.195 s). Its
/// largest error in `f32` is 1.9e-7 (Horner's 1.5e-7), over 10^7 points.
#[cfg(test)]
fn atan_unit(t: f32) -> f32 {
    let c = ATAN_C;
    let s = t * t;
    let s2 = s * s;
    let s4 = s2 * s2;
    let q = [c[0] + c[1] * s, c[2] + c[3] * s, c[4] + c[5] * s, c[6] + c[7] * s];
    let p = (q[0] + q[1] * s2) + (q[2] + q[3] * s2) * s4;
    p * t
}

/// [`atan_unit`] lane by lane (the same operations in each).
#[inline(always)]
fn atan_unit4(t: Vec4) -> Vec4 {
    let c = ATAN_C.map(Vec4::splat);
    let s = t * t;
    let s2 = s * s;
    let s4 = s2 * s2;
    let q = [c[0] + c[1] * s, c[2] + c[3] * s, c[4] + c[5] * s, c[6] + c[7] * s];
    let p = (q[0] + q[1] * s2) + (q[2] + q[3] * s2) * s4;
    p * t
}

/// Gives every corner without a normal one, from smoothing groups when the
/// mesh has them, else from `crease_angle` (radians). Corners that have
/// normals keep them. Normals are deduplicated by value.
pub fn complete(mesh: &mut Mesh, crease_angle: f32) {
    if mesh.has_normals() {
        return;
    }
    let faces: Vec<(Vec3, [f32; 3])> = mesh
        .par_corner_triangles()
        .map(|t| face_normal_and_angles(t.map(|c| mesh.positions[c.position as usize])))
        .collect();
    let around = corners_around_positions(mesh);
    let cos_crease = crease_angle.cos();
    let smooth = |a: usize, b: usize| match &mesh.smoothing {
        Some(groups) => a == b || (groups[a] != 0 && groups[a] == groups[b]),
        None => a == b || faces[a].0.dot(faces[b].0) >= cos_crease,
    };
    let mut index: FxHashMap<[u32; 3], u32> = FxHashMap::default();
    let mut normals = std::mem::take(&mut mesh.normals);
    let mut triangles: Vec<[Corner; 3]> = mesh.corner_triangles().collect();
    for (t, tri) in triangles.iter_mut().enumerate() {
        for corner in tri {
            if corner.normal != NONE && (corner.normal as usize) < normals.len() {
                continue;
            }
            let mut sum = Vec3::ZERO;
            for &(u, j) in &around[corner.position as usize] {
                if smooth(t, u as usize) {
                    sum += faces[u as usize].0 * faces[u as usize].1[j as usize];
                }
            }
            let n = sum.normalize_or_zero();
            let id = *index.entry(n.to_array().map(f32::to_bits)).or_insert_with(|| {
                normals.push(n);
                normals.len() as u32 - 1
            });
            corner.normal = id;
        }
    }
    mesh.normals = normals;
    mesh.set_corners(&triangles);
}

/// For each position, the (triangle, corner) pairs that use it.
fn corners_around_positions(mesh: &Mesh) -> Vec<Vec<(u32, u8)>> {
    let mut around = vec![Vec::new(); mesh.positions.len()];
    for (t, tri) in mesh.corner_triangles().enumerate() {
        for (k, c) in tri.iter().enumerate() {
            around[c.position as usize].push((t as u32, k as u8));
        }
    }
    around
}

/// Output normals: for `slots` normal slots, the normalised angle-weighted
/// sum of the faces whose corners use each slot. Deterministic whatever the
/// thread count: per-corner terms are computed in parallel, then summed in
/// triangle order.
/// `vertices` and `triangles` are a mesh's ([`Mesh::vertex_table`]).
pub fn angle_weighted(positions: &[Vec3], vertices: Vertices, triangles: &[[u32; 3]], slots: usize) -> Vec<Vec3> {
    angle_weighted_into(positions, vertices, triangles, vec![Vec3::ZERO; slots])
}

/// [`angle_weighted`] summed in `buffer`, which holds one value per normal
/// slot and is overwritten: the pipeline passes the displacement
/// directions, done with by then, whose pages are already the process's
/// (a new array's are faulted in at ~2.5 us each here).
pub fn angle_weighted_into(
    positions: &[Vec3],
    vertices: Vertices,
    triangles: &[[u32; 3]],
    mut buffer: Vec<Vec3>,
) -> Vec<Vec3> {
    buffer.par_iter_mut().for_each(|s| *s = Vec3::ZERO);
    angle_weighted_onto(positions, vertices, triangles, buffer)
}

/// [`angle_weighted_into`] a buffer of zeros, one per normal slot (the
/// pipeline's comes from [`crate::displace::displace_taking_directions`]).
pub fn angle_weighted_onto(
    positions: &[Vec3],
    vertices: Vertices,
    triangles: &[[u32; 3]],
    zeros: Vec<Vec3>,
) -> Vec<Vec3> {
    let last = triangles.len().saturating_sub(1);
    accumulate(triangles.len(), zeros, |first, out, slots| {
        // Each corner read once, for its term's position and its slot. A
        // last group short of four repeats the mesh's last triangle in
        // the lanes past its end, whose terms are not summed.
        for ((terms, slot), t) in out.iter_mut().zip(slots).zip((first..).step_by(4)) {
            let four: [[Corner; 3]; 4] = std::array::from_fn(|i| vertices.corners(&triangles[(t + i).min(last)]));
            *terms = corner_terms4_of(positions, &four);
            *slot = four.map(|c| c.map(|c| c.normal));
        }
    })
}

/// Triangles whose corner terms are computed at once (in parallel) before
/// they are summed: a bounded buffer, where one term per triangle of a
/// 50M-triangle mesh took 1.7 GB at the run's peak.
const CHUNK: usize = 1 << 16;

/// Triangles whose corner terms one task computes (a multiple of four,
/// the triangles of a group of terms).
const GROUP: usize = 256;

/// Per normal slot, the normalised sum of the corner terms over the
/// corners using it: `fill(first, terms, slots)` writes the terms of
/// triangles `first..first + 4 * terms.len()`, four to a group, and their
/// corners' normal slots (`triangles` in all; lanes past the last are
/// not summed). Terms are computed in parallel chunk by chunk and summed
/// in triangle order, so the result does not depend on the thread count.
/// A chunk is summed (serially) while the next one's terms are computed:
/// one after the other, the sums left a core idle (criterion normals 42.9
/// -> 36.1 ms; peer job 0.097 -> 0.088 s). `sums` comes zeroed, one per
/// slot.
fn accumulate(
    triangles: usize,
    mut sums: Vec<Vec3>,
    fill: impl Fn(usize, &mut [Terms4], &mut [[[u32; 3]; 4]]) + Sync,
) -> Vec<Vec3> {
    let mut terms: [Vec<Terms4>; 2] = Default::default();
    // Each corner's normal slot, found beside its term: looked up through
    // the vertices in the serial sums, it was a third of their time
    // (level 6 on Suzanne, 1 thread: normals 0.100 -> 0.117-0.132 s).
    let mut slots: [Vec<[[u32; 3]; 4]>; 2] = Default::default();
    // The triangles of the chunk whose terms are in `terms[1]`, not
    // summed yet.
    let mut waiting = 0..0;
    // Each chunk's triangles, then none, for the last chunk's sums.
    let chunks = (0..triangles).step_by(CHUNK).map(|s| s..(s + CHUNK).min(triangles)).chain(std::iter::once(0..0));
    for chunk in chunks {
        let ([next, ready], [next_slots, ready_slots]) = (&mut terms, &mut slots);
        rayon::join(
            || {
                let (full, part) = (waiting.len() / 4, waiting.len() % 4);
                for (slot, term) in ready_slots.iter().zip(ready.iter()).take(full) {
                    add_group(&mut sums, slot, term, 4);
                }
                if part > 0 {
                    add_group(&mut sums, &ready_slots[full], &ready[full], part);
                }
            },
            || {
                // Every term and slot is written: the buffers' last
                // contents are kept rather than cleared (a memset of 2 MiB
                // a chunk).
                let groups = chunk.len().div_ceil(4);
                next.resize(groups, [Lanes3::ZERO; 3]);
                next_slots.resize(groups, [[0; 3]; 4]);
                let tasks = next.par_chunks_mut(GROUP / 4).zip(next_slots.par_chunks_mut(GROUP / 4));
                tasks.enumerate().for_each(|(g, (out, slots))| fill(chunk.start + g * GROUP, out, slots));
            },
        );
        waiting = chunk;
        terms.swap(0, 1);
        slots.swap(0, 1);
    }
    sums.par_iter_mut().for_each(|n| *n = n.normalize_or(Vec3::Z));
    sums
}

/// Adds the terms of a group's first `lanes` triangles to their slots'
/// sums, in triangle order.
#[inline(always)]
fn add_group(sums: &mut [Vec3], slots: &[[u32; 3]; 4], terms: &Terms4, lanes: usize) {
    for (lane, slot) in slots.iter().enumerate().take(lanes) {
        for (k, &s) in slot.iter().enumerate() {
            sums[s as usize] += terms[k].lane(lane);
        }
    }
}

/// Output normals from the map's gradient: at each corner, the normal of
/// `X = P + strength * h * N` with `P_u`, `P_v` the base triangle's UV
/// tangents (made orthogonal to the corner's base normal `N`) and `h_u`,
/// `h_v` central differences half a texel wide; each normal slot takes the
/// normalised mean of its corners' normals, so normals stay smooth within
/// smoothing groups and split at creases.
pub fn analytic(base: &Mesh, refined: &Refined, map: &HeightMap, strength: f32) -> Vec<Vec3> {
    let frames: Vec<Option<[Vec3; 2]>> = base.par_corner_triangles().map(|t| uv_tangents(base, &t)).collect();
    let (du, dv) = (0.5 / map.width as f32, 0.5 / map.height as f32);
    let base_triangles = refined.base_triangles();
    let term = |t: usize| {
        let base_triangle = base_triangles[t] as usize;
        refined.corners(t).map(|c| {
            let n = refined.normals[c.normal as usize];
            let Some([pu, pv]) = frames[base_triangle] else {
                return n;
            };
            let uv = refined.uvs[c.uv as usize];
            let hu = (map.sample(uv + Vec2::new(du, 0.0)) - map.sample(uv - Vec2::new(du, 0.0))) / (2.0 * du);
            let hv = (map.sample(uv + Vec2::new(0.0, dv)) - map.sample(uv - Vec2::new(0.0, dv))) / (2.0 * dv);
            let xu = pu - n * pu.dot(n) + n * (strength * hu);
            let xv = pv - n * pv.dot(n) + n * (strength * hv);
            let m = xu.cross(xv).normalize_or(n);
            // Mirrored UVs turn the cross product around.
            if m.dot(n) < 0.0 {
                -m
            } else {
                m
            }
        })
    };
    let count = refined.triangles.len();
    let fill = |first: usize, out: &mut [Terms4], slots: &mut [[[u32; 3]; 4]]| {
        for ((o, s), t) in out.iter_mut().zip(slots).zip((first..).step_by(4)) {
            let lanes = (count - t).min(4);
            let terms: [[Vec3; 3]; 4] = std::array::from_fn(|i| if i < lanes { term(t + i) } else { [Vec3::ZERO; 3] });
            *o = std::array::from_fn(|k| Lanes3::corner(&terms, k));
            *s = std::array::from_fn(|i| if i < lanes { refined.corners(t + i).map(|c| c.normal) } else { [0; 3] });
        }
    };
    accumulate(refined.triangles.len(), vec![Vec3::ZERO; refined.normals.len()], fill)
}

/// `dP/du` and `dP/dv` of a base triangle, `None` when its UVs are degenerate.
fn uv_tangents(mesh: &Mesh, tri: &[Corner; 3]) -> Option<[Vec3; 2]> {
    let [p0, p1, p2] = tri.map(|c| mesh.positions[c.position as usize]);
    let [t0, t1, t2] = tri.map(|c| mesh.uvs[c.uv as usize]);
    let d = Mat2::from_cols(t1 - t0, t2 - t0);
    if d.determinant().abs() < 1e-20 {
        return None;
    }
    let inv = d.inverse();
    // [P_u P_v] = [e1 e2] D^-1, column by column.
    let (e1, e2) = (p1 - p0, p2 - p0);
    let pu = e1 * inv.x_axis.x + e2 * inv.x_axis.y;
    let pv = e1 * inv.y_axis.x + e2 * inv.y_axis.y;
    Some([pu, pv])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_lane_angles_are_the_scalar_ones_bit_for_bit() {
        let mut rng = crate::synthetic::TestRandom(7);
        let mut random = || rng.unit();
        let mut cases = vec![(0.0, [0.0, -0.0, 1.0]), (1.0, [0.0, -1.0, 1.0]), (2.0, [2.0, -2.0, 1e-30])];
        for _ in 0..20_000 {
            let y = random() * 4.0;
            cases.push((y, [random() * 8.0 - 4.0, random() * 8.0 - 4.0, (random() - 0.5) * 1e-3]));
        }
        for (y, x) in cases {
            let lanes = angles3(y, x);
            let (a, b) = (angle(y, x[0]), angle(y, x[1]));
            let third = (std::f32::consts::PI - a - b).max(0.0);
            for (k, want) in [a, b, third].into_iter().enumerate() {
                assert_eq!(lanes[k].to_bits(), want.to_bits(), "{y} {}", x[k]);
            }
        }
    }

    #[test]
    fn four_lane_terms_are_the_scalar_ones_bit_for_bit() {
        let bits = |t: [Vec3; 3]| t.map(|v| v.to_array().map(f32::to_bits));
        for group in crate::lanes::test_groups() {
            // The same triangles gathered from a position array too.
            let positions: Vec<Vec3> = group.iter().flatten().copied().collect();
            let corners: [[Corner; 3]; 4] =
                std::array::from_fn(|t| std::array::from_fn(|k| Corner::new((t * 3 + k) as u32, 0, 0)));
            // Each triangle's terms out of the lanes.
            let points = |terms: Terms4| -> [[Vec3; 3]; 4] { std::array::from_fn(|i| terms.map(|k| k.lane(i))) };
            let gathered = points(corner_terms4_of(&positions, &corners));
            for ((t, lane), other) in group.iter().zip(points(corner_terms4(&group))).zip(gathered) {
                let (n, angles) = face_normal_and_angles(*t);
                assert_eq!(bits(lane), bits(angles.map(|a| n * a)), "{t:?}");
                assert_eq!(bits(other), bits(lane), "{t:?}");
            }
        }
    }

    #[test]
    fn corner_angles_follow_atan2_and_sum_to_pi() {
        // Every quadrant the folds cover, zero and a right angle included.
        for (y, x) in
            [(0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (0.3, 2.0), (2.0, 0.3), (0.3, -2.0), (2.0, -0.3), (1e-6, 1.0)]
        {
            assert!((angle(y, x) - f32::atan2(y, x)).abs() < 3e-7, "{y} {x}");
        }
        for k in 0..=1000 {
            let t = k as f32 / 1000.0;
            assert!((atan_unit(t) - t.atan()).abs() < 2e-7, "{t}");
        }
        let p = [Vec3::ZERO, Vec3::new(3.0, 0.1, 0.0), Vec3::new(-0.5, 2.0, 0.2)];
        let (n, a) = face_normal_and_angles(p);
        assert!((a.iter().sum::<f32>() - std::f32::consts::PI).abs() < 1e-6);
        assert!((n.length() - 1.0).abs() < 1e-6 && n.dot(p[1]).abs() < 1e-5 && n.dot(p[2]).abs() < 1e-5);
        assert_eq!(face_normal_and_angles([Vec3::ONE; 3]), (Vec3::ZERO, [0.0; 3]));
        // Far from unit size, the same normal and angles.
        for scale in [1e-30, 1e30, 3e38 / 4.0] {
            let (m, b) = face_normal_and_angles(p.map(|q| q * scale));
            assert!((m - n).length() < 1e-6 && (0..3).all(|k| (a[k] - b[k]).abs() < 1e-6), "{scale}");
        }
        for scale in [1e-30, 0.7, 1.0, 5.0, 1e30, 3e38] {
            let q = scale * power_of_two_inverse(scale);
            assert!((0.5..=2.0).contains(&q), "{scale}: {q}");
        }
    }
    use glam::Vec2;

    /// Two triangles folded 90 degrees along the x axis.
    fn fold(smoothing: Option<Vec<u32>>) -> Mesh {
        Mesh {
            positions: vec![
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
                Vec3::new(0.0, 0.0, 1.0),
            ],
            uvs: vec![Vec2::ZERO],
            smoothing,
            ..Mesh::default()
        }
        .with_corners(&[[0, 1, 2].map(|p| Corner::new(p, 0, NONE)), [1, 0, 3].map(|p| Corner::new(p, 0, NONE))])
    }

    #[test]
    fn crease_angle_splits_sharp_folds() {
        let mut sharp = fold(None);
        complete(&mut sharp, 30f32.to_radians());
        // Each face's corners keep its normal (up to rounding: the
        // normals are deduplicated by value, and a corner's angle weight
        // can leave the last bit apart).
        let faces = [Vec3::Z, Vec3::Y];
        for (tri, face) in sharp.corner_triangles().zip(faces) {
            assert!(tri.iter().all(|c| (sharp.normals[c.normal as usize] - face).length() < 1e-6), "{sharp:?}");
        }
        let mut smooth = fold(None);
        complete(&mut smooth, 100f32.to_radians());
        // The shared corners average the two faces; the others keep theirs.
        let shared = smooth.normals[smooth.corners(0)[0].normal as usize];
        assert!((shared - Vec3::new(0.0, 1.0, 1.0).normalize()).length() < 1e-6);
    }

    #[test]
    fn smoothing_groups_decide_when_present() {
        let mut same = fold(Some(vec![1, 1]));
        complete(&mut same, 0.0);
        assert_eq!(same.corners(0)[0].normal, same.corners(1)[1].normal);
        let mut off = fold(Some(vec![0, 0]));
        complete(&mut off, std::f32::consts::PI);
        assert_ne!(off.corners(0)[0].normal, off.corners(1)[1].normal);
    }

    #[test]
    fn chunked_lane_sums_are_the_plain_sums_in_triangle_order() {
        // Over two chunks and a last group short of four, with listed
        // vertices and ones made by rule, several slots per position.
        let mut rng = crate::synthetic::TestRandom(5);
        let positions: Vec<Vec3> = (0..3000).map(|_| Vec3::new(rng.unit(), rng.unit(), rng.unit() * 0.1)).collect();
        let listed: Vec<Corner> = (0..2000).map(|v| Corner::new(v % 1500, 0, v)).collect();
        let next = Corner::new(1500, 0, 2000);
        let vertices = Vertices { listed: &listed, next };
        let random = std::iter::repeat_with(|| [0; 3].map(|_| rng.below(3500)));
        let triangles: Vec<[u32; 3]> = random.filter(|t| t[0] != t[1]).take(CHUNK + 7).collect();
        assert!(triangles.len() > CHUNK && !triangles.len().is_multiple_of(4), "{}", triangles.len());
        let slots = 3500;
        let mut want = vec![Vec3::ZERO; slots];
        for tri in &triangles {
            let corners = vertices.corners(tri);
            let (n, angles) = face_normal_and_angles(corners.map(|c| positions[c.position as usize]));
            for (c, a) in corners.iter().zip(angles) {
                want[c.normal as usize] += n * a;
            }
        }
        let want: Vec<Vec3> = want.into_iter().map(|n| n.normalize_or(Vec3::Z)).collect();
        let got = angle_weighted(&positions, vertices, &triangles, slots);
        let bits = |v: &[Vec3]| v.iter().map(|n| n.to_array().map(f32::to_bits)).collect::<Vec<_>>();
        assert_eq!(bits(&got), bits(&want));
    }

    #[test]
    fn angle_weights_ignore_triangle_size() {
        // A vertex shared by a tiny and a huge triangle at the same angle,
        // in two perpendicular planes: the normal is their exact bisector.
        let positions = vec![
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.0, -100.0),
            Vec3::new(100.0, 0.0, 0.0),
        ];
        let vertices: Vec<Corner> = (0..5).map(|p| Corner::new(p, 0, 0)).collect();
        let n = angle_weighted(&positions, Vertices::listed(&vertices), &[[0, 1, 2], [0, 4, 3]], 1)[0];
        assert!((n - Vec3::new(0.0, 1.0, 1.0).normalize()).length() < 1e-6);
    }
}
