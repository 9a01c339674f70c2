//! The parameter table: every tunable of the vehicle and the autopilot under a stable PX4-style
//! name (<= 16 chars, UPPER_SNAKE), with its type, range and a getter/setter into [`Config`].
//!
//! The table is static (same names, order and count for the life of the process), which is what
//! the PARAM protocol needs (MAVLINK_CLIENTS.md §9.1: the set must not change after it was read).

use crate::core::{
    ActuatorFaults, EstimatorParams, Profile, SensorParams, SmcGains, SmcLaw, Turbulence,
    VehicleParams, Wind,
};
use proto::types::{ParamType, ParamValue};
use std::fmt;

/// Autopilot settings (PX4 commander / navigator parameters with PX4's names and defaults).
#[derive(Debug, Clone, PartialEq)]
pub struct ApConfig {
    /// MAV_SYS_ID: this vehicle's MAVLink system id (read-only at run time).
    pub sys_id: u8,
    /// COM_RC_IN_MODE: 4 = no RC (the only mode here; kept for PX4 clients).
    pub rc_in_mode: i32,
    /// COM_OF_LOSS_T (s): offboard setpoint silence before the failsafe; also the freshness window.
    pub of_loss_t: f64,
    /// COM_OBL_RC_ACT: offboard-loss action (0..2 position hold, 3 Return, 4/6/7 land, 5 loiter).
    pub obl_rc_act: i32,
    /// COM_DISARM_LAND (s): auto-disarm delay after landing; <= 0 disables.
    pub disarm_land: f64,
    /// MIS_TAKEOFF_ALT (m above home) for NAV_TAKEOFF with a NaN altitude.
    pub takeoff_alt: f64,
    /// MPC_TKO_SPEED (m/s): climb speed of AUTO.TAKEOFF.
    pub takeoff_speed: f64,
    /// MPC_LAND_SPEED (m/s): descent speed of AUTO.LAND.
    pub land_speed: f64,
    /// MPC_XY_CRUISE (m/s): speed of mission and Return legs (DO_CHANGE_SPEED overrides it).
    pub xy_cruise: f64,
    /// RTL_RETURN_ALT (m above home): Return climbs to it first (or stays higher).
    pub rtl_return_alt: f64,
    /// NAV_ACC_RAD (m): acceptance radius of mission waypoints whose param2 is 0.
    pub nav_acc_rad: f64,
    /// GF_MAX_HOR_DIST (m from home); 0 disables.
    pub gf_max_hor: f64,
    /// GF_MAX_VER_DIST (m above home); 0 disables.
    pub gf_max_ver: f64,
    /// COM_OBL_LAND_T (s, sim time): after the offboard-loss failsafe has held position this
    /// long without a new mode command, land (AUTO.LAND); 0 = hold forever (PX4's behaviour).
    pub obl_land_t: f64,
    /// SIM_* link faults injected by the runtime (runtime::faults; `sitl --api-loss` etc.).
    pub link_faults: LinkFaultParams,
    /// COM_DL_LOSS_T (s, sim time): GCS silence (no HEARTBEAT of MAV_TYPE_GCS on any link, after
    /// one was heard) before the data link counts as lost. PX4: INT32, 10, 5..300; 1 s allowed here
    /// so sped-up simulations can test it quickly.
    pub dl_loss_t: f64,
    /// NAV_DLL_ACT: data-link-loss action, PX4 values: 0 none (PX4 default), 1 hold, 2 Return,
    /// 3 land. 5 terminate and 6 lockdown are refused
    /// (this vehicle has no flight termination).
    pub nav_dll_act: i32,
    /// COM_DLL_EXCEPT bitmask (PX4): modes in which data-link loss triggers no action. Bit 1 auto
    /// modes (Hold, Takeoff, Land), bit 2 Offboard; bits 0 (Mission), 3 (External), 4 (Altitude
    /// cruise) are accepted and have no mode to apply to here.
    pub dll_except: i32,
    /// GF_ACTION: geofence breach action by the vehicle's own position, PX4 values: 0 none,
    /// 1 warning, 2 hold at the fence (PX4 default), 3 Return, 5 land.
    /// 4 terminate is refused.
    pub gf_action: i32,
}

/// NAV_DLL_ACT values (PX4 commander_params).
#[allow(missing_docs, reason = "NAV_DLL_ACT values under PX4's names")]
pub mod dll_act {
    pub const NONE: i32 = 0;
    pub const HOLD: i32 = 1;
    pub const RETURN: i32 = 2;
    pub const LAND: i32 = 3;
    pub const TERMINATE: i32 = 5;
    pub const LOCKDOWN: i32 = 6;
}

/// GF_ACTION values (PX4 geofence params).
#[allow(missing_docs, reason = "GF_ACTION values under PX4's names")]
pub mod gf_act {
    pub const NONE: i32 = 0;
    pub const WARNING: i32 = 1;
    pub const HOLD: i32 = 2;
    pub const RETURN: i32 = 3;
    pub const TERMINATE: i32 = 4;
    pub const LAND: i32 = 5;
}

/// COM_DLL_EXCEPT bits (PX4).
#[allow(missing_docs, reason = "COM_DLL_EXCEPT bits under PX4's names")]
pub mod dll_except {
    pub const MISSION: i32 = 1;
    pub const AUTO_MODES: i32 = 2;
    pub const OFFBOARD: i32 = 4;
}

impl ApConfig {
    /// Refuses the failsafe actions this vehicle cannot perform (PARAM_SET and params files get
    /// the reason; the old value stays).
    ///
    /// # Errors
    /// Why the value is not supported.
    pub fn validate(&self) -> Result<(), String> {
        match self.nav_dll_act {
            dll_act::NONE | dll_act::HOLD | dll_act::RETURN | dll_act::LAND => {}
            dll_act::TERMINATE | dll_act::LOCKDOWN => {
                let what = if self.nav_dll_act == dll_act::TERMINATE {
                    "terminate"
                } else {
                    "lockdown"
                };
                return Err(format!(
                    "{} ({what}) not supported, use 1 hold, 2 return or 3 land",
                    self.nav_dll_act
                ));
            }
            v => {
                return Err(format!(
                    "{v} not a PX4 value (0 none, 1 hold, 2 return, 3 land)"
                ))
            }
        }
        match self.gf_action {
            gf_act::TERMINATE => {
                Err("4 (terminate) not supported, use 2 hold, 3 return or 5 land".to_string())
            }
            _ => Ok(()),
        }
    }
}

