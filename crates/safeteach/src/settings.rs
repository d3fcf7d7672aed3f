//! Controller settings: plain data with the paper's defaults (Sec. IV-B) and a `validate()` that
//! names the offending field and value.

use crate::{ControllerError, MAX_JOINTS};
use serde::{Deserialize, Serialize};

/// Which dynamics the safety constraint uses to predict the tool acceleration `v̇`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DynamicsForm {
    /// Exact: `v̇ = (M_ξ⁻¹ (u − C_ξ ξ̇))[0:3]` with the whole first three rows; only the force is
    /// corrected, the moments stay nominal and their effect on `v̇` moves into `b`.
    #[default]
    Exact,
    /// Exact rows, all six components of `u` free (`Q = I` as in (46)).
    Exact6,
    /// The paper's `Φ`, `Γ` of (35)–(36): the 3×3 blocks only.
    Paper,
    /// A kinematic braking-distance barrier that ignores the robot's dynamics, like the
    /// kinematic formulations the paper contrasts itself with: the tool is a point mass,
    /// `v̇ = f / m_k` with the constant `m_k = kinematic_mass`, no Coriolis or coupling terms.
    Kinematic,
}

impl DynamicsForm {
    /// Every form, in declaration order.
    pub const ALL: [DynamicsForm; 4] = [
        DynamicsForm::Exact,
        DynamicsForm::Exact6,
        DynamicsForm::Paper,
        DynamicsForm::Kinematic,
    ];

    /// The form's name, as in scenario files (its serde name) and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            DynamicsForm::Exact => "exact",
            DynamicsForm::Exact6 => "exact6",
            DynamicsForm::Paper => "paper",
            DynamicsForm::Kinematic => "kinematic",
        }
    }

    /// One line on what the form predicts (for help texts).
    pub fn description(self) -> &'static str {
        match self {
            DynamicsForm::Exact => "Exact operational-space rows; only the force is corrected",
            DynamicsForm::Exact6 => "Exact rows, all six components of the command corrected",
            DynamicsForm::Paper => "The paper's 3×3 blocks Φ, Γ of (35)–(36)",
            DynamicsForm::Kinematic => "A point-mass (kinematic) braking barrier",
        }
    }
}

crate::status::named!(DynamicsForm, "dynamics form");

/// One value for every joint, or one value per joint. In a scenario file: a number, or an array of
/// one number per joint (6 or 7 for the Panda; [`crate::Controller::new`] checks the count
/// against the robot's joints).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged, try_from = "PerJointRaw")]
pub enum PerJoint {
    /// The same value for every joint.
    All(f64),
    /// One value per joint, base to tool (at most [`MAX_JOINTS`]).
    Each(Vec<f64>),
}

impl Default for PerJoint {
    fn default() -> Self {
        PerJoint::All(0.0)
    }
}

impl PerJoint {
    /// The value of joint `j` (0-based); `All` gives the same value for any `j`, `Each` 0 beyond
    /// its last joint.
    pub fn get(&self, j: usize) -> f64 {
        match self {
            PerJoint::All(x) => *x,
            PerJoint::Each(v) => v.get(j).copied().unwrap_or(0.0),
        }
    }

    /// The values of joints `0..MAX_JOINTS` (0 beyond an `Each`'s last joint).
    pub fn values(&self) -> [f64; MAX_JOINTS] {
        std::array::from_fn(|j| self.get(j))
    }

    /// The values as given: one for `All`, one per joint for `Each`.
    pub fn given(&self) -> &[f64] {
        match self {
            PerJoint::All(x) => std::slice::from_ref(x),
            PerJoint::Each(v) => v,
        }
    }

    /// How many values were given per joint: `None` for `All`.
    pub fn count(&self) -> Option<usize> {
        match self {
            PerJoint::All(_) => None,
            PerJoint::Each(v) => Some(v.len()),
        }
    }

    /// Whether every value is 0.
    pub fn is_zero(&self) -> bool {
        self.values().iter().all(|x| *x == 0.0)
    }
}

/// What a scenario file may hold for a [`PerJoint`]: a number or an array.
#[derive(Deserialize)]
#[serde(untagged)]
enum PerJointRaw {
    One(f64),
    Many(Vec<f64>),
}

impl TryFrom<PerJointRaw> for PerJoint {
    type Error = String;
    fn try_from(raw: PerJointRaw) -> Result<Self, String> {
        match raw {
            PerJointRaw::One(x) => Ok(PerJoint::All(x)),
            PerJointRaw::Many(v) if v.len() == 1 => Ok(PerJoint::All(v[0])),
            PerJointRaw::Many(v) if v.is_empty() || v.len() > MAX_JOINTS => Err(format!(
                "expected one number or one per joint (at most {MAX_JOINTS}), got {} values: {v:?}",
                v.len()
            )),
            PerJointRaw::Many(v) => Ok(PerJoint::Each(v)),
        }
    }
}

