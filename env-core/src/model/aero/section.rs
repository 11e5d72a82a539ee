//! DeLaurier (1993) modified strip theory for one wing section (docs/model.md §4).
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
//! inertia (docs/model.md §3). The q̈1 part of α̇ inside the lag term of α' (the Theodorsen
//! G′ term) is neglected; see `docs/model.md` §13.
//!
//! Implementation: `SectionModel::strip` is the kernel of the hot loop. The planform products
//! (apparent mass, ½ρ c dr, …) come precomputed per strip ([`StripConsts`]), 1/U comes with the
//! inflow, the skin friction is √(1/U) × a strip constant, and the kernel is generic over one
//! lane or two (both wings at once, `portable::Lane`) with the branches as per-lane
//! selects, so each lane gives the bits of the scalar code. `FULL = false` keeps only what the
//! crank equation needs.

use crate::math::portable::{self, Lane};
use crate::model::params::{Aero, CirculationForm, SkinFriction};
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
    /// c2², c1 c2, 2π η_s, 2π α0: products of the constants above.
    c2_sq: f64,
    c1_c2: f64,
    two_pi_eta: f64,
    two_pi_alpha0: f64,
}

/// Per-strip products of the planform constants used by the hot loop (see
/// [`SectionModel::strip_consts`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StripConsts {
    /// Chord c [m].
    pub c: f64,
    /// c/2, 3c/4, c/4 [m].
    pub half_c: f64,
    /// 3c/4 [m].
    pub c34: f64,
    /// c/4 [m].
    pub c14: f64,
    /// Apparent mass ρπc²/4 · dr [kg].
    pub am: f64,
    /// ½ρ c dr: times U·V gives q c dr [kg/m].
    pub q: f64,
    /// Cross-flow drag C_dcf ½ρ c dr [kg/m].
    pub cross_flow: f64,
    /// Laminar skin friction 2.656 √(ν/c) · ½ρ c dr; times √(1/U) vx² gives the friction drag.
    pub laminar: f64,
    /// C_mac c [m]: times q c dr gives dM_ac.
    pub mac: f64,
    /// ρπc³ dr/16 (couple of the pitch rate).
    pub pc16: f64,
    /// ρπc⁴ dr/128 (couple of the pitch acceleration).
    pub pc128: f64,
    /// The planform description the products were made from.
    pub geom: StripGeometry,
}

/// Strip kinematics and local flow for `SectionModel::strip` (at q̈1 = 0), one value per lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct StripState<T> {
    /// Local freestream speed U [m/s].
    pub u: T,
    /// 1/U (only used where U is above the separated-only speed) [s/m].
    pub inv_u: T,
    /// cos θ_a, sin θ_a.
    pub cos_a: T,
    /// sin θ_a.
    pub sin_a: T,
    /// θ̄ = θ_a + θ_w [rad].
    pub theta_bar: T,
    /// θ_w + δθ [rad].
    pub pitch_rel: T,
    /// δθ [rad].
    pub twist: T,
    /// θ̇ [rad/s].
    pub theta_dot: T,
    /// θ̈ at q̈1 = 0 [rad/s²].
    pub theta_ddot: T,
    /// ∂θ̈/∂q̈1.
    pub theta_ddot_qdd: T,
    /// ḣ (down +) [m/s].
    pub h_dot: T,
    /// ḧ at q̈1 = 0 [m/s²].
    pub h_ddot: T,
    /// ∂ḧ/∂q̈1 [m].
    pub h_ddot_qdd: T,
    /// ω = |q̇1| [rad/s].
    pub omega: T,
}

/// What `SectionModel::strip` returns: the normal and chordwise forces and what the wing sums
/// need. With `FULL = false` only the hinge terms (`dperp`, `dperp_qdd`) and `attached` are
/// filled (the rest is zero).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct StripOut<T> {
    /// dN [N].
    pub dn: T,
    /// dF_x [N].
    pub dfx: T,
    /// ∂dN/∂q̈1.
    pub dn_qdd: T,
    /// dN cos(θ − θ_a) + dF_x sin(θ − θ_a) [N].
    pub dperp: T,
    /// ∂dperp/∂q̈1.
    pub dperp_qdd: T,
    /// Pitching couple about the LE spar [N m].
    pub dm_le: T,
    /// ∂dm_le/∂q̈1.
    pub dm_le_qdd: T,
    /// cos θ.
    pub cos_theta: T,
    /// sin θ.
    pub sin_theta: T,
    /// Attached-flow weight.
    pub attached: T,
    /// The strip's apparent mass as the normal force sees it, ρπc²/4 dr (w + (1 − w)/2) [kg]:
    /// dN gains −this × the chord-normal acceleration of the section (body motion, §6.2).
    pub apparent_mass: T,
    /// cos(θ − θ_a), sin(θ − θ_a): the chord normal is n_w cos − x̂ sin in the wing's frame.
    pub cos_rel: T,
    /// sin(θ − θ_a).
    pub sin_rel: T,
}

