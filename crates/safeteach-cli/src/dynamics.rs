//! `safeteach dynamics`: every rigid-body term of a robot at one state, printed as one JSON
//! object (SI units; matrices as row-major arrays of rows).
//!
//! The robot is a built-in Panda or FR3, or any URDF; its number of degrees of freedom is known only at
//! run time (after `--lock`), while [`Model`] has it as a const generic, so [`run`] dispatches on
//! it to [`compute`] for N in 1..=7.

use anyhow::{anyhow, bail, Context, Result};
use nalgebra::SMatrix;
use safeteach_dynamics::{
    fr3, panda, Chain, Data, DynamicsError, InertiaPolicy, JointVec, LoadOptions, Model,
    OperationalSpaceStatus,
};
use serde::Serialize;
use std::borrow::Cow;
use std::io::Write;
use std::path::Path;

/// Largest number of degrees of freedom the command handles.
const MAX_DOF: usize = 7;

/// Arguments of `safeteach dynamics`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Prints one JSON object: robot, dof, joint_names, pose (4×4), jacobian (6×N), \
                  jdot (6×N), jdot_qd (6), mass (N×N), coriolis (N×N), coriolis_qd (N), \
                  gravity (N), qdd (N, with --tau), and for N = 6 mxi, mxi_inv, cxi, gxi, \
                  jacobian_condition (null if singular) and operational_space_status.\n\n\
                  Examples:\n  safeteach dynamics --robot panda6 --q 0,-0.785,0,-2.356,0,1.571\n  \
                  safeteach dynamics --robot models/ur5/ur5.urdf --tool tool0 --q=0,-1.57,1.57,0,0,0 --qd 0.1,0,0,0,0,0"
)]
pub struct Args {
    /// `panda6` (the paper's arm: panda_joint7 locked at −π/2), `panda7`, `fr3` (the FR3 with the
    /// Franka Hand), `fr3_nohand` (the FR3 up to its flange), or a URDF file.
    #[arg(long, value_name = "panda6|panda7|fr3|fr3_nohand|PATH.urdf")]
    robot: String,
    /// Tool-frame link [default for panda6/panda7: panda_hand_tcp, for fr3: hand_tcp, for
    /// fr3_nohand: link8; required for a URDF file].
    #[arg(long, value_name = "FRAME")]
    tool: Option<String>,
    /// Base link [default: the root link of the URDF].
    #[arg(long, value_name = "LINK")]
    base: Option<String>,
    /// Lock a joint at a value (rad), removing it from the degrees of freedom; repeatable.
    #[arg(long = "lock", value_name = "JOINT=VALUE", allow_hyphen_values = true)]
    lock: Vec<String>,
    /// How link inertias are checked [default: base-parameters for panda6/panda7, physical for
    /// fr3, fr3_nohand and a URDF file].
    #[arg(long, value_enum, value_name = "POLICY")]
    inertia: Option<Inertia>,
    /// Joint positions (rad), comma-separated, one per degree of freedom.
    #[arg(long, value_name = "Q1,Q2,...", allow_hyphen_values = true)]
    q: String,
    /// Joint velocities (rad/s) [default: 0].
    #[arg(long, value_name = "QD1,QD2,...", allow_hyphen_values = true)]
    qd: Option<String>,
    /// Joint torques (Nm): adds `qdd`, the forward dynamics M⁻¹ (τ − C q̇ − G).
    #[arg(long, value_name = "TAU1,TAU2,...", allow_hyphen_values = true)]
    tau: Option<String>,
}

/// `--inertia`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Inertia {
    /// Every link inertia must be physical (positive mass, positive-definite inertia).
    Physical,
    /// Identified base-parameter inertias allowed (only masses positive, M checked).
    BaseParameters,
}

impl From<Inertia> for InertiaPolicy {
    fn from(i: Inertia) -> Self {
        match i {
            Inertia::Physical => InertiaPolicy::Physical,
            Inertia::BaseParameters => InertiaPolicy::BaseParameters,
        }
    }
}

/// Parses one number of an option; NaN and infinities are rejected.
fn parse_number(what: &str, text: &str) -> Result<f64> {
    let t = text.trim();
    let v: f64 = t
        .parse()
        .map_err(|_| anyhow!("{what}: `{t}` is not a number"))?;
    if !v.is_finite() {
        bail!("{what}: `{t}` is not a finite number");
    }
    Ok(v)
}

