//! The part of the batch that depends on the lane width `W`: a chunk of `W` vehicles
//! gathered into lanes, the kernel run on them, the result written back into the vehicles
//! (compiled once per width by `batch/mod.rs`).

#![allow(
    clippy::needless_range_loop,
    reason = "index loops over parallel per-axis / per-rotor lane arrays read like the paper's subscripts"
)]

use super::kernel::{ChunkIn, ChunkOut, ParamLanes};
use super::{L, M, W};
use crate::core::batch::{lane_flags, prefetch, prefetch_hot, AsVehicle, FaultWind, LaneFlags};
use crate::core::mixer::Allocation;
use crate::core::params::SmcLaw;
use crate::core::smc::Setpoint;
use crate::core::vehicle::{Vehicle, MAX_STEP_S};
use crate::core::{SmcGains, VehicleParams};

/// What one step of one chunk works on: the configuration lanes, the batch's buffers and the
/// chunk's vehicles and setpoints.
pub(crate) struct Work<'a, 'v> {
    pub(crate) p: &'a ParamLanes,
    pub(crate) c: &'a mut ChunkIn,
    pub(crate) fl: &'a mut [LaneFlags; W],
    pub(crate) out: &'a mut ChunkOut,
    pub(crate) vs: &'a mut [&'v mut Vehicle; W],
    pub(crate) sps: &'a [&'a Setpoint; W],
    pub(crate) dt: f64,
}

/// A chunk-step entry: [`body`] compiled for one instruction set.
pub(crate) type Entry = fn(Work<'_, '_>);

/// One step of one chunk: the vehicles gathered into lanes, the kernel, the result written back.
/// Inlined into each entry, so the gather and write-back are compiled for the entry's
/// instruction set too (built for baseline SSE2, they assemble a lane of eight from 16-byte
/// pieces).
#[inline(always)]
pub(crate) fn body(w: Work<'_, '_>) {
    let Work {
        p,
        c,
        fl,
        out,
        vs,
        sps,
        dt,
    } = w;
    gather(c, fl, vs, sps, dt);
    c.any_armed = c.armed.any();
    c.any_literal = p.literal.and(c.armed).any();
    super::kernel::step(p, c, out);
    for l in 0..W {
        scatter(out, l, vs[l], dt);
    }
}

/// The batch at one width: the lanes of the vehicles' configuration for each chunk (kept while
/// the vehicles' configuration is unchanged), the per-step buffers, and the vehicles that fill
/// the unused lanes of a last, partial chunk.
#[derive(Debug, Clone)]
pub(crate) struct Chunker {
    run: Entry,
    params: Vec<(ParamLanes, [u64; W])>,
    chunk: Box<ChunkIn>,
    out: Box<ChunkOut>,
    /// The per-vehicle flags of the chunk being stepped (kept here, filled field by field).
    flags: Box<[LaneFlags; W]>,
    pad: Vec<Vehicle>,
    pad_sp: Vec<Setpoint>,
}

impl Chunker {
    /// Stepping through `run`.
    pub(crate) fn new(run: Entry) -> Chunker {
        Chunker {
            run,
            params: Vec::new(),
            chunk: Box::default(),
            out: Box::default(),
            flags: Box::new([LaneFlags::NEUTRAL; W]),
            pad: Vec::new(),
            pad_sp: Vec::new(),
        }
    }

