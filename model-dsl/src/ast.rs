//! The spanned syntax tree of one statement list, as written (before loop
//! expansion) or after [`crate::expand`] (all names literal, no loops).

use crate::source::Span;

/// An integer expression in a loop bound or a name interpolation.
#[derive(Clone, Debug, PartialEq)]
pub enum IntExpr {
    /// A literal.
    Lit(i64),
    /// A loop variable.
    Var(String, Span),
    /// Sum.
    Add(Box<IntExpr>, Box<IntExpr>),
    /// Difference.
    Sub(Box<IntExpr>, Box<IntExpr>),
    /// Product.
    Mul(Box<IntExpr>, Box<IntExpr>),
}

impl IntExpr {
    /// Whether the expression mentions a loop variable.
    pub fn has_var(&self) -> bool {
        match self {
            IntExpr::Lit(_) => false,
            IntExpr::Var(..) => true,
            IntExpr::Add(a, b) | IntExpr::Sub(a, b) | IntExpr::Mul(a, b) => a.has_var() || b.has_var(),
        }
    }
}

/// One part of a name.
#[derive(Clone, Debug, PartialEq)]
pub enum NamePart {
    /// Literal characters.
    Lit(String),
    /// `{lo}` or `{lo:hi}`: an interpolation, or a range in a declaration.
    Brace {
        /// The value, or the first value of a range.
        lo: IntExpr,
        /// The last value of a range.
        hi: Option<IntExpr>,
        /// Where the braces are.
        span: Span,
    },
}

/// A name as written, possibly with `{...}` parts.
#[derive(Clone, Debug, PartialEq)]
pub struct Name {
    /// The parts; a single `Lit` once expanded.
    pub parts: Vec<NamePart>,
    /// Where it is written.
    pub span: Span,
}

impl Name {
    /// A literal name.
    pub fn lit(text: impl Into<String>, span: Span) -> Name {
        Name { parts: vec![NamePart::Lit(text.into())], span }
    }

    /// The text, if the name has no `{...}` parts left.
    pub fn text(&self) -> Option<&str> {
        match self.parts.as_slice() {
            [NamePart::Lit(s)] => Some(s),
            _ => None,
        }
    }

    /// The text of an expanded name. Names leave [`crate::expand`] literal, so
    /// later passes use this.
    pub fn as_str(&self) -> &str {
        self.text().unwrap_or("<unexpanded>")
    }
}

/// A unit as written after a number: factors with integer powers.
#[derive(Clone, Debug, PartialEq)]
pub struct UnitExpr {
    /// `(atom, power)`; division gives negative powers.
    pub factors: Vec<(String, i32)>,
    /// Where it is written.
    pub span: Span,
}

/// Binary operators.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinOp {
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`
    Mul,
    /// `/`
    Div,
    /// `^`
    Pow,
}

/// An expression with its span.
#[derive(Clone, Debug, PartialEq)]
pub struct Expr {
    /// What it is.
    pub kind: ExprKind,
    /// Where it is written.
    pub span: Span,
}

/// Expression forms.
#[derive(Clone, Debug, PartialEq)]
pub enum ExprKind {
    /// A plain number.
    Number(f64),
    /// A number with a unit: `0.2 m`.
    Quantity(f64, UnitExpr),
    /// A scalar name, or a frame/body/point name used as an argument.
    Name(Name),
    /// `NAME>`: a basis vector, named vector or derived kinematic vector.
    Vector(Name),
    /// `NAME>>`: a named dyadic.
    Dyadic(Name),
    /// `0>`.
    ZeroVector,
    /// `NAME'` (order 1) or `NAME''` (order 2).
    Derivative(Name, u8),
    /// `-x`.
    Neg(Box<Expr>),
    /// `a op b`.
    Binary(BinOp, Box<Expr>, Box<Expr>),
    /// `a op b op c ...`: three or more operands joined by `+`/`-` or by
    /// `*`/`/` (one precedence level, left to right). Kept flat rather than
    /// as nested [`ExprKind::Binary`], so that the sums of generated models
    /// (thousands of terms) are no deeper than they are written.
    Chain(Box<Expr>, Vec<(BinOp, Expr)>),
    /// `f(args)`.
    Call(Name, Vec<Arg>),
    /// `[a, b; c, d]`.
    Matrix(Vec<Vec<Expr>>),
    /// `{A, B}`.
    Set(Vec<Name>),
    /// `"text"`.
    Str(String),
}

/// A call argument, positional or `keyword = value`.
#[derive(Clone, Debug, PartialEq)]
pub struct Arg {
    /// The keyword, for `k = v` arguments.
    pub keyword: Option<Name>,
    /// The value.
    pub value: Expr,
}

