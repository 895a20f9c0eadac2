//! Quasi-static Coulomb box law against an independent linear program.
//!
//! The minimum dissipation `D* = min_xi sum_i m_i g (mu_T |v_T,i| + mu_N |v_N,i|)` is written
//! here from the chain's kinematics (`u_i = v + omega J p_i + p'_i`, model page §7) as the LP
//! `min sum_j w_j (p_j + q_j)` subject to `a_j . xi + b_j = p_j - q_j`, `p, q >= 0`, and solved
//! by `microlp` (a revised simplex method). The quasi-static model must reach the same minimum,
//! and the same body velocity wherever the test proves the minimiser unique.

mod common;

use chain_dynamics::*;
use common::*;
use gaits::{PaperGait, ShapeTrajectory};
use lie_se2::{Pose, Twist};
use microlp::{ComparisonOp, OptimizationDirection, Problem};
use nalgebra::{Matrix3, Vector2, Vector3};
use resistive_friction::ContactLaw;

const G: f64 = resistive_friction::STANDARD_GRAVITY;

/// One term `w |a . xi + b|` of the dissipation (m/s for `a . xi + b`, N for `w`).
#[derive(Clone, Copy, Debug)]
struct Term {
    a: Vector3<f64>,
    b: f64,
    w: f64,
}

/// The dissipation's `2N` terms at the current shape, written from the kinematics: link `i`'s
/// centre moves at `u_i = (v_x - omega p_y, v_y + omega p_x) + p'_i` in the body frame; its
/// tangential component is `t . u_i`, its normal one `n . u_i` with `n = (-t_y, t_x)`.
fn terms(data: &ChainData, chain: &Chain, mu: &[(f64, f64)]) -> Vec<Term> {
    let mut out = Vec::new();
    for (i, &(mu_t, mu_n)) in mu.iter().enumerate() {
        let p = data.link_position(i).unwrap();
        let pd = data.link_relative_velocity(i).unwrap();
        let t = data.link_tangent(i).unwrap();
        let n = Vector2::new(-t.y, t.x);
        let w = chain.links()[i].mass() * G;
        for (e, mu) in [(t, mu_t), (n, mu_n)] {
            // e . (v_x - omega p_y, v_y + omega p_x) = e_x v_x + e_y v_y + omega (e_y p_x - e_x p_y)
            out.push(Term {
                a: Vector3::new(e.x, e.y, e.y * p.x - e.x * p.y),
                b: e.dot(&pd),
                w: w * mu,
            });
        }
    }
    out
}

fn dissipation(terms: &[Term], xi: &Vector3<f64>) -> f64 {
    terms.iter().map(|t| t.w * (t.a.dot(xi) + t.b).abs()).sum()
}

/// The LP's minimum and minimiser. The problem is scaled to velocities and weights of order one
/// (the solver's tolerances are absolute).
fn lp_minimum(terms: &[Term]) -> (f64, Vector3<f64>) {
    let v_scale = terms
        .iter()
        .map(|t| t.b.abs())
        .fold(0.0, f64::max)
        .max(1e-300);
    let w_scale = terms.iter().map(|t| t.w).fold(0.0, f64::max);
    let mut lp = Problem::new(OptimizationDirection::Minimize);
    let x: Vec<_> = (0..3)
        .map(|_| lp.add_var(0.0, (f64::NEG_INFINITY, f64::INFINITY)))
        .collect();
    for t in terms {
        let w = t.w / w_scale;
        let p = lp.add_var(w, (0.0, f64::INFINITY));
        let q = lp.add_var(w, (0.0, f64::INFINITY));
        lp.add_constraint(
            [
                (x[0], t.a.x),
                (x[1], t.a.y),
                (x[2], t.a.z),
                (p, -1.0),
                (q, 1.0),
            ],
            ComparisonOp::Eq,
            -t.b / v_scale,
        );
    }
    let sol = lp
        .solve()
        .expect("the LP solves")
        .into_solution()
        .expect("not interrupted");
    let xi = Vector3::new(
        sol.var_value(x[0]),
        sol.var_value(x[1]),
        sol.var_value(x[2]),
    ) * v_scale;
    // Re-evaluate at the minimiser rather than trusting the scaled objective's round-off.
    (dissipation(terms, &xi), xi)
}

