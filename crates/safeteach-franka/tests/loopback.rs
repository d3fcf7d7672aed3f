//! The loop against franka-sim over loopback (FCI v10, the real FCI's motion limits enforced).
//!
//! What this proves: the protocol (connect, state, torque commands, `motion_finished`), that the
//! commands keep the FCI's limits (torque rate, joint velocity, acceleration, jerk: franka-sim
//! aborts on any of them and logs it), the filter in the loop, and the errors. What it does not:
//! timing on a real-time kernel (the server runs on an ordinary one, below real time under load),
//! the real robot's friction and its external-torque estimate (franka-sim reports τ̂_ext = 0).
//!
//! The tests run one at a time (one server each; the machine has two cores). They skip, with a
//! printed message, only when franka-sim cannot be installed.

use safeteach_franka::franka_sim::{prepare, FrankaSim};
use safeteach_franka::law::LawChoice;
use safeteach_franka::summary::StopReason;
use safeteach_franka::writer::read_logged_q;
use safeteach_franka::{exit, run, Motion, TeachError, TeachOptions, TeachScenario};
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Mutex;
use std::time::Duration;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// franka-sim's start pose (its idle hold keeps the arm there).
const SIM_START: [f64; 7] = [0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785];

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("safeteach-loopback-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A server for one test, or `None` (with the reason printed) when franka-sim cannot be had.
fn server(dir: &std::path::Path) -> Option<FrankaSim> {
    let p = match prepare() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("skipping: franka-sim cannot be installed here: {e}");
            return None;
        }
    };
    Some(FrankaSim::start(&p, &dir.join("server.log")).expect("franka-sim starts"))
}

fn options(sim: &FrankaSim, out: &std::path::Path, law: LawChoice) -> TeachOptions {
    let mut o = TeachOptions::new(&sim.address(), out.to_path_buf());
    o.realtime = franka::RealtimeConfig::Ignore;
    o.law = law;
    o
}

const HOLD: &str = r#"
name = "hold"
duration = 2.0
[robot]
model = "fr3_nohand"
"#;

/// Rows of a log.csv and the column count of each.
fn log_rows(out: &std::path::Path) -> (usize, Vec<usize>) {
    let text = std::fs::read_to_string(out.join("log.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').count();
    (header, lines.map(|l| l.split(',').count()).collect())
}

/// Plumbing (joint damping, not the controller): 2 s of torque control, every cycle logged, no
/// reflex, a complete log.
#[test]
fn plumbing_loop_logs_every_cycle() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_dir("plumbing");
    let Some(sim) = server(&out) else { return };
    let sc = TeachScenario::from_str(HOLD, "hold.toml", None).unwrap();
    let mut said = Vec::new();
    let opts = options(&sim, &out, LawChoice::JointDamping(2.0));
    let s = run(&sc, &Motion::Scenario, &opts, &mut |m| {
        said.push(m.to_string())
    })
    .unwrap();
    assert!(s.error.is_none(), "{:?}", s.error);
    assert_eq!(s.summary.robot.stop, StopReason::Duration);
    assert_eq!(sim.reflex_lines(), Vec::<String>::new());
    // At least 2 s of robot time (the callback ends at t ≥ 2 s).
    assert!(
        s.summary.robot.duration_s >= 2.0,
        "{}",
        s.summary.robot.duration_s
    );
    assert!(
        s.summary.robot.logged_share >= 0.99,
        "{:?}",
        s.summary.robot
    );
    assert_eq!(s.summary.robot.dropped, 0);
    let (header, rows) = log_rows(&out);
    assert_eq!(rows.len() as u64, s.summary.robot.logged);
    assert!(rows.iter().all(|&c| c == header));
    // The model check ran against the model franka-sim serves (its hand-less FR3 URDF).
    let mc = s
        .summary
        .robot
        .model_check
        .expect("franka-sim serves a model");
    assert!(mc.agrees, "{mc:?} {said:?}");
    assert!(out.join("summary.json").exists() && out.join("report.html").exists());
}

/// Ctrl-C (the stop flag the handler raises) mid-run ends the motion with `motion_finished`:
/// no error, the robot takes no reflex, and it accepts the next motion.
#[test]
fn ctrl_c_stops_cleanly() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_dir("ctrlc");
    let Some(sim) = server(&out) else { return };
    let sc = TeachScenario::from_str(&HOLD.replace("2.0", "30.0"), "hold.toml", None).unwrap();
    let opts = options(&sim, &out, LawChoice::JointDamping(2.0));
    let stop = opts.stop.clone();
    let raiser = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(2500));
        stop.store(true, Ordering::Relaxed);
    });
    let s = run(&sc, &Motion::Scenario, &opts, &mut |_| {}).unwrap();
    raiser.join().unwrap();
    assert!(s.error.is_none(), "{:?}", s.error);
    assert_eq!(s.summary.robot.stop, StopReason::CtrlC);
    assert!(s.summary.robot.duration_s < 29.0);
    assert_eq!(sim.reflex_lines(), Vec::<String>::new());
    // The robot takes the next motion.
    let again = out_dir("ctrlc-again");
    let mut o2 = options(&sim, &again, LawChoice::JointDamping(2.0));
    o2.duration = Some(0.3);
    let s2 = run(&sc, &Motion::Scenario, &o2, &mut |_| {}).unwrap();
    assert!(s2.error.is_none(), "{:?}", s2.error);
}

