//! franka-sim on loopback, for the tests and for trying `safeteach teach` without a robot.
//!
//! franka-sim (PyPI `franka-sim`, Apache-2.0) is a MuJoCo server that speaks FCI v10 (FR3). It
//! pins `numpy==1.26.4` and `mujoco<3.3`, so it lives in its own virtual environment,
//! `.venv-franka-sim` at the repository root (`.ci/run` creates it; [`FrankaSim::venv`] creates
//! it too when it is missing, with `python3 -m venv` and `pip install franka-sim`). The FR3 model
//! is built offline from the built-in FR3 URDF without the hand
//! ([`safeteach_dynamics::fr3::urdf_without_hand`], the URDF franka-rs bundles) by
//! `tools/franka_sim/build_fr3_mjcf.py` and handed to the server through `FR3_MJCF`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The repository root (two levels above this crate).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The virtual environment with franka-sim: `SAFETEACH_FRANKA_SIM_VENV`, or
/// `.venv-franka-sim` at the repository root.
pub fn venv_dir() -> PathBuf {
    std::env::var_os("SAFETEACH_FRANKA_SIM_VENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join(".venv-franka-sim"))
}

/// A prepared franka-sim: the venv's `bin` and the FR3 MJCF.
#[derive(Clone, Debug)]
pub struct Prepared {
    /// `bin` of the venv.
    pub bin: PathBuf,
    /// The FR3 MJCF.
    pub mjcf: PathBuf,
}

fn run(cmd: &mut Command, what: &str) -> Result<(), String> {
    let out = cmd
        .output()
        .map_err(|e| format!("{what}: cannot run {:?}: {e}", cmd.get_program()))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{what} failed ({}): {}{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ))
    }
}

/// Creates the venv with franka-sim if it is missing and builds the FR3 MJCF (once per
/// process). `Err` says why franka-sim cannot be had (the tests then skip with that message).
pub fn prepare() -> Result<Prepared, String> {
    static PREPARED: OnceLock<Result<Prepared, String>> = OnceLock::new();
    PREPARED
        .get_or_init(|| {
            let venv = venv_dir();
            let bin = venv.join("bin");
            if !bin.join("run-franka-sim-server").exists() {
                run(
                    Command::new("python3").arg("-m").arg("venv").arg(&venv),
                    "python3 -m venv",
                )?;
                run(
                    Command::new(bin.join("pip"))
                        .args(["install", "--quiet", "franka-sim"])
                        .stdin(Stdio::null()),
                    "pip install franka-sim",
                )?;
            }
            let dir =
                std::env::temp_dir().join(format!("safeteach-franka-sim-{}", std::process::id()));
            std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
            let urdf = dir.join("fr3.urdf");
            std::fs::write(&urdf, safeteach_dynamics::fr3::urdf_without_hand())
                .map_err(|e| format!("{}: {e}", urdf.display()))?;
            let mjcf = dir.join("fr3.xml");
            run(
                Command::new(bin.join("python"))
                    .arg(repo_root().join("tools/franka_sim/build_fr3_mjcf.py"))
                    .arg(&urdf)
                    .arg(&mjcf),
                "build_fr3_mjcf.py",
            )?;
            Ok(Prepared { bin, mjcf })
        })
        .clone()
}

/// A running franka-sim server; killed when dropped.
#[derive(Debug)]
pub struct FrankaSim {
    child: Option<Child>,
    /// Its command port on 127.0.0.1.
    pub port: u16,
    /// Its log (stdout and stderr).
    pub log: PathBuf,
}

/// A TCP port free right now.
fn free_port() -> std::io::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

impl FrankaSim {
    /// Starts `run-franka-sim-server --no-gripper --port P --enforce-motion-limits` with
    /// `FR3_MJCF`, logging into `log`, and waits until `franka-sim-check --port P` answers.
    pub fn start(p: &Prepared, log: &Path) -> Result<Self, String> {
        let port = free_port().map_err(|e| format!("no free port: {e}"))?;
        let file = std::fs::File::create(log).map_err(|e| format!("{}: {e}", log.display()))?;
        let err = file.try_clone().map_err(|e| e.to_string())?;
        let child = Command::new(p.bin.join("run-franka-sim-server"))
            .args([
                "--no-gripper",
                "--port",
                &port.to_string(),
                "--enforce-motion-limits",
            ])
            .env("FR3_MJCF", &p.mjcf)
            .stdin(Stdio::null())
            .stdout(file)
            .stderr(err)
            .spawn()
            .map_err(|e| format!("cannot start run-franka-sim-server: {e}"))?;
        let sim = Self {
            child: Some(child),
            port,
            log: log.to_path_buf(),
        };
        let started = Instant::now();
        run(
            Command::new(p.bin.join("franka-sim-check")).args([
                "--port",
                &port.to_string(),
                "--timeout",
                "60",
            ]),
            "franka-sim-check",
        )
        .map_err(|e| format!("{e}\nserver log:\n{}", sim.log_text()))?;
        // The probe held the server's one client slot; give it a moment to take the next.
        std::thread::sleep(Duration::from_millis(300));
        eprintln!(
            "franka-sim on port {port} ready after {:.1} s",
            started.elapsed().as_secs_f64()
        );
        Ok(sim)
    }

    /// `127.0.0.1:PORT`.
    pub fn address(&self) -> String {
        format!("127.0.0.1:{}", self.port)
    }

    /// The server's log so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Lines of the server's log that tell of a reflex or an aborted motion (franka-sim logs
    /// every motion-limit violation, and `… -- aborting the motion` when it aborts).
    pub fn reflex_lines(&self) -> Vec<String> {
        self.log_text()
            .lines()
            .filter(|l| {
                let l = l.to_ascii_lowercase();
                l.contains("violation") || l.contains("aborting the motion") || l.contains("reflex")
            })
            .map(String::from)
            .collect()
    }

    /// Kills the server now (SIGKILL) and waits for it.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Drop for FrankaSim {
    fn drop(&mut self) {
        self.kill();
    }
}
