//! A start inside the obstacle.

use super::helpers::*;

/// Tolerance of "h increases monotonically" from the sampling period. Over one period the QP
/// makes `ḣ(t_k) ≥ γ |h_k|^Z > 0` with the exact model (the plant here *is* the model, so the
/// prediction is exact up to the QP's KKT residual ε_qp ≤ 1e-9); the torque is held for `dt`
/// (zero-order hold), so `h_{k+1} − h_k = dt ḣ(t_k) + R` with `R ≥ ½ dt² min ḧ` (Taylor with
/// the Lagrange remainder). Hence `h_{k+1} ≥ h_k − ½ dt² Ḧ − dt ε_qp` with Ḧ a bound on `−ḧ`
/// over the step (only a negative ḧ can make h fall; the square root of (31) is convex inside
/// the sphere and only adds). The largest `−ḧ` comes from the first milliseconds when the
/// impedance pulls the tool out: the tool accelerates from rest at ~13 m/s² and the damping
/// `D` cuts that acceleration with the time constant `m/D` ≈ 20 ms, `ḧ ≈ −a D/m` ~ −10³ m/s³
/// (measured: 4.2·10³ m/s³). We take Ḧ = 10⁴ m/s³ and check the premise on the run (the
/// largest `−(h_{k+1} − 2h_k + h_{k−1}) / dt²` measured until h ≥ 0 must stay below it), so
/// the tolerance is ½ · 10⁻⁶ · 10⁴ + 10⁻¹² ≈ 5·10⁻³ m/s. (Measured: h never decreased at all,
/// the largest decrease is reported.)
const HDDOT_BOUND: f64 = 1e4;
const H_TOL: f64 = 0.5 * DT * DT * HDDOT_BOUND + DT * 1e-9;

/// The per-step checks while the tool starts inside: flags, monotone `h` until `h ≥ 0`,
/// effort limits. Returns (step at which h ≥ 0, largest measured |ḧ| inside, largest |τᵢ|/limit).
struct InsideRun {
    h: Vec<f64>,
    margin: Vec<f64>,
    crossed: Option<usize>,
    max_hddot: f64,
    max_decrease: f64,
    max_effort_ratio: f64,
}

fn run_started_inside(
    form: DynamicsForm,
    reference: impl Fn(f64) -> Reference,
    steps: usize,
) -> InsideRun {
    let egg = egg([0.0, 0.03, 0.0]); // D_s = 0.05: the tool starts 2 cm inside.
    let mut ctrl = Controller::new(
        model(),
        Settings {
            form,
            ..Settings::default()
        },
        &[egg],
    )
    .unwrap();
    let mut run = InsideRun {
        h: Vec::new(),
        margin: Vec::new(),
        crossed: None,
        max_hddot: 0.0,
        max_decrease: 0.0,
        max_effort_ratio: 0.0,
    };
    let eff = ctrl.model().limits().effort;
    closed_loop(
        &mut ctrl,
        q0(),
        steps,
        reference,
        |_, _, _| Vector3::zeros(),
        |_, _| {},
        |k, cmd, ctrl| {
            check_command(ctrl, cmd, &format!("{form:?} step {k}"));
            let r = &cmd.record;
            assert!(
                !is_fault(r.status),
                "{form:?}: {} at step {k}",
                r.status.as_str()
            );
            let (h, s) = (r.h[0], r.margin[0]);
            if k == 0 {
                assert!((s + 0.02).abs() < 1e-12, "start margin {s}");
                // "Started unsafe": both flags on the very first record.
                assert!(
                    r.flags.contains(StepFlag::Unsafe) && r.flags.contains(StepFlag::AtBoundary),
                    "first record: {}",
                    r.flags
                );
            }
            assert_eq!(r.flags.contains(StepFlag::AtBoundary), s <= 0.0, "step {k}");
            assert_eq!(r.flags.contains(StepFlag::Unsafe), h < 0.0, "step {k}");
            assert!(!r.flags.contains(StepFlag::EffortLimit), "step {k}");
            for i in 0..6 {
                run.max_effort_ratio = run.max_effort_ratio.max(cmd.tau[i].abs() / eff[i]);
            }
            if run.crossed.is_none() {
                if let Some(&prev) = run.h.last() {
                    run.max_decrease = run.max_decrease.max(prev - h);
                    assert!(
                        h >= prev - H_TOL,
                        "{form:?}: h fell from {prev} to {h} at step {k} while inside"
                    );
                }
                if run.h.len() >= 2 {
                    let n = run.h.len();
                    // Only a negative ḧ can make h fall: track −ḧ.
                    let dd = -(h - 2.0 * run.h[n - 1] + run.h[n - 2]) / (DT * DT);
                    run.max_hddot = run.max_hddot.max(dd);
                }
                if h >= 0.0 {
                    run.crossed = Some(k);
                }
            }
            run.h.push(h);
            run.margin.push(s);
        },
    );
    assert!(
        run.max_hddot < HDDOT_BOUND,
        "{form:?}: the premise of the tolerance fails: −ḧ up to {}",
        run.max_hddot
    );
    assert!(run.max_effort_ratio <= 1.0);
    run
}

