//! The batched vehicle step: vehicles stepped four at a time in struct-of-arrays lanes, with
//! the same result as [`Vehicle::step`] bit for bit.
//!
//! [`Vehicle::step`] is one long dependency chain (Euler angles -> SMC -> allocation -> four RK4
//! stages -> Euler angles) of scalar f64 arithmetic. Here a chunk of four vehicles is gathered
//! into lanes ([`lanes::L`], `[f64; 4]`), the chain runs once for the four, and the result is
//! written back into the vehicles. The vehicles stay the owners of their state, so every
//! accessor, the autopilot on top and the sensors/estimator see an ordinary [`Vehicle`].
//!
//! What runs in lanes: the Euler sines/cosines from the attitude, the SMC (both force and
//! torque laws, per-lane gains), the allocation M^-1 U with its limits and saturation flags,
//! detected-fault compensation, fault scaling and stuck tilts, ideal and lagged actuators, the
//! four RK4 derivatives of (5) with the tilt sin/cos series, quaternion renormalisation, the
//! contact test and the Euler angles of the result (three atan2), so sin/cos/atan2 are lane
//! versions of `fmath`'s fdlibm kernels ([`trig`]). What runs per vehicle with the scalar code:
//! the setpoint check, the wind gust and Dryden draws (libm sin, a per-vehicle PRNG), the
//! sensor noise draw, and the sensors and estimator of the `vision`/`gnss` profiles (their
//! scalar implementation in `sensors.rs`/`estimator.rs` is used as is). The rare branches in
//! which the scalar core calls libm or a long scalar routine (sin/cos beyond pi/4, atan2 of
//! zeros/infinities, the allocation's horizontal-force rescaling, the ground-contact levelling,
//! gimbal lock) run that scalar code for the lanes that take them, after the vector code.
//!
//! SIMD: `std::arch` runtime detection, no dependency. The kernel is generic straight-line
//! code over `[f64; 4]` ([`lanes`]); one entry compiles it with `#[target_feature(enable =
//! "avx2,fma")]` (chosen when `is_x86_feature_detected!` says the CPU has both), the other
//! without (any CPU). Rust never contracts `a * b + c` into an FMA and every lane operation is
//! a single IEEE operation (add, mul, div, sqrt, compare, bit select), so both entries and the
//! scalar core give identical bits; `tests/core_batch.rs` checks that over 10 s of flight in
//! hover, aggressive steps, saturation, on the ground, with wind, turbulence, a fault, noise and
//! spread parameters, on both entries. (`wide` and `pulp` were the alternatives: `wide` adds a
//! dependency for the same lane arithmetic, `pulp` one for the dispatch that two functions and
//! a detection macro do here.)
//!
//! A batch whose length is not a multiple of four steps its last vehicles with the scalar
//! [`Vehicle::step`] (the same result). Vehicles of one call share `dt`.

#![allow(
    clippy::needless_range_loop,
    reason = "index loops over parallel per-axis / per-rotor lane arrays read like the paper's subscripts"
)]

mod kernel;
pub mod lanes;
pub mod trig;

use super::mixer::Allocation;
use super::model::ExtForce;
use super::params::SmcLaw;
use super::smc::Setpoint;
use super::vehicle::{Vehicle, VehicleState, MAX_STEP_S};
use kernel::{ChunkIn, ChunkOut};
use lanes::{L, M};
use std::sync::atomic::{AtomicU8, Ordering};

/// Which kernel entry runs the lanes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimdPath {
    /// 256-bit AVX2 (+FMA enabled, never contracted): 4 f64 per instruction.
    Avx2,
    /// The same kernel compiled for the baseline target (SSE2 on x86-64).
    Generic,
}

impl SimdPath {
    /// "avx2" or "generic".
    pub fn name(self) -> &'static str {
        match self {
            SimdPath::Avx2 => "avx2",
            SimdPath::Generic => "generic",
        }
    }
}

static DETECTED: AtomicU8 = AtomicU8::new(0);

/// The fastest entry this CPU runs (detected once).
pub fn detected_path() -> SimdPath {
    match DETECTED.load(Ordering::Relaxed) {
        1 => SimdPath::Avx2,
        2 => SimdPath::Generic,
        _ => {
            let p = detect();
            DETECTED.store(if p == SimdPath::Avx2 { 1 } else { 2 }, Ordering::Relaxed);
            p
        }
    }
}