/// Injected link faults, index 0 the API link, 1 the GCS link, both directions: loss (%),
/// latency and jitter (ms), and the seed of their random streams.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkFaultParams {
    /// SIM_API_LOSS / SIM_GCS_LOSS: datagram loss (%).
    pub loss_pct: [f64; 2],
    /// SIM_API_LAT_MS / SIM_GCS_LAT_MS: added latency (ms).
    pub latency_ms: [f64; 2],
    /// SIM_API_JIT_MS / SIM_GCS_JIT_MS: latency jitter (ms).
    pub jitter_ms: [f64; 2],
    /// SIM_LINK_SEED: seed of the fault streams.
    pub seed: u64,
}

impl Default for ApConfig {
    fn default() -> Self {
        ApConfig {
            sys_id: 1,
            rc_in_mode: 4,
            of_loss_t: 1.0,
            obl_rc_act: 0,
            disarm_land: 2.0,
            takeoff_alt: 2.5,
            takeoff_speed: 1.5,
            land_speed: 0.7,
            xy_cruise: 5.0,
            rtl_return_alt: 30.0,
            nav_acc_rad: 2.0,
            gf_max_hor: 500.0,
            gf_max_ver: 120.0,
            obl_land_t: 0.0,
            link_faults: LinkFaultParams::default(),
            dl_loss_t: 10.0,
            nav_dll_act: dll_act::NONE,
            dll_except: 0,
            gf_action: gf_act::HOLD,
        }
    }
}

/// Everything the parameter table reads and writes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Config {
    /// VEH_* and ACT_*: the plant's nominal parameters.
    pub vehicle: VehicleParams,
    /// SMC_*: the inner loop's gains.
    pub gains: SmcGains,
    /// WIND_*: steady wind and gusts.
    pub wind: Wind,
    /// The autopilot's own parameters (COM_*, MPC_*, NAV_*, GF_*, ...).
    pub ap: ApConfig,
    /// SIM_SENS_*, SIM_EV_*, SIM_GPS_*, EKF2_*: sensors and estimator.
    pub sensors: SensorConfig,
    /// WIND_TURB*: Dryden turbulence (acts through WIND_DRAG).
    pub turbulence: Turbulence,
    /// SIM_FAIL_* / SIM_MOTn_EFF / SIM_TILT_*: injected actuator faults.
    pub faults: FaultParams,
    /// SIM_MASS_SCALE / SIM_INERT_SCALE: the true plant's mismatch from the model the SMC uses.
    pub plant: PlantMismatch,
}

/// The simulated plant's mass and inertia as multiples of VEH_MASS / VEH_I** while the SMC keeps
/// the nominal values (robustness studies; the vehicle's model-based terms are then wrong by the
/// scale, which is what a sweep over mass mismatch measures). 1.0 = the nominal plant. Composes
/// with SIM_SPREAD's per-vehicle draw (both multiply the nominal figures).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantMismatch {
    /// SIM_MASS_SCALE: true mass / nominal mass.
    pub mass_scale: f64,
    /// SIM_INERT_SCALE: true inertia / nominal inertia.
    pub inertia_scale: f64,
}

impl Default for PlantMismatch {
    fn default() -> Self {
        PlantMismatch {
            mass_scale: 1.0,
            inertia_scale: 1.0,
        }
    }
}

impl Config {
    /// Puts the plant mismatch of this configuration into `v` (vehicle creation and every
    /// SIM_MASS_SCALE / SIM_INERT_SCALE set go through here). It rebuilds the plant from the
    /// nominal parameters: SIM_SPREAD's draw has to be applied after it.
    ///
    /// # Errors
    /// A scale that is not finite and > 0 (the table's ranges already refuse one).
    pub fn apply_plant(&self, v: &mut crate::core::Vehicle) -> Result<(), crate::core::ParamError> {
        v.set_plant_mismatch(self.plant.mass_scale, self.plant.inertia_scale)
    }
}

/// Injected actuator faults as parameters (applied at SIM_FAIL_T sim seconds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultParams {
    /// SIM_MOTn_EFF: per-rotor effectiveness in (0, 1].
    pub rotor_eff: [f64; 3],
    /// 0 = none, 1..3 = the stuck tilt servo.
    pub tilt_stuck: i32,
    /// SIM_TILT_ANGLE: angle the stuck servo holds (rad).
    pub tilt_angle_rad: f64,
    /// SIM_FAIL_T: sim time the faults start (s).
    pub at_s: f64,
    /// < 0: never reported to the allocation.
    pub detect_s: f64,
    /// SIM_POS_DROPOUT: the position source stops delivering (at once, not at SIM_FAIL_T).
    pub pos_dropout: bool,
    /// SIM_BARO_FAULT: 0 none, 1 stuck, 2 reads SIM_BARO_JUMP metres high (at once).
    pub baro_fault: u8,
    /// SIM_BARO_JUMP (m).
    pub baro_jump_m: f64,
}

impl Default for FaultParams {
    fn default() -> Self {
        FaultParams {
            rotor_eff: [1.0; 3],
            tilt_stuck: 0,
            tilt_angle_rad: 0.0,
            at_s: 0.0,
            detect_s: -1.0,
            pos_dropout: false,
            baro_fault: 0,
            baro_jump_m: 0.0,
        }
    }
}

impl FaultParams {
    /// The barometer fault SIM_BARO_FAULT / SIM_BARO_JUMP name.
    pub fn baro(&self) -> crate::core::BaroFault {
        match self.baro_fault {
            1 => crate::core::BaroFault::Stuck,
            2 => crate::core::BaroFault::Offset(self.baro_jump_m),
            _ => crate::core::BaroFault::None,
        }
    }

    /// The core's [`ActuatorFaults`] of these parameters.
    pub fn to_faults(&self) -> ActuatorFaults {
        let mut tilt_stuck = [None; 3];
        if (1..=3).contains(&self.tilt_stuck) {
            tilt_stuck[(self.tilt_stuck - 1) as usize] = Some(self.tilt_angle_rad);
        }
        ActuatorFaults {
            rotor_eff: self.rotor_eff,
            tilt_stuck,
            from_t: self.at_s,
            detected_after_s: (self.detect_s >= 0.0).then_some(self.detect_s),
        }
    }
}

