//! Malformed, truncated and hostile scenario files: `Scenario::from_str` never panics and never
//! overflows the stack; it returns `Ok` or a `ScenarioError` whose message names the file.
//!
//! The random cases use a ChaCha8 generator with fixed seeds (deterministic, reproducible: a
//! failing case is written to `$CARGO_TARGET_TMPDIR/scenario_fuzz_failure.toml`). proptest is
//! not a dependency of this crate; rand and rand_chacha are.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use safeteach_sim::operator::ForceProfile;
use safeteach_sim::scenario::{
    HandSpec, ObstacleSpec, PayloadSpec, Scenario, ScenarioError, ScenarioFile, TargetSpec,
    WaypointSpec, EGG_TOML,
};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::time::{Duration, Instant};

/// The name given to every scenario text: every error must contain it.
const SOURCE: &str = "fuzz/hostile-scenario.toml";

/// What loading one text gave.
#[derive(Debug, PartialEq, Eq)]
enum Outcome {
    Ok,
    Parse,
    Invalid,
}

/// Loads `text`; a panic or an error that does not name the file fails the test with the text
/// saved for reproduction.
fn load(text: &str, what: &str) -> Outcome {
    let result = catch_unwind(AssertUnwindSafe(|| Scenario::from_str(text, SOURCE, None)));
    let fail = |msg: String| -> ! {
        let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join("scenario_fuzz_failure.toml");
        let _ = std::fs::write(&path, text);
        panic!("{what}: {msg} (input saved to {})", path.display());
    };
    match result {
        Err(p) => {
            let m = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            fail(format!("Scenario::from_str panicked: {m}"))
        }
        Ok(Ok(_)) => Outcome::Ok,
        Ok(Err(e)) => {
            let msg = e.to_string();
            if !msg.contains(SOURCE) {
                fail(format!("the error does not name the file: {msg}"));
            }
            match e {
                ScenarioError::Parse { .. } => Outcome::Parse,
                ScenarioError::Invalid { .. } => Outcome::Invalid,
                ScenarioError::Io { .. } => fail(format!("an Io error from a string: {msg}")),
            }
        }
    }
}

#[test]
fn the_built_in_egg_loads() {
    assert_eq!(load(EGG_TOML, "egg.toml"), Outcome::Ok);
}

// ---------------------------------------------------------------------------------------------
// Truncation.
// ---------------------------------------------------------------------------------------------

/// `scenarios/egg.toml` cut at every byte offset.
#[test]
fn egg_truncated_at_every_byte_offset() {
    let bytes = EGG_TOML.as_bytes();
    let mut counts = [0usize; 3];
    for n in 0..=bytes.len() {
        let text = String::from_utf8_lossy(&bytes[..n]);
        let o = load(&text, &format!("egg.toml truncated to {n} bytes"));
        counts[o as usize] += 1;
    }
    println!(
        "{} prefixes: {} Ok, {} parse errors, {} invalid",
        bytes.len() + 1,
        counts[0],
        counts[1],
        counts[2]
    );
    assert!(counts[1] > 0 && counts[0] > 0);
}

// ---------------------------------------------------------------------------------------------
// Wrong types in every field.
// ---------------------------------------------------------------------------------------------

#[derive(Clone, Debug)]
enum Seg {
    Key(String),
    Index(usize),
}