    /// Steps `items[i]`'s vehicle toward `setpoints[i]` by `dt`, `W` vehicles at a time; a last
    /// chunk of at least `W / 2` vehicles fills its other lanes with hovering vehicles of its
    /// own (never seen outside), fewer are stepped by the scalar [`Vehicle::step`].
    pub(crate) fn step<T: AsVehicle>(&mut self, items: &mut [T], setpoints: &[Setpoint], dt: f64) {
        assert_eq!(items.len(), setpoints.len(), "one setpoint per vehicle");
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let n = items.len();
        let full = n / W;
        if self.params.len() < n.div_ceil(W) {
            self.params
                .resize(n.div_ceil(W), (ParamLanes::default(), [0; W]));
        }
        for ci in 0..full {
            // The chunk after next is fetched while this one computes: at 10,000 vehicles the
            // fleet is far beyond L2, and the gather would wait on each line.
            let ahead = W * (ci + 2);
            if ahead + W <= n {
                for j in 0..W {
                    prefetch_hot(items[ahead + j].vehicle());
                }
            }
            let c: &mut [T; W] = (&mut items[W * ci..W * ci + W])
                .try_into()
                .expect("a chunk is W long");
            let vs = c.each_mut().map(|t| t.vehicle_mut());
            let sp: &[Setpoint; W] = setpoints[W * ci..W * ci + W]
                .try_into()
                .expect("a chunk is W long");
            self.step_chunk(ci, vs, sp.each_ref(), dt);
        }
        let rest = n - W * full;
        if rest > 0 && 2 * rest < W {
            // A few vehicles: the scalar step is cheaper than a chunk of mostly pads.
            for (t, sp) in items[W * full..].iter_mut().zip(&setpoints[W * full..]) {
                t.vehicle_mut().step(dt, sp);
            }
        } else if rest > 0 {
            if self.pad.is_empty() {
                let p = [0.0, 0.0, -2.0];
                let v =
                    Vehicle::new_hovering(VehicleParams::default(), SmcGains::default(), p, 0.0)
                        .expect("default parameters are valid");
                self.pad = vec![v; W - 1];
                self.pad_sp = vec![Setpoint::hold(p, 0.0); W - 1];
            }
            // `step_chunk` borrows `self` whole: the pads are moved out while it runs.
            let mut pad = std::mem::take(&mut self.pad);
            let pad_sp = std::mem::take(&mut self.pad_sp);
            {
                let mut real = items[W * full..].iter_mut().map(|t| t.vehicle_mut());
                let mut pads = pad.iter_mut();
                let vs: [&mut Vehicle; W] = std::array::from_fn(|_| match real.next() {
                    Some(v) => v,
                    None => pads.next().expect("W - 1 pads"),
                });
                let sps: [&Setpoint; W] =
                    std::array::from_fn(|l| match setpoints.get(W * full + l) {
                        Some(s) => s,
                        None => &pad_sp[l - rest],
                    });
                self.step_chunk(full, vs, sps, dt);
            }
            self.pad = pad;
            self.pad_sp = pad_sp;
        }
    }

    /// One chunk, split into steps of at most `MAX_STEP_S` as `Vehicle::step` splits.
    fn step_chunk(
        &mut self,
        chunk: usize,
        mut vs: [&mut Vehicle; W],
        sps: [&Setpoint; W],
        dt: f64,
    ) {
        if dt > MAX_STEP_S {
            let n = (dt / MAX_STEP_S).ceil();
            let h = dt / n;
            for _ in 0..n as u64 {
                self.step_once(chunk, &mut vs, &sps, h);
            }
        } else {
            self.step_once(chunk, &mut vs, &sps, dt);
        }
    }

    fn step_once(
        &mut self,
        chunk: usize,
        vs: &mut [&mut Vehicle; W],
        sps: &[&Setpoint; W],
        dt: f64,
    ) {
        if let Some(next) = self.params.get(chunk + 2) {
            prefetch(
                (next as *const (ParamLanes, [u64; W])).cast(),
                std::mem::size_of_val(next),
            );
        }
        let (p, ids) = &mut self.params[chunk];
        for l in 0..W {
            if ids[l] != vs[l].cfg_id {
                gather_params(p, l, vs[l]);
                ids[l] = vs[l].cfg_id;
            }
        }
        (self.run)(Work {
            p,
            c: &mut self.chunk,
            fl: &mut self.flags,
            out: &mut self.out,
            vs,
            sps,
            dt,
        });
    }
}

#[inline(always)]
fn set(m: &mut M, l: usize, b: bool) {
    m.0[l] = (b as u64).wrapping_neg();
}

