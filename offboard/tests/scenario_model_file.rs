//! `plant.model = "file"` loads the six channels from a model file next to the scenario (the
//! format `offboard identify` will write), equal to the same channels given inline; errors in
//! the model file name the model file and its field.

use offboard::scenario::load;
use std::path::PathBuf;

const PAPER: &str = include_str!("../../scenarios/paper-linear.toml");

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("offboard-model-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The paper scenario with its [plant.*] tables moved into `model.toml`.
fn split(d: &std::path::Path, model_extra: &str) -> PathBuf {
    let a = PAPER.find("[plant.x]").unwrap();
    let b = PAPER.find("[controller]").unwrap();
    let model = PAPER[a..b].replace("[plant.", "[").to_string() + model_extra;
    std::fs::write(
        d.join("model.toml"),
        format!("description = \"paper (13)-(18)\"\n{model}"),
    )
    .unwrap();
    let scn = format!("{}model = \"model.toml\"\n\n{}", &PAPER[..a], &PAPER[b..]);
    let f = d.join("scn.toml");
    std::fs::write(&f, scn).unwrap();
    f
}

#[test]
fn model_file_equals_inline_channels() {
    let d = dir("ok");
    let from_file = load(&split(&d, "")).unwrap();
    let inline = offboard::scenario::parse(PAPER, std::path::Path::new("inline.toml")).unwrap();
    assert_eq!(from_file.plant.model, inline.plant.model);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn model_file_errors_name_the_model_file() {
    let d = dir("bad");
    let e = load(&split(&d, "fit_percent = 97.0\n"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("model.toml") && e.contains("fit_percent"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}
