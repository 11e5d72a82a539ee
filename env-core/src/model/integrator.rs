//! Fixed-step classical Runge–Kutta (RK4) over a small fixed-size state vector.
//!
//! Deterministic: fixed step, fixed evaluation order, no adaptive control. The derivative is a
//! closure so the crank and the 6-DOF body integrate with the same code.

/// One RK4 step of `y' = f(y)` over `dt`, for an `N`-dimensional state.
#[inline]
pub fn rk4<const N: usize, F>(y: &[f64; N], dt: f64, mut f: F) -> [f64; N]
where
    F: FnMut(&[f64; N]) -> [f64; N],
{
    let add = |a: &[f64; N], k: &[f64; N], h: f64| {
        let mut o = *a;
        for i in 0..N {
            o[i] += h * k[i];
        }
        o
    };
    let k1 = f(y);
    let k2 = f(&add(y, &k1, 0.5 * dt));
    let k3 = f(&add(y, &k2, 0.5 * dt));
    let k4 = f(&add(y, &k3, dt));
    let mut o = *y;
    for i in 0..N {
        o[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fourth_order_convergence_on_the_harmonic_oscillator() {
        let err = |n: usize| {
            let dt = 1.0 / n as f64;
            let mut y = [1.0, 0.0];
            for _ in 0..n {
                y = rk4(&y, dt, |y| [y[1], -y[0]]);
            }
            (y[0] - crate::math::portable::cos(1.0)).abs()
        };
        let ratio = err(20) / err(40);
        assert!((ratio - 16.0).abs() < 1.0, "order ratio {ratio}");
    }
}