/// The energy tank of eqs. (8)–(10).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TankSettings {
    /// Initial energy `T(z(0)) = ½ z(0)²` (J). Must be ≥ `lower_bound`.
    pub initial_energy: f64,
    /// Upper bound `T̄` (J): above it, dissipated energy is no longer stored (`φ = 0`).
    pub upper_bound: f64,
    /// Lower bound `δ` (J) the tank never goes below.
    pub lower_bound: f64,
}

impl Default for TankSettings {
    fn default() -> Self {
        // The paper gives no numbers; these hold the energy of stiffening the 250 N/m spring by
        // several hundred N/m over a 0.1 m deflection (½ Δξᵀ ΔK Δξ ≈ 2.5 J) a few times.
        Self {
            initial_energy: 5.0,
            upper_bound: 10.0,
            lower_bound: 0.1,
        }
    }
}

/// The robot's limits inside the QP (`docs/math.md`, "Joint limits in the QP"): the effort and
/// torque-rate limits as hard rows, the position and velocity limits as barrier rows
/// (`barrier/joint.rs`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LimitSettings {
    /// Put the limits into the QP (default). `false` gives the paper's QP with the barrier rows
    /// of the obstacles only.
    pub enabled: bool,
    /// Share of every joint's effort limit that braking one joint may use, in (0, 1]; sets the
    /// default deceleration of the position barrier.
    pub braking_torque_share: f64,
    /// Braking deceleration of the position barrier (rad/s², one value or one per joint);
    /// default: derived from the torque budget (`JointLimitModel::new`).
    pub joint_deceleration: Option<PerJoint>,
    /// `γ` of the position barrier (1/s).
    pub position_gamma: f64,
    /// `γ_v` of the velocity barrier (1/s). At rest the velocity rows allow `|q̈_j| ≤ γ_v v_max,j`
    /// (109–130 rad/s² on the Panda with 50), so that they act near the velocity limit and not on
    /// ordinary motion of the light wrist joints (with 10 they bounded it to 22–26 rad/s²).
    pub velocity_gamma: f64,
    /// Keep this far inside the model's position limits (rad, ≥ 0). The barrier holds the
    /// sampled joint at its limit to within the discretisation (µrad); 0.01 rad keeps it inside
    /// the model's limits also with a plant that differs from the model.
    pub position_margin: f64,
    /// Keep this share below the model's velocity limits, in [0, 1): the velocity rows aim at
    /// `(1 − velocity_margin) v_max`. They bound the acceleration predicted at the sample, and
    /// the plant's over the period differs from it by the discretisation: at the limit a joint
    /// settled 0.02–0.05 % above its target with an exact estimate; 1 % keeps it below the
    /// model's limit with twenty times that.
    pub velocity_margin: f64,
}

impl Default for LimitSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            braking_torque_share: 0.5,
            joint_deceleration: None,
            position_gamma: 10.0,
            velocity_gamma: 50.0,
            position_margin: 0.01,
            velocity_margin: 0.01,
        }
    }
}

impl LimitSettings {
    fn validate(&self) -> Result<(), ControllerError> {
        let s = self.braking_torque_share;
        if !(s > 0.0 && s <= 1.0) {
            return Err(invalid(
                "limits.braking_torque_share",
                s,
                "must be in (0, 1]: a share of the effort limit",
            ));
        }
        if let Some(pj) = &self.joint_deceleration {
            for (j, v) in pj.given().iter().enumerate() {
                positive(&format!("limits.joint_deceleration[{j}]"), *v)?;
            }
        }
        positive("limits.position_gamma", self.position_gamma)?;
        positive("limits.velocity_gamma", self.velocity_gamma)?;
        if !(self.position_margin.is_finite() && self.position_margin >= 0.0) {
            return Err(invalid(
                "limits.position_margin",
                self.position_margin,
                "must be finite and ≥ 0 (rad)",
            ));
        }
        let v = self.velocity_margin;
        if !(0.0..1.0).contains(&v) {
            return Err(invalid(
                "limits.velocity_margin",
                v,
                "must be in [0, 1): a share of the velocity limit",
            ));
        }
        Ok(())
    }
}

