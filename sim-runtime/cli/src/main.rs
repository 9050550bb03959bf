//! `gsim`: the command-line front end. Argument parsing and reporting only;
//! every command is a function of the libraries (`model-dsl`, `codegen`,
//! `sim-runtime`).
//!
//! Exit status: 0 on success, 1 for bad input (a model with errors, a state
//! file that does not fit the model), 2 for usage errors (clap's own).
//! Errors print as `PATH:LINE:COL: error: MESSAGE` for model files, else
//! `error: MESSAGE`; never a panic or a backtrace.

mod eval;
mod state;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// Symbolic multibody dynamics for .gmodel models.
#[derive(Parser)]
#[command(name = "gsim", version, about, long_about = None, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Parse and check a model; print a summary, or every error found.
    Check {
        /// The model file.
        file: PathBuf,
    },
    /// Evaluate the equations of motion once and print EVAL JSON.
    Eval {
        /// The model file.
        file: PathBuf,
        /// State, constants and inputs (STATE JSON); default: the model's initial values.
        #[arg(long)]
        state: Option<PathBuf>,
        /// Constraint variant; default: the model's first.
        #[arg(long)]
        variant: Option<String>,
    },
}

/// A failure already rendered for the user.
pub(crate) struct Reported(pub(crate) String);

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Check { file } => check(&file),
        Command::Eval { file, state, variant } => eval::run(&file, state.as_deref(), variant.as_deref()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Reported(msg)) => {
            eprint!("{msg}");
            if !msg.ends_with('\n') {
                eprintln!();
            }
            ExitCode::from(1)
        }
    }
}

/// Compiles a model file, rendering errors the way the contract says.
pub(crate) fn compile(file: &std::path::Path) -> Result<model_dsl::Compiled, Reported> {
    model_dsl::compile_path(file).map_err(|e| {
        let n = e.error_count();
        let mut s = e.render();
        if matches!(e, model_dsl::CompileError::Invalid { .. }) {
            s.push_str(&format!("error: {} has {n} error{}\n", file.display(), if n == 1 { "" } else { "s" }));
        }
        Reported(s)
    })
}

fn check(file: &std::path::Path) -> Result<(), Reported> {
    let c = compile(file)?;
    if !c.warnings.is_empty() {
        eprint!("{}", c.warnings.render(&c.sources));
    }
    print!("{}", model_dsl::summary(&c.model));
    Ok(())
}
