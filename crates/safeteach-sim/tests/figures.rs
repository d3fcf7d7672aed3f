//! Figures 2–5 on synthetic data shaped like the paper's experiment: the operator
//! pulls the tool towards a sphere, it slides along the D_s sphere, h dips towards 0 and the stiffness
//! rises while the constraint is active.

use safeteach::{Capsule, Cuboid, Obstacle, Plane, Sphere};
use std::path::{Path, PathBuf};
use std::time::Instant;

use safeteach_sim::figures::{
    write_figures, FigureData, FigureError, FIG2_SIZE, FIG5_SIZE, FIG_SIZE,
};

const CENTRE: [f64; 3] = [0.55, 0.15, 0.30];
const DS: f64 = 0.05;
const A_BR: f64 = 10.0;

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// A bump that rises over [a, a + r], stays at 1 and falls over [b − r, b].
fn bump(t: f64, a: f64, b: f64, r: f64) -> f64 {
    smoothstep((t - a) / r) * smoothstep((b - t) / r)
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `n` steps of 1 ms: a reference sweeping along y past the sphere; the operator pulls the tool onto
/// the sphere from 2 s to 5 s; the tool is kept 1 mm outside D_s (sliding along it).
fn synthetic(n: usize) -> FigureData {
    let dt = 1e-3;
    let t: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
    let duration = t[n - 1].max(dt);
    let rho_un: Vec<[f64; 3]> = t
        .iter()
        .map(|&ti| {
            let s = smoothstep(ti / duration);
            [0.62, -0.05 + 0.4 * s, 0.36 - 0.02 * s]
        })
        .collect();
    let mut rho = Vec::with_capacity(n);
    let mut fext = Vec::with_capacity(n);
    for (i, &ti) in t.iter().enumerate() {
        let w = bump(ti / duration * 10.0, 2.0, 5.0, 0.8);
        let u = rho_un[i];
        // The operator pulls towards a point behind the sphere centre.
        let target = [CENTRE[0] - 0.03, CENTRE[1], CENTRE[2] - 0.01];
        let mut p = [
            u[0] + w * (target[0] - u[0]),
            u[1] + w * (target[1] - u[1]) * 0.6,
            u[2] + w * (target[2] - u[2]),
        ];
        let d = sub(p, CENTRE);
        let r = norm(d);
        let keep = DS + 0.001;
        if r < keep {
            p = [
                CENTRE[0] + d[0] / r * keep,
                CENTRE[1] + d[1] / r * keep,
                CENTRE[2] + d[2] / r * keep,
            ];
        }
        rho.push(p);
        let f = 40.0 * w;
        let dir = sub(target, u);
        let nd = norm(dir).max(1e-9);
        fext.push([
            f * dir[0] / nd,
            f * dir[1] / nd,
            f * dir[2] / nd,
            0.3 * w,
            -0.2 * w,
            0.0,
        ]);
    }
    // h of eq. (31) with a finite-difference velocity.
    let h0: Vec<f64> = (0..n)
        .map(|i| {
            let d = sub(rho[i], CENTRE);
            let r = norm(d);
            let v = if i == 0 {
                [0.0; 3]
            } else {
                let q = sub(rho[i], rho[i - 1]);
                [q[0] / dt, q[1] / dt, q[2] / dt]
            };
            let vrel = (d[0] * v[0] + d[1] * v[1] + d[2] * v[2]) / r;
            (2.0 * A_BR * (r - DS)).max(0.0).sqrt() + vrel
        })
        .collect();
    let gap: Vec<f64> = rho.iter().map(|p| norm(sub(*p, CENTRE)) - DS).collect();
    // Active where the tool is within 8 mm of the sphere.
    let mut active_intervals = Vec::new();
    let mut start = None;
    for i in 0..n {
        let on = gap[i] < 0.008;
        match (on, start) {
            (true, None) => start = Some(t[i]),
            (false, Some(a)) => {
                active_intervals.push([a, t[i - 1]]);
                start = None;
            }
            _ => {}
        }
    }
    if let Some(a) = start {
        active_intervals.push([a, t[n - 1]]);
    }
    let is_active = |ti: f64| active_intervals.iter().any(|&[a, b]| ti >= a && ti <= b);
    let k_diag: Vec<[f64; 6]> = (0..n)
        .map(|i| {
            let extra = if is_active(t[i]) {
                (0.008 - gap[i]).max(0.0) / 0.008
            } else {
                0.0
            };
            [
                250.0 + 600.0 * extra,
                250.0 + 150.0 * extra,
                250.0 + 380.0 * extra,
                10.0,
                10.0,
                10.0,
            ]
        })
        .collect();
    let tau_un: Vec<Vec<f64>> = (0..6)
        .map(|j| {
            t.iter()
                .map(|&ti| {
                    let a = [12.0, 20.0, 6.0, 9.0, 1.5, 2.0][j];
                    a * (0.6 * ti + j as f64).sin() + 0.2 * fext_norm_hint(ti, duration)
                })
                .collect()
        })
        .collect();
    let tau: Vec<Vec<f64>> = (0..6)
        .map(|j| {
            (0..n)
                .map(|i| tau_un[j][i] + (k_diag[i][0] - 250.0) * 0.004 * (j as f64 - 2.5))
                .collect()
        })
        .collect();
    FigureData {
        t,
        rho,
        rho_un,
        obstacles: vec![Obstacle::Sphere(Sphere {
            center: CENTRE,
            safety_distance: DS,
        })],
        obstacle_velocities: Vec::new(),
        h: vec![h0],
        fext,
        k_diag,
        tau,
        tau_un,
        active_intervals,
        clearance: Vec::new(),
    }
}

fn fext_norm_hint(t: f64, duration: f64) -> f64 {
    40.0 * bump(t / duration * 10.0, 2.0, 5.0, 0.8)
}

fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join("safeteach-figures-test")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xffff_ffffu32;
    for &b in bytes {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xedb8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// Checks the PNG signature, IHDR first, every chunk's CRC and a final IEND; returns (width, height).
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{}: not a PNG",
        path.display()
    );
    let mut pos = 8;
    let mut size = None;
    let mut chunks = Vec::new();
    while pos + 12 <= b.len() {
        let len = u32::from_be_bytes(b[pos..pos + 4].try_into().unwrap()) as usize;
        let kind = &b[pos + 4..pos + 8];
        let data = &b[pos + 8..pos + 8 + len];
        let crc = u32::from_be_bytes(b[pos + 8 + len..pos + 12 + len].try_into().unwrap());
        assert_eq!(
            crc32(&b[pos + 4..pos + 8 + len]),
            crc,
            "{}: bad CRC",
            path.display()
        );
        if kind == b"IHDR" {
            size = Some((
                u32::from_be_bytes(data[0..4].try_into().unwrap()),
                u32::from_be_bytes(data[4..8].try_into().unwrap()),
            ));
        }
        chunks.push(String::from_utf8_lossy(kind).into_owned());
        pos += 12 + len;
    }
    assert_eq!(chunks.first().map(String::as_str), Some("IHDR"));
    assert_eq!(chunks.last().map(String::as_str), Some("IEND"));
    assert!(chunks.iter().any(|c| c == "IDAT"));
    size.unwrap()
}

