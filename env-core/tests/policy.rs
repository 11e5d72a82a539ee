//! `aifm_core::rl::policy::MlpPolicy` on the committed fixture, a PPO heading policy exported by
//! `aifm export --format flat` (`tests/fixtures/make_policy_fixture.py` made both files):
//! its actions match onnxruntime's on 1 000 real observations within 1e-6, it flies the
//! heading task inside the Rust env as the ONNX policy flew it in Python (successes within
//! one, mean return within 1 %; the fixture is the best model of 250 k steps, 200 k: it
//! succeeds on a few
//! seeds), and bad files and
//! inputs are errors that change nothing.
//!
//! Numbers are printed (`cargo test --release --test policy -- --nocapture`).

use aifm_core::env::{Env, EnvConfig, ResetOptions};
use aifm_core::rl::policy::{MlpPolicy, Output, PolicyError};
use aifm_core::task::TaskKind;
use safetensors::tensor::SafeTensors;

const POLICY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/ppo_heading.safetensors");
const REFERENCE: &str =
    concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/ppo_heading_reference.safetensors");

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

struct Reference {
    obs: Vec<f32>,
    action: Vec<f32>,
    seeds: Vec<u64>,
    success: Vec<bool>,
    returns: Vec<f64>,
}

fn reference() -> Reference {
    let bytes = std::fs::read(REFERENCE).expect("reference fixture");
    let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
    let meta = header.metadata().clone().unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    Reference {
        obs: f32s(st.tensor("obs").unwrap().data()),
        action: f32s(st.tensor("action").unwrap().data()),
        seeds: serde_json::from_str(&meta["seeds"]).unwrap(),
        success: serde_json::from_str(&meta["success"]).unwrap(),
        returns: serde_json::from_str(&meta["returns"]).unwrap(),
    }
}

#[test]
fn flat_policy_matches_onnxruntime_within_1e6_on_1000_observations() {
    let mut p = MlpPolicy::load(POLICY).unwrap();
    assert_eq!((p.obs_dim(), p.act_dim()), (23, 2));
    assert_eq!(p.metadata("env_id"), Some("AIFM/Heading-v0"));
    assert_eq!(p.metadata("algo"), Some("ppo"));
    assert_eq!(p.output(), Output::Clip);
    let r = reference();
    assert_eq!(r.obs.len(), 1000 * 23);
    let mut a = [0f32; 2];
    let mut worst = 0f32;
    let mut clipped = 0;
    for (o, want) in r.obs.chunks_exact(23).zip(r.action.chunks_exact(2)) {
        p.act(o, &mut a).unwrap();
        for (x, y) in a.iter().zip(want) {
            worst = worst.max((x - y).abs());
            clipped += usize::from(x.abs() == 1.0);
        }
    }
    println!("max |rust - onnxruntime| = {worst:e} on 1000 observations ({clipped} clipped)");
    assert!(worst <= 1e-6, "max |rust - onnxruntime| = {worst:e}");
}

#[test]
fn flat_policy_flies_heading_in_the_rust_env_as_onnx_did() {
    let mut p = MlpPolicy::load(POLICY).unwrap();
    let r = reference();
    let mut env = Env::new(EnvConfig::for_task(TaskKind::Heading)).unwrap();
    let mut obs = vec![0f32; env.obs_dim()];
    let mut a = [0f32; 2];
    let mut wins = Vec::new();
    let mut returns = Vec::new();
    for &seed in &r.seeds {
        env.reset(Some(seed), &ResetOptions::default(), &mut obs).unwrap();
        let mut ret = 0.0;
        loop {
            p.act(&obs, &mut a).unwrap();
            let out = env.step(&a, &mut obs).unwrap();
            ret += out.reward;
            if out.done() {
                wins.push(out.is_success);
                break;
            }
        }
        returns.push(ret);
    }
    let count = |w: &[bool]| w.iter().filter(|x| **x).count();
    let (rust, onnx) = (count(&wins), count(&r.success));
    let n = r.seeds.len() as f64;
    let (mean_rust, mean_onnx) =
        (returns.iter().sum::<f64>() / n, r.returns.iter().sum::<f64>() / n);
    println!(
        "heading on {n} held-out seeds: success rust {rust}, onnxruntime {onnx}; mean return \
         rust {mean_rust:.3}, onnxruntime {mean_onnx:.3}"
    );
    assert!(rust.abs_diff(onnx) <= 1, "rust {rust} vs onnxruntime {onnx} successes");
    assert!(
        (mean_rust - mean_onnx).abs() <= 1e-2 * mean_onnx.abs(),
        "mean return rust {mean_rust} vs onnxruntime {mean_onnx}"
    );
}

#[test]
fn errors_leave_the_action_unchanged_and_calls_share_no_state() {
    let mut p = MlpPolicy::load(POLICY).unwrap();
    let mut a = [7f32; 2];
    assert!(matches!(p.act(&[0.0; 22], &mut a), Err(PolicyError::Input(_))));
    let mut bad = [0f32; 23];
    bad[4] = f32::NAN;
    assert!(matches!(p.act(&bad, &mut a), Err(PolicyError::Input(_))));
    assert_eq!(a, [7.0, 7.0]);
    // the same observation gives the same bits (scratch state does not leak between calls)
    let r = reference();
    let mut b = [0f32; 2];
    p.act(&r.obs[..23], &mut a).unwrap();
    p.act(&r.obs[23..46], &mut b).unwrap();
    p.act(&r.obs[..23], &mut b).unwrap();
    assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits));
}

#[test]
fn bad_files_are_format_errors() {
    let bytes = std::fs::read(POLICY).unwrap();
    assert!(matches!(
        MlpPolicy::from_safetensors(&bytes[..bytes.len() - 3]),
        Err(PolicyError::Format(_))
    ));
    assert!(matches!(MlpPolicy::from_safetensors(b"junk"), Err(PolicyError::Format(_))));
    // the reference file is a safetensors file but no policy
    let e = MlpPolicy::from_safetensors(&std::fs::read(REFERENCE).unwrap()).unwrap_err();
    assert!(e.to_string().contains("format"), "{e}");
    assert!(matches!(
        MlpPolicy::load("/nonexistent/policy.safetensors"),
        Err(PolicyError::Io { .. })
    ));
}