/// Started 2 cm inside, no operator, the reference held at the start (inside, so the
/// impedance pulls the tool in): the filter alone pushes it out. `h` increases monotonically
/// at the rate the barrier condition asks, `ḣ = γ |h|^Z`, i.e. along
/// `h(t) = −(h₀⁻² + 2γt)^{−1/2}` for Z = 3 — an asymptotic approach: `h` → 0⁻ and the tool
/// does not leave the safe-set complement in finite time while the reference stays inside
/// (open finding in docs/robustness.md). The flags say `unsafe|at_boundary` on every step.
#[test]
fn started_inside_with_the_reference_inside_is_pushed_out_at_the_barrier_rate() {
    let s = Settings::default();
    assert_eq!((s.z, s.gamma), (3, 1.0));
    // Exact6 is left out: it corrects the moments too, and the rotation that adds lets the tool
    // leave (h ≥ 0 after about 2.6 s), so the asymptotic approach asserted here is that of the
    // forms that correct the force only.
    for form in DynamicsForm::ALL
        .into_iter()
        .filter(|f| *f != DynamicsForm::Exact6)
    {
        let steps = 3000;
        let run = run_started_inside(form, |_| hold_start(), steps);
        let h0 = run.h[0];
        assert!(
            (h0 + (2.0 * 10.0 * 0.02f64).sqrt()).abs() < 1e-9,
            "h₀ = {h0}"
        );
        // The paper form predicts v̇ from the 3×3 blocks only, so the true ḣ is not the one the
        // QP asked for: it is only checked for monotonicity.
        for k in (0..steps)
            .step_by(100)
            .filter(|_| form == DynamicsForm::Exact)
        {
            let t = k as f64 * DT;
            let ode = -1.0 / (1.0 / (h0 * h0) + 2.0 * s.gamma * t).sqrt();
            // The QP keeps ḣ ≥ γ|h|³: h stays above the ODE's solution (to the discretisation).
            assert!(
                run.h[k] >= ode - 1e-3,
                "{form:?}: h({t}) = {} below the barrier rate {ode}",
                run.h[k]
            );
            // …and the filter does no more than it must (within 5 %).
            assert!(run.h[k] <= ode * 0.95, "{form:?}: h({t}) = {}", run.h[k]);
        }
        let last = *run.h.last().unwrap();
        let m_last = *run.margin.last().unwrap();
        assert!(run.crossed.is_none() && last < 0.0 && m_last < 0.0);
        assert!(
            m_last > -0.01,
            "{form:?}: the tool moved out only to margin {m_last}"
        );
        println!(
            "{form:?}: h {h0:.4} → {last:.4} m/s in {} s, margin −0.02 → {m_last:.5} m, \
             max −ḧ inside {:.3} m/s³, largest decrease of h {:.1e} m/s, max |τᵢ|/limit {:.3}",
            steps as f64 * DT,
            run.max_hddot,
            run.max_decrease,
            run.max_effort_ratio
        );
    }
}

/// Started 2 cm inside, no operator, the reference 1 cm outside the sphere on the far side:
/// `h` increases monotonically until `h ≥ 0` (within 1 s), then stays ≥ 0 (to the tolerance);
/// the margin becomes ≥ 0 and stays so; the flags clear once out.
#[test]
fn started_inside_with_the_reference_outside_exits_and_stays_out() {
    let (p0, r0) = tool_pose(&model(), &q0());
    // Centre at p0 + 0.03 y: the nearest safe point is p0 − 0.02 y; the reference is 1 cm
    // beyond it.
    let outside = Reference {
        position: p0 - Vector3::new(0.0, 0.03, 0.0),
        orientation: r0,
        twist: Vec6::zeros(),
    };
    for form in DynamicsForm::ALL {
        let run = run_started_inside(form, |_| outside, 2000);
        let crossed = run.crossed.expect("h never reached 0");
        assert!(crossed < 1000, "{form:?}: h ≥ 0 only at step {crossed}");
        let after_h = run.h[crossed..]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        assert!(after_h >= -H_TOL, "{form:?}: h = {after_h} after crossing");
        let out = run
            .margin
            .iter()
            .position(|s| *s >= 0.0)
            .expect("never left");
        let after_m = run.margin[out..]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        assert!(after_m >= -1e-6, "{form:?}: re-entered, margin {after_m}");
        assert!(*run.margin.last().unwrap() > 0.005);
        println!(
            "{form:?}: h ≥ 0 at step {crossed}, margin ≥ 0 at step {out}, min h after {after_h:.2e}, \
             max −ḧ inside {:.3} m/s³, largest decrease of h until h ≥ 0 {:.1e} m/s, max |τᵢ|/limit {:.3}",
            run.max_hddot, run.max_decrease, run.max_effort_ratio
        );
    }
}

// ---------------------------------------------------------------------------------------------