/// C¹ smoothstep on [0, 1].
#[inline(always)]
fn smoothstep<T: Lane>(x: T) -> T {
    let x = x.clamp01();
    x * x * (T::splat(3.0) - T::splat(2.0) * x)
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
            log10_nu: crate::math::portable::log10(a.nu),
            c2_sq: (0.181 + 0.772 / aspect_ratio) * (0.181 + 0.772 / aspect_ratio),
            c1_c2: 0.5 * aspect_ratio / (2.32 + aspect_ratio) * (0.181 + 0.772 / aspect_ratio),
            two_pi_eta: 2.0 * PI * a.eta_s,
            two_pi_alpha0: 2.0 * PI * alpha0,
        }
    }

    /// The per-strip products of strip `g` used by the strip kernel (`Self::strip`).
    pub fn strip_consts(&self, g: &StripGeometry) -> StripConsts {
        let (c, dr, rho) = (g.chord, g.dr, self.rho);
        let half_rho_c_dr = 0.5 * rho * c * dr;
        StripConsts {
            c,
            half_c: 0.5 * c,
            c34: 0.75 * c,
            c14: 0.25 * c,
            am: rho * PI * c * c * 0.25 * dr,
            q: half_rho_c_dr,
            cross_flow: self.cd_cf * half_rho_c_dr,
            laminar: g.laminar_cdf * half_rho_c_dr,
            mac: self.c_mac * c,
            pc16: rho * PI * c * c * c * dr / 16.0,
            pc128: rho * PI * c * c * c * c * dr / 128.0,
            geom: *g,
        }
    }

    /// log10(ν) used to precompute [`StripGeometry::log10_c_over_nu`].
    pub fn log10_nu(&self) -> f64 {
        self.log10_nu
    }

    /// Skin-friction drag ½ρ C_df vx² c dr of strip `k` at speed `u` > 0 (1/U = `inv_u`).
    #[inline(always)]
    fn friction_drag<T: Lane>(&self, k: &StripConsts, u: T, inv_u: T, vx2: T) -> T {
        if self.laminar {
            T::splat(k.laminar) * inv_u.sqrt() * vx2
        } else {
            let lg = k.geom.log10_c_over_nu;
            let cdf = u.map(|u| {
                let log10_re = portable::ln(u) * std::f64::consts::LOG10_E + lg;
                0.89 * portable::exp(-2.58 * portable::ln(log10_re.max(1.0)))
            });
            cdf * T::splat(k.q) * vx2
        }
    }

    /// Weight of the attached model for a leading-edge angle `a_le` [rad]: 1 inside
    /// DeLaurier's criterion, falling to 0 with a C¹ smoothstep over `δ` beyond either limit
    /// (δ = 0: the hard switch).
    #[inline(always)]
    fn stall_weight<T: Lane>(&self, a_le: T) -> T {
        let excess = (a_le - T::splat(self.stall_mid)).abs() - T::splat(self.stall_half);
        let inside = excess.le(T::splat(0.0));
        if T::all(inside) {
            T::splat(1.0)
        } else if self.inv_stall_width.is_finite() {
            let beyond = T::splat(1.0) - smoothstep(excess * T::splat(self.inv_stall_width));
            T::select(inside, T::splat(1.0), beyond)
        } else {
            T::select(inside, T::splat(1.0), T::splat(0.0))
        }
    }

    /// Loads on one strip (the planform products are formed on each call; the wing model keeps
    /// them precomputed and calls the kernel `Self::strip`).
    pub fn loads(&self, g: &StripGeometry, m: &SectionMotion) -> SectionLoads {
        self.loads_with(&self.strip_consts(g), m)
    }

    /// [`Self::loads`] with the strip's products precomputed by [`Self::strip_consts`].
    pub fn loads_with(&self, k: &StripConsts, m: &SectionMotion) -> SectionLoads {
        let st = StripState {
            u: m.u,
            inv_u: 1.0 / m.u,
            cos_a: m.theta_a.0,
            sin_a: m.theta_a.1,
            theta_bar: m.theta_bar,
            pitch_rel: m.pitch_rel,
            twist: m.twist,
            theta_dot: m.theta_dot,
            theta_ddot: m.theta_ddot,
            theta_ddot_qdd: m.theta_ddot_qdd,
            h_dot: m.h_dot,
            h_ddot: m.h_ddot,
            h_ddot_qdd: m.h_ddot_qdd,
            omega: m.omega,
        };
        let o = self.strip::<f64, true>(k, &st);
        let (ct, s_t) = (o.cos_theta, o.sin_theta);
        SectionLoads {
            dn: o.dn,
            dfx: o.dfx,
            dl: o.dn * ct + o.dfx * s_t,
            dt: o.dfx * ct - o.dn * s_t,
            dperp: o.dperp,
            dn_qdd: o.dn_qdd,
            dperp_qdd: o.dperp_qdd,
            dm_le: o.dm_le,
            dm_le_qdd: o.dm_le_qdd,
            cos_theta: ct,
            sin_theta: s_t,
            attached: o.attached,
        }
    }

    /// The strip kernel: loads of strip `k` in state `m` (per lane). `FULL = false` computes
    /// only what the crank equation needs (hinge force and its q̈1-derivative, attached weight).
    #[inline(always)]
    pub(crate) fn strip<T: Lane, const FULL: bool>(
        &self,
        k: &StripConsts,
        m: &StripState<T>,
    ) -> StripOut<T> {
        let c = T::splat;
        let zero = c(0.0);
        let (half_c, c34, c14) = (c(k.half_c), c(k.c34), c(k.c14));
        let u = m.u.max0();
        let (sq, cq) = m.pitch_rel.sin_cos(); // θ − θ_a
        let (ca, sa) = (m.cos_a, m.sin_a);
        let cos_th = ca * cq - sa * sq;
        let sin_th = sa * cq + ca * sq;
        let (hd, td) = (m.h_dot, m.theta_dot);
        let vx = u * cos_th - hd * sq;
        let vn = hd * cq + half_c * td + u * sin_th;
        // apparent mass, identical in both branches: ρπc²/4 (Uα̇ − c θ̈/4); `acc` is the part of
        // U α̇ without the pitch acceleration
        let acc = m.h_ddot * cq - hd * sq * td + u * td;
        let am = c(k.am);
        let dna = am * (acc + half_c * m.theta_ddot);
        let dna_qdd = am * (m.h_ddot_qdd * cq + half_c * m.theta_ddot_qdd);

        // separated branch
        let vx2 = vx * vx;
        let vhat = (vx2 + vn * vn).sqrt();
        let dn_cf = c(k.cross_flow) * vhat * vn;

        // attached branch (only where the speed allows)
        let fast = u.ge(c(self.u_hi));
        let blend = if T::all(fast) {
            c(1.0)
        } else {
            let b = smoothstep((u - c(self.u_lo)) / c(self.u_hi - self.u_lo));
            T::select(fast, c(1.0), b)
        };
        let (mut w, mut dnc, mut dfx_att, mut dm_ac) = (zero, zero, zero, zero);
        let on = blend.gt(zero);
        if T::any(on) {
            let inv_u = m.inv_u;
            let theta_bar = m.theta_bar;
            let kf = half_c * m.omega * inv_u; // reduced frequency
            let kf2 = kf * kf;
            let den = c(1.0) / (kf2 + c(self.c2_sq));
            let f_p = c(1.0) - c(self.c1) * kf2 * den;
            let g_over_k = -c(self.c1_c2) * den;
            let alpha = (hd * cq + c34 * td + u * m.twist) * inv_u;
            let alpha_dot = (acc + c34 * m.theta_ddot) * inv_u;
            let w0 = c(self.downwash) * (c(self.alpha0) + theta_bar);
            let ap = c(self.jones) * (f_p * alpha + half_c * inv_u * g_over_k * alpha_dot) - w0;
            let x = ap + theta_bar;
            let vy = u * x - half_c * td;
            let v = (vx2 + vy * vy).sqrt();
            let q = c(k.q) * u * v; // q c dr with q = ½ρUV
            let qn = if self.v2 { c(k.q) * v * v } else { q };
            let td_u = td * inv_u;
            let e = x - c14 * td_u;
            // leading-edge suction − camber drag − skin friction
            let fx = q * (c(self.two_pi_eta) * e * e + c(self.two_pi_alpha0) * x)
                - self.friction_drag(k, u, inv_u, vx2);
            w = T::select(on, blend * self.stall_weight(x - c34 * td_u), zero);
            dnc = T::select(on, c(2.0 * PI) * (x + c(self.alpha0)) * qn, zero);
            dfx_att = T::select(on, fx, zero);
            dm_ac = T::select(on, c(k.mac) * q, zero);
        }
        let sep = c(1.0) - w;
        let dn_sep = dn_cf + c(0.5) * dna;
        let dn = w * (dnc + dna) + sep * dn_sep;
        let dn_qdd = (w + c(0.5) * sep) * dna_qdd;
        let dfx = w * dfx_att;
        let mut out = StripOut {
            dn: zero,
            dfx: zero,
            dn_qdd: zero,
            dperp: dn * cq + dfx * sq,
            dperp_qdd: dn_qdd * cq,
            dm_le: zero,
            dm_le_qdd: zero,
            cos_theta: zero,
            sin_theta: zero,
            attached: w,
            apparent_mass: zero,
            cos_rel: zero,
            sin_rel: zero,
        };
        if FULL {
            out.dn = dn;
            out.dfx = dfx;
            out.dn_qdd = dn_qdd;
            out.cos_theta = cos_th;
            out.sin_theta = sin_th;
            out.apparent_mass = (w + c(0.5) * sep) * am;
            out.cos_rel = cq;
            out.sin_rel = sq;
            // couples about the LE spar (nose-up +): circulatory at c/4, apparent mass and
            // cross-flow at c/2, plus the section couples of §2.6.
            if self.couples {
                let pc128 = c(k.pc128);
                out.dm_le = w * dm_ac
                    - (c14 * w * dnc + half_c * (w * dna + sep * dn_sep))
                    - (c(k.pc16) * td * u + pc128 * m.theta_ddot);
                out.dm_le_qdd = -half_c * dn_qdd - pc128 * m.theta_ddot_qdd;
            }
        }
        out
    }
}
