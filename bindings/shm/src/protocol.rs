//! The wire protocol (version [`PROTOCOL_VERSION`]), shared by the server and the pyo3 client so
//! that names, message layouts and codes cannot drift. `docs/shm_protocol.md` describes the same
//! thing for third-party clients; the unit tests below pin the numbers that document quotes.

use std::fmt::Write as _;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::PathBuf;

use aifm_core::task::{MAX_METRICS, MAX_OBS, MAX_TARGETS, MAX_TERMS};
use iceoryx2::config::Config;
use iceoryx2::prelude::Path as IoxPath;
use iceoryx2::prelude::*;

/// Protocol version; part of every service name (`aifm/v2/...`). History: v1 had no targets
/// (no `targets` section, RESET replied the observations only); v2 carries them.
pub const PROTOCOL_VERSION: u32 = 2;

/// Layout tag: a service attribute checked at connect. It changes whenever a header or the
/// payload layout changes (a changed header also gets a new `V<k>` suffix of its type name).
pub const LAYOUT_TAG: &str = "act24-obs48-ctl32-sec64-t6-m14-g2";

/// Alignment of every section of an observation payload (bytes).
pub const SECTION_ALIGN: usize = 64;

/// Row stride of the reward-term section (f64 per env).
pub const TERMS_STRIDE: usize = 6;
/// Row stride of the metrics section (f64 per env).
pub const METRICS_STRIDE: usize = 14;
/// Row stride of the targets section (f64 per env): the core's number of task targets.
pub const TARGETS_STRIDE: usize = 2;
/// Action entries per env.
pub const ACT_DIM: usize = 2;
/// Largest observation length of any task (sizes the data segments).
pub const MAX_OBS_DIM: usize = MAX_OBS;
/// Largest number of envs in one shard.
pub const MAX_SHARD_ENVS: usize = 1 << 16;

const _: () = assert!(
    TERMS_STRIDE == MAX_TERMS && METRICS_STRIDE == MAX_METRICS && TARGETS_STRIDE == MAX_TARGETS
);

/// Attribute keys of every service of a shard.
pub mod attr {
    /// Protocol version (decimal).
    pub const PROTOCOL: &str = "aifm.protocol";
    /// [`super::LAYOUT_TAG`].
    pub const LAYOUT: &str = "aifm.layout";
    /// Run id.
    pub const RUN: &str = "aifm.run";
    /// Shard index (decimal).
    pub const SHARD: &str = "aifm.shard";
    /// Number of shards of the run (decimal).
    pub const NUM_SHARDS: &str = "aifm.num_shards";
    /// Global index of the shard's first env (decimal).
    pub const ENV_OFFSET: &str = "aifm.env_offset";
    /// Envs in the shard (decimal).
    pub const NUM_ENVS: &str = "aifm.num_envs";
    /// Envs of the whole run (decimal).
    pub const TOTAL_ENVS: &str = "aifm.total_envs";
}

/// Control operations (`CtlHeader::op`).
pub mod op {
    /// Claim the session of a shard; resets its sequence; payload: optional JSON.
    pub const ATTACH: u32 = 1;
    /// (Re)build the envs: JSON spec.
    pub const MAKE: u32 = 2;
    /// Reset envs: JSON `{"seeds": [...], "mask": [...]}`; reply: raw f32 observations.
    pub const RESET: u32 = 3;
    /// Describe the shard (spaces, names, config) as JSON.
    pub const SPACES: u32 = 4;
    /// End the session; JSON `{"shutdown": bool}`.
    pub const CLOSE: u32 = 5;
    /// True state of one env: JSON `{"env": i}` (shard-local index).
    pub const STATE: u32 = 6;
}

