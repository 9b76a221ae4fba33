//! No code: this crate's dependencies ask for the features that only dev-dependencies turn on,
//! so that a workspace's build and its tests share one build of every dependency (the
//! convention of `cargo hakari`'s workspace-hack crates, kept by hand as it is three lines).
//! `tests/one_feature_set.rs` checks that it stays complete.
