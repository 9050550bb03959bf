//! The checked, span-free semantic model.
//!
//! This is what `codegen` consumes: every name resolved to a typed id, every
//! quantity in SI units and radians, every expression typed (scalar, vector or
//! dyadic) and dimensionally consistent. Nothing here refers to source text; the
//! [`ModelSpans`] side table maps ids back to where they were written.
//!
//! **Invariants** (established by `check`, relied on downstream):
//! - `frames[0]` is the Newtonian frame; every other frame has an orientation,
//!   and following parents always reaches frame 0 (the frame tree is a tree).
//! - Every point but the origin (`origin`) has a position relative to another
//!   point, and following those reaches the origin, which is fixed in N.
//! - Every coordinate has exactly one kinematic equation (`Coordinate::qdot`).
//! - Masses and inertias depend on constants only; a body's inertia is about its
//!   mass centre, in its own frame's basis.
//! - Locks name one dependent speed, a value linear in the other speeds with
//!   constant coefficients, and a specified input that holds them; no input
//!   holds two locks of one variant.

use crate::units::Dims;

macro_rules! ids {
    ($($(#[$m:meta])* $name:ident),* $(,)?) => {$(
        $(#[$m])*
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub struct $name(pub u32);
        impl $name {
            /// The index into the model's table.
            pub fn index(self) -> usize { self.0 as usize }
        }
    )*};
}

ids! {
    /// A frame (bodies have one each).
    FrameId,
    /// A rigid body.
    BodyId,
    /// A point (mass centres and particles included).
    PointId,
    /// A constant.
    ConstId,
    /// A generalized coordinate.
    CoordId,
    /// A generalized speed (auxiliary speeds included).
    SpeedId,
    /// A specified input.
    InputId,
    /// An unknown reaction force or torque component.
    ReactionId,
    /// A named scalar definition.
    ScalarId,
    /// A named vector definition.
    VectorId,
    /// A named dyadic definition.
    DyadicId,
    /// A lock.
    LockId,
    /// A variant.
    VariantId,
}

/// The whole model.
#[derive(Clone, Debug, Default)]
pub struct Model {
    /// File stem of the root file.
    pub name: String,
    /// Frames; index 0 is Newtonian.
    pub frames: Vec<Frame>,
    /// Bodies.
    pub bodies: Vec<Body>,
    /// Points.
    pub points: Vec<Point>,
    /// The point fixed in N that all positions hang from.
    pub origin: PointId,
    /// Constants.
    pub constants: Vec<Constant>,
    /// Generalized coordinates.
    pub coordinates: Vec<Coordinate>,
    /// Generalized speeds, in declaration order (auxiliary ones flagged).
    pub speeds: Vec<Speed>,
    /// Specified inputs.
    pub inputs: Vec<Input>,
    /// Unknown reactions solved from the auxiliary speeds' equations.
    pub reactions: Vec<Reaction>,
    /// Named scalars (`TCD3 = -K1*QD3 - D*U5`).
    pub scalars: Vec<ScalarDef>,
    /// Named vectors.
    pub vectors: Vec<VectorDef>,
    /// Named dyadics.
    pub dyadics: Vec<DyadicDef>,
    /// Gravitational acceleration, if any.
    pub gravity: Option<VecExpr>,
    /// Forces, torques, springs and dampers.
    pub loads: Vec<Load>,
    /// Workless constraints, always enforced.
    pub constraints: Vec<Constraint>,
    /// One-sided stops on coordinates.
    pub limits: Vec<Limit>,
    /// Locks that variants may hold.
    pub locks: Vec<Lock>,
    /// Constraint variants (at least one).
    pub variants: Vec<Variant>,
    /// The variant a simulation starts in.
    pub initial_variant: VariantId,
    /// Muscle torque generators and other actuators.
    pub actuators: Vec<Actuator>,
    /// Named outputs.
    pub outputs: Vec<Output>,
    /// Named sets of constant values.
    pub parameter_sets: Vec<ParameterSet>,
}

/// A reference frame.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Name.
    pub name: String,
    /// Orientation relative to its parent; `None` only for the Newtonian frame.
    pub orientation: Option<Orientation>,
    /// Angular velocity relative to the parent, when given explicitly.
    pub angular_velocity: Option<VecExpr>,
    /// The body this frame belongs to.
    pub body: Option<BodyId>,
}

/// How a frame is rotated from its parent.
#[derive(Clone, Debug)]
pub struct Orientation {
    /// The parent frame.
    pub parent: FrameId,
    /// The rotation.
    pub rotation: Rotation,
}

/// Rotation forms.
#[derive(Clone, Debug)]
pub enum Rotation {
    /// A right-handed rotation by `angle` about a unit axis fixed in both frames;
    /// `axis` are its components in the parent's basis (equal in the child's).
    Simple {
        /// Unit axis, parent components.
        axis: [Expr; 3],
        /// `Some(k)` when the axis is the basis vector `k` (0-based), for compact
        /// direction cosines.
        basis: Option<usize>,
        /// Angle (radians).
        angle: Expr,
    },
    /// Successive rotations about axes (0-based indices); `body_fixed` says
    /// whether later axes are those of the rotated frame (Autolev BODYijk) or of
    /// the parent (SPACEijk).
    Sequence {
        /// The three axes.
        axes: [usize; 3],
        /// Body-fixed or space-fixed.
        body_fixed: bool,
        /// The three angles.
        angles: [Expr; 3],
    },
    /// Direction cosines given as a matrix: `m[i][j] = parent_i · child_j`.
    Matrix(Box<[[Expr; 3]; 3]>),
}

/// A rigid body.
#[derive(Clone, Debug)]
pub struct Body {
    /// Name.
    pub name: String,
    /// Its frame.
    pub frame: FrameId,
    /// Its mass centre (named `<body>O`).
    pub mass_center: PointId,
    /// Mass (constant).
    pub mass: Expr,
    /// Central inertia in the body frame: `[I11, I22, I33, I12, I23, I31]`.
    pub inertia: [Expr; 6],
}

/// A point.
#[derive(Clone, Debug)]
pub struct Point {
    /// Name.
    pub name: String,
    /// Position relative to another point; `None` for the origin.
    pub position: Option<(PointId, VecExpr)>,
    /// Velocity in N, when given explicitly.
    pub velocity: Option<VecExpr>,
    /// Acceleration in N, when given explicitly.
    pub acceleration: Option<VecExpr>,
    /// Mass, for particles.
    pub mass: Option<Expr>,
    /// The body whose mass centre this is.
    pub body: Option<BodyId>,
}

/// A constant with its default value (SI).
#[derive(Clone, Debug)]
pub struct Constant {
    /// Name.
    pub name: String,
    /// Default value.
    pub value: f64,
    /// Dimensions.
    pub dims: Dims,
}

/// A generalized coordinate.
#[derive(Clone, Debug)]
pub struct Coordinate {
    /// Name.
    pub name: String,
    /// Initial value (SI/radians).
    pub initial: f64,
    /// Dimensions (none for angles).
    pub dims: Dims,
    /// Its kinematic differential equation.
    pub qdot: Qdot,
}

/// How a coordinate's time derivative is known.
#[derive(Clone, Debug)]
pub enum Qdot {
    /// Written: `Q' = expr` (coordinates, speeds, constants, inputs, time).
    Given(Expr),
    /// Derived from the given angular velocity of `frame` relative to its parent:
    /// the coordinate is angle `index` of that frame's rotation (`kindiffs`).
    FromRotation {
        /// The rotated frame (its angular velocity must be given).
        frame: FrameId,
        /// Which angle of its rotation (0 for a simple rotation).
        index: u8,
    },
}

/// A generalized speed.
#[derive(Clone, Debug)]
pub struct Speed {
    /// Name.
    pub name: String,
    /// Initial value.
    pub initial: f64,
    /// Dimensions.
    pub dims: Dims,
    /// Auxiliary: used only to expose reactions; zero in the motion.
    pub auxiliary: bool,
}

/// A specified input (joint torque, prescribed force, ...).
#[derive(Clone, Debug)]
pub struct Input {
    /// Name.
    pub name: String,
    /// Dimensions.
    pub dims: Dims,
    /// Value when none is given.
    pub default: f64,
}

/// An unknown reaction component.
#[derive(Clone, Debug)]
pub struct Reaction {
    /// Name.
    pub name: String,
    /// Dimensions.
    pub dims: Dims,
}

/// A named scalar.
#[derive(Clone, Debug)]
pub struct ScalarDef {
    /// Name.
    pub name: String,
    /// Definition.
    pub expr: Expr,
    /// Dimensions.
    pub dims: Dims,
}

/// A named vector.
#[derive(Clone, Debug)]
pub struct VectorDef {
    /// Name.
    pub name: String,
    /// Definition.
    pub expr: VecExpr,
}

/// A named dyadic.
#[derive(Clone, Debug)]
pub struct DyadicDef {
    /// Name.
    pub name: String,
    /// Definition.
    pub expr: DyadExpr,
}

/// Loads.
#[derive(Clone, Debug)]
pub enum Load {
    /// A force on `point`; with `reaction`, the opposite force acts there.
    Force {
        /// Where it acts.
        point: PointId,
        /// Where its reaction acts.
        reaction: Option<PointId>,
        /// The force.
        force: VecExpr,
    },
    /// A torque on `frame`; with `reaction`, the opposite torque acts there.
    Torque {
        /// On which frame (body or massless frame).
        frame: FrameId,
        /// Reaction frame.
        reaction: Option<FrameId>,
        /// The torque.
        torque: VecExpr,
    },
    /// A torsional spring–damper on the simple rotation of `frame` from its
    /// parent: torque `(-k·angle - c·angle')` about the axis on `frame`, the
    /// opposite on the parent; potential energy `k·angle²/2`.
    JointSpring {
        /// The child frame of a simple rotation.
        frame: FrameId,
        /// Stiffness (N·m/rad), if any.
        stiffness: Option<Expr>,
        /// Damping (N·m·s/rad), if any.
        damping: Option<Expr>,
    },
    /// A linear spring–damper between two points: force along the line,
    /// `k·(length - free_length) + c·length'`, pulling them together when
    /// stretched; potential `k·(length - free_length)²/2`.
    PointSpring {
        /// First point.
        a: PointId,
        /// Second point.
        b: PointId,
        /// Stiffness (N/m), if any.
        stiffness: Option<Expr>,
        /// Free length (m).
        free_length: Expr,
        /// Damping (N·s/m), if any.
        damping: Option<Expr>,
    },
}

/// A workless constraint, enforced in every variant.
///
/// Its reaction is one multiplier per residual: the generalized force
/// `Σ λₖ ∂ṙₖ/∂u` that keeps `rₖ = 0`. For a vector constraint `X> = Y>`
/// resolved in frame `F` (`rₖ = (X - Y)·Fₖ`), `λₖ` is the `Fₖ` component of
/// the force (or torque) the constraint applies at the tip of `X`: for
/// `P_A_B> = 0>`, the force on `B`, its opposite acting on `A`.
#[derive(Clone, Debug)]
pub struct Constraint {
    /// Name.
    pub name: String,
    /// Configuration (holonomic, `phi(q, t) = 0`) or motion (linear in speeds).
    pub kind: ConstraintKind,
    /// The scalar residuals that must be zero.
    pub residuals: Vec<Expr>,
    /// Dimensions of the residuals.
    pub dims: Dims,
    /// Dimensions of each multiplier (a force for a position, a torque for
    /// an angle).
    pub reaction_dims: Dims,
    /// The outputs that report the multipliers, one per residual.
    pub reaction_outputs: Vec<String>,
    /// For a vector constraint `X> = Y>`: the vector `X> - Y>` and the frame
    /// it is resolved in (`residuals[k] = (X> - Y>)·frameₖ`); the kinematic
    /// rate of this vector (positions differentiated as point velocities)
    /// gives the partial velocities of the points it joins, so reactions
    /// exposed by auxiliary speeds see the constraint's force.
    pub vector: Option<(VecExpr, FrameId)>,
}

/// A one-sided stop on a coordinate: beyond a bound, a spring (and damper)
/// pushes back with generalized force `-k·(q - upper) - c·q'` above `upper`,
/// `k·(lower - q) - c·q'` below `lower`; zero between. Its spring energy
/// counts in `pe()`, its damping in `power()`.
#[derive(Clone, Debug)]
pub struct Limit {
    /// Name.
    pub name: String,
    /// The coordinate it stops.
    pub coordinate: CoordId,
    /// Lower bound (constant), if any.
    pub lower: Option<Expr>,
    /// Upper bound (constant), if any.
    pub upper: Option<Expr>,
    /// Stiffness of the stop (constant, > 0).
    pub stiffness: Expr,
    /// Damping while engaged (constant), if any.
    pub damping: Option<Expr>,
}

/// Kinds of constraint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConstraintKind {
    /// On coordinates and time; differentiated to the speed level.
    Configuration,
    /// On speeds (linear), coordinates and time.
    Motion,
}

