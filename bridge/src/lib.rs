//! `detour-bridge`'s command line as a library, for the packaging's manual page and
//! completions; the program itself is `main.rs`.

pub mod cli;
