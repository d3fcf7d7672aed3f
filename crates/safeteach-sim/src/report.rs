//! The self-contained HTML report of a simulated run, for a person to read: the three verdicts,
//! Figs. 2–5, the headline numbers with their units, the closest approach to each obstacle, what
//! was run, and the whole summary (collapsed).
//!
//! The page needs nothing but itself: CSS is inline, PNG figures are embedded as base64 `data:` URIs
//! (an SVG is embedded only when no PNG of the same figure is given), no script, no external font,
//! no network. The vector versions are linked by relative file name, for when the report sits beside
//! them.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use serde_json::Value;

use crate::figures::FigureError;
use crate::summary::{Percentiles, Summary};

/// Writes `report.html` into `dir` (created if missing) and returns its path; the date of the run
/// shown is now.
///
/// `figures` are the files from [`crate::figures::write_figures`] (any order). For each figure (files
/// grouped by name without extension) the PNG is embedded; if there is none, the SVG is; every file is
/// also linked by its file name.
pub fn write_report(
    dir: &Path,
    summary: &Summary,
    figures: &[PathBuf],
) -> Result<PathBuf, FigureError> {
    let html = render_html(summary, figures, &utc_now())?;
    std::fs::create_dir_all(dir).map_err(|source| FigureError::CreateDir {
        path: dir.to_path_buf(),
        source,
    })?;
    let path = dir.join("report.html");
    std::fs::write(&path, html).map_err(|source| FigureError::Write {
        path: path.clone(),
        source,
    })?;
    Ok(path)
}

