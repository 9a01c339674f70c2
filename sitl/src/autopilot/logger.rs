//! The flight logger (PX4's `logger` module): which topics a vehicle's ULog holds, their shapes,
//! and at what rates they are sampled, built into [`proto::ulog`] messages. Pure: it takes sim
//! time and the vehicle's state in a [`LogInput`] and appends bytes to its encoder; the runtime
//! owns the file.
//!
//! As PX4, the vehicle topics (vehicle_local_position, vehicle_attitude, vehicle_angular_velocity,
//! vehicle_gps_position, vehicle_global_position) hold what the vehicle reports, the estimate
//! ([`Vehicle::measured`], identical to the truth with the `ideal` profile), the same values
//! telemetry sends; the plant's truth goes to PX4 SITL's `vehicle_local_position_groundtruth` and
//! `vehicle_attitude_groundtruth`, and a profile with an estimator adds `estimator_status`.
//!
//! Topics are named and shaped like PX4's uORB messages (a subset of each message's fields, same
//! names, types and units; timestamps are sim time in µs, the vehicle's boot clock), so Flight
//! Review, PlotJuggler and scripts written for PX4 logs find them where they expect. Two topics
//! are this vehicle's own: `tiltrotor_smc` (the six sliding surfaces of Section III-C) and
//! `tiltrotor_allocation` (U demanded and achieved, the six actuator commands and states,
//! saturation). STATUSTEXT events are logged strings; PARAM_SET changes are parameter messages.

use super::{Autopilot, ParamTable};
use crate::core::smc::{sliding_surfaces, SmcInput};
use crate::core::Vehicle;
use proto::types::{px4_auto_sub, px4_main, ParamValue};
use proto::ulog::{
    Field, FieldType as T, Format, InfoValue, MsgId, Record, UlogEncoder, UlogError,
};

const fn s(ty: T, name: &'static str) -> Field {
    Field::scalar(ty, name)
}
const fn a(ty: T, n: usize, name: &'static str) -> Field {
    Field::array(ty, n, name)
}
const TS: Field = s(T::U64, "timestamp");
const TS_SAMPLE: Field = s(T::U64, "timestamp_sample");

/// PX4 `VehicleLocalPosition.msg` (the fields this vehicle has).
pub const VEHICLE_LOCAL_POSITION: Format = Format {
    name: "vehicle_local_position",
    fields: &[
        TS,
        TS_SAMPLE,
        s(T::U64, "ref_timestamp"),
        s(T::F64, "ref_lat"),
        s(T::F64, "ref_lon"),
        s(T::F32, "x"),
        s(T::F32, "y"),
        s(T::F32, "z"),
        s(T::F32, "vx"),
        s(T::F32, "vy"),
        s(T::F32, "vz"),
        s(T::F32, "z_deriv"),
        s(T::F32, "ax"),
        s(T::F32, "ay"),
        s(T::F32, "az"),
        s(T::F32, "heading"),
        s(T::F32, "ref_alt"),
        s(T::F32, "dist_bottom"),
        s(T::F32, "eph"),
        s(T::F32, "epv"),
        s(T::F32, "evh"),
        s(T::F32, "evv"),
        s(T::Bool, "xy_valid"),
        s(T::Bool, "z_valid"),
        s(T::Bool, "v_xy_valid"),
        s(T::Bool, "v_z_valid"),
        s(T::Bool, "xy_global"),
        s(T::Bool, "z_global"),
        s(T::Bool, "dist_bottom_valid"),
        s(T::Bool, "heading_good_for_control"),
    ],
};

/// PX4 `VehicleAttitude.msg`: q is body FRD -> NED (w, x, y, z).
pub const VEHICLE_ATTITUDE: Format = Format {
    name: "vehicle_attitude",
    fields: ATTITUDE_FIELDS,
};
const ATTITUDE_FIELDS: &[Field] = &[
    TS,
    TS_SAMPLE,
    a(T::F32, 4, "q"),
    a(T::F32, 4, "delta_q_reset"),
    s(T::U8, "quat_reset_counter"),
];

/// PX4 SITL's truth of vehicle_local_position (same format): the plant state.
pub const VEHICLE_LOCAL_POSITION_GROUNDTRUTH: Format = Format {
    name: "vehicle_local_position_groundtruth",
    fields: VEHICLE_LOCAL_POSITION.fields,
};

/// PX4 SITL's truth of vehicle_attitude (same format): the plant attitude.
pub const VEHICLE_ATTITUDE_GROUNDTRUTH: Format = Format {
    name: "vehicle_attitude_groundtruth",
    fields: ATTITUDE_FIELDS,
};

/// PX4 `EstimatorStatus.msg` (the fields this estimator has), from [`Vehicle::estimator_status`];
/// logged only with a profile that has an estimator. Test ratios are innovation^2 / (gate^2 *
/// innovation variance), > 1 rejected; pos_test_ratio is the position source's horizontal ratio,
/// hgt_test_ratio the height sources' in use (baro and the position source's height).
/// solution_status_flags are the MAVLink ESTIMATOR_STATUS flags telemetry sends.
/// control_mode_flags: bit 0 tilt aligned, 1 yaw aligned (both while healthy), 2 GPS
/// (gnss profile) or 12 external-vision position (vision profile) while position-aided.
/// innovation_check_flags: bit 2 (pos_ne) / 3 (pos_d) when the last horizontal / height ratio
/// was > 1.
/// health_flags / timeout_flags: bit 0 vel, 1 pos, 2 hgt passing / timed out (not aided within
/// EKF2_NOAID_TOUT). filter_fault_flags is non-zero (bit 0) when a state or covariance entry is
/// not finite or the covariance left its bounds. reset_count_pos_ne counts position resets to
/// the measurement (wrapping as PX4's u8).
pub const ESTIMATOR_STATUS: Format = Format {
    name: "estimator_status",
    fields: &[
        TS,
        TS_SAMPLE,
        s(T::U64, "control_mode_flags"),
        s(T::U32, "filter_fault_flags"),
        s(T::F32, "pos_horiz_accuracy"),
        s(T::F32, "pos_vert_accuracy"),
        s(T::U16, "innovation_check_flags"),
        s(T::F32, "mag_test_ratio"),
        s(T::F32, "vel_test_ratio"),
        s(T::F32, "pos_test_ratio"),
        s(T::F32, "hgt_test_ratio"),
        s(T::U16, "solution_status_flags"),
        s(T::U8, "reset_count_pos_ne"),
        s(T::U8, "health_flags"),
        s(T::U8, "timeout_flags"),
    ],
};