/// Parses a comma-separated list given to `--flag`.
fn parse_list(flag: &str, text: &str) -> Result<Vec<f64>> {
    text.split(',')
        .enumerate()
        .map(|(k, s)| parse_number(&format!("--{flag} value {}", k + 1), s))
        .collect()
}

/// Parses `JOINT=VALUE`.
fn parse_lock(spec: &str) -> Result<(String, f64)> {
    let Some((joint, value)) = spec.split_once('=') else {
        bail!("--lock `{spec}`: expected JOINT=VALUE (e.g. --lock panda_joint7=-1.5708)");
    };
    let joint = joint.trim();
    if joint.is_empty() {
        bail!("--lock `{spec}`: the joint name is empty (expected JOINT=VALUE)");
    }
    let value = parse_number(&format!("--lock {joint}"), value)?;
    Ok((joint.to_string(), value))
}

fn joint_list(chain: &Chain) -> String {
    if chain.joints.is_empty() {
        return "none".into();
    }
    chain
        .joints
        .iter()
        .map(|j| j.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The error of loading `--robot`, with a hint for inertia errors under `--inertia physical`.
fn load_error(args: &Args, e: DynamicsError) -> anyhow::Error {
    let physical = match (args.inertia, builtin(&args.robot)) {
        (Some(i), _) => i == Inertia::Physical,
        (None, Some((_, _, options))) => options.inertia_policy == InertiaPolicy::Physical,
        (None, None) => true,
    };
    let hint = if physical && matches!(e, DynamicsError::BadInertia { .. }) {
        " with --inertia physical (use --inertia base-parameters for identified base-parameter \
         inertias)"
    } else {
        ""
    };
    anyhow::Error::new(e).context(format!("cannot load robot {}{hint}", args.robot))
}

/// A built-in robot's URDF text, its path in the repository and its load options.
fn builtin(robot: &str) -> Option<(Cow<'static, str>, &'static str, LoadOptions)> {
    match robot {
        "panda6" | "panda7" => Some((
            Cow::Borrowed(panda::PANDA_URDF),
            "models/panda/panda.urdf",
            panda::load_options(),
        )),
        "fr3" => Some((
            Cow::Borrowed(fr3::FR3_URDF),
            "models/fr3/fr3.urdf",
            fr3::load_options(),
        )),
        "fr3_nohand" => Some((
            Cow::Owned(fr3::urdf_without_hand()),
            "models/fr3/fr3.urdf (without the hand)",
            LoadOptions {
                tool_frame: fr3::FLANGE_FRAME.into(),
                ..fr3::load_options()
            },
        )),
        _ => None,
    }
}

/// Loads the chain named by `--robot`, `--tool`, `--base`, `--inertia` and applies `--lock`.
fn load_chain(args: &Args, locks: &[(String, f64)]) -> Result<Chain> {
    let mut chain = if let Some((urdf, source, mut options)) = builtin(&args.robot) {
        if let Some(tool) = &args.tool {
            options.tool_frame = tool.clone();
        }
        options.base_link = args.base.clone();
        if let Some(i) = args.inertia {
            options.inertia_policy = i.into();
        }
        let mut chain =
            Chain::from_urdf_str(&urdf, source, &options).map_err(|e| load_error(args, e))?;
        if args.robot == "panda6" {
            if !chain.joints.iter().any(|j| j.name == panda::LOCKED_JOINT) {
                bail!(
                    "panda6 is the Panda with {} locked at −π/2, but that joint is not on the \
                     chain from `{}` to `{}`: use --robot panda7 for this chain",
                    panda::LOCKED_JOINT,
                    chain.base_link,
                    chain.tool_frame
                );
            }
            chain
                .lock(panda::LOCKED_JOINT, panda::LOCKED_VALUE)
                .context("cannot build panda6")?;
        }
        chain
    } else {
        let path = Path::new(&args.robot);
        if !path.is_file() {
            bail!(
                "--robot `{}` is neither a built-in robot (panda6, panda7, fr3, fr3_nohand) nor an existing URDF file",
                args.robot
            );
        }
        let Some(tool) = &args.tool else {
            bail!(
                "--tool FRAME is required when --robot is a URDF file ({}): name the link whose \
                 frame is the tool frame",
                args.robot
            );
        };
        let options = LoadOptions {
            base_link: args.base.clone(),
            inertia_policy: args.inertia.unwrap_or(Inertia::Physical).into(),
            ..LoadOptions::tool(tool)
        };
        Chain::from_urdf_file(path, &options).map_err(|e| load_error(args, e))?
    };
    for (joint, value) in locks {
        if !chain.joints.iter().any(|j| &j.name == joint) {
            if chain.locked.iter().any(|(j, _)| j == joint) {
                bail!("--lock {joint}={value}: joint `{joint}` is already locked");
            }
            bail!(
                "--lock {joint}={value}: `{joint}` is not a joint of the chain from `{}` to `{}` \
                 (its joints: {})",
                chain.base_link,
                chain.tool_frame,
                joint_list(&chain)
            );
        }
        chain
            .lock(joint, *value)
            .with_context(|| format!("--lock {joint}={value}"))?;
    }
    Ok(chain)
}

/// Checks the length of a joint vector given to `--flag`.
fn check_len(flag: &str, values: &[f64], chain: &Chain) -> Result<()> {
    if values.len() != chain.dof() {
        bail!(
            "--{flag} has {} value{}, the robot has {} degree{} of freedom ({})",
            values.len(),
            if values.len() == 1 { "" } else { "s" },
            chain.dof(),
            if chain.dof() == 1 { "" } else { "s" },
            joint_list(chain)
        );
    }
    Ok(())
}

/// Warnings (stderr) for positions, velocities and torques beyond the URDF limits.
fn warn_limits(chain: &Chain, q: &[f64], qd: &[f64], tau: Option<&[f64]>) {
    for (k, j) in chain.joints.iter().enumerate() {
        if q[k] < j.lower || q[k] > j.upper {
            eprintln!(
                "warning: --q value {} ({}) = {} rad is outside the joint limits [{}, {}] rad; \
                 computing anyway",
                k + 1,
                j.name,
                q[k],
                j.lower,
                j.upper
            );
        }
        if qd[k].abs() > j.velocity {
            eprintln!(
                "warning: --qd value {} ({}) = {} rad/s exceeds the velocity limit {} rad/s; \
                 computing anyway",
                k + 1,
                j.name,
                qd[k],
                j.velocity
            );
        }
        if let Some(t) = tau {
            if t[k].abs() > j.effort {
                eprintln!(
                    "warning: --tau value {} ({}) = {} Nm exceeds the effort limit {} Nm; \
                     computing anyway",
                    k + 1,
                    j.name,
                    t[k],
                    j.effort
                );
            }
        }
    }
}

/// A locked joint in the output.
#[derive(Serialize)]
struct Locked {
    joint: String,
    value: f64,
}

/// The JSON object printed.
#[derive(Serialize)]
struct Output {
    robot: String,
    robot_name: String,
    dof: usize,
    joint_names: Vec<String>,
    base_link: String,
    tool_frame: String,
    locked: Vec<Locked>,
    q: Vec<f64>,
    qd: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    tau: Option<Vec<f64>>,
    pose: Vec<Vec<f64>>,
    jacobian: Vec<Vec<f64>>,
    jdot: Vec<Vec<f64>>,
    jdot_qd: Vec<f64>,
    mass: Vec<Vec<f64>>,
    coriolis: Vec<Vec<f64>>,
    coriolis_qd: Vec<f64>,
    gravity: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    qdd: Option<Vec<f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    mxi: Option<Vec<Vec<f64>>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    mxi_inv: Option<Vec<Vec<f64>>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    cxi: Option<Vec<Vec<f64>>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    gxi: Option<Vec<f64>>,
    /// `null` when infinite (singular Jacobian).
    #[serde(skip_serializing_if = "Option::is_none")]
    jacobian_condition: Option<Option<f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    operational_space_status: Option<&'static str>,
}

fn rows<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    (0..R)
        .map(|r| (0..C).map(|c| m[(r, c)]).collect())
        .collect()
}

fn vector<const R: usize>(v: &SMatrix<f64, R, 1>) -> Vec<f64> {
    v.iter().copied().collect()
}

fn status_name(s: OperationalSpaceStatus) -> &'static str {
    match s {
        OperationalSpaceStatus::NotComputed => "not_computed",
        OperationalSpaceStatus::Regular => "regular",
        OperationalSpaceStatus::IllConditioned(_) => "ill_conditioned",
        OperationalSpaceStatus::Singular => "singular",
        OperationalSpaceStatus::MassNotFactored => "mass_not_factored",
    }
}

