//! Bad scenario files are rejected with a message naming the file, the field (dotted path) and
//! the offending value or reason — never a panic.

use offboard::scenario::{parse, ScenarioError};
use std::path::Path;

const PAPER: &str = include_str!("../../scenarios/paper-linear.toml");
const FILE: &str = "scenarios/my-broken.toml";

fn err(src: &str) -> (ScenarioError, String) {
    let e = parse(src, Path::new(FILE)).expect_err("scenario must be rejected");
    let msg = e.to_string();
    assert!(msg.contains(FILE), "message must name the file: {msg}");
    (e, msg)
}

#[test]
fn the_paper_file_itself_is_valid() {
    parse(PAPER, Path::new(FILE)).expect("paper-linear.toml validates");
}

#[test]
fn unknown_top_level_field_is_named_with_its_line() {
    let src = PAPER.replace("seed = 1\n", "seed = 1\nsped = 3\n");
    let (e, msg) = err(&src);
    assert_eq!(e.field(), "sped", "{msg}");
    assert!(msg.contains("unknown field `sped`"), "{msg}");
    let line = src.lines().position(|l| l.starts_with("sped")).unwrap() + 1;
    assert!(msg.contains(&format!("{FILE}:{line}:")), "{msg}");
}

#[test]
fn unknown_field_in_second_phase_gets_dotted_path() {
    let src = PAPER.replace("start_s = 10.0\n", "start_s = 10.0\nofsets = 1\n");
    let (e, msg) = err(&src);
    assert_eq!(e.field(), "phases[1].ofsets", "{msg}");
    assert!(msg.contains("ofsets"), "{msg}");
}

#[test]
fn unknown_field_in_a_sub_table() {
    let src = PAPER.replace("kind = \"path\"\n", "kind = \"path\"\nwieght = 2.0\n");
    let (e, msg) = err(&src);
    assert_eq!(e.field(), "graph.wieght", "{msg}");
}

#[test]
fn disconnected_graph_names_the_unreachable_agents() {
    // Agents 4..6 form their own component and nobody there is pinned.
    let src = PAPER.replace(
        "kind = \"path\"\nweight = 1.0\n",
        "edges = [[1, 2, 1.0], [2, 3, 1.0], [4, 5, 1.0], [5, 6, 0.5]]\n",
    );
    let (e, msg) = err(&src);
    assert_eq!(e.field(), "graph.pinning", "{msg}");
    assert!(msg.contains("agent(s) 4, 5, 6"), "{msg}");
    assert!(msg.contains("Property 1"), "{msg}");
}

#[test]
fn wrong_reference_length_shows_the_value() {
    let src = PAPER.replace(
        "reference = [-1.0, 5.0, -3.2, 0.0, 0.0, 0.0]",
        "reference = [-1.0, 5.0, -3.2, 0.0, 0.0]",
    );
    let (e, msg) = err(&src);
    assert_eq!(e.field(), "phases[1].reference", "{msg}");
    assert!(msg.contains("[-1.0, 5.0, -3.2, 0.0, 0.0]"), "{msg}");
    assert!(msg.contains("got 5"), "{msg}");
}

#[test]
fn wrong_polar_offset_length_is_located() {
    let src = PAPER.replace(
        "radius = [2.0, 2.0, 1.0, 2.0, 2.0, 1.0]",
        "radius = [2.0, 2.0, 1.0, 2.0, 2.0]",
    );
    let (e, msg) = err(&src);
    assert_eq!(e.field(), "phases[1].offsets.radius", "{msg}");
    assert!(
        msg.contains("needs one entry per agent (6), got 5"),
        "{msg}"
    );
}

#[test]
fn wrong_pinning_length() {
    let src = PAPER.replace(
        "pinning = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
        "pinning = [1.0, 0.0]",
    );
    let (e, msg) = err(&src);
    assert_eq!(e.field(), "graph.pinning", "{msg}");
    assert!(msg.contains("[1.0, 0.0]"), "{msg}");
}

#[test]
fn edge_to_a_missing_agent() {
    let src = PAPER.replace(
        "kind = \"path\"\nweight = 1.0\n",
        "edges = [[1, 2, 1.0], [2, 7, 1.0]]\n",
    );
    let (e, msg) = err(&src);
    assert_eq!(e.field(), "graph.edges[1]", "{msg}");
    assert!(msg.contains("agent 7"), "{msg}");
}

#[test]
fn bad_enum_values_list_the_choices() {
    let (e, msg) = err(&PAPER.replace("kind = \"path\"", "kind = \"tree\""));
    assert_eq!(e.field(), "graph.kind", "{msg}");
    assert!(
        msg.contains("\"tree\"") && msg.contains("\"ring\""),
        "{msg}"
    );
    let (e, msg) = err(&PAPER.replace("discretisation = \"zoh\"", "discretisation = \"euler\""));
    assert_eq!(e.field(), "controller.discretisation", "{msg}");
}

#[test]
fn improper_controller_channel() {
    let src = PAPER.replace(
        "gain = 1e7\npoles = [-15.0]",
        "gain = 1e7\nzeros = [-1.0, -2.0]\npoles = [-15.0]",
    );
    let (e, msg) = err(&src);
    assert_eq!(e.field(), "controller.x", "{msg}");
    assert!(msg.contains("improper"), "{msg}");
}