#[cfg(target_arch = "x86_64")]
fn detect() -> SimdPath {
    if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
        SimdPath::Avx2
    } else {
        SimdPath::Generic
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn detect() -> SimdPath {
    SimdPath::Generic
}

/// The batch stepper: the lanes of the vehicles' configuration for each chunk of four (kept
/// while the vehicles' configuration is unchanged) and the per-step buffers. Chunk `i` is
/// vehicles `4i..4i + 4` of the slice given to [`Batch::step`], or the four given to
/// [`Batch::step4`] with index `i`.
#[derive(Debug, Clone)]
pub struct Batch {
    path: SimdPath,
    params: Vec<(kernel::ParamLanes, [u64; 4])>,
    chunk: Box<ChunkIn>,
    out: Box<ChunkOut>,
}

impl Default for Batch {
    fn default() -> Self {
        Batch::new()
    }
}

impl Batch {
    /// A batch on the detected path.
    pub fn new() -> Batch {
        Batch::with_path(detected_path())
    }

    /// A batch on `path` (a path the CPU lacks runs as [`SimdPath::Generic`]).
    pub fn with_path(path: SimdPath) -> Batch {
        let path = if path == SimdPath::Avx2 && detected_path() != SimdPath::Avx2 {
            SimdPath::Generic
        } else {
            path
        };
        Batch {
            path,
            params: Vec::new(),
            chunk: Box::default(),
            out: Box::default(),
        }
    }

    /// The kernel entry this batch runs.
    pub fn path(&self) -> SimdPath {
        self.path
    }

    /// Steps `vehicles[i]` toward `setpoints[i]` by `dt`: the same as [`Vehicle::step`] on
    /// each. A tail of fewer than four vehicles is stepped by [`Vehicle::step`].
    ///
    /// # Panics
    /// If the slices differ in length.
    pub fn step(&mut self, vehicles: &mut [Vehicle], setpoints: &[Setpoint], dt: f64) {
        assert_eq!(vehicles.len(), setpoints.len(), "one setpoint per vehicle");
        let n = vehicles.len();
        let base = vehicles.as_ptr();
        let mut vs = vehicles.chunks_exact_mut(4);
        let mut ss = setpoints.chunks_exact(4);
        for (ci, (v, s)) in (&mut vs).zip(&mut ss).enumerate() {
            // The chunk after next is fetched while this one computes: at 10,000 vehicles the
            // fleet is far beyond L2, and the gather would wait on each line.
            let ahead = 4 * (ci + 2);
            if ahead + 4 <= n {
                for j in 0..4 {
                    prefetch_hot(base.wrapping_add(ahead + j));
                }
            }
            let [a, b, c, d] = v else { unreachable!() };
            self.step4(ci, [a, b, c, d], [&s[0], &s[1], &s[2], &s[3]], dt);
        }
        for (v, s) in vs.into_remainder().iter_mut().zip(ss.remainder()) {
            v.step(dt, s);
        }
    }

    /// Four vehicles, each with its setpoint, one `dt`, as chunk `chunk` (the runtime's entry:
    /// its vehicles live in their slots). The same as [`Vehicle::step`] on each.
    pub fn step4(&mut self, chunk: usize, mut vs: [&mut Vehicle; 4], sps: [&Setpoint; 4], dt: f64) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        if self.params.len() <= chunk {
            self.params
                .resize(chunk + 1, (kernel::ParamLanes::default(), [0; 4]));
        }
        if dt > MAX_STEP_S {
            // Split as `Vehicle::step` does.
            let n = (dt / MAX_STEP_S).ceil();
            let h = dt / n;
            for _ in 0..n as u64 {
                self.step4_once(chunk, &mut vs, &sps, h);
            }
        } else {
            self.step4_once(chunk, &mut vs, &sps, dt);
        }
    }

    fn step4_once(
        &mut self,
        chunk: usize,
        vs: &mut [&mut Vehicle; 4],
        sps: &[&Setpoint; 4],
        dt: f64,
    ) {
        if let Some(next) = self.params.get(chunk + 2) {
            prefetch(
                (next as *const (kernel::ParamLanes, [u64; 4])).cast(),
                std::mem::size_of_val(next),
            );
        }
        let (p, ids) = &mut self.params[chunk];
        for l in 0..4 {
            if ids[l] != vs[l].cfg_id {
                gather_params(p, l, vs[l]);
                ids[l] = vs[l].cfg_id;
            }
        }
        let c = &mut *self.chunk;
        gather(c, vs, sps, dt);
        c.any_armed = c.armed.any();
        c.any_literal = p.literal.and(c.armed).any();
        run_kernel(self.path, p, c, &mut self.out);
        for l in 0..4 {
            scatter(&self.out, l, vs[l], dt);
        }
    }
}

