//! `gsim`: the command-line front end. Argument parsing and reporting only;
//! every command is a function of the libraries (`model-dsl`, `codegen`,
//! `gsim-load`, `sim-runtime`, `gsim-golf`).
//!
//! Exit status: 0 on success, 1 for any error (a model with errors, a state
//! file that does not fit the model, a usage error, an internal error), 130
//! for a search stopped by SIGINT (its checkpoint written), 141 when the
//! reader of standard output went away. Errors print as
//! `PATH:LINE:COL: error: MESSAGE` for model files, else `error: MESSAGE`;
//! never a panic or a backtrace: a panic that escapes a command (a bug) is
//! reported as an internal error.

/// Writes to standard output. A reader that went away ends the command
/// quietly, with the status a shell reports for a tool that SIGPIPE ended
/// (`gsim codegen F | head`); any other failure (a full disk) returns the
/// error from the enclosing function.
macro_rules! out {
    ($($t:tt)*) => {
        if let Err(e) = $crate::write_stdout(format_args!($($t)*)) {
            return Err(e.into());
        }
    };
}

/// [`out!`] with a newline.
macro_rules! outln {
    () => { out!("\n") };
    ($($t:tt)*) => { out!("{}\n", format_args!($($t)*)) };
}

/// Writes to standard error; a failure there is ignored, as nobody is left
/// to tell (the exit status still says what happened).
macro_rules! err {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = std::io::stderr().write_fmt(format_args!($($t)*));
    }};
}

/// [`err!`] with a newline.
macro_rules! errln {
    () => { err!("\n") };
    ($($t:tt)*) => { err!("{}\n", format_args!($($t)*)) };
}

mod bench;
mod golf;
mod model;

use clap::{Parser, Subcommand, ValueEnum};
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
        /// Use compiled code instead of the interpreter (same numbers).
        #[arg(long)]
        compiled: bool,
    },
    /// Print the Rust code generated for a model, formatted.
    Codegen {
        /// The model file.
        file: PathBuf,
    },
    /// Integrate a model from a state with its inputs held constant; CSV time series and SIM JSON.
    Simulate {
        /// The model file.
        file: PathBuf,
        /// Start (STATE JSON: time, coordinates, speeds, constants, inputs); default: the model's initial values.
        #[arg(long)]
        state: Option<PathBuf>,
        /// Constraint variant, its locks held throughout; default: the model's initial variant.
        #[arg(long)]
        variant: Option<String>,
        /// End time (s).
        #[arg(long, default_value_t = 1.0)]
        t_end: f64,
        /// Write the time series (simulation.csv, units in the header) and SIM JSON (simulation.json) here.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print SIM JSON.
        #[arg(long)]
        json: bool,
        /// How the model runs (see `swing --help`).
        #[arg(long, value_enum, default_value = "auto")]
        backend: BackendArg,
        /// Integrator: the Rosenbrock method ROS34PW2 (stiff models) or Dormand–Prince 5(4).
        #[arg(long, value_enum, default_value = "rosenbrock")]
        integrator: IntegratorArg,
        /// Relative tolerance (the absolute one is 1e-2 of it).
        #[arg(long, default_value_t = 1e-4)]
        rtol: f64,
    },
    /// Solve the configuration, then the velocity constraints from a guess; print a consistent STATE JSON.
    Assemble {
        /// The model file.
        file: PathBuf,
        /// The guess (STATE JSON); default: the model's initial values.
        #[arg(long)]
        state: Option<PathBuf>,
        /// Coordinates and speeds to keep as given (comma-separated names).
        #[arg(long, value_delimiter = ',')]
        hold: Vec<String>,
        /// Variant whose locks the speeds must satisfy; default: the model's initial variant.
        #[arg(long)]
        variant: Option<String>,
    },
    /// Build a model's compiled code into the cache (keyed by its text), so every command runs it compiled.
    Compile {
        /// The model file.
        file: PathBuf,
    },
    /// Simulate one downswing with the shipped (or given) controls and print its summary.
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
    /// Optimise the muscle controls of one golfer and club.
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
        /// Replace the results and checkpoint of an earlier run in --out (without it, such a folder is refused).
        #[arg(long, conflicts_with = "resume")]
        force: bool,
        /// Start CMA-ES at these controls (a control object or OPT JSON), with a local step size.
        #[arg(long, value_name = "FILE")]
        start: Option<PathBuf>,
        /// Print OPT JSON.
        #[arg(long)]
        json: bool,
    },
    /// Choose each golfer's strength so that its optimised clubhead speed hits the scenario's target (Table 3.1.2.1).
    Calibrate {
        #[command(flatten)]
        search: Search,
        #[command(flatten)]
        scenario: ScenarioArg,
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
        /// A scenario file or bundled scenario, each a reading of the thesis reported side by side with the others, the first in full (default: golfer6.swing.json and golfer6.free-timing.swing.json).
        #[arg(long = "scenario", value_name = "FILE")]
        scenarios: Vec<PathBuf>,
        /// How the models run (as for the other commands).
        #[arg(long, value_enum, default_value = "auto")]
        backend: BackendArg,
        #[command(flatten)]
        search: Search,
    },
    /// Time the hot paths on this machine.
    Bench {
        /// Print BENCH JSON.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        scenario: ScenarioArg,
    },
}