/// Settings of [`crate::Controller`]. Defaults are the paper's values (Sec. IV-B).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Settings {
    /// Diagonal of the stiffness `K` `[N/m ×3; Nm/rad ×3]`.
    pub stiffness: [f64; 6],
    /// Diagonal of the damping `D` `[N s/m ×3; Nm s/rad ×3]`; the paper uses `2√K`.
    pub damping: [f64; 6],
    /// `γ` of `κ(h) = γ h^Z` (> 0).
    pub gamma: f64,
    /// `Z` of `κ(h) = γ h^Z`, a positive odd integer.
    pub z: u32,
    /// Braking acceleration `a_br` (m/s², > 0).
    pub a_br: f64,
    /// Control period (s).
    pub dt: f64,
    /// Dynamics used by the safety constraint.
    pub form: DynamicsForm,
    /// Energy tank.
    pub tank: TankSettings,
    /// The constant mass of the `kinematic` form (kg). 2 kg is about the Panda's effective
    /// translational mass at the tool in the paper's pose.
    pub kinematic_mass: f64,
    /// The damping variation `ΔD` of (50) may reach this multiple of the largest nominal damping
    /// (so `D'` stays within `(1 + factor) D`); beyond it the correction is not booked as damping.
    pub max_damping_factor: f64,
    /// `α` is this fraction of the bound (53), in (0, 1).
    pub alpha_fraction: f64,
    /// `k_C` of (54); `None`: estimated from the model when the controller is built
    /// ([`crate::estimate_k_c`], about 2 ms: a caller that builds many controllers of one model
    /// can estimate it once and set it here).
    pub k_c: Option<f64>,
    /// Torque-rate limit `τ̇_max` (Nm/s) on the command without gravity, as Franka defines it
    /// (its limit is 1000): a hard row of the QP (and a last clamp of the command).
    pub torque_rate_limit: f64,
    /// Joint damping of the fault command (Nm s/rad).
    pub fault_damping: f64,
    /// Above this condition number of `J`, `J⁻¹` is replaced by the damped pseudo-inverse
    /// `Jᵀ(JJᵀ + λ²I)⁻¹`, `λ = ‖J‖_F / max_jacobian_condition` (flag `singular_jacobian`); the
    /// rows need no inverse and stay exact.
    pub max_jacobian_condition: f64,
    /// An external-torque estimate beyond this multiple of the effort limits is clamped to it
    /// (flag `estimate_clamped`).
    pub max_external_factor: f64,
    /// A reference farther than this from the tool (m) is implausible: the last valid one is
    /// held (flag `reference_held`).
    pub max_reference_distance: f64,
    /// A reference twist faster than this `[m/s, rad/s]` is implausible: the last valid one is
    /// held; twice the Panda's Cartesian limits by default.
    pub max_reference_speed: [f64; 2],
    /// The robot's limits in the QP.
    pub limits: LimitSettings,
    /// Bound `δ_j` on the error of the external-torque estimate, `|τ̂_ext,j − τ_ext,j| ≤ δ_j`
    /// (Nm; one value for all joints or one per joint; with a wrench estimate, a bound on the joint
    /// torques `Jᵀ (F̂_ext − F_ext)` of its error). Every barrier row is tightened by the
    /// worst case of this error (`docs/math.md`, "Robust margin"). 0, the default, is the paper's
    /// assumption of an exact estimate; about 0.5 Nm per joint covers the offsets of a Franka's
    /// estimate at rest (`docs/math.md`). Not written when 0 (files written before it existed
    /// stay the same).
    #[serde(skip_serializing_if = "PerJoint::is_zero")]
    pub external_torque_error: PerJoint,
    /// Slope `λ` (1/s) of the linear term that the robust margin adds to the class-K function:
    /// a row's margin `m` is charged in full at the boundary (`h ≤ 0`) and fades as `m − λ h`
    /// to 0 at `h = m/λ`, i.e. the row is the robust CBF `ḣ ≥ −(γ κ(h) + min(m, λ h)) + m`
    /// (`docs/math.md`, "Robust margin"). Without it the paper's `κ = γ h³` holds the arm where
    /// `γ h³ = m`, 10–18 cm out for 0.5 Nm on a Panda; with 50/s, within a millimetre of `D_s`.
    /// 0 charges the margin everywhere. Not written when it is the default.
    #[serde(skip_serializing_if = "is_default_robust_gamma")]
    pub robust_gamma: f64,
    /// Tares the external-torque estimate at the start (s; 0, the default, is off): the
    /// per-joint median of `τ̂_ext` over the first `tare_time` of steps is taken as the
    /// estimate's offset and subtracted from then on, if every joint's lies within
    /// `external_torque_error` (flag `tare_applied`; else nothing is subtracted, flag
    /// `tare_rejected`). Nobody may touch the arm during that time. The declared
    /// `external_torque_error` must then bound the tared estimate's error (`docs/math.md`,
    /// "Taring the estimate"). At most [`MAX_TARE_STEPS`] steps. Not written when 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub tare_time: f64,
    /// The null-space posture impedance of a redundant arm (7 joints; unused with 6). Not
    /// written when it is the default.
    #[serde(skip_serializing_if = "NullspaceSettings::is_default")]
    pub nullspace: NullspaceSettings,
}