/// Declaration keywords.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DeclKind {
    /// `newtonian N`
    Newtonian,
    /// `frames A, B`
    Frames,
    /// `bodies A, B` (each with frame `A` and mass centre `AO`)
    Bodies,
    /// `points P, Q`
    Points,
    /// `particles P` (points with mass)
    Particles,
    /// `constants L = 0.2 m`
    Constants,
    /// `coordinates Q = 10 deg`
    Coordinates,
    /// `speeds U{3}`
    Speeds,
    /// `auxiliary U11` (speeds used only to compute reactions)
    Auxiliary,
    /// `specified T : N*m` (inputs)
    Specified,
    /// `reactions F : N` (unknown constraint forces, solved from auxiliary speeds)
    Reactions,
}

impl DeclKind {
    /// The keyword.
    pub fn keyword(self) -> &'static str {
        match self {
            DeclKind::Newtonian => "newtonian",
            DeclKind::Frames => "frames",
            DeclKind::Bodies => "bodies",
            DeclKind::Points => "points",
            DeclKind::Particles => "particles",
            DeclKind::Constants => "constants",
            DeclKind::Coordinates => "coordinates",
            DeclKind::Speeds => "speeds",
            DeclKind::Auxiliary => "auxiliary",
            DeclKind::Specified => "specified",
            DeclKind::Reactions => "reactions",
        }
    }
}

/// One declared name with an optional unit and value.
#[derive(Clone, Debug, PartialEq)]
pub struct DeclItem {
    /// The name (a range like `U{10}` before expansion).
    pub name: Name,
    /// `: unit`.
    pub unit: Option<UnitExpr>,
    /// `= value`.
    pub value: Option<Expr>,
}

/// `name = value`.
#[derive(Clone, Debug, PartialEq)]
pub struct Assign {
    /// Left-hand side.
    pub name: Name,
    /// Right-hand side.
    pub value: Expr,
}

/// A statement with its span.
#[derive(Clone, Debug, PartialEq)]
pub struct Stmt {
    /// What it is.
    pub kind: StmtKind,
    /// The whole statement.
    pub span: Span,
    /// Written with `redefine`: replaces an earlier definition of the same thing.
    pub redefine: bool,
}

/// Statement forms.
#[derive(Clone, Debug, PartialEq)]
pub enum StmtKind {
    /// `include "file.gmodel"`.
    Include(String),
    /// `for i = lo:hi ... end`.
    For {
        /// Loop variable.
        var: String,
        /// First value.
        lo: IntExpr,
        /// Last value (inclusive).
        hi: IntExpr,
        /// Body.
        body: Vec<Stmt>,
    },
    /// Declarations.
    Declare {
        /// Which kind.
        kind: DeclKind,
        /// The names.
        items: Vec<DeclItem>,
    },
    /// `mass A = MA, B = MB`.
    Mass(Vec<Assign>),
    /// `inertia A, I1, I2, I3[, I12, I23, I31]`.
    Inertia {
        /// The body.
        body: Name,
        /// The moments and products.
        values: Vec<Expr>,
    },
    /// `lock NAME: U2 = U1 held by TAB3`.
    Lock {
        /// Lock name.
        name: Name,
        /// The dependent speed (left of `=`).
        speed: Expr,
        /// What it equals.
        value: Expr,
        /// The input that holds the lock.
        held_by: Name,
    },
    /// `variant NAME = {LOCK, ...}`.
    Variant {
        /// Variant name.
        name: Name,
        /// Locks it holds.
        locks: Vec<Name>,
    },
    /// `initial variant NAME`.
    InitialVariant(Name),
    /// `output A = expr, B`.
    Output(Vec<(Name, Option<Expr>)>),
    /// `parameters set.name: K1 = ..., K2 = ...`.
    Parameters {
        /// Dotted name.
        name: String,
        /// Where the name is.
        name_span: Span,
        /// Overrides.
        items: Vec<Assign>,
    },
    /// `constrain NAME: lhs = rhs [in FRAME]`.
    Constrain {
        /// Constraint name.
        name: Name,
        /// Left side.
        lhs: Expr,
        /// Right side.
        rhs: Expr,
        /// The frame whose basis a vector constraint is resolved in (and its
        /// reaction reported in); `None`: the Newtonian frame.
        frame: Option<Name>,
    },
    /// `limit NAME(coordinate = Q, lower = ..., upper = ..., stiffness = ..., damping = ...)`.
    Limit {
        /// Limit name.
        name: Name,
        /// Keyword arguments.
        args: Vec<Assign>,
    },
    /// `actuator NAME(key = value, ...)`.
    Actuator {
        /// Actuator name.
        name: Name,
        /// Keyword arguments.
        args: Vec<Assign>,
    },
    /// `command(args)`: simprot, dircos, kindiffs, gravity, force, torque, spring, damper.
    Command {
        /// Command name.
        name: Name,
        /// Arguments.
        args: Vec<Arg>,
    },
    /// `Q' = expr` (order 1).
    Kindiff {
        /// The coordinate.
        coord: Name,
        /// Number of primes.
        order: u8,
        /// Right side.
        value: Expr,
    },
    /// `NAME> = vector`.
    AssignVector(Assign),
    /// `NAME>> = dyadic`.
    AssignDyadic(Assign),
    /// `NAME = scalar`.
    AssignScalar(Assign),
}