/// PX4 `VehicleAngularVelocity.msg`: body rates, rad/s.
pub const VEHICLE_ANGULAR_VELOCITY: Format = Format {
    name: "vehicle_angular_velocity",
    fields: &[TS, TS_SAMPLE, a(T::F32, 3, "xyz")],
};

/// PX4 `VehicleLocalPositionSetpoint.msg`: the active x_d, y_d, z_d, psi_d with feed-forward.
pub const VEHICLE_LOCAL_POSITION_SETPOINT: Format = Format {
    name: "vehicle_local_position_setpoint",
    fields: &[
        TS,
        s(T::F32, "x"),
        s(T::F32, "y"),
        s(T::F32, "z"),
        s(T::F32, "vx"),
        s(T::F32, "vy"),
        s(T::F32, "vz"),
        a(T::F32, 3, "acceleration"),
        s(T::F32, "yaw"),
        s(T::F32, "yawspeed"),
    ],
};

/// PX4 `VehicleAttitudeSetpoint.msg`: q_d from phi_d, theta_d, psi_d; thrust_body is the SMC's
/// body force over the vehicle's total maximum thrust (3 k_t omega_max^2).
pub const VEHICLE_ATTITUDE_SETPOINT: Format = Format {
    name: "vehicle_attitude_setpoint",
    fields: &[
        TS,
        a(T::F32, 4, "q_d"),
        a(T::F32, 3, "thrust_body"),
        s(T::F32, "yaw_sp_move_rate"),
    ],
};

/// PX4 `ActuatorMotors.msg`: control[0..3] = commanded omega / omega_max in [0, 1], NaN unused.
pub const ACTUATOR_MOTORS: Format = Format {
    name: "actuator_motors",
    fields: &[
        TS,
        TS_SAMPLE,
        a(T::F32, 12, "control"),
        s(T::U16, "reversible_flags"),
    ],
};

/// PX4 `ActuatorServos.msg`: control[0..3] = commanded tilt / tilt_max in [-1, 1], NaN unused.
pub const ACTUATOR_SERVOS: Format = Format {
    name: "actuator_servos",
    fields: &[TS, TS_SAMPLE, a(T::F32, 8, "control")],
};

/// PX4 `ActuatorOutputs.msg`: the PWM values SERVO_OUTPUT_RAW reports (motors 1000..2000 µs from
/// the motor speeds, servos 1500 +- 500 µs from the tilt states), six outputs.
pub const ACTUATOR_OUTPUTS: Format = Format {
    name: "actuator_outputs",
    fields: &[TS, s(T::U32, "noutputs"), a(T::F32, 16, "output")],
};

/// PX4 `VehicleStatus.msg` (arming, nav_state, failsafe, identity).
pub const VEHICLE_STATUS: Format = Format {
    name: "vehicle_status",
    fields: &[
        TS,
        s(T::U64, "armed_time"),
        s(T::U64, "takeoff_time"),
        s(T::U64, "nav_state_timestamp"),
        s(T::U8, "arming_state"),
        s(T::U8, "nav_state"),
        s(T::U8, "nav_state_user_intention"),
        s(T::U8, "vehicle_type"),
        s(T::U8, "system_type"),
        s(T::U8, "system_id"),
        s(T::U8, "component_id"),
        s(T::Bool, "failsafe"),
        s(T::Bool, "gcs_connection_lost"),
        s(T::Bool, "pre_flight_checks_pass"),
        s(T::Bool, "is_vtol"),
    ],
};

/// PX4 `VehicleLandDetected.msg`.
pub const VEHICLE_LAND_DETECTED: Format = Format {
    name: "vehicle_land_detected",
    fields: &[
        TS,
        s(T::Bool, "freefall"),
        s(T::Bool, "ground_contact"),
        s(T::Bool, "maybe_landed"),
        s(T::Bool, "landed"),
    ],
};

/// PX4 `SensorGps.msg` as logged under `vehicle_gps_position`; time_utc_usec is the wall clock of
/// the sample (the start wall time + sim time, as the tlog's record timestamps). `lat`, `lon`
/// (1e-7 deg) and `alt` (mm) are the same position in the integer fields of PX4 before 1.14,
/// which Flight Review's map still reads when present.
pub const VEHICLE_GPS_POSITION: Format = Format {
    name: "vehicle_gps_position",
    fields: &[
        TS,
        TS_SAMPLE,
        s(T::U64, "time_utc_usec"),
        s(T::F64, "latitude_deg"),
        s(T::F64, "longitude_deg"),
        s(T::F64, "altitude_msl_m"),
        s(T::F64, "altitude_ellipsoid_m"),
        s(T::I32, "lat"),
        s(T::I32, "lon"),
        s(T::I32, "alt"),
        s(T::F32, "eph"),
        s(T::F32, "epv"),
        s(T::F32, "vel_m_s"),
        s(T::F32, "vel_n_m_s"),
        s(T::F32, "vel_e_m_s"),
        s(T::F32, "vel_d_m_s"),
        s(T::F32, "cog_rad"),
        s(T::U32, "device_id"),
        s(T::U8, "fix_type"),
        s(T::U8, "satellites_used"),
        s(T::Bool, "vel_ned_valid"),
    ],
};

/// PX4 `VehicleGlobalPosition.msg`.
pub const VEHICLE_GLOBAL_POSITION: Format = Format {
    name: "vehicle_global_position",
    fields: &[
        TS,
        TS_SAMPLE,
        s(T::F64, "lat"),
        s(T::F64, "lon"),
        s(T::F32, "alt"),
        s(T::F32, "eph"),
        s(T::F32, "epv"),
        s(T::Bool, "lat_lon_valid"),
        s(T::Bool, "alt_valid"),
    ],
};

/// PX4 `BatteryStatus.msg` (remaining is a fraction 0..1, as PX4).
pub const BATTERY_STATUS: Format = Format {
    name: "battery_status",
    fields: &[
        TS,
        s(T::F32, "voltage_v"),
        s(T::F32, "current_a"),
        s(T::F32, "discharged_mah"),
        s(T::F32, "remaining"),
        s(T::Bool, "connected"),
        s(T::U8, "cell_count"),
    ],
};

/// PX4 `HomePosition.msg`.
pub const HOME_POSITION: Format = Format {
    name: "home_position",
    fields: &[
        TS,
        s(T::F64, "lat"),
        s(T::F64, "lon"),
        s(T::F32, "alt"),
        s(T::F32, "x"),
        s(T::F32, "y"),
        s(T::F32, "z"),
        s(T::F32, "yaw"),
        s(T::Bool, "valid_alt"),
        s(T::Bool, "valid_hpos"),
        s(T::Bool, "valid_lpos"),
    ],
};