/// The server killed mid-run: a clear error (connection lost, exit status 4) and a complete log.
#[test]
fn server_killed_mid_run_gives_a_clear_error_and_a_complete_log() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_dir("killed");
    let Some(sim) = server(&out) else { return };
    let sc = TeachScenario::from_str(&HOLD.replace("2.0", "30.0"), "hold.toml", None).unwrap();
    let opts = options(&sim, &out, LawChoice::JointDamping(2.0));
    let sim = std::sync::Arc::new(Mutex::new(sim));
    let killer = {
        let sim = sim.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(2000));
            sim.lock().unwrap().kill();
        })
    };
    let s = run(&sc, &Motion::Scenario, &opts, &mut |_| {}).unwrap();
    killer.join().unwrap();
    let e = s.error.expect("the motion ends with an error");
    assert!(matches!(e, TeachError::Connection { .. }), "{e:?}");
    assert_eq!(e.exit_status(), exit::CONNECTION);
    assert!(
        e.to_string()
            .contains("the connection failed during torque loop"),
        "{e}"
    );
    assert_eq!(s.summary.robot.stop, StopReason::Error);
    assert_eq!(s.summary.robot.exit_status, exit::CONNECTION);
    let (header, rows) = log_rows(&out);
    // The loop ran (franka-sim may run below real time: fewer than 2000 cycles in 2 s).
    assert!(rows.len() >= 100, "{}", rows.len());
    assert_eq!(rows.len() as u64, s.summary.robot.logged);
    assert!(rows.iter().all(|&c| c == header), "a truncated row");
}

/// A `q0` farther than the tolerance is refused before anything moves; `--move-to-start`
/// moves there with a joint motion, then the loop starts from q0.
#[test]
fn start_check_refuses_then_moves_to_q0() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_dir("q0");
    let Some(sim) = server(&out) else { return };
    let mut q0 = SIM_START;
    q0[0] += 0.3;
    q0[3] += 0.2;
    let text = HOLD.replace(
        "model = \"fr3_nohand\"",
        &format!("model = \"fr3_nohand\"\nq0 = {q0:?}"),
    );
    let sc = TeachScenario::from_str(&text, "q0.toml", None).unwrap();
    let mut opts = options(&sim, &out, LawChoice::JointDamping(2.0));
    opts.duration = Some(0.5);
    let e = run(&sc, &Motion::Scenario, &opts, &mut |_| {}).unwrap_err();
    assert_eq!(e.exit_status(), exit::INPUT);
    let m = e.to_string();
    assert!(
        m.contains("q0.toml") && m.contains("robot.q0") && m.contains("joint1"),
        "{m}"
    );
    assert!(m.contains("--move-to-start"), "{m}");
    opts.move_to_start = true;
    let s = run(&sc, &Motion::Scenario, &opts, &mut |_| {}).unwrap();
    assert!(s.error.is_none(), "{:?}", s.error);
    assert_eq!(sim.reflex_lines(), Vec::<String>::new());
    let first = read_logged_q(&out.join("log.csv")).unwrap()[0];
    for j in 0..7 {
        // The session checks the start again after the motion: within the start tolerance.
        assert!(
            (first[j] - q0[j]).abs() <= opts.q0_tolerance,
            "joint {j}: {} vs {}",
            first[j],
            q0[j]
        );
    }
}