/// Every path to a value in `v` (tables and arrays too, not only leaves).
fn paths(v: &toml::Value, prefix: &mut Vec<Seg>, out: &mut Vec<Vec<Seg>>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                prefix.push(Seg::Key(k.clone()));
                out.push(prefix.clone());
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        toml::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                prefix.push(Seg::Index(i));
                out.push(prefix.clone());
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

/// Sets `path` in `root` to `value`, creating missing tables (and array elements as tables);
/// false if the path cannot be made (an index into a non-array, say).
fn set_path(root: &mut toml::Value, path: &[Seg], value: toml::Value) -> bool {
    let Some((last, parents)) = path.split_last() else {
        return false;
    };
    let mut cur = root;
    for seg in parents {
        cur = match (seg, cur) {
            (Seg::Key(k), toml::Value::Table(t)) => t
                .entry(k.clone())
                .or_insert_with(|| toml::Value::Table(toml::Table::new())),
            (Seg::Index(i), toml::Value::Array(a)) => {
                while a.len() <= *i {
                    a.push(toml::Value::Table(toml::Table::new()));
                }
                &mut a[*i]
            }
            _ => return false,
        };
    }
    match (last, cur) {
        (Seg::Key(k), toml::Value::Table(t)) => {
            t.insert(k.clone(), value);
            true
        }
        (Seg::Index(i), toml::Value::Array(a)) => {
            while a.len() <= *i {
                a.push(toml::Value::Integer(0));
            }
            a[*i] = value;
            true
        }
        _ => false,
    }
}

fn path_name(p: &[Seg]) -> String {
    p.iter()
        .map(|s| match s {
            Seg::Key(k) => format!(".{k}"),
            Seg::Index(i) => format!("[{i}]"),
        })
        .collect()
}

/// A scenario with every optional part present, so that its serialisation names every field
/// of the schema.
fn full_schema() -> toml::Value {
    let mut f = ScenarioFile::default();
    f.robot.tool = Some("panda_hand_tcp".into());
    f.robot
        .lock
        .insert("panda_joint7".into(), -std::f64::consts::FRAC_PI_2);
    f.controller.k_c = Some(1.0);
    f.obstacles.push(ObstacleSpec {
        shape: "sphere".into(),
        center: Some([0.5, 0.2, 0.5]),
        center_from_start: Some([0.0, 0.2, 0.0]),
        radius: Some(0.05),
        ..Default::default()
    });
    f.trajectory.waypoints.push(WaypointSpec {
        time: 1.0,
        offset: [0.0, 0.1, 0.0],
        rotation: [0.0, 0.0, 0.1],
    });
    f.operator.hand = Some(HandSpec {
        target: TargetSpec {
            obstacle: Some(0),
            from_start: Some([0.0, 0.1, 0.0]),
            ..TargetSpec::default()
        },
        ..HandSpec::default()
    });
    for p in [
        ForceProfile::Ramp {
            start: 0.1,
            duration: 0.2,
            force: [1.0, 0.0, 0.0],
        },
        ForceProfile::Step {
            start: 0.1,
            duration: 0.2,
            force: [1.0, 0.0, 0.0],
        },
        ForceProfile::Impulse {
            start: 0.1,
            duration: 0.2,
            force: [1.0, 0.0, 0.0],
        },
    ] {
        f.operator.forces.push(p);
    }
    f.plant.payload = Some(PayloadSpec {
        mass: 0.5,
        com: [0.0, 0.0, 0.05],
    });
    let mut sweep = toml::Table::new();
    sweep.insert("seed_count".into(), toml::Value::Integer(3));
    f.sweep = Some(sweep);
    toml::Value::try_from(&f).expect("the schema serialises")
}

/// Every field of the schema (those of egg.toml and every optional one) given a value of every
/// other TOML type: `Ok` (a coercion, e.g. an integer for a float) or an error naming the file.
#[test]
fn wrong_types_in_every_field() {
    let egg: toml::Value = toml::from_str(EGG_TOML).expect("egg.toml parses");
    let mut all = Vec::new();
    paths(&egg, &mut Vec::new(), &mut all);
    let n_egg = all.len();
    paths(&full_schema(), &mut Vec::new(), &mut all);
    let datetime: toml::Value = toml::from_str::<toml::Table>("d = 1979-05-27T07:32:00Z")
        .unwrap()
        .remove("d")
        .unwrap();
    let wrong = [
        toml::Value::String("x".into()),
        toml::Value::String(String::new()),
        toml::Value::Integer(-1),
        toml::Value::Integer(i64::MAX),
        toml::Value::Float(1.5),
        toml::Value::Float(f64::NAN),
        toml::Value::Float(f64::INFINITY),
        toml::Value::Float(-1e308),
        toml::Value::Boolean(true),
        toml::Value::Array(vec![]),
        toml::Value::Array(vec![toml::Value::Integer(1); 7]),
        toml::Value::Table(toml::Table::new()),
        datetime,
    ];
    let mut counts = [0usize; 3];
    let mut skipped = 0;
    for p in &all {
        for w in &wrong {
            let mut doc = egg.clone();
            if !set_path(&mut doc, p, w.clone()) {
                skipped += 1;
                continue;
            }
            let Ok(text) = toml::to_string(&doc) else {
                skipped += 1; // e.g. a table after a value in an array TOML cannot write
                continue;
            };
            let o = load(&text, &format!("{} = {w:?}", path_name(p)));
            counts[o as usize] += 1;
        }
    }
    println!(
        "{} paths ({n_egg} in egg.toml) × {} values: {} Ok, {} parse errors, {} invalid, {skipped} \
         not writable",
        all.len(),
        wrong.len(),
        counts[0],
        counts[1],
        counts[2]
    );
    assert!(counts[1] > 500 && counts[2] > 50);
}

// ---------------------------------------------------------------------------------------------
// Huge arrays and deep nesting.
// ---------------------------------------------------------------------------------------------

/// egg.toml without its `[trajectory]` section.
fn egg_without(section: &str, next: &str) -> String {
    let start = EGG_TOML.find(section).expect("section");
    let end = EGG_TOML[start..].find(next).expect("next section") + start;
    format!("{}{}", &EGG_TOML[..start], &EGG_TOML[end..])
}

fn many_waypoints(n: usize) -> String {
    let mut s = egg_without("[trajectory]", "[operator.hand]");
    s.push_str("\n[trajectory]\nwaypoints = [\n");
    for k in 0..n {
        s.push_str(&format!("{{ time = {:e} }},\n", k as f64 * 1e-6));
    }
    s + "]\n"
}

fn many_forces(n: usize) -> String {
    let mut s = EGG_TOML.replace("[sweep]", "[zzsweep]"); // keep [sweep] last
    let sweep_at = s.find("[zzsweep]").unwrap_or(s.len());
    let (head, tail) = s.split_at(sweep_at);
    let mut mid = String::new();
    for k in 0..n {
        mid.push_str(&format!(
            "[[operator.forces]]\nkind = \"step\"\nstart = {}\nduration = 0.001\nforce = [0.0, 0.0, 1.0]\n",
            k as f64 * 1e-3
        ));
    }
    s = format!("{head}{mid}{}", tail.replace("[zzsweep]", "[sweep]"));
    s
}

fn timed(text: &str, what: &str) -> (Outcome, Duration) {
    let t = Instant::now();
    let o = load(text, what);
    (o, t.elapsed())
}

/// 10⁵ entries in every array of the schema (10⁶ would need 1.7–3.5 GB of memory to parse on
/// this shared machine; the timings scale linearly: 10⁶ waypoints take 8 s and 1.7 GB): each
/// is refused quickly with an error naming the field, or — waypoints, force profiles and the
/// free-form `[sweep]` table — accepted, which the open finding in docs/robustness.md reports.
#[test]
fn huge_arrays_error_quickly_or_are_bounded() {
    let n = 100_000;
    let big_list = |v: &str| vec![v; n].join(", ");
    let mut obstacles = EGG_TOML.replace("[sweep]", "[zzsweep]");
    let cut = obstacles.find("[zzsweep]").unwrap_or(obstacles.len());
    obstacles.truncate(cut);
    for _ in 0..n {
        obstacles.push_str(
            "[[obstacles]]\nshape = \"sphere\"\ncenter = [1.0, 1.0, 1.0]\nsafety_distance = 0.05\n",
        );
    }
    let locks: String = (0..n)
        .map(|k| format!("j{k} = 0.0\n"))
        .collect::<Vec<_>>()
        .concat();
    let cases: Vec<(&str, String, Option<Outcome>)> =
        vec![
        ("10⁵ obstacles", obstacles, Some(Outcome::Invalid)),
        (
            "10⁵ values in robot.q0",
            EGG_TOML.replace(
                "q0 = [0.0, -0.7853981633974483, 0.0, -2.356194490192345, 0.0, 1.5707963267948966]",
                &format!("q0 = [{}]", big_list("0.1")),
            ),
            Some(Outcome::Invalid),
        ),
        (
            "10⁵ locked joints",
            format!("[robot.lock]\n{locks}"),
            Some(Outcome::Invalid),
        ),
        (
            "10⁵ values in plant.joint_friction",
            format!("[plant]\njoint_friction = [{}]\n", big_list("0.1")),
            Some(Outcome::Invalid),
        ),
        (
            "10⁵ values in plant.mass_scale",
            format!("[plant]\nmass_scale = [{}]\n", big_list("1.0")),
            Some(Outcome::Invalid),
        ),
        (
            "10⁵ values in controller.stiffness",
            format!("[controller]\nstiffness = [{}]\n", big_list("250.0")),
            None, // accepted today, the extra values ignored: open finding (toml)
        ),
        (
            "10⁵ waypoints",
            many_waypoints(n),
            None, // accepted today: open finding
        ),
        ("10⁵ force profiles", many_forces(n), None), // accepted today: open finding
        (
            "10⁵ values in a sweep distribution",
            format!("name = 'x'\n[sweep]\nd = {{ choice = [{}] }}\n", big_list("1")),
            None,
        ),
        (
            "a 10⁷-character name",
            format!("name = \"{}\"\n", "n".repeat(10_000_000)),
            Some(Outcome::Ok),
        ),
        (
            "a 10⁶-character key",
            format!("{} = 1\n", "k".repeat(1_000_000)),
            Some(Outcome::Parse),
        ),
    ];
    for (what, text, expect) in cases {
        let (o, dt) = timed(&text, what);
        println!(
            "{what} ({:.1} MB): {o:?} in {dt:.2?}",
            text.len() as f64 / 1e6
        );
        assert!(dt < Duration::from_secs(10), "{what}: {dt:?}");
        if let Some(e) = expect {
            assert_eq!(o, e, "{what}");
        }
    }
}

/// BUG/finding (open, see docs/robustness.md): the loader sets no bound on the number of
/// waypoints or force profiles: 10⁵ (one every 60 µs over the 6 s run) are accepted, 10⁶ take
/// 8 s and 1.7 GB to load, and `Trajectory::at` then scans them linearly every control period.
/// What we want: an error naming the field beyond a documented bound.
#[test]
fn absurd_numbers_of_waypoints_and_force_profiles_are_refused() {
    assert_eq!(
        load(&many_waypoints(100_000), "10⁵ waypoints"),
        Outcome::Invalid
    );
    assert_eq!(
        load(&many_forces(100_000), "10⁵ force profiles"),
        Outcome::Invalid
    );
}

/// BUG/finding (open, see docs/robustness.md): toml 1.2.3 fills a fixed-size array (`[f64; N]`)
/// from the first N values and ignores the rest, without an error (even a trailing value of
/// the wrong type): `stiffness = [250, 250, 250, 10, 10, 10, 1e9]` loads as the first six. This
/// holds for every fixed-size field: controller.stiffness/damping, obstacles' centres, waypoint
/// offsets and rotations, the hand's target vectors, force profiles, the payload's com. What we
/// want: an error naming the field.
#[test]
fn extra_values_in_fixed_size_arrays_are_errors() {
    let cases = [
        EGG_TOML.replace(
            "stiffness = [250.0, 250.0, 250.0, 10.0, 10.0, 10.0]",
            "stiffness = [250.0, 250.0, 250.0, 10.0, 10.0, 10.0, 1e9]",
        ),
        EGG_TOML.replace(
            "center_from_start = [-0.1, 0.2, 0.05]",
            "center_from_start = [-0.1, 0.2, 0.05, \"metres\"]",
        ),
    ];
    for text in &cases {
        assert_ne!(
            text, EGG_TOML,
            "egg.toml changed: update the replaced lines"
        );
        assert_ne!(load(text, "an extra value"), Outcome::Ok);
    }
}

/// 10⁵-deep nesting of arrays, inline tables, dotted keys, table headers and arrays of tables
/// (the `[sweep]` table takes any TOML, so nesting is not refused by the schema first), closed
/// and unclosed, and in typed fields too. toml 1.x's parser has a recursion limit (80): every
/// case is a parse error, quickly and without a stack overflow — on a 256 KiB stack, far less
/// than a test thread's 2 MiB. Depths around the limit load or fail cleanly.
#[test]
fn deep_nesting_does_not_overflow_the_stack() {
    let job = || {
        let mut long_messages = Vec::new();
        for n in [1usize, 10, 50, 79, 80, 81, 82, 1000, 100_000] {
            let cases = [
                (
                    "nested arrays",
                    format!("sweep = {}1{}\n", "[".repeat(n), "]".repeat(n)),
                ),
                (
                    "nested inline tables",
                    format!("sweep = {}1{}\n", "{ a = ".repeat(n), " }".repeat(n)),
                ),
                ("dotted keys", format!("sweep.{}b = 1\n", "a.".repeat(n))),
                ("table header", format!("[sweep.{}b]\n", "a.".repeat(n))),
                (
                    "array-of-tables header",
                    format!("[[sweep.{}b]]\n", "a.".repeat(n)),
                ),
                ("unclosed arrays", format!("sweep = {}\n", "[".repeat(n))),
                (
                    "unclosed inline tables",
                    format!("sweep = {}\n", "{ a = ".repeat(n)),
                ),
                (
                    "nested arrays in robot.q0",
                    format!("[robot]\nq0 = {}0.0{}\n", "[".repeat(n), "]".repeat(n)),
                ),
                (
                    "nested arrays in obstacles",
                    format!("obstacles = {}{{}}{}\n", "[".repeat(n), "]".repeat(n)),
                ),
            ];
            for (what, text) in cases {
                let what = format!("{what}, depth {n}");
                let t = Instant::now();
                let o = load(&text, &what);
                assert!(t.elapsed() < Duration::from_secs(5), "{what}");
                if n >= 1000 {
                    assert_eq!(o, Outcome::Parse, "{what}");
                    let len = Scenario::from_str(&text, SOURCE, None)
                        .unwrap_err()
                        .to_string()
                        .len();
                    long_messages.push((what, len));
                }
            }
        }
        long_messages
    };
    let long = std::thread::Builder::new()
        .stack_size(256 * 1024)
        .spawn(job)
        .unwrap()
        .join()
        .expect("the nesting thread failed");
    // The parse error quotes the whole offending line (see docs/robustness.md).
    let worst = long.iter().max_by_key(|x| x.1).unwrap();
    println!("longest error message: {} bytes ({})", worst.1, worst.0);
}

// ---------------------------------------------------------------------------------------------
// Random bytes and random mutations.
// ---------------------------------------------------------------------------------------------

/// Tokens that the mutations insert: TOML syntax, hostile numbers, keys of the schema.
const TOKENS: &[&str] = &[
    "=",
    "[",
    "]",
    "[[",
    "]]",
    "{",
    "}",
    ",",
    ".",
    "\"",
    "'",
    "'''",
    "\"\"\"",
    "\\",
    "\\u0000",
    "\n",
    "\r\n",
    "#",
    " ",
    "\t",
    "-",
    "+",
    "_",
    "0",
    "-0.0",
    "1e309",
    "-1e309",
    "nan",
    "-nan",
    "inf",
    "-inf",
    "0x7fffffffffffffff",
    "9223372036854775808",
    "-9223372036854775809",
    "18446744073709551615",
    "1e-320",
    "1979-05-27T07:32:00Z",
    "07:32:00",
    "true",
    "false",
    "[]",
    "{}",
    "[[obstacles]]",
    "[trajectory]",
    "[operator.hand]",
    "[controller.tank]",
    "[plant.payload]",
    "[sweep]",
    "[[operator.forces]]",
    "kind = \"ramp\"",
    "shape",
    "center",
    "safety_distance",
    "waypoints",
    "time",
    "q0",
    "dt",
    "z",
    "duration",
    "substeps",
    "delay_steps",
    "obstacle",
    "from_start",
    "allow_unsafe_start = true",
    "robot.model = \"panda7\"",
    "model = \"/dev/zero\"",
    "tool = \"nowhere\"",
    "é",
    "\u{feff}",
    "\u{0}",
];

fn mutate(rng: &mut ChaCha8Rng, text: &mut Vec<u8>) {
    let len = text.len();
    let at = |rng: &mut ChaCha8Rng, len: usize| {
        if len == 0 {
            0
        } else {
            rng.random_range(0..=len)
        }
    };
    match rng.random_range(0..9) {
        0 if len > 0 => {
            let i = rng.random_range(0..len);
            text[i] = rng.random();
        }
        1 => {
            let i = at(rng, len);
            text.insert(i, rng.random());
        }
        2 | 3 => {
            let i = at(rng, len);
            let tok = TOKENS[rng.random_range(0..TOKENS.len())];
            text.splice(i..i, tok.bytes());
        }
        4 if len > 0 => {
            let i = rng.random_range(0..len);
            let n = rng.random_range(1..=64.min(len - i));
            text.drain(i..i + n);
        }
        5 if len > 0 => {
            let i = rng.random_range(0..len);
            let n = rng.random_range(1..=200.min(len - i));
            let chunk: Vec<u8> = text[i..i + n].to_vec();
            let j = at(rng, len);
            text.splice(j..j, chunk);
        }
        6 => {
            // Replace a number with a hostile one.
            let s = String::from_utf8_lossy(text).into_owned();
            let digits: Vec<usize> = s
                .char_indices()
                .filter(|(_, c)| c.is_ascii_digit())
                .map(|(i, _)| i)
                .collect();
            if let Some(&i) = digits.get(rng.random_range(0..digits.len().max(1))) {
                let end = s[i..]
                    .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == '-'))
                    .map_or(s.len(), |e| i + e);
                let repl = [
                    "1e308",
                    "-1e308",
                    "0",
                    "-0",
                    "1e-308",
                    "nan",
                    "inf",
                    "99999999999",
                ][rng.random_range(0..8)];
                let mut out = s[..i].to_string();
                out.push_str(repl);
                out.push_str(&s[end..]);
                *text = out.into_bytes();
            }
        }
        7 => {
            // Swap two lines.
            let s = String::from_utf8_lossy(text).into_owned();
            let mut lines: Vec<&str> = s.split('\n').collect();
            if lines.len() > 1 {
                let a = rng.random_range(0..lines.len());
                let b = rng.random_range(0..lines.len());
                lines.swap(a, b);
            }
            *text = lines.join("\n").into_bytes();
        }
        _ => {
            // Duplicate a line (duplicate keys, repeated tables).
            let s = String::from_utf8_lossy(text).into_owned();
            let lines: Vec<&str> = s.split('\n').collect();
            let a = rng.random_range(0..lines.len());
            let mut out = lines.clone();
            out.insert(a, lines[a]);
            *text = out.join("\n").into_bytes();
        }
    }
}