/// This vehicle's inner loop (Section III-C): per axis x, y, z, roll, pitch, yaw the tracking
/// error e, its rate e', the sliding surface s = e' + lambda e and the reaching term sat(s/phi)
/// (|sat| < 1: inside the boundary layer), at the logged state against the setpoint the SMC
/// tracked; literal_fallback is the Literal law's singularity guard.
pub const TILTROTOR_SMC: Format = Format {
    name: "tiltrotor_smc",
    fields: &[
        TS,
        a(T::F32, 6, "e"),
        a(T::F32, 6, "e_dot"),
        a(T::F32, 6, "s"),
        a(T::F32, 6, "sat"),
        s(T::Bool, "literal_fallback"),
    ],
};

/// This vehicle's allocation (Omega = M^-1 U (4), then per rotor omega and alpha): the wrench
/// asked and achieved ([f_x, f_y, f_z, tau_x, tau_y, tau_z], body FRD, N and N m), the six
/// commands after limits and the six actuator states (rad/s, rad), which limit the unscaled
/// demand violated ([omega1..3, alpha1..3]) and the fraction of the demand kept.
pub const TILTROTOR_ALLOCATION: Format = Format {
    name: "tiltrotor_allocation",
    fields: &[
        TS,
        a(T::F32, 6, "u_demanded"),
        a(T::F32, 6, "u_achieved"),
        a(T::F32, 3, "omega_cmd"),
        a(T::F32, 3, "alpha_cmd"),
        a(T::F32, 3, "omega"),
        a(T::F32, 3, "alpha"),
        s(T::F32, "achieved_fraction"),
        a(T::Bool, 6, "saturated"),
        s(T::Bool, "any_saturated"),
    ],
};

/// PX4 `ControlAllocatorStatus.msg` from the allocation: unallocated = demanded - achieved, in
/// N (thrust) and N m (torque), body FRD (PX4 normalises them; this vehicle's wrench is physical);
/// actuator_saturation[0..3] motors, [3..6] tilt servos, non-zero where [`Allocation::saturated`]
/// is (the unscaled demand violated a limit): 2 upper (motor at omega_max, tilt command > 0), -2
/// lower. The kept command may lie inside the limit once the horizontal force was scaled.
///
/// [`Allocation::saturated`]: crate::core::Allocation::saturated
pub const CONTROL_ALLOCATOR_STATUS: Format = Format {
    name: "control_allocator_status",
    fields: &[
        TS,
        a(T::F32, 3, "unallocated_torque"),
        a(T::F32, 3, "unallocated_thrust"),
        a(T::I8, 16, "actuator_saturation"),
        s(T::U16, "handled_motor_failure_mask"),
        s(T::U16, "motor_stop_mask"),
        s(T::Bool, "torque_setpoint_achieved"),
        s(T::Bool, "thrust_setpoint_achieved"),
    ],
};

/// PX4 `MissionResult.msg`: the mission's progress (AUTO.MISSION), logged with the status topics
/// and at once when an item is reached or the current item changes.
pub const MISSION_RESULT: Format = Format {
    name: "mission_result",
    fields: &[
        TS,
        s(T::I32, "seq_reached"),
        s(T::U16, "seq_current"),
        s(T::U16, "seq_total"),
        s(T::Bool, "valid"),
        s(T::Bool, "finished"),
        s(T::Bool, "failure"),
    ],
};

/// Every topic, in subscription (msg_id) order.
pub const TOPICS: [Format; 21] = [
    VEHICLE_LOCAL_POSITION,
    VEHICLE_ATTITUDE,
    VEHICLE_ANGULAR_VELOCITY,
    VEHICLE_LOCAL_POSITION_SETPOINT,
    VEHICLE_ATTITUDE_SETPOINT,
    ACTUATOR_MOTORS,
    ACTUATOR_SERVOS,
    ACTUATOR_OUTPUTS,
    VEHICLE_STATUS,
    VEHICLE_LAND_DETECTED,
    VEHICLE_GPS_POSITION,
    VEHICLE_GLOBAL_POSITION,
    BATTERY_STATUS,
    HOME_POSITION,
    TILTROTOR_SMC,
    TILTROTOR_ALLOCATION,
    CONTROL_ALLOCATOR_STATUS,
    MISSION_RESULT,
    VEHICLE_LOCAL_POSITION_GROUNDTRUTH,
    VEHICLE_ATTITUDE_GROUNDTRUTH,
    ESTIMATOR_STATUS,
];

/// Sampling rates (sim time), SDLOG-profile-like: the control topics fast, status slow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogProfile {
    /// Position, attitude, rates, setpoints, actuators, SMC and allocation (Hz). The default 50
    /// equals LOCAL_POSITION_NED's default stream rate, so both sample the same physics steps.
    pub fast_hz: f64,
    /// GPS and global position (Hz).
    pub gps_hz: f64,
    /// Status, land detector, battery, home (Hz); vehicle_status also on every change of
    /// arming, mode or failsafe.
    pub status_hz: f64,
}

impl Default for LogProfile {
    fn default() -> Self {
        LogProfile {
            fast_hz: 50.0,
            gps_hz: 10.0,
            status_hz: 2.0,
        }
    }
}

/// A periodic sample: due times advance by whole intervals from the start, with the same
/// arithmetic as the telemetry [`super::RateScheduler`], so equal rates fall on the same steps.
#[derive(Debug, Clone, Copy)]
struct Every {
    interval: f64,
    next: f64,
}

impl Every {
    fn new(hz: f64, start: f64) -> Every {
        Every {
            interval: 1.0 / hz,
            next: start,
        }
    }

    fn due(&mut self, t: f64) -> bool {
        if t < self.next {
            return false;
        }
        self.next += self.interval;
        if self.next <= t {
            self.next = t + self.interval;
        }
        true
    }
}

/// Identity written as ULog info messages.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogIdentity {
    /// MAVLink system id of the vehicle.
    pub sys_id: u8,
    /// The wall clock of sim time 0 (Unix µs).
    pub unix_start_us: u64,
}

/// What the runtime measures that the logger needs besides the vehicle and autopilot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogInput {
    /// Sim time of the state (s).
    pub t: f64,
    /// Wall clock of `t` (Unix µs).
    pub unix_us: u64,
    /// Geodetic position: lat, lon (deg), altitude AMSL (m).
    pub global: [f64; 3],
    /// Geodetic origin of the local frame (lat, lon, alt AMSL at z = 0).
    pub origin: [f64; 3],
    /// Battery voltage (V).
    pub battery_v: f64,
    /// Battery current (A).
    pub battery_a: f64,
    /// Charge used (mAh).
    pub discharged_mah: f64,
    /// Fraction 0..1.
    pub battery_remaining: f64,
}

