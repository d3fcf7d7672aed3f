//! `safeteach teach` and `safeteach replay` end to end against franka-sim on loopback (FCI v10,
//! the real FCI's motion limits enforced, `FRANKA_REALTIME=ignore`): a real SIGINT mid-run, the
//! server killed mid-run, the taught path recorded and replayed, and the filter in the loop (a
//! reference straight through a sphere). The server log is checked for reflexes every time.
//!
//! One test at a time (one server each; two cores). They skip with a printed message only when
//! franka-sim cannot be installed (`.ci/run` installs it).

use safeteach_dynamics::{forward_kinematics, Data, JointVec};
use safeteach_franka::franka_sim::{prepare, FrankaSim};
use safeteach_franka::replay::{ReplayReference, TaughtPath};
use safeteach_franka::writer::read_logged_q;
use safeteach_franka::TeachScenario;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

mod common;
use common::{root, text};

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn tmp(name: &str) -> PathBuf {
    common::tmp("teach_cli", name)
}

fn server(dir: &Path) -> Option<FrankaSim> {
    match prepare() {
        Ok(p) => Some(FrankaSim::start(&p, &dir.join("server.log")).expect("franka-sim starts")),
        Err(e) => {
            eprintln!("skipping: franka-sim cannot be installed here: {e}");
            None
        }
    }
}

fn teach_cmd(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_safeteach"));
    c.args(args)
        .current_dir(root())
        .env("FRANKA_REALTIME", "ignore")
        .stdin(Stdio::null());
    c
}

fn output(c: &mut Command) -> Output {
    c.output().expect("cannot run safeteach")
}

/// Spawns `safeteach` and waits until its stderr says the torque loop started; the rest of
/// stderr is collected by a thread.
fn spawn_until_loop(c: &mut Command) -> (Child, std::thread::JoinHandle<String>) {
    let mut child = c
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut seen = String::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let mut line = String::new();
        if err.read_line(&mut line).unwrap() == 0 || Instant::now() > deadline {
            panic!("safeteach ended before its torque loop: {seen}");
        }
        seen.push_str(&line);
        if line.contains("torque control for") {
            break;
        }
    }
    let rest = std::thread::spawn(move || {
        let mut rest = String::new();
        for l in err.lines().map_while(Result::ok) {
            rest.push_str(&l);
            rest.push('\n');
        }
        seen + &rest
    });
    (child, rest)
}

fn summary(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

const HOLD: &str = r#"
name = "hold"
duration = 30.0
[robot]
model = "fr3_nohand"
"#;

/// A real SIGINT mid-run ends the motion cleanly (exit 0, `ctrl_c`, no reflex); the taught
/// path and the scenario beside it are written and read back by `replay`. Plumbing: the
/// joint-damping law (the hidden switch of the plumbing tests), not the controller.
#[test]
fn sigint_stops_cleanly_and_the_recording_replays() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("sigint");
    let Some(sim) = server(&dir) else { return };
    let sc = dir.join("hold.toml");
    std::fs::write(&sc, HOLD).unwrap();
    let rec = dir.join("taught.csv");
    let out = dir.join("out");
    let addr = sim.address();
    let (child, stderr) = spawn_until_loop(&mut teach_cmd(&[
        "teach",
        sc.to_str().unwrap(),
        "--robot",
        &addr,
        "--out",
        out.to_str().unwrap(),
        "--record",
        rec.to_str().unwrap(),
        "--plumbing-joint-damping",
        "2",
    ]));
    std::thread::sleep(Duration::from_millis(1500));
    let pid = child.id().to_string();
    assert!(Command::new("kill")
        .args(["-INT", &pid])
        .status()
        .unwrap()
        .success());
    let o = child.wait_with_output().unwrap();
    let err = stderr.join().unwrap();
    assert_eq!(o.status.code(), Some(0), "{err}\n{}", text(&o.stdout));
    let s = summary(&out);
    assert_eq!(s["robot"]["stop"], "ctrl_c");
    assert_eq!(s["robot"]["exit_status"], 0);
    assert_eq!(sim.reflex_lines(), Vec::<String>::new());
    let taught = std::fs::read_to_string(&rec).unwrap();
    assert_eq!(
        taught.lines().next().unwrap(),
        "t,q1,q2,q3,q4,q5,q6,q7,x,y,z,qx,qy,qz,qw"
    );
    assert_eq!(
        taught.lines().count() as u64 - 1,
        s["robot"]["logged"].as_u64().unwrap()
    );
    assert!(dir.join("taught.csv.scenario.toml").exists());
    // Replay reads the path and the scenario beside it.
    let o = output(&mut teach_cmd(&[
        "replay",
        rec.to_str().unwrap(),
        "--robot",
        &addr,
        "--out",
        dir.join("replay").to_str().unwrap(),
        "--plumbing-joint-damping",
        "2",
        "--speed",
        "4",
    ]));
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert_eq!(sim.reflex_lines(), Vec::<String>::new());
}

