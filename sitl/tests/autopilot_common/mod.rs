//! Shared harness for the autopilot tests: an autopilot over a kinematic "perfect tracker"
//! vehicle (the state follows the target's position exactly; z = 0 is the ground).
#![allow(
    dead_code,
    reason = "helpers shared by several test files; each file uses a part of them"
)]

use proto::types::{Command, CommandResult, PositionTarget, SetpointFrame};
use sitl::autopilot::{Autopilot, Config, Event, Home, NavInput};

pub const DT: f64 = 1e-3;

pub struct Harness {
    pub ap: Autopilot,
    pub nav: NavInput,
    pub t: f64,
    pub events: Vec<String>,
}

pub fn home() -> Home {
    Home {
        p_n: [0.0; 3],
        yaw: 0.0,
        lat_deg: 47.397742,
        lon_deg: 8.545594,
        alt_amsl_m: 488.0,
    }
}

impl Harness {
    pub fn new(config: Config) -> Harness {
        let nav = NavInput {
            on_ground: true,
            ..NavInput::default()
        };
        let mut h = Harness {
            ap: Autopilot::new(config, home(), &nav, 2, 0.0),
            nav,
            t: 0.0,
            events: Vec::new(),
        };
        // Let the landing detector see the vehicle resting on the ground.
        h.run(0.5);
        h
    }

    pub fn step(&mut self) {
        let target = self.ap.update(self.t, &self.nav);
        let prev = self.nav.p_n;
        self.nav.p_n = [target.p_n[0], target.p_n[1], target.p_n[2].min(0.0)];
        for ((v, p), p0) in self.nav.v_n.iter_mut().zip(self.nav.p_n).zip(prev) {
            *v = (p - p0) / DT;
        }
        self.nav.euler = target.euler;
        self.nav.on_ground = self.nav.p_n[2] >= 0.0;
        self.t += DT;
        for e in self.ap.take_events() {
            let Event::StatusText { text, .. } = e;
            self.events.push(text);
        }
    }

    pub fn run(&mut self, seconds: f64) {
        let n = (seconds / DT).round() as usize;
        for _ in 0..n {
            self.step();
        }
    }

    /// Steps until `cond` holds or `max_s` of sim time passed; returns whether it held.
    pub fn run_until(&mut self, max_s: f64, mut cond: impl FnMut(&Harness) -> bool) -> bool {
        let n = (max_s / DT).round() as usize;
        for _ in 0..n {
            if cond(self) {
                return true;
            }
            self.step();
        }
        cond(self)
    }

    pub fn cmd(&mut self, c: Command) -> CommandResult {
        let nav = self.nav;
        let r = self.ap.handle_command(self.t, 0, &c, &nav).result;
        for e in self.ap.take_events() {
            let Event::StatusText { text, .. } = e;
            self.events.push(text);
        }
        r
    }

    pub fn position_sp(&mut self, p: [f64; 3], yaw: f64) -> bool {
        let sp = PositionTarget {
            position: Some(p),
            yaw: Some(yaw),
            ..PositionTarget::default()
        };
        let nav = self.nav;
        self.ap
            .on_position_target(self.t, SetpointFrame::LocalNed, &sp, &nav)
            .is_ok()
    }
}

pub fn arm() -> Command {
    Command::ArmDisarm {
        arm: true,
        force: false,
    }
}

pub fn set_mode(m: proto::types::FlightMode) -> Command {
    let (main, sub) = m.px4_main_sub();
    Command::SetMode { main, sub }
}
