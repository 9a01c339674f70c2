//! The controller layer: the discretised distributed law (19) per agent ([`controller`]) and
//! the typed setpoint it hands to the plant ([`Setpoint`]). Pure: outputs and time in,
//! setpoints out. docs/architecture.md shows where it sits between the fleet view and the link.

pub mod controller;