/// Figures of one position source (SIM_EV_* or SIM_GPS_*).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosFigures {
    /// Fix rate (Hz).
    pub rate_hz: f64,
    /// Horizontal position noise, 1 sigma (m).
    pub noise_h: f64,
    /// Vertical position noise, 1 sigma (m).
    pub noise_v: f64,
    /// Velocity noise, 1 sigma per axis (m/s); 0: no velocity.
    pub vel_noise: f64,
    /// Latency from measurement to arrival (s).
    pub delay_s: f64,
}

impl PosFigures {
    fn of(s: &SensorParams) -> PosFigures {
        PosFigures {
            rate_hz: s.pos_rate_hz,
            noise_h: s.pos_noise_h,
            noise_v: s.pos_noise_v,
            vel_noise: s.vel_noise,
            delay_s: s.pos_delay_s,
        }
    }
}

/// What each vehicle senses and how its estimator is tuned (docs/sensors.md). The profile picks
/// the position source; the IMU, magnetometer and barometer figures are shared.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorConfig {
    /// SIM_SENS_PROF: 0 ideal (truth, no estimator), 1 vision, 2 gnss.
    pub profile: Profile,
    /// SIM_SENS_SEED: vehicle i draws its noise from seed + i.
    pub seed: u64,
    /// IMU, magnetometer and barometer figures (its position fields are unused).
    pub base: SensorParams,
    /// SIM_EV_*: the vision source's figures.
    pub ev: PosFigures,
    /// SIM_GPS_*: the GNSS source's figures.
    pub gps: PosFigures,
    /// EKF2_PREDICT_US (s).
    pub predict_s: f64,
    /// EKF2_EV_DELAY / EKF2_GPS_DELAY (s): the latency the filter compensates.
    pub ev_delay_s: f64,
    /// EKF2_GPS_DELAY (s).
    pub gps_delay_s: f64,
    /// EKF2_EVP_GATE, EKF2_GPS_P_GATE, EKF2_GPS_V_GATE, EKF2_MAG_GATE (sigma).
    pub ev_gate: f64,
    /// EKF2_GPS_P_GATE (sigma).
    pub gps_p_gate: f64,
    /// EKF2_GPS_V_GATE (sigma).
    pub gps_v_gate: f64,
    /// EKF2_MAG_GATE (sigma).
    pub mag_gate: f64,
    /// EKF2_NOAID_TOUT (s).
    pub noaid_tout_s: f64,
    /// SIM_SPREAD: the plant's mass, inertia, k_t and time constants drawn per vehicle within
    /// +- this fraction of nominal (uniform, seeded like the sensors); the SMC keeps nominal.
    pub spread: f64,
    /// EKF2_HGT_REF: 0 baro, 1 GNSS, 2 range, 3 vision; a source the profile lacks falls back
    /// as EKF2 does (baro first; there is no range sensor).
    pub hgt_ref: u8,
    /// EKF2_BARO_CTRL: fuse the barometer.
    pub baro_ctrl: bool,
    /// EKF2_BARO_NOISE (m).
    pub baro_noise: f64,
    /// EKF2_BARO_GATE (sigma).
    pub baro_gate: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        let v = SensorParams::for_profile(Profile::Vision);
        let g = SensorParams::for_profile(Profile::Gnss);
        SensorConfig {
            profile: Profile::Ideal,
            seed: 0,
            ev: PosFigures::of(&v),
            gps: PosFigures::of(&g),
            base: v,
            predict_s: 0.01,
            ev_delay_s: SensorParams::for_profile(Profile::Vision).pos_delay_s,
            gps_delay_s: g.pos_delay_s,
            ev_gate: 5.0,
            gps_p_gate: 5.0,
            gps_v_gate: 5.0,
            mag_gate: 3.0,
            noaid_tout_s: 5.0,
            spread: 0.0,
            // Vision: the case study's indoor set-up; with gnss it falls back to the baro.
            hgt_ref: 3,
            baro_ctrl: true,
            baro_noise: SensorParams::for_profile(Profile::Vision).baro_noise,
            baro_gate: 5.0,
        }
    }
}

impl SensorConfig {
    /// Sensor figures and estimator tuning of vehicle `index`; `None` for the ideal profile.
    /// The filter's noise figures are derived from the SIM_* ones (a matched filter); delays and
    /// gates are the EKF2_* parameters.
    pub fn for_vehicle(&self, index: usize) -> Option<(SensorParams, EstimatorParams)> {
        let f = match self.profile {
            Profile::Ideal => return None,
            Profile::Vision => self.ev,
            Profile::Gnss => self.gps,
        };
        let s = SensorParams {
            pos_source: if self.profile == Profile::Gnss {
                crate::core::PosSource::Gnss
            } else {
                crate::core::PosSource::Vision
            },
            pos_rate_hz: f.rate_hz,
            pos_noise_h: f.noise_h,
            pos_noise_v: f.noise_v,
            vel_noise: f.vel_noise,
            pos_delay_s: f.delay_s,
            seed: self.seed.wrapping_add(index as u64),
            ..self.base.clone()
        };
        let mut e = EstimatorParams::matched(&s, self.predict_s);
        if self.profile == Profile::Gnss {
            e.pos_delay_s = self.gps_delay_s;
            e.pos_gate = self.gps_p_gate;
        } else {
            e.pos_delay_s = self.ev_delay_s;
            e.pos_gate = self.ev_gate;
        }
        e.vel_gate = self.gps_v_gate;
        e.mag_gate = self.mag_gate;
        e.noaid_tout_s = self.noaid_tout_s;
        let has_ref = match self.hgt_ref {
            1 => self.profile == Profile::Gnss,
            3 => self.profile == Profile::Vision,
            _ => false,
        };
        e.hgt_ref = if has_ref {
            crate::core::HgtRef::Pos
        } else {
            crate::core::HgtRef::Baro
        };
        e.baro_fusion = self.baro_ctrl;
        e.baro_noise = self.baro_noise;
        e.baro_gate = self.baro_gate;
        Some((s, e))
    }

    /// # Errors
    /// The sensor or estimator figures the core refuses, as text.
    pub fn validate(&self) -> Result<(), String> {
        for p in [Profile::Vision, Profile::Gnss] {
            let c = SensorConfig {
                profile: p,
                ..self.clone()
            };
            if let Some((s, e)) = c.for_vehicle(0) {
                s.validate().map_err(|e| e.to_string())?;
                e.validate().map_err(|e| e.to_string())?;
            }
        }
        Ok(())
    }
}