/// The dynamically consistent null-space posture impedance of a redundant arm, as in Franka's
/// Cartesian impedance example controller: `τ_ns = (I − Jᵀ J̄ᵀ)(K_ns (q_ns − q) − D_ns q̇)`
/// with `J̄ = M⁻¹ Jᵀ Λ` (Khatib's dynamically consistent inverse), so that `τ_ns` causes no
/// tool acceleration (`J M⁻¹ (I − Jᵀ J̄ᵀ) = 0`) and only moves the elbow (`docs/math.md`,
/// "Seven joints: the null space").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NullspaceSettings {
    /// `K_ns` (Nm/rad, ≥ 0, the same for every joint). Franka's example offers 0–100 Nm/rad.
    pub stiffness: f64,
    /// `D_ns` (Nm s/rad, ≥ 0); `None`: `2√K_ns`, Franka's choice.
    pub damping: Option<f64>,
    /// `q_ns` (rad, one per joint); `None`: the joint position of the first step.
    pub posture: Option<Vec<f64>>,
    /// Energy (J) above the tank's lower bound `δ` that the null-space torque leaves to the
    /// Cartesian impedance and its variation: below `δ + tank_reserve` the torque is scaled
    /// down so that it draws nothing more (the posture is the lowest priority).
    pub tank_reserve: f64,
}

impl Default for NullspaceSettings {
    fn default() -> Self {
        Self {
            stiffness: 10.0,
            damping: None,
            posture: None,
            tank_reserve: 1.0,
        }
    }
}

impl NullspaceSettings {
    fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// `D_ns` in use: the setting, or `2√K_ns`.
    pub fn damping_value(&self) -> f64 {
        self.damping.unwrap_or(2.0 * self.stiffness.sqrt())
    }

    fn validate(&self) -> Result<(), ControllerError> {
        let nonneg = |field: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(invalid(field, v, "must be finite and ≥ 0"))
            }
        };
        nonneg("nullspace.stiffness", self.stiffness)?;
        nonneg("nullspace.tank_reserve", self.tank_reserve)?;
        if let Some(d) = self.damping {
            nonneg("nullspace.damping", d)?;
        }
        if let Some(q) = &self.posture {
            if q.len() > MAX_JOINTS || q.iter().any(|x| !x.is_finite()) {
                return Err(invalid(
                    "nullspace.posture",
                    q,
                    "must be one finite joint position (rad) per joint",
                ));
            }
        }
        Ok(())
    }
}

/// The longest tare (steps): `tare_time / dt` may not exceed it (10 s at 1 kHz would be 10⁴;
/// a second is plenty, and the controller holds this many samples).
pub const MAX_TARE_STEPS: usize = 2000;

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// The default `robust_gamma` (1/s): the joint velocity rows' `γ_v`, well inside the 1 ms
/// period's stable range (`λ dt = 0.05`).
pub const DEFAULT_ROBUST_GAMMA: f64 = 50.0;

fn is_default_robust_gamma(v: &f64) -> bool {
    *v == DEFAULT_ROBUST_GAMMA
}

impl Default for Settings {
    fn default() -> Self {
        let k = [250.0, 250.0, 250.0, 10.0, 10.0, 10.0];
        Self {
            stiffness: k,
            damping: k.map(|x: f64| 2.0 * x.sqrt()),
            gamma: 1.0,
            z: 3,
            a_br: 10.0,
            dt: 1e-3,
            form: DynamicsForm::Exact,
            kinematic_mass: 2.0,
            max_damping_factor: 10.0,
            tank: TankSettings::default(),
            alpha_fraction: 0.9,
            k_c: None,
            torque_rate_limit: 1000.0,
            fault_damping: 5.0,
            max_jacobian_condition: 1e4,
            limits: LimitSettings::default(),
            max_external_factor: 10.0,
            max_reference_distance: 1.0,
            max_reference_speed: [3.4, 5.0],
            external_torque_error: PerJoint::All(0.0),
            robust_gamma: DEFAULT_ROBUST_GAMMA,
            tare_time: 0.0,
            nullspace: NullspaceSettings::default(),
        }
    }
}

fn invalid(field: &str, value: impl std::fmt::Debug, reason: &str) -> ControllerError {
    ControllerError::InvalidSetting {
        field: field.to_string(),
        value: format!("{value:?}"),
        reason: reason.to_string(),
    }
}