#[test]
fn phases_must_be_ordered_and_inside_the_run() {
    let (e, msg) = err(&PAPER.replace("start_s = 10.0", "start_s = 25.0"));
    assert_eq!(e.field(), "phases[1].start_s", "{msg}");
    assert!(msg.contains("25"), "{msg}");
}

#[test]
fn toml_syntax_error_has_a_line() {
    let src = PAPER.replace("beta = 1.0", "beta = = 1.0");
    let (e, msg) = err(&src);
    assert!(matches!(e, ScenarioError::Parse { .. }), "{msg}");
    let line = src.lines().position(|l| l.starts_with("beta = =")).unwrap() + 1;
    assert!(msg.contains(&format!(":{line}:")), "{msg}");
}

#[test]
fn wrong_type_is_reported_at_its_field() {
    let src = PAPER.replace("count = 6", "count = \"six\"");
    let (e, msg) = err(&src);
    assert_eq!(e.field(), "agents.count", "{msg}");
}

#[test]
fn faults_bounds_are_checked_and_named() {
    // At the boundary: drop_after_s equal to stale_after_s is refused, just above is fine.
    let (e, msg) = err(&format!(
        "{PAPER}\n[faults]\nstale_after_s = 1.0\ndrop_after_s = 1.0\n"
    ));
    assert_eq!(e.field(), "faults.drop_after_s", "{msg}");
    assert!(msg.contains("longer than faults.stale_after_s"), "{msg}");
    let ok = parse(
        &format!("{PAPER}\n[faults]\nstale_after_s = 1.0\ndrop_after_s = 1.001\n"),
        Path::new(FILE),
    )
    .unwrap();
    assert_eq!(
        (
            ok.faults.stale_after_s,
            ok.faults.drop_after_s,
            ok.faults.offboard_loss_land_s
        ),
        (1.0, 1.001, None)
    );
    let (e, _) = err(&format!("{PAPER}\n[faults]\noffboard_loss_land_s = -1.0\n"));
    assert_eq!(e.field(), "faults.offboard_loss_land_s");
    let (e, _) = err(&format!("{PAPER}\n[faults]\nstale_after = 1.0\n"));
    assert_eq!(e.field(), "faults.stale_after");
    // Defaults.
    let d = parse(PAPER, Path::new(FILE)).unwrap();
    assert_eq!((d.faults.stale_after_s, d.faults.drop_after_s), (0.5, 3.0));
}

#[test]
fn bad_sitl_link_names_the_field_the_value_and_the_choices() {
    const CASE: &str = include_str!("../../scenarios/paper-case-study.toml");
    // Beside the real file, so its relative model path resolves.
    let file = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/my-broken.toml"
    ));
    let src = CASE.replace("[plant.sitl]\n", "[plant.sitl]\nlink = \"mux\"\n");
    assert_ne!(src, CASE, "the case study has a [plant.sitl] table");
    let e = parse(&src, file).expect_err("link = \"mux\" must be rejected");
    let msg = e.to_string();
    assert_eq!(e.field(), "plant.sitl.link", "{msg}");
    assert!(msg.contains("my-broken.toml"), "{msg}");
    assert!(
        msg.contains("\"mux\"") && msg.contains("\"fleet\"") && msg.contains("\"ports\""),
        "{msg}"
    );
    for ok in ["ports", "fleet"] {
        let src = CASE.replace(
            "[plant.sitl]\n",
            &format!("[plant.sitl]\nlink = \"{ok}\"\n"),
        );
        parse(&src, file).unwrap_or_else(|e| panic!("link = {ok}: {e}"));
    }
}

#[test]
fn command_tries_holds_at_its_bounds_and_names_the_field_outside() {
    const CASE: &str = include_str!("../../scenarios/paper-case-study.toml");
    let file = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/my-broken.toml"
    ));
    let with = |k: &str| {
        CASE.replace(
            "[plant.sitl]\n",
            &format!("[plant.sitl]\ncommand_tries = {k}\n"),
        )
    };
    let default = parse(CASE, file).unwrap();
    let offboard::scenario::PlantKind::Sitl(spec) = &default.plant.kind else {
        panic!("the case study flies sitl")
    };
    assert_eq!(
        spec.command_tries,
        offboard::scenario::bounds::DEFAULT_COMMAND_TRIES
    );
    for ok in [1, offboard::scenario::bounds::MAX_COMMAND_TRIES] {
        let scn = parse(&with(&ok.to_string()), file).unwrap_or_else(|e| panic!("{ok}: {e}"));
        let offboard::scenario::PlantKind::Sitl(spec) = &scn.plant.kind else {
            panic!("sitl")
        };
        assert_eq!(spec.command_tries, ok);
    }
    for bad in [
        "0",
        &(offboard::scenario::bounds::MAX_COMMAND_TRIES + 1).to_string(),
    ] {
        let e = parse(&with(bad), file).expect_err(bad);
        let msg = e.to_string();
        assert_eq!(e.field(), "plant.sitl.command_tries", "{msg}");
        assert!(msg.contains("my-broken.toml") && msg.contains(bad), "{msg}");
    }
}
