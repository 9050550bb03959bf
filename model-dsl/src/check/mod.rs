//! Semantic checks: AST (expanded) → [`Model`].
//!
//! The checker runs in passes, each collecting every problem it finds:
//! 1. `declare`: declarations into the scope, definition keys (what each
//!    statement defines) with `redefine` handling and duplicate detection;
//! 2. `statements`: each surviving statement is resolved and lowered to typed
//!    model expressions (`lower` does names, types and units);
//! 3. `validate`: whole-model structure (frame tree, point tree, kinematic
//!    equations, locks and variants) and physics (masses, inertias, axes).
//!
//! The result is a model only if no error was found.

mod declare;
mod lower;
mod statements;
mod validate;


use crate::ast::Stmt;
use crate::diag::Diagnostics;
use crate::model::*;
use crate::source::{SourceMap, Span};
use crate::units::Dims;
use std::collections::HashMap;

/// What a name in expression position refers to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Entity {
    Newtonian(FrameId),
    Frame(FrameId),
    Body(BodyId),
    Point(PointId),
    Constant(ConstId),
    Coord(CoordId),
    Speed(SpeedId),
    Input(InputId),
    Reaction(ReactionId),
}

impl Entity {
    fn kind(self) -> &'static str {
        match self {
            Entity::Newtonian(_) => "the Newtonian frame",
            Entity::Frame(_) => "a frame",
            Entity::Body(_) => "a body",
            Entity::Point(_) => "a point",
            Entity::Constant(_) => "a constant",
            Entity::Coord(_) => "a coordinate",
            Entity::Speed(_) => "a speed",
            Entity::Input(_) => "a specified input",
            Entity::Reaction(_) => "a reaction",
        }
    }
}

/// A named definition awaiting (lazy) lowering.
#[derive(Clone, Debug)]
pub(crate) struct PendingDef {
    pub(crate) stmt: usize,
    pub(crate) span: Span,
    pub(crate) state: DefState,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum DefState {
    Pending,
    InProgress,
    Done(u32, Dims),
    Failed,
}

/// The checker's working state.
pub(crate) struct Checker<'a> {
    pub(crate) sources: &'a SourceMap,
    pub(crate) stmts: &'a [Stmt],
    pub(crate) diags: Diagnostics,
    pub(crate) model: Model,
    pub(crate) spans: ModelSpans,
    /// Scalar names: constants, coordinates, speeds, inputs, reactions.
    pub(crate) scope: HashMap<String, (Entity, Span)>,
    /// Geometric names: frames, bodies, points. A separate namespace, as in
    /// Autolev, where body `D` and the damping constant `D` coexist.
    pub(crate) geo: HashMap<String, (Entity, Span)>,
    /// Named scalars, vectors and dyadics by name.
    pub(crate) scalar_defs: HashMap<String, PendingDef>,
    pub(crate) vector_defs: HashMap<String, PendingDef>,
    pub(crate) dyadic_defs: HashMap<String, PendingDef>,
    /// Statements that survived redefinition, in order.
    pub(crate) live: Vec<usize>,
    /// Position uses to validate once the point tree is known.
    pub(crate) position_uses: Vec<(PointId, PointId, Span)>,
    /// Which statement located each point / oriented each frame.
    pub(crate) point_located_at: HashMap<PointId, Span>,
    pub(crate) frame_oriented_at: HashMap<FrameId, Span>,
    pub(crate) kin_at: HashMap<CoordId, Span>,
    pub(crate) mass_at: HashMap<BodyId, Span>,
    pub(crate) inertia_at: HashMap<BodyId, Span>,
    pub(crate) newtonian: Option<FrameId>,
    pub(crate) initial_variant: Option<(String, Span)>,
    pub(crate) lock_names: HashMap<String, LockId>,
    pub(crate) variant_names: HashMap<String, VariantId>,
    pub(crate) gravity_at: Option<Span>,
    /// Given angular velocities `W_A_B>`: (A, B, where).
    pub(crate) given_angvel: Vec<(FrameId, FrameId, Span)>,
    /// `kindiffs(parent, child)` statements to resolve once orientations are known.
    pub(crate) pending_kindiffs: Vec<(FrameId, FrameId, Span)>,
    /// Joint springs (load index, coordinate, where) to attach to their rotation.
    pub(crate) pending_joint_springs: Vec<(usize, CoordId, Span)>,
    /// Locks whose statement had errors (kept so lock ids stay aligned).
    pub(crate) broken_locks: std::collections::HashSet<usize>,
    /// What statements that reported an error tried to define. The whole-model
    /// checks skip "X has no orientation / mass / position / kinematic
    /// equation" for these: the user did write X, and its own error says why it
    /// did not take.
    pub(crate) failed: std::collections::HashSet<declare::Key>,
    /// Statements were lost before checking (syntax errors, unreadable
    /// includes): "X is missing" errors are skipped, since the lost statement
    /// may be what defines X, and its own error is the one to fix.
    pub(crate) incomplete: bool,
    /// Named definitions used by nothing: (where, name, 0 scalar / 1 vector /
    /// 2 dyadic).
    pub(crate) unused: Vec<(Span, String, u8)>,
    /// Named definitions being lowered inside one another right now.
    pub(crate) def_depth: usize,
}

