//! Instruction-count harness for the free-flight control step (the machine is shared, so the
//! cost of a model change is compared in instructions, not time; not a Criterion bench):
//!
//! ```text
//! cargo bench -p aifm-core --bench step_cost --no-run      # prints the binary's path
//! valgrind --tool=callgrind BINARY heading 0      # setup only
//! valgrind --tool=callgrind BINARY heading 200    # setup + 200 control steps
//! valgrind --tool=callgrind BINARY heading 200 1  # the same on the v1 defaults (sensors)
//! valgrind --tool=callgrind BINARY heading 200 0 0.005  # at another physics step [s]
//! ```
//!
//! The difference of the two totals over 200 is the cost of one control step. The task is
//! `heading` (calm air) or `cruise` (its default light turbulence); the optional third argument is
//! the configuration version (0 default; 1: onboard sensors, estimator and servo play); the
//! optional fourth the physics step `params.numerics.dt` [s] (default: the task's, 20/3 ms; 0.005
//! gives the 4-substep control step of before issue 18 with the same code, for an A/B).

use aifm_core::env::{Env, EnvConfig, ResetOptions};
use aifm_core::task::TaskKind;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task = match args.get(1).map(String::as_str) {
        Some("cruise") => TaskKind::Cruise,
        _ => TaskKind::Heading,
    };
    let steps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(200);
    let version: u32 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0);
    let mut cfg = EnvConfig::for_version(task, version);
    if let Some(dt) = args.get(4).and_then(|s| s.parse().ok()) {
        cfg.params.numerics.dt = dt;
    }
    let mut env = Env::new(cfg).expect("valid configuration");
    let mut obs = vec![0f32; env.obs_dim()];
    env.reset(Some(7), &ResetOptions::default(), &mut obs).expect("reset");
    let mut done = 0;
    for k in 0..steps {
        let a = [0.1 * ((k % 7) as f32 - 3.0) / 3.0, 0.25];
        if env.step(&a, &mut obs).expect("step").done() {
            env.reset(None, &ResetOptions::default(), &mut obs).expect("reset");
            done += 1;
        }
    }
    println!("{task:?}: {steps} steps, {done} episodes ended, obs[0] = {}", obs[0]);
}
