// hello_cell.rhai — a UR5 with a parallel gripper at the corner of a table, a box on it.
// Prints the tool pose at two configurations, the tool Jacobian, and collision status.
//
//   cargo run --release -- run scripts/hello_cell.rhai

let cell = cell("hello cell");
let ur5 = cell.robot("ur5", "robots/ur5_gripper.urdf");           // SRDF beside it: allowed pairs
cell.obstacle("table", box(0.6, 1.0, 0.04), at(0.45, 0.0, -0.02)); // top face at z = 0
// 0.1 mm above the table, as in HPP's version of this cell: resting on it is contact.
let cube = cell.object("box", box(0.05, 0.05, 0.05), at(0.45, -0.25, 0.0251));

print(cell);
print(`joints: ${ur5.joints}`);

// Upright and folded: clear of everything.
let home = ur5.config([0.0, -PI / 2, PI / 2, -PI / 2, -PI / 2, 0.0]);
// Shoulder lowered so the forearm sweeps through the table top.
let down = ur5.config([0.0, 0.3, 0.9, -PI / 2, -PI / 2, 0.0]);

for named in [["home", home], ["down", down]] {
    let name = named[0];
    let q = named[1];
    print(`--- ${name}: q = ${ur5.q(q)}`);
    print(`tool pose: ${ur5.fk("gripper_frame", q)}`);
    print(`in collision: ${cell.in_collision(q)} ${cell.collisions(q)}`);
    print(`clearance: ${cell.distance(q)} m`);
}

print("tool Jacobian at home (rows vx vy vz wx wy wz; world axes at the tool):");
print(ur5.jacobian("gripper_frame", home));
print(`straight path home -> down is free: ${cell.path_free(home, down)}`);
