//! Camera-space manipulation's camera: estimating one camera's six view parameters from
//! 32 poses × 10 cues (320 samples with 0.5 px of noise: the linear fit, then Gauss–Newton),
//! and triangulating one cue from three cameras.
//!
//! cargo bench -p strata-core --bench csm

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Vector2, Vector3};
use rand::SeedableRng;
use std::hint::black_box;
use strata_core::vision::csm::{estimate, triangulate, Sample, ViewParameters};
use strata_core::vision::standard_normal_pair;

fn csm(cr: &mut Criterion) {
    let c = ViewParameters([1.2, 0.3, -0.4, 0.5, 320.0, 240.0]);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut samples: Vec<Sample> = Vec::new();
    for pose in 0..32 {
        for cue in 0..10 {
            let t = pose as f64 * 0.7 + cue as f64 * 1.3;
            let p = Vector3::new(
                60.0 * t.sin(),
                50.0 * (1.7 * t).cos(),
                40.0 * (0.9 * t + 1.0).sin(),
            );
            let (a, b) = standard_normal_pair(&mut rng);
            samples.push((p, c.project(&p) + Vector2::new(a, b) * 0.5));
        }
    }
    let e = estimate(&samples, None).unwrap();
    println!(
        "view parameters from 320 samples: rms {:.3} px, {} iterations",
        e.rms, e.iterations
    );
    cr.bench_function("csm/estimate_32_poses_10_cues", |b| {
        b.iter(|| estimate(black_box(&samples), None).unwrap())
    });
    let cams = [
        c,
        ViewParameters([0.8, -0.5, 0.3, 0.2, 300.0, 250.0]),
        ViewParameters([1.0, 0.2, 0.6, -0.4, 310.0, 230.0]),
    ];
    let p = Vector3::new(10.0, -20.0, 30.0);
    let seen: Vec<(ViewParameters, Vector2<f64>)> =
        cams.iter().map(|k| (*k, k.project(&p))).collect();
    cr.bench_function("csm/triangulate_3_cameras", |b| {
        b.iter(|| triangulate(black_box(&seen)).unwrap())
    });
}

criterion_group!(benches, csm);
criterion_main!(benches);