fn positive(field: &str, v: f64) -> Result<(), ControllerError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, v, "must be a finite number > 0"))
    }
}

impl Settings {
    /// Checks every field; the error names the first offending field and its value.
    pub fn validate(&self) -> Result<(), ControllerError> {
        for (i, v) in self.stiffness.iter().enumerate() {
            positive(&format!("stiffness[{i}]"), *v).map_err(|_| {
                invalid(
                    "stiffness",
                    self.stiffness,
                    "K must be positive definite: every diagonal entry finite and > 0",
                )
            })?;
        }
        for v in &self.damping {
            positive("damping", *v).map_err(|_| {
                invalid(
                    "damping",
                    self.damping,
                    "D must be positive definite: every diagonal entry finite and > 0",
                )
            })?;
        }
        positive("gamma", self.gamma)?;
        if self.z == 0 || self.z.is_multiple_of(2) {
            return Err(invalid(
                "z",
                self.z,
                "Z must be a positive odd integer (1, 3, 5, …)",
            ));
        }
        if self.z > 15 {
            return Err(invalid(
                "z",
                self.z,
                "Z above 15 makes γ h^Z overflow for h > 10^20; use Z ≤ 15",
            ));
        }
        positive("a_br", self.a_br)?;
        positive("kinematic_mass", self.kinematic_mass)?;
        positive("max_damping_factor", self.max_damping_factor)?;
        positive("dt", self.dt)?;
        if self.dt < 1e-6 {
            return Err(invalid("dt", self.dt, "a control period below 1 µs is not a control period (and makes P_K = ½ΔξᵀΔK'Δξ/dt overflow)"));
        }
        if self.dt > 0.1 {
            return Err(invalid(
                "dt",
                self.dt,
                "a control period above 0.1 s cannot keep the barrier condition in discrete time",
            ));
        }
        let t = &self.tank;
        positive("tank.lower_bound", t.lower_bound)?;
        positive("tank.upper_bound", t.upper_bound)?;
        if t.lower_bound >= t.upper_bound {
            return Err(invalid(
                "tank.lower_bound",
                t.lower_bound,
                "needs 0 < δ < T̄ (tank.upper_bound)",
            ));
        }
        if !(t.initial_energy.is_finite() && t.initial_energy >= t.lower_bound) {
            return Err(invalid(
                "tank.initial_energy",
                t.initial_energy,
                "needs T(z(0)) ≥ δ (tank.lower_bound), finite",
            ));
        }
        if !(self.alpha_fraction > 0.0 && self.alpha_fraction < 1.0) {
            return Err(invalid(
                "alpha_fraction",
                self.alpha_fraction,
                "must be in (0, 1) so that α stays strictly below the bound (53)",
            ));
        }
        if let Some(k) = self.k_c {
            positive("k_c", k)?;
        }
        positive("torque_rate_limit", self.torque_rate_limit)?;
        if !(self.fault_damping.is_finite() && self.fault_damping >= 0.0) {
            return Err(invalid(
                "fault_damping",
                self.fault_damping,
                "must be finite and ≥ 0",
            ));
        }
        self.limits.validate()?;
        positive("max_external_factor", self.max_external_factor)?;
        positive("max_reference_distance", self.max_reference_distance)?;
        positive("max_reference_speed[0]", self.max_reference_speed[0])?;
        positive("max_reference_speed[1]", self.max_reference_speed[1])?;
        for (j, v) in self.external_torque_error.given().iter().enumerate() {
            if !(v.is_finite() && *v >= 0.0) {
                return Err(invalid(
                    &format!("external_torque_error[{j}]"),
                    v,
                    "a bound on |τ̂_ext − τ_ext| (Nm) must be finite and ≥ 0",
                ));
            }
        }
        if !(self.robust_gamma.is_finite() && self.robust_gamma >= 0.0) {
            return Err(invalid(
                "robust_gamma",
                self.robust_gamma,
                "must be finite and ≥ 0 (1/s)",
            ));
        }
        if !(self.tare_time.is_finite() && self.tare_time >= 0.0) {
            return Err(invalid(
                "tare_time",
                self.tare_time,
                "must be finite and ≥ 0 (s; 0 is off)",
            ));
        }
        if self.tare_time > 0.0 {
            if (self.tare_time / self.dt).round() as usize > MAX_TARE_STEPS {
                return Err(invalid(
                    "tare_time",
                    self.tare_time,
                    &format!(
                        "is more than {MAX_TARE_STEPS} control periods of dt = {} s",
                        self.dt
                    ),
                ));
            }
            if self.external_torque_error.given().iter().all(|v| *v == 0.0) {
                return Err(invalid(
                    "tare_time",
                    self.tare_time,
                    "needs external_torque_error > 0: a tare is accepted only within that bound",
                ));
            }
        }
        self.nullspace.validate()?;
        if !(self.max_jacobian_condition.is_finite() && self.max_jacobian_condition > 1.0) {
            return Err(invalid(
                "max_jacobian_condition",
                self.max_jacobian_condition,
                "must be finite and > 1",
            ));
        }
        Ok(())
    }
}