/// The server killed mid-run: exit status 4, a message naming the lost connection, and a
/// complete log (every row whole, the summary written).
#[test]
fn server_killed_exits_4_with_a_complete_log() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("killed");
    let Some(mut sim) = server(&dir) else { return };
    let sc = dir.join("hold.toml");
    std::fs::write(&sc, HOLD).unwrap();
    let out = dir.join("out");
    let (child, stderr) = spawn_until_loop(&mut teach_cmd(&[
        "teach",
        sc.to_str().unwrap(),
        "--robot",
        &sim.address(),
        "--out",
        out.to_str().unwrap(),
        "--plumbing-joint-damping",
        "2",
    ]));
    std::thread::sleep(Duration::from_millis(1500));
    sim.kill();
    let o = child.wait_with_output().unwrap();
    let err = stderr.join().unwrap();
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(
        err.contains("error: robot 127.0.0.1:")
            && err.contains("connection failed during torque loop"),
        "{err}"
    );
    let s = summary(&out);
    assert_eq!(s["robot"]["exit_status"], 4);
    let log = std::fs::read_to_string(out.join("log.csv")).unwrap();
    let width = log.lines().next().unwrap().split(',').count();
    assert!(log.lines().skip(1).all(|l| l.split(',').count() == width));
    assert_eq!(
        log.lines().count() as u64 - 1,
        s["robot"]["logged"].as_u64().unwrap()
    );
}

/// No robot there: exit status 4 before anything else; a bad scenario: exit status 2.
#[test]
fn unreachable_robot_and_bad_scenario() {
    let o = output(&mut teach_cmd(&[
        "teach",
        "scenarios/fr3_sphere.toml",
        "--robot",
        "127.0.0.1:9",
        "--out",
        tmp("unreachable").to_str().unwrap(),
    ]));
    assert_eq!(o.status.code(), Some(4), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("robot 127.0.0.1:9: the connection failed during connect"));
    let o = output(&mut teach_cmd(&[
        "teach",
        "scenarios/egg.toml",
        "--robot",
        "127.0.0.1:9",
    ]));
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("scenarios/egg.toml: `robot.model`"),
        "{}",
        text(&o.stderr)
    );
}

/// Tool distances to `center`, recomputed from the logged `q` with the scenario's model.
fn distances(qs: &[[f64; 7]], sc: &TeachScenario, center: &nalgebra::Vector3<f64>) -> Vec<f64> {
    let mut data = Data::new(&sc.model);
    qs.iter()
        .map(|q| {
            forward_kinematics(&sc.model, &mut data, &JointVec::<7>::from(*q));
            (data.o_t_ee.translation.vector - center).norm()
        })
        .collect()
}

