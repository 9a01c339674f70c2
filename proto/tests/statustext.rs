//! STATUSTEXT: up to 50 bytes in one frame (id 0); longer texts are chunked with a shared id and
//! chunk_seq 0, 1, ..., a text filling its last chunk exactly gets an empty terminator, and the
//! assembler puts them back together (and gives up on a lost chunk).

mod common;

use proto::*;

fn frames(text: &str) -> Vec<Frame> {
    let mut e = Encoder::new(1, 1);
    let mut out = Vec::new();
    e.encode(
        &Outbound::StatusText {
            severity: Severity::Notice,
            text: text.into(),
        },
        &mut out,
    );
    common::parse(&out).0
}

fn chunks(text: &str) -> Vec<(String, u16, u8)> {
    frames(text)
        .iter()
        .map(|f| match translate_telemetry(f) {
            Some(TelemetryMsg::StatusText {
                text,
                id,
                chunk_seq,
            }) => (text.text, id, chunk_seq),
            other => panic!("{other:?}"),
        })
        .collect()
}

fn assemble(text: &str) -> Option<StatusText> {
    let mut a = StatusTextAssembler::new();
    let mut done = None;
    for (t, id, seq) in chunks(text) {
        if let Some(s) = a.push(
            (1, 1),
            StatusText {
                severity: Severity::Notice,
                text: t,
            },
            id,
            seq,
        ) {
            done = Some(s);
        }
    }
    done
}

#[test]
fn boundaries() {
    let t50 = "x".repeat(50);
    assert_eq!(chunks(&t50), vec![(t50.clone(), 0, 0)]);
    let t51 = "y".repeat(51);
    let c = chunks(&t51);
    assert_eq!(c.len(), 2);
    assert_eq!(
        (c[0].0.len(), c[0].2, c[1].0.as_str(), c[1].2),
        (50, 0, "y", 1)
    );
    assert!(c[0].1 != 0 && c[0].1 == c[1].1);
    let t100 = "z".repeat(100);
    let c = chunks(&t100);
    assert_eq!(
        c.iter().map(|c| c.0.len()).collect::<Vec<_>>(),
        vec![50, 50, 0]
    );
    for t in [t50, t51, t100, "short".to_string(), "a".repeat(149)] {
        assert_eq!(assemble(&t).map(|s| s.text), Some(t));
    }
}

#[test]
fn non_ascii_replaced() {
    assert_eq!(chunks("alt 2 m ± 0.1")[0].0, "alt 2 m ? 0.1");
}

#[test]
fn lost_chunk_drops_text() {
    let c = chunks(&"q".repeat(120));
    let mut a = StatusTextAssembler::new();
    assert_eq!(
        a.push(
            (1, 1),
            StatusText {
                severity: Severity::Info,
                text: c[0].0.clone()
            },
            c[0].1,
            0
        ),
        None
    );
    assert_eq!(
        a.push(
            (1, 1),
            StatusText {
                severity: Severity::Info,
                text: c[2].0.clone()
            },
            c[2].1,
            2
        ),
        None
    );
}