/// Status codes (`CtlHeader::status`, `ObsHeader::status`).
pub mod status {
    /// Success.
    pub const OK: u32 = 0;
    /// Malformed request: bad header fields, payload length, JSON or types.
    pub const MALFORMED: u32 = 1;
    /// Unknown `op`.
    pub const UNKNOWN_OP: u32 = 2;
    /// No session: send ATTACH first (or the session was taken over).
    pub const NOT_ATTACHED: u32 = 3;
    /// `seq` is not the last sequence number + 1.
    pub const SEQUENCE: u32 = 4;
    /// The envs need a reset (after ATTACH/MAKE, or autoreset disabled).
    pub const NEEDS_RESET: u32 = 5;
    /// Invalid configuration.
    pub const CONFIG: u32 = 6;
    /// Invalid action (no env moved).
    pub const ACTION: u32 = 7;
    /// The shard has no envs yet: send MAKE.
    pub const NOT_MADE: u32 = 8;
    /// The free-flight trim failed.
    pub const TRIM: u32 = 9;
    /// Protocol or layout mismatch reported by the server.
    pub const VERSION: u32 = 10;
    /// The request was refused because the server is busy (e.g. shutdown with other sessions).
    pub const BUSY: u32 = 11;
    /// An internal error (a bug); the shard must be made again.
    pub const INTERNAL: u32 = 12;

    /// Short name of a code.
    pub fn name(code: u32) -> &'static str {
        match code {
            OK => "OK",
            MALFORMED => "MALFORMED",
            UNKNOWN_OP => "UNKNOWN_OP",
            NOT_ATTACHED => "NOT_ATTACHED",
            SEQUENCE => "SEQUENCE",
            NEEDS_RESET => "NEEDS_RESET",
            CONFIG => "CONFIG",
            ACTION => "ACTION",
            NOT_MADE => "NOT_MADE",
            TRIM => "TRIM",
            VERSION => "VERSION",
            BUSY => "BUSY",
            INTERNAL => "INTERNAL",
            _ => "UNKNOWN",
        }
    }
}

/// Flags of an observation message (`ObsHeader::flags`).
pub mod obs_flags {
    /// At least one env's episode ended at this step (`final_obs`/`metrics` rows are set).
    pub const ANY_DONE: u32 = 1;
    /// At least one env was reset within this step (next-step autoreset: `was_reset`;
    /// same-step autoreset: `done`): the `targets` section is set (rows of the envs reset,
    /// zero elsewhere). When clear the section is stale and must not be read.
    pub const TARGETS: u32 = 2;
}

/// User header of an action message (client → server, `.../act`). 24 bytes.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("AifmActHeaderV1")]
#[repr(C)]
pub struct ActHeader {
    /// Sequence number: the previous one + 1 (the first after ATTACH is 1).
    pub seq: u64,
    /// Envs of the shard.
    pub n_envs: u32,
    /// Action entries per env (2).
    pub act_dim: u32,
    /// Reserved, 0.
    pub flags: u32,
    /// Reserved, 0.
    pub reserved: u32,
}

/// User header of an observation message (server → client, `.../obs`). 48 bytes.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("AifmObsHeaderV1")]
#[repr(C)]
pub struct ObsHeader {
    /// Echo of the action's `seq`.
    pub seq: u64,
    /// Server instance id (changes when the server restarts).
    pub instance: u64,
    /// Time the server spent stepping the envs [ns].
    pub compute_ns: u64,
    /// [`status`] code; if not OK the payload is a UTF-8 message.
    pub status: u32,
    /// Envs of the shard.
    pub n_envs: u32,
    /// Observation length.
    pub obs_dim: u32,
    /// Reward terms in use (≤ [`TERMS_STRIDE`]).
    pub n_terms: u32,
    /// Metrics in use (≤ [`METRICS_STRIDE`]).
    pub n_metrics: u32,
    /// [`obs_flags`].
    pub flags: u32,
}

