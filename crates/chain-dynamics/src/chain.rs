//! The immutable chain description: links, their geometry and inertia, the central link.

use std::sync::Arc;

use crate::ChainError;

/// One rigid link of the chain: a planar body with its centre of mass at its geometric centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Link {
    length: f64,
    width: f64,
    mass: f64,
    inertia: f64,
}

impl Link {
    /// A uniform rectangular plate: inertia about the centre of mass `m (L^2 + W^2) / 12`.
    ///
    /// `length_m` (m) is measured joint to joint along the link, `width_m` (m) across it,
    /// `mass_kg` (kg). All must be finite and positive (the width may be zero: a rod).
    ///
    /// # Example
    /// ```
    /// let link = chain_dynamics::Link::plate(0.035, 0.022, 0.033).unwrap();
    /// approx::assert_relative_eq!(link.inertia(), 0.033 * (0.035f64.powi(2) + 0.022f64.powi(2)) / 12.0);
    /// ```
    pub fn plate(length_m: f64, width_m: f64, mass_kg: f64) -> Result<Self, ChainError> {
        check_positive("length", length_m)?;
        check_non_negative("width", width_m)?;
        check_positive("mass", mass_kg)?;
        let inertia = mass_kg * (length_m * length_m + width_m * width_m) / 12.0;
        Ok(Self {
            length: length_m,
            width: width_m,
            mass: mass_kg,
            inertia,
        })
    }

    /// A link with an explicit planar inertia about its centre of mass (kg m^2, positive).
    pub fn with_inertia(
        length_m: f64,
        width_m: f64,
        mass_kg: f64,
        inertia_kg_m2: f64,
    ) -> Result<Self, ChainError> {
        let mut link = Self::plate(length_m, width_m, mass_kg)?;
        check_positive("inertia", inertia_kg_m2)?;
        link.inertia = inertia_kg_m2;
        Ok(link)
    }

    /// Length between the two joints (m).
    pub fn length(&self) -> f64 {
        self.length
    }
    /// Width (m); geometric only (drawing), it enters the dynamics through the default inertia.
    pub fn width(&self) -> f64 {
        self.width
    }
    /// Mass (kg).
    pub fn mass(&self) -> f64 {
        self.mass
    }
    /// Planar moment of inertia about the centre of mass (kg m^2).
    pub fn inertia(&self) -> f64 {
        self.inertia
    }
}

fn check_positive(field: &'static str, value: f64) -> Result<(), ChainError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ChainError::InvalidLink {
            index: None,
            field,
            value,
        })
    }
}

fn check_non_negative(field: &'static str, value: f64) -> Result<(), ChainError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ChainError::InvalidLink {
            index: None,
            field,
            value,
        })
    }
}

/// A planar serial chain of `N >= 2` rigid links joined by `N - 1` revolute joints (model page §1).
///
/// Links are numbered `0..N` here (the paper's `1..N`); joint `k` (0-based, the paper's joint
/// `k + 1`) joins the front end of link `k` to the back end of link `k + 1`, and its angle is
/// `phi_k = th_{k+1} - th_k`. The *central link*, whose pose is the group variable `g`, is
/// link `(N - 1) / 2` (0-based), which is the paper's `c = (N + 1) / 2` for odd `N`; for even
/// `N` it is the link just behind the middle joint (the paper's link `N / 2`).
///
/// A `Chain` is immutable and cheap to clone (the links live behind an `Arc`), so many
/// simulations can share one.
#[derive(Clone, Debug, PartialEq)]
pub struct Chain {
    links: Arc<[Link]>,
    central: usize,
    total_mass: f64,
    body_length: f64,
}

impl Chain {
    /// A chain from its links, tail (link 0) first. Needs at least two links.
    pub fn new(links: Vec<Link>) -> Result<Self, ChainError> {
        if links.len() < 2 {
            return Err(ChainError::TooFewLinks { links: links.len() });
        }
        for (index, link) in links.iter().enumerate() {
            for (field, value) in [
                ("length", link.length),
                ("mass", link.mass),
                ("inertia", link.inertia),
            ] {
                if !(value.is_finite() && value > 0.0) {
                    return Err(ChainError::InvalidLink {
                        index: Some(index),
                        field,
                        value,
                    });
                }
            }
        }
        let central = (links.len() - 1) / 2;
        let total_mass = links.iter().map(|l| l.mass).sum();
        let body_length = links.iter().map(|l| l.length).sum();
        Ok(Self {
            links: links.into(),
            central,
            total_mass,
            body_length,
        })
    }

    /// `n` identical links.
    pub fn uniform(n: usize, link: Link) -> Result<Self, ChainError> {
        Self::new(vec![link; n])
    }

    /// The paper's 11-link prototype (Section IV): plates of 35 mm x 22 mm, 33 g each.
    pub fn prototype_11_link() -> Self {
        Self::uniform(
            11,
            Link {
                length: 0.035,
                width: 0.022,
                mass: 0.033,
                inertia: 0.033 * (0.035 * 0.035 + 0.022 * 0.022) / 12.0,
            },
        )
        .expect("the prototype's constants are valid")
    }

