//! How the complex coefficients `(a_k, b_k)` sit in the real unknown vector `x`.

use nalgebra::Complex;

/// Spatial (Hopf form, complex coefficients) or planar (real coefficients) model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Curves in the x-y plane: every `a_k`, `b_k` real, `2N + 4` unknowns, no gauge.
    Planar,
    /// Curves in space: complex `a_k`, `b_k`, `4N + 8` unknowns, one gauge freedom.
    Spatial,
}

impl Mode {
    /// Real unknowns per coefficient pair `(a_k, b_k)`.
    pub const fn block_size(self) -> usize {
        match self {
            Mode::Planar => 2,
            Mode::Spatial => 4,
        }
    }

    /// `"planar"` or `"spatial"`.
    pub const fn name(self) -> &'static str {
        match self {
            Mode::Planar => "planar",
            Mode::Spatial => "spatial",
        }
    }
}

/// The map between coefficient pairs and the real unknown vector.
///
/// Spatial: block `k` is `(Re a_k, Im a_k, Re b_k, Im b_k)`. Planar: `(a_k, b_k)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    /// The model.
    pub mode: Mode,
    /// Number of segments `N`.
    pub num_segments: usize,
}

/// Which of the two Hopf components a coefficient belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Component {
    /// `a_k` (builds `alpha`).
    A,
    /// `b_k` (builds `beta`).
    B,
}

impl Layout {
    /// Number of coefficient pairs, `N + 2`.
    pub fn num_coefficients(&self) -> usize {
        self.num_segments + 2
    }

    /// Number of real unknowns.
    pub fn num_variables(&self) -> usize {
        self.mode.block_size() * self.num_coefficients()
    }

    /// Indices of the real and (spatial only) imaginary part of `a_k` or `b_k` in `x`.
    pub fn indices(&self, k: usize, component: Component) -> (usize, Option<usize>) {
        let base = k * self.mode.block_size();
        match (self.mode, component) {
            (Mode::Planar, Component::A) => (base, None),
            (Mode::Planar, Component::B) => (base + 1, None),
            (Mode::Spatial, Component::A) => (base, Some(base + 1)),
            (Mode::Spatial, Component::B) => (base + 2, Some(base + 3)),
        }
    }

    /// `(a_k, b_k)` read from `x`.
    pub fn coefficient(&self, x: &[f64], k: usize) -> (Complex<f64>, Complex<f64>) {
        let read = |c| {
            let (re, im) = self.indices(k, c);
            Complex::new(x[re], im.map_or(0.0, |i| x[i]))
        };
        (read(Component::A), read(Component::B))
    }

    /// Writes `(a_k, b_k)` into `x` (the planar mode keeps the real parts).
    pub fn set_coefficient(&self, x: &mut [f64], k: usize, a: Complex<f64>, b: Complex<f64>) {
        for (c, z) in [(Component::A, a), (Component::B, b)] {
            let (re, im) = self.indices(k, c);
            x[re] = z.re;
            if let Some(i) = im {
                x[i] = z.im;
            }
        }
    }

    /// All `a_k` and all `b_k`, each scaled by `scale`.
    pub fn coefficients(&self, x: &[f64], scale: f64) -> (Vec<Complex<f64>>, Vec<Complex<f64>>) {
        (0..self.num_coefficients())
            .map(|k| {
                let (a, b) = self.coefficient(x, k);
                (a * scale, b * scale)
            })
            .unzip()
    }
}
