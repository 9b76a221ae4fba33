//! `detourctl`'s command line as a library, for the packaging's manual pages and completions;
//! the program itself is `main.rs`.

pub mod cli;