/// User header of control requests and responses (`.../ctl`). 32 bytes.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("AifmCtlHeaderV1")]
#[repr(C)]
pub struct CtlHeader {
    /// Chosen by the client, echoed by the server.
    pub request_id: u64,
    /// Server instance id in responses; 0 in requests.
    pub instance: u64,
    /// [`op`] code (echoed).
    pub op: u32,
    /// [`status`] code in responses; 0 in requests.
    pub status: u32,
    /// Shard index in responses; 0 in requests.
    pub shard: u32,
    /// Reserved, 0.
    pub reserved: u32,
}

/// Byte offsets of the sections of an observation payload. Every section starts on a
/// [`SECTION_ALIGN`] boundary; padding is zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct ObsLayout {
    /// Envs.
    pub n: usize,
    /// Observation length.
    pub obs_dim: usize,
    /// `f32[n][obs_dim]` observations.
    pub obs: usize,
    /// `f32[n][obs_dim]` final observations (rows of envs that ended in this step).
    pub final_obs: usize,
    /// `f64[n]` rewards.
    pub rewards: usize,
    /// `f64[n][TERMS_STRIDE]` reward terms.
    pub terms: usize,
    /// `f64[n][METRICS_STRIDE]` metrics (rows of envs that ended; zero elsewhere).
    pub metrics: usize,
    /// `f64[n][TARGETS_STRIDE]` task targets (with [`obs_flags::TARGETS`]: rows of the envs
    /// reset in this step, zero elsewhere; stale without it).
    pub targets: usize,
    /// `u8[n]` terminated (0/1).
    pub terminated: usize,
    /// `u8[n]` truncated.
    pub truncated: usize,
    /// `u8[n]` diverged.
    pub diverged: usize,
    /// `u8[n]` done (terminated or truncated).
    pub done: usize,
    /// `u8[n]` is_success (valid where done).
    pub is_success: usize,
    /// `u8[n]` was_reset (NEXT_STEP autoreset happened in this step).
    pub was_reset: usize,
    /// Total payload length.
    pub total: usize,
}

/// Round `x` up to a multiple of [`SECTION_ALIGN`].
pub fn align_up(x: usize) -> usize {
    x.div_ceil(SECTION_ALIGN) * SECTION_ALIGN
}

impl ObsLayout {
    /// The layout for `n` envs with observations of length `obs_dim`.
    pub fn new(n: usize, obs_dim: usize) -> Self {
        let mut off = 0;
        let mut section = |bytes: usize| {
            let start = off;
            off = align_up(off + bytes);
            start
        };
        let obs = section(n * obs_dim * 4);
        let final_obs = section(n * obs_dim * 4);
        let rewards = section(n * 8);
        let terms = section(n * TERMS_STRIDE * 8);
        let metrics = section(n * METRICS_STRIDE * 8);
        let targets = section(n * TARGETS_STRIDE * 8);
        let terminated = section(n);
        let truncated = section(n);
        let diverged = section(n);
        let done = section(n);
        let is_success = section(n);
        let was_reset = section(n);
        Self {
            n,
            obs_dim,
            obs,
            final_obs,
            rewards,
            terms,
            metrics,
            targets,
            terminated,
            truncated,
            diverged,
            done,
            is_success,
            was_reset,
            total: off,
        }
    }

    /// The six flag sections in payload order.
    pub fn flag_offsets(&self) -> [usize; 6] {
        [self.terminated, self.truncated, self.diverged, self.done, self.is_success, self.was_reset]
    }
}

/// Byte offsets of an OK RESET reply: the observations of every env, then the targets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct ResetLayout {
    /// Envs.
    pub n: usize,
    /// Observation length.
    pub obs_dim: usize,
    /// `f32[n][obs_dim]` observations of every env (0).
    pub obs: usize,
    /// `f64[n][TARGETS_STRIDE]` task targets: rows of the envs reset, zero elsewhere.
    pub targets: usize,
    /// Total payload length.
    pub total: usize,
}

