//! AIFM linkage kinematics: wing angles and their crank-angle derivatives in closed form.
//!
//! Model (docs/model.md §2): one crank OA (centre O = (c, 0)) drives, per side, a four-bar
//! O-A-B-C (coupler AB, rocker CB pivoted at C = (c + y_C, h_C)); the rocker's straight
//! extension CD carries a slider pinned at D that slides along the wing arm, which turns about
//! the hinge E = (y_E, h_C) fixed on the shell (an RRPR chain). The wing angle q4 is the
//! direction of D→E, positive tip up. The gearbox offset `c` moves O and C but not E.
//!
//! Frame: mechanism plane seen from behind, `Y` toward the right wing, `Z` up (docs/model.md §1).
//! Units: metres and radians; `'` is d/dq1 (geometric derivatives; multiply by q̇1 for rates).
//!
//! Method: positions are trig-free (vector algebra from cos q1, sin q1; one square root per
//! loop: B from the two circle conditions |B − A| = l2, |B − C| = l3, and the length of D→E).
//! Derivatives of order n = 1, 2, 3 come from differentiating the loop equations n times; each
//! order is a 2×2 linear solve with the same matrix:
//!
//! * four-bar `A(q1) + l2 e(a) = C + l3 e(b)` (a = coupler angle θ2, b = rocker angle q3);
//! * swinging block `E − C + l4 e(b) = s e(β)` (s = slider length |DE|, β = q4),
//!
//! with `e(x) = (cos x, sin x)`. The third derivative q4''' is needed by the "rate" twist law.
//!
//! Left half: with the mirror gearbox, the left half is the mirror image (Y → −Y) of the right
//! half computed at the offset −c; with a single crank pin it is the mirror of the right half at
//! crank angle π − q1 and offset −c, so odd q1-derivatives change sign. [`LinkageGeometry::pair`]
//! solves both halves together in two SIMD lanes (`portable::Lane`); each lane is
//! bit-identical to [`LinkageGeometry::half`].

use crate::math::portable::{Lane, F2};
use crate::model::params::{GearboxReading, Linkage};

/// A planar vector in the mechanism plane (Y, Z) [m].
pub type V2 = [f64; 2];

#[inline(always)]
fn dot<T: Lane>(a: [T; 2], b: [T; 2]) -> T {
    a[0] * b[0] + a[1] * b[1]
}
#[inline(always)]
fn perp<T: Lane>(a: [T; 2]) -> [T; 2] {
    [-a[1], a[0]]
}
#[inline(always)]
fn add<T: Lane>(a: [T; 2], b: [T; 2]) -> [T; 2] {
    [a[0] + b[0], a[1] + b[1]]
}
#[inline(always)]
fn sub<T: Lane>(a: [T; 2], b: [T; 2]) -> [T; 2] {
    [a[0] - b[0], a[1] - b[1]]
}
#[inline(always)]
fn scale<T: Lane>(k: T, a: [T; 2]) -> [T; 2] {
    [k * a[0], k * a[1]]
}
#[inline(always)]
fn axpy<T: Lane>(k: T, a: [T; 2], b: [T; 2]) -> [T; 2] {
    [k * a[0] + b[0], k * a[1] + b[1]]
}

/// [`HalfChain`] in lane arithmetic.
#[derive(Clone, Copy)]
struct Chain<T> {
    crank: [T; 2],
    a_pin: [T; 2],
    b_pin: [T; 2],
    c_pin: [T; 2],
    d_pin: [T; 2],
    e_pin: [T; 2],
    e_coupler: [T; 2],
    e_rocker: [T; 2],
    e_wing: [T; 2],
    coupler: [T; 3],
    rocker: [T; 3],
    wing: [T; 3],
    slider: [T; 3],
}

