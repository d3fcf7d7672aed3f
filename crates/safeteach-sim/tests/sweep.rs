//! Sweeps: the base egg distributions keep the exact form safe, a drawn scenario replays exactly
//! from its TOML, the draws of shared keys do not depend on the other keys, bad `[sweep]` keys
//! are named in the error.

use safeteach::DynamicsForm;
use safeteach_sim::run::{run, RunOptions};
use safeteach_sim::scenario::{Scenario, ScenarioError, ScenarioFile, EGG_TOML};
use safeteach_sim::sweep::{draw, run_seed, sweep, SweepOptions, SweepSpec};

const ROBUSTNESS_TOML: &str = include_str!("../../../scenarios/egg_robustness.toml");
const MISMATCH_TOML: &str = include_str!("../../../scenarios/egg_mismatch.toml");
const TARE_TOML: &str = include_str!("../../../scenarios/egg_robustness_tare.toml");

fn egg_file() -> ScenarioFile {
    Scenario::egg().expect("egg").file
}

#[test]
fn base_egg_sweep_has_no_violation_in_the_exact_form() {
    let file = egg_file();
    let opt = SweepOptions {
        runs: 24,
        seed: 20_240_601,
        forms: vec![DynamicsForm::Exact],
        duration: Some(3.0),
    };
    let res = sweep(&file, "egg", None, &opt, &|| {}).expect("sweep");
    assert!(res.invalid.is_empty(), "{:?}", res.invalid);
    assert_eq!(res.rows.len(), 24);
    let s = &res.stats()[0];
    assert_eq!(s.violations, 0, "worst margin {} m", s.min_margin);
    assert!(s.min_margin > 0.0, "min margin {} m", s.min_margin);
    // The operator reached the constraint in some runs (the sweep tests the filter at all).
    assert!(res.rows.iter().any(|r| r.active_time > 0.1));
    // Parameters are drawn, and rows are in draw order whatever the thread schedule.
    for (i, r) in res.rows.iter().enumerate() {
        assert_eq!(r.index, i);
        assert_eq!(r.seed, run_seed(opt.seed, i as u64));
        assert_eq!(r.params.len(), res.parameter_names.len());
    }
    let k = res
        .parameter_names
        .iter()
        .position(|n| n == "force_limit")
        .unwrap();
    assert!(res
        .rows
        .iter()
        .all(|r| (20.0..=50.0).contains(&r.params[k])));
    let dir = std::env::temp_dir().join(format!("safeteach-sweep-test-{}", std::process::id()));
    let written =
        safeteach_sim::sweep::write_outputs(&res, &file, &dir, "test", false).expect("write");
    let csv = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
    assert_eq!(csv.lines().count(), 25);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(json["forms"][0]["violations"], 0);
    let upper = json["forms"][0]["violation_rate_upper_95"]
        .as_f64()
        .unwrap();
    assert!((upper - (1.0 - 0.05f64.powf(1.0 / 24.0))).abs() < 1e-12);
    // The worst runs' scenarios are written, and each replays as an ordinary scenario.
    let replay = written
        .iter()
        .find(|p| p.extension().is_some_and(|e| e == "toml"))
        .unwrap();
    Scenario::from_path(replay).expect("replay scenario parses");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn drawn_scenario_written_to_toml_replays_identically() {
    let file: ScenarioFile = toml::from_str(MISMATCH_TOML).unwrap();
    let seed = run_seed(7, 3);
    let mut drawn = draw(&file, seed).expect("draw");
    drawn.duration = 2.0;
    assert_eq!(drawn.seed, seed);
    assert!(drawn.sweep.is_none());
    assert!(
        drawn.sensors.noise_std > 0.0
            || drawn.sensors.delay_steps > 0
            || !drawn.sensors.bias.is_zero()
    );
    let text = toml::to_string(&drawn).expect("serialise");
    let reread: ScenarioFile = toml::from_str(&text).expect("re-read");
    assert_eq!(reread, drawn, "the file survives TOML exactly");
    let a = Scenario::resolve(drawn, "drawn", None).unwrap();
    let b = Scenario::from_str(&text, "drawn.toml", None).unwrap();
    let opt = RunOptions {
        time_steps: false,
        ..Default::default()
    };
    let (ra, rb) = (run(&a, &opt).unwrap(), run(&b, &opt).unwrap());
    assert_eq!(ra.samples.len(), rb.samples.len());
    for (x, y) in ra.samples.iter().zip(&rb.samples) {
        assert_eq!(x.tau, y.tau);
        assert_eq!(x.q, y.q);
        assert_eq!(x.record, y.record);
    }
    // The same seed draws the same scenario.
    assert_eq!(draw(&file, seed).unwrap().operator, a.file.operator);
}

#[test]
fn shared_keys_draw_the_same_values_in_the_base_robustness_and_mismatch_scenarios() {
    let base = egg_file();
    let rob: ScenarioFile = toml::from_str(ROBUSTNESS_TOML).unwrap();
    let mis: ScenarioFile = toml::from_str(MISMATCH_TOML).unwrap();
    let tare: ScenarioFile = toml::from_str(TARE_TOML).unwrap();
    for i in 0..5 {
        let seed = run_seed(1, i);
        let (a, b, c) = (
            draw(&base, seed).unwrap(),
            draw(&rob, seed).unwrap(),
            draw(&mis, seed).unwrap(),
        );
        for d in [&b, &c] {
            assert_eq!(a.obstacles, d.obstacles);
            assert_eq!(a.operator, d.operator);
            assert_eq!(a.trajectory, d.trajectory);
            assert_eq!(a.robot.q0, d.robot.q0);
        }
        assert_eq!(a.sensors, Default::default());
        // The robustness sweep draws only errors inside its declared bound: a bias and clamped
        // noise, on the controller's own model.
        assert_eq!(b.plant, a.plant);
        assert_eq!((b.sensors.lowpass_hz, b.sensors.delay_steps), (0.0, 0));
        let bound = b.controller.external_torque_error.values();
        let noise = b.sensors.noise_bound.expect("the noise is clamped");
        for (j, bias) in b.sensors.bias.values().iter().enumerate() {
            assert!(
                bias.abs() + noise <= bound[j],
                "joint {j}: {bias} + {noise} > {}",
                bound[j]
            );
        }
        // The mismatch sweep draws the same bias and noise, plus what the bound does not cover.
        assert_eq!(b.sensors.bias, c.sensors.bias);
        assert_eq!(b.sensors.noise_std, c.sensors.noise_std);
        assert_ne!(c.plant, a.plant);
        // The tared robustness sweep: the same draws, the controller tares the estimate, and the
        // tared error (at most twice the noise bound) is inside the declared bound.
        let t = draw(&tare, seed).unwrap();
        assert_eq!(
            (&t.obstacles, &t.operator, &t.sensors),
            (&b.obstacles, &b.operator, &b.sensors)
        );
        assert!(t.controller.tare_time > 0.0 && b.controller.tare_time == 0.0);
        let earliest_touch = t.operator.hand.as_ref().map_or(f64::INFINITY, |h| h.grasp);
        assert!(
            t.controller.tare_time < earliest_touch,
            "the hand grasps during the tare"
        );
        for (j, d) in t
            .controller
            .external_torque_error
            .values()
            .iter()
            .enumerate()
            .take(6)
        {
            assert!(2.0 * noise <= *d, "joint {j}: 2 × {noise} > {d}");
        }
    }
}

fn with_sweep(sweep: &str) -> Result<SweepSpec, ScenarioError> {
    let base = EGG_TOML.split("\n[sweep]").next().unwrap();
    let text = format!("{base}\n[sweep]\n{sweep}");
    let file: ScenarioFile = toml::from_str(&text).expect("scenario syntax");
    let spec = safeteach_sim::sweep::spec_of(&file, "bad.toml")?;
    // Also exercise the checks that need the scenario (e.g. a hand).
    spec.apply(&file, "bad.toml", 1)?;
    Ok(spec)
}

fn field_of(e: ScenarioError) -> String {
    match e {
        ScenarioError::Invalid { field, .. } => field,
        other => panic!("expected Invalid, got {other}"),
    }
}

#[test]
fn bad_sweep_keys_are_named() {
    let cases = [
        ("forse_limit = { uniform = [1.0, 2.0] }", "sweep.forse_limit"),
        ("force_limit = 3.0", "sweep.force_limit"),
        ("force_limit = { uniform = [5.0, 1.0] }", "sweep.force_limit"),
        ("force_limit = { normal = [5.0, 1.0] }", "sweep.force_limit"),
        ("safety_distance = { choice = [] }", "sweep.safety_distance"),
        ("safety_distance = { uniform = [0.0, 0.1] }", "sweep.safety_distance"),
        ("delay_steps = { choice = [0.5] }", "sweep.delay_steps"),
        ("obstacle_offset = { uniform = [1.0, 2.0] }", "sweep.obstacle_offset"),
        ("obstacle_offset = { sphere = -1.0 }", "sweep.obstacle_offset"),
        ("impulses = { count = { choice = [1] }, size = { uniform = [1.0, 2.0] }, start = { uniform = [0.0, 1.0] }, cont = 3 }", "sweep.impulses.cont"),
        ("impulses = { count = { choice = [1] }, start = { uniform = [0.0, 1.0] } }", "sweep.impulses"),
        ("impulses = { count = { choice = [-1.0] }, size = { uniform = [1.0, 2.0] }, start = { uniform = [0.0, 1.0] } }", "sweep.impulses.count"),
        ("mass_scale_percent = { uniform = [-100.0, 10.0] }", "sweep.mass_scale_percent"),
    ];
    for (text, field) in cases {
        let e = with_sweep(text).expect_err(text);
        let msg = e.to_string();
        assert_eq!(field_of(e), field, "{text}: {msg}");
        assert!(msg.contains("bad.toml"), "{msg}");
    }
    // A hand key in a scenario without a hand.
    let mut file = egg_file();
    file.operator.hand = None;
    file.sweep = Some(toml::from_str("force_limit = { uniform = [1.0, 2.0] }").unwrap());
    let e = draw(&file, 1).expect_err("no hand");
    assert_eq!(field_of(e), "sweep.force_limit");
    // No table at all.
    file.sweep = None;
    assert_eq!(field_of(draw(&file, 1).unwrap_err()), "sweep");
    // The good tables parse.
    with_sweep("force_limit = { choice = [10.0, 20.0] }\ndelay_steps = { uniform = [0.0, 3.0] }")
        .unwrap();
}

#[test]
fn unknown_keys_are_errors_that_name_the_key_and_list_the_accepted_ones() {
    // A misspelt key (and a misspelt impulses key) is not accepted: it would otherwise be
    // ignored and its distribution never drawn.
    for (text, field) in [
        ("payload_mas = { uniform = [0.0, 1.0] }", "sweep.payload_mas"),
        ("Force_limit = { uniform = [1.0, 2.0] }", "sweep.Force_limit"),
        ("impulses = { count = { choice = [1] }, size = { uniform = [1.0, 2.0] }, start = { uniform = [0.0, 1.0] }, durration = { uniform = [0.1, 0.2] } }", "sweep.impulses.durration"),
    ] {
        let e = with_sweep(text).expect_err(text);
        let msg = e.to_string();
        assert_eq!(field_of(e), field, "{text}: {msg}");
        assert!(msg.contains("bad.toml") && msg.contains("unknown key"), "{msg}");
    }
    let msg = with_sweep("forse_limit = { uniform = [1.0, 2.0] }")
        .unwrap_err()
        .to_string();
    // Every key of the module documentation's table is listed as accepted.
    for key in [
        "obstacle_offset",
        "safety_distance",
        "target_offset",
        "force_limit",
        "hand_stiffness",
        "grasp",
        "hold",
        "impulses",
        "trajectory_end_offset",
        "trajectory_end_rotation",
        "q0_perturbation",
        "noise_std",
        "bias",
        "lowpass_hz",
        "delay_steps",
        "mass_scale_percent",
        "payload_mass",
    ] {
        assert!(msg.contains(key), "{key} missing from: {msg}");
    }
    let msg = with_sweep("impulses = { count = { choice = [1] }, size = { uniform = [1.0, 2.0] }, start = { uniform = [0.0, 1.0] }, cont = 3 }").unwrap_err().to_string();
    for key in ["count", "size", "direction", "start", "duration"] {
        assert!(msg.contains(key), "{key} missing from: {msg}");
    }
}

#[test]
fn a_key_draws_from_its_own_fixed_stream_of_the_run_seed() {
    use rand::{Rng, SeedableRng};
    // The recorded draws (runs.csv, replay files) depend on these stream numbers: force_limit is
    // stream 4, payload_mass stream 17, whatever the other keys of the table.
    let seed = run_seed(20_240_601, 5);
    for (table, stream) in [
        ("force_limit = { uniform = [20.0, 50.0] }", 4u64),
        (
            "force_limit = { uniform = [20.0, 50.0] }\nbias = { uniform = [-1.0, 1.0] }",
            4,
        ),
    ] {
        let spec = with_sweep(table).unwrap();
        let base = EGG_TOML.split("\n[sweep]").next().unwrap();
        let file: ScenarioFile = toml::from_str(base).unwrap();
        let (drawn, values) = spec.apply(&file, "t.toml", seed).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        let expected: f64 = rng.random_range(20.0..=50.0);
        assert_eq!(drawn.operator.hand.unwrap().force_limit, expected);
        assert_eq!(values[0], expected);
    }
    let spec = with_sweep("payload_mass = { uniform = [0.0, 2.0] }").unwrap();
    let (drawn, _) = spec.apply(&egg_file(), "t.toml", seed).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(17);
    let expected: f64 = rng.random_range(0.0..=2.0);
    assert_eq!(drawn.plant.payload.unwrap().mass, expected);
}

/// The cell's sweep moves every obstacle by its own draw, whatever its shape: a capsule's two
/// ends and a plane's point by the same offset, and the drawn file replays as a scenario.
#[test]
fn obstacle_offset_moves_every_shape_by_its_own_draw() {
    let text = include_str!("../../../scenarios/cell.toml");
    let file: ScenarioFile = toml::from_str(text).unwrap();
    let drawn = draw(&file, run_seed(1, 0)).expect("draw");
    let base = file.obstacles.clone();
    let mut offsets = Vec::new();
    for (o, b) in drawn.obstacles.iter().zip(&base) {
        let mut o = o.clone();
        let mut b = b.clone();
        let moved: Vec<[f64; 3]> = o.positions_mut().map(|p| *p).collect();
        let before: Vec<[f64; 3]> = b.positions_mut().map(|p| *p).collect();
        assert_eq!(moved.len(), before.len(), "{}", o.shape);
        let d: Vec<[f64; 3]> = moved
            .iter()
            .zip(&before)
            .map(|(m, p)| std::array::from_fn(|k| m[k] - p[k]))
            .collect();
        // Every position of one obstacle moves by the same offset, within ±2 cm.
        for x in &d {
            for k in 0..3 {
                assert!(
                    (x[k] - d[0][k]).abs() < 1e-12 && x[k].abs() <= 0.02,
                    "{}: {d:?}",
                    o.shape
                );
            }
        }
        offsets.push(d[0]);
    }
    // Each obstacle has its own draw.
    for i in 1..offsets.len() {
        assert_ne!(offsets[i], offsets[0]);
    }
    let text = toml::to_string(&drawn).unwrap();
    Scenario::from_str(&text, "drawn-cell.toml", None).expect("the drawn cell replays");
}

/// A sweep of the seven-joint cell (`scenarios/cell_panda7.toml`, protected spheres and all
/// four shapes): the per-joint keys draw one value per joint (seven columns; the start pose is
/// perturbed on every joint), and every drawn run keeps every body clear in the exact form.
#[test]
fn a_seven_joint_sweep_draws_every_joint_and_stays_safe() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/cell_panda7.toml"
    );
    let sc = Scenario::from_path(std::path::Path::new(path)).expect("cell_panda7");
    let opt = SweepOptions {
        runs: 6,
        seed: 7,
        forms: vec![DynamicsForm::Exact],
        duration: Some(3.0),
    };
    let res = sweep(&sc.file, "cell_panda7", None, &opt, &|| {}).expect("sweep");
    assert!(res.invalid.is_empty(), "{:?}", res.invalid);
    let q0_cols: Vec<_> = res
        .parameter_names
        .iter()
        .filter(|n| n.starts_with("q0_perturbation_"))
        .collect();
    assert_eq!(q0_cols.len(), 7, "{:?}", res.parameter_names);
    let s = &res.stats()[0];
    assert_eq!(s.violations, 0, "worst margin {} m", s.min_margin);
    assert!(res.rows.iter().all(|r| r.active_time > 0.1));
}