/// The acceptance test: a reference straight through a sphere. Exit 0, ≥ 99 % of the cycles
/// logged, the tool stops at D_s (≥ D_s − 1 mm recomputed from the logged q), the constraint
/// active, no reflex in the server log.
#[test]
fn reference_through_a_sphere_stops_at_d_s_without_a_reflex() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("sphere");
    let Some(sim) = server(&dir) else { return };
    let out = dir.join("out");
    let o = output(&mut teach_cmd(&[
        "teach",
        "scenarios/fr3_sphere.toml",
        "--robot",
        &sim.address(),
        "--out",
        out.to_str().unwrap(),
        "--move-to-start",
    ]));
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}{}",
        text(&o.stderr),
        text(&o.stdout)
    );
    assert_eq!(sim.reflex_lines(), Vec::<String>::new());
    let s = summary(&out);
    assert!(s["robot"]["logged_share"].as_f64().unwrap() >= 0.99, "{s}");
    assert!(s["active_steps"].as_u64().unwrap() > 0, "{s}");
    let sc = TeachScenario::from_path(&root().join("scenarios/fr3_sphere.toml")).unwrap();
    // The sphere is placed from the tool's start position: the first logged q.
    let qs = read_logged_q(&out.join("log.csv")).unwrap();
    let (p0, _) = sc.tool_pose(&JointVec::<7>::from(qs[0]));
    let center = p0 + nalgebra::Vector3::new(0.0, 0.15, 0.0);
    let d = distances(&qs, &sc, &center);
    let min = d.iter().copied().fold(f64::INFINITY, f64::min);
    // The verdict's limit: 1 mm inside D_s = 0.05 m.
    assert!(min >= 0.05 - 1e-3, "closest {min} m");
    outputs_as_simulate(&out, &sc, &qs);
}

/// The outputs of a teach run with one sphere are `simulate`'s: `summary.json` parses as the
/// simulator's `Summary` (the robot's facts beside it under `robot`) with the safety verdict
/// recomputed from the logged `q`; `report.html` embeds Figs. 2–5 and has the robot's section;
/// `log.csv` starts with `simulate`'s columns for seven joints and one obstacle (without the
/// twin's and the operator's), in their order, and continues with the robot's.
fn outputs_as_simulate(out: &Path, sc: &TeachScenario, qs: &[[f64; 7]]) {
    use safeteach_sim::summary::Summary;
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let run: Summary = serde_json::from_str(&text).expect("summary.json is simulate's Summary");
    let teach: safeteach_franka::summary::TeachSummary =
        serde_json::from_str(&text).expect("summary.json is a TeachSummary");
    assert_eq!(teach.run, run);
    assert_eq!(run.scenario.name, "fr3_sphere");
    assert_eq!(run.steps as u64, teach.robot.logged);
    assert_eq!(run.steps, qs.len());
    assert!(
        run.active_steps > 0 && !run.active_intervals.is_empty(),
        "{text}"
    );
    assert!(run.safe.value, "{}", run.safe.reason);
    assert!(run.passive.value, "{}", run.passive.reason);
    assert!(run.statuses_seen.contains_key("constrained"), "{text}");
    assert!(run.k_c.is_some() && run.min_h.is_some() && run.min_tank_energy.is_some());
    // The closest approach is the one recomputed from the logged q with the scenario's model,
    // to the sphere where the session anchored it.
    assert_eq!(run.obstacles.len(), 1);
    let o = &run.obstacles[0];
    assert_eq!(o.safety_distance_m, 0.05);
    let center = nalgebra::Vector3::from(o.center_m);
    let want = distances(qs, sc, &center)
        .into_iter()
        .fold(f64::INFINITY, f64::min)
        - 0.05;
    let got = run.closest.min_margin_m.unwrap();
    assert!(
        (got - want).abs() < 1e-12,
        "summary {got} m, recomputed {want} m"
    );
    assert_eq!(o.closest.min_margin_m, run.closest.min_margin_m);

    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    for stem in [
        "fig2_path",
        "fig3_barrier",
        "fig4_force_stiffness",
        "fig5_torques",
    ] {
        assert!(out.join(format!("{stem}.png")).exists(), "{stem}.png");
        assert!(out.join(format!("{stem}.svg")).exists(), "{stem}.svg");
        assert!(
            html.contains(&format!("{stem}.png")),
            "report without {stem}"
        );
    }
    assert!(html.matches("data:image/png;base64,").count() >= 4);
    assert!(html.contains("id=\"verdict-safe\"") && html.contains("id=\"robot\""));
    // Figs. 2, 4 and 5 say what they show on the robot (the reference path for ρ_un).
    assert_eq!(html.matches("class=\"robot-note\"").count(), 3);
    assert!(
        html.contains("is the reference path"),
        "Fig. 2's ρ_un is not explained"
    );

    let log = std::fs::read_to_string(out.join("log.csv")).unwrap();
    let head: Vec<&str> = log.lines().next().unwrap().split(',').collect();
    let sim: Vec<String> = safeteach_sim::log::log_columns(7, 1)
        .into_iter()
        .filter(|c| {
            !(c.starts_with("tau_un")
                || c.starts_with("rho_un_")
                || (c.starts_with("fext") && !c.starts_with("fext_hat")))
        })
        .collect();
    // t, 4 × 7 joint columns, rho and v, 9 of the obstacle, 30 of the controls, 10 powers and
    // energies, fext_hat, 5 of the status.
    assert_eq!(sim.len(), 1 + 28 + 6 + 9 + 30 + 10 + 6 + 5, "{sim:?}");
    assert_eq!(
        head[..sim.len()],
        sim.iter().map(String::as_str).collect::<Vec<_>>()[..]
    );
    for c in [
        "tau_sent1",
        "tau_ext7",
        "rate_limited",
        "success_rate",
        "robot_time_ms",
    ] {
        assert!(head[sim.len()..].contains(&c), "no robot column {c}");
    }
}