impl Chain<F2> {
    /// Lane `l` as a [`HalfChain`].
    #[inline(always)]
    fn lane(&self, l: usize) -> HalfChain {
        let v = |a: [F2; 2]| [a[0].0[l], a[1].0[l]];
        let w = |a: [F2; 3]| [a[0].0[l], a[1].0[l], a[2].0[l]];
        HalfChain {
            crank: v(self.crank),
            a_pin: v(self.a_pin),
            b_pin: v(self.b_pin),
            c_pin: v(self.c_pin),
            d_pin: v(self.d_pin),
            e_pin: v(self.e_pin),
            e_coupler: v(self.e_coupler),
            e_rocker: v(self.e_rocker),
            e_wing: v(self.e_wing),
            coupler: w(self.coupler),
            rocker: w(self.rocker),
            wing: w(self.wing),
            slider: w(self.slider),
        }
    }
}

/// Linkage geometry in metres, ready for evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkageGeometry {
    /// Crank OA [m].
    pub l1: f64,
    /// Coupler AB [m].
    pub l2: f64,
    /// Rocker CB [m].
    pub l3: f64,
    /// Rocker extension CD [m].
    pub l4: f64,
    /// Wing arm EF [m].
    pub l5: f64,
    /// Lateral offset of C from O [m].
    pub y_c: f64,
    /// Height of C and E above O [m].
    pub h_c: f64,
    /// Lateral position of the hinge E [m].
    pub y_e: f64,
    /// Gearbox reading.
    pub gearbox: GearboxReading,
}

impl From<&Linkage> for LinkageGeometry {
    fn from(l: &Linkage) -> Self {
        Self {
            l1: l.l1_mm * 1e-3,
            l2: l.l2_mm * 1e-3,
            l3: l.l3_mm * 1e-3,
            l4: l.l4_mm * 1e-3,
            l5: l.l5_mm * 1e-3,
            y_c: l.y_c_mm * 1e-3,
            h_c: l.h_c_mm * 1e-3,
            y_e: l.y_e_mm * 1e-3,
            gearbox: l.gearbox,
        }
    }
}

/// One half of the mechanism (crank, four-bar, RRPR, wing) at one crank angle, expressed in
/// the **right-half frame** (for the left wing: the mirrored frame), with derivatives with
/// respect to that half's own crank angle φ.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HalfChain {
    /// cos φ, sin φ of the crank angle used for this half.
    pub crank: V2,
    /// Crank pin A [m].
    pub a_pin: V2,
    /// Coupler/rocker joint B [m].
    pub b_pin: V2,
    /// Rocker pivot C [m].
    pub c_pin: V2,
    /// Slider pin D [m].
    pub d_pin: V2,
    /// Hinge E [m].
    pub e_pin: V2,
    /// Coupler direction e(θ2).
    pub e_coupler: V2,
    /// Rocker direction e(q3) (C→B).
    pub e_rocker: V2,
    /// Wing arm direction e(q4) (D→E, outboard), i.e. (cos q4, sin q4).
    pub e_wing: V2,
    /// θ2', θ2'', θ2''' (coupler absolute angle).
    pub coupler: [f64; 3],
    /// q3', q3'', q3''' (rocker angle).
    pub rocker: [f64; 3],
    /// q4', q4'', q4''' (wing angle).
    pub wing: [f64; 3],
    /// Slider length s = |DE| [m] and s', s''.
    pub slider: [f64; 3],
}

impl HalfChain {
    /// Wing angle q4 [rad], tip up positive.
    pub fn wing_angle(&self) -> f64 {
        crate::math::portable::atan2(self.e_wing[1], self.e_wing[0])
    }
    /// Rocker angle q3 [rad] in (−π, π].
    pub fn rocker_angle(&self) -> f64 {
        crate::math::portable::atan2(self.e_rocker[1], self.e_rocker[0])
    }
    /// Seed's relative coupler angle q2 = θ2 − q1 [rad] in [0, 2π).
    pub fn coupler_relative_angle(&self) -> f64 {
        let th2 = crate::math::portable::atan2(self.e_coupler[1], self.e_coupler[0]);
        let q1 = crate::math::portable::atan2(self.crank[1], self.crank[0]);
        (th2 - q1).rem_euclid(std::f64::consts::TAU)
    }
}