/// Which subscription each topic got (index = position in [`TOPICS`]).
const LPOS: usize = 0;
const ATT: usize = 1;
const RATES: usize = 2;
const LPOS_SP: usize = 3;
const ATT_SP: usize = 4;
const MOTORS: usize = 5;
const SERVOS: usize = 6;
const OUTPUTS: usize = 7;
const STATUS: usize = 8;
const LAND: usize = 9;
const GPS: usize = 10;
const GPOS: usize = 11;
const BATTERY: usize = 12;
const HOME: usize = 13;
const SMC: usize = 14;
const ALLOC: usize = 15;
const ALLOC_STATUS: usize = 16;
const MISSION: usize = 17;
const LPOS_GT: usize = 18;
const ATT_GT: usize = 19;
const EST: usize = 20;

/// PX4 nav_state of a PX4 (main, sub) mode (VehicleStatus NAVIGATION_STATE_*).
pub fn nav_state(main: u8, sub: u8) -> u8 {
    match (main, sub) {
        (px4_main::MANUAL, _) => 0,
        (px4_main::ALTCTL, _) => 1,
        (px4_main::POSCTL, _) => 2,
        (px4_main::AUTO, px4_auto_sub::MISSION) => 3,
        (px4_main::AUTO, px4_auto_sub::LOITER) => 4,
        (px4_main::AUTO, px4_auto_sub::RTL) => 5,
        (px4_main::ACRO, _) => 10,
        (px4_main::OFFBOARD, _) => 14,
        (px4_main::STABILIZED, _) => 15,
        (px4_main::AUTO, px4_auto_sub::TAKEOFF) => 17,
        (px4_main::AUTO, px4_auto_sub::LAND) => 18,
        _ => 31, // NAVIGATION_STATE_MAX: a mode PX4 has no state for
    }
}

fn us(t: f64) -> u64 {
    (t * 1e6).max(0.0) as u64
}

/// One vehicle's ULog: the encoder and the sampling state.
#[derive(Debug, Clone)]
pub struct FlightLogger {
    enc: UlogEncoder,
    ids: [MsgId; TOPICS.len()],
    fast: Every,
    gps: Every,
    slow: Every,
    sync: Every,
    rec: Record,
    /// (armed, nav_state, failsafe) at the last vehicle_status sample.
    last_status: Option<(bool, u8, bool)>,
    armed_since: Option<u64>,
    takeoff_at: Option<u64>,
    nav_state_since: u64,
    /// Last MISSION_ITEM_REACHED seq (-1: none yet).
    seq_reached: i32,
    /// Samples the encoder refused (a format/record mismatch: a bug, counted rather than fatal).
    pub errors: u64,
}

impl FlightLogger {
    /// The definitions section (formats, info, every parameter of `params`) and one
    /// subscription per topic, at sim time `t0`.
    ///
    /// # Errors
    /// An encoder refusal (only for a malformed topic table or parameter name).
    pub fn new(
        id: &LogIdentity,
        params: &ParamTable,
        profile: LogProfile,
        t0: f64,
    ) -> Result<FlightLogger, UlogError> {
        let mut enc = UlogEncoder::new(us(t0));
        let mut fids = Vec::with_capacity(TOPICS.len());
        for f in &TOPICS {
            fids.push(enc.define(f)?);
        }
        let version = env!("CARGO_PKG_VERSION");
        enc.info("sys_name", InfoValue::Str("tiltswarm"))?;
        enc.info("ver_hw", InfoValue::Str("TILTSWARM_SITL"))?;
        enc.info("ver_sw", InfoValue::Str(version))?;
        enc.info("ver_sw_release", InfoValue::U32(release_word(version)))?;
        enc.info("sys_os_name", InfoValue::Str(std::env::consts::OS))?;
        enc.info("sys_toolchain", InfoValue::Str("rustc"))?;
        enc.info(
            "sys_uuid",
            InfoValue::Str(&format!("tiltswarm-sysid-{}", id.sys_id)),
        )?;
        enc.info("time_ref_utc", InfoValue::I32(0))?;
        enc.info("start_time_utc_usec", InfoValue::U64(id.unix_start_us))?;
        for i in 0..params.len() {
            if let Some((name, value)) = params.get(i) {
                enc.param(name, value)?;
            }
        }
        let mut ids = [MsgId(0); TOPICS.len()];
        for (k, f) in fids.into_iter().enumerate() {
            ids[k] = enc.subscribe(f, 0)?;
        }
        Ok(FlightLogger {
            enc,
            ids,
            fast: Every::new(profile.fast_hz, t0),
            gps: Every::new(profile.gps_hz, t0),
            slow: Every::new(profile.status_hz, t0),
            sync: Every::new(1.0, t0),
            rec: Record::new(),
            last_status: None,
            armed_since: None,
            takeoff_at: None,
            nav_state_since: us(t0),
            seq_reached: -1,
            errors: 0,
        })
    }

    /// The encoder (its pending bytes go to the file).
    pub fn encoder_mut(&mut self) -> &mut UlogEncoder {
        &mut self.enc
    }

    /// A logged string (a STATUSTEXT event), MAV_SEVERITY `severity`.
    pub fn log_text(&mut self, t: f64, severity: u8, text: &str) {
        self.enc.log(severity, us(t), text);
    }

    /// A parameter change during the flight.
    pub fn param_changed(&mut self, name: &str, value: ParamValue) {
        if self.enc.param(name, value).is_err() {
            self.errors += 1;
        }
    }

    /// Mission progress changed (an item reached: `reached`, or the current item): a
    /// mission_result sample now.
    pub fn mission_changed(&mut self, t: f64, reached: Option<u16>, ap: &Autopilot) {
        if let Some(seq) = reached {
            self.seq_reached = i32::from(seq);
        }
        self.mission(us(t), ap);
    }

    fn mission(&mut self, ts: u64, ap: &Autopilot) {
        let (seq, total, state) = ap.commander().mission_current();
        let finished = state == super::mission::mission_state::COMPLETE;
        self.rec
            .clear()
            .u64(ts)
            .i32(self.seq_reached)
            .u16(seq)
            .u16(total)
            .bool(total > 0)
            .bool(finished)
            .bool(false);
        self.emit(MISSION);
    }

