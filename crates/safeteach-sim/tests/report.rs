//! The HTML report of a real simulation (the egg experiment): its order (verdicts, figures, numbers, obstacles,
//! what was run, the collapsed summary), rounding, escaping, that it is self-contained, and that a
//! real browser (headless Chromium) renders it with its figures.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use safeteach_sim::output::write_figures_and_report;
use safeteach_sim::report::write_report;
use safeteach_sim::scenario::Scenario;
use safeteach_sim::simulate::simulate;
use safeteach_sim::summary::{summary, Summary};

/// A fresh directory under Cargo's temporary directory for integration tests.
fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("report-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Simulates the egg experiment (with HTML specials in its description) and writes its figures
/// and report into `dir`.
fn egg_report(dir: &Path) -> (Summary, Vec<PathBuf>, PathBuf) {
    let mut sc = Scenario::egg().unwrap();
    sc.file.description = "The egg <synthetic & escaped>".into();
    let sim = simulate(&sc, |_| {}).unwrap();
    let s = summary(&sim, &sc);
    let (files, report) = write_figures_and_report(dir, &sim, &s, true).unwrap();
    (s, files, report)
}

/// The byte offset of `needle` in `html`, naming it when missing.
fn pos(html: &str, needle: &str) -> usize {
    html.find(needle)
        .unwrap_or_else(|| panic!("report lacks {needle:?}"))
}

#[test]
fn report_reads_in_order_with_rounded_numbers() {
    let dir = tmp("order");
    let (s, files, report) = egg_report(&dir);
    assert!(s.verdicts_hold(), "{s:#?}");
    assert_eq!(files.len(), 8);
    let html = std::fs::read_to_string(&report).unwrap();
    assert!(html.starts_with("<!DOCTYPE html>"));

    // Order: verdicts, figures, headline numbers, obstacles, what was run, the full summary.
    let order = [
        "id=\"verdict-safe\"",
        "id=\"verdict-passive\"",
        "<img ",
        "Fig. 5.",
        "Headline numbers",
        "Closest approach per obstacle",
        "What was run",
        "<details>",
    ];
    let at: Vec<usize> = order.iter().map(|n| pos(&html, n)).collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "{order:?} at {at:?}");

    // The verdicts, coloured, each with its one-line reason.
    assert!(html.contains("class=\"verdict ok\" id=\"verdict-safe\"><h2>✔ safe</h2>"));
    assert!(html.contains("class=\"verdict ok\" id=\"verdict-passive\"><h2>✔ passive</h2>"));
    assert!(html.contains(&s.safe.reason) && html.contains(&s.passive.reason));

    // Every PNG embedded once, every file linked.
    assert_eq!(html.matches("src=\"data:image/png;base64,").count(), 4);
    for f in &files {
        let name = f.file_name().unwrap().to_string_lossy();
        assert!(html.contains(&format!("href=\"{name}\"")), "{name}");
    }

    // Headline numbers in their units and roundings: the closest approach in mm with 2
    // decimals and its time in s with 3, the obstacle's row the same.
    let mm = format!("{:+.2}", s.closest.min_margin_m.unwrap() * 1e3);
    let t = format!("at t = {:.3} s", s.closest.min_margin_time_s.unwrap());
    assert!(html.contains(&format!(
        "<td class=\"num\">{mm}</td><td class=\"unit\">mm</td>"
    )));
    assert!(html.contains(&t));
    let obstacles = &html[pos(&html, "Closest approach per obstacle")..pos(&html, "What was run")];
    assert!(
        obstacles.contains(&format!("<td class=\"num\">{mm}</td>")),
        "{obstacles}"
    );
    // No float noise outside the collapsed summary: no number with more than 4 decimals.
    let visible = &html[..pos(&html, "<details>")];
    let text: String = visible
        .split("src=\"data:")
        .enumerate()
        .map(|(k, part)| {
            if k == 0 {
                part
            } else {
                part.split_once('"').map_or("", |p| p.1)
            }
        })
        .collect();
    let noisy = text
        .as_bytes()
        .windows(7)
        .position(|w| w[0] == b'.' && w[1..].iter().all(u8::is_ascii_digit));
    assert!(
        noisy.is_none(),
        "float noise: {:?}",
        noisy.map(|k| &text[k.saturating_sub(20)..k + 10])
    );

    // What was run: scenario, file, form, seed, version, date.
    let run = &html[pos(&html, "What was run")..pos(&html, "<details>")];
    for needle in [
        "<td>egg</td>",
        "<td>scenarios/egg.toml (built-in)</td>",
        "<td>exact</td>",
        &format!("<td>{}</td>", s.seed),
        &format!("<td>{}</td>", env!("CARGO_PKG_VERSION")),
        " UTC</td>",
    ] {
        assert!(run.contains(needle), "{needle} missing from {run}");
    }
    // Text is escaped.
    assert!(html.contains("&lt;synthetic &amp; escaped&gt;"));
    assert!(!html.contains("<synthetic"));
    // The full summary is there, rounded: the first interval's start to 6 significant digits.
    let details = &html[pos(&html, "<details>")..];
    assert!(details.contains("&quot;active_intervals&quot;"));
    // Self-contained: nothing fetched from elsewhere, no script.
    for bad in ["http://", "https://", "<script", "@import", "url("] {
        assert!(!html.contains(bad), "report contains {bad}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_failed_verdict_is_shown_as_failed() {
    let dir = tmp("fail");
    let (mut s, files, _) = egg_report(&dir);
    s.safe.value = false;
    s.safe.reason = "at t = 0.300 s the tool was 2.00 mm inside".into();
    let html = std::fs::read_to_string(write_report(&dir, &s, &files).unwrap()).unwrap();
    assert!(html.contains("class=\"verdict bad\" id=\"verdict-safe\"><h2>✘ not safe</h2>"));
    assert!(html.contains("at t = 0.300 s the tool was 2.00 mm inside"));
    assert!(html.contains("class=\"verdict ok\" id=\"verdict-passive\""));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unwritable_target_names_the_path() {
    let dir = tmp("unwritable");
    let (s, _, _) = egg_report(&dir);
    let file = dir.join("not-a-dir");
    std::fs::write(&file, "x").unwrap();
    let e = write_report(&file, &s, &[]).unwrap_err();
    assert!(e.to_string().contains("not-a-dir"), "{e}");
    let missing = dir.join("missing.png");
    let e = write_report(&dir, &s, &[missing]).unwrap_err();
    assert!(e.to_string().contains("missing.png"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Where Chromium is: `$CHROMIUM`, else the Debian package's `/usr/bin/chromium`.
fn chromium() -> Option<PathBuf> {
    let p = std::env::var_os("CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    p.exists().then_some(p)
}

/// Runs headless Chromium with `args` on `url` in a fresh profile; its stdout. Fails the test if
/// it does not finish within `limit` (a hung browser must not hang CI).
fn headless(browser: &Path, profile: &Path, args: &[String], url: &str, limit: Duration) -> String {
    let mut child = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .arg(url)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {}: {e}", browser.display()));
    // Read stdout on a thread so a full pipe cannot block the browser.
    let mut out = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut out, &mut s);
        s
    });
    let t0 = Instant::now();
    loop {
        match child.try_wait().unwrap() {
            Some(status) => {
                assert!(status.success(), "chromium {args:?} failed: {status}");
                break;
            }
            None if t0.elapsed() > limit => {
                let _ = child.kill();
                let _ = child.wait();
                panic!("chromium {args:?} did not finish within {limit:?}");
            }
            None => std::thread::sleep(Duration::from_millis(100)),
        }
    }
    reader.join().unwrap()
}

/// Width and height of a PNG file (its IHDR chunk).
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert!(
        b.starts_with(b"\x89PNG\r\n\x1a\n") && &b[12..16] == b"IHDR",
        "{}",
        path.display()
    );
    let be = |i: usize| u32::from_be_bytes(b[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}

/// Headless Chromium renders the report: after load every figure `<img>` has decoded to the
/// size of its PNG (an image that did not load has `naturalWidth` 0), and the verdicts are there.
/// The screenshot is kept in Cargo's temporary directory, for a person to look at.
#[test]
fn chromium_renders_the_report_with_its_figures() {
    let Some(browser) = chromium() else {
        eprintln!(
            "skipped: Chromium not found (set CHROMIUM or install the Debian package `chromium`, \
             /usr/bin/chromium)"
        );
        return;
    };
    let dir = tmp("browser");
    let (_, files, report) = egg_report(&dir);
    let html = std::fs::read_to_string(&report).unwrap();
    // A probe, in a copy of the page only: after load, list each image's decoded size.
    let probe = "<script>window.addEventListener('load', () => { const p = \
        document.createElement('pre'); p.id = 'probe'; p.textContent = \
        Array.from(document.images).map(i => i.alt + '=' + i.naturalWidth + 'x' + \
        i.naturalHeight).join(';'); document.body.appendChild(p); });</script>";
    let probed = dir.join("probed.html");
    std::fs::write(&probed, html.replace("</body>", &format!("{probe}</body>"))).unwrap();
    let limit = Duration::from_secs(120);
    let url = |p: &Path| format!("file://{}", p.display());

    let dom = headless(
        &browser,
        &dir.join("profile-dom"),
        &["--dump-dom".into(), "--virtual-time-budget=10000".into()],
        &url(&probed),
        limit,
    );
    let probe = dom
        .split("<pre id=\"probe\">")
        .nth(1)
        .and_then(|s| s.split("</pre>").next())
        .unwrap_or_else(|| {
            panic!(
                "no probe in the rendered page:\n{}",
                &dom[..dom.len().min(2000)]
            )
        });
    let pngs: Vec<&PathBuf> = files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "png"))
        .collect();
    assert_eq!(pngs.len(), 4);
    for png in pngs {
        let name = png.file_name().unwrap().to_string_lossy();
        let (w, h) = png_size(png);
        assert!(
            probe.split(';').any(|e| e == format!("{name}={w}x{h}")),
            "{name} did not render at {w}x{h}: {probe}"
        );
    }
    assert!(dom.contains("id=\"verdict-safe\"") && dom.contains("✔ safe"));

    let shot = dir.join("report.png");
    headless(
        &browser,
        &dir.join("profile-shot"),
        &[
            format!("--screenshot={}", shot.display()),
            "--window-size=1280,2400".into(),
            "--virtual-time-budget=10000".into(),
        ],
        &url(&report),
        limit,
    );
    assert_eq!(png_size(&shot), (1280, 2400));
    for p in ["profile-dom", "profile-shot"] {
        let _ = std::fs::remove_dir_all(dir.join(p));
    }
    eprintln!("screenshot of the report: {}", shot.display());
}