/// Motion of one wing as seen by the aerodynamics and the crank dynamics.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WingMotion {
    /// (cos q_w, sin q_w) of the wing-arm angle (without root dihedral).
    pub dir: V2,
    /// q_w', q_w'', q_w''' with respect to the **true** crank angle q1.
    pub d: [f64; 3],
}

impl WingMotion {
    /// Wing-arm angle q_w [rad] (q4 right, q7 left), tip up positive.
    pub fn angle(&self) -> f64 {
        crate::math::portable::atan2(self.dir[1], self.dir[0])
    }
}

/// Both halves at one crank angle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PairKinematics {
    /// Right half, in the right frame, derivatives w.r.t. q1.
    pub right: HalfChain,
    /// Left half, in its mirrored frame, derivatives w.r.t. its own crank angle.
    pub left: HalfChain,
    /// Sign of d(left crank angle)/dq1: +1 (mirror gearbox) or −1 (single crank pin).
    pub left_sign: f64,
}

impl PairKinematics {
    /// Right wing motion (q4).
    pub fn right_wing(&self) -> WingMotion {
        WingMotion { dir: self.right.e_wing, d: self.right.wing }
    }
    /// Left wing motion (q7), derivatives with respect to the true crank angle q1.
    pub fn left_wing(&self) -> WingMotion {
        let s = self.left_sign;
        let w = self.left.wing;
        WingMotion { dir: self.left.e_wing, d: [s * w[0], w[1], s * w[2]] }
    }
}

impl LinkageGeometry {
    /// Each wing's stroke at offset `c` [m]: its (bottom, top) wing angles [rad], tip up, for
    /// the right (q4) and the left (q7) wing. The extremes are reached at q1 = 270° and 90° by
    /// construction of the geometry ([`Self::amplitude_right`]).
    pub fn strokes(&self, c: f64) -> [[f64; 2]; 2] {
        let (top, bottom) = (self.pair(0.0, 1.0, c), self.pair(0.0, -1.0, c));
        [
            [bottom.right_wing().angle(), top.right_wing().angle()],
            [bottom.left_wing().angle(), top.left_wing().angle()],
        ]
    }

    /// The right half at offset `c` [m] and crank direction (cos φ, sin φ).
    #[inline]
    pub fn half(&self, crank: V2, c: f64) -> HalfChain {
        let h = self.chain(crank, c);
        HalfChain {
            crank: h.crank,
            a_pin: h.a_pin,
            b_pin: h.b_pin,
            c_pin: h.c_pin,
            d_pin: h.d_pin,
            e_pin: h.e_pin,
            e_coupler: h.e_coupler,
            e_rocker: h.e_rocker,
            e_wing: h.e_wing,
            coupler: h.coupler,
            rocker: h.rocker,
            wing: h.wing,
            slider: h.slider,
        }
    }

