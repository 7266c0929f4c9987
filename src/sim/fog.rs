//! `--conditions fog`: fog or mist between the camera and the scene. Droplets absorb and emit in
//! the long-wave infrared, so a surface at distance `d` reaches the camera as
//! `tau * T + (1 - tau) * T_air`, with `tau = exp(-3 d / V)`: its contrast against the air falls
//! to 5% at the LWIR visibility `V`. A 77 GHz or 60 GHz radar is not affected at these ranges, so
//! fog is where the radar sees people the camera loses, outdoors as the paper's smoke is indoors.
//! `V` is drawn per frame from 20 to 80 m (fog and mist in which LWIR cameras see two to three
//! times as far as the eye); the figures are from the physics of extinction, not measured with a
//! camera.

use super::rand::Rng;

/// The LWIR visibility range drawn, metres.
pub const VISIBILITY_M: (f64, f64) = (20.0, 80.0);

/// The share of contrast left at the visibility range (the meteorological 5%).
const CONTRAST_AT_VISIBILITY: f64 = 0.05;

/// One frame's fog.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fog {
    /// Distance at which a surface keeps 5% of its contrast against the air, metres.
    pub visibility: f64,
}

impl Fog {
    /// A fog of visibility drawn from [`VISIBILITY_M`].
    pub fn draw(rng: &mut Rng) -> Self {
        Fog { visibility: rng.range(VISIBILITY_M.0, VISIBILITY_M.1) }
    }

    /// The share of a surface's own radiance that reaches the camera from `distance` metres.
    pub fn transmittance(&self, distance: f64) -> f64 {
        (CONTRAST_AT_VISIBILITY.ln() * distance / self.visibility).exp()
    }

    /// Fog over a rendered frame: each pixel's temperature `temp` (degrees C), whose surface lies
    /// `dist` metres along its ray, pulled towards the air temperature `air`.
    pub fn apply(&self, temp: &mut [f64], dist: &[f64], air: f64) {
        for (t, &d) in temp.iter_mut().zip(dist) {
            *t = air + self.transmittance(d) * (*t - air);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contrast_falls_to_five_percent_at_the_visibility_range() {
        let fog = Fog { visibility: 40.0 };
        assert!((fog.transmittance(0.0) - 1.0).abs() < 1e-12);
        assert!((fog.transmittance(40.0) - 0.05).abs() < 1e-12);
        assert!((fog.transmittance(20.0) - 0.05f64.sqrt()).abs() < 1e-12);
        let mut temp = [36.0, 36.0, 5.0];
        fog.apply(&mut temp, &[0.0, 40.0, 1e6], 10.0);
        assert!((temp[0] - 36.0).abs() < 1e-9, "nothing between camera and surface");
        assert!((temp[1] - (10.0 + 0.05 * 26.0)).abs() < 1e-9);
        assert!((temp[2] - 10.0).abs() < 1e-9, "far enough away only the fog is seen");
    }

    #[test]
    fn drawn_visibility_stays_in_its_range() {
        let mut rng = Rng::for_frame(3, 0);
        for _ in 0..100 {
            let v = Fog::draw(&mut rng).visibility;
            assert!((VISIBILITY_M.0..VISIBILITY_M.1).contains(&v), "{v}");
        }
    }
}