/// A scenario file and how to run its models.
#[derive(clap::Args, Clone)]
struct ScenarioArg {
    /// A scenario file (golfers, clubs, penalties, controls; its model any .gmodel path, relative to the scenario), or a bundled scenario's name (golfer6.free-timing.swing.json), in place of models/golfer6.swing.json.
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// How the models run: compiled code when some matches their text, else the interpreter (auto); always the interpreter; or compiled code, built into the cache when missing.
    #[arg(long, value_enum, default_value = "auto")]
    backend: BackendArg,
}

/// `--backend`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum BackendArg {
    /// Compiled code (bundled or cached) when its text matches, else the interpreter.
    Auto,
    /// Always the interpreter.
    Interpreted,
    /// Compiled code; built into the cache when missing.
    Compiled,
}

impl BackendArg {
    fn choice(self) -> gsim_load::BackendChoice {
        match self {
            BackendArg::Auto => gsim_load::BackendChoice::Auto,
            BackendArg::Interpreted => gsim_load::BackendChoice::Interpreted,
            BackendArg::Compiled => gsim_load::BackendChoice::Compiled,
        }
    }

    fn load_options(self) -> gsim_load::LoadOptions {
        gsim_load::LoadOptions { backend: self.choice(), progress: true, ..gsim_load::LoadOptions::default() }
    }
}

impl ScenarioArg {
    fn load_options(&self) -> gsim_load::LoadOptions {
        self.backend.load_options()
    }

    fn study(&self) -> Result<gsim_golf::Study, Reported> {
        gsim_golf::Study::open_or_reference(self.scenario.as_deref(), &self.load_options()).map_err(Reported::from)
    }
}

/// Which golfer swings which club, in which scenario.
#[derive(clap::Args)]
struct Who {
    /// Golfer: slow, medium or fast (default: the scenario's).
    #[arg(long)]
    golfer: Option<String>,
    /// Club: flexible, regular, stiff or rigid (default: the scenario's).
    #[arg(long)]
    club: Option<String>,
    #[command(flatten)]
    scenario: ScenarioArg,
}

impl Who {
    fn setup(&self) -> Result<gsim_golf::Setup, Reported> {
        Ok(self.scenario.study()?.setup(self.golfer.as_deref(), self.club.as_deref())?)
    }
}

