//! Python bindings of phshape: numpy arrays in and out, a thin layer over the library.
//! The Python-facing documentation is in `python/phshape/__init__.pyi`.

use nalgebra::Vector3;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods,
};
use phshape::{
    reconstruct as solve, reconstruct_from, Estimator, Measurements, NoiseModel, PhSpline,
    ReconstructOptions, Reconstruction,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Rows of an `(n, 3)` or `(n, 2)` array, `None` for all-NaN rows (unseen knots).
fn rows(
    name: &str,
    array: Option<PyReadonlyArray2<'_, f64>>,
    knots: usize,
) -> PyResult<Vec<Option<Vector3<f64>>>> {
    let Some(array) = array else {
        return Ok(vec![None; knots]);
    };
    let shape = array.shape();
    if shape[0] != knots || !(shape[1] == 2 || shape[1] == 3) {
        return Err(value_error(format!(
            "{name}: expected shape ({knots}, 3) or ({knots}, 2), one row per knot, got ({}, {})",
            shape[0], shape[1]
        )));
    }
    let view = array.as_array();
    (0..knots)
        .map(|k| {
            let row: Vec<f64> = view.row(k).iter().copied().collect();
            let nan = row.iter().filter(|v| v.is_nan()).count();
            match nan {
                0 => Ok(Some(Vector3::new(
                    row[0],
                    row[1],
                    row.get(2).copied().unwrap_or(0.0),
                ))),
                n if n == row.len() => Ok(None),
                _ => Err(value_error(format!(
                    "{name}[{k}] (knot {}): a row is all NaN (unseen) or has no NaN, got {row:?}",
                    k + 1
                ))),
            }
        })
        .collect()
}

fn measurements(
    segment_lengths: Vec<f64>,
    positions: Option<PyReadonlyArray2<'_, f64>>,
    tangents: Option<PyReadonlyArray2<'_, f64>>,
) -> PyResult<Measurements> {
    let knots = segment_lengths.len() + 1;
    let positions = rows("positions", positions, knots)?;
    let tangents = rows("tangents", tangents, knots)?;
    Measurements::from_knots(segment_lengths, &positions, &tangents).map_err(value_error)
}

fn options(
    exact: bool,
    sigma_position_mm: Option<f64>,
    sigma_tangent_deg: Option<f64>,
) -> PyResult<ReconstructOptions> {
    let estimator = if exact {
        Estimator::Exact
    } else {
        let mut noise = NoiseModel::default();
        for (name, value, target) in [
            (
                "sigma_position_mm",
                sigma_position_mm,
                &mut noise.sigma_position_mm,
            ),
            (
                "sigma_tangent_deg",
                sigma_tangent_deg,
                &mut noise.sigma_tangent_deg,
            ),
        ] {
            if let Some(v) = value {
                if !(v.is_finite() && v > 0.0) {
                    return Err(value_error(format!("{name}: {v} is not a positive number")));
                }
                *target = v;
            }
        }
        Estimator::NoiseAware(noise)
    };
    Ok(ReconstructOptions {
        estimator,
        ..ReconstructOptions::default()
    })
}

/// A reconstructed backbone.
#[pyclass(module = "phshape", frozen)]
struct Result {
    #[pyo3(get)]
    status: &'static str,
    #[pyo3(get)]
    message: String,
    samples: usize,
    shape: Reconstruction,
}

fn points(list: impl Iterator<Item = Vector3<f64>>) -> Vec<f64> {
    list.flat_map(|p| [p.x, p.y, p.z]).collect()
}

fn array2<'py>(py: Python<'py>, flat: Vec<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let n = flat.len() / 3;
    flat.into_pyarray(py).reshape([n, 3]).map_err(value_error)
}

#[pymethods]
impl Result {
    /// Arc lengths of the samples, mm, shape (samples,).
    #[getter]
    fn arc_length<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.shape
            .spline
            .sample_uniform(self.samples)
            .iter()
            .map(|p| p.arc_length_mm)
            .collect::<Vec<_>>()
            .into_pyarray(py)
    }

    /// Sample points uniform in arc length, mm, shape (samples, 3).
    #[getter]
    fn points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        array2(
            py,
            points(
                self.shape
                    .spline
                    .sample_uniform(self.samples)
                    .iter()
                    .map(|p| p.position_mm),
            ),
        )
    }

    /// Reconstructed knot positions, mm, shape (N + 1, 3).
    #[getter]
    fn knot_points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let s = &self.shape.spline;
        array2(
            py,
            points((0..=s.num_segments()).map(|k| s.knot_position_mm(k))),
        )
    }

    /// Reconstructed unit tangents at the knots, shape (N + 1, 3).
    #[getter]
    fn knot_tangents<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let s = &self.shape.spline;
        array2(
            py,
            points((0..=s.num_segments()).map(|k| s.knot_tangent(k))),
        )
    }

    /// The solve report, with the keys of the CLI's JSON report.
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let r = &self.shape.report;
        let d = PyDict::new(py);
        d.set_item("iterations", r.iterations)?;
        d.set_item("estimator", r.estimator)?;
        d.set_item("max_constraint_residual", r.max_constraint_residual_mm)?;
        d.set_item("max_position_residual", r.max_position_residual_mm)?;
        d.set_item("max_tangent_residual_deg", r.max_tangent_residual_deg)?;
        d.set_item("cost", r.cost)?;
        d.set_item("solve_time_us", r.solve_time.as_secs_f64() * 1e6)?;
        d.set_item("mode", r.mode.name())?;
        d.set_item("num_constraints", r.num_constraints)?;
        d.set_item("degrees_of_freedom", r.degrees_of_freedom)?;
        let outliers: Vec<String> = r.outliers().map(|c| c.sensor.to_string()).collect();
        d.set_item("outliers", outliers)?;
        let sensors = PyList::empty(py);
        for c in &r.sensors {
            let s = PyDict::new(py);
            s.set_item("sensor", c.sensor.kind())?;
            s.set_item("index", c.sensor.index() + 1)?;
            s.set_item("normalized_residual", c.normalized_residual)?;
            s.set_item("statistic", c.statistic)?;
            s.set_item("dof", c.dof)?;
            s.set_item("p_value", c.p_value)?;
            s.set_item("redundancy", c.redundancy)?;
            s.set_item("outlier", c.outlier)?;
            s.set_item("rejected", c.rejected)?;
            sensors.append(s)?;
        }
        d.set_item("sensors", sensors)?;
        Ok(d)
    }

    /// Per-sample 1-sigma position uncertainty per axis, mm, shape (samples, 3), from the
    /// Laplace posterior of the noise-aware estimate; None for the exact estimator.
    #[getter]
    fn std<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f64>>>> {
        let Some(posterior) = self.shape.posterior.as_ref() else {
            return Ok(None);
        };
        let covariances = posterior.sample_covariances_mm2(self.samples);
        let std = covariances.iter().map(phshape::uncertainty::axis_std);
        array2(py, points(std)).map(Some)
    }

    /// Positions at the given arc lengths (mm, clamped to the backbone), shape (n, 3).
    fn at<'py>(
        &self,
        py: Python<'py>,
        arc_lengths: Vec<f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let s = arc_lengths;
        if let Some(bad) = s.iter().find(|v| !v.is_finite()) {
            return Err(value_error(format!("arc_lengths: {bad} is not finite")));
        }
        array2(
            py,
            points(
                s.iter()
                    .map(|&v| self.shape.spline.position_at_arc_length(v)),
            ),
        )
    }

    fn __repr__(&self) -> String {
        format!("<phshape.Result {}: {}>", self.status, self.shape.report)
    }
}

