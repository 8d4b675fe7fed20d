//! The 1-step GA pose tracker on the synthetic protocol of its fitness (the book's "Pose
//! tracking and eye-vergence"): a stereo pair 100 mm apart looking along +z, the marker of
//! three coloured spheres moving as (150 cos ωt, 0, 545) mm, one generation per frame at
//! 30 fps. The figures asserted are the ones measured here and written in the book.

use nalgebra::{Isometry3, Point3, Vector3};
use strata_core::math::fit_sinusoid;
use strata_core::vision::blobs::LeastSquaresTracker;
use strata_core::vision::ga::{Encoding, Estimate, PoseTracker, TrackerOptions};
use strata_core::vision::render::{Backdrop, Ball, ColourClass, ColourMap, Image, Renderer, Rgb};
use strata_core::vision::tracking::{views, DiscMap, MarkerModel, MarkerSphere, Sampling, View};
use strata_core::vision::Pinhole;

const LENS: Pinhole = Pinhole {
    fx: 600.0,
    fy: 600.0,
    cx: 320.0,
    cy: 240.0,
    width: 640,
    height: 480,
};

const COLOURS: [Rgb; 3] = [[220, 40, 40], [40, 200, 40], [40, 70, 230]];

fn marker() -> MarkerModel {
    let s = |x: f64, y: f64, r: f64, colour| MarkerSphere {
        centre: Vector3::new(x, y, 0.0),
        radius: r,
        colour,
    };
    MarkerModel::spheres_sampled(
        vec![
            s(0.0, 0.0, 0.020, 0),
            s(0.060, 0.0, 0.015, 1),
            s(0.0, 0.060, 0.015, 2),
        ],
        &Sampling::tracking(),
    )
}

fn cameras() -> [Isometry3<f64>; 2] {
    [
        Isometry3::translation(-0.05, 0.0, 0.0),
        Isometry3::translation(0.05, 0.0, 0.0),
    ]
}

/// What the cameras see: the protocol's discs, or rendered images over clutter.
enum Eyes {
    Discs,
    Rendered(Renderer, [Image; 2]),
}

impl Eyes {
    fn rendered(backdrop: Backdrop) -> Eyes {
        Eyes::Rendered(
            Renderer::new(LENS, backdrop).unwrap(),
            [Image::new(1, 1), Image::new(1, 1)],
        )
    }
}

/// How a run went, after the first 5 s (and from 3 s after the target reappears).
#[derive(Debug)]
struct Run {
    rms: [f64; 3],
    rotation_deg: f64,
    worst: f64,
    gain: f64,
    delay: f64,
    fitness: f64,
    /// How long after the target reappeared the error first fell under 20 mm (s).
    reacquired: Option<f64>,
}