    /// The half chain in lane arithmetic (see [`Self::half`]).
    #[inline(always)]
    fn chain<T: Lane>(&self, crank: [T; 2], c: T) -> Chain<T> {
        let k = T::splat;
        let (l1, l2, l3, l4) = (k(self.l1), k(self.l2), k(self.l3), k(self.l4));
        let one = k(1.0);
        let (inv_l2, inv_l3) = (one / l2, one / l3);
        // --- positions
        let a_pin = [c + l1 * crank[0], l1 * crank[1]];
        let c_pin = [c + k(self.y_c), k(self.h_c)];
        let e_pin = [k(self.y_e), k(self.h_c)];
        let d = sub(c_pin, a_pin);
        let rho2 = dot(d, d);
        let inv_rho2 = one / rho2;
        // B = A + α d + β d⊥ with α = l2 cos κ/ρ, β = l2 sin κ/ρ ("+κ" branch: B inboard of C),
        // from |B − A| = l2, |B − C| = l3
        let alpha = ((l2 * l2 - l3 * l3) + rho2) * k(0.5) * inv_rho2;
        let beta = (l2 * l2 * inv_rho2 - alpha * alpha).max0().sqrt();
        let ab = axpy(alpha, d, scale(beta, perp(d)));
        let ea = scale(inv_l2, ab);
        let b_pin = add(a_pin, ab);
        let eb = scale(inv_l3, sub(b_pin, c_pin));
        let d_pin = axpy(-l4, eb, c_pin);
        let p = sub(e_pin, d_pin);
        let s = dot(p, p).sqrt();
        let inv_s = one / s;
        let u = scale(inv_s, p);

        // --- four-bar derivatives: l2 a⁽ⁿ⁾ e⊥(a) − l3 b⁽ⁿ⁾ e⊥(b) = R_n
        let pa = perp(ea);
        let pb = perp(eb);
        let sin_ab = eb[0] * ea[1] - eb[1] * ea[0]; // sin(a − b)
        let inv_sab = one / sin_ab;
        let (ka, kb) = (-inv_sab * inv_l2, -inv_sab * inv_l3);
        // sin(b − a) = −sin(a − b)
        let solve = |r: [T; 2]| -> (T, T) { (dot(r, eb) * ka, dot(r, ea) * kb) };
        let cp = perp(crank);
        // A' = l1 e⊥(φ), A'' = −l1 e(φ), A''' = −l1 e⊥(φ)
        let (a1, b1) = solve(scale(-l1, cp));
        let (l2a1, l3b1) = (l2 * a1, l3 * b1);
        let r2 = add(add(scale(l1, crank), scale(l2a1 * a1, ea)), scale(-l3b1 * b1, eb));
        let (a2, b2) = solve(r2);
        let three = k(3.0);
        let r3 = add(
            add(scale(l1, cp), add(scale(three * l2a1 * a2, ea), scale(l2a1 * a1 * a1, pa))),
            add(scale(-three * l3b1 * b2, eb), scale(-l3b1 * b1 * b1, pb)),
        );
        let (a3, b3) = solve(r3);

        // --- swinging block: P = E − C + l4 e(b) = s e(β)
        let p1 = scale(l4 * b1, pb);
        let p2 = add(scale(l4 * b2, pb), scale(-l4 * b1 * b1, eb));
        let p3 = add(scale(l4 * (b3 - b1 * b1 * b1), pb), scale(-three * l4 * b1 * b2, eb));
        let up = perp(u);
        let s1 = dot(p1, u);
        let w1 = dot(p1, up) * inv_s;
        let s2 = dot(p2, u) + s * w1 * w1;
        let w2 = (dot(p2, up) - k(2.0) * s1 * w1) * inv_s;
        let w3 = (dot(p3, up) - three * s2 * w1 - three * s1 * w2) * inv_s + w1 * w1 * w1;

        Chain {
            crank,
            a_pin,
            b_pin,
            c_pin,
            d_pin,
            e_pin,
            e_coupler: ea,
            e_rocker: eb,
            e_wing: u,
            coupler: [a1, a2, a3],
            rocker: [b1, b2, b3],
            wing: [w1, w2, w3],
            slider: [s, s1, s2],
        }
    }

    /// Both halves at crank angle `q1` [rad] and gearbox offset `c` [m] (> 0 toward the right
    /// wing). Takes (cos q1, sin q1) so callers can share one sincos.
    #[inline(always)]
    pub fn pair(&self, cos_q1: f64, sin_q1: f64, c: f64) -> PairKinematics {
        let (left_crank, left_sign) = match self.gearbox {
            GearboxReading::Mirror => ([cos_q1, sin_q1], 1.0),
            GearboxReading::Single => ([-cos_q1, sin_q1], -1.0),
        };
        // both halves at once, lane 0 right, lane 1 left (bit-identical to two `half` calls)
        let h = self.chain([F2([cos_q1, left_crank[0]]), F2([sin_q1, left_crank[1]])], F2([c, -c]));
        PairKinematics { right: h.lane(0), left: h.lane(1), left_sign }
    }

