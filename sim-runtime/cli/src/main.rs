//! `gsim`: the command-line front end. Argument parsing and reporting only;
//! every command is a function of the libraries (`model-dsl`, `codegen`,
//! `sim-runtime`).
//!
//! Exit status: 0 on success, 1 for bad input (a model with errors, a state
//! file that does not fit the model), 2 for usage errors (clap's own).
//! Errors print as `PATH:LINE:COL: error: MESSAGE` for model files, else
//! `error: MESSAGE`; never a panic or a backtrace.

mod bench;
mod calibrate;
mod eval;
mod optimize;
mod reproduce;
mod state;
mod swing;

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
        /// Use the compiled code of a bundled model instead of the interpreter.
        #[arg(long)]
        compiled: bool,
    },
    /// Print the Rust code generated for a model, formatted.
    Codegen {
        /// The model file.
        file: PathBuf,
    },
    /// Simulate one downswing of the reference model and print its summary.
    Swing {
        #[command(flatten)]
        who: Who,
        /// Controls (JSON: control name to seconds, or OPT JSON); default: the shipped ones.
        #[arg(long)]
        controls: Option<PathBuf>,
        /// Also write the time series (CSV), SWING JSON and plots (PNG, SVG) here.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print SWING JSON.
        #[arg(long)]
        json: bool,
        /// Integrate with the thesis's Kutta–Merson and tolerances instead of the default.
        #[arg(long)]
        thesis_integrator: bool,
    },
    /// Optimise the muscle controls of the reference model for one golfer and club.
    Optimize {
        #[command(flatten)]
        who: Who,
        #[command(flatten)]
        search: Search,
        /// Write the best controls, the history (CSV, plot) and a checkpoint after every generation here.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue the run whose checkpoint is in --out.
        #[arg(long)]
        resume: bool,
        /// Start CMA-ES at these controls (a control object or OPT JSON), with a local step size.
        #[arg(long, value_name = "FILE")]
        start: Option<PathBuf>,
        /// Print OPT JSON.
        #[arg(long)]
        json: bool,
    },
    /// Choose each golfer's strength so that its optimised clubhead speed hits the thesis's (Table 3.1.2.1).
    Calibrate {
        #[command(flatten)]
        search: Search,
        /// A scenario file in place of models/golfer6.swing.json (its models must be bundled).
        #[arg(long, value_name = "FILE")]
        scenario: Option<PathBuf>,
        /// Start every CMA-ES search at the golfer's shipped controls (a local refinement: minutes, not a fresh search).
        #[arg(long)]
        from_shipped: bool,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run the thesis's chapter-3 experiments and write a report (REPORT.md, CSV, plots), each number beside the thesis's.
    Reproduce {
        /// Use the shipped controls instead of optimising every swing afresh (seconds instead of minutes).
        #[arg(long, conflicts_with_all = ["method", "seed", "budget"])]
        quick: bool,
        /// Folder of the report.
        #[arg(long)]
        out: PathBuf,
        /// A scenario file in place of models/golfer6.swing.json: its models bundled, its golfers and clubs named as the reference's.
        #[arg(long, value_name = "FILE")]
        scenario: Option<PathBuf>,
        #[command(flatten)]
        search: Search,
    },
    /// Time the hot paths on this machine.
    Bench {
        /// Print BENCH JSON.
        #[arg(long)]
        json: bool,
    },
}

/// Which golfer swings which club.
#[derive(clap::Args)]
struct Who {
    /// Golfer: slow, medium or fast (default: the scenario's).
    #[arg(long)]
    golfer: Option<String>,
    /// Club: flexible, regular, stiff or rigid (default: the scenario's).
    #[arg(long)]
    club: Option<String>,
    /// A scenario file (golfers, clubs, penalties, shipped controls; its models must be bundled) in place of models/golfer6.swing.json.
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
}

