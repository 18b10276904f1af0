//! How a [`ReconstructionProblem`] is handed to the solver: as it is, or with its markers
//! lifted into unknowns ([`LiftedProblem`]), with the solver's workspace kept for reuse.
//!
//! Lifting pays from four markers on. On exact markers it holds warm starts at 4-5
//! iterations for every N, where the coefficient form needed 10 at N = 12 and 53 at N = 100;
//! on noisy markers (1 mm, frame to frame) it needed about half the coefficient form's
//! iterations when it was introduced (`docs/performance-history.md`). An iteration costs more: the
//! positions are eliminated from the Newton-KKT system ([`crate::solver::Hessian::diagonal`]),
//! which leaves a band a little wider than the coefficient form's lifted chain, and with
//! three markers or fewer the coefficient form adds its chain densely to a KKT system of
//! order `n + m` (24 at N = 3), which no lifted form matches (`docs/performance-history.md`).

use super::{LiftedProblem, ReconstructionProblem};
use crate::solver::{self, IterationRecord, Problem, SolverOptions, SolverReport, SolverWorkspace};

/// Markers from which a problem is solved lifted.
const LIFT_MIN_MARKERS: usize = 4;

thread_local! {
    /// The workspace of this thread's last finished formulation ([`Formulation::into_problem`]),
    /// whose buffers the next one takes ([`SolverWorkspace::renew`]).
    static SPARE_WORKSPACE: std::cell::RefCell<Option<SolverWorkspace>> =
        const { std::cell::RefCell::new(None) };
}

/// A workspace for `problem`: the spare one renewed, or a new one.
fn workspace_for(problem: &impl Problem) -> SolverWorkspace {
    match SPARE_WORKSPACE.with(|spare| spare.borrow_mut().take()) {
        Some(spare) => spare.renew(problem),
        None => SolverWorkspace::new(problem),
    }
}

// One per solve or tracker: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
enum Form {
    Coefficients(ReconstructionProblem),
    Lifted(LiftedProblem),
}

/// A problem ready for repeated solves from coefficient-space starts, without allocation.
pub(crate) struct Formulation {
    form: Form,
    workspace: SolverWorkspace,
    /// The lifted start and the solution's coefficients (lifted form only).
    lifted_start: Vec<f64>,
    solution: Vec<f64>,
}

impl Formulation {
    /// The form `problem` is best solved in, with a workspace for it.
    pub fn new(problem: ReconstructionProblem) -> Self {
        let n = problem.num_variables();
        if problem.markers.links.len() >= LIFT_MIN_MARKERS {
            let lifted = LiftedProblem::new(problem);
            Self {
                workspace: workspace_for(&lifted),
                lifted_start: vec![0.0; lifted.num_variables()],
                solution: vec![0.0; n],
                form: Form::Lifted(lifted),
            }
        } else {
            Self {
                workspace: workspace_for(&problem),
                lifted_start: Vec::new(),
                solution: Vec::new(),
                form: Form::Coefficients(problem),
            }
        }
    }

    /// Whether the markers are lifted.
    #[cfg(test)]
    pub fn is_lifted(&self) -> bool {
        matches!(self.form, Form::Lifted(_))
    }

    /// Solves from the coefficients `start`. The report's constraint violation is that of
    /// the coefficient problem's lengths at the solution; its objective, when lifted, the
    /// lifted one (the same where the links are met).
    pub fn solve(&mut self, start: &[f64], options: &SolverOptions) -> SolverReport {
        match &self.form {
            Form::Coefficients(problem) => {
                solver::solve(problem, start, options, &mut self.workspace)
            }
            Form::Lifted(lifted) => {
                lifted.lift(start, &mut self.lifted_start);
                let mut report =
                    solver::solve(lifted, &self.lifted_start, options, &mut self.workspace);
                lifted.coefficients(self.workspace.solution(), &mut self.solution);
                // The lengths at the coefficients (the links are the lifting's own).
                let inner = lifted.inner();
                let lengths = &mut self.lifted_start[..inner.num_constraints()];
                inner.constraints(&self.solution, lengths);
                let worst = (0..lengths.len())
                    .max_by(|&i, &j| lengths[i].abs().total_cmp(&lengths[j].abs()));
                report.worst_constraint = worst;
                report.max_constraint_violation = worst.map_or(0.0, |i| lengths[i].abs());
                report
            }
        }
    }

    /// The coefficients of the last solve's final iterate.
    pub fn solution(&self) -> &[f64] {
        match self.form {
            Form::Coefficients(_) => self.workspace.solution(),
            Form::Lifted(_) => &self.solution,
        }
    }

    /// The multipliers of the coefficient problem's constraints at the last iterate.
    pub fn multipliers(&self) -> &[f64] {
        let m = match &self.form {
            Form::Coefficients(problem) => problem.num_constraints(),
            Form::Lifted(lifted) => lifted.inner().num_constraints(),
        };
        &self.workspace.multipliers()[..m]
    }

    /// The last solve's iterations, when recorded.
    pub fn history(&self) -> &[IterationRecord] {
        self.workspace.history()
    }

