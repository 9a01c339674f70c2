//! The batched vehicle step: vehicles stepped in chunks of four or eight in struct-of-arrays
//! lanes, with the same result as [`Vehicle::step`] bit for bit.
//!
//! [`Vehicle::step`] is one long dependency chain (Euler angles -> SMC -> allocation -> four RK4
//! stages -> Euler angles) of scalar f64 arithmetic. Here a chunk of `W` vehicles is gathered
//! into lanes (`L`, `[f64; W]`), the chain runs once for the chunk, and the result is written
//! back into the vehicles. The vehicles stay the owners of their state, so every accessor, the
//! autopilot on top and the sensors/estimator see an ordinary [`Vehicle`].
//!
//! What runs in lanes: the Euler sines/cosines from the attitude, the SMC (both force and
//! torque laws, per-lane gains), the allocation M^-1 U with its limits and saturation flags,
//! detected-fault compensation, fault scaling and stuck tilts, ideal and lagged actuators, the
//! four RK4 derivatives of (5) with the tilt sin/cos series, quaternion renormalisation, the
//! contact test and the Euler angles of the result (three atan2), so sin/cos/atan2 are lane
//! versions of `fmath`'s fdlibm kernels ([`x4::trig`]). What runs per vehicle with the scalar
//! code: the setpoint acceptance, the wind gust and Dryden draws (libm sin, a per-vehicle PRNG),
//! the sensor noise draw, and the sensors and estimator of the `vision`/`gnss` profiles (their
//! scalar implementation in `sensors.rs`/`estimator.rs` is used as is). The rare branches in
//! which the scalar core calls libm or a long scalar routine (sin/cos beyond pi/4, atan2 of
//! zeros/infinities, the allocation's horizontal-force rescaling, the ground-contact levelling,
//! gimbal lock) run that scalar code for the lanes that take them, after the vector code.
//!
//! SIMD: `std::arch` runtime detection, no dependency. The kernel is generic straight-line
//! code over `[f64; W]` (`lanes.rs`, `trig.rs`, `kernel.rs`, `chunk.rs`), compiled twice: at
//! `W = 4` ([`x4`]) and at `W = 8` ([`x8`], x86-64 only). Three entries run one chunk step
//! each (the gather, the kernel and the write-back inlined into the entry, so all three are
//! compiled for its instruction set): [`SimdPath::Avx512`], 8 lanes with
//! `#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx512bw,fma")]` (one 512-bit
//! instruction per lane operation); [`SimdPath::Avx2`], 4 lanes with `avx2,fma` (256-bit);
//! [`SimdPath::Generic`], 4 lanes for the baseline target (SSE2 on x86-64, any CPU). [`detected_path`] picks the widest the CPU has;
//! `TILTSWARM_SIMD=avx512|avx2|generic` forces one ([`default_path`], a path the CPU lacks falls
//! back to the detected one). Rust never contracts `a * b + c` into an FMA and every lane
//! operation is a single IEEE operation (add, mul, div, sqrt, compare, bit select), so every
//! entry and the scalar core give identical bits; `tests/core_batch.rs` checks that over 10 s of
//! flight in hover, aggressive steps, saturation, on the ground, with wind, turbulence, a fault,
//! noise and spread parameters, on every path the CPU has. (`wide` and `pulp` were the
//! alternatives: `wide` adds a dependency for the same lane arithmetic, `pulp` one for the
//! dispatch that a few functions and a detection macro do here.)
//!
//! A batch whose length is not a multiple of `W` fills the unused lanes of its last chunk with
//! hovering vehicles of its own, stepped and never seen, when that chunk holds at least `W / 2`
//! vehicles; a smaller tail is stepped by the scalar [`Vehicle::step`] (the same result).
//! Vehicles of one call share `dt`.

#![allow(
    clippy::needless_range_loop,
    reason = "index loops over parallel per-axis / per-rotor lane arrays read like the paper's subscripts"
)]

use super::model::ExtForce;
use super::smc::Setpoint;
use super::vehicle::Vehicle;
use std::sync::atomic::{AtomicU8, Ordering};

