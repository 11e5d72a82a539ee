//! DeLaurier (1993) modified strip theory for one wing section (physics.md §2.2–§2.8).
//!
//! Conventions (DeLaurier): plunge `h` positive **downward**; chord pitch θ relative to the
//! local freestream U, positive nose-up; the pitch axis is the leading-edge spar; θ_a is the
//! flapping axis' pitch relative to U and θ̄ = θ_a + θ_w the mean chord pitch. Units SI.
//!
//! Attached flow: modified Theodorsen function (Scherer's fit to Jones' C'(k)), circulatory
//! normal force at c/4 and apparent-mass force at c/2, leading-edge suction, camber and
//! skin-friction drag. Separated flow: cross-flow drag plus half the apparent mass, no
//! chordwise force. The two are joined by a stall switch that keeps DeLaurier's attached flow
//! wherever his criterion holds and fades it out with a C¹ smoothstep over δ beyond the stall
//! limits (δ = 0: DeLaurier's hard switch), and at low speed (U < U_hi) blended with a C¹ smoothstep into the
//! separated branch, which is used alone below U_lo, so forces stay finite and continuous as
//! U → 0 (the attached branch divides by U).
//!
//! The crank acceleration q̈1 enters only through ḧ and θ̈; the section is evaluated at
//! q̈1 = 0 and also returns ∂(dN)/∂q̈1 so the crank dynamics can carry the apparent mass as
//! inertia (physics.md §1.7). The q̈1 part of α̇ inside the lag term of α' (the Theodorsen
//! G′ term) is neglected; see `docs/physics_decisions.md`.

use crate::fastmath;
use crate::params::{Aero, CirculationForm, SkinFriction};
use std::f64::consts::PI;

/// Strip constants that depend only on the planform (precomputed once).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StripGeometry {
    /// Distance from the hinge [m].
    pub r: f64,
    /// Chord [m].
    pub chord: f64,
    /// Quadrature weight (strip width) [m].
    pub dr: f64,
    /// log10(c / ν) for the Reynolds number (turbulent skin friction).
    pub log10_c_over_nu: f64,
    /// 2.656 sqrt(ν / c): laminar skin friction is this / sqrt(U).
    pub laminar_cdf: f64,
}

/// Kinematic state of a section (at q̈1 = 0) and its local freestream.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SectionMotion {
    /// Local freestream speed U [m/s] (≥ 0).
    pub u: f64,
    /// (cos θ_a, sin θ_a) of the flapping axis pitch relative to U.
    pub theta_a: (f64, f64),
    /// θ̄ = θ_a + θ_w: mean chord pitch relative to U [rad].
    pub theta_bar: f64,
    /// θ_w + δθ: chord pitch relative to the flapping axis [rad].
    pub pitch_rel: f64,
    /// δθ: dynamic twist [rad].
    pub twist: f64,
    /// θ̇ [rad/s].
    pub theta_dot: f64,
    /// θ̈ at q̈1 = 0 [rad/s²].
    pub theta_ddot: f64,
    /// ∂θ̈/∂q̈1 [-].
    pub theta_ddot_qdd: f64,
    /// ḣ, plunge velocity positive down [m/s].
    pub h_dot: f64,
    /// ḧ at q̈1 = 0 [m/s²].
    pub h_ddot: f64,
    /// ∂ḧ/∂q̈1 [m].
    pub h_ddot_qdd: f64,
    /// Flapping circular frequency ω = |q̇1| [rad/s].
    pub omega: f64,
}

/// Loads on one section (strip), DeLaurier's section axes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SectionLoads {
    /// Normal force dN [N] (⊥ chord).
    pub dn: f64,
    /// Chordwise force dF_x [N], positive toward the leading edge.
    pub dfx: f64,
    /// Section lift dL = dN cos θ + dF_x sin θ [N], ⊥ U.
    pub dl: f64,
    /// Section thrust dT = dF_x cos θ − dN sin θ [N], along U (forward +).
    pub dt: f64,
    /// Force component along the flapping direction (raises the tip, enters the hinge moment)
    /// dN cos(θ − θ_a) + dF_x sin(θ − θ_a) [N].
    pub dperp: f64,
    /// ∂dN/∂q̈1 [N s²/rad] (apparent mass only).
    pub dn_qdd: f64,
    /// ∂dperp/∂q̈1.
    pub dperp_qdd: f64,
    /// Pitching couple about the leading-edge spar, nose-up positive [N m]: the normal forces
    /// acting behind the LE plus dM_ac and dM_a.
    pub dm_le: f64,
    /// ∂dm_le/∂q̈1.
    pub dm_le_qdd: f64,
    /// cos θ, sin θ of the chord pitch relative to U.
    pub cos_theta: f64,
    /// sin θ.
    pub sin_theta: f64,
    /// Weight of the attached-flow model in [0, 1] (0 = fully separated).
    pub attached: f64,
}

