//! CI smoke for the `vehicle` and `params` fuzz targets (no nightly): the bodies of
//! fuzz/fuzz_targets/{vehicle,params}.rs over deterministic generated inputs (20,000 each).
//! Set TILTSWARM_FUZZ_CORPUS=DIR to also write the first 300 of each as seed corpora.

#[path = "../../fuzz/bodies/gen.rs"]
mod gen;
#[path = "../../fuzz/bodies/params.rs"]
mod params;
#[path = "../../fuzz/bodies/vehicle.rs"]
mod vehicle;

use sitl::autopilot::{Config, ParamTable};

fn seed(name: &str, i: usize, d: &[u8]) {
    if let Some(dir) = std::env::var_os("TILTSWARM_FUZZ_CORPUS") {
        if i < 300 {
            let dir = std::path::Path::new(&dir).join(name);
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(dir.join(format!("gen-{i:05}")), d).unwrap();
        }
    }
}

#[test]
fn vehicle_body_over_generated_corpus() {
    let mut r = gen::Rng::new(11);
    let mut enc = proto::wire::Encoder::new(245, 190);
    for i in 0..20_000 {
        let d = gen::vehicle_input(&mut r, &mut enc);
        seed("vehicle", i, &d);
        vehicle::run(&d);
    }
}

#[test]
fn params_body_over_generated_corpus() {
    let table = ParamTable::new(Config::default());
    let mut base = String::new();
    for i in 0..table.len() {
        if let Some((name, v)) = table.get(i) {
            let v = match v {
                proto::types::ParamValue::Int32(x) => x.to_string(),
                proto::types::ParamValue::Real32(x) => format!("{x:?}"),
            };
            base.push_str(&format!("{name} = {v}\n"));
        }
    }
    // The unmutated defaults are accepted (so mutations start from a valid file).
    assert!(sitl::runtime::cli::parse_params(
        &base,
        std::path::Path::new("d.toml"),
        Config::default()
    )
    .is_ok());
    let mut r = gen::Rng::new(13);
    for i in 0..20_000 {
        let d = gen::mutate_text(&mut r, &base, true);
        seed("params", i, &d);
        params::run(&d);
    }
}
