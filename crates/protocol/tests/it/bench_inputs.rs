//! The interleaved rounds (`examples/accumulator_rounds.rs`) check their
//! inputs before timing and print one time a round for each: one round, in
//! the build `cargo test` made beside this test.

use std::process::Command;

#[test]
fn one_round_times_every_input_of_both_accumulators() {
    let exe = std::env::current_exe().unwrap();
    let profile = exe.parent().and_then(|deps| deps.parent()).unwrap();
    let path = profile.join("examples").join("accumulator_rounds");
    let out = Command::new(&path)
        .arg("1")
        .output()
        .unwrap_or_else(|e| panic!("cannot run {} (built by cargo test): {e}", path.display()));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.starts_with("{\"rounds\":1,\"series\":["), "{text}");
    // Two accumulators, four kinds, two sizes; one time each.
    assert_eq!(text.matches("\"ns\":[").count(), 16, "{text}");
    assert_eq!(text.matches("\"bytes\":1048576").count(), 8, "{text}");
    for kind in ["noise", "valid", "preambles", "near_valid"] {
        assert_eq!(
            text.matches(&format!("\"input\":\"{kind}\"")).count(),
            4,
            "{kind}"
        );
    }
    // The example checks every input's events before timing (exit 1 if
    // one does not mean what it says); noise yields none.
    assert!(
        text.contains("\"input\":\"noise\",\"bytes\":65536,\"frames\":0,\"drops\":0"),
        "{text}"
    );
    let bad = Command::new(&path).arg("0").output().unwrap();
    assert_eq!(bad.status.code(), Some(2));
}