/// The kernel at 4 lanes (the AVX2 and generic paths).
pub mod x4;

/// The kernel at 8 lanes (the AVX-512 path).
#[cfg(target_arch = "x86_64")]
pub mod x8;

/// Which kernel entry runs the lanes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimdPath {
    /// 512-bit AVX-512 (F, DQ, VL, BW; FMA enabled, never contracted): 8 f64 per instruction,
    /// chunks of 8 vehicles.
    Avx512,
    /// 256-bit AVX2 (+FMA enabled, never contracted): 4 f64 per instruction, chunks of 4.
    Avx2,
    /// The 4-lane kernel compiled for the baseline target (SSE2 on x86-64).
    Generic,
}

impl SimdPath {
    /// "avx512", "avx2" or "generic".
    pub fn name(self) -> &'static str {
        match self {
            SimdPath::Avx512 => "avx512",
            SimdPath::Avx2 => "avx2",
            SimdPath::Generic => "generic",
        }
    }

    /// The path named `s` (as [`SimdPath::name`] prints it).
    pub fn parse(s: &str) -> Option<SimdPath> {
        match s {
            "avx512" => Some(SimdPath::Avx512),
            "avx2" => Some(SimdPath::Avx2),
            "generic" => Some(SimdPath::Generic),
            _ => None,
        }
    }

    /// Vehicles per chunk on this path.
    pub fn lanes(self) -> usize {
        match self {
            SimdPath::Avx512 => 8,
            SimdPath::Avx2 | SimdPath::Generic => 4,
        }
    }

    /// Whether this CPU runs the path.
    pub fn supported(self) -> bool {
        match self {
            SimdPath::Avx512 => detected_path() == SimdPath::Avx512,
            SimdPath::Avx2 => detected_path() != SimdPath::Generic,
            SimdPath::Generic => true,
        }
    }

    /// Every path this CPU runs, widest first.
    pub fn all_supported() -> Vec<SimdPath> {
        [SimdPath::Avx512, SimdPath::Avx2, SimdPath::Generic]
            .into_iter()
            .filter(|p| p.supported())
            .collect()
    }
}

static DETECTED: AtomicU8 = AtomicU8::new(0);

/// The widest entry this CPU runs (detected once).
pub fn detected_path() -> SimdPath {
    match DETECTED.load(Ordering::Relaxed) {
        1 => SimdPath::Avx512,
        2 => SimdPath::Avx2,
        3 => SimdPath::Generic,
        _ => {
            let p = detect();
            let code = match p {
                SimdPath::Avx512 => 1,
                SimdPath::Avx2 => 2,
                SimdPath::Generic => 3,
            };
            DETECTED.store(code, Ordering::Relaxed);
            p
        }
    }
}

/// Whether this CPU has AVX2 and FMA (every CPU the avx512 path runs on has them too): the
/// scalar per-vehicle models (sensors, estimator) run an AVX2 build of themselves then.
pub fn has_avx2() -> bool {
    matches!(detected_path(), SimdPath::Avx512 | SimdPath::Avx2)
}

/// The environment variable that forces a path: `avx512`, `avx2` or `generic`.
pub const SIMD_ENV: &str = "TILTSWARM_SIMD";

/// The path a [`Batch::new`] runs: the one `TILTSWARM_SIMD` names if the CPU has it, else
/// [`detected_path`]. An unknown name or a path the CPU lacks is reported once on stderr.
pub fn default_path() -> SimdPath {
    let var = std::env::var(SIMD_ENV).ok();
    let (path, note) = choose_path(var.as_deref());
    if let Some(note) = note {
        static WARNED: std::sync::Once = std::sync::Once::new();
        WARNED.call_once(|| eprintln!("{note}"));
    }
    path
}

