//! Fuzz body: the offboard scenario loader on arbitrary text (TOML parse, field validation,
//! graph and Property 1 checks, model files resolved next to a non-existent directory), then
//! the preparation of `offboard run` for every scenario that loads: the loop's schedule
//! ([`offboard::runner::plan`]), the linear plants, and for small fleets the first ticks of the
//! run itself. Invariant: no panic (no capacity overflow, no out-of-memory from a number); an
//! error names the file.

use std::path::Path;

/// Fleets up to this size also fly their first ticks (the exact network's matrix exponential
/// grows with the fleet).
const RUN_AGENTS: usize = 12;

pub fn run(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let file = Path::new("/nonexistent-fuzz-dir/fuzz.toml");
    match offboard::scenario::parse(text, file) {
        Err(e) => {
            let _ = e.to_string();
        }
        Ok(scn) => prepare(&scn),
    }
}

fn prepare(scn: &offboard::scenario::Scenario) {
    use offboard::runner;
    let p = runner::plan(scn, 0.0);
    assert!(p.k0 <= p.ticks && p.every >= 1, "{p:?}");
    assert!(p.samples <= 1 << 24, "{p:?}");
    let _ = runner::plan(scn, scn.duration_s * 0.5);
    let Some(model) = scn.plant.model.as_ref() else {
        return;
    };
    let _ = offboard::linear::LinearPlant::new(model, &scn.spawn, 1.0 / scn.controller.rate_hz);
    if scn.agents() > RUN_AGENTS || scn.plant.kind_name() != "linear" {
        return;
    }
    // The first two control ticks (and log samples) of the run, through the same code path.
    let mut short = scn.clone();
    short.duration_s = scn
        .duration_s
        .min(2.0 / scn.controller.rate_hz)
        .min(2.0 / scn.log_hz);
    short.phases.retain(|p| p.start_s < short.duration_s);
    for p in &mut short.phases {
        p.end_s = p.end_s.min(short.duration_s);
    }
    let opts = runner::sitl::SitlOptions::default();
    if let Ok(trace) = runner::run(&short, &opts, &mut |_, _| {}) {
        let s = offboard::report::summarise(&short, &trace, None, 0.0);
        let _ = offboard::report::render_summary(&s);
    }
}
