//! The cost of a task written as a Rhai closure: one evaluation of the closure of
//! book/src/control.md (tool height of the UR5: forward kinematics and a Jacobian through
//! the DSL, a map returned). The executor calls it three times per control tick.
//!
//! cargo bench -p strata-dsl --bench closure

use criterion::{criterion_group, criterion_main, Criterion};
use rhai::{Dynamic, FnPtr};
use std::hint::black_box;
use std::path::PathBuf;
use strata_dsl::api::Config;
use strata_dsl::{Session, SessionOptions};

const SCRIPT: &str = r#"
let cell = cell("lift");
let ur5 = cell.robot("ur5", "robots/ur5_gripper.urdf");
let q = ur5.config([0.1, -1.2, 1.3, -1.6, -1.5, 0.2]);
let f = |q| {
    let p = ur5.fk("wrist_3_link", q);
    let j = ur5.jacobian("wrist_3_link", q);
    #{ value: [p.z], jacobian: [j.to_array()[2]] }
};
let g = |q| #{ value: [0.0], jacobian: [[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]] };
"#;

fn closure(c: &mut Criterion) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut s = Session::new(SessionOptions {
        script_dir: root,
        ..Default::default()
    });
    let ast = s.compile("bench", SCRIPT).expect("compiles");
    s.engine
        .run_ast_with_scope(&mut s.scope, &ast)
        .expect("runs");
    let q = s.scope.get_value::<Config>("q").expect("q");
    for (name, label) in [
        ("f", "rhai task: tool height (fk + jacobian)"),
        ("g", "rhai task: constant map (call overhead)"),
    ] {
        let f = s.scope.get_value::<FnPtr>(name).expect("closure");
        c.bench_function(label, |b| {
            b.iter(|| {
                let out: Dynamic = f
                    .call(&s.engine, &ast, (black_box(q.clone()),))
                    .expect("runs");
                out
            })
        });
    }
}

criterion_group!(benches, closure);
criterion_main!(benches);