/// The path for a `TILTSWARM_SIMD` value (`None`: unset), and a note when the value is not
/// used (an unknown name, or a path the CPU lacks: then the detected path runs).
pub fn choose_path(var: Option<&str>) -> (SimdPath, Option<String>) {
    let Some(s) = var else {
        return (detected_path(), None);
    };
    match SimdPath::parse(s.trim()) {
        Some(p) if p.supported() => (p, None),
        found => {
            let why = if found.is_some() {
                "this CPU lacks it"
            } else {
                "expected avx512, avx2 or generic"
            };
            let d = detected_path();
            (
                d,
                Some(format!("{SIMD_ENV}={s}: {why}; running {}", d.name())),
            )
        }
    }
}

#[cfg(target_arch = "x86_64")]
fn detect() -> SimdPath {
    if is_x86_feature_detected!("avx512f")
        && is_x86_feature_detected!("avx2")
        && is_x86_feature_detected!("avx512dq")
        && is_x86_feature_detected!("avx512vl")
        && is_x86_feature_detected!("avx512bw")
        && is_x86_feature_detected!("fma")
    {
        SimdPath::Avx512
    } else if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
        SimdPath::Avx2
    } else {
        SimdPath::Generic
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn detect() -> SimdPath {
    SimdPath::Generic
}

/// What a batch steps: a [`Vehicle`], or a record holding one (the runtime's slots).
pub trait AsVehicle {
    /// The vehicle.
    fn vehicle(&self) -> &Vehicle;
    /// The vehicle, to step.
    fn vehicle_mut(&mut self) -> &mut Vehicle;
}

impl AsVehicle for Vehicle {
    #[inline(always)]
    fn vehicle(&self) -> &Vehicle {
        self
    }
    #[inline(always)]
    fn vehicle_mut(&mut self) -> &mut Vehicle {
        self
    }
}

#[derive(Debug, Clone)]
enum Inner {
    W4(x4::chunk::Chunker),
    #[cfg(target_arch = "x86_64")]
    W8(x8::chunk::Chunker),
}

/// The batch stepper: the kernel entry, the lanes of the vehicles' configuration for each
/// chunk (kept while the vehicles' configuration is unchanged) and the per-step buffers.
/// Chunk `i` is vehicles `W i..W i + W` of the slice given to [`Batch::step`]; keep one batch
/// per fleet that is stepped together.
#[derive(Debug, Clone)]
pub struct Batch {
    path: SimdPath,
    inner: Inner,
}

impl Default for Batch {
    fn default() -> Self {
        Batch::new()
    }
}

impl Batch {
    /// A batch on [`default_path`] (the detected path unless `TILTSWARM_SIMD` says otherwise).
    pub fn new() -> Batch {
        Batch::with_path(default_path())
    }

    /// A batch on `path` (a path the CPU lacks runs as [`detected_path`]).
    pub fn with_path(path: SimdPath) -> Batch {
        let path = if path.supported() {
            path
        } else {
            detected_path()
        };
        let inner = match path {
            #[cfg(target_arch = "x86_64")]
            SimdPath::Avx512 => Inner::W8(x8::chunk::Chunker::new(run8_avx512)),
            #[cfg(target_arch = "x86_64")]
            SimdPath::Avx2 => Inner::W4(x4::chunk::Chunker::new(run4_avx2)),
            _ => Inner::W4(x4::chunk::Chunker::new(run4_generic)),
        };
        Batch { path, inner }
    }

    /// The kernel entry this batch runs.
    pub fn path(&self) -> SimdPath {
        self.path
    }

    /// Steps the vehicle of `items[i]` toward `setpoints[i]` by `dt`: the same as
    /// [`Vehicle::step`] on each.
    ///
    /// # Panics
    /// If the slices differ in length.
    pub fn step<T: AsVehicle>(&mut self, items: &mut [T], setpoints: &[Setpoint], dt: f64) {
        match &mut self.inner {
            Inner::W4(c) => c.step(items, setpoints, dt),
            #[cfg(target_arch = "x86_64")]
            Inner::W8(c) => c.step(items, setpoints, dt),
        }
    }
}

/// Steps `vehicles[i]` toward `setpoints[i]` by `dt` with a fresh [`Batch`] on `path` (tests;
/// a caller stepping repeatedly keeps its [`Batch`]).
pub fn step_with(path: SimdPath, vehicles: &mut [Vehicle], setpoints: &[Setpoint], dt: f64) {
    Batch::with_path(path).step(vehicles, setpoints, dt);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx512bw,fma")]
fn chunk8_avx512(w: x8::chunk::Work<'_, '_>) {
    x8::chunk::body(w)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn chunk4_avx2(w: x4::chunk::Work<'_, '_>) {
    x4::chunk::body(w)
}

#[inline(never)]
fn run4_generic(w: x4::chunk::Work<'_, '_>) {
    x4::chunk::body(w)
}

#[cfg(target_arch = "x86_64")]
#[allow(
    unsafe_code,
    reason = "calls the AVX-512 chunk step, a target_feature function"
)]
fn run8_avx512(w: x8::chunk::Work<'_, '_>) {
    // SAFETY: `Batch::with_path` installs this entry only when the runtime detection found
    // AVX-512 F/DQ/VL/BW and FMA.
    unsafe { chunk8_avx512(w) }
}

#[cfg(target_arch = "x86_64")]
#[allow(
    unsafe_code,
    reason = "calls the AVX2 chunk step, a target_feature function"
)]
fn run4_avx2(w: x4::chunk::Work<'_, '_>) {
    // SAFETY: `Batch::with_path` installs this entry only when the runtime detection found
    // AVX2 and FMA.
    unsafe { chunk4_avx2(w) }
}

