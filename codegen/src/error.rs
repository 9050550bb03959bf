//! Errors of the symbolic derivation. They name model entities, never source
//! text: `codegen` does not see text (the CLI locates entities through
//! `ModelSpans` when it reports).

use std::fmt;

/// Why equations could not be derived.
#[derive(Clone, Debug, PartialEq)]
pub enum DeriveError {
    /// A construct the derivation does not handle, with the reason.
    Unsupported(String),
    /// A velocity is not linear in the generalized speeds.
    NonlinearVelocity {
        /// What moves (point or frame).
        what: String,
        /// The speed it is nonlinear in.
        speed: String,
    },
    /// A reaction appears in the equations of real motion (it is not workless).
    ReactionDoesWork {
        /// The reaction.
        reaction: String,
    },
    /// A lock's holding input has no effect on the locked speed's equations.
    InactiveLock {
        /// The lock.
        lock: String,
        /// Its input.
        input: String,
        /// The variant.
        variant: String,
    },
    /// A motion constraint is not linear in the speeds.
    NonlinearConstraint {
        /// The constraint.
        constraint: String,
    },
    /// The equations outgrew the memory bound ([`crate::expr::MAX_NODES`]).
    TooLarge {
        /// Expression nodes built when the derivation stopped.
        nodes: usize,
    },
}

impl fmt::Display for DeriveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DeriveError::Unsupported(m) => write!(f, "{m}"),
            DeriveError::NonlinearVelocity { what, speed } => {
                write!(f, "the velocity of `{what}` is not linear in speed `{speed}`; Kane's method needs velocities linear in the speeds")
            }
            DeriveError::ReactionDoesWork { reaction } => write!(
                f,
                "reaction `{reaction}` enters the equations of the real motion; a reaction must act only through auxiliary speeds"
            ),
            DeriveError::InactiveLock { lock, input, variant } => write!(
                f,
                "in variant `{variant}`, lock `{lock}` cannot be held: input `{input}` does not act on the locked motion"
            ),
            DeriveError::NonlinearConstraint { constraint } => {
                write!(f, "constraint `{constraint}` is not linear in the speeds")
            }
            DeriveError::TooLarge { nodes } => write!(
                f,
                "the equations outgrew the derivation's memory bound ({nodes} expression nodes, the limit is {}); split the model or reduce its size",
                crate::expr::MAX_NODES
            ),
        }
    }
}

impl std::error::Error for DeriveError {}