/// Lane `l` of the configuration from one vehicle.
fn gather_params(p: &mut ParamLanes, l: usize, v: &Vehicle) {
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

/// The per-step inputs of a chunk, written field by field as whole lanes (one 32- or 64-byte
/// store each, which the kernel's loads forward from; 8-byte stores per lane would not).
#[inline(always)]
fn gather(
    c: &mut ChunkIn,
    fl: &mut [LaneFlags; W],
    vs: &mut [&mut Vehicle; W],
    sps: &[&Setpoint; W],
    dt: f64,
) {
    for l in 0..W {
        lane_flags(&mut fl[l], vs[l], sps[l], dt);
    }
    let special = fl.iter().any(|f| f.special);
    if special {
        // Faults or wind in the chunk: the other lanes take the neutral values (their `fw` is
        // whatever an earlier vehicle left there).
        for f in fl.iter_mut().filter(|f| !f.special) {
            f.fw = FaultWind::NEUTRAL;
        }
    }
    let fl = &*fl;
    let v: [&Vehicle; W] = vs.each_ref().map(|v| &**v);
    // One lane from an expression of each lane's vehicle / flags / controller input.
    macro_rules! lf {
        (|$x:ident| $e:expr) => {
            L::from_fn(|l| {
                let $x = v[l];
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
        for l in 0..W {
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
    if special {
        let fw: [&FaultWind; W] = std::array::from_fn(|l| &fl[l].fw);
        c.detected = M::from_fn(|l| fw[l].detected);
        c.fault_on = M::from_fn(|l| fw[l].fault_on);
        c.omega_max_p = L::from_fn(|l| fw[l].omega_max_p);
        for i in 0..3 {
            c.rotor_eff[i] = L::from_fn(|l| fw[l].rotor_eff[i]);
            c.fscale[i] = L::from_fn(|l| fw[l].fscale[i]);
            c.stuck[i] = M::from_fn(|l| fw[l].stuck[i].is_some());
            c.stuck_a[i] = L::from_fn(|l| fw[l].stuck[i].unwrap_or(0.0));
        }
        for s in 0..3 {
            for i in 0..3 {
                c.ext[s].base[i] = L::from_fn(|l| fw[l].ext[s].base_n[i]);
            }
            c.ext[s].drag = L::from_fn(|l| fw[l].ext[s].drag);
        }
    } else {
        // The common case: constants, no per-lane reads (`FaultWind::NEUTRAL` in lanes).
        let (f, t) = (M::splat(false), L::splat(1.0));
        c.detected = f;
        c.fault_on = f;
        c.omega_max_p = L::splat(0.0);
        for i in 0..3 {
            c.rotor_eff[i] = t;
            c.fscale[i] = t;
            c.stuck[i] = f;
            c.stuck_a[i] = L::splat(0.0);
        }
        for e in &mut c.ext {
            e.base = [L::splat(0.0); 3];
            e.drag = L::splat(0.0);
        }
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
    c.ground_contact = M::from_fn(|l| v[l].ground_contact);
    c.ground_z = lf!(|v| v.ground_z);
    c.was_on_ground = M::from_fn(|l| v[l].state.on_ground);
}

/// Lane `l` of the result into its vehicle, then the per-vehicle noise draw and sensors.
#[inline(always)]
fn scatter(o: &ChunkOut, l: usize, v: &mut Vehicle, dt: f64) {
    let g = |x: &[L; 3]| [x[0].0[l], x[1].0[l], x[2].0[l]];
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
    // Field by field into the vehicle: a `VehicleState` built by value and copied in was
    // assembled on the stack from 8-byte stores and read back with 16-byte loads, which the
    // store buffer cannot forward (a stall per vehicle and step).
    let n = &o.next;
    let contact = o.contact.test(l);
    for i in 0..4 {
        v.q_nb[i] = n.q[i].0[l];
    }
    let s = &mut v.state;
    s.t += dt;
    for i in 0..3 {
        s.p_n[i] = n.p[i].0[l];
        s.v_n[i] = n.v[i].0[l];
        s.a_n[i] = if contact { 0.0 } else { o.a_n[i].0[l] };
        s.euler[i] = o.euler[i].0[l];
        s.w_b[i] = n.w[i].0[l];
        s.omega[i] = n.om[i].0[l];
        s.alpha[i] = n.al[i].0[l];
    }
    s.on_ground = o.on_ground.test(l);
    if v.noise_active {
        v.measure_noisy();
    }
    if v.onboard_active {
        v.sense_and_estimate(dt, g(&o.a_n));
    }
}
