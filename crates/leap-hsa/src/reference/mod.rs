//! Nonlinear reference solver of the HSA lattice: the same lattice as the
//! production model, solved as a geometrically nonlinear structure instead of
//! a linear stiffness about a rebuilt rest path.
//!
//! * [`corotational`]: the beam element (consistent tangent with geometric
//!   stiffness).
//! * [`structure`]: the lattice at its stress-free rest state as nodes and
//!   elements, hinge nodes kept, free DOF numbered level by level.
//! * [`profile`]: the profile LDL^T solver of the tangent.
//! * [`newton`]: assembly, Newton, displacement stepping with step cutting.
//! * [`buckling`]: the weakest mode of the geometric-stiffness eigenproblem.
//! * [`pull`], [`post_buckling`]: the lattice pulled 3 mm and buckled 6 mm
//!   along its rest path, what the production model's tension and buckling
//!   laws take from the reference.
//! * [`prestress`]: the lattice as built twisted along the production
//!   model's rest path, the axial force it carries there.
//!
//! # Boundary condition
//! As in recordings: the base cap is fixed and the top cap's whole pose is
//! prescribed (both caps rigid). The twist of the top is part of that pose,
//! so the hand's compliant holder is handled as the production model's
//! recordings handle it: the recorder settles the twist in the holder and
//! records the settled pose; the reference is given that settled pose
//! (it does not re-settle the twist with its own torque). The lattice twist
//! needs no branch hint: the solver is warm-started along the trajectory, so
//! its state carries the turn the pose alone cannot tell.
//!
//! The reference is elastic: it answers the production model's fully relaxed
//! (quasi-static) wrench, with the same relaxed modulus.

pub mod buckling;
pub mod corotational;
pub mod newton;
pub mod post_buckling;
pub mod prestress;
pub mod profile;
pub mod pull;
pub mod structure;

use nalgebra::{Isometry3, Matrix6, UnitQuaternion, Vector3, Vector6};

use crate::lattice::{self, Deviations, Params};
use crate::spec::{HsaError, HsaSpec};
use newton::{NewtonOptions, SolveStats};
use structure::{State, Structure, StructureOptions};

/// A reference solver of one HSA, holding its current equilibrium (warm start).
#[derive(Clone, Debug)]
pub struct ReferenceSolver {
    label: String,
    structure: Structure,
    state: State,
    pub options: NewtonOptions,
    /// Statistics of the last solve.
    pub last: SolveStats,
}

fn rot_z(a: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a)
}

impl ReferenceSolver {
    /// The reference of `spec` with the calibrated materials, one element per link.
    pub fn new(spec: &HsaSpec) -> Result<ReferenceSolver, HsaError> {
        ReferenceSolver::with(spec, &Params::default(), &StructureOptions::default())
    }

    pub fn with(
        spec: &HsaSpec,
        params: &Params,
        opts: &StructureOptions,
    ) -> Result<ReferenceSolver, HsaError> {
        spec.validate()?;
        let dev = Deviations::of(spec.specimen);
        let lat = lattice::build_lattice(spec, &dev, 0.0, params);
        let structure = Structure::of_lattice(&lat, opts);
        let state = structure.rest_state();
        Ok(ReferenceSolver {
            label: if spec.damage.is_empty() {
                "intact".to_string()
            } else {
                spec.damage.to_string()
            },
            structure,
            state,
            options: NewtonOptions::default(),
            last: SolveStats::default(),
        })
    }

    pub fn structure(&self) -> &Structure {
        &self.structure
    }

    /// The top pose of the unloaded lattice (base frame, servo 0).
    pub fn rest_pose(&self) -> Isometry3<f64> {
        self.structure.rest_state().top
    }

    /// Back to the unloaded rest state (forgets the trajectory).
    pub fn reset(&mut self) {
        self.state = self.structure.rest_state();
    }

    fn error(&self, what: String) -> HsaError {
        HsaError::NoEquilibrium {
            damage: self.label.clone(),
            what,
        }
    }

