//! The guided run and its unperturbed twin ([`simulate`]), on two threads, with the true tool
//! state of every step ([`crate::truth::tool_states`]).

use crate::output::OutputError;
use crate::run::{run, RunOptions, RunResult};
use crate::scenario::Scenario;
use crate::truth::{tool_states, ToolState};
use nalgebra::Vector3;
use safeteach::{DynamicsForm, Obstacle, Settings};
use std::time::Instant;

/// The guided run and its unperturbed twin, with the true tool states.
#[derive(Clone, Debug)]
pub struct Simulation {
    /// The run with the operator.
    pub guided: RunResult,
    /// The same scenario without the operator (`ρ_un` of Fig. 2).
    pub unguided: RunResult,
    /// True tool state of each guided step.
    pub guided_tool: Vec<ToolState>,
    /// True tool state of each unguided step.
    pub unguided_tool: Vec<ToolState>,
    /// The obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Their velocities (m/s; 0 for a fixed obstacle), as in [`Scenario::obstacle_velocities`].
    pub obstacle_velocities: Vec<Vector3<f64>>,
    /// The controller settings both runs used.
    pub settings: Settings,
    /// The bodies kept out of the obstacles (`tool`, then the protected spheres' names).
    pub bodies: Vec<String>,
    /// Wall time of [`simulate`] (both runs in parallel, plus the tool states) (s).
    pub wall_s: f64,
}

impl Simulation {
    /// The dynamics form both runs used.
    pub fn form(&self) -> DynamicsForm {
        self.settings.form
    }
}

fn panic_message(p: Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown cause".into())
}

/// Runs the guided experiment and its unperturbed twin (`with_operator: false`), on two threads.
///
/// `progress` is called on the calling thread with the fraction of the simulation done: 0 at the
/// start, ½ when the first run has finished, 1 when both have ([`run`] has no per-step hook, so
/// the steps in between are not reported).
pub fn simulate(
    scenario: &Scenario,
    mut progress: impl FnMut(f64),
) -> Result<Simulation, OutputError> {
    let start = Instant::now();
    progress(0.0);
    let guided_opt = RunOptions::default();
    let unguided_opt = RunOptions {
        with_operator: false,
        ..RunOptions::default()
    };
    let (guided, unguided) = std::thread::scope(|s| {
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let tx2 = tx.clone();
        let hg = s.spawn(move || {
            let r = run(scenario, &guided_opt);
            let _ = tx.send(());
            r
        });
        let hu = s.spawn(move || {
            let r = run(scenario, &unguided_opt);
            let _ = tx2.send(());
            r
        });
        // Ends when both have sent or both senders are gone (a panicking run drops its sender).
        let mut done = 0;
        while done < 2 && rx.recv().is_ok() {
            done += 1;
            progress(done as f64 / 2.0);
        }
        (hg.join(), hu.join())
    });
    let guided = guided.map_err(|p| OutputError::Panicked {
        run: "guided",
        message: panic_message(p),
    })??;
    let unguided = unguided.map_err(|p| OutputError::Panicked {
        run: "unguided",
        message: panic_message(p),
    })??;
    let settings = scenario.file.controller.clone();
    let obstacles = scenario.obstacles.clone();
    let guided_tool = tool_states(scenario, &guided.samples);
    let unguided_tool = tool_states(scenario, &unguided.samples);
    Ok(Simulation {
        guided,
        unguided,
        guided_tool,
        unguided_tool,
        obstacles,
        obstacle_velocities: scenario.obstacle_velocities.clone(),
        settings,
        bodies: scenario.bodies.clone(),
        wall_s: start.elapsed().as_secs_f64(),
    })
}
