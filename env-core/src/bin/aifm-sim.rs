//! `aifm-sim`: offline runs of the AIFM model (the seed paper's tethered study).
//!
//! ```text
//! aifm-sim tethered [--offsets=5,0,-5] [--speed 5] [--frequency 4 | --throttle 0.542]
//!                   [--cycles N] [--dt S] [--strips N] [--params FILE] [--csv DIR] [--json]
//! ```
//!
//! Bad arguments print a message and exit with code 2. Defaults are the seed paper's study
//! ([`TetheredStudy::default`]).

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use aifm_core::analysis::tethered::{CycleMeans, TetheredDrive, TetheredSample, TetheredStudy};
use aifm_core::params::Params;
use clap::{Args, Parser, Subcommand};

const SIGNS: &str = "\
Sign conventions (docs/model.md): body frame FLU (x forward, y left, z up).
  offset c > 0: gearbox shifted toward the right wing (larger right amplitude);
  roll  M_x > 0: right wing down;   pitch M_y > 0: nose down;   yaw M_z > 0: nose left;
  lift is normal to the airflow, thrust along the direction of flight (forward +);
  wing angles q4 (right) and q7 (left) are positive tip up; crank angle q1 = 90° starts the
  downstroke. Moments are about the centre of the hinge line.";

#[derive(Parser)]
#[command(name = "aifm-sim", version, about = "Offline runs of the AIFM flapping-wing model")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Tethered test bed: body fixed in a uniform airflow, cycle means per gearbox offset.
    #[command(after_help = SIGNS)]
    Tethered(TetheredArgs),
}

#[derive(Args)]
struct TetheredArgs {
    /// Gearbox offsets [mm], comma separated (within the actuator travel).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true,
          default_values_t = TetheredStudy::default().offsets_mm)]
    offsets: Vec<f64>,
    /// Airflow speed U [m/s] (0 = the paper's bench).
    #[arg(long, default_value_t = TetheredStudy::default().speed)]
    speed: f64,
    /// Pitch of the flapping axis relative to the airflow θ_a [deg].
    #[arg(long, default_value_t = TetheredStudy::default().theta_a_deg)]
    theta_a: f64,
    /// Prescribed constant flapping frequency [Hz] (default 4 unless --throttle is given).
    #[arg(long, conflicts_with = "throttle")]
    frequency: Option<f64>,
    /// Motor throttle (ESC duty) in [0, 1]: the crank is motor driven.
    #[arg(long)]
    throttle: Option<f64>,
    /// Whole crank cycles averaged after the settling time.
    #[arg(long, default_value_t = TetheredStudy::default().cycles)]
    cycles: usize,
    /// Settling time before averaging [s].
    #[arg(long, default_value_t = TetheredStudy::default().settle)]
    settle: f64,
    /// Physics time step [s] (default: the parameter file's numerics.dt).
    #[arg(long)]
    dt: Option<f64>,
    /// Gauss–Legendre strips per wing (default: the parameter file's wing.strips).
    #[arg(long)]
    strips: Option<usize>,
    /// Parameter file (.toml or .json), applied over the "paper" preset.
    #[arg(long)]
    params: Option<PathBuf>,
    /// Parameter preset: paper (default) or free_flight.
    #[arg(long, default_value = "paper")]
    preset: String,
    /// Write one CSV per offset, sampled every 1° of the last cycle (q1 = 90..450°).
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Print a JSON list with one object per offset instead of the table.
    #[arg(long)]
    json: bool,
}

fn fail(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("aifm-sim: error: {msg}");
    ExitCode::from(2)
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    match cli.command {
        Command::Tethered(a) => tethered(a),
    }
}

fn load_params(a: &TetheredArgs) -> Result<Params, String> {
    let mut p = Params::preset(&a.preset).map_err(|e| e.to_string())?;
    if let Some(path) = &a.params {
        p = p.overlay_file(path).map_err(|e| e.to_string())?;
    }
    if let Some(dt) = a.dt {
        p.numerics.dt = dt;
    }
    if let Some(n) = a.strips {
        p.wing.strips = n;
    }
    p.validate().map_err(|e| e.to_string())?;
    Ok(p)
}

