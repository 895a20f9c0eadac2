//! A downstream user of `nereis`: a tapered 20-link snake with a serpenoid gait on a friction law
//! of its own, written against the facade's public API only (see `tests/snake.rs`).
//!
//! This package exists to prove that the library can be used as a dependency: it depends on
//! `nereis` alone (no direct nalgebra, no application packages), defines its own friction law
//! through [`nereis::friction::FrictionLaw`], builds a chain of non-identical links, and runs it
//! in both models.

use nereis::friction::{FrictionLaw, LawContext, QuasiStaticForm};
use nereis::nalgebra::{Matrix2, Vector2};

/// A user's anisotropic linear drag, `F = -(c_t v_T, c_n v_N)` (kg/s), written here rather
/// than taken from the library, with its quasi-static form so that the inertia-free model can
/// use it too.
#[derive(Clone, Copy, Debug)]
pub struct AnisotropicDrag {
    /// Tangential coefficient (kg/s).
    pub c_t: f64,
    /// Normal coefficient (kg/s).
    pub c_n: f64,
}

impl FrictionLaw for AnisotropicDrag {
    fn force_and_jacobian(
        &self,
        v: &Vector2<f64>,
        _ctx: &LawContext<'_>,
    ) -> (Vector2<f64>, Matrix2<f64>) {
        (
            Vector2::new(-self.c_t * v.x, -self.c_n * v.y),
            Matrix2::new(-self.c_t, 0.0, 0.0, -self.c_n),
        )
    }

    fn quasi_static_form(&self) -> Option<QuasiStaticForm> {
        Some(QuasiStaticForm::Viscous {
            c_t: self.c_t,
            c_n: self.c_n,
        })
    }
}
