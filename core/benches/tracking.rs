//! Pose tracking on 640×480 stereo frames: one stereo frame rendered (the marker's three
//! shaded spheres over the cluttered table, pixel noise), and one 1-step GA generation on
//! a rendered pair (100 individuals, every one scored on both images). Prints the rates
//! and what the tracker achieves on the frames it is timed on.
//!
//! cargo bench -p strata-core --bench tracking

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use std::hint::black_box;
use std::time::Instant;
use strata_core::exec::vergence::Marker;
use strata_core::vision::ga::{PoseTracker, TrackerOptions};
use strata_core::vision::render::{Backdrop, ColourClass, ColourMap, Image, Renderer};
use strata_core::vision::tracking::{views, MarkerModel, Sampling};
use strata_core::vision::Pinhole;

const LENS: Pinhole = Pinhole {
    fx: 600.0,
    fy: 600.0,
    cx: 320.0,
    cy: 240.0,
    width: 640,
    height: 480,
};

fn tracking(cr: &mut Criterion) {
    let marker = Marker::three_spheres();
    let model = MarkerModel::spheres_sampled(marker.spheres.clone(), &Sampling::tracking());
    let classes: Vec<ColourClass> = marker.colours.iter().map(|&c| ColourClass::of(c)).collect();
    let renderer = Renderer::new(LENS, Backdrop::default()).unwrap();
    // The cameras 545 mm above the marker, looking down, 100 mm apart.
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let cams = [-0.05, 0.05]
        .map(|x| Isometry3::from_parts(nalgebra::Translation3::new(x, 0.0, 0.545), down));
    let truth = |t: f64| Isometry3::translation(0.15 * (1.256 * t).cos(), 0.0, 0.0);
    let mut images = [Image::new(1, 1), Image::new(1, 1)];

    let mut frame = 0u64;
    cr.bench_function("tracking/render_stereo_640x480", |b| {
        b.iter(|| {
            let balls = marker.balls(&truth(frame as f64 / 30.0));
            for (c, image) in cams.iter().zip(images.iter_mut()) {
                renderer.render(c, black_box(&balls), frame, image);
            }
            frame += 1;
        })
    });

    // A generation on a fixed rendered pair (the tracker converged on it first).
    let pose = truth(0.0);
    let balls = marker.balls(&pose);
    for (c, image) in cams.iter().zip(images.iter_mut()) {
        renderer.render(c, &balls, 0, image);
    }
    let maps = [0, 1].map(|i| ColourMap::new(&images[i], &classes));
    let seen = views(&cams, LENS, &maps);
    let mut tracker = PoseTracker::new(model.clone(), TrackerOptions::default(), &pose).unwrap();
    for _ in 0..30 {
        tracker.step(&seen);
    }
    cr.bench_function("tracking/ga_generation_100_stereo", |b| {
        b.iter(|| tracker.step(black_box(&seen)))
    });

    // A generation on a fresh pair, as in a run: each frame rendered (untimed) as the
    // target swings on, its colour maps made and read for the first time (timed).
    let mut t = PoseTracker::new(model.clone(), TrackerOptions::default(), &truth(0.0)).unwrap();
    let mut k = 0u64;
    cr.bench_function("tracking/ga_generation_100_stereo_fresh", |b| {
        b.iter_batched_ref(
            || {
                let balls = marker.balls(&truth(k as f64 / 30.0));
                let mut pair = [Image::new(1, 1), Image::new(1, 1)];
                for (c, image) in cams.iter().zip(pair.iter_mut()) {
                    renderer.render(c, &balls, k, image);
                }
                k += 1;
                pair
            },
            |pair| {
                let maps = [0, 1].map(|i| ColourMap::new(&pair[i], &classes));
                t.step(&views(&cams, LENS, &maps))
            },
            BatchSize::PerIteration,
        )
    });

    // The figures, on one core: rendering and tracking 300 frames of the ω = 1.256 swing.
    let mut t = PoseTracker::new(model, TrackerOptions::default(), &truth(0.0)).unwrap();
    let (mut render, mut track, mut err) = (0.0, 0.0, 0.0f64);
    let frames = 300;
    for k in 0..frames {
        let p = truth(k as f64 / 30.0);
        let balls = marker.balls(&p);
        let t0 = Instant::now();
        for (c, image) in cams.iter().zip(images.iter_mut()) {
            renderer.render(c, &balls, k, image);
        }
        render += t0.elapsed().as_secs_f64();
        let maps = [0, 1].map(|i| ColourMap::new(&images[i], &classes));
        let seen = views(&cams, LENS, &maps);
        let t1 = Instant::now();
        let e = t.step(&seen);
        track += t1.elapsed().as_secs_f64();
        if k >= 150 {
            err = err.max((e.pose.translation.vector - p.translation.vector).norm());
        }
    }
    println!(
        "renderer: {:.0} stereo frames/s; GA: {:.0} generations/s (100 individuals, 2 × 640×480); worst error over the last 150 frames {:.1} mm",
        frames as f64 / render,
        frames as f64 / track,
        err * 1000.0
    );
}

criterion_group!(benches, tracking);
criterion_main!(benches);