impl Settings {
    /// The checks that need the robot's number of joints `dof`: every per-joint list has one
    /// value per joint. ([`Settings::validate`] checks the rest.)
    pub fn validate_for_dof(&self, dof: usize) -> Result<(), ControllerError> {
        let count = |field: &str, n: Option<usize>, shown: &dyn std::fmt::Debug| match n {
            Some(n) if n != dof => Err(invalid(
                field,
                shown,
                &format!("has {n} values; the robot has {dof} joints (give one value or {dof})"),
            )),
            _ => Ok(()),
        };
        count(
            "external_torque_error",
            self.external_torque_error.count(),
            &self.external_torque_error,
        )?;
        if let Some(pj) = &self.limits.joint_deceleration {
            count("limits.joint_deceleration", pj.count(), pj)?;
        }
        if let Some(q) = &self.nullspace.posture {
            count("nullspace.posture", Some(q.len()), q)?;
        }
        Ok(())
    }
}

/// A sphere on the arm that every obstacle must keep clear of (`[[robot.protect]]` of a
/// scenario): its centre at `offset` (m) in the frame of the URDF link `link`, its radius
/// `radius` (m). The tool point (radius 0) is always protected; these add rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProtectedSphere {
    /// A name for reports (`elbow`); default: the link's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// URDF link carrying the sphere (on the chain from the base to the tool).
    pub link: String,
    /// Centre in the link's frame (m).
    #[serde(default)]
    pub offset: [f64; 3],
    /// Radius (m, ≥ 0).
    pub radius: f64,
}

/// A spherical forbidden region (the paper's obstacle): the tool centre must stay at least
/// `safety_distance` `D_s = r_rb + r_o` (25) from `center`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sphere {
    /// Centre `ρ_o` (m, base frame).
    pub center: [f64; 3],
    /// `D_s` (m); `radius` in files is the same field.
    #[serde(alias = "radius")]
    pub safety_distance: f64,
}

impl Sphere {
    /// From the radii of (25): `D_s = r_rb + r_o`.
    pub fn from_radii(center: [f64; 3], tool_radius: f64, obstacle_radius: f64) -> Self {
        Self {
            center,
            safety_distance: tool_radius + obstacle_radius,
        }
    }
}

/// A half-space bounded by a plane: the tool must stay on the side that `normal` points to.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plane {
    /// A point on the plane (m, base frame).
    pub point: [f64; 3],
    /// The normal, towards the free side (any length > 0; normalised where it is used).
    pub normal: [f64; 3],
}

/// A capsule: every point within `radius` of the segment from `a` to `b`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Capsule {
    /// One end of the axis (m, base frame).
    pub a: [f64; 3],
    /// The other end (m, base frame); differs from `a`.
    pub b: [f64; 3],
    /// Radius (m), > 0.
    pub radius: f64,
}

/// A box (cuboid), oriented: `R = Rz(yaw) Ry(pitch) Rx(roll)` maps its axes to the base frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cuboid {
    /// Centre (m, base frame).
    pub center: [f64; 3],
    /// Half the edge lengths along the box's own axes (m), each > 0.
    pub half_extents: [f64; 3],
    /// `[roll, pitch, yaw]` (rad).
    #[serde(default)]
    pub rotation: [f64; 3],
}

impl Cuboid {
    /// `R = Rz(yaw) Ry(pitch) Rx(roll)`: box axes to base frame.
    pub fn rotation_matrix(&self) -> nalgebra::Matrix3<f64> {
        let [r, p, y] = self.rotation;
        *nalgebra::Rotation3::from_euler_angles(r, p, y).matrix()
    }
}

/// A forbidden region: a sphere (the paper's), a plane, a capsule or a box
/// (`barrier/sphere.rs`, `barrier/shape.rs`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "lowercase")]
pub enum Obstacle {
    /// A sphere.
    Sphere(Sphere),
    /// A half-space.
    Plane(Plane),
    /// A capsule.
    Capsule(Capsule),
    /// A box.
    #[serde(rename = "box")]
    Cuboid(Cuboid),
}