/// A joint lock: `speed = value`, held by the input `held_by`.
#[derive(Clone, Debug)]
pub struct Lock {
    /// Name.
    pub name: String,
    /// The dependent speed (eliminated while the lock holds).
    pub speed: SpeedId,
    /// What it equals: linear in other speeds, constant coefficients.
    pub value: Expr,
    /// The input whose value becomes an unknown, solved so that the lock holds.
    pub held_by: InputId,
}

/// A set of locks held together.
#[derive(Clone, Debug)]
pub struct Variant {
    /// Name.
    pub name: String,
    /// The locks.
    pub locks: Vec<LockId>,
}

/// An actuator: a muscle torque generator driving one input.
///
/// Torque `direction · peak · (1 - exp(-rise (t - onset))) · fv(w)` with
/// `fv(w) = (vmax - w) / (vmax + shape·w)` for `w = direction · velocity`,
/// from `onset` until `onset + duration` (no duration: to the end).
#[derive(Clone, Debug)]
pub struct Actuator {
    /// Name.
    pub name: String,
    /// The input it drives.
    pub input: InputId,
    /// Peak (isometric) output, e.g. N·m.
    pub peak: Expr,
    /// Velocity at which output falls to zero.
    pub vmax: Expr,
    /// Activation rate (1/s).
    pub rise: Expr,
    /// Force–velocity shape constant (`G` of the thesis).
    pub shape: Expr,
    /// The velocity the generator works against (e.g. `U2 - U1`).
    pub velocity: Expr,
    /// +1 or -1: the direction the generator pushes.
    pub direction: f64,
    /// Whether output is cut to zero once `w > vmax`.
    pub cutoff: bool,
    /// Whether the generator has a duration control (otherwise on to the end).
    pub has_duration: bool,
}

