//! proto: the only crate that names MAVLink wire types (pinned `mavlink`, common dialect,
//! MAVLink 2). `sitl` and `offboard` see the domain types of [`types`].

pub mod types;
