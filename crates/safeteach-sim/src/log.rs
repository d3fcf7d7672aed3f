//! `log.csv`: one row per guided control step (columns in `docs/log-columns.md`).

use crate::output::{io_error, OutputError};
use crate::simulate::Simulation;
use safeteach::MAX_OBSTACLES;
use std::io::{BufWriter, Write};
use std::path::Path;

/// The columns of `log.csv` for an arm of `dof` joints and `obstacles` obstacles, in order
/// (see `docs/log-columns.md`).
///
/// The per-obstacle columns carry the suffix `_i` (0-based, as `obstacles[i]` in the scenario)
/// only when there are several obstacles. An arm with more than six joints adds `p_ns`, the
/// null-space torque's power, after `p_limits`.
pub fn log_columns(dof: usize, obstacles: usize) -> Vec<String> {
    let mut c: Vec<String> = vec!["t".into()];
    let six = |c: &mut Vec<String>, p: &str| c.extend((1..=6).map(|j| format!("{p}{j}")));
    for p in ["q", "qd", "tau", "tau_un", "tau_nom"] {
        c.extend((1..=dof).map(|j| format!("{p}{j}")));
    }
    for p in ["rho", "rho_un", "v"] {
        c.extend(["x", "y", "z"].iter().map(|a| format!("{p}_{a}")));
    }
    for i in 0..obstacles {
        let sfx = if obstacles > 1 {
            format!("_{i}")
        } else {
            String::new()
        };
        for n in ["dist", "h", "b_cbf"] {
            c.push(format!("{n}{sfx}"));
        }
        c.extend((1..=6).map(|j| format!("a_cbf{j}{sfx}")));
    }
    for p in ["kd", "u", "du", "k", "d"] {
        six(&mut c, p);
    }
    for n in [
        "stiffness_share",
        "tank_energy",
        "p_d",
        "p_k",
        "p_u",
        "p_limits",
        "p_ns",
        "alpha",
        "lyapunov_v",
        "lyapunov_h",
    ] {
        if n != "p_ns" || dof > 6 {
            c.push(n.into());
        }
    }
    six(&mut c, "fext");
    six(&mut c, "fext_hat");
    for n in ["active", "status", "flags", "qp_time_ns", "step_time_ns"] {
        c.push(n.into());
    }
    c
}

/// Writes `log.csv`: a header (see [`log_columns`]) and one row per guided control step. Numbers
/// are the shortest text that reads back to the same `f64` (`{}`, or `{:e}` below 1e-5 and from
/// 1e16 in magnitude); `NaN` where a value
/// does not exist (the twin's columns past its end, the barrier row of a step that faulted before
/// computing it).
pub fn write_log_csv(path: &Path, sim: &Simulation) -> Result<(), OutputError> {
    let file = std::fs::File::create(path).map_err(io_error(path))?;
    let mut w = BufWriter::with_capacity(1 << 20, file);
    write_log(&mut w, sim).map_err(io_error(path))?;
    w.flush().map_err(io_error(path))
}

/// Writes one number as the shortest text that reads back to the same `f64`: `{}` (plain
/// decimal) for `0` and magnitudes in `[1e-5, 1e16)`, `{:e}` (e.g. `8.6e-23`) outside, where the
/// plain form would spell out dozens of zeros.
pub fn number<W: Write>(w: &mut W, x: f64) -> std::io::Result<()> {
    let a = x.abs();
    if a == 0.0 || !a.is_finite() || (1e-5..1e16).contains(&a) {
        write!(w, "{x}")
    } else {
        write!(w, "{x:e}")
    }
}

/// Writes `,x` for each number (each as [`number`]).
pub fn numbers<W: Write>(w: &mut W, xs: &[f64]) -> std::io::Result<()> {
    for x in xs {
        w.write_all(b",")?;
        number(w, *x)?;
    }
    Ok(())
}

