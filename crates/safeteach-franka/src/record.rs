//! What the 1 kHz callback hands to the writer thread: one fixed-size record per control cycle,
//! through a preallocated single-producer single-consumer ring (`rtrb`), so that the callback
//! neither allocates nor waits for I/O.

use safeteach::StepRecord;

/// Capacity of the ring (records): 8 s of cycles. The writer drains it continuously; a record
/// that finds the ring full is dropped and counted (the callback never waits).
pub const RING_CAPACITY: usize = 8192;

/// One control cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CycleRecord {
    /// Time since the start of the torque loop, by the robot's clock (s).
    pub time: f64,
    /// The robot's clock (ms).
    pub robot_time_ms: u64,
    /// Joint positions (rad).
    pub q: [f64; 7],
    /// Joint velocities (rad/s).
    pub dq: [f64; 7],
    /// `τ̂_ext` as the robot estimates it (`tau_ext_hat_filtered`, Nm).
    pub tau_ext: [f64; 7],
    /// The controller's torque with gravity (project's model, Nm).
    pub tau: [f64; 7],
    /// The command without gravity as the controller computed it (Nm).
    pub tau_command: [f64; 7],
    /// What franka-rs sends after its `limit_rate` (Nm).
    pub tau_sent: [f64; 7],
    /// The nominal impedance's torque with gravity, `Jᵀ(k^d − F̂_ext) + G` plus the null-space
    /// posture torque (`Controller::nominal_torque`; Nm; NaN for the plumbing law).
    pub tau_nominal: [f64; 7],
    /// The reference position `ρ_d` of the cycle (m, base frame).
    pub reference_position: [f64; 3],
    /// Whether `limit_rate` changed the command.
    pub rate_limited: bool,
    /// Tool position (m, base frame; project's model at `q`).
    pub tool_position: [f64; 3],
    /// Tool orientation as a unit quaternion, named fields `[x, y, z, w]`.
    pub tool_orientation_xyzw: [f64; 4],
    /// The robot's `control_command_success_rate` (share of the last 100 commands received).
    pub success_rate: f64,
    /// Wall time of the controller's QP (ns).
    pub qp_ns: u32,
    /// Wall time of the callback (ns).
    pub callback_ns: u32,
    /// The controller's record of the step (`None` for the plumbing law, which has none).
    pub step: Option<StepRecord>,
}