impl Obstacle {
    /// Its shape's name, as in files (the serde tag): `sphere`, `plane`, `capsule`, `box`.
    pub fn shape_name(&self) -> &'static str {
        match self {
            Obstacle::Sphere(_) => "sphere",
            Obstacle::Plane(_) => "plane",
            Obstacle::Capsule(_) => "capsule",
            Obstacle::Cuboid(_) => "box",
        }
    }

    /// The same obstacle moved by `offset` (m, base frame).
    pub fn translated(&self, offset: &nalgebra::Vector3<f64>) -> Obstacle {
        let sh = |p: [f64; 3]| -> [f64; 3] { (nalgebra::Vector3::from(p) + offset).into() };
        match *self {
            Obstacle::Sphere(s) => Obstacle::Sphere(Sphere {
                center: sh(s.center),
                ..s
            }),
            Obstacle::Plane(p) => Obstacle::Plane(Plane {
                point: sh(p.point),
                ..p
            }),
            Obstacle::Capsule(c) => Obstacle::Capsule(Capsule {
                a: sh(c.a),
                b: sh(c.b),
                ..c
            }),
            Obstacle::Cuboid(b) => Obstacle::Cuboid(Cuboid {
                center: sh(b.center),
                ..b
            }),
        }
    }

    /// Checks the obstacle; `index` names it in the error.
    pub fn validate(&self, index: usize) -> Result<(), ControllerError> {
        let err = |field: &'static str, value: String, reason: &'static str| {
            Err(ControllerError::InvalidObstacle {
                index,
                field,
                value,
                reason,
            })
        };
        let finite3 = |v: &[f64; 3]| v.iter().all(|c| c.is_finite());
        match self {
            Obstacle::Sphere(s) => {
                if !finite3(&s.center) {
                    return err("center", format!("{:?}", s.center), "must be finite");
                }
                if !(s.safety_distance.is_finite() && s.safety_distance > 0.0) {
                    return err(
                        "safety_distance",
                        s.safety_distance.to_string(),
                        "must be finite and > 0",
                    );
                }
            }
            Obstacle::Plane(p) => {
                if !finite3(&p.point) {
                    return err("point", format!("{:?}", p.point), "must be finite");
                }
                let n = nalgebra::Vector3::from(p.normal).norm();
                if !(finite3(&p.normal) && n.is_finite() && n > 1e-12) {
                    return err(
                        "normal",
                        format!("{:?}", p.normal),
                        "must be finite and non-zero",
                    );
                }
            }
            Obstacle::Capsule(c) => {
                if !finite3(&c.a) {
                    return err("a", format!("{:?}", c.a), "must be finite");
                }
                if !finite3(&c.b) {
                    return err("b", format!("{:?}", c.b), "must be finite");
                }
                let len = (nalgebra::Vector3::from(c.b) - nalgebra::Vector3::from(c.a)).norm();
                if len.is_nan() || len <= 1e-9 {
                    return err(
                        "b",
                        format!("{:?}", c.b),
                        "equals `a`: a capsule of zero length is a sphere; use a sphere",
                    );
                }
                if !(c.radius.is_finite() && c.radius > 0.0) {
                    return err("radius", c.radius.to_string(), "must be finite and > 0");
                }
            }
            Obstacle::Cuboid(b) => {
                if !finite3(&b.center) {
                    return err("center", format!("{:?}", b.center), "must be finite");
                }
                if !b.half_extents.iter().all(|e| e.is_finite() && *e > 0.0) {
                    return err(
                        "half_extents",
                        format!("{:?}", b.half_extents),
                        "each must be finite and > 0",
                    );
                }
                if !finite3(&b.rotation) {
                    return err("rotation", format!("{:?}", b.rotation), "must be finite");
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::de::{value::StrDeserializer, IntoDeserializer};

    /// The serde name (scenario files) and `as_str` (logs, command line) are the same name.
    #[test]
    fn form_names_are_the_serde_names() {
        for f in DynamicsForm::ALL {
            let de: StrDeserializer<'_, serde::de::value::Error> = f.as_str().into_deserializer();
            assert_eq!(DynamicsForm::deserialize(de), Ok(f));
            assert_eq!(f.as_str().parse::<DynamicsForm>(), Ok(f));
        }
        let e = "exact7".parse::<DynamicsForm>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown dynamics form `exact7`; expected one of: exact, exact6, paper, kinematic"
        );
    }

    #[derive(Deserialize)]
    struct Holder {
        e: PerJoint,
    }

    fn parse(text: &str) -> Result<PerJoint, String> {
        toml::from_str::<Holder>(text)
            .map(|h| h.e)
            .map_err(|e| e.to_string())
    }

    /// A number means every joint, an array one value per joint; other lengths are errors that
    /// say what was given.
    #[test]
    fn per_joint_takes_a_scalar_or_one_value_per_joint() {
        assert_eq!(parse("e = 0.5"), Ok(PerJoint::All(0.5)));
        assert_eq!(parse("e = 1"), Ok(PerJoint::All(1.0)));
        let six = vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6];
        assert_eq!(
            parse("e = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]"),
            Ok(PerJoint::Each(six.clone()))
        );
        assert_eq!(PerJoint::Each(six.clone()).get(2), 0.3);
        assert_eq!(PerJoint::Each(six).get(6), 0.0);
        assert_eq!(PerJoint::All(0.7).values(), [0.7; MAX_JOINTS]);
        let e = parse("e = [1, 2, 3, 4, 5, 6, 7, 8]").unwrap_err();
        assert!(e.contains("got 8 values"), "{e}");
        assert!(parse("e = []").unwrap_err().contains("got 0 values"));
        // The count is checked against the robot's joints when a controller is built.
        let mut s = Settings {
            external_torque_error: parse("e = [0.1, 0.2]").unwrap(),
            ..Settings::default()
        };
        assert!(s.validate().is_ok());
        let e = s.validate_for_dof(6).unwrap_err().to_string();
        assert!(
            e.contains("external_torque_error")
                && e.contains("has 2 values")
                && e.contains("6 joints"),
            "{e}"
        );
        s.external_torque_error = PerJoint::All(0.2);
        s.nullspace.posture = Some(vec![0.0; 6]);
        let e = s.validate_for_dof(7).unwrap_err().to_string();
        assert!(
            e.contains("nullspace.posture") && e.contains("7 joints"),
            "{e}"
        );
        assert!(s.validate_for_dof(6).is_ok());
    }

    #[test]
    fn external_torque_error_is_validated_per_joint() {
        let mut s = Settings::default();
        assert!(s.external_torque_error.is_zero());
        s.external_torque_error = PerJoint::Each(vec![0.5, 0.5, -0.1, 0.5, 0.5, 0.5]);
        let e = s.validate().unwrap_err().to_string();
        assert!(
            e.contains("external_torque_error[2]") && e.contains("-0.1"),
            "{e}"
        );
        s.external_torque_error = PerJoint::All(f64::NAN);
        let e = s.validate().unwrap_err().to_string();
        assert!(
            e.contains("external_torque_error[0]") && e.contains("NaN"),
            "{e}"
        );
        s.external_torque_error = PerJoint::All(0.5);
        assert!(s.validate().is_ok());
    }

    #[test]
    fn obstacles_of_every_shape_are_validated_naming_the_field() {
        let cases = [
            (
                Obstacle::Plane(Plane {
                    point: [0.0; 3],
                    normal: [0.0; 3],
                }),
                "normal",
            ),
            (
                Obstacle::Plane(Plane {
                    point: [f64::NAN, 0.0, 0.0],
                    normal: [0.0, 0.0, 1.0],
                }),
                "point",
            ),
            (
                Obstacle::Capsule(Capsule {
                    a: [0.1; 3],
                    b: [0.1; 3],
                    radius: 0.05,
                }),
                "b",
            ),
            (
                Obstacle::Capsule(Capsule {
                    a: [0.0; 3],
                    b: [0.1; 3],
                    radius: -0.05,
                }),
                "radius",
            ),
            (
                Obstacle::Cuboid(Cuboid {
                    center: [0.0; 3],
                    half_extents: [0.1, 0.0, 0.1],
                    rotation: [0.0; 3],
                }),
                "half_extents",
            ),
            (
                Obstacle::Cuboid(Cuboid {
                    center: [0.0; 3],
                    half_extents: [0.1; 3],
                    rotation: [0.0, f64::INFINITY, 0.0],
                }),
                "rotation",
            ),
        ];
        for (o, field) in cases {
            match o.validate(3) {
                Err(ControllerError::InvalidObstacle {
                    index, field: f, ..
                }) => {
                    assert_eq!((index, f), (3, field), "{o:?}");
                }
                other => panic!("{o:?}: {other:?}"),
            }
        }
        let good = Obstacle::Cuboid(Cuboid {
            center: [0.0; 3],
            half_extents: [0.1; 3],
            rotation: [0.1, 0.2, 0.3],
        });
        assert!(good.validate(0).is_ok());
    }

    #[test]
    fn robust_gamma_is_validated() {
        let mut s = Settings::default();
        assert_eq!(s.robust_gamma, DEFAULT_ROBUST_GAMMA);
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            s.robust_gamma = bad;
            let e = s.validate().unwrap_err().to_string();
            assert!(
                e.contains("robust_gamma") && e.contains(&format!("{bad}")),
                "{e}"
            );
        }
        // 0 is allowed: the margin is charged everywhere.
        s.robust_gamma = 0.0;
        assert!(s.validate().is_ok());
    }
}