/// A reflex: joint 6 driven by a constant 3 Nm (the plumbing law `ConstantTorque`, the other
/// joints damped) speeds up until franka-sim's safety controller aborts the motion, as the robot
/// does on a 3 Nm torque ramp on joint 6. The session ends with the robot's error (exit status
/// 3) naming the reflex franka-sim logged; log.csv holds every cycle the writer received, up to
/// the abort, under an intact header; summary.json records the error and the exit status.
#[test]
fn a_reflex_gives_exit_status_3_and_complete_outputs() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_dir("reflex");
    let Some(sim) = server(&out) else { return };
    let sc = TeachScenario::from_str(&HOLD.replace("2.0", "10.0"), "hold.toml", None).unwrap();
    let law = LawChoice::ConstantTorque {
        joint: 5,
        torque: 3.0,
        damping: 2.0,
    };
    let opts = options(&sim, &out, law);
    let s = run(&sc, &Motion::Scenario, &opts, &mut |_| {}).unwrap();
    let e = s.error.expect("the motion ends with the robot's error");

    // The documented error: the robot aborted (exit status 3), naming the reflex as franka-sim
    // reports it.
    assert!(matches!(e, TeachError::Robot { .. }), "{e:?}");
    assert_eq!(e.exit_status(), exit::ROBOT_ERROR);
    assert_eq!(exit::ROBOT_ERROR, 3);
    // franka-sim's line `NAME: dq joint J = X rad/s, limit L rad/s -- aborting the motion`.
    let reflexes = sim.reflex_lines();
    let abort = reflexes
        .iter()
        .find(|l| l.contains("aborting the motion"))
        .unwrap_or_else(|| panic!("franka-sim did not abort: {reflexes:?}"));
    let what = abort
        .split(" franka_sim.franka_sim_server: ")
        .nth(1)
        .unwrap();
    let name = what.split(':').next().unwrap();
    assert_eq!(name, "joint_velocity_violation", "{abort}");
    assert!(what.contains("dq joint 6"), "{abort}");
    let limit: f64 = what
        .split("limit ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("no limit in {abort}"));
    let message = e.to_string();
    assert!(
        message.contains("aborted by the robot") && message.contains(name),
        "{message}"
    );
    assert_eq!(s.summary.robot.stop, StopReason::Error);
    // The abort came before the duration, while joint 6 was at speed.
    assert!(s.summary.robot.duration_s < 9.0, "{:?}", s.summary.robot);

    // log.csv: the header the writer writes, every row complete, one row per cycle the writer
    // received (none dropped on the way from the callback), the last one at the abort.
    let text = std::fs::read_to_string(out.join("log.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header, safeteach_franka::writer::log_columns(0));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(
        rows.iter().all(|r| r.len() == header.len()),
        "a truncated row"
    );
    assert_eq!(rows.len(), s.stats.rows);
    assert_eq!(rows.len() as u64, s.summary.robot.logged);
    assert_eq!(s.summary.robot.dropped, 0);
    let col = |name: &str| header.iter().position(|c| *c == name).unwrap();
    let ms: Vec<u64> = rows
        .iter()
        .map(|r| r[col("robot_time_ms")].parse().unwrap())
        .collect();
    assert!(
        ms.windows(2).all(|w| w[0] < w[1]),
        "robot time not increasing"
    );
    assert_eq!(ms.last().copied(), s.stats.last_ms);
    assert_eq!(ms.first().copied(), s.stats.first_ms);
    // The log reaches the abort: its last cycle has joint 6 past the limit franka-sim names
    // (franka-sim aborts 0.1 rad/s beyond it, and the joint gains about 0.02 rad/s a cycle).
    let dq6: f64 = rows.last().unwrap()[col("qd6")].parse().unwrap();
    assert!(
        dq6 > limit,
        "joint 6 at {dq6} rad/s in the last row, limit {limit} rad/s"
    );

    // summary.json: the error, the exit status, the motion's end as the plant failure.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let robot = &json["robot"];
    assert_eq!(robot["error"], serde_json::Value::from(message.clone()));
    assert_eq!(robot["exit_status"], 3);
    assert_eq!(robot["stop"], "error");
    assert_eq!(robot["law"], "constant_torque");
    let last_t: f64 = rows.last().unwrap()[col("t")].parse().unwrap();
    assert_eq!(json["plant_failure_time_s"].as_f64(), Some(last_t));
    assert_eq!(json["safe"]["value"], false);
    assert_eq!(json["steps"], rows.len());
}