/// Which part of [`Config`] a parameter lives in: tells the runtime what to re-apply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamGroup {
    /// The autopilot's parameters ([`ApConfig`]).
    Autopilot,
    /// The plant ([`VehicleParams`]).
    Vehicle,
    /// The SMC gains.
    Gains,
    /// The wind.
    Wind,
    /// Sensors and estimator (SIM_SENS_*, SIM_GYRO_* ..., EKF2_*, SIM_SPREAD): re-applied by
    /// restarting them.
    Sensors,
    /// Injected actuator faults (SIM_FAIL_*, SIM_MOTn_EFF, SIM_TILT_*).
    Faults,
    /// The true plant's mismatch ([`PlantMismatch`]).
    Plant,
}

/// One entry of the table.
#[derive(Clone, Copy)]
pub struct ParamDef {
    /// Parameter name (at most 16 characters).
    pub name: &'static str,
    /// MAV_PARAM_TYPE it travels as.
    pub ty: ParamType,
    /// Inclusive range; values outside are refused.
    pub min: f64,
    /// Upper end of the range.
    pub max: f64,
    /// Read-only identity params (MAV_SYS_ID, MAV_TYPE, SYS_AUTOSTART): a set to another value is refused.
    pub read_only: bool,
    /// What a set of it must re-apply.
    pub group: ParamGroup,
    get: fn(&Config) -> f64,
    set: fn(&mut Config, f64),
}

impl fmt::Debug for ParamDef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ParamDef")
            .field("name", &self.name)
            .field("ty", &self.ty)
            .finish()
    }
}

/// Why a PARAM_SET (or a params-file entry) was refused. The old value stays.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamSetError {
    /// No parameter of that name.
    UnknownName(String),
    /// NaN or infinite.
    NotFinite {
        /// The parameter.
        name: &'static str,
    },
    /// Outside the parameter's range.
    OutOfRange {
        /// The parameter.
        name: &'static str,
        /// The value sent.
        value: f64,
        /// Lower end of the range.
        min: f64,
        /// Upper end of the range.
        max: f64,
    },
    /// A fractional value for an INT32 parameter.
    NotInteger {
        /// The parameter.
        name: &'static str,
        /// The value sent.
        value: f64,
    },
    /// A read-only parameter set to another value.
    ReadOnly {
        /// The parameter.
        name: &'static str,
    },
    /// The value is in range but the resulting configuration is not valid (e.g. omega_max <= omega_min).
    Invalid {
        /// The parameter.
        name: &'static str,
        /// Why the configuration is not valid.
        reason: String,
    },
}

impl fmt::Display for ParamSetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamSetError::UnknownName(n) => write!(f, "unknown parameter {n}"),
            ParamSetError::NotFinite { name } => write!(f, "{name}: value not finite"),
            ParamSetError::OutOfRange {
                name,
                value,
                min,
                max,
            } => {
                write!(f, "{name}: {value} outside [{min}, {max}]")
            }
            ParamSetError::NotInteger { name, value } => {
                write!(f, "{name}: {value} is not an integer")
            }
            ParamSetError::ReadOnly { name } => write!(f, "{name} is read-only"),
            ParamSetError::Invalid { name, reason } => write!(f, "{name}: {reason}"),
        }
    }
}

impl std::error::Error for ParamSetError {}

/// A successful set: the index (for the PARAM_VALUE echo) and what must be re-applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamChange {
    /// Index of the parameter (echoed in PARAM_VALUE).
    pub index: usize,
    /// What must be re-applied.
    pub group: ParamGroup,
}

macro_rules! real {
    ($name:expr, $min:expr, $max:expr, $group:ident, |$c:ident| $field:expr) => {
        ParamDef {
            name: $name,
            ty: ParamType::Real32,
            min: $min,
            max: $max,
            read_only: false,
            group: ParamGroup::$group,
            get: |$c: &Config| $field,
            set: |$c: &mut Config, v: f64| $field = v,
        }
    };
}

const AXES: [&str; 6] = ["X", "Y", "Z", "ROLL", "PITCH", "YAW"];

/// MAV_TYPE_TRICOPTER, reported as the MAV_TYPE parameter.
pub const MAV_TYPE_TRICOPTER: i32 = 15;
/// SYS_AUTOSTART value reported so QGC finds an "airframe" (generic multicopter id).
pub const SYS_AUTOSTART: i32 = 4001;

fn gain_defs() -> Vec<ParamDef> {
    // fn pointers cannot capture the axis index, so each (axis, field) pair is spelled out by a
    // small table of non-capturing closures.
    type G = fn(&Config) -> f64;
    type S = fn(&mut Config, f64);
    let lam_get: [G; 6] = [
        |c| c.gains.lambda[0],
        |c| c.gains.lambda[1],
        |c| c.gains.lambda[2],
        |c| c.gains.lambda[3],
        |c| c.gains.lambda[4],
        |c| c.gains.lambda[5],
    ];
    let lam_set: [S; 6] = [
        |c, v| c.gains.lambda[0] = v,
        |c, v| c.gains.lambda[1] = v,
        |c, v| c.gains.lambda[2] = v,
        |c, v| c.gains.lambda[3] = v,
        |c, v| c.gains.lambda[4] = v,
        |c, v| c.gains.lambda[5] = v,
    ];
    let k_get: [G; 6] = [
        |c| c.gains.k[0],
        |c| c.gains.k[1],
        |c| c.gains.k[2],
        |c| c.gains.k[3],
        |c| c.gains.k[4],
        |c| c.gains.k[5],
    ];
    let k_set: [S; 6] = [
        |c, v| c.gains.k[0] = v,
        |c, v| c.gains.k[1] = v,
        |c, v| c.gains.k[2] = v,
        |c, v| c.gains.k[3] = v,
        |c, v| c.gains.k[4] = v,
        |c, v| c.gains.k[5] = v,
    ];
    let phi_get: [G; 6] = [
        |c| c.gains.phi[0],
        |c| c.gains.phi[1],
        |c| c.gains.phi[2],
        |c| c.gains.phi[3],
        |c| c.gains.phi[4],
        |c| c.gains.phi[5],
    ];
    let phi_set: [S; 6] = [
        |c, v| c.gains.phi[0] = v,
        |c, v| c.gains.phi[1] = v,
        |c, v| c.gains.phi[2] = v,
        |c, v| c.gains.phi[3] = v,
        |c, v| c.gains.phi[4] = v,
        |c, v| c.gains.phi[5] = v,
    ];
    const LAM_NAMES: [&str; 6] = [
        "SMC_X_LAMBDA",
        "SMC_Y_LAMBDA",
        "SMC_Z_LAMBDA",
        "SMC_ROLL_LAMBDA",
        "SMC_PITCH_LAMBDA",
        "SMC_YAW_LAMBDA",
    ];
    const K_NAMES: [&str; 6] = [
        "SMC_X_K",
        "SMC_Y_K",
        "SMC_Z_K",
        "SMC_ROLL_K",
        "SMC_PITCH_K",
        "SMC_YAW_K",
    ];
    const PHI_NAMES: [&str; 6] = [
        "SMC_X_PHI",
        "SMC_Y_PHI",
        "SMC_Z_PHI",
        "SMC_ROLL_PHI",
        "SMC_PITCH_PHI",
        "SMC_YAW_PHI",
    ];
    debug_assert_eq!(AXES.len(), 6);
    let mut defs = Vec::with_capacity(18);
    for i in 0..6 {
        let d = |name, min, max, get, set| ParamDef {
            name,
            ty: ParamType::Real32,
            min,
            max,
            read_only: false,
            group: ParamGroup::Gains,
            get,
            set,
        };
        defs.push(d(LAM_NAMES[i], 1e-3, 1e3, lam_get[i], lam_set[i]));
        defs.push(d(K_NAMES[i], 1e-3, 1e4, k_get[i], k_set[i]));
        defs.push(d(PHI_NAMES[i], 0.0, 1e3, phi_get[i], phi_set[i]));
    }
    defs
}

