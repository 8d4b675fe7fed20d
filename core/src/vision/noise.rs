//! Simulated detector noise: i.i.d. Gaussian pixel errors drawn from the caller's RNG.

use crate::{Error, Result};
use nalgebra::Vector2;
use rand::distr::OpenClosed01;
use rand::{Rng, RngExt};

/// Two independent standard normal samples (Box–Muller), so one call perturbs both
/// coordinates of a pixel. The tree has no `rand_distr`; two uniforms per pair keep the
/// stream consumption fixed, which keeps seeded simulations reproducible.
pub fn standard_normal_pair<R: Rng + ?Sized>(rng: &mut R) -> (f64, f64) {
    // u1 in (0, 1] so the logarithm is finite.
    let u1: f64 = rng.sample(OpenClosed01);
    let u2: f64 = rng.random();
    let r = (-2.0 * u1.ln()).sqrt();
    let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
    (r * c, r * s)
}

/// Adds independent `N(0, σ²)` noise to both coordinates of every pixel. Fails when σ is
/// negative or not finite.
pub fn add_pixel_noise<R: Rng + ?Sized>(
    pixels: &mut [Vector2<f64>],
    sigma: f64,
    rng: &mut R,
) -> Result<()> {
    if !(sigma.is_finite() && sigma >= 0.0) {
        return Err(Error::Invalid(format!(
            "pixel noise: σ must be finite and non-negative, got {sigma}"
        )));
    }
    for p in pixels {
        let (a, b) = standard_normal_pair(rng);
        p.x += sigma * a;
        p.y += sigma * b;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn noise_has_the_asked_moments() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let sigma = 0.5;
        let n = 100_000;
        let mut pixels = vec![Vector2::new(100.0, 200.0); n];
        add_pixel_noise(&mut pixels, sigma, &mut rng).unwrap();
        let (mut m, mut s, mut cross) = (Vector2::zeros(), Vector2::zeros(), 0.0);
        for p in &pixels {
            let d = p - Vector2::new(100.0, 200.0);
            m += d;
            s += d.component_mul(&d);
            cross += d.x * d.y;
        }
        let nf = n as f64;
        let (m, std) = (m / nf, (s / nf).map(f64::sqrt));
        // Standard errors: σ/√n = 1.6e-3 for the mean, σ/√(2n) = 1.1e-3 for the std.
        assert!(m.abs().max() < 5.0 * sigma / nf.sqrt(), "mean {m}");
        assert!((std - Vector2::repeat(sigma)).abs().max() < 5.0 * sigma / (2.0 * nf).sqrt());
        // The two coordinates of a pixel are uncorrelated.
        assert!((cross / nf / (sigma * sigma)).abs() < 5.0 / nf.sqrt());
        // Tails: a normal has 4.55 % beyond 2σ (standard error 0.07 % here).
        let beyond = pixels
            .iter()
            .filter(|p| (p.x - 100.0).abs() > 2.0 * sigma)
            .count() as f64
            / nf;
        assert!((beyond - 0.0455).abs() < 0.0035, "{beyond}");
    }

    #[test]
    fn noise_is_reproducible_and_checked() {
        let draw = |seed| {
            let mut px = [Vector2::new(1.0, 2.0); 4];
            add_pixel_noise(&mut px, 0.5, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
            px
        };
        assert_eq!(draw(5), draw(5));
        assert_ne!(draw(5), draw(6));
        let mut px = [Vector2::new(1.0, 2.0); 4];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        add_pixel_noise(&mut px, 0.0, &mut rng).unwrap();
        assert_eq!(px, [Vector2::new(1.0, 2.0); 4]);
        assert!(add_pixel_noise(&mut px, -1.0, &mut rng).is_err());
        assert!(add_pixel_noise(&mut px, f64::NAN, &mut rng).is_err());
    }
}