/// A straight line taught with the controller (no obstacle), recorded, and replayed.
const LINE: &str = r#"
name = "line"
duration = 3.0
[robot]
model = "fr3_nohand"
q0 = [0.0, -0.7853981633974483, 0.0, -2.356194490192345, 0.0, 1.5707963267948966, 0.7853981633974483]
[[trajectory.waypoints]]
time = 2.0
offset = [0.0, 0.12, 0.0]
"#;

/// Teaches `LINE` with `--record` into `dir` and returns the taught path's file.
fn teach_line(sim: &FrankaSim, dir: &Path) -> PathBuf {
    let sc = dir.join("line.toml");
    std::fs::write(&sc, LINE).unwrap();
    let rec = dir.join("taught.csv");
    let o = output(&mut teach_cmd(&[
        "teach",
        sc.to_str().unwrap(),
        "--robot",
        &sim.address(),
        "--out",
        dir.join("teach").to_str().unwrap(),
        "--record",
        rec.to_str().unwrap(),
        "--move-to-start",
    ]));
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    rec
}

/// Where no obstacle intervenes, the replayed tool path follows the taught one: after the
/// approach, every replayed tool position is within the tolerance of the taught path (its
/// distance to the nearest taught tool position: the path's deviation, not its timing; the
/// time-aligned distance is printed too).
#[test]
fn replay_follows_the_taught_path() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("replay");
    let Some(sim) = server(&dir) else { return };
    let rec = teach_line(&sim, &dir);
    let out = dir.join("replay");
    let o = output(&mut teach_cmd(&[
        "replay",
        rec.to_str().unwrap(),
        "--robot",
        &sim.address(),
        "--out",
        out.to_str().unwrap(),
        "--move-to-start",
    ]));
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert_eq!(sim.reflex_lines(), Vec::<String>::new());
    let path = TaughtPath::from_path(&rec).unwrap();
    let sc = TeachScenario::from_path(&dir.join("taught.csv.scenario.toml")).unwrap();
    let qs = read_logged_q(&out.join("log.csv")).unwrap();
    let (p0, r0) = sc.tool_pose(&JointVec::<7>::from(qs[0]));
    let replay = ReplayReference::new(&path, p0, r0, 1.0);
    let taught = ReplayReference::new(
        &path,
        path.samples[0].position,
        path.samples[0].orientation,
        1.0,
    );
    let mut data = Data::new(&sc.model);
    let (mut worst, mut worst_in_time): (f64, f64) = (0.0, 0.0);
    for (k, q) in qs.iter().enumerate() {
        let t = k as f64 * 1e-3;
        if t < replay.approach_time() {
            continue;
        }
        forward_kinematics(&sc.model, &mut data, &JointVec::<7>::from(*q));
        let x = data.o_t_ee.translation.vector;
        // The taught samples are 1 ms apart, at most 0.1 mm at this speed: the nearest sample
        // is within 0.05 mm of the nearest point of the path.
        let off_path = path
            .samples
            .iter()
            .map(|p| (x - p.position).norm())
            .fold(f64::INFINITY, f64::min);
        worst = worst.max(off_path);
        let s = t - replay.approach_time();
        let at = taught.at(taught.approach_time() + s).position;
        worst_in_time = worst_in_time.max((x - at).norm());
    }
    eprintln!(
        "replay deviation from the taught path: max {:.2} mm off the path, {:.2} mm at the same time",
        worst * 1e3,
        worst_in_time * 1e3
    );
    // The replayed tool tracks the taught path as the taught tool tracked its reference, with
    // the impedance's tracking error (millimetres for 12 cm in 2 s at K = 250 N/m) and the
    // approach's residual: 10 mm bounds it. The time-aligned distance also carries the
    // server's timing (franka-sim may run slower than real time on a loaded machine, which
    // shifts the replay along the path) and is not a deviation of the path.
    assert!(
        worst <= 0.010,
        "the replay deviates from the path by {worst} m"
    );
}

