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

use glam::Vec3;

/// How midpoints of smooth edges are placed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MidpointRule {
    /// The seed's Hermite interpolant (preserves the base mesh's curvature).
    #[default]
    Hermite,
    /// The straight midpoint (a faceted base stays faceted).
    Linear,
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
        _ => (a.position + b.position) * 0.5,
    };
    Frame { position, normal: mean_normal(a.normal, b.normal) }
}

/// The seed's Hermite midpoint.
pub fn hermite(a: Frame, b: Frame) -> Vec3 {
    let e = b.position - a.position;
    let length = e.length();
    let tangent = |n: Vec3| (e - n * e.dot(n)).normalize_or_zero() * length;
    (a.position + b.position) * 0.5 + (tangent(a.normal) - tangent(b.normal)) * 0.125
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
    fn hermite_is_symmetric() {
        let a = Frame { position: Vec3::new(0.1, 0.2, 0.3), normal: Vec3::new(0.0, 0.3, 1.0).normalize() };
        let b = Frame { position: Vec3::new(1.3, -0.2, 0.1), normal: Vec3::new(0.4, 0.0, 1.0).normalize() };
        assert_eq!(hermite(a, b), hermite(b, a));
    }
}