fn check_samples(samples: usize) -> PyResult<usize> {
    if samples == 0 {
        Err(value_error("samples: at least 1"))
    } else {
        Ok(samples)
    }
}

/// Reconstructs a backbone; see the stubs for the documentation.
#[pyfunction]
#[pyo3(signature = (segment_lengths, positions=None, tangents=None, *, exact=false, sigma_position_mm=None, sigma_tangent_deg=None, samples=101))]
#[allow(clippy::too_many_arguments)]
fn reconstruct(
    py: Python<'_>,
    segment_lengths: Vec<f64>,
    positions: Option<PyReadonlyArray2<'_, f64>>,
    tangents: Option<PyReadonlyArray2<'_, f64>>,
    exact: bool,
    sigma_position_mm: Option<f64>,
    sigma_tangent_deg: Option<f64>,
    samples: usize,
) -> PyResult<Result> {
    let samples = check_samples(samples)?;
    let m = measurements(segment_lengths, positions, tangents)?;
    let options = options(exact, sigma_position_mm, sigma_tangent_deg)?;
    let shape = py
        .allow_threads(|| solve(&m, &options))
        .map_err(value_error)?;
    Ok(Result {
        status: shape.report.status.as_str(),
        message: shape.report.message.clone(),
        samples,
        shape,
    })
}

/// Frame-by-frame reconstruction with warm starts; see the stubs.
#[pyclass(module = "phshape")]
struct Tracker {
    segment_lengths: Vec<f64>,
    options: ReconstructOptions,
    samples: usize,
    previous: Option<PhSpline>,
}

#[pymethods]
impl Tracker {
    #[new]
    #[pyo3(signature = (segment_lengths, *, exact=false, sigma_position_mm=None, sigma_tangent_deg=None, samples=101, shape_tolerance_mm=0.0))]
    fn new(
        segment_lengths: Vec<f64>,
        exact: bool,
        sigma_position_mm: Option<f64>,
        sigma_tangent_deg: Option<f64>,
        samples: usize,
        shape_tolerance_mm: f64,
    ) -> PyResult<Self> {
        Measurements::new(segment_lengths.clone()).map_err(value_error)?;
        if !(shape_tolerance_mm >= 0.0 && shape_tolerance_mm.is_finite()) {
            return Err(value_error(format!(
                "shape_tolerance_mm: {shape_tolerance_mm} is not a length of 0 mm or more"
            )));
        }
        Ok(Self {
            segment_lengths,
            options: ReconstructOptions {
                shape_tolerance_mm,
                ..options(exact, sigma_position_mm, sigma_tangent_deg)?
            },
            samples: check_samples(samples)?,
            previous: None,
        })
    }

    /// Reconstructs the next frame, warm-started from the last converged one.
    #[pyo3(signature = (positions=None, tangents=None))]
    fn update(
        &mut self,
        py: Python<'_>,
        positions: Option<PyReadonlyArray2<'_, f64>>,
        tangents: Option<PyReadonlyArray2<'_, f64>>,
    ) -> PyResult<Result> {
        let m = measurements(self.segment_lengths.clone(), positions, tangents)?;
        let (options, previous) = (&self.options, self.previous.as_ref());
        let shape = py
            .allow_threads(|| match previous {
                Some(p) => reconstruct_from(&m, options, p),
                None => solve(&m, options),
            })
            .map_err(value_error)?;
        self.previous =
            (shape.report.status == phshape::Status::Converged).then(|| shape.spline.clone());
        Ok(Result {
            status: shape.report.status.as_str(),
            message: shape.report.message.clone(),
            samples: self.samples,
            shape,
        })
    }
}

#[pymodule]
fn _phshape(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(reconstruct, m)?)?;
    m.add_class::<Result>()?;
    m.add_class::<Tracker>()?;
    Ok(())
}