/// How controls are searched.
#[derive(clap::Args)]
struct Search {
    /// Search method.
    #[arg(long, value_enum, default_value = "cmaes")]
    method: MethodArg,
    /// Seed of every random draw: same seed, same result, whatever the thread count [default: 1; a resumed run: its own].
    #[arg(long)]
    seed: Option<u64>,
    /// Simulations per optimisation (default: 400000 for ga, the thesis's 200 × 2000; 20000 for cmaes).
    #[arg(long)]
    budget: Option<u64>,
}

/// `--integrator`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum IntegratorArg {
    /// ROS34PW2, L-stable: steps limited by accuracy, not by stiff dampers.
    Rosenbrock,
    /// Dormand–Prince 5(4), explicit.
    Dopri5,
}

impl IntegratorArg {
    fn method(self, rtol: f64) -> Result<sim_runtime::drive::Method, Reported> {
        if !(rtol.is_finite() && rtol > 0.0 && rtol < 1.0) {
            return Err(Reported(format!("error: --rtol must be in (0, 1), not {rtol}")));
        }
        let atol = rtol * 1e-2;
        Ok(match self {
            IntegratorArg::Rosenbrock => sim_runtime::drive::Method::Rosenbrock { rtol, atol },
            IntegratorArg::Dopri5 => sim_runtime::drive::Method::DormandPrince { rtol, atol },
        })
    }
}

/// `--method`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum MethodArg {
    /// The thesis's genetic algorithm (Appendix D): 200 × 2000.
    Ga,
    /// CMA-ES with bounds and BIPOP restarts.
    Cmaes,
}

impl Search {
    fn config(&self) -> gsim_golf::search::SearchConfig {
        let method = match self.method {
            MethodArg::Ga => gsim_golf::search::SearchMethod::Ga,
            MethodArg::Cmaes => gsim_golf::search::SearchMethod::Cmaes,
        };
        gsim_golf::search::SearchConfig {
            method,
            seed: self.seed.unwrap_or(1),
            seed_from_checkpoint: self.seed.is_none(),
            budget: self.budget,
            ..Default::default()
        }
    }
}

/// A failure already rendered for the user.
#[derive(Debug)]
pub(crate) struct Reported(pub(crate) String);

impl From<gsim_golf::StudyError> for Reported {
    fn from(e: gsim_golf::StudyError) -> Reported {
        match e {
            gsim_golf::StudyError::Load(l) => Reported::from(l),
            gsim_golf::StudyError::Scenario(gsim_golf::scenario::ScenarioError::Invalid(located)) => Reported(located),
            other => Reported(format!("error: {other}")),
        }
    }
}

impl From<gsim_load::LoadError> for Reported {
    fn from(e: gsim_load::LoadError) -> Reported {
        match e {
            gsim_load::LoadError::Model(c) => rendered(&c),
            other => Reported(format!("error: {other}")),
        }
    }
}

/// A model's errors, located, and how many there were.
fn rendered(e: &model_dsl::CompileError) -> Reported {
    let n = e.error_count();
    let mut s = e.render();
    if let model_dsl::CompileError::Invalid { sources, .. } = e {
        let root = sources.files().next().map(|(_, f)| f.path.display().to_string()).unwrap_or_default();
        s.push_str(&format!("error: {root} has {n} error{}\n", if n == 1 { "" } else { "s" }));
    }
    Reported(s)
}

/// Writes `args` to standard output (see [`out!`]).
pub(crate) fn write_stdout(args: std::fmt::Arguments<'_>) -> Result<(), Reported> {
    use std::io::Write as _;
    let written = std::io::stdout().lock().write_fmt(args);
    written.map_err(stdout_failed)
}

/// The error of a failed write to standard output; a reader that went away
/// ends the process quietly.
fn stdout_failed(e: std::io::Error) -> Reported {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        std::process::exit(141);
    }
    Reported(format!("error: cannot write to standard output: {e}"))
}