/// 4000 random mutations of egg.toml (1 to 8 edits each: byte flips, insertions of TOML tokens
/// and hostile numbers, deletions, duplicated chunks and lines, swapped lines).
#[test]
fn random_mutations_of_egg() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5ce4_a210);
    let mut counts = [0usize; 3];
    for case in 0..4000 {
        let mut text = EGG_TOML.as_bytes().to_vec();
        for _ in 0..rng.random_range(1..=8) {
            mutate(&mut rng, &mut text);
        }
        let text = String::from_utf8_lossy(&text);
        let o = load(&text, &format!("mutation case {case}"));
        counts[o as usize] += 1;
    }
    println!(
        "4000 mutations: {} Ok, {} parse errors, {} invalid",
        counts[0], counts[1], counts[2]
    );
    assert!(
        counts[0] > 50 && counts[1] > 50 && counts[2] > 5,
        "{counts:?}"
    );
}

/// 2000 random inputs: raw bytes (lossy UTF-8), printable ASCII, and token soup.
#[test]
fn random_bytes_and_token_soup() {
    let mut rng = ChaCha8Rng::seed_from_u64(0xb17e_5008);
    for case in 0..2000 {
        let len = rng.random_range(0..4096);
        let text = match case % 3 {
            0 => {
                let bytes: Vec<u8> = (0..len).map(|_| rng.random()).collect();
                String::from_utf8_lossy(&bytes).into_owned()
            }
            1 => (0..len)
                .map(|_| rng.random_range(0x20u8..0x7f) as char)
                .collect(),
            _ => (0..len / 8)
                .map(|_| TOKENS[rng.random_range(0..TOKENS.len())])
                .collect(),
        };
        load(&text, &format!("random case {case}"));
    }
}

/// The file-level errors name the file: missing, a directory, not UTF-8.
#[test]
fn unreadable_files_are_io_errors_naming_the_file() {
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let missing = tmp.join("no/such/scenario.toml");
    let bad_utf8 = tmp.join("latin1.toml");
    std::fs::write(&bad_utf8, b"name = \"\xe9\xe9\"\n").unwrap();
    for p in [missing.as_path(), tmp, bad_utf8.as_path()] {
        let e = Scenario::from_path(p).unwrap_err();
        assert!(matches!(e, ScenarioError::Io { .. }), "{e}");
        assert!(e.to_string().contains(&p.display().to_string()), "{e}");
    }
}