    /// The paper's 8-link prototype (Section IV): plates of 47 mm x 52 mm, 42 g each.
    pub fn prototype_8_link() -> Self {
        Self::uniform(
            8,
            Link {
                length: 0.047,
                width: 0.052,
                mass: 0.042,
                inertia: 0.042 * (0.047 * 0.047 + 0.052 * 0.052) / 12.0,
            },
        )
        .expect("the prototype's constants are valid")
    }

    /// The links, tail (link 0) first.
    pub fn links(&self) -> &[Link] {
        &self.links
    }
    /// Number of links `N`.
    pub fn link_count(&self) -> usize {
        self.links.len()
    }
    /// Number of joints `N - 1`, the dimension of the shape space.
    pub fn joint_count(&self) -> usize {
        self.links.len() - 1
    }
    /// 0-based index of the central link, whose pose is the group variable `g`.
    pub fn central_link(&self) -> usize {
        self.central
    }
    /// Total mass `sum m_i` (kg).
    pub fn total_mass(&self) -> f64 {
        self.total_mass
    }
    /// Body length `sum L_i` (m).
    pub fn body_length(&self) -> f64 {
        self.body_length
    }

    /// The body axis (rad) relative to the central link for the joint angles `phi` (rad,
    /// length `N - 1`): the angle of `sum_i L_i t_i` (model page §8; what
    /// `nereis_control::Sensor` reads as the heading) with the central link along `+x`; 0 if
    /// the sum vanishes.
    ///
    /// # Errors
    /// [`ChainError::JointCountMismatch`] if `phi` has another length than `N - 1`.
    pub fn body_axis_angle(&self, phi: &[f64]) -> Result<f64, ChainError> {
        let n = self.links.len();
        if phi.len() != n - 1 {
            return Err(ChainError::JointCountMismatch {
                chain: n - 1,
                other: phi.len(),
            });
        }
        // th_{k+1} = th_k + phi_k (0-based: link k+1 = link k + phi[k]), th_c = 0.
        let c = self.central;
        let mut th = vec![0.0; n];
        for k in c..n - 1 {
            th[k + 1] = th[k] + phi[k];
        }
        for k in (0..c).rev() {
            th[k] = th[k + 1] - phi[k];
        }
        let (mut sx, mut sy) = (0.0, 0.0);
        for (link, t) in self.links.iter().zip(&th) {
            sx += link.length * t.cos();
            sy += link.length * t.sin();
        }
        Ok(if sx == 0.0 && sy == 0.0 {
            0.0
        } else {
            sy.atan2(sx)
        })
    }

    /// **The start-pose helper.** The pose of the central link (what [`Simulation::new`] and
    /// [`QuasiStatic::new`] take) that puts the body axis of the shape `gait(0)` along
    /// `heading_rad` (world frame, CCW from `+x`) with the central link's centre at
    /// `(x_m, y_m)`: the default start of every front end's closed loop (`nereis simulate` of a
    /// scenario with `[control]`, the console, `nereis_metrics::Scenario::start_pose` with
    /// `heading = "mean-axis"`), so that the sensed heading starts at `heading_rad`. Open-loop
    /// scenario runs (`Scenario::build`, Python's `Simulation` and `Scenario.simulate`) go one
    /// step further and turn this pose so that the first cycle's mean body axis is along the
    /// angle.
    ///
    /// [`Simulation::new`]: crate::Simulation::new
    /// [`QuasiStatic::new`]: crate::QuasiStatic::new
    ///
    /// # Example
    /// ```
    /// use chain_dynamics::Chain;
    /// use gaits::{PaperGait, ShapeTrajectory, one_wavelength_phase_lag};
    ///
    /// let chain = Chain::prototype_11_link();
    /// let gait = PaperGait::forward_deg(11, 30.0, 1.0, one_wavelength_phase_lag(11)).unwrap();
    /// let pose = chain.body_axis_start(&gait, 0.0, 0.0, 0.0).unwrap();
    /// let mut phi = vec![0.0; 10];
    /// gait.angles(0.0, &mut phi).unwrap();
    /// // The central link is turned back by the shape's body axis.
    /// approx::assert_relative_eq!(pose.theta(), -chain.body_axis_angle(&phi).unwrap());
    /// ```
    ///
    /// # Errors
    /// The gait's error at `t = 0`, and [`ChainError::JointCountMismatch`] if its joint count
    /// is not the chain's.
    pub fn body_axis_start(
        &self,
        gait: &(impl gaits::ShapeTrajectory + ?Sized),
        x_m: f64,
        y_m: f64,
        heading_rad: f64,
    ) -> Result<lie_se2::Pose, ChainError> {
        let mut phi = vec![0.0; self.links.len() - 1];
        gait.angles(0.0, &mut phi)?;
        let axis = self.body_axis_angle(&phi)?;
        Ok(lie_se2::Pose::new(x_m, y_m, heading_rad - axis))
    }
}