impl ResetLayout {
    /// The layout for `n` envs with observations of length `obs_dim` (the same alignment
    /// rule as [`ObsLayout`]).
    pub fn new(n: usize, obs_dim: usize) -> Self {
        let targets = align_up(n * obs_dim * 4);
        Self { n, obs_dim, obs: 0, targets, total: align_up(targets + n * TARGETS_STRIDE * 8) }
    }
}

pub use aifm_core::env::target_key;

/// Is `run` a valid run id (1-64 of `[A-Za-z0-9_-]`)?
pub fn valid_run_id(run: &str) -> bool {
    !run.is_empty()
        && run.len() <= 64
        && run.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

/// Prefix of every service of a run: `aifm/v2/<run>/`.
pub fn run_prefix(run: &str) -> String {
    format!("aifm/v{PROTOCOL_VERSION}/{run}/")
}

/// Name of a shard's service: `aifm/v2/<run>/s<shard>/<kind>` with kind `ctl`, `act` or `obs`.
pub fn service_name(run: &str, shard: u32, kind: &str) -> String {
    format!("{}s{shard}/{kind}", run_prefix(run))
}

/// The iceoryx2 domain of this user: root directory and file prefix.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Domain {
    /// Directory of iceoryx2's node and service files (mode 0700).
    pub root: PathBuf,
    /// Prefix of every file (also in /dev/shm).
    pub prefix: String,
}

fn uid() -> u32 {
    // /proc/self belongs to the process's effective user
    std::fs::metadata("/proc/self").map(|m| m.uid()).unwrap_or(0)
}

impl Domain {
    /// `AIFM_SHM_ROOT` / `AIFM_SHM_PREFIX` if set, else `/tmp/aifm-shm-<uid>/` and
    /// `aifm<uid>_`.
    pub fn from_env() -> Self {
        let uid = uid();
        let root = std::env::var_os("AIFM_SHM_ROOT")
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from(format!("/tmp/aifm-shm-{uid}")));
        let prefix = std::env::var("AIFM_SHM_PREFIX")
            .ok()
            .filter(|v| !v.is_empty())
            .unwrap_or_else(|| format!("aifm{uid}_"));
        Self { root, prefix }
    }

    /// Create the root directory (mode 0700) if needed and refuse one that another user owns or
    /// that others can read; return the iceoryx2 configuration of the domain.
    pub fn config(&self) -> Result<Config, String> {
        if !self.prefix.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
            || self.prefix.is_empty()
            || self.prefix.len() > 32
        {
            return Err(format!("AIFM_SHM_PREFIX {:?} must be 1-32 of [A-Za-z0-9_-]", self.prefix));
        }
        match std::fs::symlink_metadata(&self.root) {
            Err(_) => {
                std::fs::DirBuilder::new().recursive(true).mode(0o700).create(&self.root).map_err(
                    |e| format!("cannot create the shm root {}: {e}", self.root.display()),
                )?;
            }
            Ok(m) => {
                if !m.is_dir() {
                    return Err(format!("shm root {} is not a directory", self.root.display()));
                }
                if m.uid() != uid() {
                    return Err(format!(
                        "shm root {} belongs to uid {}, not to this user ({})",
                        self.root.display(),
                        m.uid(),
                        uid()
                    ));
                }
                if m.mode() & 0o077 != 0 {
                    std::fs::set_permissions(&self.root, std::fs::Permissions::from_mode(0o700))
                        .map_err(|e| format!("cannot chmod {}: {e}", self.root.display()))?;
                }
            }
        }
        let mut root = self.root.display().to_string();
        if !root.ends_with('/') {
            root.push('/');
        }
        let mut cfg = Config::default();
        cfg.global.set_root_path(
            &IoxPath::new(root.as_bytes()).map_err(|e| format!("shm root {root:?}: {e:?}"))?,
        );
        cfg.global.prefix = FileName::new(self.prefix.as_bytes())
            .map_err(|e| format!("shm prefix {:?}: {e:?}", self.prefix))?;
        Ok(cfg)
    }
}