/// Whether `xi` is the *unique* minimiser, with a margin: three terms vanish there, and the
/// multipliers of the optimality condition `sum_inactive w_j a_j sgn(r_j) + sum_active w_k
/// lambda_k a_k = 0` lie strictly inside (-1, 1) (then every direction increases `D` at a
/// positive rate). Returns the smallest margin `1 - |lambda_k|`, or `None` when not a clean
/// vertex.
fn uniqueness_margin(terms: &[Term], xi: &Vector3<f64>, v_scale: f64) -> Option<f64> {
    let mut idx: Vec<usize> = (0..terms.len()).collect();
    let r = |j: usize| terms[j].a.dot(xi) + terms[j].b;
    idx.sort_by(|&i, &j| r(i).abs().total_cmp(&r(j).abs()));
    let (act, rest) = idx.split_at(3);
    if r(act[2]).abs() > 1e-12 * v_scale || r(rest[0]).abs() < 1e-8 * v_scale {
        return None;
    }
    let g: Vector3<f64> = rest
        .iter()
        .map(|&j| terms[j].a * (terms[j].w * r(j).signum()))
        .sum();
    let m = Matrix3::from_columns(&[
        terms[act[0]].a * terms[act[0]].w,
        terms[act[1]].a * terms[act[1]].w,
        terms[act[2]].a * terms[act[2]].w,
    ]);
    let lambda = m.lu().solve(&(-g))?;
    Some(1.0 - lambda.amax())
}

fn twist_vec(t: &Twist) -> Vector3<f64> {
    Vector3::new(t.vx, t.vy, t.omega)
}

struct Outcome {
    /// Instants compared with the LP.
    compared: usize,
    /// Of those, where the LP's minimiser was proved unique and the velocities compared.
    unique: usize,
    /// Where the model's own vertex was proved optimal.
    certified: usize,
}

/// Steps `qs` and compares it with the LP at `instants` of the steps.
fn compare_with_lp<G: ShapeTrajectory>(
    qs: &mut QuasiStatic<G>,
    mu: &[(f64, f64)],
    steps: usize,
    every: usize,
) -> Outcome {
    let chain = qs.chain().clone();
    let mut out = Outcome {
        compared: 0,
        unique: 0,
        certified: 0,
    };
    for k in 0..steps {
        if k % every == 0 {
            let terms = terms(qs.data(), &chain, mu);
            let xi = twist_vec(&qs.body_velocity());
            let d_qs = dissipation(&terms, &xi);
            let (d_lp, xi_lp) = lp_minimum(&terms);
            let scale: f64 = terms.iter().map(|t| t.w * t.b.abs()).sum();
            // The simplex stops within its optimality tolerance (it perturbs costs by 1e-12 and
            // accepts reduced costs above -1e-9), so it may end one vertex short on the nearly
            // flat dissipations of long, nearly straight snakes: the model must never be worse
            // than the LP beyond round-off, and the LP within its tolerance of the model.
            assert!(
                d_qs <= d_lp + 1e-12 * scale && d_lp <= d_qs + 1e-8 * scale,
                "N = {}, step {k}: dissipation {d_qs} W vs the LP's {d_lp} W",
                chain.link_count()
            );
            let v_scale = terms.iter().map(|t| t.b.abs()).fold(0.0, f64::max);
            // An optimality proof of the model's own answer, independent of the LP: where its
            // velocity is a clean vertex, the multipliers lie in [-1, 1].
            if let Some(margin) = uniqueness_margin(&terms, &xi, v_scale) {
                assert!(
                    margin >= -1e-9,
                    "N = {}, step {k}: the model's vertex is not optimal (multiplier {})",
                    chain.link_count(),
                    1.0 - margin
                );
                out.certified += 1;
            }
            if let Some(margin) = uniqueness_margin(&terms, &xi_lp, v_scale)
                && margin > 1e-6
            {
                // The certificate is exact: xi_lp is the unique minimiser of the problem as written,
                // so the model's vertex must be the same one, to round-off.
                let dx = xi - xi_lp;
                let length = chain.body_length();
                assert!(
                    dx.x.abs() <= 1e-10 * v_scale
                        && dx.y.abs() <= 1e-10 * v_scale
                        && dx.z.abs() * length <= 1e-10 * v_scale,
                    "N = {}, step {k}: xi {xi:?} vs the LP's unique minimiser {xi_lp:?}",
                    chain.link_count()
                );
                out.unique += 1;
            }
            out.compared += 1;
        }
        qs.step().unwrap();
    }
    out
}

