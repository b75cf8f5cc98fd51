//! `min`, `max` and whole-number conversions of finite numbers, for the
//! hot paths.
//!
//! Input: `f32`s and points known to be finite (the callers say why).
//! Output: their lesser or greater, as one `minss` or `maxss` (x86) makes
//! it; a whole number's `i64`, as one `cvttss2si` makes it. Invariant: for
//! finite operands (in `i64`'s range, for the conversion), the result is
//! `f32::min`'s, `f32::max`'s or `as i64`'s; `f32::min` must also pass over
//! a NaN, which costs a compare and a blend after each `minss`: in the
//! error mode's estimates, cut trials and repair these were 3.4% of the
//! Blender peer job's instructions (callgrind `--threads 1` 5.746 -> 5.553
//! G, the same output bytes on 14 jobs). `as i64` saturates, a compare and
//! two conditional moves after each conversion.

use glam::Vec2;

/// The lesser of `a` and `b`, for finite values only: texel-space points
/// (UVs are checked finite when read), the map's heights (checked finite
/// when loaded), positions, and the differences and bounds made of them.
#[inline(always)]
pub(crate) fn lesser(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// The greater of `a` and `b`, as `maxss` makes it (see [`lesser`]).
#[inline(always)]
pub(crate) fn greater(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// The corner-wise least and greatest of three points (see [`lesser`]).
#[inline(always)]
pub(crate) fn bounds(p: [Vec2; 3]) -> (Vec2, Vec2) {
    let lo = Vec2::new(lesser(lesser(p[0].x, p[1].x), p[2].x), lesser(lesser(p[0].y, p[1].y), p[2].y));
    let hi = Vec2::new(greater(greater(p[0].x, p[1].x), p[2].x), greater(greater(p[0].y, p[1].y), p[2].y));
    (lo, hi)
}

/// `x as i64` for a finite `x` within `i64`'s range (texel coordinates,
/// floored or ceiled, and scan step counts): one instruction on x86-64,
/// without the saturation `as` adds for NaN and out-of-range values.
#[inline(always)]
pub(crate) fn whole(x: f32) -> i64 {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_cvttss_si64, _mm_set_ss};
        // SAFETY: SSE is part of x86-64 itself: every CPU this code runs
        // on has these instructions (no memory is touched).
        unsafe { _mm_cvttss_si64(_mm_set_ss(x)) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        x as i64
    }
}

/// [`whole`] of an `f64` (map coordinates of output vertices' UVs).
#[inline(always)]
pub(crate) fn whole_f64(x: f64) -> i64 {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_cvttsd_si64, _mm_set_sd};
        // SAFETY: as in `whole` (SSE2 is part of x86-64 too).
        unsafe { _mm_cvttsd_si64(_mm_set_sd(x)) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        x as i64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finite_values_get_the_librarys_min_and_max() {
        let values = [-3.5f32, -1.0, -0.0, 0.0, 1e-30, 0.25, 7.0, 1e30, f32::MAX, f32::INFINITY, f32::NEG_INFINITY];
        for &a in &values {
            for &b in &values {
                assert!(lesser(a, b) == a.min(b) && greater(a, b) == a.max(b), "{a} {b}");
            }
        }
        let p = [Vec2::new(2.5, -1.0), Vec2::new(-0.5, 4.0), Vec2::new(1.0, 0.0)];
        let (lo, hi) = bounds(p);
        assert_eq!((lo, hi), (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2])));
        assert_eq!((lo, hi), (Vec2::new(-0.5, -1.0), Vec2::new(2.5, 4.0)));
    }

    #[test]
    fn whole_numbers_convert_as_the_language_converts_them() {
        for x in [0.0f32, -0.0, 1.0, -1.0, 0.7, -0.7, 402.0, -403.5, 1e6, 8_388_607.0, -9.0e15] {
            assert_eq!(whole(x), x as i64, "{x}");
            assert_eq!(whole(x.floor()), x.floor() as i64, "{x}");
            assert_eq!(whole_f64(x as f64 * 1e3), (x as f64 * 1e3) as i64, "{x}");
        }
    }
}