fn tethered(a: TetheredArgs) -> ExitCode {
    let p = match load_params(&a) {
        Ok(p) => p,
        Err(e) => return fail(e),
    };
    let drive = match (a.frequency, a.throttle) {
        (_, Some(u)) => TetheredDrive::Throttle(u),
        (Some(f), None) => TetheredDrive::Frequency(f),
        (None, None) => TetheredStudy::default().drive,
    };
    let study = TetheredStudy {
        offsets_mm: a.offsets.clone(),
        speed: a.speed,
        theta_a_deg: a.theta_a,
        drive,
        cycles: a.cycles,
        settle: a.settle,
    };
    let results = match study.run(&p) {
        Ok(r) => r,
        Err(e) => return fail(e),
    };
    if let Some(dir) = &a.csv {
        for r in &results {
            if let Err(e) = write_csv(dir, r.offset_mm, &r.samples) {
                return fail(format!("cannot write CSV to {}: {e}", dir.display()));
            }
        }
    }
    let means: Vec<CycleMeans> = results.into_iter().map(|r| r.means).collect();
    let mut out = std::io::stdout().lock();
    if a.json {
        let _ = writeln!(out, "{}", serde_json::to_string_pretty(&means).unwrap_or_default());
    } else {
        print_table(&mut out, &a, drive, &means);
    }
    ExitCode::SUCCESS
}

fn print_table(out: &mut impl Write, a: &TetheredArgs, drive: TetheredDrive, r: &[CycleMeans]) {
    let d = match drive {
        TetheredDrive::Throttle(u) => format!("motor at throttle {u}"),
        TetheredDrive::Frequency(f) => format!("constant crank speed {f} Hz"),
    };
    let _ = writeln!(
        out,
        "Tethered AIFM, U = {} m/s, θa = {}°, {d}; means over {} cycles",
        a.speed, a.theta_a, a.cycles
    );
    let _ = writeln!(
        out,
        "{:>6} {:>6} {:>6} | {:>7} {:>7} {:>7} | {:>6} {:>6} {:>6} | {:>10} {:>10} {:>10} | {:>6} {:>9} {:>9} {:>6} {:>6} {:>5}",
        "c[mm]", "ΦR[°]", "ΦL[°]", "L_R[N]", "L_L[N]", "L[N]", "T_R", "T_L", "T[mN]",
        "Mx[Nm]", "My[Nm]", "Mz[Nm]", "f[Hz]", "τpk[Nm]", "τm[Nm]", "i[A]", "P[W]", "sep"
    );
    for m in r {
        let _ = writeln!(
            out,
            "{:>+6.1} {:>6.2} {:>6.2} | {:>7.4} {:>7.4} {:>7.4} | {:>6.2} {:>6.2} {:>6.2} | {:>+10.3e} {:>+10.3e} {:>+10.3e} | {:>6.3} {:>9.3e} {:>9.3e} {:>6.3} {:>6.3} {:>5.3}",
            m.offset_mm,
            m.amplitude_right_deg,
            m.amplitude_left_deg,
            m.lift_right_n,
            m.lift_left_n,
            m.lift_n(),
            m.thrust_right_n * 1e3,
            m.thrust_left_n * 1e3,
            m.thrust_n() * 1e3,
            m.roll_moment_nm,
            m.pitch_moment_nm,
            m.yaw_moment_nm,
            m.frequency_hz,
            m.crank_torque_peak_nm,
            m.crank_torque_mean_nm,
            m.current_mean_a,
            m.power_w,
            m.separated_fraction
        );
    }
}

fn write_csv(dir: &std::path::Path, c_mm: f64, s: &[TetheredSample]) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let path = dir.join(format!("tethered_c{c_mm:+.1}mm.csv"));
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        f,
        "crank_deg,t_s,q4_deg,q7_deg,q4_rate_rad_s,q7_rate_rad_s,crank_rate_rad_s,lift_right_n,lift_left_n,thrust_right_n,thrust_left_n,roll_moment_nm,pitch_moment_nm,yaw_moment_nm,crank_torque_nm,current_a,separated_fraction"
    )?;
    let q0 = s.first().map(|x| x.q1).unwrap_or(0.0);
    for x in s {
        writeln!(
            f,
            "{:.1},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.8e},{:.8e},{:.8e},{:.8e},{:.8e},{:.8e},{:.8e},{:.8e},{:.8e},{:.5}",
            90.0 + (x.q1 - q0).to_degrees(),
            x.t,
            x.q4.to_degrees(),
            x.q7.to_degrees(),
            x.q4_rate,
            x.q7_rate,
            x.q1_rate,
            x.lift[0],
            x.lift[1],
            x.thrust[0],
            x.thrust[1],
            x.moment[0],
            x.moment[1],
            x.moment[2],
            x.crank_torque,
            x.current,
            x.separated_fraction
        )?;
    }
    f.flush()
}
