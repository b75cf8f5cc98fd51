//! Where a new vertex goes when an edge is split (the seed's "Preserving
//! Curvature").
//!
//! Input: the edge's two endpoints with unit normals, and whether the edge
//! is smooth. Output: the midpoint's position and normal.
//!
//! Smooth edges take the seed's cubic Hermite curve (DESIGN.md): tangents
//! `t_i` are the edge vector minus its component along `n_i`, rescaled to
//! the edge's length, and the midpoint is `(p0 + p1) / 2 + (t0 - t1) / 8`.
//! Crease and boundary edges, and the `linear` rule, take the straight
//! midpoint. The normal is always the normalised mean. Both rules are
//! symmetric in the endpoints, so the two faces of an edge agree on it.

use glam::{Vec3, Vec4};

use crate::lanes::Lanes3;

/// How midpoints of smooth edges are placed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MidpointRule {
    /// The seed's Hermite interpolant (preserves the base mesh's curvature).
    #[default]
    Hermite,
    /// The straight midpoint (a faceted base stays faceted).
    Linear,
    /// PN triangles (Vlachos et al. 2001): each base triangle is a cubic
    /// Bezier patch from its corner positions and normals, with quadratic
    /// normals; a smooth edge's curve depends only on its two ends, so
    /// neighbours agree on it. Crease and boundary sides stay straight.
    Pn,
    /// The modified Butterfly scheme ([`crate::butterfly`]): interpolating
    /// subdivision whose stencil reaches the edge's neighbours; vertices
    /// land where uniform Butterfly subdivision would put them.
    Butterfly,
}

/// A vertex's position and unit normal.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Frame {
    pub position: Vec3,
    pub normal: Vec3,
}

/// The midpoint of the edge `a`-`b`; `smooth` says whether the edge is.
pub fn split(rule: MidpointRule, smooth: bool, a: Frame, b: Frame) -> Frame {
    let position = match (rule, smooth) {
        (MidpointRule::Hermite, true) => hermite(a, b),
        (MidpointRule::Pn, true) => return pn_edge(a, b, 0.5),
        _ => (a.position + b.position) * 0.5,
    };
    Frame { position, normal: mean_normal(a.normal, b.normal) }
}

/// [`split`] of four smooth edges under `rule` (Hermite or linear), an
/// edge per lane of [`Lanes3`]: the same bits as `split(rule, true, a[i],
/// b[i])`, each lane doing its operations. Uniform subdivision makes most
/// of its vertices so: the scalar Hermite midpoint is a chain of three
/// divisions and three square roots, and the mean normal another, which
/// one vertex after the other barely overlapped (Hermite and `split` were
/// 9% of the CPU samples of Suzanne at level 6). Edges with a coordinate
/// that is not finite take the scalar code, as do the other rules. The
/// ends are read where they lie, coordinate by coordinate into lanes:
/// copied together first, they were loaded back across the copy's stores
/// (level 6 subdivide, 1 thread, medians of 7 interleaved runs: 0.289
/// -> 0.241 s).
pub fn split4(rule: MidpointRule, a: [&Frame; 4], b: [&Frame; 4]) -> [Frame; 4] {
    let positions = |f: &[&Frame; 4]| Lanes3::gather(f.map(|f| &f.position));
    let normals = |f: &[&Frame; 4]| Lanes3::gather(f.map(|f| &f.normal));
    let (pa, pb, na, nb) = (positions(&a), positions(&b), normals(&a), normals(&b));
    let finite = Lanes3::all_finite([&pa, &pb, &na, &nb]);
    if !finite || !matches!(rule, MidpointRule::Hermite | MidpointRule::Linear) {
        return std::array::from_fn(|i| split(rule, true, *a[i], *b[i]));
    }
    let mid = pa.add(&pb).scale(Vec4::splat(0.5));
    let position = match rule {
        MidpointRule::Hermite => {
            let e = pb.sub(&pa);
            // Finite corners: `e` may overflow but is never NaN, so the
            // vector `max` picks what the scalar one does.
            let scale = e.abs().max_element();
            let usable = scale.cmpgt(Vec4::ZERO) & scale.cmplt(Vec4::INFINITY);
            let unit = e.divide(scale);
            let length = unit.dot(&unit).map(f32::sqrt);
            let tangent = |n: &Lanes3| unit.sub(&n.scale(unit.dot(n))).normalize_or(&Lanes3::ZERO).scale(length);
            let curve = mid.add(&tangent(&na).sub(&tangent(&nb)).scale(Vec4::splat(0.125) * scale));
            curve.select_or(usable, &mid)
        }
        _ => mid,
    };
    let normal = na.add(&nb).normalize_or(&na);
    let (position, normal) = (position.to_points(), normal.to_points());
    std::array::from_fn(|i| Frame { position: position[i], normal: normal[i] })
}

