//! Penaud tail (horizontal stabiliser and fin) and body drag (docs/model.md §7).
//!
//! Each tail surface is a low-aspect-ratio lifting surface at its aerodynamic centre, fed by
//! the local air velocity `v_air = wind − (v + ω × r)` in the body frame (FLU), so pitch and yaw
//! damping come out of the geometry. Lift slope after Helmbold, `a = 2πA / (2 + sqrt(A² + 4))`;
//! a logistic blend of width δ at the stall angle turns linear lift into flat-plate cross-flow
//! (`C_N = C_dcf sin α`), induced drag `C_L² / (π e A)`, profile drag C_D0, dynamic pressure
//! scaled by η_t. The horizontal surface sees the wing downwash ε (a lagged state of the
//! vehicle) and its fixed incidence i_t; the fin has no incidence.
//!
//! Body drag: anisotropic quadratic drag `F = −½ ρ |v| (C_DA_x v_x, C_DA_y v_y, C_DA_z v_z)` at
//! the body drag point. All forces [N] and moments [N m] in body axes about the CG.
//! Source: docs/model.md §7 and §10 (the free-flight prototype's tail model).

use nalgebra::Vector3;

use crate::math::portable::{self, Lane, F2};
use crate::model::params::{Body, Tail, TailSurface};

/// Force and moment about the CG, body axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrench {
    /// Force [N].
    pub force: Vector3<f64>,
    /// Moment [N m].
    pub moment: Vector3<f64>,
}

impl Default for Wrench {
    fn default() -> Self {
        Self { force: Vector3::zeros(), moment: Vector3::zeros() }
    }
}

impl std::ops::Add for Wrench {
    type Output = Wrench;
    fn add(self, o: Wrench) -> Wrench {
        Wrench { force: self.force + o.force, moment: self.moment + o.moment }
    }
}

#[derive(Debug, Clone, PartialEq)]
struct Surface {
    position: Vector3<f64>,
    incidence: f64,
    /// (sin, cos) of the incidence.
    incidence_trig: (f64, f64),
    /// η_t ½ ρ S
    q_scale: f64,
    slope: f64,
    induced: f64,
}

impl Surface {
    fn new(s: &TailSurface, rho: f64, efficiency: f64) -> Self {
        let a = s.aspect_ratio;
        Self {
            position: Vector3::from(s.position),
            incidence: s.incidence,
            incidence_trig: portable::sin_cos(s.incidence),
            q_scale: efficiency * 0.5 * rho * s.area,
            slope: 2.0 * std::f64::consts::PI * a / (2.0 + (a * a + 4.0).sqrt()),
            induced: 1.0 / (std::f64::consts::PI * s.oswald * a),
        }
    }
}

/// Tail and body drag model.
#[derive(Debug, Clone, PartialEq)]
pub struct TailModel {
    horizontal: Surface,
    vertical: Surface,
    cd0: f64,
    cd_cf: f64,
    stall: f64,
    inv_stall_width: f64,
    body_drag: Vector3<f64>,
    body_point: Vector3<f64>,
    rho: f64,
}

/// Loads of the tail and body.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TailLoads {
    /// Horizontal tail wrench.
    pub horizontal: Wrench,
    /// Fin wrench.
    pub vertical: Wrench,
    /// Body drag wrench.
    pub body: Wrench,
    /// Horizontal tail lift (normal to its local flow, up +) [N].
    pub tail_lift: f64,
}

impl TailModel {
    /// Build from the tail and body parameters and the air density [kg/m³].
    pub fn new(t: &Tail, b: &Body, rho: f64, cd_cf: f64) -> Self {
        Self {
            horizontal: Surface::new(&t.horizontal, rho, t.efficiency),
            vertical: Surface::new(&t.vertical, rho, t.efficiency),
            cd0: t.cd0,
            cd_cf,
            stall: t.stall_angle,
            inv_stall_width: 1.0 / t.stall_width,
            body_drag: Vector3::from(b.drag_area),
            body_point: Vector3::from(b.drag_point),
            rho,
        }
    }

    /// (C_L, C_D) of both surfaces (lane 0 horizontal, lane 1 fin) at angles of attack α [rad]
    /// with sin α, cos α = `sa`, `ca`.
    #[inline(always)]
    fn coefficients(&self, alpha: F2, sa: F2, ca: F2) -> (F2, F2) {
        let k = F2::splat;
        let (h, v) = (&self.horizontal, &self.vertical);
        let one = k(1.0);
        let w = one / (one + (-(alpha.abs() - k(self.stall)) * k(self.inv_stall_width)).exp());
        let cl_lin = F2([h.slope, v.slope]) * alpha;
        let cd_cf = k(self.cd_cf);
        let cl = (one - w) * cl_lin + w * cd_cf * sa * ca;
        let cd = k(self.cd0)
            + (one - w) * cl_lin * cl_lin * F2([h.induced, v.induced])
            + w * cd_cf * sa * sa;
        (cl, cd)
    }