#[test]
fn writes_all_figures() {
    let data = synthetic(6000);
    let dir = out_dir("all");
    let files = write_figures(&data, &dir).unwrap();
    let names: Vec<String> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "fig2_path.png",
            "fig2_path.svg",
            "fig3_barrier.png",
            "fig3_barrier.svg",
            "fig4_force_stiffness.png",
            "fig4_force_stiffness.svg",
            "fig5_torques.png",
            "fig5_torques.svg"
        ]
    );
    let sizes = [FIG2_SIZE, FIG_SIZE, FIG_SIZE, FIG5_SIZE];
    for (k, size) in sizes.iter().enumerate() {
        assert_eq!(png_size(&files[2 * k]), *size, "{}", names[2 * k]);
    }
    // No temporary file is left behind.
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("tmp"))
        .collect();
    assert!(left.is_empty(), "{left:?}");

    let svg = |k: usize| std::fs::read_to_string(&files[2 * k + 1]).unwrap();
    let expect: [&[&str]; 4] = [
        &[
            "ρ(t) guided",
            "ρ_un(t) unperturbed",
            "D_s sphere",
            "x (m)",
            "y (m)",
            "z (m)",
            "x–y projection",
            "x–z projection",
            "closest approach",
        ],
        &["h (m/s)", "t (s)", "constraint active", "h = 0", "min h"],
        &[
            "F_ext (N)",
            "K' (N/m)",
            "F_ext,x",
            "K'_zz",
            "constraint active",
        ],
        &[
            "joint 1",
            "joint 6",
            "τ_un,j unmodified (K' = K)",
            "τ_j commanded",
            "t (s)",
        ],
    ];
    for (k, labels) in expect.iter().enumerate() {
        let s = svg(k);
        assert!(s.contains("<svg"), "{}", names[2 * k + 1]);
        for l in *labels {
            // The SVG backend escapes XML specials such as the apostrophe.
            let escaped = l.replace('\'', "&apos;");
            assert!(
                s.contains(l) || s.contains(&escaped),
                "{} lacks {l:?}",
                names[2 * k + 1]
            );
        }
    }
}

