//! Four 3D points in the lanes of three SIMD vectors, for per-triangle
//! measures whose scalar code is one long chain of square roots and
//! divisions: computed for four triangles at once, a lane each, they cost
//! about what one did.
//!
//! Input and output: points and `Vec4`s of per-lane values. Invariant:
//! every operation is glam's `Vec3` one, component by component in its
//! order (glam's `Vec3` is not SIMD), so a lane holds the bits the scalar
//! code computes for its point; callers keep NaN inputs, where vector and
//! scalar `max` differ, on the scalar code.

use glam::{Mat4, Vec3, Vec4};

/// Three coordinates of four points, a point per lane.
#[derive(Clone, Copy)]
pub struct Lanes3 {
    pub x: Vec4,
    pub y: Vec4,
    pub z: Vec4,
}

impl Lanes3 {
    pub const ZERO: Lanes3 = Lanes3 { x: Vec4::ZERO, y: Vec4::ZERO, z: Vec4::ZERO };

    pub fn add(&self, o: &Lanes3) -> Lanes3 {
        Lanes3 { x: self.x + o.x, y: self.y + o.y, z: self.z + o.z }
    }

    pub fn sub(&self, o: &Lanes3) -> Lanes3 {
        Lanes3 { x: self.x - o.x, y: self.y - o.y, z: self.z - o.z }
    }

    pub fn scale(&self, s: Vec4) -> Lanes3 {
        Lanes3 { x: self.x * s, y: self.y * s, z: self.z * s }
    }

    pub fn divide(&self, s: Vec4) -> Lanes3 {
        Lanes3 { x: self.x / s, y: self.y / s, z: self.z / s }
    }

    /// Corner `k` of four triangles.
    pub fn corner(t: &[[Vec3; 3]; 4], k: usize) -> Lanes3 {
        Lanes3::from_points([t[0][k], t[1][k], t[2][k], t[3][k]])
    }

    /// glam's `Vec3::cross`, term for term.
    pub fn cross(&self, o: &Lanes3) -> Lanes3 {
        Lanes3 { x: self.y * o.z - o.y * self.z, y: self.z * o.x - o.z * self.x, z: self.x * o.y - o.x * self.y }
    }

    /// glam's `Vec3::dot`, in its order.
    pub fn dot(&self, o: &Lanes3) -> Vec4 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// glam's `Vec3::normalize_or`: lanes whose length's reciprocal is not
    /// finite and positive take `fallback`'s.
    pub fn normalize_or(&self, fallback: &Lanes3) -> Lanes3 {
        let rcp = Vec4::ONE / self.dot(self).map(f32::sqrt);
        let keep = rcp.is_finite_mask() & rcp.cmpgt(Vec4::ZERO);
        self.scale(rcp).select_or(keep, fallback)
    }

    /// Lanes where `keep` is false take `other`'s.
    pub fn select_or(&self, keep: glam::BVec4A, other: &Lanes3) -> Lanes3 {
        let s = |a: Vec4, b: Vec4| Vec4::select(keep, a, b);
        Lanes3 { x: s(self.x, other.x), y: s(self.y, other.y), z: s(self.z, other.z) }
    }

    /// Lanes where `keep` is false become zero.
    pub fn select(&self, keep: glam::BVec4A) -> Lanes3 {
        self.select_or(keep, &Lanes3::ZERO)
    }

    pub fn abs(&self) -> Lanes3 {
        Lanes3 { x: self.x.abs(), y: self.y.abs(), z: self.z.abs() }
    }

    /// glam's `Vec3::max_element` (for values that are not NaN).
    pub fn max_element(&self) -> Vec4 {
        self.x.max(self.y.max(self.z))
    }

    /// Whether every coordinate of every lane of `lanes` is finite: `v -
    /// v` is 0 for a finite `v` and NaN for the others, and a NaN carries
    /// through the sum, so one test at the end. A test per vector (its own
    /// compare, mask and branch) was 2% of the instructions of uniform
    /// level 6 on the Blender peer job.
    pub fn all_finite<const N: usize>(lanes: [&Lanes3; N]) -> bool {
        let mut sum = Vec4::ZERO;
        for l in lanes {
            // `v - v` on purpose: IEEE arithmetic makes it NaN, not 0,
            // for infinities and NaNs.
            #[allow(clippy::eq_op)]
            let zeros = (l.x - l.x) + (l.y - l.y) + (l.z - l.z);
            sum += zeros;
        }
        sum.cmpeq(Vec4::ZERO).all()
    }