/// The inputs after parsing and checking.
struct State {
    q: Vec<f64>,
    qd: Vec<f64>,
    tau: Option<Vec<f64>>,
}

/// Builds `Model<N>` from the chain and computes every term (as `compute_all_terms`, then
/// `forward_dynamics` with `--tau`).
fn compute<const N: usize>(robot: &str, chain: &Chain, s: &State) -> Result<Output> {
    let model = Model::<N>::from_chain(chain)
        .with_context(|| format!("cannot build the dynamics model of {robot}"))?;
    let mut data = Data::new(&model);
    let q = JointVec::<N>::from_column_slice(&s.q);
    let qd = JointVec::<N>::from_column_slice(&s.qd);
    let status = safeteach_dynamics::compute_all_terms(&model, &mut data, &q, &qd);
    let mut out = Output {
        robot: robot.to_string(),
        robot_name: model.name().to_string(),
        dof: N,
        joint_names: model.joint_names().to_vec(),
        base_link: model.base_link().to_string(),
        tool_frame: model.tool_frame().to_string(),
        locked: model
            .locked()
            .iter()
            .map(|(joint, value)| Locked {
                joint: joint.clone(),
                value: *value,
            })
            .collect(),
        q: s.q.clone(),
        qd: s.qd.clone(),
        tau: s.tau.clone(),
        pose: rows(&data.tool_pose_matrix()),
        jacobian: rows(&data.jacobian),
        jdot: rows(&data.jdot),
        jdot_qd: vector(&data.jdot_qd),
        mass: rows(&data.mass),
        coriolis: rows(&data.coriolis),
        coriolis_qd: vector(&data.coriolis_qd),
        gravity: vector(&data.gravity),
        qdd: None,
        mxi: None,
        mxi_inv: None,
        cxi: None,
        gxi: None,
        jacobian_condition: None,
        operational_space_status: None,
    };
    if N == 6 {
        out.mxi = Some(rows(&data.mxi));
        out.mxi_inv = Some(rows(&data.mxi_inv));
        out.cxi = Some(rows(&data.cxi));
        out.gxi = Some(vector(&data.gxi));
        let c = data.jacobian_condition;
        out.jacobian_condition = Some(c.is_finite().then_some(c));
        out.operational_space_status = Some(status_name(status));
    }
    if let Some(tau) = &s.tau {
        let tau = JointVec::<N>::from_column_slice(tau);
        let qdd =
            safeteach_dynamics::forward_dynamics(&model, &mut Data::new(&model), &q, &qd, &tau)
                .ok_or_else(|| {
                    anyhow!("forward dynamics failed: an articulated inertia is not positive")
                })?;
        out.qdd = Some(vector(&qdd));
    }
    Ok(out)
}