fn long_snake(n: usize) -> (Chain, Environment, PaperGait, Vec<(f64, f64)>) {
    let chain = Chain::uniform(n, Link::plate(0.01, 0.005, 0.002).unwrap()).unwrap();
    let env = Environment::uniform(&chain, ContactLaw::coulomb_box(0.22, 0.66).unwrap()).unwrap();
    let gait = PaperGait::forward_deg(n, 6.0, 1.0, 4.0 * std::f64::consts::PI / n as f64).unwrap();
    (chain, env, gait, vec![(0.22, 0.66); n])
}

/// The reported failures: 81 links ("the vertex walk did not terminate") and 161 links ("the
/// dissipation is unbounded below"), L 0.01 m, A 6 deg, phase lag 4 pi / N, mu 0.22 / 0.66. A
/// whole cycle runs and matches the LP.
#[test]
fn long_snakes_81_and_161_links_match_the_lp() {
    for n in [81, 161] {
        let (chain, env, gait, mu) = long_snake(n);
        let mut qs = QuasiStatic::new(chain, env, gait, Accuracy::default(), Pose::identity())
            .unwrap_or_else(|e| panic!("N = {n}: {e}"));
        let steps = (1.0 / qs.nominal_step()).round() as usize;
        let out = compare_with_lp(&mut qs, &mu, steps, 4);
        assert!(
            out.compared >= 8 && out.unique * 2 >= out.compared && out.certified >= out.unique,
            "N = {n}: {} comparisons, {} unique, {} certified",
            out.compared,
            out.unique,
            out.certified
        );
        qs.advance_to(2.0)
            .unwrap_or_else(|e| panic!("N = {n}: {e}"));
    }
}

/// The longest chain the model promises: 1000 links run through a cycle.
#[test]
fn thousand_links_run() {
    let (chain, env, gait, mu) = long_snake(1000);
    let mut qs = QuasiStatic::new(chain, env, gait, Accuracy::default(), Pose::identity()).unwrap();
    let out = compare_with_lp(&mut qs, &mu, 16, 8);
    assert_eq!(out.compared, 2);
    qs.advance_to(1.0).unwrap();
}

/// Random chains (random link lengths, widths and masses, per-link coefficients) with random
/// smooth shape motions, from 3 to 500 links.
#[test]
fn random_chains_match_the_lp() {
    let mut rng = TestRng(0x5eed);
    let mut unique = 0;
    let mut compared = 0;
    for &n in &[3, 5, 11, 24, 60, 150, 500] {
        let chain = random_chain(&mut rng, n);
        let mu: Vec<(f64, f64)> = (0..n)
            .map(|_| (rng.range(0.05, 1.0), rng.range(0.05, 1.0)))
            .collect();
        let laws = mu
            .iter()
            .map(|&(t, n)| ContactLaw::coulomb_box(t, n).unwrap())
            .collect();
        let env = Environment::per_link(&chain, laws).unwrap();
        let mut gait = random_wiggle(&mut rng, n - 1);
        // Long chains curl less per joint, so that the body stays a snake rather than a ball.
        let scale = (10.0 / n as f64).sqrt().min(1.0);
        gait.amp.iter_mut().for_each(|a| *a *= scale);
        gait.offset.iter_mut().for_each(|a| *a *= scale);
        let acc = Accuracy {
            time_step: Some(0.013),
            ..Accuracy::default()
        };
        let mut qs = QuasiStatic::new(chain, env, gait, acc, Pose::identity()).unwrap();
        let steps = if n > 100 { 6 } else { 40 };
        let out = compare_with_lp(&mut qs, &mu, steps, if n > 100 { 3 } else { 2 });
        unique += out.unique;
        compared += out.compared;
    }
    // The certificate must actually have been exercised.
    assert!(
        unique * 2 >= compared,
        "only {unique} of {compared} minimisers proved unique"
    );
}