/// Section model constants derived from [`Aero`] and the aspect ratio.
#[derive(Debug, Clone, PartialEq)]
pub struct SectionModel {
    rho: f64,
    eta_s: f64,
    cd_cf: f64,
    stall_mid: f64,
    stall_half: f64,
    inv_stall_width: f64,
    v2: bool,
    laminar: bool,
    u_lo: f64,
    u_hi: f64,
    alpha0: f64,
    c_mac: f64,
    couples: bool,
    /// AR/(2 + AR), Jones' finite-wing factor.
    jones: f64,
    c1: f64,
    c2: f64,
    /// 2/(2 + AR) (mean downwash factor).
    downwash: f64,
    log10_nu: f64,
}

/// C¹ smoothstep on [0, 1].
#[inline]
fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

impl SectionModel {
    /// Build from the aero constants, the pair's aspect ratio, α0 [rad] and C_mac.
    pub fn new(a: &Aero, aspect_ratio: f64, alpha0: f64, c_mac: f64) -> Self {
        Self {
            rho: a.rho,
            eta_s: a.eta_s,
            cd_cf: a.cd_cf,
            stall_mid: 0.5 * (a.stall_max + a.stall_min),
            stall_half: 0.5 * (a.stall_max - a.stall_min),
            inv_stall_width: if a.stall_width > 0.0 { 1.0 / a.stall_width } else { f64::INFINITY },
            v2: a.circulation == CirculationForm::V2,
            laminar: a.skin_friction == SkinFriction::Laminar,
            u_lo: a.blend_u_lo,
            u_hi: a.blend_u_hi,
            alpha0,
            c_mac,
            couples: a.pitching_couples,
            jones: aspect_ratio / (2.0 + aspect_ratio),
            c1: 0.5 * aspect_ratio / (2.32 + aspect_ratio),
            c2: 0.181 + 0.772 / aspect_ratio,
            downwash: 2.0 / (2.0 + aspect_ratio),
            log10_nu: a.nu.log10(),
        }
    }

    /// log10(ν) used to precompute [`StripGeometry::log10_c_over_nu`].
    pub fn log10_nu(&self) -> f64 {
        self.log10_nu
    }

    /// Skin-friction coefficient (both surfaces) of strip `g` at speed `u` > 0.
    #[inline]
    fn skin_friction(&self, g: &StripGeometry, u: f64) -> f64 {
        if self.laminar {
            g.laminar_cdf / u.sqrt()
        } else {
            let log10_re = fastmath::ln(u) * std::f64::consts::LOG10_E + g.log10_c_over_nu;
            0.89 * fastmath::exp(-2.58 * fastmath::ln(log10_re.max(1.0)))
        }
    }

    /// Weight of the attached model for a leading-edge angle `a_le` [rad]: 1 inside
    /// DeLaurier's criterion, falling to 0 with a C¹ smoothstep over `δ` beyond either limit
    /// (δ = 0: the hard switch).
    #[inline]
    fn stall_weight(&self, a_le: f64) -> f64 {
        let excess = (a_le - self.stall_mid).abs() - self.stall_half;
        if excess <= 0.0 {
            1.0
        } else if self.inv_stall_width.is_finite() {
            1.0 - smoothstep(excess * self.inv_stall_width)
        } else {
            0.0
        }
    }