/// The seed's Hermite midpoint.
pub fn hermite(a: Frame, b: Frame) -> Vec3 {
    // Worked on the edge scaled to unit size, so that lengths of edges near
    // 1e20 or 1e-20 neither overflow nor underflow (and both ends agree).
    let e = b.position - a.position;
    let scale = e.abs().max_element();
    if !(scale > 0.0 && scale.is_finite()) {
        return (a.position + b.position) * 0.5;
    }
    let unit = e / scale;
    let length = unit.length();
    let tangent = |n: Vec3| (unit - n * unit.dot(n)).normalize_or_zero() * length;
    (a.position + b.position) * 0.5 + (tangent(a.normal) - tangent(b.normal)) * (0.125 * scale)
}

/// The point at `t` along the PN curve of a smooth edge `a`-`b`, with its
/// quadratic normal: the patch of either face, restricted to the edge.
pub fn pn_edge(a: Frame, b: Frame, t: f32) -> Frame {
    let (c0, c1) = (pn_control(a, b), pn_control(b, a));
    let s = 1.0 - t;
    let position =
        a.position * (s * s * s) + c0 * (3.0 * s * s * t) + c1 * (3.0 * s * t * t) + b.position * (t * t * t);
    let mid = pn_normal(a, b);
    let normal = (a.normal * (s * s) + mid * (s * t) + b.normal * (t * t)).normalize_or(a.normal);
    Frame { position, normal }
}

/// The edge control point next to `a` on edge `a`-`b`: a third of the way,
/// projected onto `a`'s tangent plane.
fn pn_control(a: Frame, b: Frame) -> Vec3 {
    let w = (b.position - a.position).dot(a.normal);
    (a.position * 2.0 + b.position - a.normal * w) / 3.0
}

/// The mid-edge coefficient of PN's quadratic normals: the mean normal
/// reflected in the plane perpendicular to the edge.
fn pn_normal(a: Frame, b: Frame) -> Vec3 {
    let e = b.position - a.position;
    let sum = a.normal + b.normal;
    let v = 2.0 * e.dot(sum) / e.length_squared().max(f32::MIN_POSITIVE);
    (sum - e * v).normalize_or(mean_normal(a.normal, b.normal))
}

/// A PN triangle over a base triangle; sides that are not smooth get
/// straight control points, so they match the straight edge vertices.
#[derive(Clone, Debug)]
pub struct PnPatch {
    corners: [Frame; 3],
    /// Per side `k` (corner `k` to `k + 1`): the control points next to
    /// corner `k` and next to corner `k + 1`, and the mid-edge normal.
    sides: [(Vec3, Vec3, Vec3); 3],
    centre: Vec3,
}

impl PnPatch {
    /// The patch of corners `f`; `smooth[k]` says whether side `k` is.
    pub fn new(f: [Frame; 3], smooth: [bool; 3]) -> Self {
        let sides: [(Vec3, Vec3, Vec3); 3] = std::array::from_fn(|k| {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            if smooth[k] {
                (pn_control(a, b), pn_control(b, a), pn_normal(a, b))
            } else {
                let straight = |p: Vec3, q: Vec3| (p * 2.0 + q) / 3.0;
                (straight(a.position, b.position), straight(b.position, a.position), mean_normal(a.normal, b.normal))
            }
        });
        let e = sides.iter().map(|s| s.0 + s.1).sum::<Vec3>() / 6.0;
        let v = (f[0].position + f[1].position + f[2].position) / 3.0;
        PnPatch { corners: f, sides, centre: e + (e - v) * 0.5 }
    }

    /// The patch's point and normal at barycentric weights `w`.
    pub fn eval(&self, w: [f32; 3]) -> Frame {
        let mut position = self.centre * (6.0 * w[0] * w[1] * w[2]);
        let mut normal = Vec3::ZERO;
        for k in 0..3 {
            let (i, j) = (k, (k + 1) % 3);
            let (near_i, near_j, n) = self.sides[k];
            position += self.corners[i].position * w[i].powi(3);
            position += near_i * (3.0 * w[i] * w[i] * w[j]) + near_j * (3.0 * w[i] * w[j] * w[j]);
            normal += self.corners[i].normal * (w[i] * w[i]) + n * (w[i] * w[j]);
        }
        Frame { position, normal: normal.normalize_or(self.corners[0].normal) }
    }
}