fn all_defs() -> Vec<ParamDef> {
    let int = |name, min, max, read_only, group, get, set| ParamDef {
        name,
        ty: ParamType::Int32,
        min,
        max,
        read_only,
        group,
        get,
        set,
    };
    let mut d = vec![
        int(
            "MAV_SYS_ID",
            1.0,
            255.0,
            true,
            ParamGroup::Autopilot,
            |c| f64::from(c.ap.sys_id),
            |c, v| c.ap.sys_id = v as u8,
        ),
        int(
            "MAV_TYPE",
            15.0,
            15.0,
            true,
            ParamGroup::Autopilot,
            |_| f64::from(MAV_TYPE_TRICOPTER),
            |_, _| {},
        ),
        int(
            "SYS_AUTOSTART",
            0.0,
            1e6,
            true,
            ParamGroup::Autopilot,
            |_| f64::from(SYS_AUTOSTART),
            |_, _| {},
        ),
        int(
            "COM_RC_IN_MODE",
            0.0,
            4.0,
            false,
            ParamGroup::Autopilot,
            |c| f64::from(c.ap.rc_in_mode),
            |c, v| c.ap.rc_in_mode = v as i32,
        ),
        real!("COM_OF_LOSS_T", 0.05, 60.0, Autopilot, |c| c.ap.of_loss_t),
        int(
            "COM_OBL_RC_ACT",
            0.0,
            7.0,
            false,
            ParamGroup::Autopilot,
            |c| f64::from(c.ap.obl_rc_act),
            |c, v| c.ap.obl_rc_act = v as i32,
        ),
        real!("COM_DISARM_LAND", -1.0, 20.0, Autopilot, |c| c
            .ap
            .disarm_land),
        real!("MIS_TAKEOFF_ALT", 0.2, 1000.0, Autopilot, |c| c
            .ap
            .takeoff_alt),
        real!("MPC_TKO_SPEED", 0.1, 10.0, Autopilot, |c| c
            .ap
            .takeoff_speed),
        real!("MPC_LAND_SPEED", 0.1, 10.0, Autopilot, |c| c.ap.land_speed),
        real!("MPC_XY_CRUISE", 0.0, 50.0, Autopilot, |c| c.ap.xy_cruise),
        real!("RTL_RETURN_ALT", 0.0, 1000.0, Autopilot, |c| c
            .ap
            .rtl_return_alt),
        real!("NAV_ACC_RAD", 0.05, 200.0, Autopilot, |c| c.ap.nav_acc_rad),
        real!("GF_MAX_HOR_DIST", 0.0, 1e6, Autopilot, |c| c.ap.gf_max_hor),
        real!("GF_MAX_VER_DIST", 0.0, 1e6, Autopilot, |c| c.ap.gf_max_ver),
        // Vehicle (paper Table I and actuator limits).
        real!("VEH_MASS", 1e-3, 1e3, Vehicle, |c| c.vehicle.mass),
        real!("VEH_ARM_L", 1e-3, 10.0, Vehicle, |c| c.vehicle.l0),
        real!("VEH_K_T", 1e-12, 1.0, Vehicle, |c| c.vehicle.k_t),
        real!("VEH_K_D", 0.0, 1.0, Vehicle, |c| c.vehicle.k_d),
        real!("VEH_IXX", 1e-6, 1e3, Vehicle, |c| c.vehicle.ix),
        real!("VEH_IYY", 1e-6, 1e3, Vehicle, |c| c.vehicle.iy),
        real!("VEH_IZZ", 1e-6, 1e3, Vehicle, |c| c.vehicle.iz),
        real!("VEH_GRAVITY", 0.0, 100.0, Vehicle, |c| c.vehicle.gravity),
        int(
            "VEH_GND_CONTACT",
            0.0,
            1.0,
            false,
            ParamGroup::Vehicle,
            |c| f64::from(u8::from(c.vehicle.ground_contact)),
            |c, v| c.vehicle.ground_contact = v != 0.0,
        ),
        real!("ACT_OMEGA_MIN", 0.0, 1e5, Vehicle, |c| c.vehicle.omega_min),
        real!("ACT_OMEGA_MAX", 1.0, 1e5, Vehicle, |c| c.vehicle.omega_max),
        real!("ACT_MOTOR_TAU", 0.0, 10.0, Vehicle, |c| c.vehicle.motor_tau),
        real!("ACT_TILT_MAX", 1e-3, 1.57, Vehicle, |c| c.vehicle.tilt_max),
        real!("ACT_TILT_RATE", 1e-3, 1e3, Vehicle, |c| c
            .vehicle
            .tilt_rate_max),
        real!("ACT_SERVO_TAU", 0.0, 10.0, Vehicle, |c| c.vehicle.servo_tau),
    ];
    d.extend(gain_defs());
    d.push(int(
        "SMC_LAW",
        0.0,
        1.0,
        false,
        ParamGroup::Gains,
        |c| match c.gains.law {
            SmcLaw::Literal => 0.0,
            SmcLaw::Rotated => 1.0,
        },
        |c, v| {
            c.gains.law = if v == 0.0 {
                SmcLaw::Literal
            } else {
                SmcLaw::Rotated
            }
        },
    ));
    d.extend([
        real!("WIND_N", -100.0, 100.0, Wind, |c| c.wind.mean_n[0]),
        real!("WIND_E", -100.0, 100.0, Wind, |c| c.wind.mean_n[1]),
        real!("WIND_D", -100.0, 100.0, Wind, |c| c.wind.mean_n[2]),
        real!("WIND_GUST", 0.0, 100.0, Wind, |c| c.wind.gust_amplitude),
        real!("WIND_GUST_T", 1e-2, 1e4, Wind, |c| c.wind.gust_period_s),
        real!("WIND_DRAG", 0.0, 100.0, Wind, |c| c.wind.drag_coeff),
        int(
            "WIND_SEED",
            0.0,
            f64::from(i32::MAX),
            false,
            ParamGroup::Wind,
            |c| c.wind.seed as f64,
            |c, v| c.wind.seed = v as u64,
        ),
    ]);
    // Appended last so the indices of every earlier parameter stay what clients cached.
    d.push(real!("COM_OBL_LAND_T", 0.0, 3600.0, Autopilot, |c| c
        .ap
        .obl_land_t));
    // Link faults (simulation only, appended): take effect at the next datagram.
    d.extend([
        real!("SIM_API_LOSS", 0.0, 100.0, Autopilot, |c| c
            .ap
            .link_faults
            .loss_pct[0]),
        real!("SIM_API_LAT_MS", 0.0, 10_000.0, Autopilot, |c| c
            .ap
            .link_faults
            .latency_ms[0]),
        real!("SIM_API_JIT_MS", 0.0, 10_000.0, Autopilot, |c| c
            .ap
            .link_faults
            .jitter_ms[0]),
        real!("SIM_GCS_LOSS", 0.0, 100.0, Autopilot, |c| c
            .ap
            .link_faults
            .loss_pct[1]),
        real!("SIM_GCS_LAT_MS", 0.0, 10_000.0, Autopilot, |c| c
            .ap
            .link_faults
            .latency_ms[1]),
        real!("SIM_GCS_JIT_MS", 0.0, 10_000.0, Autopilot, |c| c
            .ap
            .link_faults
            .jitter_ms[1]),
        int(
            "SIM_LINK_SEED",
            0.0,
            f64::from(i32::MAX),
            false,
            ParamGroup::Autopilot,
            |c| c.ap.link_faults.seed as f64,
            |c, v| c.ap.link_faults.seed = v as u64,
        ),
    ]);
    // GCS data-link loss and the geofence action (PX4 names, types and defaults; appended).
    d.extend([
        int(
            "COM_DL_LOSS_T",
            1.0,
            300.0,
            false,
            ParamGroup::Autopilot,
            |c| c.ap.dl_loss_t,
            |c, v| c.ap.dl_loss_t = v,
        ),
        int(
            "NAV_DLL_ACT",
            0.0,
            6.0,
            false,
            ParamGroup::Autopilot,
            |c| f64::from(c.ap.nav_dll_act),
            |c, v| c.ap.nav_dll_act = v as i32,
        ),
        int(
            "COM_DLL_EXCEPT",
            0.0,
            31.0,
            false,
            ParamGroup::Autopilot,
            |c| f64::from(c.ap.dll_except),
            |c, v| c.ap.dll_except = v as i32,
        ),
        int(
            "GF_ACTION",
            0.0,
            5.0,
            false,
            ParamGroup::Autopilot,
            |c| f64::from(c.ap.gf_action),
            |c, v| c.ap.gf_action = v as i32,
        ),
    ]);
    d.extend(sensor_defs());
    // Plant mismatch (simulation only, appended): the true plant's mass and inertia as multiples
    // of the nominal ones the SMC uses (whether a heavy plant still hovers is up to ACT_OMEGA_MAX).
    d.extend([
        real!("SIM_MASS_SCALE", 0.1, 10.0, Plant, |c| c.plant.mass_scale),
        real!("SIM_INERT_SCALE", 0.1, 10.0, Plant, |c| c
            .plant
            .inertia_scale),
    ]);
    d
}