    /// Four points into lanes, coordinate by coordinate: where the points
    /// are read from memory, rather than first copied together as
    /// [`Lanes3::from_points`] takes them.
    #[inline]
    pub fn gather(p: [&Vec3; 4]) -> Lanes3 {
        Lanes3 {
            x: Vec4::new(p[0].x, p[1].x, p[2].x, p[3].x),
            y: Vec4::new(p[0].y, p[1].y, p[2].y, p[3].y),
            z: Vec4::new(p[0].z, p[1].z, p[2].z, p[3].z),
        }
    }

    /// Four points into lanes, coordinate by coordinate as [`Lanes3::gather`].
    pub fn from_points(p: [Vec3; 4]) -> Lanes3 {
        Lanes3::gather(p.each_ref())
    }

    /// Lane `i`'s point.
    #[inline(always)]
    pub fn lane(&self, i: usize) -> Vec3 {
        Vec3::new(self.x[i], self.y[i], self.z[i])
    }

    /// The lanes back into four points.
    pub fn to_points(self) -> [Vec3; 4] {
        let m = Mat4::from_cols(self.x, self.y, self.z, Vec4::ZERO).transpose();
        [m.x_axis, m.y_axis, m.z_axis, m.w_axis].map(Vec4::truncate)
    }
}

/// Triangles for checking a lane version against its scalar code, in
/// groups of four: random ones at scales from 1e-30 to 1e30, and among
/// them repeated corners, collinear ones, points, corners whose
/// differences overflow and coordinates that are not numbers.
#[cfg(test)]
pub(crate) fn test_groups() -> Vec<[[Vec3; 3]; 4]> {
    let mut rng = crate::synthetic::TestRandom(11);
    let mut random = || rng.unit() - 0.5;
    let mut triangles = Vec::new();
    for i in 0..20_000 {
        let scale = [1.0, 1e-3, 1e4, 1e-30, 1e30][i % 5];
        let mut point = || Vec3::new(random(), random(), random()) * scale;
        let t = [point(), point(), point()];
        triangles.push(match i % 97 {
            0 => [t[0], t[0], t[2]],
            1 => [t[0], t[1], t[0] * 2.0 - t[1]],
            2 => [t[0]; 3],
            3 => [Vec3::splat(3e38), Vec3::splat(-3e38), t[2]],
            4 => [Vec3::splat(f32::INFINITY), Vec3::splat(f32::INFINITY), t[2]],
            5 => [Vec3::splat(f32::NAN), t[1], t[2]],
            6 => [t[0], Vec3::splat(f32::NAN), t[2]],
            _ => t,
        });
    }
    triangles.chunks_exact(4).map(|g| [g[0], g[1], g[2], g[3]]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_finite_fails_on_any_infinity_or_nan_in_any_lane() {
        let finite = [0.0, -0.0, 1.0, -3.4e38, f32::MAX, f32::MIN_POSITIVE, 1e-45];
        let lanes = |v: f32, at: usize| {
            let mut points = [Vec3::new(1.0, -2.0, f32::MAX); 4];
            points[at % 4][at / 4 % 3] = v;
            Lanes3::from_points(points)
        };
        let plain = Lanes3::from_points([Vec3::ONE; 4]);
        for at in 0..12 {
            for v in finite {
                assert!(Lanes3::all_finite([&plain, &lanes(v, at)]), "{v} at {at}");
            }
            for v in [f32::INFINITY, f32::NEG_INFINITY, f32::NAN] {
                assert!(!Lanes3::all_finite([&lanes(v, at), &plain]), "{v} at {at}");
                assert!(!Lanes3::all_finite([&plain, &plain, &lanes(v, at)]), "{v} at {at}");
            }
        }
    }
}