/// A named output.
#[derive(Clone, Debug)]
pub struct Output {
    /// Name.
    pub name: String,
    /// Definition.
    pub expr: Expr,
    /// Dimensions.
    pub dims: Dims,
}

/// Named constant overrides (a club, a golfer).
#[derive(Clone, Debug)]
pub struct ParameterSet {
    /// Dotted name, e.g. `club.flexible`.
    pub name: String,
    /// Constant values (SI).
    pub values: Vec<(ConstId, f64)>,
}

/// Elementary functions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Func {
    /// sin
    Sin,
    /// cos
    Cos,
    /// tan
    Tan,
    /// asin
    Asin,
    /// acos
    Acos,
    /// atan
    Atan,
    /// atan2(y, x)
    Atan2,
    /// sqrt
    Sqrt,
    /// exp
    Exp,
    /// natural log
    Log,
    /// abs
    Abs,
    /// sign (-1, 0, 1)
    Sign,
}

impl Func {
    /// Source name and number of arguments.
    pub fn from_name(name: &str) -> Option<(Func, usize)> {
        Some(match name {
            "sin" => (Func::Sin, 1),
            "cos" => (Func::Cos, 1),
            "tan" => (Func::Tan, 1),
            "asin" => (Func::Asin, 1),
            "acos" => (Func::Acos, 1),
            "atan" => (Func::Atan, 1),
            "atan2" => (Func::Atan2, 2),
            "sqrt" => (Func::Sqrt, 1),
            "exp" => (Func::Exp, 1),
            "log" => (Func::Log, 1),
            "abs" => (Func::Abs, 1),
            "sign" => (Func::Sign, 1),
            _ => return None,
        })
    }
}