    fn emit(&mut self, topic: usize) {
        if self.enc.data(self.ids[topic], self.rec.bytes()).is_err() {
            self.errors += 1;
        }
    }

    /// Samples every topic that is due at `x.t` (call after each physics step).
    pub fn log(&mut self, x: &LogInput, vehicle: &Vehicle, ap: &Autopilot) {
        let t = x.t;
        let ts = us(t);
        let c = ap.commander();
        let armed = c.armed();
        let (main, sub) = c.mode().px4_main_sub();
        let nav = nav_state(main, sub);
        let failsafe = c.failsafe_active();
        if armed && self.armed_since.is_none() {
            self.armed_since = Some(ts);
        } else if !armed {
            self.armed_since = None;
            self.takeoff_at = None;
        }
        if armed && !c.landed() && self.takeoff_at.is_none() {
            self.takeoff_at = Some(ts);
        }
        let changed = self
            .last_status
            .is_some_and(|(a, n, f)| (a, n, f) != (armed, nav, failsafe));
        if self.last_status.is_some_and(|(_, n, _)| n != nav) {
            self.nav_state_since = ts;
        }
        // The first call is always due (the schedule starts at t0), so last_status is set there.
        if self.slow.due(t) || changed {
            self.last_status = Some((armed, nav, failsafe));
            self.status(ts, x, armed, nav, failsafe, ap);
        }
        if self.fast.due(t) {
            self.fast_topics(ts, x, vehicle, ap);
        }
        if self.gps.due(t) {
            self.gps_topics(ts, x, vehicle);
        }
        if self.sync.due(t) {
            self.enc.sync();
        }
    }

    fn status(
        &mut self,
        ts: u64,
        x: &LogInput,
        armed: bool,
        nav: u8,
        failsafe: bool,
        ap: &Autopilot,
    ) {
        let c = ap.commander();
        let cfg = ap.config();
        let preflight = ParamTable::validate_config(cfg).is_ok() && cfg.vehicle.can_hover();
        self.rec
            .clear()
            .u64(ts)
            .u64(self.armed_since.unwrap_or(0))
            .u64(self.takeoff_at.unwrap_or(0));
        self.rec
            .u64(self.nav_state_since)
            .u8(if armed { 2 } else { 1 })
            .u8(nav)
            .u8(nav);
        // VEHICLE_TYPE_ROTARY_WING, MAV_TYPE_TRICOPTER, compid 1.
        self.rec.u8(1).u8(15).u8(cfg.ap.sys_id).u8(1);
        self.rec
            .bool(failsafe)
            .bool(c.data_link_lost())
            .bool(preflight)
            .bool(false);
        self.emit(STATUS);
        // Land detector: landed implies ground contact; maybe_landed is the same debounced
        // verdict (this detector has one stage).
        let landed = c.landed();
        self.rec
            .clear()
            .u64(ts)
            .bool(false)
            .bool(landed)
            .bool(landed)
            .bool(landed);
        self.emit(LAND);
        self.rec
            .clear()
            .u64(ts)
            .f32(x.battery_v)
            .f32(x.battery_a)
            .f32(x.discharged_mah)
            .f32(x.battery_remaining);
        self.rec.bool(true).u8(4);
        self.emit(BATTERY);
        let h = c.home();
        self.rec
            .clear()
            .u64(ts)
            .f64(h.lat_deg)
            .f64(h.lon_deg)
            .f32(h.alt_amsl_m);
        self.rec
            .f32s(&h.p_n)
            .f32(h.yaw)
            .bool(true)
            .bool(true)
            .bool(true);
        self.emit(HOME);
        self.mission(ts, ap);
    }

    /// One vehicle_local_position record of `st` (the estimate or the truth) into `self.rec`.
    fn local_position(&mut self, ts: u64, x: &LogInput, st: &crate::core::VehicleState) {
        let r = &mut self.rec;
        r.clear()
            .u64(ts)
            .u64(ts)
            .u64(0)
            .f64(x.origin[0])
            .f64(x.origin[1]);
        r.f32s(&st.p_n)
            .f32s(&st.v_n)
            .f32(st.v_n[2])
            .f32s(&st.a_n)
            .f32(st.euler[2]);
        r.f32(x.origin[2])
            .f32(-st.p_n[2])
            .f32(0.0)
            .f32(0.0)
            .f32(0.0)
            .f32(0.0);
        r.bools(&[true, true, true, true, true, true, true, true]);
    }