    /// Loads for body velocity `v_b` [m/s] and rates `omega_b` [rad/s] of the CG (relative to
    /// the air's rotation), wind `wind_b` at the body and `tail_wind_b` at the tail surfaces
    /// [m/s] in body axes, downwash `eps` [rad], with the CG displaced by `cg` from its c = 0
    /// position [m].
    #[inline(never)]
    pub fn loads(
        &self,
        v_b: &Vector3<f64>,
        omega_b: &Vector3<f64>,
        wind_b: &Vector3<f64>,
        tail_wind_b: &Vector3<f64>,
        eps: f64,
        cg: &Vector3<f64>,
    ) -> TailLoads {
        // horizontal tail: flow in the body x–z plane
        let h = &self.horizontal;
        let rh = h.position - cg;
        let vt = v_b + omega_b.cross(&rh) - tail_wind_b;
        let vxz2 = vt.x * vt.x + vt.z * vt.z;
        // fin: flow in the body x–y plane
        let v = &self.vertical;
        let rv = v.position - cg;
        let vf = v_b + omega_b.cross(&rv) - tail_wind_b;
        let vxy2 = vf.x * vf.x + vf.y * vf.y;
        // both surfaces at once: lane 0 the flight-path angle γ, lane 1 the sideslip β
        let ang = F2([-vt.z, vf.y]).atan2(F2([vt.x, vf.x])) - F2([eps, 0.0]);
        let (s_ang, c_ang) = ang.sin_cos();
        let ([sg, sb], [cg_, cb]) = (s_ang.0, c_ang.0);
        // sin, cos of α_h = γ + i_t by the angle sum; the fin's α is β
        let (si, ci) = h.incidence_trig;
        let sa = F2([sg * ci + cg_ * si, sb]);
        let ca = F2([cg_ * ci - sg * si, cb]);
        let (cl, cd) = self.coefficients(ang + F2([h.incidence, 0.0]), sa, ca);
        let ([cl, cy], [cd, cdv]) = (cl.0, cd.0);
        let q_h = h.q_scale * vxz2;
        let f_h =
            Vector3::new(sg, 0.0, cg_) * (q_h * cl) + Vector3::new(-cg_, 0.0, sg) * (q_h * cd);
        let horizontal = Wrench { force: f_h, moment: rh.cross(&f_h) };
        let q = v.q_scale * vxy2;
        let f_v = Vector3::new(sb, -cb, 0.0) * (q * cy) + Vector3::new(-cb, -sb, 0.0) * (q * cdv);
        let vertical = Wrench { force: f_v, moment: rv.cross(&f_v) };
        // body drag
        let rb = self.body_point - cg;
        let vb = v_b + omega_b.cross(&rb) - wind_b;
        let f_b = -0.5 * self.rho * vb.norm() * self.body_drag.component_mul(&vb);
        let body = Wrench { force: f_b, moment: rb.cross(&f_b) };
        TailLoads { horizontal, vertical, body, tail_lift: q_h * cl }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::params::Params;

    fn model() -> (TailModel, Params) {
        let p = Params::free_flight();
        (TailModel::new(&p.tail, &p.body, p.aero.rho, p.aero.cd_cf), p)
    }

    #[test]
    fn helmbold_slopes_and_level_flight_loads() {
        let (m, _) = model();
        assert!((m.horizontal.slope - 3.36).abs() < 0.01, "{}", m.horizontal.slope);
        assert!((m.vertical.slope - 2.09).abs() < 0.01, "{}", m.vertical.slope);
        // level flight at 5 m/s, no downwash: the −8° stabiliser pushes down
        let l = m.loads(
            &Vector3::new(5.0, 0.0, 0.0),
            &Vector3::zeros(),
            &Vector3::zeros(),
            &Vector3::zeros(),
            0.0,
            &Vector3::zeros(),
        );
        let q = 0.9 * 0.5 * 1.225 * 25.0 * 2.7e-3;
        let cl = 3.36 * (-8f64).to_radians();
        assert!((l.tail_lift - q * cl).abs() < 0.02 * (q * cl).abs(), "{}", l.tail_lift);
        // tail download behind the CG pitches the nose up (M_y < 0 in FLU)
        assert!(l.horizontal.moment.y < 0.0);
        // body drag C_DA_x ½ρV² = 3e-4 · 15.3 = 4.6 mN (docs/model.md §7)
        assert!((l.body.force.x + 4.59e-3).abs() < 0.02e-3, "{}", l.body.force.x);
        assert_eq!(l.vertical.force.y, 0.0);
    }

    #[test]
    fn fin_weathercocks_and_tail_damps_rates() {
        let (m, _) = model();
        let z = Vector3::zeros();
        // air from the right (sideslip β > 0: body moving toward −y... i.e. v_y < 0)
        let l = m.loads(&Vector3::new(5.0, -0.5, 0.0), &z, &z, &z, 0.0, &z);
        // fin pushes the tail toward −y: nose turns right into the wind (M_z < 0)
        assert!(l.vertical.moment.z < 0.0, "{:?}", l.vertical.moment);
        // yaw rate r > 0: tail swings to −y, fin force +y, yaw moment opposes r
        let l =
            m.loads(&Vector3::new(5.0, 0.0, 0.0), &Vector3::new(0.0, 0.0, 1.0), &z, &z, 0.0, &z);
        assert!(l.vertical.moment.z < 0.0);
        // pitch rate q > 0 (nose down): the tail moves up, gains download, moment opposes q
        let l0 = m.loads(&Vector3::new(5.0, 0.0, 0.0), &z, &z, &z, 0.0, &z);
        let l1 =
            m.loads(&Vector3::new(5.0, 0.0, 0.0), &Vector3::new(0.0, 1.0, 0.0), &z, &z, 0.0, &z);
        assert!(l1.horizontal.moment.y < l0.horizontal.moment.y);
        // a head wind equals extra airspeed
        let a = m.loads(
            &Vector3::new(5.0, 0.0, 0.0),
            &z,
            &Vector3::new(-1.0, 0.0, 0.0),
            &Vector3::new(-1.0, 0.0, 0.0),
            0.0,
            &z,
        );
        let b = m.loads(&Vector3::new(6.0, 0.0, 0.0), &z, &z, &z, 0.0, &z);
        assert!((a.body.force - b.body.force).norm() < 1e-15);
    }
}