/// Steps `vehicles[i]` toward `setpoints[i]` by `dt` with a fresh [`Batch`] on `path` (tests;
/// a caller stepping repeatedly keeps its [`Batch`]).
pub fn step_with(path: SimdPath, vehicles: &mut [Vehicle], setpoints: &[Setpoint], dt: f64) {
    Batch::with_path(path).step(vehicles, setpoints, dt);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn kernel_avx2(p: &kernel::ParamLanes, c: &ChunkIn, out: &mut ChunkOut) {
    kernel::step(p, c, out)
}

#[inline(never)]
fn kernel_generic(p: &kernel::ParamLanes, c: &ChunkIn, out: &mut ChunkOut) {
    kernel::step(p, c, out)
}

#[allow(
    unsafe_code,
    reason = "calls the AVX2 kernel, a target_feature function"
)]
fn run_kernel(path: SimdPath, p: &kernel::ParamLanes, c: &ChunkIn, out: &mut ChunkOut) {
    #[cfg(target_arch = "x86_64")]
    if path == SimdPath::Avx2 {
        // SAFETY: a Batch holds Avx2 only when the CPU has AVX2 and FMA (`Batch::with_path`
        // checks the runtime detection).
        return unsafe { kernel_avx2(p, c, out) };
    }
    let _ = path;
    kernel_generic(p, c, out)
}