/// The result of checking: the model (if there were no errors), its spans and
/// all diagnostics.
#[derive(Debug)]
pub struct Checked {
    /// The model, `None` when errors were found.
    pub model: Option<Model>,
    /// Where each entity was written.
    pub spans: ModelSpans,
    /// Everything found.
    pub diagnostics: Diagnostics,
}

/// Checks expanded statements (see [`crate::expand`]).
pub fn check(sources: &SourceMap, stmts: &[Stmt], name: &str) -> Checked {
    check_with(sources, stmts, name, false)
}

/// [`check`], told whether statements were lost to earlier errors (then
/// whatever they might have defined is not reported missing).
pub fn check_with(sources: &SourceMap, stmts: &[Stmt], name: &str, incomplete: bool) -> Checked {
    let mut c = Checker {
        sources,
        stmts,
        diags: Diagnostics::new(),
        model: Model { name: name.to_string(), ..Model::default() },
        spans: ModelSpans::default(),
        scope: HashMap::new(),
        geo: HashMap::new(),
        scalar_defs: HashMap::new(),
        vector_defs: HashMap::new(),
        dyadic_defs: HashMap::new(),
        live: Vec::new(),
        position_uses: Vec::new(),
        point_located_at: HashMap::new(),
        frame_oriented_at: HashMap::new(),
        kin_at: HashMap::new(),
        mass_at: HashMap::new(),
        inertia_at: HashMap::new(),
        newtonian: None,
        initial_variant: None,
        lock_names: HashMap::new(),
        variant_names: HashMap::new(),
        gravity_at: None,
        given_angvel: Vec::new(),
        pending_kindiffs: Vec::new(),
        pending_joint_springs: Vec::new(),
        broken_locks: Default::default(),
        failed: Default::default(),
        incomplete,
        unused: Vec::new(),
        def_depth: 0,
    };
    c.declare();
    c.statements();
    c.validate();
    c.warn_unused();
    let model = if c.diags.has_errors() { None } else { Some(c.model) };
    Checked { model, spans: c.spans, diagnostics: c.diags }
}

impl Checker<'_> {
    pub(crate) fn error(&mut self, span: Span, msg: impl Into<String>) {
        self.diags.error(span, msg);
    }

    /// Suggestion suffix ("; did you mean `X`?") from names of the given kinds.
    pub(crate) fn did_you_mean(&self, name: &str, filter: impl Fn(Entity) -> bool) -> String {
        let cands = self.scope.iter().chain(&self.geo).filter(|(_, (e, _))| filter(*e)).map(|(n, _)| n.as_str());
        match crate::diag::suggest(name, cands) {
            Some(s) => format!("; did you mean `{s}`?"),
            None => String::new(),
        }
    }
}