    /// The measured values of `frame` in place of the current ones (see
    /// [`ReconstructionProblem::retarget`]).
    pub fn retarget(&mut self, frame: &crate::Measurements, unit_mm: f64) {
        match &mut self.form {
            Form::Coefficients(problem) => problem.retarget(frame, unit_mm),
            Form::Lifted(lifted) => lifted.retarget(frame, unit_mm),
        }
    }

    /// The coefficient problem for what depends on the coefficients alone (knot positions,
    /// lengths): when lifted, its markers are out of its objective.
    pub fn coefficient_problem(&self) -> &ReconstructionProblem {
        match &self.form {
            Form::Coefficients(problem) => problem,
            Form::Lifted(lifted) => lifted.inner(),
        }
    }

    /// The coefficient problem, markers in its objective; the workspace is kept for the
    /// thread's next formulation.
    pub fn into_problem(self) -> ReconstructionProblem {
        SPARE_WORKSPACE.with(|spare| *spare.borrow_mut() = Some(self.workspace));
        match self.form {
            Form::Coefficients(problem) => problem,
            Form::Lifted(lifted) => lifted.into_inner(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::benchmark::{rod, Sensors};
    use crate::layout::{Layout, Mode};
    use crate::problem::Selection;
    use crate::solver::Termination;
    use crate::NoiseModel;

    fn formulation(n: usize, sensors: Sensors) -> Formulation {
        let m = rod(n, sensors, 1.0).unwrap();
        let layout = Layout {
            mode: Mode::Spatial,
            num_segments: n,
        };
        let selection = Selection {
            positions: true,
            tangents: sensors != Sensors::Vision,
        };
        let unit = m.total_length_mm() / n as f64;
        Formulation::new(ReconstructionProblem::map(
            layout,
            &m,
            unit,
            selection,
            &NoiseModel::default(),
        ))
    }

    /// A formulation solves in the workspace of another one's solve (renewed) as in a new
    /// workspace, to the bit: in the problems' order below, each is solved after one of
    /// another size, sensor set or form (lifted or not), or after itself.
    #[test]
    fn a_renewed_workspace_solves_as_a_new_one() {
        let solve = |(n, sensors): (usize, Sensors)| {
            let mut formulation = formulation(n, sensors);
            let start: Vec<f64> = (0..4 * (n + 2))
                .map(|i| 0.5 + 0.1 * (i as f64).sin())
                .collect();
            let options = SolverOptions {
                record_history: true,
                ..SolverOptions::default()
            };
            let report = formulation.solve(&start, &options);
            let solved = (
                format!("{report:?} {:?}", formulation.history()),
                formulation.solution().to_vec(),
                formulation.multipliers().to_vec(),
            );
            formulation.into_problem();
            (report.termination, solved)
        };
        let cases = [
            (6, Sensors::Fusion),
            (3, Sensors::Vision),
            (12, Sensors::Vision),
            (12, Sensors::Imu),
            (6, Sensors::Fusion),
            (6, Sensors::Fusion),
            (25, Sensors::Vision),
            (6, Sensors::P23),
        ];
        let mut converged = 0;
        for pair in cases.windows(2) {
            SPARE_WORKSPACE.with(|spare| spare.borrow_mut().take());
            let (termination, new) = solve(pair[1]);
            solve(pair[0]);
            assert!(SPARE_WORKSPACE.with(|spare| spare.borrow().is_some()));
            let (_, renewed) = solve(pair[1]);
            assert!(new == renewed, "{:?} after {:?}", pair[1], pair[0]);
            converged += usize::from(termination == Termination::Converged);
        }
        assert!(converged >= 5, "{converged} of 7 converged");
    }

    #[test]
    fn several_markers_are_lifted_and_reported_in_coefficients() {
        assert!(!formulation(3, Sensors::Vision).is_lifted());
        assert!(!formulation(3, Sensors::P23).is_lifted());
        let mut lifted = formulation(6, Sensors::Fusion);
        assert!(lifted.is_lifted());
        let start: Vec<f64> = (0..32).map(|i| 0.5 + 0.1 * (i as f64).sin()).collect();
        let report = lifted.solve(&start, &SolverOptions::default());
        assert_eq!(report.termination, Termination::Converged);
        // Lengths only: six multipliers, the worst constraint one of them.
        assert_eq!(lifted.multipliers().len(), 6);
        assert!(report.worst_constraint.is_some_and(|i| i < 6));
        assert!(report.max_constraint_violation < 1e-12);
        let x = lifted.solution().to_vec();
        assert_eq!(x.len(), 32);
        // The problem comes back with its markers: its objective is the lifted one at a
        // feasible point.
        let problem = lifted.into_problem();
        let objective = problem.objective(&x);
        assert!((objective - report.objective).abs() < 1e-9 * objective);
        let mut lengths = vec![0.0; 6];
        problem.constraints(&x, &mut lengths);
        assert!(lengths.iter().all(|c| c.abs() < 1e-12), "{lengths:?}");
    }
}