/// Hints the cache to fetch `bytes` bytes from `p` on (no effect on results).
#[inline(always)]
#[allow(unsafe_code, reason = "_mm_prefetch is an unsafe intrinsic")]
fn prefetch(p: *const i8, bytes: usize) {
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
fn prefetch_hot(v: *const Vehicle) {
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

#[inline(always)]
fn set(m: &mut M, l: usize, b: bool) {
    m.0[l] = (b as u64).wrapping_neg();
}

/// Lane `l` of the configuration from one vehicle.
fn gather_params(p: &mut kernel::ParamLanes, l: usize, v: &Vehicle) {
    let g = &v.gains;
    for i in 0..6 {
        p.lambda[i].0[l] = g.lambda[i];
        p.k[i].0[l] = g.k[i];
        p.phi[i].0[l] = g.phi[i];
    }
    set(&mut p.literal, l, g.law == SmcLaw::Literal);
    let sm = &v.smc_model;
    p.smc_mass.0[l] = sm.mass;
    p.smc_gravity.0[l] = sm.gravity;
    let k = &v.plant;
    for i in 0..3 {
        p.smc_inertia[i].0[l] = sm.inertia[i];
        p.inertia[i].0[l] = k.inertia[i];
        p.inv_inertia[i].0[l] = k.inv_inertia[i];
    }
    let ge = &k.geometry;
    (p.kt.0[l], p.kd.0[l], p.l0.0[l]) = (ge.k_t, ge.k_d, ge.l0);
    (p.l1.0[l], p.l2.0[l]) = (ge.l1, ge.l2);
    (p.inv_kt.0[l], p.inv_l0.0[l], p.inv_l1.0[l]) = (ge.inv_k_t, ge.inv_l0, ge.inv_l1);
    let lim = &v.limits;
    (p.omega_min.0[l], p.omega_max.0[l], p.omega_max4.0[l]) =
        (lim.omega_min, lim.omega_max, lim.omega_max4);
    (p.tilt_max.0[l], p.tan_tilt_max.0[l]) = (lim.tilt_max, lim.tan_tilt_max);
    p.inv_mass.0[l] = k.inv_mass;
    p.gravity.0[l] = k.gravity;
    let a = &k.actuators;
    (
        p.inv_motor_tau.0[l],
        p.inv_servo_tau.0[l],
        p.tilt_rate_max.0[l],
    ) = (a.inv_motor_tau, a.inv_servo_tau, a.tilt_rate_max);
}

/// What the per-vehicle bookkeeping decides for one lane before the transpose.
#[derive(Clone, Copy)]
struct LaneFlags {
    armed: bool,
    measured: bool,
    onboard: bool,
    libm_trig: bool,
    detected: bool,
    fault_on: bool,
    stuck: [Option<f64>; 3],
    rotor_eff: [f64; 3],
    fscale: [f64; 3],
    omega_max_p: f64,
    ext: [ExtForce; 3],
}

/// The bookkeeping of `Vehicle::step_once` up to the SMC for one vehicle, in the same order:
/// the setpoint check, the controller's input source, faults in force, the wind and
/// turbulence draws.
#[inline(always)]
fn lane_flags(v: &mut Vehicle, sp: &Setpoint, dt: f64) -> LaneFlags {
    if sp.is_finite() {
        // Field by field, as the scalar step (a whole-struct copy is a memcpy call).
        let Setpoint {
            p_n,
            v_ff_n,
            a_ff_n,
            euler,
            euler_rate_ff,
            euler_acc_ff,
        } = sp;
        let ls = &mut v.last_sp;
        (ls.p_n, ls.v_ff_n, ls.a_ff_n) = (*p_n, *v_ff_n, *a_ff_n);
        (ls.euler, ls.euler_rate_ff, ls.euler_acc_ff) = (*euler, *euler_rate_ff, *euler_acc_ff);
    } else {
        v.rejected_setpoints += 1;
    }
    let t0 = v.state.t;
    let mut f = LaneFlags {
        armed: v.armed,
        measured: v.onboard_active || v.noise_active,
        onboard: v.onboard_active,
        libm_trig: !v.onboard_active && v.noise_active,
        detected: false,
        fault_on: false,
        stuck: [None; 3],
        rotor_eff: [1.0; 3],
        fscale: [1.0; 3],
        omega_max_p: 0.0,
        ext: [ExtForce::default(); 3],
    };
    // Faults (neutral values where none is in force: effectiveness 1, scale 1).
    if v.faults_active {
        let fl = &v.cold.faults;
        f.omega_max_p = v.cold.params.omega_max;
        f.rotor_eff = fl.rotor_eff;
        f.detected = fl.detected_after_s.is_some_and(|d| t0 >= fl.from_t + d);
        if t0 >= fl.from_t {
            f.fault_on = true;
            f.fscale = fl.rotor_eff.map(f64::sqrt);
            f.stuck = fl.tilt_stuck;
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
        f.ext = ext;
    }
    f
}

/// The per-step inputs of four vehicles, written field by field as whole lanes (one 32-byte
/// store each, which the kernel's loads forward from; four 8-byte stores per lane would not).
#[inline(always)]
fn gather(c: &mut ChunkIn, vs: &mut [&mut Vehicle; 4], sps: &[&Setpoint; 4], dt: f64) {
    let fl: [LaneFlags; 4] = [
        lane_flags(vs[0], sps[0], dt),
        lane_flags(vs[1], sps[1], dt),
        lane_flags(vs[2], sps[2], dt),
        lane_flags(vs[3], sps[3], dt),
    ];
    let v: [&Vehicle; 4] = [&*vs[0], &*vs[1], &*vs[2], &*vs[3]];
    // One lane from an expression of each lane's vehicle / flags / controller input.
    macro_rules! lf {
        (|$x:ident| $e:expr) => {
            L::from_fn(|l| {
                let $x = v[l];
                $e
            })
        };
    }
    macro_rules! ff {
        (|$x:ident| $e:expr) => {
            L::from_fn(|l| {
                let $x = &fl[l];
                $e
            })
        };
    }
    macro_rules! mf {
        (|$x:ident| $e:expr) => {
            M::from_fn(|l| {
                let $x = &fl[l];
                $e
            })
        };
    }
    c.dt = dt;
    c.armed = mf!(|f| f.armed);
    c.measured = mf!(|f| f.measured);
    c.onboard = mf!(|f| f.onboard);
    c.libm_trig = mf!(|f| f.libm_trig);
    // The SMC's input: the truth (the kernel selects `x`), or the measurement or estimate
    // written lane by lane where there is one. Branches, not selects of addresses: a vehicle
    // without sensors must not touch its cold data.
    for i in 0..3 {
        c.smc_euler[i] = lf!(|v| v.state.euler[i]);
    }
    if fl.iter().any(|f| f.measured) {
        for l in 0..4 {
            if !fl[l].measured {
                continue;
            }
            let m = &v[l].cold.measured;
            for i in 0..3 {
                c.smc_p[i].0[l] = m.p_n[i];
                c.smc_v[i].0[l] = m.v_n[i];
                c.smc_w[i].0[l] = m.w_b[i];
                c.smc_euler[i].0[l] = m.euler[i];
            }
            if fl[l].onboard {
                for i in 0..4 {
                    c.smc_q[i].0[l] = v[l].cold.measured_q[i];
                }
            }
        }
    }
    for i in 0..3 {
        c.sp_p[i] = lf!(|v| v.last_sp.p_n[i]);
        c.sp_v[i] = lf!(|v| v.last_sp.v_ff_n[i]);
        c.sp_a[i] = lf!(|v| v.last_sp.a_ff_n[i]);
        c.sp_eul[i] = lf!(|v| v.last_sp.euler[i]);
        c.sp_erate[i] = lf!(|v| v.last_sp.euler_rate_ff[i]);
        c.sp_eacc[i] = lf!(|v| v.last_sp.euler_acc_ff[i]);
    }
    c.detected = mf!(|f| f.detected);
    c.fault_on = mf!(|f| f.fault_on);
    c.omega_max_p = ff!(|f| f.omega_max_p);
    for i in 0..3 {
        c.rotor_eff[i] = ff!(|f| f.rotor_eff[i]);
        c.fscale[i] = ff!(|f| f.fscale[i]);
        c.stuck[i] = mf!(|f| f.stuck[i].is_some());
        c.stuck_a[i] = ff!(|f| f.stuck[i].unwrap_or(0.0));
    }
    for i in 0..3 {
        c.x.p[i] = lf!(|v| v.state.p_n[i]);
        c.x.v[i] = lf!(|v| v.state.v_n[i]);
        c.x.w[i] = lf!(|v| v.state.w_b[i]);
        c.x.om[i] = lf!(|v| v.state.omega[i]);
        c.x.al[i] = lf!(|v| v.state.alpha[i]);
    }
    for i in 0..4 {
        c.x.q[i] = lf!(|v| v.q_nb[i]);
    }
    for s in 0..3 {
        for i in 0..3 {
            c.ext[s].base[i] = ff!(|f| f.ext[s].base_n[i]);
        }
        c.ext[s].drag = ff!(|f| f.ext[s].drag);
    }
    c.ground_contact = M::from_fn(|l| v[l].ground_contact);
    c.ground_z = lf!(|v| v.ground_z);
    c.was_on_ground = M::from_fn(|l| v[l].state.on_ground);
}

/// Lane `l` of the result into its vehicle, then the per-vehicle noise draw and sensors.
#[inline(always)]
fn scatter(o: &ChunkOut, l: usize, v: &mut Vehicle, dt: f64) {
    let g = |x: &[lanes::L; 3]| [x[0].0[l], x[1].0[l], x[2].0[l]];
    if v.armed {
        v.literal_fallback = o.literal_fallback.test(l);
        let a = &mut v.alloc;
        a.omega_cmd = g(&o.omega_cmd);
        a.alpha_cmd = g(&o.alpha_cmd);
        for i in 0..6 {
            a.u_demanded[i] = o.u_demanded[i].0[l];
            a.u_achieved[i] = o.u_achieved[i].0[l];
            a.saturated[i] = o.saturated[i].test(l);
        }
        a.achieved_fraction = o.achieved_fraction.0[l];
    } else {
        v.literal_fallback = false;
        v.alloc = Allocation {
            achieved_fraction: 1.0,
            ..Allocation::default()
        };
    }
    let n = &o.next;
    let contact = o.contact.test(l);
    let a_n = g(&o.a_n);
    v.q_nb = [n.q[0].0[l], n.q[1].0[l], n.q[2].0[l], n.q[3].0[l]];
    v.state = VehicleState {
        t: v.state.t + dt,
        p_n: g(&n.p),
        v_n: g(&n.v),
        a_n: if contact { [0.0; 3] } else { a_n },
        euler: g(&o.euler),
        w_b: g(&n.w),
        omega: g(&n.om),
        alpha: g(&n.al),
        on_ground: o.on_ground.test(l),
    };
    if v.noise_active {
        v.measure_noisy();
    }
    if v.onboard_active {
        v.sense_and_estimate(dt, a_n);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{SmcGains, VehicleParams};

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
        let mut a: Vec<Vehicle> = (0..6).map(mk).collect();
        let mut b = a.clone();
        let mut batch = Batch::new();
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
