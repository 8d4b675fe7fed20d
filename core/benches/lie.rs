//! Lie brackets and steering: the P. Hall basis of 4 generators to order 6 (964
//! elements), a bracket three deep of the free nilpotent system of step 3 on R^5
//! (`[X1,[X1,[X1,X2]]]`, 7 field evaluations on jets of up to 8 coefficients), and a whole
//! Lafferriere–Sussmann steering of the unicycle to (0.3, 0.2, 0.4) (three passes to
//! 1e-10, the P. Hall coordinates integrated over 400 RK4 steps each).
//!
//! The four-finger ball: one bracket three deep of two of the built-in rolling fields
//! (`[roll1,[roll1,[roll1,roll2]]]` on R^15, rolling fingertips of 1 cm on a ball of 5
//! cm), and planning the whole rotation about (0.287, 0, −0.958) by 7.308 rad (63 cycles,
//! the last iterated to 1e-10).
//!
//! cargo bench -p strata-core --bench lie

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::DVector;
use nalgebra::{UnitQuaternion, Vector3};
use std::hint::black_box;
use strata_core::lie::{
    bracket, steer, Analytic, Ball, BallFinger, BallState, GaitOptions, HallBasis, Jet, LieAlgebra,
    SteerOptions, VectorField,
};

fn c(v: f64) -> Jet {
    Jet::constant(v)
}

fn lie(cr: &mut Criterion) {
    cr.bench_function("hall_basis/m4_order6", |b| {
        b.iter(|| HallBasis::new(black_box(4), black_box(6)).unwrap().len())
    });
    let g1 = Analytic::new("g1", 5, |_| vec![c(1.0), c(0.0), c(0.0), c(0.0), c(0.0)]);
    let g2 = Analytic::new("g2", 5, |x| {
        vec![
            c(0.0),
            c(1.0),
            x[0].clone(),
            &x[0] * &x[0] * 0.5,
            &x[0] * &x[1],
        ]
    });
    let fields: [&dyn VectorField; 2] = [&g1, &g2];
    let basis = HallBasis::new(2, 4).unwrap();
    let p = [0.3, -0.7, 0.1, 0.2, 0.5];
    cr.bench_function("bracket/depth3_step3_system", |b| {
        b.iter(|| bracket(&fields, &basis, black_box(5), black_box(&p)).unwrap())
    });
    let drive = Analytic::new("drive", 3, |x| vec![x[2].cos(), x[2].sin(), c(0.0)]);
    let turn = Analytic::new("turn", 3, |_| vec![c(0.0), c(0.0), c(1.0)]);
    let unicycle: [&dyn VectorField; 2] = [&drive, &turn];
    let algebra = LieAlgebra::new(HallBasis::new(2, 2).unwrap()).unwrap();
    let (x0, goal) = (DVector::zeros(3), DVector::from_vec(vec![0.3, 0.2, 0.4]));
    let o = SteerOptions::default();
    let s = steer(&unicycle, &algebra, &x0, &goal, &o).unwrap();
    println!("unicycle steering: errors per pass {:?}", s.errors());
    cr.bench_function("steer/unicycle_to_0.3_0.2_0.4", |b| {
        b.iter(|| steer(&unicycle, &algebra, black_box(&x0), &goal, &o).unwrap())
    });
    let homes = [(0.0, 0.3), (1.5, -0.3), (3.1, 0.3), (4.6, -0.3)];
    let fingers = homes
        .iter()
        .enumerate()
        .map(|(i, &(az, el)): (usize, &(f64, f64))| {
            BallFinger::new(
                &format!("f{}", i + 1),
                Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()),
            )
            .unwrap()
        })
        .collect();
    let ball = Ball::new(0.05, 0.01, fingers).unwrap();
    let every = [0, 1, 2, 3];
    let r1 = ball.roll("roll1", Vector3::x_axis(), &every).unwrap();
    let r2 = ball.roll("roll2", Vector3::y_axis(), &every).unwrap();
    let rolls: [&dyn VectorField; 2] = [&r1, &r2];
    let x = ball.state(&[(0.02, -0.01); 4]).unwrap();
    cr.bench_function("bracket/depth3_rolling_fingertips", |b| {
        b.iter(|| bracket(&rolls, &basis, black_box(5), black_box(x.as_slice())).unwrap())
    });
    let point = Ball::new(0.05, 0.0, ball.fingers.clone()).unwrap();
    let from = BallState {
        orientation: UnitQuaternion::identity(),
        contacts: vec![(0.0, 0.0); 4],
    };
    let axis = Vector3::new(0.287, 0.0, -0.958);
    let o = GaitOptions::default();
    let g = point.rotate(&from, axis, 7.308, &o).unwrap();
    println!(
        "ball gait: {} cycles, {} finger switches, orientation error {:.2e} rad",
        g.cycles.len(),
        g.lifts,
        g.error
    );
    cr.bench_function("gait/ball_7.308_rad", |b| {
        b.iter(|| point.rotate(black_box(&from), axis, 7.308, &o).unwrap())
    });
}

criterion_group!(benches, lie);
criterion_main!(benches);