/// The normalised mean of two unit normals (the first if they cancel).
pub fn mean_normal(a: Vec3, b: Vec3) -> Vec3 {
    (a + b).normalize_or(a)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn on_circle(angle: f32) -> Frame {
        let n = Vec3::new(angle.cos(), angle.sin(), 0.0);
        Frame { position: n, normal: n }
    }

    #[test]
    fn four_lane_splits_are_the_scalar_ones_bit_for_bit() {
        let mut rng = crate::synthetic::TestRandom(5);
        let mut random = || rng.unit() - 0.5;
        let mut frames = Vec::new();
        for i in 0..40_000 {
            let scale = [1.0, 1e-3, 1e4, 1e-30, 1e30, 3e38][i % 6];
            let position = Vec3::new(random(), random(), random()) * scale;
            let normal = Vec3::new(random(), random(), random()).normalize_or(Vec3::Z);
            frames.push(Frame { position, normal });
        }
        // Repeated ends, opposite normals, a normal along the edge, zero
        // normals, and coordinates that are not numbers.
        let n = frames.len();
        for i in (0..n).step_by(53) {
            let (a, b) = (frames[i], frames[(i + 1) % n]);
            let special = match i % 5 {
                0 => a,
                1 => Frame { position: b.position, normal: -a.normal },
                2 => Frame { position: b.position, normal: (b.position - a.position).normalize_or(Vec3::X) },
                3 => Frame { position: b.position, normal: Vec3::ZERO },
                _ => Frame { position: Vec3::new(f32::NAN, 0.0, f32::INFINITY), normal: b.normal },
            };
            frames[(i + 1) % n] = special;
        }
        let bits = |f: Frame| [f.position, f.normal].map(|v| v.to_array().map(f32::to_bits));
        for rule in [MidpointRule::Hermite, MidpointRule::Linear, MidpointRule::Pn] {
            for g in frames.chunks_exact(8) {
                let (a, b) = (std::array::from_fn(|i| &g[2 * i]), std::array::from_fn(|i| &g[2 * i + 1]));
                for (i, lane) in split4(rule, a, b).into_iter().enumerate() {
                    assert_eq!(bits(lane), bits(split(rule, true, *a[i], *b[i])), "{rule:?} {:?} {:?}", a[i], b[i]);
                }
            }
        }
    }

    #[test]
    fn hermite_midpoint_on_a_circular_arc() {
        // Endpoints at +-theta on the unit circle with radial normals: the
        // tangents are 2 sin(theta) (+-sin, cos), so the midpoint is
        // (cos theta + sin^2 theta / 2, 0): within theta^4 / 8 of the arc.
        for degrees in [5.0f32, 15.0, 30.0] {
            let theta = degrees.to_radians();
            let m = split(MidpointRule::Hermite, true, on_circle(-theta), on_circle(theta));
            let expected = theta.cos() + theta.sin().powi(2) / 2.0;
            assert!((m.position.x - expected).abs() < 1e-6, "{degrees}");
            assert!(m.position.y.abs() < 1e-6);
            assert!((1.0 - m.position.length()).abs() < theta.powi(4) / 8.0 * 1.05);
            assert!((m.normal - Vec3::X).length() < 1e-6);
        }
    }

    #[test]
    fn creases_and_linear_rule_take_the_straight_midpoint() {
        let (a, b) = (on_circle(-0.5), on_circle(0.5));
        let straight = (a.position + b.position) * 0.5;
        assert_eq!(split(MidpointRule::Hermite, false, a, b).position, straight);
        assert_eq!(split(MidpointRule::Linear, true, a, b).position, straight);
    }

    #[test]
    fn pn_midpoint_on_a_circular_arc_and_its_patch_agree() {
        for degrees in [5.0f32, 15.0, 30.0] {
            let theta = degrees.to_radians();
            let (a, b) = (on_circle(-theta), on_circle(theta));
            let m = pn_edge(a, b, 0.5);
            // Control points (2 p0 + p1 + 2 sin^2 n0) / 3 put the midpoint at
            // x = cos + sin^2 cos / 2: within 3 theta^4 / 8 of the arc.
            let expected = theta.cos() + theta.sin().powi(2) * theta.cos() / 2.0;
            assert!((m.position.x - expected).abs() < 1e-6, "{degrees}: {}", m.position);
            assert!((1.0 - m.position.length()).abs() < 3.0 * theta.powi(4) / 8.0 * 1.05);
            assert!((m.normal - Vec3::X).length() < 1e-5);
            // The patch restricted to a smooth side is the edge's curve.
            let c = Frame {
                position: Vec3::new(theta.cos(), 0.0, theta.sin()),
                normal: Vec3::new(theta.cos(), 0.0, theta.sin()),
            };
            let patch = PnPatch::new([a, b, c], [true; 3]);
            let on_side = patch.eval([0.75, 0.25, 0.0]);
            let curve = pn_edge(a, b, 0.25);
            assert!((on_side.position - curve.position).length() < 1e-6);
            assert!((on_side.normal - curve.normal).length() < 1e-5);
            assert!((patch.eval([0.0, 0.0, 1.0]).position - c.position).length() < 1e-6);
        }
    }

    #[test]
    fn pn_keeps_a_plane_flat() {
        let f = |x: f32, y: f32| Frame { position: Vec3::new(x, y, 0.0), normal: Vec3::Z };
        let patch = PnPatch::new([f(0.0, 0.0), f(1.0, 0.0), f(0.0, 1.0)], [true, false, true]);
        let p = patch.eval([0.2, 0.3, 0.5]);
        assert!((p.position - Vec3::new(0.3, 0.5, 0.0)).length() < 1e-6);
        assert_eq!(p.normal, Vec3::Z);
    }

    #[test]
    fn hermite_is_symmetric() {
        let a = Frame { position: Vec3::new(0.1, 0.2, 0.3), normal: Vec3::new(0.0, 0.3, 1.0).normalize() };
        let b = Frame { position: Vec3::new(1.3, -0.2, 0.1), normal: Vec3::new(0.4, 0.0, 1.0).normalize() };
        assert_eq!(hermite(a, b), hermite(b, a));
    }
}