/// Sensors and estimator (appended: earlier indices stay what clients cached). Ranges keep
/// every figure physical; cross-field checks are [`SensorConfig::validate`]'s.
fn sensor_defs() -> Vec<ParamDef> {
    macro_rules! sens {
        ($name:expr, $min:expr, $max:expr, |$c:ident| $field:expr) => {
            ParamDef {
                name: $name,
                ty: ParamType::Real32,
                min: $min,
                max: $max,
                read_only: false,
                group: ParamGroup::Sensors,
                get: |$c: &Config| $field,
                set: |$c: &mut Config, v: f64| $field = v,
            }
        };
    }
    macro_rules! ms {
        ($name:expr, $max:expr, |$c:ident| $field:expr) => {
            ParamDef {
                name: $name,
                ty: ParamType::Real32,
                min: 0.0,
                max: $max,
                read_only: false,
                group: ParamGroup::Sensors,
                get: |$c: &Config| $field * 1e3,
                set: |$c: &mut Config, v: f64| $field = v * 1e-3,
            }
        };
    }
    let int = |name, min, max, get: fn(&Config) -> f64, set: fn(&mut Config, f64)| ParamDef {
        name,
        ty: ParamType::Int32,
        min,
        max,
        read_only: false,
        group: ParamGroup::Sensors,
        get,
        set,
    };
    let mut d = vec![
        int(
            "SIM_SENS_PROF",
            0.0,
            2.0,
            |c| match c.sensors.profile {
                Profile::Ideal => 0.0,
                Profile::Vision => 1.0,
                Profile::Gnss => 2.0,
            },
            |c, v| c.sensors.profile = [Profile::Ideal, Profile::Vision, Profile::Gnss][v as usize],
        ),
        int(
            "SIM_SENS_SEED",
            0.0,
            f64::from(i32::MAX),
            |c| c.sensors.seed as f64,
            |c, v| c.sensors.seed = v as u64,
        ),
        sens!("SIM_GYRO_NOISE", 0.0, 1.0, |c| c.sensors.base.gyro_noise),
        sens!("SIM_GYRO_RW", 0.0, 1.0, |c| c.sensors.base.gyro_bias_rw),
        sens!("SIM_GYRO_BIAS", 0.0, 1.0, |c| c.sensors.base.gyro_bias_on),
        sens!("SIM_ACC_NOISE", 0.0, 10.0, |c| c.sensors.base.accel_noise),
        sens!("SIM_ACC_RW", 0.0, 10.0, |c| c.sensors.base.accel_bias_rw),
        sens!("SIM_ACC_BIAS", 0.0, 10.0, |c| c.sensors.base.accel_bias_on),
        sens!("SIM_MAG_NOISE", 0.0, 1.0, |c| c.sensors.base.mag_noise),
        sens!("SIM_BARO_NOISE", 0.0, 100.0, |c| c.sensors.base.baro_noise),
        sens!("SIM_BARO_DRIFT", 0.0, 10.0, |c| c.sensors.base.baro_drift),
        sens!("SIM_EV_RATE", 1.0, 1000.0, |c| c.sensors.ev.rate_hz),
        sens!("SIM_EV_NOISE", 0.0, 10.0, |c| c.sensors.ev.noise_h),
        sens!("SIM_EV_NOISE_V", 0.0, 10.0, |c| c.sensors.ev.noise_v),
        ms!("SIM_EV_DELAY", 500.0, |c| c.sensors.ev.delay_s),
        sens!("SIM_GPS_RATE", 1.0, 1000.0, |c| c.sensors.gps.rate_hz),
        sens!("SIM_GPS_NOISE_H", 0.0, 100.0, |c| c.sensors.gps.noise_h),
        sens!("SIM_GPS_NOISE_V", 0.0, 100.0, |c| c.sensors.gps.noise_v),
        sens!("SIM_GPS_VNOISE", 0.0, 10.0, |c| c.sensors.gps.vel_noise),
        ms!("SIM_GPS_DELAY", 500.0, |c| c.sensors.gps.delay_s),
        int(
            "EKF2_PREDICT_US",
            1000.0,
            50_000.0,
            |c| (c.sensors.predict_s * 1e6).round(),
            |c, v| c.sensors.predict_s = v * 1e-6,
        ),
        ms!("EKF2_EV_DELAY", 500.0, |c| c.sensors.ev_delay_s),
        ms!("EKF2_GPS_DELAY", 500.0, |c| c.sensors.gps_delay_s),
        sens!("EKF2_EVP_GATE", 1.0, 100.0, |c| c.sensors.ev_gate),
        sens!("EKF2_GPS_P_GATE", 1.0, 100.0, |c| c.sensors.gps_p_gate),
        sens!("EKF2_GPS_V_GATE", 1.0, 100.0, |c| c.sensors.gps_v_gate),
        sens!("EKF2_MAG_GATE", 1.0, 100.0, |c| c.sensors.mag_gate),
        int(
            "EKF2_NOAID_TOUT",
            500_000.0,
            1e9,
            |c| (c.sensors.noaid_tout_s * 1e6).round(),
            |c, v| c.sensors.noaid_tout_s = v * 1e-6,
        ),
        sens!("SIM_SPREAD", 0.0, 0.5, |c| c.sensors.spread),
        int(
            "EKF2_HGT_REF",
            0.0,
            3.0,
            |c| f64::from(c.sensors.hgt_ref),
            |c, v| c.sensors.hgt_ref = v as u8,
        ),
        int(
            "EKF2_BARO_CTRL",
            0.0,
            1.0,
            |c| f64::from(u8::from(c.sensors.baro_ctrl)),
            |c, v| c.sensors.baro_ctrl = v != 0.0,
        ),
        sens!("EKF2_BARO_NOISE", 0.001, 15.0, |c| c.sensors.baro_noise),
        sens!("EKF2_BARO_GATE", 1.0, 100.0, |c| c.sensors.baro_gate),
    ];
    let wind = |name, min, max, get: fn(&Config) -> f64, set: fn(&mut Config, f64)| ParamDef {
        name,
        ty: ParamType::Real32,
        min,
        max,
        read_only: false,
        group: ParamGroup::Wind,
        get,
        set,
    };
    d.extend([
        wind(
            "WIND_TURB",
            0.0,
            50.0,
            |c| c.turbulence.w20,
            |c, v| c.turbulence.w20 = v,
        ),
        wind(
            "WIND_TURB_ALT",
            0.1,
            300.0,
            |c| c.turbulence.altitude_m,
            |c, v| c.turbulence.altitude_m = v,
        ),
        wind(
            "WIND_TURB_V",
            0.1,
            100.0,
            |c| c.turbulence.airspeed,
            |c, v| c.turbulence.airspeed = v,
        ),
    ]);
    let fault = |name, min, max, ty, get: fn(&Config) -> f64, set: fn(&mut Config, f64)| ParamDef {
        name,
        ty,
        min,
        max,
        read_only: false,
        group: ParamGroup::Faults,
        get,
        set,
    };
    let r = ParamType::Real32;
    d.extend([
        fault(
            "SIM_MOT1_EFF",
            0.05,
            1.0,
            r,
            |c| c.faults.rotor_eff[0],
            |c, v| c.faults.rotor_eff[0] = v,
        ),
        fault(
            "SIM_MOT2_EFF",
            0.05,
            1.0,
            r,
            |c| c.faults.rotor_eff[1],
            |c, v| c.faults.rotor_eff[1] = v,
        ),
        fault(
            "SIM_MOT3_EFF",
            0.05,
            1.0,
            r,
            |c| c.faults.rotor_eff[2],
            |c, v| c.faults.rotor_eff[2] = v,
        ),
        fault(
            "SIM_TILT_STUCK",
            0.0,
            3.0,
            ParamType::Int32,
            |c| f64::from(c.faults.tilt_stuck),
            |c, v| c.faults.tilt_stuck = v as i32,
        ),
        fault(
            "SIM_TILT_ANGLE",
            -89.0,
            89.0,
            r,
            |c| c.faults.tilt_angle_rad.to_degrees(),
            |c, v| c.faults.tilt_angle_rad = v.to_radians(),
        ),
        fault(
            "SIM_FAIL_T",
            0.0,
            1e6,
            r,
            |c| c.faults.at_s,
            |c, v| c.faults.at_s = v,
        ),
        fault(
            "SIM_FAIL_DET_T",
            -1.0,
            60.0,
            r,
            |c| c.faults.detect_s,
            |c, v| c.faults.detect_s = v,
        ),
        fault(
            "SIM_POS_DROPOUT",
            0.0,
            1.0,
            ParamType::Int32,
            |c| f64::from(u8::from(c.faults.pos_dropout)),
            |c, v| c.faults.pos_dropout = v != 0.0,
        ),
        fault(
            "SIM_BARO_FAULT",
            0.0,
            2.0,
            ParamType::Int32,
            |c| f64::from(c.faults.baro_fault),
            |c, v| c.faults.baro_fault = v as u8,
        ),
        fault(
            "SIM_BARO_JUMP",
            -1000.0,
            1000.0,
            r,
            |c| c.faults.baro_jump_m,
            |c, v| c.faults.baro_jump_m = v,
        ),
    ]);
    d
}