/// Something with mass.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MassRef {
    /// A body.
    Body(BodyId),
    /// A particle.
    Particle(PointId),
}

/// Scalar expressions.
#[derive(Clone, Debug)]
pub enum Expr {
    /// A number.
    Num(f64),
    /// Time.
    Time,
    /// A constant.
    Const(ConstId),
    /// A coordinate.
    Coord(CoordId),
    /// A speed.
    Speed(SpeedId),
    /// A speed's time derivative (only outputs may use it).
    SpeedDot(SpeedId),
    /// A specified input.
    Input(InputId),
    /// A specified input's time derivative of the given order.
    InputDot(InputId, u8),
    /// An unknown reaction.
    Reaction(ReactionId),
    /// The multiplier of residual `row` of constraint `constraint` (only
    /// the outputs that report a constraint's reaction use it).
    ConstraintReaction {
        /// Index into [`Model::constraints`].
        constraint: u32,
        /// Residual index within it.
        row: u8,
    },
    /// A named scalar.
    Scalar(ScalarId),
    /// Negation.
    Neg(Box<Expr>),
    /// Sum.
    Add(Box<Expr>, Box<Expr>),
    /// Difference.
    Sub(Box<Expr>, Box<Expr>),
    /// Product.
    Mul(Box<Expr>, Box<Expr>),
    /// Quotient.
    Div(Box<Expr>, Box<Expr>),
    /// Power.
    Pow(Box<Expr>, Box<Expr>),
    /// Function call.
    Call(Func, Vec<Expr>),
    /// Total time derivative.
    Dt(Box<Expr>),
    /// Dot product.
    Dot(Box<VecExpr>, Box<VecExpr>),
    /// Vector magnitude.
    Mag(Box<VecExpr>),
    /// `dot(a, D, b)` = `a · D · b`.
    DyadComponent(Box<VecExpr>, Box<DyadExpr>, Box<VecExpr>),
    /// Kinetic energy of all bodies and particles.
    KineticEnergy,
    /// Potential energy: gravity plus springs.
    PotentialEnergy,
    /// Power of the non-conservative loads (forces, torques, dampers):
    /// `d(KE + PE)/dt` equals it along a solution.
    Power,
    /// Total mass of some bodies/particles.
    TotalMass(Vec<MassRef>),
    /// `k`-th principal moment (ascending, 0-based) of a symmetric dyadic.
    Principal(Box<DyadExpr>, u8),
}

