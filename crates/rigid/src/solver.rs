//! Levenberg-Marquardt as an argmin [`Solver`] over our own parameter type.
//!
//! One `next_iter` is one accepted LM step (or the report that no damping gives a decrease):
//! build `H = JᵀJ`, `g = Jᵀe` at the current parameters, solve the damped, gauge-constrained
//! system (Schur complement over the 3 × 3 point blocks or the dense KKT system), try the step,
//! and raise the damping μ until the cost goes down (Nielsen's update). argmin's executor owns
//! the loop: the iteration limit, the solver's convergence test ([`Solver::terminate`]) and the
//! observers.

use crate::problem::{BodyParam, BodyProblem};
use argmin::core::observers::Observe;
use argmin::core::{
    Error as ArgminError, IterState, KV, Problem, Solver, State, TerminationReason,
    TerminationStatus,
};
use std::sync::{Arc, Mutex};

/// The state argmin keeps for us: our parameters, no gradient/Jacobian/Hessian types.
pub type LmState = IterState<BodyParam, (), (), (), (), f64>;

/// How the damped normal equations are solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinearSolver {
    /// Eliminate the 3 × 3 point blocks (Schur complement), dense Cholesky of the pose system.
    Schur,
    /// The full dense KKT system (LU): the reference the Schur solve is checked against.
    Dense,
}

/// Levenberg-Marquardt with Marquardt scaling `D = diag(JᵀJ)` and Nielsen's damping update.
#[derive(Debug, Clone)]
pub struct LevenbergMarquardt {
    /// Linear solve.
    pub linear: LinearSolver,
    /// Converged when an accepted step lowers the cost by less than this fraction.
    pub cost_tolerance: f64,
    /// Damping μ (relative to `diag(H)`).
    mu: f64,
    /// Nielsen's growth factor.
    nu: f64,
    converged: bool,
    stalled: bool,
    /// Linear solves (damping trials) so far.
    trials: u64,
}

impl LevenbergMarquardt {
    /// A solver with initial damping 1e-3.
    pub fn new(linear: LinearSolver, cost_tolerance: f64) -> Self {
        Self {
            linear,
            cost_tolerance,
            mu: 1e-3,
            nu: 2.0,
            converged: false,
            stalled: false,
            trials: 0,
        }
    }

    /// Number of damped linear solves (damping trials) so far, accepted or not.
    pub fn trials(&self) -> u64 {
        self.trials
    }

    /// Whether the last run ended by the convergence test (not the iteration limit).
    pub fn converged(&self) -> bool {
        self.converged || self.stalled
    }
}

fn problem_ref<'p, 'a>(
    problem: &'p Problem<BodyProblem<'a>>,
) -> Result<&'p BodyProblem<'a>, ArgminError> {
    problem
        .problem
        .as_ref()
        .ok_or_else(|| ArgminError::msg("rigid: the executor holds no problem"))
}

impl<'a> Solver<BodyProblem<'a>, LmState> for LevenbergMarquardt {
    fn name(&self) -> &str {
        "levenberg-marquardt"
    }

    fn init(
        &mut self,
        problem: &mut Problem<BodyProblem<'a>>,
        state: LmState,
    ) -> Result<(LmState, Option<KV>), ArgminError> {
        let pb = problem_ref(problem)?;
        let param = state
            .get_param()
            .ok_or_else(|| ArgminError::msg("rigid: no initial parameters"))?;
        let cost = pb.cost(param);
        if !cost.is_finite() {
            return Err(ArgminError::msg(format!(
                "rigid: the initial cost is {cost} (a used sighting is behind its camera: {})",
                pb.sighting_errors(param)
                    .iter()
                    .enumerate()
                    .filter(|(k, e)| e.is_none() && pb.sighting_active[*k])
                    .count()
            )));
        }
        self.converged = false;
        self.stalled = false;
        Ok((state.cost(cost), None))
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<BodyProblem<'a>>,
        mut state: LmState,
    ) -> Result<(LmState, Option<KV>), ArgminError> {
        let pb = problem_ref(problem)?;
        let param = state
            .take_param()
            .ok_or_else(|| ArgminError::msg("rigid: no parameters"))?;
        let cost = state.get_cost();
        let normal = pb.normal(&param);
        for _ in 0..60 {
            self.trials += 1;
            let step = match self.linear {
                LinearSolver::Schur => pb.step_schur(&normal, self.mu),
                LinearSolver::Dense => pb.step_dense(&normal, self.mu),
            };
            if let Some(st) = step {
                let predicted = st.predicted;
                let candidate = pb.retract(&param, &st);
                let new_cost = pb.cost(&candidate);
                let actual = cost - new_cost;
                if new_cost.is_finite() && actual > 0.0 && predicted > 0.0 {
                    let rho = actual / predicted;
                    self.mu *= (1.0 - (2.0 * rho - 1.0).powi(3)).max(1.0 / 3.0);
                    self.mu = self.mu.max(1e-15);
                    self.nu = 2.0;
                    if actual <= self.cost_tolerance * cost {
                        self.converged = true;
                    }
                    return Ok((state.param(candidate).cost(new_cost), None));
                }
                if new_cost.is_finite() && (cost - new_cost).abs() <= 1e-15 * cost {
                    // At the floor of floating point: nothing left to gain.
                    self.stalled = true;
                    return Ok((state.param(param).cost(cost), None));
                }
            }
            self.mu *= self.nu;
            self.nu *= 2.0;
            if self.mu > 1e20 {
                break;
            }
        }
        self.stalled = true;
        Ok((state.param(param).cost(cost), None))
    }

    fn terminate(&mut self, _state: &LmState) -> TerminationStatus {
        if self.stalled || self.converged {
            TerminationStatus::Terminated(TerminationReason::SolverConverged)
        } else {
            TerminationStatus::NotTerminated
        }
    }
}

/// An argmin observer that records `(iteration, cost)`; the stage forwards the record to its
/// [`asfm_types::Progress`] (argmin requires `'static` observers, so it cannot hold the
/// borrowed progress sink itself).
#[derive(Debug, Clone, Default)]
pub struct CostTrace(pub Arc<Mutex<Vec<(u64, f64)>>>);

impl Observe<LmState> for CostTrace {
    fn observe_iter(&mut self, state: &LmState, _kv: &KV) -> Result<(), ArgminError> {
        if let Ok(mut v) = self.0.lock() {
            v.push((state.get_iter(), state.get_cost()));
        }
        Ok(())
    }
}
