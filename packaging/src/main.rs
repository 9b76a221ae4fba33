//! `detour-package-docs OUT`: the manual pages and shell completions of the packaged programs,
//! generated from their clap definitions, so they always match `--help`. Writes
//! `OUT/man1/*.1` (one page per program and per `detourctl` subcommand) and
//! `OUT/{bash,zsh,fish}/` completions; `packaging/build-deb` puts them where Debian looks.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::CommandFactory;
use clap_complete::Shell;

/// What the generated pages lack: the files the package installs, and where to read more.
const DETOURD_FILES: &str = r#".SH FILES
.TP
\fI/etc/detour/detourd.toml\fR
The service's configuration (every key, commented with its default). Check it with
\fBdetourd \-\-check\-config \-\-config /etc/detour/detourd.toml\fR.
.TP
\fI/run/detour/\fR
The iceoryx2 runtime directory of the user \fBdetour\fR, and the saved goal of each namespace.
.TP
\fI/dev/shm/detour<uid>_*\fR
The channels' shared memory.
.SH SEE ALSO
\fBdetourctl\fR(1), \fBdetour\-bridge\fR(1), \fBsystemctl\fR(1), /usr/share/doc/detour/README.md
"#;

const BRIDGE_FILES: &str = r#".SH FILES
.TP
\fI/etc/detour/detour\-bridge.toml\fR
The bridge service's configuration (every key, commented). Enable the service with
\fBsystemctl enable \-\-now detour\-bridge\fR.
.SH SEE ALSO
\fBdetourd\fR(1), \fBdetourctl\fR(1), /usr/share/doc/detour/README.md
"#;

fn programs() -> [(clap::Command, &'static str); 3] {
    [
        (detourd::cli::Cli::command(), DETOURD_FILES),
        (detourctl::cli::Cli::command(), ""),
        (detour_bridge::cli::Cli::command(), BRIDGE_FILES),
    ]
}

fn main() -> ExitCode {
    let Some(out) = std::env::args_os().nth(1).map(PathBuf::from) else {
        eprintln!("usage: detour-package-docs OUT_DIR");
        return ExitCode::from(64);
    };
    match generate(&out) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("detour-package-docs: cannot write into {}: {e}", out.display());
            ExitCode::from(73)
        }
    }
}

fn generate(out: &Path) -> std::io::Result<()> {
    let man = out.join("man1");
    std::fs::create_dir_all(&man)?;
    for (command, extra) in programs() {
        clap_mangen::generate_to(command.clone(), &man)?;
        if !extra.is_empty() {
            let page = man.join(format!("{}.1", command.get_name()));
            let text = std::fs::read_to_string(&page)? + extra;
            std::fs::write(&page, text)?;
        }
        for shell in [Shell::Bash, Shell::Zsh, Shell::Fish] {
            let dir = out.join(shell.to_string());
            std::fs::create_dir_all(&dir)?;
            let name = command.get_name().to_owned();
            clap_complete::generate_to(shell, &mut command.clone(), name, &dir)?;
        }
    }
    Ok(())
}
