//! Gearbox linear actuator: rate-limited first-order servo for the offset c (docs/model.md §5).
//!
//! `ċ = clip((c_cmd − c) / τ_c, ±v_max)`, with `c_cmd` and `c` clamped to ±travel. Units: the
//! state is in metres, parameters in mm and mm/s as in [`Actuator`]. In the vehicle and the
//! tethered bed c is a state of the RK4 step ([`GearboxServo::rate`]); [`GearboxServo::advance`]
//! is the closed-form solution over a step (exact for the linear and the rate-limited
//! segments), used to check the integration.

use crate::model::params::Actuator;

/// Gearbox servo model.
#[derive(Debug, Clone, PartialEq)]
pub struct GearboxServo {
    travel: f64,
    tau: f64,
    v_max: f64,
}

impl GearboxServo {
    /// Build from the parameters.
    pub fn new(p: &Actuator) -> Self {
        Self { travel: p.travel_mm * 1e-3, tau: p.time_constant, v_max: p.max_rate_mm_s * 1e-3 }
    }

    /// Travel limit [m].
    pub fn travel(&self) -> f64 {
        self.travel
    }

    /// Offset rate ċ [m/s] at offset `c` for command `cmd` (both m).
    #[inline]
    pub fn rate(&self, c: f64, cmd: f64) -> f64 {
        let cmd = cmd.clamp(-self.travel, self.travel);
        ((cmd - c) / self.tau).clamp(-self.v_max, self.v_max)
    }

    /// Advance `c` by `dt` [s] towards `cmd` exactly: rate-limited ramp, then exponential.
    pub fn advance(&self, c: f64, cmd: f64, dt: f64) -> f64 {
        let cmd = cmd.clamp(-self.travel, self.travel);
        let err = cmd - c;
        let knee = self.v_max * self.tau; // |error| below which the servo is linear
        let mut e = err.abs();
        let mut t = dt;
        if e > knee {
            let t_ramp = (e - knee) / self.v_max;
            if t_ramp >= t {
                return c + err.signum() * self.v_max * t;
            }
            e = knee;
            t -= t_ramp;
        }
        cmd - err.signum() * e * crate::math::portable::exp(-t / self.tau)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_form_matches_fine_euler_and_respects_limits() {
        let s = GearboxServo::new(&Actuator::default());
        for (c0, cmd) in [(0.0, 5e-3), (4e-3, -5e-3), (0.0, 5e-4), (0.0, 9e-3)] {
            let mut c = c0;
            let n = 200_000;
            let dt = 0.5 / n as f64;
            for _ in 0..n {
                c += dt * s.rate(c, cmd);
            }
            let exact = s.advance(c0, cmd, 0.5);
            assert!((c - exact).abs() < 1e-8, "{c0} {cmd}: {c} vs {exact}");
            assert!(exact.abs() <= 5e-3 + 1e-15);
        }
        // rate limit: 20 mm/s → 0.1 s moves at most 2 mm
        assert!((s.advance(0.0, 5e-3, 0.1) - 2e-3).abs() < 1e-12);
    }
}
