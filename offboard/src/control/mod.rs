//! The controller layer: the discretised distributed law (19) per agent ([`controller`]) and
//! the typed setpoint it hands to the plant ([`Setpoint`]). Pure: outputs and time in,
//! setpoints out. docs/architecture.md shows where it sits between the fleet view and the link.

pub mod controller;

use crate::plant::CHANNELS;

/// One agent's setpoint as the controller hands it to the fleet link: the channel vector
/// u_i = [x_d, y_d, z_d, phi_d, theta_d, psi_d] of law (19) split into what it means, a
/// position (NED m) and a roll/pitch/yaw attitude (rad). The link sends it as the two
/// setpoints of DESIGN §2 (position + yaw, attitude quaternion).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    /// x_d, y_d, z_d: position, NED (m).
    pub pos: [f64; 3],
    /// phi_d, theta_d, psi_d: roll, pitch, yaw (rad).
    pub att: [f64; 3],
}

impl Setpoint {
    /// The channel vector u_i in the order of [`crate::plant::CHANNEL_NAMES`].
    pub fn channels(&self) -> [f64; CHANNELS] {
        let (p, a) = (self.pos, self.att);
        [p[0], p[1], p[2], a[0], a[1], a[2]]
    }
}

impl From<[f64; CHANNELS]> for Setpoint {
    fn from(u: [f64; CHANNELS]) -> Setpoint {
        Setpoint {
            pos: [u[0], u[1], u[2]],
            att: [u[3], u[4], u[5]],
        }
    }
}