const CSS: &str = r#"
:root { --ok: #1e7e34; --ok-bg: #e8f5ec; --bad: #b3261e; --bad-bg: #fdecea; }
* { box-sizing: border-box; }
body { margin: 0; padding: 24px 32px 48px; font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto,
       "Helvetica Neue", Arial, sans-serif; color: #1d1d1f; background: #fafafa; }
main { max-width: 1180px; margin: 0 auto; }
h1 { font-size: 26px; margin: 0 0 4px; }
h2 { font-size: 20px; margin: 36px 0 12px; border-bottom: 1px solid #ddd; padding-bottom: 4px; }
.sub { color: #555; margin: 0 0 20px; }
.verdicts { display: flex; gap: 16px; flex-wrap: wrap; }
.verdict { flex: 1 1 420px; border: 2px solid; border-left-width: 10px; border-radius: 8px;
           padding: 12px 18px; }
.verdict h2 { border: 0; margin: 0 0 6px; padding: 0; font-size: 24px; letter-spacing: 0.02em; }
.verdict p { margin: 0; }
.verdict.ok { border-color: var(--ok); background: var(--ok-bg); }
.verdict.ok h2 { color: var(--ok); }
.verdict.bad { border-color: var(--bad); background: var(--bad-bg); }
.verdict.bad h2 { color: var(--bad); }
table { border-collapse: collapse; background: #fff; }
th, td { border: 1px solid #ddd; padding: 5px 12px; text-align: left; vertical-align: top; }
th { background: #f0f0f0; font-weight: 600; }
td.num { font-variant-numeric: tabular-nums; text-align: right; white-space: nowrap; }
td.unit, td.note { color: #555; }
code { font-family: ui-monospace, Menlo, Consolas, monospace; word-break: break-all; }
figure { margin: 0 0 28px; background: #fff; border: 1px solid #ddd; border-radius: 6px; padding: 12px; }
figure img { display: block; width: 100%; height: auto; }
figcaption { margin-top: 8px; color: #333; }
figcaption .files { color: #666; font-size: 13px; }
details { margin-top: 36px; }
details summary { cursor: pointer; font-size: 18px; font-weight: 600; }
details pre { background: #fff; border: 1px solid #ddd; padding: 12px; overflow-x: auto; font-size: 13px; }
"#;

/// The report's HTML; `generated` is the date of the run shown under "what was run".
pub fn render_html(
    summary: &Summary,
    figures: &[PathBuf],
    generated: &str,
) -> Result<String, FigureError> {
    let s = summary;
    let mut h = String::with_capacity(1 << 20);
    h.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    h.push_str("<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n");
    let _ = writeln!(
        h,
        "<title>{} — safeteach simulation report</title>",
        esc(&s.scenario.name)
    );
    h.push_str("<style>");
    h.push_str(CSS);
    h.push_str("</style>\n</head>\n<body>\n<main>\n");
    let _ = writeln!(
        h,
        "<h1>Simulation report: {}</h1>\n<p class=\"sub\">{}{} · form <b>{}</b> · seed {} · \
         {:.3} s simulated. A control barrier function (a QP every {}&nbsp;ms) keeps the tool out \
         of each D<sub>s</sub> sphere while the operator guides the arm; the correction is a \
         variation of the Cartesian stiffness K′.</p>",
        esc(&s.scenario.name),
        if s.scenario.description.is_empty() {
            String::new()
        } else {
            format!("{}. ", esc(&s.scenario.description))
        },
        esc(&s.scenario.source),
        esc(s.form.as_str()),
        s.seed,
        s.duration_s,
        s.dt_s * 1e3
    );

    h.push_str("<div class=\"verdicts\">\n");
    for (name, v) in s.verdicts() {
        // "limits" reads as a property: "within limits", "not within limits".
        let label = if name == "limits" {
            "within limits"
        } else {
            name
        };
        let (class, word) = if v.value {
            ("ok", format!("✔ {label}"))
        } else {
            ("bad", format!("✘ not {label}"))
        };
        let _ = writeln!(
            h,
            "<section class=\"verdict {class}\" id=\"verdict-{name}\"><h2>{word}</h2><p>{}</p></section>",
            esc(&v.reason)
        );
    }
    h.push_str("</div>\n");

    h.push_str("<h2>Figures</h2>\n");
    if figures.is_empty() {
        h.push_str("<p>No figures were written.</p>\n");
    }
    for (stem, files) in group_figures(figures) {
        figure_html(&mut h, &stem, &files)?;
    }

    h.push_str("<h2>Headline numbers</h2>\n");
    headline_table(&mut h, s);
    if !s.obstacles.is_empty() {
        h.push_str("<h2>Closest approach per obstacle</h2>\n");
        obstacle_table(&mut h, s);
    }
    h.push_str("<h2>What was run</h2>\n");
    run_table(&mut h, s, generated);

    h.push_str("<details><summary>Full summary (summary.json, rounded to 6 significant digits)</summary><pre>");
    let json = s
        .to_json()
        .map(|v| rounded(&v))
        .and_then(|v| serde_json::to_string_pretty(&v))
        .unwrap_or_else(|e| format!("(the summary could not be serialised: {e})"));
    h.push_str(&esc(&json));
    h.push_str("</pre></details>\n</main>\n</body>\n</html>\n");
    Ok(h)
}

/// `x · scale` with `decimals` decimals, `—` when absent.
fn fixed(x: Option<f64>, scale: f64, decimals: usize) -> String {
    x.map_or_else(|| "—".into(), |x| format!("{:.decimals$}", x * scale))
}

/// `x · scale` with a sign and `decimals` decimals, `—` when absent.
fn signed(x: Option<f64>, scale: f64, decimals: usize) -> String {
    x.map_or_else(|| "—".into(), |x| format!("{:+.decimals$}", x * scale))
}

/// `at t = … s`, or nothing.
fn at(t: Option<f64>) -> String {
    t.map_or_else(String::new, |t| format!("at t = {t:.3} s"))
}

/// A duration's p50 / p99 / max in µs.
fn micros(p: &Percentiles) -> String {
    match (p.p50, p.p99, p.max) {
        (Some(a), Some(b), Some(c)) => format!(
            "{:.2} / {:.2} / {:.2}",
            a as f64 / 1e3,
            b as f64 / 1e3,
            c as f64 / 1e3
        ),
        _ => "not measured".into(),
    }
}

/// One row: quantity (HTML), value, unit (HTML), note.
fn row(h: &mut String, quantity: &str, value: &str, unit: &str, note: &str) {
    let _ = writeln!(
        h,
        "<tr><td>{quantity}</td><td class=\"num\">{}</td><td class=\"unit\">{unit}</td><td class=\"note\">{}</td></tr>",
        esc(value),
        esc(note)
    );
}

fn headline_table(h: &mut String, s: &Summary) {
    h.push_str("<table class=\"headline\">\n<thead><tr><th>quantity</th><th>value</th><th>unit</th><th>when / note</th></tr></thead>\n<tbody>\n");
    row(
        h,
        "closest approach ‖ρ − ρ<sub>o</sub>‖ − D<sub>s</sub>",
        &signed(s.closest.min_margin_m, 1e3, 2),
        "mm",
        &at(s.closest.min_margin_time_s),
    );
    row(
        h,
        "closest approach of the unguided twin",
        &signed(s.unguided.closest.min_margin_m, 1e3, 2),
        "mm",
        &at(s.unguided.closest.min_margin_time_s),
    );
    row(
        h,
        "smallest barrier value h (31)",
        &fixed(s.min_h, 1.0, 4),
        "m/s",
        &at(s.min_h_time_s),
    );
    let n = s.active_intervals.len();
    let shown: Vec<String> = s
        .active_intervals
        .iter()
        .take(4)
        .map(|iv| format!("{:.3}–{:.3} s", iv.start(), iv.end()))
        .collect();
    row(
        h,
        "time the safety constraint was active",
        &format!("{:.3}", s.active_time_s),
        "s",
        &if n == 0 {
            "never".into()
        } else {
            format!(
                "{} interval{}: {}{}; {} steps",
                n,
                if n == 1 { "" } else { "s" },
                shown.join(", "),
                if n > 4 { ", …" } else { "" },
                s.active_steps
            )
        },
    );
    let k = &s.stiffness;
    row(
        h,
        "virtual stiffness K′ (translational diagonal)",
        &format!("{} … {}", fixed(k.k_min, 1.0, 1), fixed(k.k_max, 1.0, 1)),
        "N/m",
        &format!("nominal K = {}", {
            let k: Vec<String> = k.k_nominal.iter().map(|x| format!("{x:.1}")).collect();
            if k.windows(2).all(|w| w[0] == w[1]) {
                k[0].clone()
            } else {
                k.join(" / ")
            }
        }),
    );
    row(
        h,
        "largest virtual damping D′",
        &fixed(k.d_max, 1.0, 1),
        "N·s/m",
        "",
    );
    row(
        h,
        "smallest tank energy",
        &fixed(s.min_tank_energy, 1.0, 4),
        "J",
        &format!("lower bound δ = {} J", s.delta),
    );
    row(
        h,
        "largest |τ<sub>j</sub>|",
        &fixed(s.max_abs_tau, 1.0, 2),
        "Nm",
        "",
    );
    row(
        h,
        "largest |τ̇<sub>j</sub>|",
        &fixed(s.max_abs_tau_rate, 1.0, 1),
        "Nm/s",
        &format!(
            "{} steps beyond the effort limits",
            s.effort_limit_exceeded_steps
        ),
    );
    let statuses: Vec<String> = s
        .statuses_seen
        .iter()
        .map(|(k, n)| format!("{k} {n}"))
        .collect();
    row(h, "steps by status", &statuses.join(", "), "", "");
    row(
        h,
        "flags seen",
        &if s.flags_seen.is_empty() {
            "none".into()
        } else {
            s.flags_seen.join(", ")
        },
        "",
        "",
    );
    row(
        h,
        "QP time p50 / p99 / max",
        &micros(&s.qp_time_ns),
        "µs",
        "",
    );
    row(
        h,
        "controller step time p50 / p99 / max",
        &micros(&s.step_time_ns),
        "µs",
        "",
    );
    row(h, "k<sub>C</sub> (54)", &fixed(s.k_c, 1.0, 1), "", "");
    row(
        h,
        "plant integration failure",
        &s.plant_failure_time_s
            .map_or_else(|| "none".into(), |t| format!("{t:.3}")),
        if s.plant_failure_time_s.is_some() {
            "s"
        } else {
            ""
        },
        "",
    );
    h.push_str("</tbody>\n</table>\n");
}

fn obstacle_table(h: &mut String, s: &Summary) {
    let bodies = s.obstacles.iter().any(|o| !o.per_body.is_empty());
    let by = if bodies { "<th>by</th>" } else { "" };
    let _ = writeln!(
        h,
        "<table class=\"obstacles\">\n<thead><tr><th>obstacle</th><th>centre ρ<sub>o</sub> (m)</th><th>D<sub>s</sub> or radius (mm)</th><th>closest approach (mm)</th><th>at t (s)</th>{by}</tr></thead>\n<tbody>"
    );
    for (i, o) in s.obstacles.iter().enumerate() {
        let c = o.center_m;
        let who = match (&o.closest.min_margin_body, bodies) {
            (Some(b), true) => format!("<td>{}</td>", esc(b)),
            (None, true) => "<td></td>".into(),
            _ => String::new(),
        };
        let _ = writeln!(
            h,
            "<tr><td>{i} ({})</td><td class=\"num\">({:.3}, {:.3}, {:.3})</td><td class=\"num\">{:.1}</td><td class=\"num\">{}</td><td class=\"num\">{}</td>{who}</tr>",
            o.shape.as_str(),
            c[0],
            c[1],
            c[2],
            o.safety_distance_m * 1e3,
            signed(o.closest.min_margin_m, 1e3, 2),
            fixed(o.closest.min_margin_time_s, 1.0, 3)
        );
    }
    h.push_str("</tbody>\n</table>\n");
    if !bodies {
        return;
    }
    // Each body's closest approach to each obstacle (mm): rows the bodies, columns the obstacles.
    let names: Vec<&str> = s.obstacles[0]
        .per_body
        .iter()
        .map(|b| b.body.as_str())
        .collect();
    h.push_str("<table class=\"bodies\">\n<thead><tr><th>closest approach (mm)</th>");
    for (i, o) in s.obstacles.iter().enumerate() {
        let _ = write!(h, "<th>obstacle {i} ({})</th>", o.shape.as_str());
    }
    h.push_str("</tr></thead>\n<tbody>\n");
    for (b, name) in names.iter().enumerate() {
        let _ = write!(h, "<tr><td>{}</td>", esc(name));
        for o in &s.obstacles {
            let m = o.per_body.get(b).and_then(|x| x.closest.min_margin_m);
            let _ = write!(h, "<td class=\"num\">{}</td>", signed(m, 1e3, 2));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</tbody>\n</table>\n");
}

fn run_table(h: &mut String, s: &Summary, generated: &str) {
    h.push_str("<table class=\"run\">\n<tbody>\n");
    let rows = [
        ("scenario", s.scenario.name.clone()),
        ("scenario file", s.scenario.source.clone()),
        ("description", s.scenario.description.clone()),
        ("dynamics form", s.form.as_str().to_string()),
        ("seed", s.seed.to_string()),
        (
            "steps",
            format!("{} × {} ms = {:.3} s", s.steps, s.dt_s * 1e3, s.duration_s),
        ),
        ("safeteach version", env!("CARGO_PKG_VERSION").to_string()),
        ("date of the run", generated.to_string()),
        ("wall time of the simulation", format!("{:.2} s", s.wall_s)),
    ];
    for (k, v) in rows {
        let _ = writeln!(h, "<tr><th>{k}</th><td>{}</td></tr>", esc(&v));
    }
    h.push_str("</tbody>\n</table>\n");
}

/// A JSON value with every float rounded to 6 significant digits (for reading, not for reuse).
fn rounded(v: &Value) -> Value {
    match v {
        Value::Number(n) if n.is_f64() => n
            .as_f64()
            .and_then(|x| format!("{x:.5e}").parse::<f64>().ok())
            .map_or(Value::Null, Value::from),
        Value::Array(a) => Value::Array(a.iter().map(rounded).collect()),
        Value::Object(m) => Value::Object(m.iter().map(|(k, x)| (k.clone(), rounded(x))).collect()),
        other => other.clone(),
    }
}

/// The current UTC time as `YYYY-MM-DD HH:MM UTC` (proleptic Gregorian calendar).
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    utc_date(secs)
}

/// `YYYY-MM-DD HH:MM UTC` of a Unix time (s), by the days-to-civil algorithm of H. Hinnant
/// ("chrono-Compatible Low-Level Date Algorithms").
fn utc_date(unix_s: u64) -> String {
    let days = (unix_s / 86_400) as i64;
    let rem = unix_s % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02} UTC",
        rem / 3600,
        rem % 3600 / 60
    )
}

/// Groups figure files by file stem, in order of first appearance.
fn group_figures(figures: &[PathBuf]) -> Vec<(String, Vec<PathBuf>)> {
    let mut order: Vec<String> = Vec::new();
    let mut groups: BTreeMap<String, Vec<PathBuf>> = BTreeMap::new();
    for f in figures {
        let stem = f
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        if !groups.contains_key(&stem) {
            order.push(stem.clone());
        }
        groups.entry(stem).or_default().push(f.clone());
    }
    order
        .into_iter()
        .map(|s| {
            let files = groups.remove(&s).unwrap_or_default();
            (s, files)
        })
        .collect()
}

fn ext_of(p: &Path) -> String {
    p.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Caption (HTML) of a figure by its file stem, after the paper's.
fn caption(stem: &str) -> String {
    match stem {
        "fig2_path" => "<b>Fig. 2.</b> 3D plot of the path ρ(t) traversed by the robot's end-effector. \
            The operator displaced the robot from its unperturbed path ρ<sub>un</sub>(t) (dashed). The \
            plotted sphere is centered at the obstacle at ρ<sub>o</sub>, and its radius is equal to \
            D<sub>s</sub>. Right: x–y and x–z projections at equal scale (the sphere's outline is a \
            circle of radius D<sub>s</sub>) and the distance ‖ρ − ρ<sub>o</sub>‖ − D<sub>s</sub> to \
            the sphere surface over time; the black ring marks the closest approach."
            .to_string(),
        "fig3_barrier" => "<b>Fig. 3.</b> Temporal variation of the SCBF h(x) in (31) throughout the \
            experiment; h ≥ 0 is the safe set. Shaded: intervals in which the safety constraint of the \
            QP was active; the ring marks the minimum of h."
            .to_string(),
        "fig4_force_stiffness" => "<b>Fig. 4.</b> Temporal variation of the external force \
            F<sub>ext</sub> and of the virtual stiffness K′ (translational diagonal) throughout the \
            experiment. Shaded: the constraint was active; outside these intervals K′ = K."
            .to_string(),
        "fig5_torques" => "<b>Fig. 5.</b> Temporal variation of the input torques τ<sup>j</sup> \
            (solid), compared to the unmodified (i.e., without SCBF-based compliance variation) input \
            torques τ<sub>un</sub><sup>j</sup> (dashed) for each joint j, throughout the experiment."
            .to_string(),
        "clearance" => "<b>Clearance.</b> The signed distance of every protected body's surface \
            (the tool is a point) to every obstacle over time, recomputed from the plant's joint \
            state; 0 is contact. Colours: obstacles; solid and dashed lines alternate over the \
            bodies. Shaded: a safety constraint of the QP was active."
            .to_string(),
        other => esc(other),
    }
}

fn figure_html(h: &mut String, stem: &str, files: &[PathBuf]) -> Result<(), FigureError> {
    let embed = files
        .iter()
        .find(|f| ext_of(f) == "png")
        .or_else(|| files.iter().find(|f| ext_of(f) == "svg"));
    let _ = write!(h, "<figure id=\"{}\">", esc(stem));
    if let Some(f) = embed {
        let bytes = std::fs::read(f).map_err(|source| FigureError::Read {
            path: f.clone(),
            source,
        })?;
        let mime = if ext_of(f) == "png" {
            "image/png"
        } else {
            "image/svg+xml"
        };
        let _ = write!(
            h,
            "<img alt=\"{}\" src=\"data:{mime};base64,{}\">",
            esc(&file_name(f)),
            base64::engine::general_purpose::STANDARD.encode(bytes)
        );
    }
    let _ = write!(
        h,
        "<figcaption>{}<br><span class=\"files\">Files:",
        caption(stem)
    );
    for f in files {
        let name = esc(&file_name(f));
        let _ = write!(h, " <a href=\"{name}\">{name}</a>");
    }
    h.push_str("</span></figcaption></figure>\n");
    Ok(())
}

/// Escapes text for HTML element content and attribute values.
fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            _ => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_are_civil() {
        assert_eq!(utc_date(0), "1970-01-01 00:00 UTC");
        // 2000-02-29 12:34 UTC = 951827640 s (a leap day in a year divisible by 400).
        assert_eq!(utc_date(951_827_640), "2000-02-29 12:34 UTC");
        // 2024-12-31 23:59 UTC = 1735689540 s.
        assert_eq!(utc_date(1_735_689_540), "2024-12-31 23:59 UTC");
    }

    #[test]
    fn rounding_removes_float_noise() {
        let v = serde_json::json!({"a": [[2.5380000000000003, 3.523]], "n": 6000, "s": "x"});
        assert_eq!(
            serde_json::to_string(&rounded(&v)).unwrap(),
            r#"{"a":[[2.538,3.523]],"n":6000,"s":"x"}"#
        );
    }
}