/// Vector expressions.
#[derive(Clone, Debug)]
pub enum VecExpr {
    /// The zero vector.
    Zero,
    /// Basis vector `axis` (0-based) of a frame.
    Basis(FrameId, u8),
    /// A named vector.
    Named(VectorId),
    /// Scalar times vector.
    Scale(Box<Expr>, Box<VecExpr>),
    /// Sum.
    Add(Box<VecExpr>, Box<VecExpr>),
    /// Difference.
    Sub(Box<VecExpr>, Box<VecExpr>),
    /// Negation.
    Neg(Box<VecExpr>),
    /// Cross product.
    Cross(Box<VecExpr>, Box<VecExpr>),
    /// Position of the second point relative to the first.
    Position(PointId, PointId),
    /// Velocity of a point in a frame.
    Velocity(PointId, FrameId),
    /// Acceleration of a point in a frame.
    Acceleration(PointId, FrameId),
    /// Angular velocity of the first frame in the second.
    AngularVelocity(FrameId, FrameId),
    /// Angular acceleration of the first frame in the second.
    AngularAcceleration(FrameId, FrameId),
    /// Time derivative in a frame.
    Dt(Box<VecExpr>, FrameId),
    /// Position of the mass centre of some bodies/particles relative to a point.
    CenterOfMass(PointId, Vec<MassRef>),
    /// `D · v`.
    DyadDot(Box<DyadExpr>, Box<VecExpr>),
    /// `v · D`.
    DotDyad(Box<VecExpr>, Box<DyadExpr>),
    /// `v / |v|`.
    Unit(Box<VecExpr>),
}