impl Domain {
    /// iceoryx2 creates its per-domain node counter (`/dev/shm/<prefix>…global_mgmt`, 16
    /// bytes) readable and writable by everyone so that several users can share a domain; our
    /// domains are per user, so make it private like every other file. Call after creating a
    /// node. Returns the number of files changed.
    pub fn restrict_files(&self) -> usize {
        let Ok(dir) = std::fs::read_dir("/dev/shm") else { return 0 };
        let mut changed = 0;
        for e in dir.flatten() {
            let name = e.file_name();
            let name = name.to_string_lossy();
            if !(name.starts_with(&self.prefix) && name.ends_with(".global_mgmt")) {
                continue;
            }
            if let Ok(m) = e.metadata() {
                if m.uid() == uid()
                    && m.mode() & 0o077 != 0
                    && std::fs::set_permissions(e.path(), std::fs::Permissions::from_mode(0o600))
                        .is_ok()
                {
                    changed += 1;
                }
            }
        }
        changed
    }
}

/// A fresh server instance id (non-zero): time and pid mixed.
pub fn new_instance_id() -> u64 {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(1);
    let mut x = t ^ ((std::process::id() as u64) << 32) ^ 0x9E37_79B9_7F4A_7C15;
    // splitmix64 finaliser
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (x ^ (x >> 31)) | 1
}

/// A human-readable list of the protocol constants (for `aifm-server --describe`).
pub fn describe() -> String {
    let mut s = String::new();
    let _ = writeln!(s, "protocol v{PROTOCOL_VERSION}, layout {LAYOUT_TAG}");
    let _ = writeln!(
        s,
        "ActHeader {} B, ObsHeader {} B, CtlHeader {} B",
        std::mem::size_of::<ActHeader>(),
        std::mem::size_of::<ObsHeader>(),
        std::mem::size_of::<CtlHeader>()
    );
    let _ = writeln!(s, "{:?}", ObsLayout::new(3, 23));
    let _ = writeln!(s, "{:?}", ResetLayout::new(3, 23));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_sizes_match_the_layout_tag() {
        assert_eq!(std::mem::size_of::<ActHeader>(), 24);
        assert_eq!(std::mem::size_of::<ObsHeader>(), 48);
        assert_eq!(std::mem::size_of::<CtlHeader>(), 32);
        assert_eq!(std::mem::align_of::<ObsHeader>(), 8);
    }

    #[test]
    fn layout_of_the_documented_example() {
        // docs/shm_protocol.md quotes these numbers (n = 3, obs_dim = 23)
        let l = ObsLayout::new(3, 23);
        assert_eq!((l.obs, l.final_obs, l.rewards, l.terms, l.metrics), (0, 320, 640, 704, 896));
        assert_eq!(l.targets, 1280);
        assert_eq!(l.flag_offsets(), [1344, 1408, 1472, 1536, 1600, 1664]);
        assert_eq!(l.total, 1728);
        let one = ObsLayout::new(1, 23);
        assert_eq!((one.targets, one.total), (512, 960));
        let r = ResetLayout::new(3, 23);
        assert_eq!((r.obs, r.targets, r.total), (0, 320, 384));
        assert_eq!(target_key("target_yaw_moment", "N m"), "target_yaw_moment_nm");
        assert_eq!(target_key("target_airspeed", "m/s"), "target_airspeed_m_s");
    }

    #[test]
    fn names_and_run_ids() {
        assert_eq!(service_name("r1", 3, "act"), "aifm/v2/r1/s3/act");
        assert!(valid_run_id("abc-DEF_09"));
        assert!(!valid_run_id("a/b") && !valid_run_id("") && !valid_run_id(&"x".repeat(65)));
        assert_ne!(new_instance_id(), 0);
    }
}