    /// Loads on one strip.
    pub fn loads(&self, g: &StripGeometry, m: &SectionMotion) -> SectionLoads {
        let (c, dr, u) = (g.chord, g.dr, m.u.max(0.0));
        let (sq, cq) = fastmath::sin_cos(m.pitch_rel); // θ − θ_a
        let (ca, sa) = m.theta_a;
        let cos_th = ca * cq - sa * sq;
        let sin_th = sa * cq + ca * sq;
        let hd = m.h_dot;
        let vx = u * cos_th - hd * sq;
        let vn = hd * cq + 0.5 * c * m.theta_dot + u * sin_th;
        // apparent mass, identical in both branches: ρπc²/4 (Uα̇ − c θ̈/4)
        let am = self.rho * PI * c * c * 0.25 * dr;
        let v2d = m.h_ddot * cq - hd * sq * m.theta_dot + 0.5 * c * m.theta_ddot + u * m.theta_dot;
        let dna = am * v2d;
        let dna_qdd = am * (m.h_ddot_qdd * cq + 0.5 * c * m.theta_ddot_qdd);

        // separated branch
        let vhat = (vx * vx + vn * vn).sqrt();
        let dn_cf = self.cd_cf * 0.5 * self.rho * vhat * vn * c * dr;

        // attached branch (only where the speed allows)
        let blend = smoothstep((u - self.u_lo) / (self.u_hi - self.u_lo));
        let (mut w, mut dnc, mut dfx_att, mut dm_ac) = (0.0, 0.0, 0.0, 0.0);
        if blend > 0.0 {
            let inv_u = 1.0 / u;
            let theta_bar = m.theta_bar;
            let k = c * m.omega * 0.5 * inv_u;
            let den = 1.0 / (k * k + self.c2 * self.c2);
            let f_p = 1.0 - self.c1 * k * k * den;
            let g_over_k = -self.c1 * self.c2 * den;
            let alpha = (hd * cq + 0.75 * c * m.theta_dot + u * m.twist) * inv_u;
            let alpha_dot =
                (m.h_ddot * cq - hd * sq * m.theta_dot + 0.75 * c * m.theta_ddot + u * m.theta_dot)
                    * inv_u;
            let w0 = self.downwash * (self.alpha0 + theta_bar);
            let ap = self.jones * (f_p * alpha + c * 0.5 * inv_u * g_over_k * alpha_dot) - w0;
            let vy = u * (ap + theta_bar) - 0.5 * c * m.theta_dot;
            let v = (vx * vx + vy * vy).sqrt();
            let qd = 0.5 * self.rho * u * v;
            let qn = if self.v2 { 0.5 * self.rho * v * v } else { qd };
            dnc = qn * 2.0 * PI * (ap + self.alpha0 + theta_bar) * c * dr;
            let e = ap + theta_bar - 0.25 * c * m.theta_dot * inv_u;
            let dts = self.eta_s * 2.0 * PI * e * e * qd * c * dr;
            let ddc = -2.0 * PI * self.alpha0 * (ap + theta_bar) * qd * c * dr;
            let ddf = self.skin_friction(g, u) * 0.5 * self.rho * vx * vx * c * dr;
            dfx_att = dts - ddc - ddf;
            let a_le = ap + theta_bar - 0.75 * c * m.theta_dot * inv_u;
            w = blend * self.stall_weight(a_le);
            dm_ac = self.c_mac * qd * c * c * dr;
        }
        let sep = 1.0 - w;
        let dn = w * (dnc + dna) + sep * (dn_cf + 0.5 * dna);
        let dn_qdd = (w + 0.5 * sep) * dna_qdd;
        let dfx = w * dfx_att;
        // couples about the LE spar (nose-up +): circulatory at c/4, apparent mass and
        // cross-flow at c/2, plus the section couples of §2.6.
        let (mut dm_le, mut dm_le_qdd) = (0.0, 0.0);
        if self.couples {
            let pc = self.rho * PI * c * c * c * dr;
            dm_le = w * dm_ac
                - (0.25 * c * w * dnc + 0.5 * c * (w * dna + sep * (dn_cf + 0.5 * dna)))
                - (pc * m.theta_dot * u / 16.0 + pc * c * m.theta_ddot / 128.0);
            dm_le_qdd = -0.5 * c * (w + 0.5 * sep) * dna_qdd - pc * c * m.theta_ddot_qdd / 128.0;
        }
        SectionLoads {
            dn,
            dfx,
            dl: dn * cos_th + dfx * sin_th,
            dt: dfx * cos_th - dn * sin_th,
            dperp: dn * cq + dfx * sq,
            dn_qdd,
            dperp_qdd: dn_qdd * cq,
            dm_le,
            dm_le_qdd,
            cos_theta: cos_th,
            sin_theta: sin_th,
            attached: w,
        }
    }
}
