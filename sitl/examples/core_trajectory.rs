//! Reference trajectories of the pure core for the Python binding's agreement test
//! (python/tests/test_py_fleet.py): N hovering vehicles, a params file applied as `sitl --params`
//! does, vehicle i's gust seed WIND_SEED + SEED + i, and a piecewise-constant 18-column setpoint
//! schedule whose entries are dyadic rationals (so Python builds exactly the same floats).
//!
//! `core_trajectory [--profile ideal|vision|gnss] PARAMS_FILE N SEED SEGMENTS STEPS_PER_SEGMENT DT`
//! gives vehicle i the profile's sensors and EKF seeded SIM_SENS_SEED + SEED + i (with the
//! plant spread SIM_SPREAD from the same seed), as `tiltswarm.Fleet(profile=..., seed=SEED)`
//! and, for SEED 0, `sitl --profile` instance i; then it prints, after every segment, one line per vehicle: `segment vehicle t x y z vx .. alpha3`
//! (the 18 columns of `tiltswarm.Fleet.STATE_COLUMNS`), each f64 in its shortest round-trip form.

use sitl::autopilot::{Config, SensorConfig};
use sitl::core::{Profile, Setpoint, Vehicle};
use std::process::ExitCode;

/// Spawn pose of vehicle i: NED position (m) and yaw (rad).
fn spawn(i: usize) -> ([f64; 3], f64) {
    let f = i as f64;
    ([2.5 * f, -1.5 * f, -2.0 - 0.5 * f], 0.25 * f - 0.5)
}

/// The setpoint of vehicle i in segment s (python/tests/test_py_fleet.py builds the same).
fn setpoint(i: usize, s: usize) -> Setpoint {
    let (p0, _) = spawn(i);
    let m = |a: usize, k: usize| (a % k) as f64;
    Setpoint {
        p_n: [
            p0[0] + 0.5 * m(s + i, 3) - 0.5,
            p0[1] + 0.25 * m(2 * s + i, 5) - 0.5,
            p0[2] - 0.125 * m(s, 4),
        ],
        euler: [
            0.0625 * m(s + i, 3) - 0.0625,
            0.0625 * m(s + 2 * i, 3) - 0.0625,
            0.25 * m(s + i, 7) - 0.75,
        ],
        v_ff_n: [0.125 * m(s + i, 3) - 0.125, 0.0, 0.0625 * m(s, 2)],
        a_ff_n: [0.0, 0.0625 * m(s + i, 2), 0.0],
        euler_rate_ff: [0.0, 0.0, 0.03125 * m(s + i, 3) - 0.03125],
        euler_acc_ff: [0.015625 * m(i, 2), 0.0, 0.0],
    }
}

/// Sensors, estimator and plant spread of vehicle i: the sitl runtime's own
/// `apply_sensors`, with the sensor seed offset by `seed`.
fn apply_sensors(
    v: &mut Vehicle,
    c: &SensorConfig,
    seed: u64,
    i: usize,
) -> Result<(), sitl::core::ParamError> {
    let c = SensorConfig {
        seed: c.seed.wrapping_add(seed),
        ..c.clone()
    };
    sitl::runtime::vehicle::apply_sensors(v, &c, i)
}

fn main() -> ExitCode {
    let mut args: Vec<String> = std::env::args().collect();
    let mut profile = None;
    if args.len() > 2 && args[1] == "--profile" {
        match Profile::parse(&args[2]) {
            Some(p) => profile = Some(p),
            None => {
                eprintln!(
                    "core_trajectory: --profile {}: expected ideal, vision or gnss",
                    args[2]
                );
                return ExitCode::from(2);
            }
        }
        args.drain(1..3);
    }
    if args.len() != 7 {
        eprintln!("usage: core_trajectory [--profile ideal|vision|gnss] PARAMS_FILE N SEED SEGMENTS STEPS_PER_SEGMENT DT");
        return ExitCode::from(2);
    }
    let num = |k: usize| {
        args[k]
            .parse::<usize>()
            .map_err(|e| format!("argument {k} ({}): {e}", args[k]))
    };
    let parsed = (|| -> Result<_, String> {
        let config =
            sitl::runtime::cli::load_params_file(std::path::Path::new(&args[1]), Config::default())
                .map_err(|e| e.0)?;
        let dt = args[6]
            .parse::<f64>()
            .map_err(|e| format!("DT {}: {e}", args[6]))?;
        Ok((config, num(2)?, num(3)? as u64, num(4)?, num(5)?, dt))
    })();
    let (mut config, n, seed, segments, steps, dt) = match parsed {
        Ok(p) => p,
        Err(e) => {
            eprintln!("core_trajectory: {e}");
            return ExitCode::from(2);
        }
    };
    if let Some(p) = profile {
        config.sensors.profile = p;
    }
    let mut fleet = Vec::with_capacity(n);
    for i in 0..n {
        let (p, yaw) = spawn(i);
        let mut v =
            match Vehicle::new_hovering(config.vehicle.clone(), config.gains.clone(), p, yaw) {
                Ok(v) => v,
                Err(e) => {
                    eprintln!("core_trajectory: vehicle {i}: {e}");
                    return ExitCode::from(2);
                }
            };
        let mut wind = config.wind.clone();
        wind.seed = wind.seed.wrapping_add(seed).wrapping_add(i as u64);
        v.set_wind(wind);
        if let Err(e) = apply_sensors(&mut v, &config.sensors, seed, i) {
            eprintln!("core_trajectory: vehicle {i}: sensors: {e}");
            return ExitCode::from(2);
        }
        fleet.push(v);
    }
    let mut out = String::new();
    for s in 0..segments {
        for (i, v) in fleet.iter_mut().enumerate() {
            let sp = setpoint(i, s);
            for _ in 0..steps {
                v.step(dt, &sp);
            }
            let st = v.state();
            out.push_str(&format!("{s} {i} {:?}", st.t));
            for x in [st.p_n, st.v_n, st.euler, st.w_b, st.omega, st.alpha]
                .iter()
                .flatten()
            {
                out.push_str(&format!(" {x:?}"));
            }
            out.push('\n');
        }
    }
    print!("{out}");
    ExitCode::SUCCESS
}