/// Runs `safeteach dynamics`.
pub fn run(args: &Args) -> Result<()> {
    let q = parse_list("q", &args.q)?;
    let qd = args
        .qd
        .as_deref()
        .map(|t| parse_list("qd", t))
        .transpose()?;
    let tau = args
        .tau
        .as_deref()
        .map(|t| parse_list("tau", t))
        .transpose()?;
    let locks = args
        .lock
        .iter()
        .map(|l| parse_lock(l))
        .collect::<Result<Vec<_>>>()?;

    let chain = load_chain(args, &locks)?;
    let dof = chain.dof();
    if dof == 0 {
        bail!(
            "{}: no degree of freedom is left between `{}` and `{}`",
            args.robot,
            chain.base_link,
            chain.tool_frame
        );
    }
    if dof > MAX_DOF {
        bail!(
            "{}: {dof} degrees of freedom ({}); at most {MAX_DOF} are supported — lock joints with \
             --lock JOINT=VALUE or choose a nearer --tool",
            args.robot,
            joint_list(&chain)
        );
    }
    check_len("q", &q, &chain)?;
    let qd = match qd {
        Some(v) => {
            check_len("qd", &v, &chain)?;
            v
        }
        None => vec![0.0; dof],
    };
    if let Some(t) = &tau {
        check_len("tau", t, &chain)?;
    }
    warn_limits(&chain, &q, &qd, tau.as_deref());

    let state = State { q, qd, tau };
    macro_rules! dispatch {
        ($($n:literal)+) => {
            match dof {
                $($n => compute::<$n>(&args.robot, &chain, &state)?,)+
                _ => unreachable!("dof checked above"),
            }
        };
    }
    let output = dispatch!(1 2 3 4 5 6 7);

    let text = serde_json::to_string_pretty(&output).context("cannot serialize the output")?;
    let mut stdout = std::io::stdout().lock();
    writeln!(stdout, "{text}")
        .and_then(|()| stdout.flush())
        .context("cannot write to standard output")?;
    Ok(())
}