trait Tracker {
    fn frame(&mut self, views: &[View<'_>]) -> Estimate;
}
impl Tracker for PoseTracker {
    fn frame(&mut self, views: &[View<'_>]) -> Estimate {
        self.step(views)
    }
}
impl Tracker for LeastSquaresTracker {
    fn frame(&mut self, views: &[View<'_>]) -> Estimate {
        self.step(views)
    }
}

/// Runs `tracker` on the target at `truth(t)` for `seconds` at 30 fps.
fn run(
    tracker: &mut dyn Tracker,
    eyes: &mut Eyes,
    truth: &dyn Fn(f64) -> Isometry3<f64>,
    omega: f64,
    seconds: f64,
    hidden: (f64, f64),
) -> Run {
    let model = marker();
    let classes: Vec<ColourClass> = COLOURS.iter().map(|&c| ColourClass::of(c)).collect();
    let cams = cameras();
    let frames = (seconds * 30.0) as usize;
    let mut xs = Vec::new();
    let (mut se, mut rot, mut worst, mut fit, mut n) = ([0.0; 3], 0.0, 0.0f64, 0.0, 0.0);
    let mut reacquired = None;
    for k in 0..frames {
        let t = k as f64 / 30.0;
        let pose = truth(t);
        let est = match eyes {
            Eyes::Discs => {
                let maps = cams.map(|c| DiscMap::of(&model, &pose, &c, &LENS));
                let seen = views(&cams, LENS, &maps);
                tracker.frame(&seen)
            }
            Eyes::Rendered(r, images) => {
                let shown = !(hidden.0..hidden.1).contains(&t);
                let balls: Vec<Ball> = model
                    .parts
                    .iter()
                    .filter(|_| shown)
                    .map(|p| Ball {
                        centre: pose * Point3::from(p.centre),
                        radius: p.radius,
                        colour: COLOURS[p.colour],
                    })
                    .collect();
                for (c, image) in cams.iter().zip(images.iter_mut()) {
                    r.render(c, &balls, k as u64, image);
                }
                let maps = [0, 1].map(|i| ColourMap::new(&images[i], &classes));
                let seen = views(&cams, LENS, &maps);
                tracker.frame(&seen)
            }
        };
        let error = (est.pose.translation.vector - pose.translation.vector).norm();
        if t >= hidden.1 && hidden.1 > 0.0 && reacquired.is_none() && error < 0.020 {
            reacquired = Some(t - hidden.1);
        }
        if t >= 5.0 && !(hidden.0..hidden.1 + 3.0).contains(&t) {
            let d = est.pose.translation.vector - pose.translation.vector;
            for i in 0..3 {
                se[i] += d[i] * d[i];
            }
            let a = est.pose.rotation.angle_to(&pose.rotation);
            rot += a * a;
            worst = worst.max(d.norm());
            fit += est.fitness;
            n += 1.0;
            xs.push((t, est.pose.translation.x));
        }
    }
    let s = fit_sinusoid(&xs, omega).unwrap();
    Run {
        rms: se.map(|e| (e / n).sqrt() * 1000.0),
        rotation_deg: (rot / n).sqrt().to_degrees(),
        worst: worst * 1000.0,
        gain: s.amplitude / 0.150,
        delay: s.delay,
        fitness: fit / n,
        reacquired,
    }
}

fn sideways(omega: f64) -> impl Fn(f64) -> Isometry3<f64> {
    move |t| Isometry3::translation(0.150 * (omega * t).cos(), 0.0, 0.545)
}

fn clutter() -> Backdrop {
    Backdrop {
        height: 0.62,
        // The cameras look along +z: the light comes from their side.
        light: Vector3::new(0.3, -0.2, -1.0),
        ..Backdrop::default()
    }
}

const ALWAYS: (f64, f64) = (-1.0, -1.0);

/// A GA of `options` over 20 s of the sideways motion at `omega`, on cluttered images.
fn on_clutter(options: TrackerOptions, omega: f64) -> Run {
    let truth = sideways(omega);
    let mut t = PoseTracker::new(marker(), options, &truth(0.0)).unwrap();
    run(
        &mut t,
        &mut Eyes::rendered(clutter()),
        &truth,
        omega,
        20.0,
        ALWAYS,
    )
}

/// Lock held over 20 s at every ω on rendered images over clutter (a tenth of the blocks
/// saturated, the markers' hues among them) with pixel noise: the figures of the book's
/// table, with a margin. Depth and tilt are the worst tracked, as the landscape said.
#[test]
fn real_genes_hold_lock_on_cluttered_images_at_every_omega() {
    for omega in [0.314, 0.628, 1.256] {
        let r = on_clutter(TrackerOptions::default(), omega);
        println!(
            "ω {omega}: RMS x {:.2} y {:.2} z {:.2} mm, rotation {:.1}°, worst {:.1} mm, gain {:.3}, delay {:.3} s, F {:.2}",
            r.rms[0], r.rms[1], r.rms[2], r.rotation_deg, r.worst, r.gain, r.delay, r.fitness
        );
        // Lock: never off by more than two radii of the big sphere; across and up a few
        // millimetres, depth and tilt (the weak directions) several times that.
        assert!(
            r.worst < 40.0 && r.rms[0] < 3.0 && r.rms[1] < 2.0,
            "ω {omega}: {r:?}"
        );
        assert!(r.rms[2] < 12.0 && r.rotation_deg < 17.0, "ω {omega}: {r:?}");
        assert!(
            (r.gain - 1.0).abs() < 0.015 && r.delay.abs() < 0.04,
            "{r:?}"
        );
        assert!(r.fitness > 0.7 && r.fitness < 0.9, "{r:?}");
    }
}

/// The encodings compared on the protocol's discs, the range centred on the motion for
/// both: real genes track closer in every component than 12-bit ones with the same
/// selection, elites, local share and prediction (binary's local move, one low-order bit
/// flip a gene, is a fixed step of 1–128 codes where the real step's scale is drawn).
#[test]
fn real_genes_track_closer_than_binary_genes() {
    let omega = 0.628;
    let truth = sideways(omega);
    let runs: Vec<Run> = [Encoding::Real, Encoding::Binary]
        .map(|enc| {
            let o = TrackerOptions {
                centre: Some([0.0, 0.0, 0.545]),
                ..TrackerOptions::with_encoding(enc)
            };
            let mut t = PoseTracker::new(marker(), o, &truth(0.0)).unwrap();
            run(&mut t, &mut Eyes::Discs, &truth, omega, 20.0, ALWAYS)
        })
        .into();
    let (real, binary) = (&runs[0], &runs[1]);
    assert!(
        (real.rms[0] - 1.25).abs() < 0.02 && (binary.rms[0] - 1.85).abs() < 0.02,
        "{runs:?}"
    );
    for k in 0..3 {
        assert!(real.rms[k] < binary.rms[k], "{runs:?}");
    }
    assert!(
        real.rotation_deg < binary.rotation_deg && real.worst < binary.worst,
        "{runs:?}"
    );
}

/// The baseline: on clean images the least-squares fit beats the GA (0.18 mm across and
/// 1.3° against about 1 mm and 8°); with a tenth of the table's blocks saturated it is
/// pulled off and never comes back (worst 58 mm, 60° of rotation), where the GA holds
/// (worst under 40 mm, 13°): its outer band penalises a model that covers clutter.
#[test]
fn the_least_squares_fit_wins_on_clean_images_and_is_lost_in_clutter() {
    let omega = 0.628;
    let truth = sideways(omega);
    let clean = Backdrop {
        distractors: 0.0,
        ..clutter()
    };
    let mut ls = LeastSquaresTracker::new(marker(), &truth(0.0));
    let ls_clean = run(
        &mut ls,
        &mut Eyes::rendered(clean.clone()),
        &truth,
        omega,
        20.0,
        ALWAYS,
    );
    let mut ga = PoseTracker::new(marker(), TrackerOptions::default(), &truth(0.0)).unwrap();
    let ga_clean = run(
        &mut ga,
        &mut Eyes::rendered(clean),
        &truth,
        omega,
        20.0,
        ALWAYS,
    );
    assert!(
        ls_clean.rms[0] < 0.25 && ls_clean.rotation_deg < 2.0,
        "{ls_clean:?}"
    );
    assert!(ls_clean.rms[0] < ga_clean.rms[0] && ls_clean.rms[2] < ga_clean.rms[2]);
    let mut ls = LeastSquaresTracker::new(marker(), &truth(0.0));
    let ls_clutter = run(
        &mut ls,
        &mut Eyes::rendered(clutter()),
        &truth,
        omega,
        20.0,
        ALWAYS,
    );
    let mut ga = PoseTracker::new(marker(), TrackerOptions::default(), &truth(0.0)).unwrap();
    let ga_clutter = run(
        &mut ga,
        &mut Eyes::rendered(clutter()),
        &truth,
        omega,
        20.0,
        ALWAYS,
    );
    assert!(
        ls_clutter.worst > 50.0 && ls_clutter.rotation_deg > 45.0,
        "{ls_clutter:?}"
    );
    assert!(
        ga_clutter.worst < 40.0 && ga_clutter.rotation_deg < 15.0,
        "{ga_clutter:?}"
    );
}

/// The same seed replays the same estimates; another seed gives others; bad options are
/// refused with the option named.
#[test]
fn the_tracker_replays_per_seed_and_checks_its_options() {
    let truth = sideways(1.256);
    let estimates = |seed| {
        let o = TrackerOptions {
            seed,
            ..TrackerOptions::default()
        };
        let mut t = PoseTracker::new(marker(), o, &truth(0.0)).unwrap();
        let model = marker();
        let cams = cameras();
        (0..30)
            .map(|k| {
                let pose = truth(k as f64 / 30.0);
                let maps = cams.map(|c| DiscMap::of(&model, &pose, &c, &LENS));
                let seen = views(&cams, LENS, &maps);
                t.step(&seen).pose
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(estimates(7), estimates(7));
    assert_ne!(estimates(7), estimates(8));
    let start = truth(0.0);
    for (o, what) in [
        (
            TrackerOptions {
                population: 2,
                ..TrackerOptions::default()
            },
            "population",
        ),
        (
            TrackerOptions {
                elites: 100,
                ..TrackerOptions::default()
            },
            "elites",
        ),
        (
            TrackerOptions {
                mutation: 1.5,
                ..TrackerOptions::default()
            },
            "mutation",
        ),
        (
            TrackerOptions {
                steps: (0.1, 0.01),
                ..TrackerOptions::default()
            },
            "steps",
        ),
        (
            TrackerOptions {
                position_range: f64::NAN,
                ..TrackerOptions::default()
            },
            "position_range",
        ),
    ] {
        let e = PoseTracker::new(marker(), o, &start)
            .unwrap_err()
            .to_string();
        assert!(e.contains(what), "{e}");
    }
}

/// Recovery after loss: the target hidden for half a second at 8 s while it moves at
/// 188 mm/s (ω = 1.256, through the middle of its swing). While it is hidden the GA locks
/// on clutter of its colours (fitness 0.23, under the 0.3 that counts as lost), and
/// after it reappears it finds it again within 2 s, from immigrants seeded at pixels of
/// the big sphere's colour: from 3 s on it is locked (worst under 45 mm). The
/// least-squares fit, on clean images, waits where it lost the target until the swing
/// brings the target back through its windows, over 2 s later.
#[test]
fn after_the_target_is_hidden_the_ga_finds_it_again_and_the_fit_does_not() {
    let omega = 1.256;
    let truth = sideways(omega);
    let mut t = PoseTracker::new(marker(), TrackerOptions::default(), &truth(0.0)).unwrap();
    let ga = run(
        &mut t,
        &mut Eyes::rendered(clutter()),
        &truth,
        omega,
        20.0,
        (8.0, 8.5),
    );
    let clean = Backdrop {
        distractors: 0.0,
        ..clutter()
    };
    let mut t = LeastSquaresTracker::new(marker(), &truth(0.0));
    let ls = run(
        &mut t,
        &mut Eyes::rendered(clean),
        &truth,
        omega,
        20.0,
        (8.0, 8.5),
    );
    assert!(ga.worst < 45.0 && ga.rms[0] < 5.0, "{ga:?}");
    let (g, l) = (
        ga.reacquired.unwrap(),
        ls.reacquired.unwrap_or(f64::INFINITY),
    );
    println!("reacquired after {g:.2} s (GA) and {l:.2} s (least squares)");
    assert!(g < 2.0 && l > g + 0.5, "{ga:?} {ls:?}");
}

/// The original operator set (60 individuals, 12 elites, 12-bit genes with single-point
/// crossover and bit flips, no local share, no prediction), its range centred on the
/// motion, loses the target at ω = 1.256 (x RMS 72 mm, worst 261 mm); these operators
/// hold it (3 mm, worst 31 mm). Without the local share they hold it badly (11 mm, worst
/// 67 mm): the figures of the book's table.
#[test]
fn the_original_operators_lose_lock_where_these_hold() {
    let d = TrackerOptions::default();
    let omega = 1.256;
    let runs: Vec<Run> = [
        TrackerOptions {
            population: 60,
            elites: 12,
            local: 0.0,
            predict: false,
            average: 1,
            centre: Some([0.0, 0.0, 0.545]),
            ..TrackerOptions::with_encoding(Encoding::Binary)
        },
        TrackerOptions {
            local: 0.0,
            ..d.clone()
        },
        d,
    ]
    .into_iter()
    .map(|o| on_clutter(o, omega))
    .collect();
    assert!(
        runs[0].worst > 200.0 && runs[0].rms[0] > 50.0,
        "{:?}",
        runs[0]
    );
    assert!(
        runs[1].worst > 50.0 && runs[1].rms[0] > 8.0,
        "{:?}",
        runs[1]
    );
    assert!(
        runs[2].worst < 35.0 && runs[2].rms[0] < 3.5,
        "{:?}",
        runs[2]
    );
}