#[test]
fn ten_thousand_steps_render_quickly() {
    let data = synthetic(10_000);
    let dir = out_dir("timing");
    let t0 = Instant::now();
    let files = write_figures(&data, &dir).unwrap();
    let figures = t0.elapsed();
    assert_eq!(files.len(), 8);
    eprintln!("10,000 steps: figures {figures:?} (8 files)");
    // Generous bound for slow CI machines; release builds take a fraction of a second.
    assert!(figures.as_secs_f64() < 10.0, "{figures:?}");
}

fn field_of(e: &FigureError) -> String {
    match e {
        FigureError::Empty { field }
        | FigureError::LengthMismatch { field, .. }
        | FigureError::NonFinite { field, .. }
        | FigureError::Invalid { field, .. } => field.clone(),
        other => panic!("not a data error: {other}"),
    }
}

#[test]
fn inconsistent_data_names_the_field() {
    let good = synthetic(500);
    let dir = out_dir("bad");
    type Spoil = Box<dyn Fn(&mut FigureData)>;
    let cases: Vec<(&str, Spoil)> = vec![
        ("t", Box::new(|d| d.t.clear())),
        (
            "rho",
            Box::new(|d| {
                d.rho.pop();
            }),
        ),
        (
            "rho_un",
            Box::new(|d| {
                d.rho_un.pop();
            }),
        ),
        ("fext", Box::new(|d| d.fext.push([0.0; 6]))),
        ("k_diag", Box::new(|d| d.k_diag.truncate(10))),
        ("obstacles", Box::new(|d| d.obstacles.clear())),
        ("h", Box::new(|d| d.h.push(vec![0.0; 500]))),
        (
            "h[0]",
            Box::new(|d| {
                d.h[0].pop();
            }),
        ),
        ("tau", Box::new(|d| d.tau.clear())),
        (
            "tau[3]",
            Box::new(|d| {
                d.tau[3].pop();
            }),
        ),
        (
            "tau_un",
            Box::new(|d| {
                d.tau_un.pop();
            }),
        ),
        ("tau_un[5]", Box::new(|d| d.tau_un[5].push(1.0))),
        ("h[0]", Box::new(|d| d.h[0][7] = f64::NAN)),
        ("rho", Box::new(|d| d.rho[3][1] = f64::INFINITY)),
        ("t", Box::new(|d| d.t[10] = -1.0)),
        (
            "obstacles[0]",
            Box::new(|d| {
                d.obstacles[0] = Obstacle::Sphere(Sphere {
                    center: CENTRE,
                    safety_distance: 0.0,
                })
            }),
        ),
        (
            "active_intervals[0]",
            Box::new(|d| d.active_intervals = vec![[2.0, 1.0]]),
        ),
    ];
    for (field, spoil) in cases {
        let mut d = good.clone();
        spoil(&mut d);
        let e = write_figures(&d, &dir).unwrap_err();
        assert_eq!(field_of(&e), field, "{e}");
        assert!(e.to_string().contains(&format!("`{field}`")), "{e}");
    }
    // Nothing was written for bad data.
    assert!(!dir.exists());
    let e = write_figures(
        &FigureData {
            rho_un: vec![[0.0; 3]; 2],
            ..synthetic(3)
        },
        &dir,
    )
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "figure data: `rho_un` has 2 entries but `t` has 3 (they must have one entry each)"
    );
}

