//! Levenberg-Marquardt as an argmin [`Solver`].
//!
//! argmin ships no Levenberg-Marquardt and argmin-math has no backend for our nalgebra version,
//! so the solver works on any parameter type through the small [`LeastSquares`] trait: the
//! problem evaluates its cost, linearizes itself once per iteration (normal equations or their
//! Schur complement, its choice) and solves the damped system for a given damping μ. The
//! solver keeps μ: a step that lowers the cost is taken and μ shrinks by 3; a step that does
//! not is retried with μ × 4. It stops (argmin `SolverConverged`) when a taken step lowers the
//! cost by less than `tolerance` × cost, or when no μ up to `mu_max` lowers it. argmin's
//! executor drives the loop and its `max_iters` bounds it.

use argmin::core::{
    CostFunction, Executor, IterState, KV, Problem, Solver, State, TerminationReason,
    TerminationStatus,
};

/// A nonlinear least-squares problem as the solver sees it.
pub trait LeastSquares {
    /// The parameters (any type; updated only through [`LeastSquares::solve`]).
    type Param: Clone;
    /// What one linearization holds (normal equations or their reduced form).
    type Linear;
    /// The cost `Σ r²` at `x`.
    fn cost(&self, x: &Self::Param) -> f64;
    /// The linearization at `x`.
    fn linearize(&self, x: &Self::Param) -> Self::Linear;
    /// Solves `(JᵀJ + μ D) δ = −Jᵀ r` and returns `x ⊕ δ`; `None` when the system is singular.
    fn solve(&self, x: &Self::Param, lin: &Self::Linear, mu: f64) -> Option<Self::Param>;
}

/// Wraps a [`LeastSquares`] so that argmin's `Problem` machinery (function counts) sees a cost.
pub struct LsProblem<'a, P: LeastSquares>(pub &'a P);

impl<P: LeastSquares> CostFunction for LsProblem<'_, P> {
    type Param = P::Param;
    type Output = f64;
    fn cost(&self, x: &Self::Param) -> Result<f64, argmin::core::Error> {
        Ok(self.0.cost(x))
    }
}

/// The Levenberg-Marquardt solver state (damping and convergence flag).
#[derive(Debug, Clone)]
pub struct LevenbergMarquardt {
    mu: f64,
    mu_min: f64,
    mu_max: f64,
    tolerance: f64,
    converged: bool,
}

impl LevenbergMarquardt {
    /// A solver with initial damping `mu0` (relative to the diagonal) and relative cost
    /// tolerance `tolerance`.
    pub fn new(mu0: f64, tolerance: f64) -> Self {
        Self {
            mu: mu0,
            mu_min: 1e-12,
            mu_max: 1e12,
            tolerance,
            converged: false,
        }
    }
}

impl<'a, P: LeastSquares> Solver<LsProblem<'a, P>, IterState<P::Param, (), (), (), (), f64>>
    for LevenbergMarquardt
{
    fn name(&self) -> &str {
        "levenberg-marquardt"
    }

    fn init(
        &mut self,
        problem: &mut Problem<LsProblem<'a, P>>,
        state: IterState<P::Param, (), (), (), (), f64>,
    ) -> Result<(IterState<P::Param, (), (), (), (), f64>, Option<KV>), argmin::core::Error> {
        let x = state
            .get_param()
            .ok_or_else(|| argmin::core::Error::msg("no initial parameters"))?
            .clone();
        let c = problem.cost(&x)?;
        Ok((state.param(x).cost(c), None))
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<LsProblem<'a, P>>,
        mut state: IterState<P::Param, (), (), (), (), f64>,
    ) -> Result<(IterState<P::Param, (), (), (), (), f64>, Option<KV>), argmin::core::Error> {
        let x = state
            .take_param()
            .ok_or_else(|| argmin::core::Error::msg("no parameters"))?;
        let cost0 = state.get_cost();
        let lin = problem.problem("linearize", |p| Ok(p.0.linearize(&x)))?;
        loop {
            let cand = problem.problem("solve", |p| Ok(p.0.solve(&x, &lin, self.mu)))?;
            if let Some(cand) = cand {
                let c = problem.cost(&cand)?;
                if c.is_finite() && c < cost0 {
                    self.mu = (self.mu / 3.0).max(self.mu_min);
                    if cost0 - c <= self.tolerance * cost0 {
                        self.converged = true;
                    }
                    return Ok((state.param(cand).cost(c), None));
                }
            }
            self.mu *= 4.0;
            if self.mu > self.mu_max {
                self.converged = true;
                return Ok((state.param(x).cost(cost0), None));
            }
        }
    }

    fn terminate(
        &mut self,
        _state: &IterState<P::Param, (), (), (), (), f64>,
    ) -> TerminationStatus {
        if self.converged {
            TerminationStatus::Terminated(TerminationReason::SolverConverged)
        } else {
            TerminationStatus::NotTerminated
        }
    }
}