    fn fast_topics(&mut self, ts: u64, x: &LogInput, vehicle: &Vehicle, ap: &Autopilot) {
        let st = vehicle.state();
        let m = vehicle.measured();
        let p = vehicle.params();
        // What telemetry reports (LOCAL_POSITION_NED, ATTITUDE, ATTITUDE_QUATERNION): the estimate.
        self.local_position(ts, x, m);
        self.emit(LPOS);
        let q = vehicle.measured_quaternion();
        self.rec
            .clear()
            .u64(ts)
            .u64(ts)
            .f32s(&q)
            .f32s(&[0.0; 4])
            .u8(0);
        self.emit(ATT);
        self.rec.clear().u64(ts).u64(ts).f32s(&m.w_b);
        self.emit(RATES);
        self.local_position(ts, x, st);
        self.emit(LPOS_GT);
        let q = vehicle.quaternion();
        self.rec
            .clear()
            .u64(ts)
            .u64(ts)
            .f32s(&q)
            .f32s(&[0.0; 4])
            .u8(0);
        self.emit(ATT_GT);
        self.estimator(ts, vehicle);
        let tg = ap.commander().target();
        self.rec
            .clear()
            .u64(ts)
            .f32s(&tg.p_n)
            .f32s(&tg.v_ff_n)
            .f32s(&tg.a_ff_n)
            .f32(tg.euler[2])
            .f32(tg.euler_rate_ff[2]);
        self.emit(LPOS_SP);
        let al = vehicle.allocation();
        let t_max = (3.0 * p.k_t * p.omega_max * p.omega_max).max(1e-9);
        let q_d = crate::core::model::quat_from_euler(tg.euler);
        self.rec.clear().u64(ts).f32s(&q_d).f32s(&[
            al.u_demanded[0] / t_max,
            al.u_demanded[1] / t_max,
            al.u_demanded[2] / t_max,
        ]);
        self.rec.f32(tg.euler_rate_ff[2]);
        self.emit(ATT_SP);
        let wmax = p.omega_max.max(1.0);
        let tmax = p.tilt_max.max(1e-3);
        let mut motors = [f64::NAN; 12];
        let mut servos = [f64::NAN; 8];
        for i in 0..3 {
            motors[i] = al.omega_cmd[i] / wmax;
            servos[i] = al.alpha_cmd[i] / tmax;
        }
        self.rec.clear().u64(ts).u64(ts).f32s(&motors).u16(0);
        self.emit(MOTORS);
        self.rec.clear().u64(ts).u64(ts).f32s(&servos);
        self.emit(SERVOS);
        let mut out = [0.0; 16];
        for i in 0..3 {
            out[i] = (1000.0 + st.omega[i] / wmax * 1000.0)
                .clamp(1000.0, 2000.0)
                .trunc();
            out[i + 3] = (1500.0 + st.alpha[i] / tmax * 500.0)
                .clamp(1000.0, 2000.0)
                .trunc();
        }
        self.rec.clear().u64(ts).u32(6).f32s(&out);
        self.emit(OUTPUTS);
        let input = SmcInput {
            p_n: m.p_n,
            v_n: m.v_n,
            euler: m.euler,
            w_b: m.w_b,
        };
        let srf = sliding_surfaces(vehicle.gains(), &input, vehicle.setpoint());
        self.rec
            .clear()
            .u64(ts)
            .f32s(&srf.e)
            .f32s(&srf.e_dot)
            .f32s(&srf.s)
            .f32s(&srf.sat)
            .bool(vehicle.literal_fallback());
        self.emit(SMC);
        self.rec
            .clear()
            .u64(ts)
            .f32s(&al.u_demanded)
            .f32s(&al.u_achieved)
            .f32s(&al.omega_cmd)
            .f32s(&al.alpha_cmd);
        self.rec
            .f32s(&st.omega)
            .f32s(&st.alpha)
            .f32(al.achieved_fraction)
            .bools(&al.saturated)
            .bool(al.any_saturated());
        self.emit(ALLOC);
        let un: [f64; 6] = std::array::from_fn(|i| al.u_demanded[i] - al.u_achieved[i]);
        // Achieved up to rounding of the closed-form M Omega (relative 1e-9).
        let achieved = |r: std::ops::Range<usize>| {
            r.into_iter()
                .all(|i| un[i].abs() <= 1e-9 * (1.0 + al.u_demanded[i].abs()))
        };
        self.rec.clear().u64(ts).f32s(&un[3..]).f32s(&un[..3]);
        for i in 0..16 {
            let sat = match (i, al.saturated.get(i)) {
                (0..3, Some(true)) => {
                    if al.omega_cmd[i] >= p.omega_max {
                        2
                    } else {
                        -2
                    }
                }
                (3..6, Some(true)) => {
                    if al.alpha_cmd[i - 3] > 0.0 {
                        2
                    } else {
                        -2
                    }
                }
                _ => 0,
            };
            self.rec.i8(sat);
        }
        self.rec
            .u16(0)
            .u16(0)
            .bool(achieved(3..6))
            .bool(achieved(0..3));
        self.emit(ALLOC_STATUS);
    }

    /// estimator_status (see [`ESTIMATOR_STATUS`]); nothing without an estimator.
    fn estimator(&mut self, ts: u64, vehicle: &Vehicle) {
        use proto::types::estimator_flags as f;
        let (Some(es), Some(est)) = (vehicle.estimator_status(), vehicle.estimator()) else {
            return;
        };
        let (sp, _) = est.sigmas();
        let all = f::ATTITUDE
            | f::VELOCITY_HORIZ
            | f::VELOCITY_VERT
            | f::POS_HORIZ_REL
            | f::POS_HORIZ_ABS
            | f::POS_VERT_ABS;
        // The same verdict as telemetry's ESTIMATOR_STATUS.
        let solution = if !es.healthy {
            f::ACCEL_ERROR
        } else if es.pos_aided {
            all
        } else {
            f::ATTITUDE | f::VELOCITY_HORIZ | f::VELOCITY_VERT | f::CONST_POS_MODE
        };
        let mut mode: u64 = 0;
        if es.healthy {
            mode |= 0b11;
        }
        if es.pos_aided {
            mode |= match vehicle.profile() {
                crate::core::Profile::Gnss => 1 << 2,
                _ => 1 << 12,
            };
        }
        let innov: u16 =
            u16::from(es.pos_h_test_ratio > 1.0) << 2 | u16::from(es.hgt_test_ratio > 1.0) << 3;
        let pass = |r: f64| r <= 1.0;
        let health = u8::from(pass(es.vel_test_ratio))
            | u8::from(pass(es.pos_h_test_ratio)) << 1
            | u8::from(pass(es.hgt_test_ratio)) << 2;
        let timeout: u8 = if es.pos_aided { 0 } else { 0b111 };
        self.rec
            .clear()
            .u64(ts)
            .u64(ts)
            .u64(mode)
            .u32(u32::from(!es.healthy));
        self.rec.f32(sp[0].hypot(sp[1])).f32(sp[2]).u16(innov);
        self.rec
            .f32(es.mag_test_ratio)
            .f32(es.vel_test_ratio)
            .f32(es.pos_h_test_ratio)
            .f32(es.hgt_test_ratio);
        self.rec
            .u16(solution)
            .u8((es.pos_resets % 256) as u8)
            .u8(health)
            .u8(timeout);
        self.emit(EST);
    }

    fn gps_topics(&mut self, ts: u64, x: &LogInput, vehicle: &Vehicle) {
        // The estimate, as GPS_RAW_INT / GLOBAL_POSITION_INT report it.
        let st = vehicle.measured();
        let [lat, lon, alt] = x.global;
        let vel = st.v_n[0].hypot(st.v_n[1]);
        let cog = st.v_n[1].atan2(st.v_n[0]);
        // Same fix quality as GPS_RAW_INT: 3D fix, 12 satellites, eph 0.8 m, epv 1.2 m.
        self.rec
            .clear()
            .u64(ts)
            .u64(ts)
            .u64(x.unix_us)
            .f64(lat)
            .f64(lon)
            .f64(alt)
            .f64(alt);
        self.rec
            .i32((lat * 1e7).round() as i32)
            .i32((lon * 1e7).round() as i32)
            .i32((alt * 1e3).round() as i32);
        self.rec
            .f32(0.8)
            .f32(1.2)
            .f32(vel)
            .f32s(&st.v_n)
            .f32(cog)
            .u32(0)
            .u8(3)
            .u8(12)
            .bool(true);
        self.emit(GPS);
        self.rec
            .clear()
            .u64(ts)
            .u64(ts)
            .f64(lat)
            .f64(lon)
            .f32(alt)
            .f32(0.8)
            .f32(1.2)
            .bool(true)
            .bool(true);
        self.emit(GPOS);
    }
}

