//! Writes the man pages of `l3gd20d` from its clap definition
//! (`l3gd20d::cmd::Cli`): `l3gd20d.1` and one `l3gd20d-<subcommand>.1` per
//! subcommand, uncompressed, into the directory given.
//!
//! A separate binary rather than a subcommand so that the daemon's command
//! line stays the contract of docs/architecture.md section 5; `packaging/build-deb.sh`
//! runs it and gzips the pages for the .deb.
//!
//! Usage: `l3gd20d-mangen OUT_DIR`

use std::io::Write;
use std::path::Path;
use std::process::ExitCode;

use clap::CommandFactory;
use clap_mangen::Man;

/// The top page's FILES and SEE ALSO sections (roff); clap knows neither.
const TOP_EXTRA: &str = r#".SH FILES
.TP
\fI/etc/l3gd20d/l3gd20d.toml\fR
The configuration (a conffile of the package). Every key is documented in it
with its default; check it with \fBl3gd20d check\-config\fR.
.TP
\fI/var/lib/l3gd20d/\fR
The persisted state: bias and temperature table ([state] directory).
.TP
\fI/usr/lib/systemd/system/l3gd20d.service\fR
The systemd unit (\fBType=notify\fR, watchdog, \fBsystemctl reload\fR re\-reads the configuration).
.TP
\fI/usr/share/doc/l3gd20d/\fR
README (wiring, calibration, troubleshooting) and the Python client in \fIexamples/\fR.
.SH ENVIRONMENT
.TP
\fBRUST_LOG\fR
Log filter (e.g. \fBinfo\fR, \fBwarn,l3gd20d=debug\fR); overrides [log] level.
.SH EXIT STATUS
0 success; 2 bad usage, bad configuration, bad input file, a missing device or a chip
that is not an L3GD20 (the message names the file, line, column, key, device or value);
1 any other failure.
.SH SEE ALSO
\fBl3gd20d\-run\fR(1), \fBl3gd20d\-replay\fR(1), \fBl3gd20d\-record\fR(1),
\fBl3gd20d\-simulate\fR(1), \fBl3gd20d\-calibrate\fR(1), \fBl3gd20d\-evaluate\fR(1),
\fBl3gd20d\-echo\fR(1), \fBl3gd20d\-check\-config\fR(1), \fBsystemctl\fR(1), \fBjournalctl\fR(1)
"#;

/// Renders one page: clap_mangen's sections, then `extra` (roff), then the version.
fn render(cmd: clap::Command, extra: &str, w: &mut dyn Write) -> std::io::Result<()> {
    let version = cmd.get_version().map(str::to_owned);
    let has_subcommands = cmd.has_subcommands();
    let man = Man::new(cmd)
        .manual("l3gd20d manual")
        .source(format!("l3gd20d {}", version.as_deref().unwrap_or("")));
    man.render_title(w)?;
    man.render_name_section(w)?;
    man.render_synopsis_section(w)?;
    man.render_description_section(w)?;
    man.render_options_section(w)?;
    if has_subcommands {
        man.render_subcommands_section(w)?;
    }
    w.write_all(extra.as_bytes())?;
    if version.is_some() {
        man.render_version_section(w)?;
    }
    Ok(())
}

fn write_pages(out: &Path) -> std::io::Result<Vec<String>> {
    let mut cmd = l3gd20d::cmd::Cli::command().disable_help_subcommand(true);
    cmd.build();
    let mut written = Vec::new();
    let mut page = |cmd: clap::Command, extra: &str| -> std::io::Result<()> {
        let name = Man::new(cmd.clone()).get_filename();
        let mut f = std::io::BufWriter::new(std::fs::File::create(out.join(&name))?);
        render(cmd, extra, &mut f)?;
        f.flush()?;
        written.push(name);
        Ok(())
    };
    for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
        page(sub.clone(), ".SH SEE ALSO\n\\fBl3gd20d\\fR(1)\n")?;
    }
    page(cmd, TOP_EXTRA)?;
    Ok(written)
}

fn main() -> ExitCode {
    let mut args = std::env::args_os().skip(1);
    let (Some(out), None) = (args.next(), args.next()) else {
        eprintln!("usage: l3gd20d-mangen OUT_DIR");
        return ExitCode::from(2);
    };
    let out = Path::new(&out);
    match std::fs::create_dir_all(out).and_then(|()| write_pages(out)) {
        Ok(pages) => {
            for p in pages {
                println!("{}", out.join(p).display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("l3gd20d-mangen: {}: {e}", out.display());
            ExitCode::from(1)
        }
    }
}
