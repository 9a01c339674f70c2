//! Dryden turbulence (MIL-F-8785C, low-altitude model) as seeded shaping filters, stepped
//! with the physics: a gust velocity added to the wind, acting through the wind's drag.
//!
//! Low altitude, h in feet (h < 1000 ft): L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2,
//! sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4, with W20 the wind
//! speed at 20 ft (light 15 kt, moderate 30 kt, severe 45 kt). Spectra (frozen field passing at
//! airspeed V, tau = L / V):
//!   Phi_u(w) = sigma_u^2 (2 L_u / (pi V)) / (1 + (tau_u w)^2)               first order,
//!   Phi_v(w) = sigma_v^2 (L_v / (pi V)) (1 + 3 (tau_v w)^2) / (1 + (tau_v w)^2)^2,  same for w.
//! The longitudinal component is the exact AR(1) of the first-order filter; the lateral and
//! vertical ones are H(s) = (1 + sqrt(3) tau s) / (1 + tau s)^2 driven by white noise of
//! intensity sigma^2 tau (its output variance is then sigma^2: the integral of |H|^2 is 2 pi /
//! tau), integrated by Euler-Maruyama (dt / tau <= 2e-3 at the defaults).

use super::model::Vec3;
use super::params::ParamError;
use super::vehicle::gauss_pair;
use serde::Deserialize;

/// Turbulence settings (WIND_TURB, WIND_TURB_ALT, WIND_TURB_V).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Turbulence {
    /// W20, wind speed at 20 ft (m/s); 0 = no turbulence. Moderate: 30 kt = 15.4 m/s.
    pub w20: f64,
    /// Altitude the scale lengths are taken at (m).
    pub altitude_m: f64,
    /// Speed of the frozen field past the vehicle (m/s): the mean wind for a hover.
    pub airspeed: f64,
    /// Direction of the longitudinal component (rad from north).
    pub heading: f64,
    /// Seed of the shaping filters' white noise.
    pub seed: u64,
}

impl Default for Turbulence {
    fn default() -> Self {
        Turbulence {
            w20: 0.0,
            altitude_m: 5.0,
            airspeed: 5.0,
            heading: 0.0,
            seed: 0,
        }
    }
}

/// Moderate turbulence, W20 = 30 kt (MIL-F-8785C).
pub const W20_MODERATE: f64 = 30.0 * 0.514_444;

impl Turbulence {
    /// # Errors
    /// A negative or non-finite W20, an altitude outside (0, 300] m, an airspeed <= 0.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(self.w20.is_finite() && self.w20 >= 0.0) {
            return Err(ParamError {
                field: "w20",
                value: self.w20,
                reason: "must be finite and >= 0",
            });
        }
        if !(self.altitude_m.is_finite() && self.altitude_m > 0.0 && self.altitude_m <= 300.0) {
            return Err(ParamError {
                field: "altitude_m",
                value: self.altitude_m,
                reason: "must be in (0, 300] m (low-altitude model)",
            });
        }
        if !(self.airspeed.is_finite() && self.airspeed > 0.0) {
            return Err(ParamError {
                field: "airspeed",
                value: self.airspeed,
                reason: "must be finite and > 0",
            });
        }
        if !self.heading.is_finite() {
            return Err(ParamError {
                field: "heading",
                value: self.heading,
                reason: "must be finite",
            });
        }
        Ok(())
    }

    /// (sigma_u, sigma_w) in m/s and (L_u, L_w) in m of the low-altitude model.
    pub fn intensities(&self) -> ([f64; 2], [f64; 2]) {
        const FT: f64 = 0.3048;
        let h = self.altitude_m / FT;
        let d = 0.177 + 0.000823 * h;
        let sw = 0.1 * self.w20;
        let su = sw / d.powf(0.4);
        let lw = h * FT;
        let lu = h / d.powf(1.2) * FT;
        ([su, sw], [lu, lw])
    }
}

/// The filter state of one vehicle's turbulence.
#[derive(Debug, Clone)]
pub struct Dryden {
    rng: u64,
    sigma: [f64; 3],
    tau: [f64; 3],
    /// Longitudinal AR(1) state, then (x1, x2) for lateral and vertical.
    u: f64,
    lat: [f64; 2],
    vert: [f64; 2],
    dir: (f64, f64),
    spare: Option<f64>,
}

impl Dryden {
    /// Starts from a draw of the stationary distribution (no warm-up transient).
    ///
    /// # Errors
    /// As [`Turbulence::validate`].
    pub fn new(t: &Turbulence) -> Result<Dryden, ParamError> {
        t.validate()?;
        let ([su, sw], [lu, lw]) = t.intensities();
        let v = t.airspeed;
        let mut d = Dryden {
            rng: t.seed ^ 0xD12D_E400_0000_0005,
            sigma: [su, su, sw],
            tau: [lu / v, lu / v, lw / v],
            u: 0.0,
            lat: [0.0; 2],
            vert: [0.0; 2],
            dir: t.heading.sin_cos(),
            spare: None,
        };
        d.u = su * d.normal();
        // Stationary second-order state from the Lyapunov solution of the filter: x1 and x2
        // uncorrelated, variances q / (4 tau) and q / (4 tau^3) (output: q / tau = sigma^2).
        for (k, i) in [(0usize, 1usize), (1, 2)] {
            let (s, tau) = (d.sigma[i], d.tau[i]);
            let q = s * s * tau;
            let v1 = q / (4.0 * tau);
            let v2 = q / (4.0 * tau * tau * tau);
            let (a, b) = (v1.sqrt() * d.normal(), v2.sqrt() * d.normal());
            if k == 0 {
                d.lat = [a, b];
            } else {
                d.vert = [a, b];
            }
        }
        Ok(d)
    }

    fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let (a, b) = gauss_pair(&mut self.rng);
        self.spare = Some(b);
        a
    }

    /// Advances by `dt` and returns the gust velocity, NED (m/s).
    pub fn step(&mut self, dt: f64) -> Vec3 {
        let a = (-dt / self.tau[0]).exp();
        self.u = a * self.u + self.sigma[0] * (1.0 - a * a).sqrt() * self.normal();
        let second = |x: &mut [f64; 2], s: f64, tau: f64, n: f64| -> f64 {
            let q = s * s * tau;
            let t2 = tau * tau;
            let x2 = x[1] + dt * (-x[0] - 2.0 * tau * x[1]) / t2 + (q * dt).sqrt() / t2 * n;
            x[0] += dt * x[1];
            x[1] = x2;
            x[0] + 3f64.sqrt() * tau * x[1]
        };
        let (n1, n2) = (self.normal(), self.normal());
        let (s1, t1, s2, t2) = (self.sigma[1], self.tau[1], self.sigma[2], self.tau[2]);
        let v = second(&mut self.lat, s1, t1, n1);
        let w = second(&mut self.vert, s2, t2, n2);
        let (s, c) = self.dir;
        // Longitudinal along the heading, lateral 90 deg right of it, vertical down.
        [c * self.u - s * v, s * self.u + c * v, w]
    }

    /// Standard deviations of the three components (m/s) and their time constants (s).
    pub fn figures(&self) -> ([f64; 3], [f64; 3]) {
        (self.sigma, self.tau)
    }
}
