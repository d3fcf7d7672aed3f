//! The braking-distance SCBF of a sphere, eqs. (25)–(44).
//!
//! With `Δρ = ρ − ρ_o` (26), `d = ‖Δρ‖`, `n̂ = Δρ / d`, `v_rel = n̂ᵀ v` (29) and `s = d − D_s`:
//! `h = √(2 a_br s) + v_rel` (31). Along the dynamics, with `v̇` the tool's linear acceleration,
//! `ḣ = a_br v_rel / √(2 a_br s) + (‖v‖² − v_rel²) / d + n̂ᵀ v̇` (40), and the condition
//! `ḣ ≥ −γ h^Z` (41), multiplied by `d`, is the row `a u ≤ b` of (42)–(44).
//!
//! The prediction of `v̇` from `u` is the dynamics form's, see [`BarrierState`].
//!
//! At and inside the boundary (`s ≤ 0`, where (40) is 0/0 or undefined) the barrier is extended
//! by `h = sign(s) √(2 a_br |s|) + v_rel`, continuous and increasing in `s`, whose derivative has
//! the same form with `|s|`; `|s|` is floored at [`S_FLOOR`] so the row stays finite. Inside,
//! `h < 0` and the row demands `ḣ ≥ γ |h|^Z > 0`: it pushes the state back to the safe set.

use super::{BarrierRow, BarrierState};
use crate::settings::{DynamicsForm, Sphere};
use nalgebra::Vector3;
use safeteach_dynamics::Vec6;

/// Floor of `|‖Δρ‖ − D_s|` in the derivative of the square root (m): keeps the row finite on the
/// boundary, where it is exactly 0/0. 1 µm is far below what a 1 ms step can resolve.
pub const S_FLOOR: f64 = 1e-6;
/// Floor of `‖Δρ‖` (m): the direction `n̂` is undefined at the centre; below this the direction
/// `+z` is used.
pub const D_FLOOR: f64 = 1e-9;

/// The barrier's geometry: `h` and the parts of `ḣ` that do not depend on `u`.
#[derive(Clone, Copy, Debug)]
struct Geometry {
    d: f64,
    n: Vector3<f64>,
    s: f64,
    h: f64,
    /// `a_br v_rel / √(2 a_br |s|) + (‖v‖² − v_rel²) / d`.
    drift: f64,
}

fn geometry(sphere: &Sphere, a_br: f64, rho: &Vector3<f64>, v: &Vector3<f64>) -> Geometry {
    let dr = rho - Vector3::from(sphere.center);
    let d_raw = dr.norm();
    let (d, n) = if d_raw > D_FLOOR {
        (d_raw, dr / d_raw)
    } else {
        (D_FLOOR, Vector3::z())
    };
    let s = d_raw - sphere.safety_distance;
    let v_rel = n.dot(v);
    let root = (2.0 * a_br * s.abs()).sqrt();
    let h = s.signum() * root + v_rel;
    let root_floor = (2.0 * a_br * s.abs().max(S_FLOOR)).sqrt();
    let drift = a_br * v_rel / root_floor + (v.norm_squared() - v_rel * v_rel) / d;
    Geometry { d, n, s, h, drift }
}

/// The barrier value `h` (31) alone (m/s).
pub fn barrier_value(sphere: &Sphere, a_br: f64, rho: &Vector3<f64>, v: &Vector3<f64>) -> f64 {
    geometry(sphere, a_br, rho, v).h
}

/// `h` (31) (m/s), the distance `‖Δρ‖` (26) (m) and the margin `‖Δρ‖ − D_s` (m) of the tool at
/// `rho` moving with `v`: what a record keeps of an obstacle when no row is built (a fault).
pub fn barrier_values(
    sphere: &Sphere,
    a_br: f64,
    rho: &Vector3<f64>,
    v: &Vector3<f64>,
) -> (f64, f64, f64) {
    let g = geometry(sphere, a_br, rho, v);
    (g.h, g.d, g.s)
}

/// `ḣ` (40) predicted by `form` for the control `u` (m/s²).
pub fn barrier_derivative(
    sphere: &Sphere,
    a_br: f64,
    form: DynamicsForm,
    st: &BarrierState,
    u: &Vec6,
) -> f64 {
    let g = geometry(sphere, a_br, &st.rho, &st.v);
    g.drift + g.n.dot(&st.vdot(form, u))
}

