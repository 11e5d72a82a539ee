//! Reduced 1-DOF crank dynamics of the AIFM (docs/model.md §3).
//!
//! The closed chain has one degree of freedom, the crank angle q1. Lagrange's equation in that
//! coordinate reads
//!
//! ```text
//! (J(q1) + J_am) q̈1 + ½ J'(q1) q̇1² + V'(q1) = τ_crank + Q_aero
//! J(q1) = J_rot N² + J_gear + m1 l1²/3
//!         + Σ_halves [ m2 |v_c2/q̇1|² + (m2 l2²/12) θ2'² + (m3 l3²/3 + m4 l4²/3) q3'²
//!                      + (m5 l5²/3 + I_w) q_w'² + m_s l4² q3'² ]
//! |v_c2/q̇1|² = l1² + (l2²/4) θ2'² + l1 l2 θ2' cos(θ2 − q1)
//! Q_aero = M_R q4' + M_L q7'            (virtual work; not the seed's misprinted eq. 28)
//! ```
//!
//! `J_am` is the air's apparent (added) mass reflected to the crank; the aerodynamics returns it
//! (`aero::WingLoads::added_inertia`) so that q̈1 is never needed inside the aerodynamic model
//! (no algebraic loop). V is the potential energy of the moving parts in the gravity field
//! (negligible, kept for completeness); its gravity vector is given in the mechanism plane so
//! that a banked body is handled. Units: SI; J [kg m²], torques [N m].

use crate::math::portable::{Lane, F2};
use crate::model::kinematics::{HalfChain, LinkageGeometry, PairKinematics, V2};
use crate::model::params::{MechanismMasses, Params};

/// Mass properties of the moving parts, as used by the crank equation.
#[derive(Debug, Clone, PartialEq)]
pub struct Mechanism {
    geom: LinkageGeometry,
    m: MechanismMasses,
    /// Constant part of J: J_rot N² + J_gear + m1 l1²/3 [kg m²].
    pub j_const: f64,
    i_coupler: f64,
    i_rocker: f64,
    i_arm_wing: f64,
    /// (cos Γ, sin Γ) of the root dihedral.
    dihedral: (f64, f64),
}

/// J, J' and V' at one crank angle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CrankInertia {
    /// Generalised inertia J(q1) without added mass [kg m²].
    pub j: f64,
    /// dJ/dq1 [kg m²/rad].
    pub dj: f64,
    /// dV/dq1 [N m].
    pub dv: f64,
}

impl Mechanism {
    /// Build from the vehicle parameters.
    pub fn new(p: &Params) -> Self {
        let geom = LinkageGeometry::from(&p.linkage);
        let m = p.masses.clone();
        let n = p.motor.gear_ratio;
        let j_const = m.rotor_inertia * n * n + m.gear_inertia + m.m1 * geom.l1 * geom.l1 / 3.0;
        Self {
            i_coupler: m.m2 * geom.l2 * geom.l2 / 12.0,
            i_rocker: m.m3 * geom.l3 * geom.l3 / 3.0
                + m.m4 * geom.l4 * geom.l4 / 3.0
                + m.slider * geom.l4 * geom.l4,
            i_arm_wing: m.m5 * geom.l5 * geom.l5 / 3.0 + m.wing_inertia,
            dihedral: (
                crate::math::portable::cos(p.wing.root_dihedral),
                crate::math::portable::sin(p.wing.root_dihedral),
            ),
            geom,
            m,
            j_const,
        }
    }

    /// Linkage geometry in metres.
    pub fn geometry(&self) -> &LinkageGeometry {
        &self.geom
    }

