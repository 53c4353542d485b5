//! Hostile input: random and mutated scene files and `--set` arguments never panic the parser or
//! the validator, and every rejection is a readable message naming the file. Bounded: a few
//! thousand cases, a few seconds.

use proptest::prelude::*;
use tissue_ecs::params::stability;
use tissue_ecs::scene::LoadedScene;

const VALID: &str = "// a valid scene
Scene(
    seed: 1,
    box: Periodic(side: 20.0),
    cells: Random(count: 4, beads: 50, radius: 1.0, jitter: 0.1),
    params: (k_adh: 30.0, p_tilde: 0.2),
    overrides: [(first: 0, count: 2, pressure: 40.0)],
    stages: [Passive(steps: 10), Active(steps: 20)],
    output: (frames: (trigger: And([Periodic(period: 5, phase: 1), Not(At([7]))])), flush: Periodic(period: 9)),
)";

fn check(text: &str, sets: &[String]) {
    match LoadedScene::from_text("fuzz.ron".into(), text, sets) {
        Ok(scene) => {
            // Whatever parses must also be checkable.
            let _ = stability(&scene.params);
        }
        Err(e) => {
            let m = e.to_string();
            assert!(m.starts_with("fuzz.ron"), "unreadable error: {m}");
            assert!(!m.trim().is_empty());
        }
    }
}

const PIECES: &[&str] = &[
    "(",
    ")",
    "[",
    "]",
    "{",
    "}",
    ",",
    ":",
    "\"",
    "'",
    "-",
    ".",
    "0",
    "1e400",
    "-5",
    "NaN",
    "inf",
    "Some(",
    "None",
    "Periodic",
    "Random",
    "FromRun",
    "count",
    "beads",
    "side",
    "params",
    "stages",
    "#![enable(implicit_some)]",
    "/*",
    "*/",
    "//",
    "\n",
    " ",
    "r#\"",
    "\\",
    "é",
    "🦀",
    "true",
];

proptest! {
    #![proptest_config(ProptestConfig { cases: 20000, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_never_panics(text in ".{0,300}") {
        check(&text, &[]);
    }

    #[test]
    fn mutated_scenes_never_panic(edits in prop::collection::vec((0usize..2000, 0usize..PIECES.len(), 0u8..3), 1..6)) {
        let mut text = VALID.to_string();
        for (at, piece, kind) in edits {
            let mut at = at % (text.len() + 1);
            while !text.is_char_boundary(at) {
                at -= 1;
            }
            match kind {
                0 => text.insert_str(at, PIECES[piece]),
                1 => {
                    let mut end = (at + 1 + piece % 7).min(text.len());
                    while !text.is_char_boundary(end) {
                        end += 1;
                    }
                    text.replace_range(at..end, "");
                }
                _ => {
                    let mut end = (at + 1).min(text.len());
                    while !text.is_char_boundary(end) {
                        end += 1;
                    }
                    text.replace_range(at..end, PIECES[piece]);
                }
            }
        }
        check(&text, &[]);
    }

    #[test]
    fn arbitrary_set_arguments_never_panic(
        path in "[a-z_\\[\\]0-9.]{0,24}",
        value in prop::sample::select(PIECES.to_vec()),
        value2 in ".{0,12}",
    ) {
        check(VALID, &[format!("{path}={value}")]);
        check(VALID, &[format!("{path}={value2}")]);
        check(VALID, &[format!("{path}{value2}")]);
    }
}

#[test]
fn known_nasty_inputs() {
    for text in [
        "#!",
        "#![",
        "\"\\",
        "'\\",
        "r#\"abc",
        "/* unclosed",
        "(a: é",
        "(\u{1F980}: 1)",
        "Scene(seed: 1, box: Periodic(side: 1e999))",
        "[",
        "(,)",
        "(a:)",
        "-",
        "",
    ] {
        check(text, &[]);
        check(VALID, &[format!("seed={text}")]);
    }
}