/// PX4's ver_sw_release word: 0xMMmmpp00 | type, type 0xFF for a release.
fn release_word(version: &str) -> u32 {
    let mut it = version
        .split('.')
        .map(|p| p.parse::<u32>().unwrap_or(0).min(255));
    let (ma, mi, pa) = (
        it.next().unwrap_or(0),
        it.next().unwrap_or(0),
        it.next().unwrap_or(0),
    );
    (ma << 24) | (mi << 16) | (pa << 8) | 0xFF
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::autopilot::{Config, Home, NavInput};
    use crate::core::Setpoint;

    fn flight(seconds: f64) -> (FlightLogger, Vec<u8>) {
        flight_with(seconds, crate::core::Profile::Ideal)
    }

    fn flight_with(seconds: f64, profile: crate::core::Profile) -> (FlightLogger, Vec<u8>) {
        let config = Config::default();
        let mut v = Vehicle::new_hovering(
            config.vehicle.clone(),
            config.gains.clone(),
            [0.0, 0.0, -2.0],
            0.0,
        )
        .unwrap();
        v.set_profile(profile, 7).unwrap();
        let home = Home {
            p_n: [0.0; 3],
            yaw: 0.0,
            lat_deg: 47.0,
            lon_deg: 8.0,
            alt_amsl_m: 488.0,
        };
        let s = v.state();
        let nav = NavInput {
            p_n: s.p_n,
            v_n: s.v_n,
            euler: s.euler,
            on_ground: false,
        };
        let ap = Autopilot::new(config, home, &nav, 2, 0.0);
        let id = LogIdentity {
            sys_id: 3,
            unix_start_us: 1_700_000_000_000_000,
        };
        let mut log = FlightLogger::new(&id, ap.params(), LogProfile::default(), 0.0).unwrap();
        let sp = Setpoint::hold([0.5, 0.0, -2.0], 0.0);
        let dt = 1e-3;
        for k in 0..(seconds / dt).round() as u64 {
            v.step(dt, &sp);
            let t = (k + 1) as f64 * dt;
            let x = LogInput {
                t,
                unix_us: id.unix_start_us + us(t),
                global: [47.0, 8.0, 490.0],
                origin: [47.0, 8.0, 488.0],
                battery_v: 16.0,
                battery_a: 10.0,
                discharged_mah: 1.0,
                battery_remaining: 0.99,
            };
            log.log(&x, &v, &ap);
        }
        let mut bytes = Vec::new();
        log.encoder_mut().write_to(&mut bytes).unwrap();
        (log, bytes)
    }

    /// (type, payload) of every message after the 16-byte header.
    fn messages(b: &[u8]) -> Vec<(u8, &[u8])> {
        let mut out = Vec::new();
        let mut i = 16;
        while i < b.len() {
            let n = usize::from(u16::from_le_bytes([b[i], b[i + 1]]));
            assert!(i + 3 + n <= b.len());
            out.push((b[i + 2], &b[i + 3..i + 3 + n]));
            i += 3 + n;
        }
        out
    }

    #[test]
    fn one_second_of_samples_at_the_profile_rates() {
        // 999 steps: t = 1 ms .. 999 ms (a due time at exactly 1 s would depend on rounding).
        let (log, bytes) = flight(0.999);
        assert_eq!(log.errors, 0);
        let msgs = messages(&bytes);
        let mut per_id = [0usize; TOPICS.len()];
        for (ty, p) in &msgs {
            if *ty == b'D' {
                let id = usize::from(u16::from_le_bytes([p[0], p[1]]));
                assert_eq!(p.len() - 2, TOPICS[id].size(), "{}", TOPICS[id].name);
                per_id[id] += 1;
            }
        }
        // Fast topics due at 0, 20, .., 980 ms -> 50 samples; GPS 10; status 2 (no mode or
        // arming change).
        for k in [
            LPOS,
            ATT,
            RATES,
            LPOS_SP,
            ATT_SP,
            MOTORS,
            SERVOS,
            OUTPUTS,
            SMC,
            ALLOC,
            ALLOC_STATUS,
        ] {
            assert_eq!(per_id[k], 50, "{}", TOPICS[k].name);
        }
        assert_eq!((per_id[GPS], per_id[GPOS]), (10, 10));
        for k in [STATUS, LAND, BATTERY, HOME, MISSION] {
            assert_eq!(per_id[k], 2, "{}", TOPICS[k].name);
        }
        assert_eq!((per_id[LPOS_GT], per_id[ATT_GT]), (50, 50));
        // No estimator with the ideal profile.
        assert_eq!(per_id[EST], 0);
        assert_eq!(msgs.iter().filter(|m| m.0 == b'S').count(), 1);
        // Every parameter of the table, before the first subscription.
        let first_a = msgs.iter().position(|m| m.0 == b'A').unwrap();
        let params = msgs[..first_a].iter().filter(|m| m.0 == b'P').count();
        assert_eq!(params, ParamTable::new(Config::default()).len());
        assert!(msgs[..first_a]
            .iter()
            .any(|m| m.0 == b'I' && m.1[1..].starts_with(b"char[9] sys_name")));
    }

    #[test]
    fn deterministic_bytes() {
        assert_eq!(flight(0.3).1, flight(0.3).1);
    }

    #[test]
    fn local_position_fields_are_the_state_as_f32() {
        let (_, bytes) = flight(0.02);
        let msgs = messages(&bytes);
        let p = msgs
            .iter()
            .find(|m| m.0 == b'D' && u16::from_le_bytes([m.1[0], m.1[1]]) == LPOS as u16)
            .unwrap()
            .1;
        let f = |off: usize| f32::from_le_bytes(p[2 + off..2 + off + 4].try_into().unwrap());
        // timestamp, timestamp_sample, ref_timestamp (3 x 8) + ref_lat, ref_lon (2 x 8) = 40.
        assert_eq!(u64::from_le_bytes(p[2..10].try_into().unwrap()), 1000);
        assert_eq!(f64::from_le_bytes(p[26..34].try_into().unwrap()), 47.0);
        assert!(
            (f(40) - 0.0).abs() < 1e-3 && (f(48) + 2.0).abs() < 1e-3,
            "x {} z {}",
            f(40),
            f(48)
        );
    }

    /// Payloads (after the msg_id) of every sample of `topic`.
    fn samples(b: &[u8], topic: usize) -> Vec<Vec<u8>> {
        messages(b)
            .into_iter()
            .filter(|m| m.0 == b'D' && u16::from_le_bytes([m.1[0], m.1[1]]) == topic as u16)
            .map(|m| m.1[2..].to_vec())
            .collect()
    }

    fn f32_at(p: &[u8], off: usize) -> f32 {
        f32::from_le_bytes(p[off..off + 4].try_into().unwrap())
    }

    /// With the ideal profile the estimate is the truth: the groundtruth topics repeat the
    /// reported ones byte for byte.
    #[test]
    fn ideal_groundtruth_equals_reported() {
        let (_, bytes) = flight(0.199);
        assert_eq!(samples(&bytes, LPOS), samples(&bytes, LPOS_GT));
        assert_eq!(samples(&bytes, ATT), samples(&bytes, ATT_GT));
        assert_eq!(samples(&bytes, LPOS).len(), 10);
    }

    /// With the vision profile vehicle_local_position is the estimate: it differs from the
    /// truth by the estimate error (non-zero, below a centimetre for millimetre mocap), and
    /// estimator_status is logged at the fast rate with finite ratios.
    #[test]
    fn vision_logs_estimate_truth_and_estimator() {
        let (log, bytes) = flight_with(0.999, crate::core::Profile::Vision);
        assert_eq!(log.errors, 0);
        let est = samples(&bytes, LPOS);
        let gt = samples(&bytes, LPOS_GT);
        assert_eq!((est.len(), gt.len()), (50, 50));
        // x, y, z at offset 40 of the payload after the msg_id (timestamps 3 x 8, ref_lat/lon 2 x 8).
        let mut max_err = 0.0f32;
        for (e, g) in est.iter().zip(&gt) {
            assert_eq!(e[..8], g[..8], "same timestamp");
            for k in 0..3 {
                max_err = max_err.max((f32_at(e, 40 + 4 * k) - f32_at(g, 40 + 4 * k)).abs());
            }
        }
        assert!(
            max_err > 0.0 && max_err < 0.01,
            "estimate error {max_err} m"
        );
        assert_ne!(samples(&bytes, ATT), samples(&bytes, ATT_GT));
        let st = samples(&bytes, EST);
        assert_eq!(st.len(), 50);
        assert_eq!(st[0].len(), ESTIMATOR_STATUS.size());
        // timestamp, timestamp_sample, control_mode_flags (3 x 8), filter_fault_flags (4),
        // pos_horiz/vert_accuracy (2 x 4), innovation_check_flags (2) -> mag_test_ratio at 38.
        let last = st.last().unwrap();
        for off in [28, 32, 38, 42, 46, 50] {
            assert!(f32_at(last, off).is_finite(), "offset {off}");
        }
        assert!(
            f32_at(last, 28) > 0.0,
            "pos_horiz_accuracy is the filter's sigma"
        );
        // Healthy and aided by vision: tilt + yaw aligned, EV_POS; every solution flag.
        assert_eq!(
            u64::from_le_bytes(last[16..24].try_into().unwrap()),
            0b11 | 1 << 12
        );
        assert_eq!(u32::from_le_bytes(last[24..28].try_into().unwrap()), 0);
        assert_eq!(
            u16::from_le_bytes(last[54..56].try_into().unwrap()),
            0b11_1111
        );
    }

    /// vehicle_status is logged at the step an arming happens, not at the next 2 Hz sample.
    #[test]
    fn status_logged_on_change() {
        let config = Config::default();
        let mut v =
            Vehicle::new(config.vehicle.clone(), config.gains.clone(), [0.0; 3], 0.0).unwrap();
        let home = Home {
            p_n: [0.0; 3],
            yaw: 0.0,
            lat_deg: 47.0,
            lon_deg: 8.0,
            alt_amsl_m: 488.0,
        };
        let nav = NavInput {
            on_ground: true,
            ..NavInput::default()
        };
        let mut ap = Autopilot::new(config, home, &nav, 2, 0.0);
        let id = LogIdentity {
            sys_id: 1,
            unix_start_us: 0,
        };
        let mut log = FlightLogger::new(&id, ap.params(), LogProfile::default(), 0.0).unwrap();
        let x = |t: f64| LogInput {
            t,
            unix_us: us(t),
            global: [47.0, 8.0, 488.0],
            origin: [47.0, 8.0, 488.0],
            battery_v: 16.8,
            battery_a: 0.3,
            discharged_mah: 0.0,
            battery_remaining: 1.0,
        };
        let mut armed_at = None;
        for k in 1..=700u64 {
            let t = k as f64 * 1e-3;
            let target = ap.update(t, &nav);
            if k == 612 {
                let r = ap.handle_command(
                    t,
                    0,
                    &proto::types::Command::ArmDisarm {
                        arm: true,
                        force: false,
                    },
                    &nav,
                );
                assert_eq!(r.result, proto::types::CommandResult::Accepted);
                v.set_armed(true);
                armed_at = Some(us(t));
            }
            v.step(1e-3, &target);
            log.log(&x(t), &v, &ap);
        }
        let mut bytes = Vec::new();
        log.encoder_mut().write_to(&mut bytes).unwrap();
        let status: Vec<(u64, u8)> = messages(&bytes)
            .into_iter()
            .filter(|m| m.0 == b'D' && u16::from_le_bytes([m.1[0], m.1[1]]) == STATUS as u16)
            .map(|m| {
                (
                    u64::from_le_bytes(m.1[2..10].try_into().unwrap()),
                    m.1[2 + 32],
                )
            })
            .collect();
        // Samples at 1 ms and 500 ms (2 Hz), disarmed; then the arming at 612 ms, armed.
        assert_eq!(
            status,
            vec![(1000, 1), (500_000, 1), (armed_at.unwrap(), 2)]
        );
    }

    #[test]
    fn nav_states_as_px4() {
        for (mode, want) in [
            (proto::FlightMode::Posctl, 2),
            (proto::FlightMode::Offboard, 14),
            (proto::FlightMode::AutoTakeoff, 17),
            (proto::FlightMode::AutoLoiter, 4),
            (proto::FlightMode::AutoLand, 18),
            (proto::FlightMode::AutoMission, 3),
            (proto::FlightMode::AutoRtl, 5),
        ] {
            let (m, s) = mode.px4_main_sub();
            assert_eq!(nav_state(m, s), want, "{mode:?}");
        }
        assert_eq!(nav_state(px4_main::MANUAL, 0), 0);
        assert_eq!(nav_state(px4_main::AUTO, px4_auto_sub::READY), 31);
        assert_eq!(release_word("0.1.0"), 0x0001_00FF);
    }
}