    /// Peak-to-peak flapping amplitude of the right wing [rad] at offset `c` [m]: the wing
    /// reaches its extremes at q1 = 90° (top) and 270° (bottom) by construction of the
    /// geometry (docs/model.md §2); `reversal_angles` measures them.
    pub fn amplitude_right(&self, c: f64) -> f64 {
        let top = self.half([0.0, 1.0], c).wing_angle();
        let bottom = self.half([0.0, -1.0], c).wing_angle();
        top - bottom
    }

    /// Crank angles [rad] in [π/2 − 0.5, 5π/2 − 0.5) of the top and bottom reversals of the right
    /// wing at offset `c` [m] (where q4' changes sign), found by bisection to ~1e-12 rad.
    pub fn reversal_angles(&self, c: f64, left: bool) -> (f64, f64) {
        let rate = |q1: f64| {
            let k = self.pair(crate::math::portable::cos(q1), crate::math::portable::sin(q1), c);
            if left {
                k.left_wing().d[0]
            } else {
                k.right_wing().d[0]
            }
        };
        let root = |lo: f64, hi: f64| {
            let (mut lo, mut hi) = (lo, hi);
            let flo = rate(lo);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if (rate(mid) > 0.0) == (flo > 0.0) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            0.5 * (lo + hi)
        };
        let h = std::f64::consts::FRAC_PI_2;
        (root(h - 0.5, h + 0.5), root(3.0 * h - 0.5, 3.0 * h + 0.5))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::params::Linkage;

    fn geom() -> LinkageGeometry {
        LinkageGeometry::from(&Linkage::default())
    }

    #[test]
    fn sample_values_match_physics_md_table_1_6c() {
        // q1, q2, q3, q4, q7, dq4, dq7, s_R at c = +5 mm (docs/model.md §2)
        let rows = [
            (90.0, 0.00, 147.42, 29.472, 16.776, 0.0, 0.0, 13.133),
            (180.0, 260.48, -178.18, -2.286, -1.117, -0.6782, -0.3319, 9.559),
            (270.0, 180.00, -147.42, -29.472, -16.776, 0.0, 0.0, 13.133),
            (360.0, 107.40, -173.94, -7.512, -3.698, 0.6305, 0.3153, 9.696),
        ];
        let g = geom();
        for (q1d, q2, q3, q4, q7, dq4, dq7, s) in rows {
            let q1 = f64::to_radians(q1d);
            let k = g.pair(crate::math::portable::cos(q1), crate::math::portable::sin(q1), 5e-3);
            let r = &k.right;
            let q2m = r.coupler_relative_angle().to_degrees();
            let q2err = ((q2m - q2 + 180.0).rem_euclid(360.0) - 180.0).abs();
            assert!(q2err < 0.006, "q2 at {q1d}: {q2m}");
            assert!((r.rocker_angle().to_degrees() - q3).abs() < 0.006, "q3 at {q1d}");
            assert!((k.right_wing().angle().to_degrees() - q4).abs() < 6e-4, "q4 at {q1d}");
            assert!((k.left_wing().angle().to_degrees() - q7).abs() < 6e-4, "q7 at {q1d}");
            assert!((k.right_wing().d[0] - dq4).abs() < 6e-5, "dq4 at {q1d}");
            assert!((k.left_wing().d[0] - dq7).abs() < 6e-5, "dq7 at {q1d}");
            assert!((r.slider[0] * 1e3 - s).abs() < 6e-4, "s at {q1d}");
        }
    }

    #[test]
    fn amplitudes_match_physics_md_table_1_6a() {
        let g = geom();
        for (c, phi_r, phi_l) in [(-5.0, 33.55, 58.94), (0.0, 42.93, 42.93), (5.0, 58.94, 33.55)] {
            let ar = g.amplitude_right(c * 1e-3).to_degrees();
            let al = g.amplitude_right(-c * 1e-3).to_degrees();
            assert!((ar - phi_r).abs() < 0.01, "Φ_R(c={c}) = {ar}");
            assert!((al - phi_l).abs() < 0.01, "Φ_L(c={c}) = {al}");
        }
    }

    #[test]
    fn both_wings_reverse_in_phase_at_90_and_270_degrees() {
        for gearbox in [GearboxReading::Mirror, GearboxReading::Single] {
            let g = LinkageGeometry { gearbox, ..geom() };
            for c in [-5e-3, 0.0, 5e-3] {
                for left in [false, true] {
                    let (top, bottom) = g.reversal_angles(c, left);
                    assert!((top.to_degrees() - 90.0).abs() < 0.1, "top {c} {left} {top}");
                    assert!((bottom.to_degrees() - 270.0).abs() < 0.1, "bottom {c} {left}");
                }
            }
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        for gearbox in [GearboxReading::Mirror, GearboxReading::Single] {
            let g = LinkageGeometry { gearbox, ..geom() };
            for c in [-5e-3, 0.0, 2e-3, 5e-3] {
                for i in 0..24 {
                    let q1 = 0.1 + i as f64 * 0.27;
                    let h = 1e-4;
                    let at = |q: f64| {
                        g.pair(crate::math::portable::cos(q), crate::math::portable::sin(q), c)
                    };
                    let k0 = at(q1);
                    let (kp, km) = (at(q1 + h), at(q1 - h));
                    for (w0, wp, wm) in [
                        (k0.right_wing(), kp.right_wing(), km.right_wing()),
                        (k0.left_wing(), kp.left_wing(), km.left_wing()),
                    ] {
                        let unwrap = |a: f64| {
                            (a - w0.angle() + 3.0 * std::f64::consts::PI)
                                .rem_euclid(std::f64::consts::TAU)
                                - std::f64::consts::PI
                        };
                        let fd1 = (unwrap(wp.angle()) - unwrap(wm.angle())) / (2.0 * h);
                        let fd2 = (wp.d[0] - wm.d[0]) / (2.0 * h);
                        let fd3 = (wp.d[1] - wm.d[1]) / (2.0 * h);
                        assert!((fd1 - w0.d[0]).abs() < 1e-6, "q' {gearbox:?} c={c} q1={q1}");
                        assert!((fd2 - w0.d[1]).abs() < 1e-6, "q'' {gearbox:?} c={c} q1={q1}");
                        assert!((fd3 - w0.d[2]).abs() < 1e-6, "q''' {gearbox:?} c={c} q1={q1}");
                    }
                    let r = (k0.right, kp.right, km.right);
                    let fd = (r.1.slider[0] - r.2.slider[0]) / (2.0 * h);
                    assert!((fd - r.0.slider[1]).abs() < 1e-8);
                    let fd = (r.1.rocker[0] - r.2.rocker[0]) / (2.0 * h);
                    assert!((fd - r.0.rocker[1]).abs() < 1e-6);
                    let fd = (r.1.coupler[1] - r.2.coupler[1]) / (2.0 * h);
                    assert!((fd - r.0.coupler[2]).abs() < 1e-6);
                }
            }
        }
    }

    #[test]
    fn mirror_property_q7_of_c_is_q4_of_minus_c() {
        let g = geom();
        for c in [-4e-3, 1e-3, 5e-3] {
            for i in 0..36 {
                let q1 = i as f64 * 10f64.to_radians();
                let k = g.pair(crate::math::portable::cos(q1), crate::math::portable::sin(q1), c);
                let m = g.pair(crate::math::portable::cos(q1), crate::math::portable::sin(q1), -c);
                assert_eq!(k.left_wing(), m.right_wing());
            }
        }
        // single crank pin: q7(q1) = q4(π − q1) at c = 0, waveforms differ mid-stroke
        let s = LinkageGeometry { gearbox: GearboxReading::Single, ..geom() };
        let q1 = 0.7f64;
        let k = s.pair(crate::math::portable::cos(q1), crate::math::portable::sin(q1), 0.0);
        let q = std::f64::consts::PI - q1;
        let r = s.pair(crate::math::portable::cos(q), crate::math::portable::sin(q), 0.0);
        assert!((k.left_wing().angle() - r.right_wing().angle()).abs() < 1e-14);
        assert!((k.left_wing().angle() - k.right_wing().angle()).abs() > 1e-3);
    }
}
