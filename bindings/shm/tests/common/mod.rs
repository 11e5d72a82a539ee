//! A live `aifm-server` for the integration tests: each test serves its own run in a private
//! iceoryx2 domain (a fresh root directory and file prefix), so tests and other users of the
//! machine never meet.

#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use aifm_shm::client::{Client, Options};
use aifm_shm::protocol::Domain;

/// A server process serving one run in a private domain; killed when dropped.
pub struct Server {
    pub child: Child,
    pub domain: Domain,
    pub run: String,
    /// The server's instance id (from its READY line).
    pub instance: u64,
}

impl Server {
    /// `aifm-server` serving `shards` (index, first env, envs) for run `name`; with `env` the
    /// envs are made at start, else a client must send MAKE.
    pub fn start(name: &str, env: Option<&str>, shards: &[(u32, usize, usize)]) -> Self {
        let tag = format!("{name}{}", std::process::id());
        let domain = Domain {
            root: PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("shm-{tag}")),
            prefix: format!("t{name}{}_", std::process::id()),
        };
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_aifm-server"));
        cmd.env("AIFM_SHM_ROOT", &domain.root)
            .env("AIFM_SHM_PREFIX", &domain.prefix)
            .args(["--run-id", &tag, "--quiet", "--exit-with-parent"])
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        if let Some(env) = env {
            cmd.args(["--env", env]);
        }
        for (i, off, n) in shards {
            cmd.arg("--shard").arg(format!("{i}:{off}:{n}"));
        }
        let mut child = cmd.spawn().expect("start aifm-server");
        let out = child.stdout.take().expect("stdout");
        let mut line = String::new();
        BufReader::new(out).read_line(&mut line).expect("read READY");
        let ready: serde_json::Value = serde_json::from_str(
            line.strip_prefix("READY ").unwrap_or_else(|| panic!("server said {line:?}")),
        )
        .expect("READY JSON");
        let instance = ready["instance"].as_str().and_then(|s| s.parse().ok()).expect("instance");
        Self { child, domain, run: tag, instance }
    }

    /// Client options for this server, with short liveness and connect timeouts.
    pub fn options(&self) -> Options {
        let mut o = Options::new(self.domain.clone(), &self.run);
        o.liveness = Duration::from_millis(400);
        o.step_timeout = Duration::from_secs(30);
        o.connect_timeout = Duration::from_secs(10);
        o
    }

    /// A client attached to every shard.
    pub fn connect(&self) -> Client {
        Client::connect(self.options(), Box::new(|| false)).expect("connect")
    }

    /// Whether the server process still runs.
    pub fn alive(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.domain.root);
    }
}

/// Bit patterns of f32 values (NaN-safe equality).
pub fn bits32(x: &[f32]) -> Vec<u32> {
    x.iter().map(|v| v.to_bits()).collect()
}

/// Bit patterns of f64 values.
pub fn bits64(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}