impl Who {
    fn pick(&self) -> swing::Pick<'_> {
        swing::Pick { scenario: self.scenario.as_deref(), golfer: self.golfer.as_deref(), club: self.club.as_deref() }
    }
}

/// How controls are searched.
#[derive(clap::Args)]
struct Search {
    /// Search method.
    #[arg(long, value_enum, default_value = "cmaes")]
    method: optimize::SearchMethod,
    /// Seed of every random draw: same seed, same result, whatever the thread count.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulations per optimisation (default: 400000 for ga, the thesis's 200 × 2000; 20000 for cmaes).
    #[arg(long)]
    budget: Option<u64>,
}

/// A failure already rendered for the user.
#[derive(Debug)]
pub(crate) struct Reported(pub(crate) String);

fn main() -> ExitCode {
    exit_quietly_when_stdout_closes();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Check { file } => check(&file),
        Command::Eval { file, state, variant, compiled } => eval::run(&file, state.as_deref(), variant.as_deref(), compiled),
        Command::Codegen { file } => codegen_cmd(&file),
        Command::Bench { json } => bench::run(json),
        Command::Swing { who, controls, out, json, thesis_integrator } => {
            swing::run(&who.pick(), controls.as_deref(), out.as_deref(), json, thesis_integrator)
        }
        Command::Optimize { who, search, out, resume, start, json } => optimize::run(&optimize::Request {
            who: who.pick(),
            method: search.method,
            seed: search.seed,
            budget: search.budget,
            out: out.as_deref(),
            resume,
            start: start.as_deref(),
            json,
        }),
        Command::Reproduce { quick, out, scenario, search } => reproduce::run(&reproduce::Request {
            quick,
            out: &out,
            scenario: scenario.as_deref(),
            method: search.method,
            seed: search.seed,
            budget: search.budget,
        }),
        Command::Calibrate { search, scenario, from_shipped, json } => {
            calibrate::run(scenario.as_deref(), search.method, search.seed, search.budget, from_shipped, json)
        }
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

/// `gsim codegen F | head` closes the pipe early and `println!` then panics:
/// a command whose output nobody reads any more stops quietly instead, with
/// the status a shell reports for a tool that SIGPIPE ended (128 + 13).
fn exit_quietly_when_stdout_closes() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let msg = payload.downcast_ref::<String>().map(String::as_str).or_else(|| payload.downcast_ref::<&str>().copied());
        if msg.is_some_and(|m| m.starts_with("failed printing to stdout")) {
            std::process::exit(141);
        }
        default(info);
    }));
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

/// The compiled code of the bundled model `file`, checked to be built from the
/// same text.
pub(crate) fn bundled_system(file: &std::path::Path, c: &model_dsl::Compiled) -> Result<&'static dyn gsim_system::System, Reported> {
    let canonical = std::fs::canonicalize(file).unwrap_or_else(|_| file.to_path_buf());
    let b = models::find(&canonical).ok_or_else(|| {
        let names: Vec<&str> = models::bundled().iter().map(|b| b.file).collect();
        Reported(format!(
            "error: {} is not a bundled model, so it has no compiled code (bundled: {}); drop --compiled to interpret it",
            file.display(),
            names.join(", ")
        ))
    })?;
    let texts: Vec<&str> = c.sources.files().map(|(_, f)| f.text.as_str()).collect();
    if codegen::emit::source_hash(&texts) != b.hash {
        return Err(Reported(format!(
            "error: {} has changed since the compiled `{}` was built; rebuild (cargo build --release) or drop --compiled",
            file.display(),
            b.file
        )));
    }
    Ok(b.system)
}

fn codegen_cmd(file: &std::path::Path) -> Result<(), Reported> {
    let g = codegen::generate(file, None).map_err(|e| Reported(e.to_string()))?;
    let text = codegen::emit::format(&g.tokens).map_err(|e| Reported(format!("error: generated code does not parse: {e}")))?;
    print!("// @generated by `gsim codegen {}`: do not edit.\n{text}", file.display());
    Ok(())
}