/// Hints the cache to fetch `bytes` bytes from `p` on (no effect on results).
#[inline(always)]
#[allow(unsafe_code, reason = "_mm_prefetch is an unsafe intrinsic")]
pub(crate) fn prefetch(p: *const i8, bytes: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        for off in (0..bytes).step_by(64) {
            // SAFETY: a prefetch never faults and reads nothing into the program; the address
            // is inside the caller's slice.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(off)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (p, bytes);
}

/// Prefetches one vehicle, a fixed number of lines (the loop unrolls into that many
/// instructions; choosing only the lines of the per-step fields cost more in address
/// arithmetic than it saved).
#[inline(always)]
#[allow(unsafe_code, reason = "_mm_prefetch is an unsafe intrinsic")]
pub(crate) fn prefetch_hot(v: *const Vehicle) {
    const LINES: usize = std::mem::size_of::<Vehicle>().div_ceil(64);
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let p = v.cast::<i8>();
        for k in 0..LINES {
            // SAFETY: a prefetch never faults and reads nothing into the program.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(64 * k)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = v;
}

/// What the per-vehicle bookkeeping decides for one lane before the transpose.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LaneFlags {
    armed: bool,
    measured: bool,
    onboard: bool,
    libm_trig: bool,
    /// Faults or wind configured: `fw` holds this step's values. Otherwise `fw` is left as it
    /// was (another vehicle's, or neutral) and the lane takes [`FaultWind::NEUTRAL`].
    special: bool,
    fw: FaultWind,
}

/// The faults in force and the wind of one lane for one step.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FaultWind {
    detected: bool,
    fault_on: bool,
    stuck: [Option<f64>; 3],
    rotor_eff: [f64; 3],
    fscale: [f64; 3],
    omega_max_p: f64,
    ext: [ExtForce; 3],
}

impl FaultWind {
    /// No fault, no wind: effectiveness 1, scale 1, no external force.
    pub(crate) const NEUTRAL: FaultWind = FaultWind {
        detected: false,
        fault_on: false,
        stuck: [None; 3],
        rotor_eff: [1.0; 3],
        fscale: [1.0; 3],
        omega_max_p: 0.0,
        ext: [ExtForce {
            base_n: [0.0; 3],
            drag: 0.0,
        }; 3],
    };
}

impl LaneFlags {
    /// No vehicle's flags: disarmed, no sensors, no fault, no wind.
    pub(crate) const NEUTRAL: LaneFlags = LaneFlags {
        armed: false,
        measured: false,
        onboard: false,
        libm_trig: false,
        special: false,
        fw: FaultWind::NEUTRAL,
    };
}