/// An obstacle added after teaching, on the taught path: the filter keeps the tool out during
/// the replay (≥ D_s − 1 mm, recomputed from the logged q), the constraint active, no reflex.
#[test]
fn replay_with_an_obstacle_added_after_teaching_keeps_the_tool_out() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("replay-obstacle");
    let Some(sim) = server(&dir) else { return };
    let rec = teach_line(&sim, &dir);
    let path = TaughtPath::from_path(&rec).unwrap();
    // A sphere centred on the taught path's midpoint, radius 3 cm.
    let mid = path.samples[path.samples.len() / 2].position;
    let sc_text = format!(
        "{LINE}\n[[obstacles]]\nshape = \"sphere\"\ncenter = [{}, {}, {}]\nradius = 0.03\n",
        mid.x, mid.y, mid.z
    );
    let sc_path = dir.join("line_obstacle.toml");
    std::fs::write(&sc_path, sc_text).unwrap();
    let out = dir.join("replay");
    let o = output(&mut teach_cmd(&[
        "replay",
        rec.to_str().unwrap(),
        "--scenario",
        sc_path.to_str().unwrap(),
        "--robot",
        &sim.address(),
        "--out",
        out.to_str().unwrap(),
        "--move-to-start",
    ]));
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert_eq!(sim.reflex_lines(), Vec::<String>::new());
    let s = summary(&out);
    assert!(s["active_steps"].as_u64().unwrap() > 0, "{s}");
    let sc = TeachScenario::from_path(&sc_path).unwrap();
    let qs = read_logged_q(&out.join("log.csv")).unwrap();
    let min = distances(&qs, &sc, &mid)
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    assert!(min >= 0.03 - 1e-3, "closest {min} m");
}

/// `simulate --record` writes the guided run's path: one row per step, the logged `q`, and
/// the tool position the log has (the same forward kinematics).
#[test]
fn simulate_records_the_guided_path() {
    let dir = tmp("simulate-record");
    let rec = dir.join("egg.csv");
    let o = output(&mut teach_cmd(&[
        "simulate",
        "--no-figures",
        "--out",
        dir.to_str().unwrap(),
        "--record",
        rec.to_str().unwrap(),
    ]));
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let path = TaughtPath::from_path(&rec).unwrap();
    assert_eq!(path.dof, 6);
    let log = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    let mut lines = log.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|c| *c == n).unwrap();
    let (t, x, y, z) = (col("t"), col("rho_x"), col("rho_y"), col("rho_z"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    assert_eq!(rows.len(), path.samples.len());
    for (r, s) in rows.iter().zip(&path.samples) {
        assert_eq!(r[t] - rows[0][t], s.time);
        // The same forward kinematics of the same q: equal to round-off.
        let d = (s.position - nalgebra::Vector3::new(r[x], r[y], r[z])).norm();
        assert!(d < 1e-12, "at t = {}: {d}", r[t]);
    }
}
