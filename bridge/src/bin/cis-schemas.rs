//! `cis-schemas`: writes the JSON Schemas of every topic's JSON form
//! (generated from the wire types) into a directory, or checks that a
//! directory holds exactly them.

use std::path::PathBuf;
use std::process::ExitCode;

use cis_bridge::schema;
use cis_cli::exit::Failure;
use clap::Parser;

/// Write or check the JSON Schemas of the topics' JSON forms.
#[derive(Parser)]
#[command(name = "cis-schemas", version)]
struct Args {
    /// Write every schema into this directory, e.g. deploy/schemas.
    #[arg(long, value_name = "DIR", conflicts_with = "check")]
    write: Option<PathBuf>,
    /// Exit 1 if this directory's schemas differ from the types.
    #[arg(long, value_name = "DIR")]
    check: Option<PathBuf>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match (&args.write, &args.check) {
        (Some(dir), _) => match schema::write_dir(dir) {
            Ok(()) => {
                println!(
                    "cis-schemas: wrote {} schemas to {}",
                    schema::all().len(),
                    dir.display()
                );
                ExitCode::SUCCESS
            }
            // The directory is the user's.
            Err(e) => Failure::input(e).report("cis-schemas"),
        },
        (None, Some(dir)) => {
            let stale = schema::stale_files(dir);
            if stale.is_empty() {
                return ExitCode::SUCCESS;
            }
            eprintln!(
                "cis-schemas: {} differs from the types in {}; regenerate with `{}`",
                dir.display(),
                stale.join(", "),
                schema::REGENERATE
            );
            ExitCode::from(1)
        }
        (None, None) => {
            Failure::input(anyhow::anyhow!("give --write DIR or --check DIR")).report("cis-schemas")
        }
    }
}