/// The bookkeeping of `Vehicle::step_once` up to the SMC for one vehicle, in the same order:
/// the setpoint acceptance (the scalar step's own, [`Vehicle::accept_setpoint`]), the
/// controller's input source, faults in force, the wind and turbulence draws.
#[inline(always)]
pub(crate) fn lane_flags(f: &mut LaneFlags, v: &mut Vehicle, sp: &Setpoint, dt: f64) {
    v.accept_setpoint(sp);
    let t0 = v.state.t;
    // Field by field into the caller's flags (a returned struct was copied by memcpy).
    f.armed = v.armed;
    f.measured = v.onboard_active || v.noise_active;
    f.onboard = v.onboard_active;
    f.libm_trig = !v.onboard_active && v.noise_active;
    f.special = v.faults_active || v.wind_active;
    if !f.special {
        return;
    }
    let fw = &mut f.fw;
    *fw = FaultWind::NEUTRAL;
    if v.faults_active {
        let fl = &v.cold.faults;
        fw.omega_max_p = v.cold.params.omega_max;
        fw.rotor_eff = fl.rotor_eff;
        fw.detected = fl.detected_after_s.is_some_and(|d| t0 >= fl.from_t + d);
        if t0 >= fl.from_t {
            fw.fault_on = true;
            fw.fscale = fl.rotor_eff.map(f64::sqrt);
            fw.stuck = fl.tilt_stuck;
        }
    }
    if v.wind_active {
        let mut ext = [
            v.ext_force(t0),
            v.ext_force(t0 + 0.5 * dt),
            v.ext_force(t0 + dt),
        ];
        let cd = v.cold.wind.drag_coeff;
        if let Some(d) = v.cold.turbulence.as_mut() {
            // One draw per step, held over the RK4 stages, as the scalar step.
            let gu = d.step(dt);
            for e in &mut ext {
                for i in 0..3 {
                    e.base_n[i] += cd * gu[i];
                }
            }
        }
        fw.ext = ext;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{SmcGains, VehicleParams};

    /// The sensors' and the estimator's AVX2 builds run on every CPU that has AVX2 and FMA,
    /// the ones whose batch runs the avx512 path included.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn has_avx2_follows_the_cpu() {
        assert_eq!(
            has_avx2(),
            is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")
        );
    }

    #[test]
    fn simd_env_values() {
        assert_eq!(choose_path(None), (detected_path(), None));
        assert_eq!(choose_path(Some("generic")), (SimdPath::Generic, None));
        assert_eq!(choose_path(Some(" avx2 ")).0, {
            if SimdPath::Avx2.supported() {
                SimdPath::Avx2
            } else {
                detected_path()
            }
        });
        let (p, note) = choose_path(Some("sse9"));
        assert_eq!(p, detected_path());
        assert!(note.unwrap().contains("expected avx512, avx2 or generic"));
        if !SimdPath::Avx512.supported() {
            let (p, note) = choose_path(Some("avx512"));
            assert_eq!(p, detected_path());
            assert!(note.unwrap().contains("lacks"));
        }
    }

    #[test]
    fn hover_chunk_matches_scalar_bits() {
        let mk = |i: usize| {
            Vehicle::new_hovering(
                VehicleParams::default(),
                SmcGains::default(),
                [i as f64, 0.0, -2.0],
                0.1 * i as f64,
            )
            .unwrap()
        };
        for path in SimdPath::all_supported() {
            let mut a: Vec<Vehicle> = (0..6).map(mk).collect();
            let mut b = a.clone();
            let mut batch = Batch::with_path(path);
            let sps: Vec<Setpoint> = (0..6)
                .map(|i| Setpoint::hold([i as f64 + 0.5, 0.3, -2.5], 0.2))
                .collect();
            for _ in 0..500 {
                batch.step(&mut a, &sps, 1e-3);
                for (v, s) in b.iter_mut().zip(&sps) {
                    v.step(1e-3, s);
                }
            }
            for (x, y) in a.iter().zip(&b) {
                assert_eq!(x.state(), y.state());
                assert_eq!(x.allocation(), y.allocation());
            }
        }
    }
}