fn main() -> ExitCode {
    record_panics();
    watch_derivations();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // Help and version go to stdout with status 0; a usage error is
            // bad input like any other: status 1 (CONTRACT.md).
            let code = if e.use_stderr() { 1 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let result = guarded(|| run(cli)).and_then(|()| {
        use std::io::Write as _;
        std::io::stdout().flush().map_err(stdout_failed)
    });
    let caught = PANICS.load(std::sync::atomic::Ordering::SeqCst);
    if result.is_ok() && caught > 0 {
        // Panics inside simulations that a search scored as failures.
        errln!(
            "warning: {caught} internal error{} (a bug of gsim) caught and scored as failed simulations; the first: {}",
            if caught == 1 { " was" } else { "s were" },
            first_panic().unwrap_or_default()
        );
    }
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Reported(msg)) if msg == INTERRUPTED => ExitCode::from(130),
        Err(Reported(msg)) => {
            err!("{msg}");
            if !msg.ends_with('\n') {
                errln!();
            }
            ExitCode::from(1)
        }
    }
}

/// Prints what a derivation is doing once it has run for a few seconds,
/// every ten seconds: a model of thousands of bodies derives for minutes,
/// and silence would look like a hang.
fn watch_derivations() {
    let watch = || {
        let mut printed: Option<std::time::Instant> = None;
        loop {
            std::thread::sleep(std::time::Duration::from_secs(1));
            let Some(s) = codegen::progress::current() else { continue };
            let running = s.started.elapsed().as_secs();
            if running >= 5 && printed.is_none_or(|t| t.elapsed().as_secs() >= 10) {
                errln!("deriving the equations ({running} s): {} {} of {}, {} expression nodes so far", s.what, s.done + 1, s.total, s.nodes);
                printed = Some(std::time::Instant::now());
            }
        }
    };
    // Without a thread there is no progress line, and nothing else changes.
    let _ = std::thread::Builder::new().name("progress".into()).spawn(watch);
}

/// The error of a command that SIGINT stopped and that said so already.
pub(crate) const INTERRUPTED: &str = "\u{0}interrupted";

fn run(cli: Cli) -> Result<(), Reported> {
    match cli.command {
        Command::Check { file } => check(&file),
        Command::Eval { file, state, variant, compiled } => model::eval(&file, state.as_deref(), variant.as_deref(), compiled),
        Command::Codegen { file } => codegen_cmd(&file),
        Command::Simulate { file, state, variant, t_end, out, json, backend, integrator, rtol } => {
            let method = integrator.method(rtol)?;
            model::simulate(&model::SimulateArgs {
                file: &file,
                state: state.as_deref(),
                variant: variant.as_deref(),
                t_end,
                out: out.as_deref(),
                json,
                backend,
                method,
            })
        }
        Command::Assemble { file, state, hold, variant } => model::assemble(&file, state.as_deref(), &hold, variant.as_deref()),
        Command::Compile { file } => model::compile(&file),
        Command::Bench { json, scenario } => bench::run(&scenario, json),
        Command::Swing { who, controls, out, json, thesis_integrator } => {
            golf::swing(&who, controls.as_deref(), out.as_deref(), json, thesis_integrator)
        }
        Command::Optimize { who, search, out, resume, force, start, json } => {
            golf::optimize(&who, &search, &golf::OptimizeOutput { dir: out.as_deref(), resume, force }, start.as_deref(), json)
        }
        Command::Reproduce { quick, out, scenarios, backend, search } => golf::reproduce(&scenarios, backend, &search, quick, &out),
        Command::Calibrate { search, scenario, from_shipped, json } => golf::calibrate(&scenario, &search, from_shipped, json),
    }
}

/// Runs a command; a panic escaping it (a bug: no input should cause one)
/// becomes an internal error with its message, so that the user sees one
/// line and status 1 rather than a backtrace hint and 101.
fn guarded(command: impl FnOnce() -> Result<(), Reported>) -> Result<(), Reported> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(command)).unwrap_or_else(|payload| {
        let own = payload.downcast_ref::<String>().cloned().or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()));
        Err(Reported(format!(
            "error: internal error (a bug of gsim; please report it with the command that caused it): {}",
            first_panic().or(own).unwrap_or_else(|| "a panic without a message".into())
        )))
    })
}