    /// Contribution of one half: (J, dJ/dφ, dV/dφ) w.r.t. that half's crank angle φ, with the
    /// gravity vector `g_m` [m/s²] in that half's frame. Lane arithmetic: the two halves at once.
    #[inline(always)]
    fn half_terms<T: Lane>(&self, h: &[&HalfChain; 2], g_m: [T; 2]) -> (T, T, T) {
        let k = T::splat;
        let v = |f: &dyn Fn(&HalfChain) -> f64| {
            let x = [f(h[0]), f(h[1])];
            k(0.0).map_index(|l| x[l])
        };
        let (l1, l2) = (k(self.geom.l1), k(self.geom.l2));
        let (a1, a2) = (v(&|h| h.coupler[0]), v(&|h| h.coupler[1]));
        let (b1, b2) = (v(&|h| h.rocker[0]), v(&|h| h.rocker[1]));
        let (w1, w2) = (v(&|h| h.wing[0]), v(&|h| h.wing[1]));
        let ec = [v(&|h| h.e_coupler[0]), v(&|h| h.e_coupler[1])];
        let er = [v(&|h| h.e_rocker[0]), v(&|h| h.e_rocker[1])];
        let ew = [v(&|h| h.e_wing[0]), v(&|h| h.e_wing[1])];
        let cr = [v(&|h| h.crank[0]), v(&|h| h.crank[1])];
        // cos and sin of (θ2 − φ)
        let c = ec[0] * cr[0] + ec[1] * cr[1];
        let s = ec[1] * cr[0] - ec[0] * cr[1];
        let m2 = k(self.m.m2);
        let (i_coupler, i_rocker, i_arm_wing) =
            (k(self.i_coupler), k(self.i_rocker), k(self.i_arm_wing));
        let j = m2 * (l1 * l1 + k(0.25) * l2 * l2 * a1 * a1 + l1 * l2 * a1 * c)
            + i_coupler * a1 * a1
            + i_rocker * b1 * b1
            + i_arm_wing * w1 * w1;
        let dj = m2 * (k(0.5) * l2 * l2 * a1 * a2 + l1 * l2 * (a2 * c - a1 * (a1 - k(1.0)) * s))
            + k(2.0) * (i_coupler * a1 * a2 + i_rocker * b1 * b2 + i_arm_wing * w1 * w2);
        // V' = −Σ m_i g·(dp_i/dφ); p' of each centre of mass from the chain's derivatives.
        let ea_p = [-ec[1], ec[0]];
        let eb_p = [-er[1], er[0]];
        let ew_p = [-ew[1], ew[0]];
        let cr_p = [-cr[1], cr[0]];
        let gdot = |v: [T; 2]| g_m[0] * v[0] + g_m[1] * v[1];
        let (cg, sg) = (k(self.dihedral.0), k(self.dihedral.1));
        // wing spar direction e(q_w + Γ) and its derivative direction
        let spar_p = [ew_p[0] * cg - ew[0] * sg, ew_p[1] * cg - ew[1] * sg];
        let (l3, l4, l5) = (self.geom.l3, self.geom.l4, self.geom.l5);
        let coupler = m2 * (l1 * gdot(cr_p) + k(0.5) * l2 * a1 * gdot(ea_p));
        let rocker = k(self.m.m3 * 0.5 * l3 - self.m.m4 * 0.5 * l4 - self.m.slider * l4) * b1;
        let wing = (k(self.m.m5 * 0.5 * l5) * gdot(ew_p)
            + k(self.m.wing * self.m.wing_cg_r) * gdot(spar_p))
            * w1;
        let dv = -(coupler + rocker * gdot(eb_p) + wing);
        (j, dj, dv)
    }

    /// J(q1), J'(q1) and V'(q1). `gravity_yz` is the gravity vector in the mechanism plane
    /// (Y toward the right wing, Z up) [m/s²]; (0, −g) for an upright body.
    #[inline(always)]
    pub fn inertia(&self, k: &PairKinematics, gravity_yz: V2) -> CrankInertia {
        // both halves at once: lane 0 right, lane 1 left (its mirrored frame)
        let g = [F2([gravity_yz[0], -gravity_yz[0]]), F2([gravity_yz[1], gravity_yz[1]])];
        let (j, dj, dv) = self.half_terms(&[&k.right, &k.left], g);
        let ([jr, jl], [djr, djl], [dvr, dvl]) = (j.0, dj.0, dv.0);
        let s = k.left_sign;
        // crank arm m1 at O + (l1/2) e(q1)
        let cr_p = [-k.right.crank[1], k.right.crank[0]];
        let dv_crank =
            -self.m.m1 * 0.5 * self.geom.l1 * (gravity_yz[0] * cr_p[0] + gravity_yz[1] * cr_p[1]);
        CrankInertia { j: self.j_const + jr + jl, dj: djr + s * djl, dv: dvr + s * dvl + dv_crank }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inertia_range_matches_reference_and_derivative_is_consistent() {
        let p = Params::paper();
        let m = Mechanism::new(&p);
        let g = m.geometry().clone();
        let jr = p.masses.rotor_inertia * 2500.0 + p.masses.gear_inertia;
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for i in 0..720 {
            let q = i as f64 * std::f64::consts::TAU / 720.0;
            let k = g.pair(crate::math::portable::cos(q), crate::math::portable::sin(q), 0.0);
            let ci = m.inertia(&k, [0.0, -9.81]);
            lo = lo.min(ci.j - jr);
            hi = hi.max(ci.j - jr);
            let h = 1e-5;
            let kp =
                g.pair(crate::math::portable::cos(q + h), crate::math::portable::sin(q + h), 0.0);
            let km =
                g.pair(crate::math::portable::cos(q - h), crate::math::portable::sin(q - h), 0.0);
            let fd = (m.inertia(&kp, [0.0, -9.81]).j - m.inertia(&km, [0.0, -9.81]).j) / (2.0 * h);
            assert!(
                (fd - ci.dj).abs() < 1e-10 + 1e-6 * ci.dj.abs(),
                "J' at {q}: {fd} vs {}",
                ci.dj
            );
        }
        // docs/model.md §3 / dyn_out.txt: mechanism + wings J between 6.0e-9 and 4.44e-6 kg m²
        assert!((lo - 6.043e-9).abs() < 0.2e-9, "min {lo}");
        assert!((hi - 4.437e-6).abs() < 0.01e-6, "max {hi}");
    }
}
