//! End-to-end tests of the real binaries as separate processes (`tests/tests/`). The harness
//! they share is `detour-testkit`.