#[test]
fn unwritable_target_names_the_path() {
    let dir = out_dir("unwritable");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("not-a-dir");
    std::fs::write(&file, "x").unwrap();
    let e = write_figures(&synthetic(100), &file).unwrap_err();
    assert!(matches!(e, FigureError::CreateDir { .. }), "{e}");
    assert!(e.to_string().contains("not-a-dir"), "{e}");
}

#[test]
fn tiny_and_flat_data_still_draw() {
    // One step, constant everything: ranges must be widened, not degenerate.
    let mut d = synthetic(1);
    d.active_intervals = vec![[0.0, 0.0]];
    let dir = out_dir("tiny");
    let files = write_figures(&d, &dir).unwrap();
    assert_eq!(files.len(), 8);
    assert_eq!(png_size(&files[0]), FIG2_SIZE);
    // Two obstacles and seven joints.
    let mut d = synthetic(800);
    d.obstacles.push(Obstacle::Sphere(Sphere {
        center: [0.3, 0.3, 0.5],
        safety_distance: 0.08,
    }));
    d.h.push(d.h[0].iter().map(|h| h + 0.5).collect());
    d.tau.push(vec![1.0; 800]);
    d.tau_un.push(vec![1.5; 800]);
    let files = write_figures(&d, &dir).unwrap();
    let s = std::fs::read_to_string(&files[3]).unwrap();
    // Obstacles are numbered as in the scenario and the summary, from 0.
    assert!(s.contains("h, obstacle 1"));
    let s = std::fs::read_to_string(&files[7]).unwrap();
    assert!(s.contains("joint 7"));
}

/// Fig. 2 draws every shape: a sphere, a capsule, a box and a plane together (3-D wireframes,
/// projections, the signed distance to each over time).
#[test]
fn every_obstacle_shape_is_drawn() {
    let mut d = synthetic(800);
    d.obstacles.push(Obstacle::Capsule(Capsule {
        a: [0.2, -0.1, 0.3],
        b: [0.2, 0.2, 0.3],
        radius: 0.03,
    }));
    d.obstacles.push(Obstacle::Cuboid(Cuboid {
        center: [0.5, 0.0, 0.2],
        half_extents: [0.05, 0.1, 0.05],
        rotation: [0.0, 0.0, 0.4],
    }));
    d.obstacles.push(Obstacle::Plane(Plane {
        point: [0.0, 0.0, 0.05],
        normal: [0.0, 0.0, 1.0],
    }));
    for _ in 0..3 {
        d.h.push(d.h[0].iter().map(|h| h + 0.3).collect());
    }
    // The capsule moves (drawn where it starts and where it ends).
    d.obstacle_velocities = vec![[0.0; 3], [0.0, 0.05, 0.0]];
    let dir = out_dir("shapes");
    let files = write_figures(&d, &dir).unwrap();
    assert_eq!(files.len(), 8);
    assert_eq!(png_size(&files[0]), FIG2_SIZE);
    let svg = std::fs::read_to_string(
        files
            .iter()
            .find(|f| f.extension().is_some_and(|e| e == "svg"))
            .unwrap(),
    )
    .unwrap();
    assert!(
        svg.contains("signed distance to each obstacle"),
        "the distance panel names the shapes"
    );
}