/// The parameter table over a [`Config`]. Index order is the order of [`ParamTable::defs`].
#[derive(Debug, Clone)]
pub struct ParamTable {
    defs: Vec<ParamDef>,
    config: Config,
}

impl ParamTable {
    /// A table over `config` (which should already be valid; see [`ParamTable::validate_config`]).
    pub fn new(config: Config) -> Self {
        ParamTable {
            defs: all_defs(),
            config,
        }
    }

    /// The configuration the table holds.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Every parameter's definition, in index order.
    pub fn defs(&self) -> &[ParamDef] {
        &self.defs
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.defs.len()
    }

    /// The table has no parameters.
    pub fn is_empty(&self) -> bool {
        self.defs.is_empty()
    }

    /// Index of parameter `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.defs.iter().position(|d| d.name == name)
    }

    /// Name and typed value of entry `index`.
    pub fn get(&self, index: usize) -> Option<(&'static str, ParamValue)> {
        let d = self.defs.get(index)?;
        Some((d.name, typed(d.ty, (d.get)(&self.config))))
    }

    /// Value as f64 by name.
    pub fn value(&self, name: &str) -> Option<f64> {
        let i = self.index_of(name)?;
        Some((self.defs[i].get)(&self.config))
    }

    /// Sets `name` to `value` if it is finite, in range, integral for INT32 params, and leaves the
    /// whole configuration valid. On error nothing changes.
    ///
    /// A REAL32 value sent for an INT32 param (a C-cast client) is accepted when integral; an
    /// INT32 sent for a REAL32 param is converted.
    ///
    /// # Errors
    /// [`ParamSetError`] saying why; the caller echoes the old value.
    pub fn set(&mut self, name: &str, value: ParamValue) -> Result<ParamChange, ParamSetError> {
        let index = self
            .index_of(name)
            .ok_or_else(|| ParamSetError::UnknownName(name.to_string()))?;
        let v = match value {
            ParamValue::Int32(i) => f64::from(i),
            ParamValue::Real32(f) => f64::from(f),
        };
        self.set_f64(index, v)
    }

    /// As [`ParamTable::set`], by index and with an f64 value (the params file path).
    ///
    /// # Errors
    /// [`ParamSetError`] saying why.
    pub fn set_f64(&mut self, index: usize, v: f64) -> Result<ParamChange, ParamSetError> {
        let Some(d) = self.defs.get(index).copied() else {
            return Err(ParamSetError::UnknownName(format!("#{index}")));
        };
        if !v.is_finite() {
            return Err(ParamSetError::NotFinite { name: d.name });
        }
        if d.ty == ParamType::Int32 && v.fract() != 0.0 {
            return Err(ParamSetError::NotInteger {
                name: d.name,
                value: v,
            });
        }
        let old = (d.get)(&self.config);
        if d.read_only {
            if v == old {
                return Ok(ParamChange {
                    index,
                    group: d.group,
                });
            }
            return Err(ParamSetError::ReadOnly { name: d.name });
        }
        if v < d.min || v > d.max {
            return Err(ParamSetError::OutOfRange {
                name: d.name,
                value: v,
                min: d.min,
                max: d.max,
            });
        }
        let mut candidate = self.config.clone();
        (d.set)(&mut candidate, v);
        Self::validate_config(&candidate).map_err(|reason| ParamSetError::Invalid {
            name: d.name,
            reason,
        })?;
        self.config = candidate;
        Ok(ParamChange {
            index,
            group: d.group,
        })
    }

    /// The cross-field checks of the core (e.g. omega_max > omega_min, inertia triangle).
    ///
    /// # Errors
    /// The core's reason as text.
    pub fn validate_config(c: &Config) -> Result<(), String> {
        c.vehicle.validate().map_err(|e| e.to_string())?;
        if crate::core::Mixer::new(&c.vehicle).is_none() {
            return Err("effectiveness matrix M is singular for these k_t, k_d, l0".to_string());
        }
        c.gains.validate().map_err(|e| e.to_string())?;
        c.wind.validate().map_err(|e| e.to_string())?;
        c.ap.validate()?;
        c.sensors.validate()?;
        c.turbulence.validate().map_err(|e| e.to_string())?;
        Ok(())
    }
}

/// The typed wire value of a param given as f64.
fn typed(ty: ParamType, v: f64) -> ParamValue {
    match ty {
        ParamType::Int32 => ParamValue::Int32(v as i32),
        ParamType::Real32 => ParamValue::Real32(v as f32),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_short_upper_snake_and_unique() {
        let t = ParamTable::new(Config::default());
        let mut seen = std::collections::HashSet::new();
        for d in t.defs() {
            assert!(d.name.len() <= 16, "{}", d.name);
            assert!(d
                .name
                .chars()
                .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_'));
            assert!(seen.insert(d.name), "duplicate {}", d.name);
        }
    }

    #[test]
    fn defaults_are_inside_their_ranges() {
        let t = ParamTable::new(Config::default());
        for d in t.defs() {
            let v = (d.get)(t.config());
            assert!(
                v >= d.min && v <= d.max,
                "{} = {v} outside [{}, {}]",
                d.name,
                d.min,
                d.max
            );
        }
    }
}