/// Dyadic expressions.
#[derive(Clone, Debug)]
pub enum DyadExpr {
    /// A named dyadic.
    Named(DyadicId),
    /// Inertia of bodies/particles about a point.
    Inertia(PointId, Vec<MassRef>),
    /// Outer product `a b`.
    Outer(Box<VecExpr>, Box<VecExpr>),
    /// Scalar times dyadic.
    Scale(Box<Expr>, Box<DyadExpr>),
    /// Sum.
    Add(Box<DyadExpr>, Box<DyadExpr>),
    /// Difference.
    Sub(Box<DyadExpr>, Box<DyadExpr>),
}

/// Where each entity of a [`Model`] was written; parallel to the model's tables.
#[derive(Clone, Debug, Default)]
pub struct ModelSpans {
    /// Frames (declaration).
    pub frames: Vec<crate::Span>,
    /// Bodies.
    pub bodies: Vec<crate::Span>,
    /// Points.
    pub points: Vec<crate::Span>,
    /// Constants.
    pub constants: Vec<crate::Span>,
    /// Coordinates.
    pub coordinates: Vec<crate::Span>,
    /// Speeds.
    pub speeds: Vec<crate::Span>,
    /// Inputs.
    pub inputs: Vec<crate::Span>,
    /// Loads.
    pub loads: Vec<crate::Span>,
    /// Locks.
    pub locks: Vec<crate::Span>,
    /// Variants.
    pub variants: Vec<crate::Span>,
    /// Outputs.
    pub outputs: Vec<crate::Span>,
    /// Constraints.
    pub constraints: Vec<crate::Span>,
    /// Limits.
    pub limits: Vec<crate::Span>,
    /// Actuators.
    pub actuators: Vec<crate::Span>,
}

impl Model {
    /// Index of the first speed that is not auxiliary, etc.: the real speeds.
    pub fn real_speeds(&self) -> impl Iterator<Item = (SpeedId, &Speed)> {
        self.speeds.iter().enumerate().filter(|(_, s)| !s.auxiliary).map(|(i, s)| (SpeedId(i as u32), s))
    }

    /// Finds an output by name.
    pub fn output(&self, name: &str) -> Option<&Output> {
        self.outputs.iter().find(|o| o.name == name)
    }

    /// Finds a constant by name.
    pub fn constant(&self, name: &str) -> Option<ConstId> {
        self.constants.iter().position(|c| c.name == name).map(|i| ConstId(i as u32))
    }

    /// Finds a variant by name.
    pub fn variant(&self, name: &str) -> Option<VariantId> {
        self.variants.iter().position(|c| c.name == name).map(|i| VariantId(i as u32))
    }

    /// Finds a parameter set by name.
    pub fn parameter_set(&self, name: &str) -> Option<&ParameterSet> {
        self.parameter_sets.iter().find(|p| p.name == name)
    }
}