    /// Equilibrium at top pose `top_in_base` (base turned by `servo_rad`),
    /// reached from the current state; the wrench the HSA exerts on its base
    /// (about the base origin, base frame, as [`crate::HsaModel`] reports it).
    pub fn solve(
        &mut self,
        top_in_base: &Isometry3<f64>,
        servo_rad: f64,
    ) -> Result<Vector6<f64>, HsaError> {
        let p = top_in_base.translation.vector;
        let q = top_in_base.rotation;
        let finite = p.iter().all(|v| v.is_finite())
            && q.coords.iter().all(|v| v.is_finite())
            && servo_rad.is_finite();
        if !finite {
            return Err(HsaError::NonFinite {
                quantity: "reference pose".into(),
                value: f64::NAN,
            });
        }
        let to_lat = rot_z(-servo_rad);
        let target = Isometry3::from_parts((to_lat * p).into(), to_lat * q);
        let load = self.state.load_factor;
        let stats = newton::solve_to(
            &self.structure,
            &mut self.state,
            &target,
            load,
            &self.options,
        )
        .map_err(|f| {
            self.error(format!(
                "{} after {:.1}% of the way to the pose (residual {:.2e} N)",
                f.reason,
                100.0 * f.reached,
                f.residual_n
            ))
        })?;
        self.last = stats;
        let w = newton::assemble(&self.structure, &self.state, false, false).base_wrench;
        let back = rot_z(servo_rad);
        let f = back * Vector3::new(w[0], w[1], w[2]);
        let t = back * Vector3::new(w[3], w[4], w[5]);
        Ok(Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z))
    }

    /// Small-displacement 6x6 stiffness of the top master at the rest state,
    /// base axes, DOF order [ux, uy, uz, wx, wy, wz] (what frame.rs condenses).
    pub fn condensed_stiffness_at_rest(&self) -> Result<Matrix6<f64>, HsaError> {
        let st = &self.structure;
        pull::condensed_tangent(st, &st.rest_state())
            .map_err(|e| self.error(format!("the rest state's condensed stiffness: {e}")))
    }
}

/// Production model against the reference over one HSA's poses (what
/// leap-sim's reference check measures).
#[derive(Clone, Debug, serde::Serialize)]
pub struct CheckResult {
    pub case: String,
    pub damage: String,
    /// Poses compared (the reference reached equilibrium at each).
    pub poses: usize,
    /// Poses where the reference found no equilibrium: left out of the
    /// errors, each with its reason, so one hard pose (a compressive
    /// instability the numerical tangent cannot resolve) does not hide the
    /// rest. The solver keeps its last equilibrium and goes on from there.
    pub failed_poses: Vec<String>,
    /// rms(production - reference) / rms(reference), per wrench component.
    pub relative_rms_error: [f64; 6],
    /// rms of the reference wrench per component [N, N m].
    pub reference_rms: [f64; 6],
    /// Poses compressed past the reference's buckling shortening (at rest,
    /// twist 0): the shortening from the production model's rest length at
    /// the pose's twist is larger than `critical_shortening_m`. There the
    /// production model's compression cap stands in for buckling.
    pub poses_past_buckling: usize,
    pub critical_shortening_m: f64,
    /// The relative error over the other poses alone (`None` if all buckle):
    /// how far the production model's linear law is from the reference
    /// where no buckling is involved.
    pub relative_rms_error_before_buckling: Option<[f64; 6]>,
    /// Times the reference left an unstable equilibrium for a stable branch.
    pub branch_switches: usize,
    /// Poses the reference could not reach from its last equilibrium and was
    /// solved for again from the rest state (the trajectory goes on from there).
    pub restarts_from_rest: usize,
    pub production_rms: [f64; 6],
    /// Newton iterations and step cuts of the reference over all poses.
    pub newton_iterations: usize,
    pub step_cuts: usize,
    /// Wall time of the reference solves [s].
    pub reference_seconds: f64,
    /// Each compared pose's two wrenches, when asked for (empty otherwise): what
    /// the errors above summarise, for reading the two models pose by pose.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub per_pose: Vec<PoseComparison>,
}

/// One pose of a reference check: where the top was and what each model answers.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PoseComparison {
    /// Index of the pose along the trajectory and its time [s].
    pub index: usize,
    pub t_s: f64,
    /// Top position in the base frame [m].
    pub position_m: [f64; 3],
    /// The top's rotation in the base frame, with the lattice twist about the
    /// axis taken out first: a rotation vector `[rx, ry, rz]` [rad] (the tilt).
    pub tilt_rad: [f64; 3],
    /// Lattice twist the recorder knows [rad].
    pub lattice_twist_rad: f64,
    /// Rest length at that twist minus the top's height [m] (> 0: compressed).
    pub shortening_m: f64,
    /// Wrench on the base, reference and production model, `[fx fy fz tx ty tz]`.
    pub reference: [f64; 6],
    pub production: [f64; 6],
}

#[cfg(test)]
mod tests;