fn write_log<W: Write>(w: &mut W, sim: &Simulation) -> std::io::Result<()> {
    let m = sim.obstacles.len().min(MAX_OBSTACLES);
    let dof = sim.guided.dof;
    writeln!(w, "{}", log_columns(dof, m).join(","))?;
    let nan3 = [f64::NAN; 3];
    let nan6 = [f64::NAN; 6];
    let nan_joints = [f64::NAN; safeteach::MAX_JOINTS];
    for (k, (s, tool)) in sim.guided.samples.iter().zip(&sim.guided_tool).enumerate() {
        let r = &s.record;
        let twin = sim.unguided.samples.get(k);
        let twin_tool = sim.unguided_tool.get(k);
        number(w, r.time)?;
        numbers(w, &s.q[..dof])?;
        numbers(w, &s.qd[..dof])?;
        numbers(w, &s.tau[..dof])?;
        numbers(w, twin.map_or(&nan_joints[..dof], |t| &t.tau[..dof]))?;
        numbers(w, &s.tau_nominal[..dof])?;
        numbers(w, tool.rho.as_slice())?;
        numbers(w, twin_tool.map_or(&nan3[..], |t| t.rho.as_slice()))?;
        numbers(w, tool.v.as_slice())?;
        for i in 0..m {
            numbers(w, &[tool.distance[i], tool.h[i]])?;
            if i < r.obstacles {
                numbers(w, &[r.b_cbf[i]])?;
                numbers(w, r.a_cbf[i].as_slice())?;
            } else {
                numbers(w, &[f64::NAN])?;
                numbers(w, &nan6)?;
            }
        }
        numbers(w, r.kd.as_slice())?;
        numbers(w, r.u.as_slice())?;
        numbers(w, r.du.as_slice())?;
        numbers(w, r.k_prime.diagonal().as_slice())?;
        numbers(w, r.d_prime.diagonal().as_slice())?;
        numbers(
            w,
            &[
                r.stiffness_share,
                r.tank_energy,
                r.p_d,
                r.p_k,
                r.p_u,
                r.p_limits,
            ],
        )?;
        if dof > 6 {
            numbers(w, &[r.p_nullspace])?;
        }
        numbers(w, &[r.alpha, r.lyapunov_v, r.lyapunov_h])?;
        numbers(w, s.fext.as_slice())?;
        numbers(w, r.fext_hat.as_slice())?;
        writeln!(
            w,
            ",{},{},{},{},{}",
            u8::from(r.active()),
            r.status.as_str(),
            r.flags,
            s.timing.qp_ns,
            s.step_ns
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;
    use crate::simulate::simulate;
    use crate::summary::tests::SHORT;

    #[test]
    fn header_has_the_documented_columns() {
        let c = log_columns(6, 1);
        assert_eq!(c.len(), 105);
        let expected = "t,q1,q2,q3,q4,q5,q6,qd1,qd2,qd3,qd4,qd5,qd6,tau1,tau2,tau3,tau4,tau5,tau6,\
            tau_un1,tau_un2,tau_un3,tau_un4,tau_un5,tau_un6,tau_nom1,tau_nom2,tau_nom3,tau_nom4,\
            tau_nom5,tau_nom6,rho_x,rho_y,rho_z,rho_un_x,rho_un_y,rho_un_z,v_x,v_y,v_z,dist,h,b_cbf,\
            a_cbf1,a_cbf2,a_cbf3,a_cbf4,a_cbf5,a_cbf6,kd1,kd2,kd3,kd4,kd5,kd6,u1,u2,u3,u4,u5,u6,\
            du1,du2,du3,du4,du5,du6,k1,k2,k3,k4,k5,k6,d1,d2,d3,d4,d5,d6,stiffness_share,\
            tank_energy,p_d,p_k,p_u,p_limits,alpha,lyapunov_v,lyapunov_h,fext1,fext2,fext3,fext4,fext5,fext6,\
            fext_hat1,fext_hat2,fext_hat3,fext_hat4,fext_hat5,fext_hat6,active,status,flags,\
            qp_time_ns,step_time_ns";
        assert_eq!(c.join(","), expected);
        let c2 = log_columns(6, 2);
        assert_eq!(c2.len(), 105 + 9);
        assert_eq!(&c2[40..43], ["dist_0", "h_0", "b_cbf_0"]);
        assert_eq!(c2[48], "a_cbf6_0");
        assert_eq!(&c2[49..52], ["dist_1", "h_1", "b_cbf_1"]);
        assert_eq!(log_columns(6, 0).len(), 105 - 9);
    }

    #[test]
    fn short_run_log() {
        let sc = Scenario::from_str(SHORT, "short.toml", None).unwrap();
        let sim = simulate(&sc, |_| {}).unwrap();
        let dir = std::env::temp_dir().join(format!("safeteach-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("log.csv");
        write_log_csv(&path, &sim).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 501);
        assert_eq!(lines[0], log_columns(6, 1).join(","));
        for l in &lines[1..] {
            assert_eq!(l.split(',').count(), 105, "{l}");
        }
        // Numbers read back exactly.
        let row: Vec<&str> = lines[101].split(',').collect();
        let s = &sim.guided.samples[100];
        assert_eq!(row[0].parse::<f64>().unwrap(), s.record.time);
        assert_eq!(row[1].parse::<f64>().unwrap(), s.q[0]);
        assert_eq!(row[99].parse::<f64>().unwrap(), s.record.fext_hat[5]);
        assert_eq!(row[100], if s.record.active() { "1" } else { "0" });
        assert_eq!(row[101], s.record.status.as_str());
        assert_eq!(row[103].parse::<u32>().unwrap(), s.timing.qp_ns);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn numbers_read_back_exactly() {
        for x in [
            0.0,
            -0.0,
            1.0,
            0.1,
            -2.356194490192345,
            8.625116388603422e-23,
            1e-5,
            9.99e-6,
            1e16,
            1.0762711900580677e17,
            f64::MIN_POSITIVE,
            f64::MAX,
        ] {
            let mut v = Vec::new();
            number(&mut v, x).unwrap();
            let t = String::from_utf8(v).unwrap();
            assert_eq!(t.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{t}");
            assert!(t.len() <= 24, "{t}");
        }
        let mut v = Vec::new();
        number(&mut v, f64::NAN).unwrap();
        assert_eq!(v, b"NaN");
    }
}