/// Panics seen (caught by a search, or escaping a command).
static PANICS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
static FIRST_PANIC: std::sync::Mutex<Option<String>> = std::sync::Mutex::new(None);

fn first_panic() -> Option<String> {
    FIRST_PANIC.lock().ok().and_then(|p| p.clone())
}

/// Replaces the default panic message (a backtrace hint for developers) by
/// a record that `main` reports as an internal error: the last line of
/// defence, not the way any input is handled.
fn record_panics() {
    std::panic::set_hook(Box::new(|info| {
        let payload = info.payload();
        let msg = payload.downcast_ref::<String>().map(String::as_str).or_else(|| payload.downcast_ref::<&str>().copied()).unwrap_or("");
        // `println!` in a library whose reader went away.
        if msg.starts_with("failed printing to stdout") && msg.contains("Broken pipe") {
            std::process::exit(141);
        }
        PANICS.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        if let Ok(mut first) = FIRST_PANIC.lock() {
            let at = info.location().map_or_else(String::new, |l| format!(" at {}:{}", l.file(), l.line()));
            first.get_or_insert_with(|| format!("{msg}{at}"));
        }
    }));
}

/// Compiles a model file, rendering errors the way the contract says.
pub(crate) fn compile(file: &std::path::Path) -> Result<model_dsl::Compiled, Reported> {
    model_dsl::compile_path(file).map_err(|e| rendered(&e))
}

fn check(file: &std::path::Path) -> Result<(), Reported> {
    let c = compile(file)?;
    if !c.warnings.is_empty() {
        err!("{}", c.warnings.render(&c.sources));
    }
    out!("{}", model_dsl::summary(&c.model));
    if !c.model.constraints.is_empty() {
        // The initial values are a model's first guess: say when they do not
        // close its loops, and what to run.
        let interp = codegen::Interpreter::new(&c.model).map_err(|e| Reported(format!("error: {}: {e}", file.display())))?;
        if let Some(v) = sim_runtime::constraints::initial_violation(&interp) {
            errln!(
                "warning: the initial values violate {} by {:.3e} {} at the {} level: run `gsim assemble {}` for a consistent state (simulations refuse this one)",
                v.row,
                v.residual,
                v.unit,
                v.level,
                file.display()
            );
        }
    }
    Ok(())
}

fn codegen_cmd(file: &std::path::Path) -> Result<(), Reported> {
    let g = codegen::generate(file, None).map_err(|e| Reported(e.to_string()))?;
    let text = codegen::emit::format(&g.tokens).map_err(|e| Reported(format!("error: generated code does not parse: {e}")))?;
    // The path escaped: a newline in it must not end the comment.
    out!("// @generated by `gsim codegen {}`: do not edit.\n{text}", file.display().to_string().escape_debug());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_escaped_panic_is_an_internal_error_and_a_result_passes_through() {
        let Err(Reported(msg)) = guarded(|| panic!("boom {}", 42)) else { panic!("no error") };
        assert!(msg.starts_with("error: internal error (a bug of gsim"), "{msg}");
        assert!(msg.contains("boom 42"), "{msg}");
        assert!(guarded(|| Ok(())).is_ok());
        let Err(Reported(msg)) = guarded(|| Err(Reported("error: plain".into()))) else { panic!("no error") };
        assert_eq!(msg, "error: plain");
    }

    #[test]
    fn the_resume_command_adds_resume_and_drops_force() {
        let c = resume_like(&["target/gsim", "optimize", "--force", "--out", "d"]);
        assert_eq!(c, "gsim optimize --out d --resume");
        assert_eq!(resume_like(&["gsim", "optimize", "--out", "d", "--resume"]), "gsim optimize --out d --resume");
    }

    fn resume_like(args: &[&str]) -> String {
        golf::resume_command_of(args.iter().map(|s| s.to_string()))
    }
}
