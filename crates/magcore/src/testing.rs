//! Assertions shared by the unit tests (compiled for tests only).

/// The text of the error in `result`, after asserting that it contains each of `fragments`
/// (the failure message shows the whole text).
#[track_caller]
pub(crate) fn err_containing<T, E: std::fmt::Display>(
    result: Result<T, E>,
    fragments: &[&str],
) -> String {
    let text = match result {
        Ok(_) => panic!("expected an error containing {fragments:?}, got Ok"),
        Err(e) => e.to_string(),
    };
    for f in fragments {
        assert!(text.contains(f), "{text:?} lacks {f:?}");
    }
    text
}