/// Runs LM from `x0` for at most `max_iters` iterations; returns the best parameters, their
/// cost and the number of iterations. `Err` carries argmin's message.
pub fn minimize<P: LeastSquares>(
    problem: &P,
    x0: P::Param,
    max_iters: u64,
    tolerance: f64,
) -> Result<(P::Param, f64, u64), String> {
    let solver = LevenbergMarquardt::new(1e-3, tolerance);
    let res = Executor::new(LsProblem(problem), solver)
        .configure(|s| s.param(x0).max_iters(max_iters))
        .timer(false)
        .run()
        .map_err(|e| e.to_string())?;
    let mut state = res.state().clone();
    let iters = state.get_iter();
    let cost = state.get_best_cost();
    let best = state
        .take_best_param()
        .or_else(|| state.take_param())
        .ok_or_else(|| "the solver returned no parameters".to_string())?;
    Ok((best, cost, iters))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// Fits y = a exp(b t) (a classic nonlinear least-squares test).
    struct ExpFit {
        t: Vec<f64>,
        y: Vec<f64>,
    }

    impl LeastSquares for ExpFit {
        type Param = [f64; 2];
        type Linear = (DMatrix<f64>, DVector<f64>);
        fn cost(&self, x: &[f64; 2]) -> f64 {
            self.t
                .iter()
                .zip(&self.y)
                .map(|(t, y)| (x[0] * (x[1] * t).exp() - y).powi(2))
                .sum()
        }
        fn linearize(&self, x: &[f64; 2]) -> Self::Linear {
            let mut h = DMatrix::zeros(2, 2);
            let mut g = DVector::zeros(2);
            for (t, y) in self.t.iter().zip(&self.y) {
                let e = (x[1] * t).exp();
                let r = x[0] * e - y;
                let j = DVector::from_vec(vec![e, x[0] * t * e]);
                h += &j * j.transpose();
                g += &j * r;
            }
            (h, g)
        }
        fn solve(&self, x: &[f64; 2], lin: &Self::Linear, mu: f64) -> Option<[f64; 2]> {
            let mut h = lin.0.clone();
            for i in 0..2 {
                h[(i, i)] *= 1.0 + mu;
            }
            let d = h.cholesky()?.solve(&(-&lin.1));
            Some([x[0] + d[0], x[1] + d[1]])
        }
    }

    #[test]
    fn lm_recovers_an_exponential() {
        let t: Vec<f64> = (0..20).map(|i| i as f64 * 0.1).collect();
        let y = t.iter().map(|t| 2.0 * (-1.3 * t).exp()).collect();
        let (x, cost, _) = minimize(&ExpFit { t, y }, [1.0, 0.0], 100, 1e-14).unwrap();
        assert!(
            (x[0] - 2.0).abs() < 1e-6 && (x[1] + 1.3).abs() < 1e-6,
            "{x:?}, {cost}"
        );
    }
}
