//! Relative-pose constraints between two frames of a model, with Jacobians.
//!
//! The error of frame `b` relative to frame `a` against a target `T*` (the desired
//! `T_a⁻¹ T_b`) is R³ × SO(3), as in HPP's RelativeTransformationR3xSO3:
//! `e = [R*ᵀ(R_aᵀ(p_b − p_a) − t*), log(R*ᵀ R_aᵀ R_b)]`, masked component-wise.

use crate::math::{hat, log_so3};
use crate::model::{forward_kinematics, frame_jacobian, Anchor, Data, Model, ReferenceFrame};
use crate::solve::Function;
use nalgebra::{DMatrix, DVector, Isometry3, Matrix3, Vector3};

/// `T_a⁻¹ T_b = target`, on the components where `mask` is true.
#[derive(Debug, Clone, PartialEq)]
pub struct RelativePose {
    /// What the constraint is (for failure reports).
    pub name: String,
    /// The reference frame.
    pub a: Anchor,
    /// The constrained frame.
    pub b: Anchor,
    /// Desired pose of b in a.
    pub target: Isometry3<f64>,
    /// Components `x y z rx ry rz` that are constrained.
    pub mask: [bool; 6],
}

/// SO(3) right-Jacobian inverse: `d log(R) = Jr⁻¹(φ) ω_body`.
fn right_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
    let t = phi.norm();
    let w = hat(phi);
    let c = if t < 1e-4 {
        1.0 / 12.0 + t * t / 720.0
    } else {
        1.0 / (t * t) - (1.0 + t.cos()) / (2.0 * t * t.sin())
    };
    Matrix3::identity() + w * 0.5 + w * w * c
}

impl RelativePose {
    /// Number of constrained components.
    pub fn dim(&self) -> usize {
        self.mask.iter().filter(|m| **m).count()
    }

    /// The full 6-D error at the current kinematics (call FK first).
    pub fn error(&self, data: &Data) -> [f64; 6] {
        let (ta, tb) = (self.a.pose(data), self.b.pose(data));
        let rel = ta.inverse() * tb;
        let t = self
            .target
            .rotation
            .inverse_transform_vector(&(rel.translation.vector - self.target.translation.vector));
        let r = log_so3(&(self.target.rotation.inverse() * rel.rotation));
        [t.x, t.y, t.z, r.x, r.y, r.z]
    }

    /// Write the masked error and its Jacobian (rows from `row`) at `q`; FK must be
    /// current in `data`, whose Jacobian buffer is overwritten.
    pub fn eval_into(
        &self,
        model: &Model,
        data: &mut Data,
        value: &mut DVector<f64>,
        jac: &mut DMatrix<f64>,
        row: usize,
    ) {
        let full = self.error(data);
        let (ta, tb) = (self.a.pose(data), self.b.pose(data));
        let nv = model.nv();
        // Point Jacobians (world axes) of both anchors.
        let mut anchor_jac = |an: &Anchor, p: &Vector3<f64>| -> DMatrix<f64> {
            frame_jacobian(model, data, an.link, ReferenceFrame::LocalWorldAligned);
            let mut j = DMatrix::from_fn(6, nv, |r, c| data.jacobian[(r, c)]);
            let r = p - data.link_poses[an.link].translation.vector;
            let shift = hat(&r);
            for c in 0..nv {
                let w = Vector3::new(j[(3, c)], j[(4, c)], j[(5, c)]);
                let dv = shift * w;
                for k in 0..3 {
                    j[(k, c)] -= dv[k];
                }
            }
            j
        };
        let (pa, pb) = (ta.translation.vector, tb.translation.vector);
        let ja = anchor_jac(&self.a, &pa);
        let jb = anchor_jac(&self.b, &pb);
        let ra = ta.rotation.to_rotation_matrix().into_inner();
        let rb = tb.rotation.to_rotation_matrix().into_inner();
        let rt = self.target.rotation.to_rotation_matrix().into_inner();
        let phi = Vector3::new(full[3], full[4], full[5]);
        let jr = right_jacobian_inverse(&phi);
        let d = hat(&(pb - pa));
        for c in 0..nv {
            let va = Vector3::new(ja[(0, c)], ja[(1, c)], ja[(2, c)]);
            let wa = Vector3::new(ja[(3, c)], ja[(4, c)], ja[(5, c)]);
            let vb = Vector3::new(jb[(0, c)], jb[(1, c)], jb[(2, c)]);
            let wb = Vector3::new(jb[(3, c)], jb[(4, c)], jb[(5, c)]);
            let dt = rt.transpose() * (ra.transpose() * (vb - va + d * wa));
            let dr = jr * (rb.transpose() * (wb - wa));
            let col = [dt.x, dt.y, dt.z, dr.x, dr.y, dr.z];
            let mut r = row;
            for (&on, &x) in self.mask.iter().zip(&col) {
                if on {
                    jac[(r, c)] = x;
                    r += 1;
                }
            }
        }
        let mut r = row;
        for (&on, &x) in self.mask.iter().zip(&full) {
            if on {
                value[r] = x;
                r += 1;
            }
        }
    }
}

/// Several relative poses as one function of the configuration (for the projector).
pub struct ConstraintSet<'m> {
    model: &'m Model,
    data: Data,
    /// The constraints.
    pub constraints: Vec<RelativePose>,
    dim: usize,
}

impl<'m> ConstraintSet<'m> {
    /// The set over `model`.
    pub fn new(model: &'m Model, constraints: Vec<RelativePose>) -> Self {
        let dim = constraints.iter().map(RelativePose::dim).sum();
        ConstraintSet {
            model,
            data: Data::new(model),
            constraints,
            dim,
        }
    }
    /// The stacked masked errors at `q`.
    pub fn errors(&mut self, q: &DVector<f64>) -> DVector<f64> {
        let mut v = DVector::zeros(self.dim);
        let mut j = DMatrix::zeros(self.dim, self.model.nv());
        self.eval(q, &mut v, &mut j);
        v
    }
}

impl Function for ConstraintSet<'_> {
    fn dim(&self) -> usize {
        self.dim
    }
    fn eval(&mut self, q: &DVector<f64>, value: &mut DVector<f64>, jacobian: &mut DMatrix<f64>) {
        forward_kinematics(self.model, &mut self.data, q);
        let mut row = 0;
        for c in &self.constraints {
            c.eval_into(self.model, &mut self.data, value, jacobian, row);
            row += c.dim();
        }
    }
}