/// The QP row (42)–(44) for one sphere in the given dynamics form, with `κ(h) = γ h^Z`.
///
/// Exact and exact6: `a = −Δρᵀ W` on all six columns,
/// `b = a_br Δρᵀv / √(2 a_br s) + ‖v‖² − (Δρᵀv)²/‖Δρ‖² + ‖Δρ‖ γ h^Z − Δρᵀ c`; the exact form
/// differs in the QP, which corrects the force first with the moment held at `k^d`'s (the row's
/// moment columns moved into `b`: `b + Δρᵀ W_m k^d_m`, the row of the force alone).
/// Paper: `a = −Δρᵀ Γ [I₃, 0₃]` (43), `b` of (44) with `Φ v`.
/// Kinematic: as exact, with the point-mass `W = [I₃/m_k, 0]`, `c = 0` of its
/// [`BarrierState`].
pub fn sphere_row(
    sphere: &Sphere,
    a_br: f64,
    gamma: f64,
    z: u32,
    form: DynamicsForm,
    st: &BarrierState,
) -> BarrierRow {
    let g = geometry(sphere, a_br, &st.rho, &st.v);
    let dr = g.n * g.d;
    let kappa = gamma * g.h.powi(z as i32);
    let base = g.d * g.drift + g.d * kappa;
    let a_full = -(dr.transpose() * st.w); // 1×6
    let (a, b) = match form {
        DynamicsForm::Exact | DynamicsForm::Exact6 | DynamicsForm::Kinematic => {
            (a_full.transpose(), base - dr.dot(&st.c))
        }
        DynamicsForm::Paper => {
            let a = Vec6::new(a_full[0], a_full[1], a_full[2], 0.0, 0.0, 0.0);
            (a, base - dr.dot(&st.phi_v))
        }
    };
    BarrierRow {
        h: g.h,
        distance: g.d,
        margin: g.s,
        a,
        b,
        at_boundary: g.s <= 0.0,
        vdot_coefficient: dr,
        robust_margin: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> BarrierState {
        super::super::test_state(Vector3::new(0.3, 0.1, 0.4), Vector3::new(-0.2, 0.05, 0.1))
    }

    /// The row encodes exactly ḣ + γ hᶻ ≥ 0 (multiplied by d): a·u ≤ b ⇔ the prediction holds.
    #[test]
    fn row_is_the_barrier_condition_times_distance() {
        let sphere = Sphere {
            center: [0.0, 0.0, 0.35],
            safety_distance: 0.05,
        };
        let st = state();
        for form in DynamicsForm::ALL {
            let row = sphere_row(&sphere, 10.0, 1.0, 3, form, &st);
            for k in 0..20 {
                let mut u = Vec6::from_fn(|i, _| ((i * 7 + k * 13) % 11) as f64 - 5.0);
                if form != DynamicsForm::Exact6 {
                    // Forms that keep the moments nominal.
                    for i in 3..6 {
                        u[i] = st.kd[i];
                    }
                }
                let hdot = barrier_derivative(&sphere, 10.0, form, &st, &u);
                let lhs = row.distance * (hdot + row.h.powi(3));
                let slack = row.b - row.a.dot(&u);
                assert!(
                    (lhs - slack).abs() < 1e-12 * (1.0 + lhs.abs()),
                    "{form:?}: {lhs} vs {slack}"
                );
            }
        }
    }

    #[test]
    fn boundary_and_inside_stay_finite_and_push_out() {
        let st = BarrierState {
            v: Vector3::new(0.0, 0.0, -0.1),
            ..state()
        };
        for ds in [0.0, 1e-12, -0.01, -0.049] {
            // Place the sphere so that s = ds exactly along z.
            let dist = 0.05 + ds;
            let sphere = Sphere {
                center: [st.rho.x, st.rho.y, st.rho.z - dist],
                safety_distance: 0.05,
            };
            let row = sphere_row(&sphere, 10.0, 1.0, 3, DynamicsForm::Exact, &st);
            assert!(row.h.is_finite() && row.b.is_finite() && row.a.iter().all(|x| x.is_finite()));
            if ds < 0.0 {
                assert!(row.at_boundary && row.h < 0.0);
                // The projection of k^d onto the row makes the predicted ḣ ≥ γ|h|³ > 0: out.
                let viol = row.a.dot(&st.kd) - row.b;
                let u = if viol > 0.0 {
                    st.kd - row.a * (viol / row.a.norm_squared())
                } else {
                    st.kd
                };
                let hdot = barrier_derivative(&sphere, 10.0, DynamicsForm::Exact, &st, &u);
                assert!(
                    hdot >= -row.h.powi(3) * (1.0 - 1e-9) && hdot > 0.0,
                    "ḣ = {hdot} at s = {ds}"
                );
            }
        }
        // Exactly at the centre.
        let sphere = Sphere {
            center: st.rho.into(),
            safety_distance: 0.05,
        };
        let row = sphere_row(&sphere, 10.0, 1.0, 3, DynamicsForm::Exact, &st);
        assert!(row.h.is_finite() && row.b.is_finite());
    }
}
