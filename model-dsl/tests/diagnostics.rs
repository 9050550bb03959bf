//! Located diagnostics for malformed models, written as annotated model text
//! in the style of rust-analyzer's diagnostics tests.
//!
//! Each case is a small model in which a comment line of carets under an
//! offending line marks an expected error:
//!
//! ```text
//! simprot(N, TLT, 1, 20 deg)
//! %          ^^^ error: unknown frame `TLT`; did you mean `TILT`?
//! ```
//!
//! `%` starts a comment, so the annotated text is itself a legal model and is
//! compiled exactly as written. An annotation refers to the nearest line above
//! it that is not an annotation (so several can stack under one line); the
//! first caret is the expected column, the number of carets the expected width
//! of a span that ends on that line, and the text after `error:` a substring of
//! the expected message. `note:` annotations likewise match a note of some
//! error. Every error must be annotated: an unexpected one fails the case.
//! An error at column 1 cannot be pointed at from a comment, so such
//! statements are indented (leading blanks are legal).

use model_dsl::{CompileError, Severity, compile_path, compile_str};
use std::path::{Path, PathBuf};

/// A valid model the cases append to: one body turning about N3.
const BASE: &str = "\
newtonian N
bodies A
points O
constants L = 1 m, M = 2 kg, I1 : kg*m^2 = 0.1
coordinates Q
speeds U
mass A = M
inertia A, I1, I1, I1
simprot(N, A, 3, Q)
Q' = U
P_O_AO> = L*A1>
";

#[derive(Debug)]
struct Expected {
    /// 1-based line and column (in characters).
    line: usize,
    col: usize,
    /// Number of carets.
    width: usize,
    /// `error` or `note`.
    kind: String,
    /// Substring of the message.
    message: String,
}

/// The annotations of `text`.
fn annotations(text: &str) -> Vec<Expected> {
    let mut out = Vec::new();
    let mut target = None;
    for (i, line) in text.lines().enumerate() {
        let Some(rest) = line.strip_prefix('%') else {
            target = Some(i + 1);
            continue;
        };
        let body = rest.trim_start();
        if !body.starts_with('^') {
            target = Some(i + 1); // an ordinary comment
            continue;
        }
        let col = line.chars().position(|c| c == '^').expect("a caret") + 1;
        let width = body.chars().take_while(|&c| c == '^').count();
        let after = body[width..].trim_start();
        let (kind, message) = after
            .split_once(':')
            .unwrap_or_else(|| panic!("annotation on line {} needs `error: ...` or `note: ...`: {line}", i + 1));
        assert!(kind == "error" || kind == "note", "annotation kind `{kind}` on line {}", i + 1);
        let line_no = target.unwrap_or_else(|| panic!("annotation on line {} has no line above it", i + 1));
        out.push(Expected { line: line_no, col, width, kind: kind.to_string(), message: message.trim().to_string() });
    }
    out
}

/// One located message found by the compiler (an error or one of its notes).
#[derive(Debug)]
struct Found {
    line: usize,
    col: usize,
    /// Width in characters when the span ends on its first line.
    width: Option<usize>,
    kind: &'static str,
    message: String,
}

fn found(err: &CompileError, root: &Path) -> Vec<Found> {
    let CompileError::Invalid { sources, diagnostics } = err else { panic!("not a model error: {err}") };
    let mut out = Vec::new();
    for d in diagnostics.sorted() {
        assert_eq!(d.severity, Severity::Error, "no warnings are expected: {}", d.message);
        let spans = std::iter::once((d.span, "error", d.message.clone()))
            .chain(d.notes.iter().map(|n| (n.span, "note", n.message.clone())));
        for (span, kind, message) in spans {
            let file = sources.file(span.file);
            // Only the root file carries annotations; errors elsewhere are
            // checked by the include tests.
            assert_eq!(file.path, root, "{kind} outside the annotated file: {message}");
            let (line, col) = file.line_col(span.start as usize);
            let (end_line, end_col) = file.line_col(span.end as usize);
            let width = (end_line == line).then(|| (end_col - col).max(1));
            out.push(Found { line, col, width, kind, message });
        }
    }
    out
}

/// Compiles `text` as the file `path` and checks its annotations.
#[track_caller]
fn check_at(path: &Path, text: &str) {
    let expected = annotations(text);
    let result = compile_str(path, text);
    let err = match (&result, expected.iter().any(|e| e.kind == "error")) {
        (Ok(_), false) => return,
        (Ok(_), true) => panic!("expected errors, but the model compiled:\n{}", numbered(text)),
        (Err(e), _) => e,
    };
    let found = found(err, path);
    let matches = |e: &Expected, f: &Found| {
        e.line == f.line
            && e.col == f.col
            && e.kind == f.kind
            && f.message.contains(&e.message)
            && f.width.is_none_or(|w| w == e.width)
    };
    let mut problems = Vec::new();
    for e in &expected {
        if !found.iter().any(|f| matches(e, f)) {
            problems.push(format!("missing {}:{}: {} (width {}): {}", e.line, e.col, e.kind, e.width, e.message));
        }
    }
    for f in found.iter().filter(|f| f.kind == "error") {
        if !expected.iter().any(|e| matches(e, f)) {
            problems.push(format!("unexpected {}:{}: error (width {:?}): {}", f.line, f.col, f.width, f.message));
        }
    }
    assert!(problems.is_empty(), "{}\n\nmodel:\n{}\nrendered:\n{}", problems.join("\n"), numbered(text), err.render());
}

/// Compiles `text` as `m.gmodel` and checks its annotations.
#[track_caller]
fn check(text: &str) {
    check_at(Path::new("m.gmodel"), text);
}

/// Checks `case` appended to [`BASE`].
#[track_caller]
fn check_base(case: &str) {
    check(&format!("{BASE}{case}"));
}

fn numbered(text: &str) -> String {
    text.lines().enumerate().map(|(i, l)| format!("{:>3} {l}\n", i + 1)).collect()
}

/// A fresh folder under the system temporary folder, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("gsim-diag-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temporary folder");
        TempDir(dir)
    }

    fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, text).expect("write temporary model");
        p
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

// ------------------------------------------------------------ the harness

#[test]
fn base_model_is_valid() {
    compile_str(Path::new("base.gmodel"), BASE).unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn annotations_are_parsed() {
    let a = annotations("X = 1\n%   ^ error: one\n%   ^^ note: two\n% plain comment\nY\n% ^ error: three\n");
    let got: Vec<_> = a.iter().map(|e| (e.line, e.col, e.width, e.kind.as_str(), e.message.as_str())).collect();
    assert_eq!(got, [(1, 5, 1, "error", "one"), (1, 5, 2, "note", "two"), (5, 3, 1, "error", "three")]);
}

#[test]
#[should_panic(expected = "unexpected 12:6: error")]
fn an_unannotated_error_fails_the_case() {
    check_base("mass AA = M\n");
}

#[test]
#[should_panic(expected = "missing 12:7: error")]
fn a_misplaced_annotation_fails_the_case() {
    check_base("mass AA = M\n%     ^^ error: unknown body\n");
}

#[test]
#[should_panic(expected = "expected errors, but the model compiled")]
fn an_annotation_on_a_valid_model_fails_the_case() {
    check_base("X = 1\n%   ^ error: nothing\n");
}

// ------------------------------------------------------------- rendering

#[test]
fn rendered_error_shows_location_line_and_caret() {
    let text = format!("{BASE}frames TILT\nsimprot(N, TLT, 1, 20 deg)\nsimprot(N, TILT, 1, 20 deg)\n");
    let err = compile_str(Path::new("m.gmodel"), &text).unwrap_err();
    assert_eq!(
        err.render(),
        "m.gmodel:13:12: error: unknown frame `TLT`; did you mean `TILT`?\n\
         13 | simprot(N, TLT, 1, 20 deg)\n   \
         |            ^^^\n"
    );
    assert_eq!(err.error_count(), 1);
}

#[test]
fn rendered_duplicate_has_a_note_at_the_first_definition() {
    let err = compile_str(Path::new("dir/m.gmodel"), &format!("{BASE}X = 1\nX = 2\n")).unwrap_err();
    let r = err.render();
    assert!(
        r.starts_with("dir/m.gmodel:13:1: error: `X` is already defined\n13 | X = 2\n   | ^^^^^\n"),
        "{r}"
    );
    assert!(r.contains("dir/m.gmodel:12:1: note: first defined here; write `redefine` to replace it\n12 | X = 1\n   | ^^^^^\n"), "{r}");
}

// ---------------------------------------------------------- unknown names

#[test]
fn unknown_frame() {
    check_base(
        r#"frames TILT
%      ^^^^ error: frame `TILT` has no orientation
simprot(N, TLT, 1, 20 deg)
%          ^^^ error: unknown frame `TLT`; did you mean `TILT`?
"#,
    );
}

#[test]
fn unknown_point() {
    check_base(
        r#"points TIP
constants F0 = 1 N
P_O_TIP> = L*A1>
force(TOP, F0*N1>)
%     ^^^ error: unknown point `TOP`; did you mean `TIP`?
"#,
    );
}

#[test]
fn unknown_body() {
    check(
        r#"newtonian N
bodies ARM
%      ^^^ error: body `ARM` has no mass
points O
constants L = 1 m, M = 2 kg, I1 : kg*m^2 = 0.1
coordinates Q
speeds U
mass ARN = M
%    ^^^ error: unknown body `ARN`; did you mean `ARM`?
inertia ARM, I1, I1, I1
inertia AMR, I1, I1, I1
%       ^^^ error: unknown body `AMR`; did you mean `ARM`?
simprot(N, ARM, 3, Q)
Q' = U
P_O_ARMO> = L*ARM1>
"#,
    );
}

#[test]
fn unknown_constant() {
    check_base(
        r#"constants K = 1 N*m/rad
parameters stiff: KK = 2 N*m/rad
%                 ^^ error: unknown constant `KK`; did you mean `K`?
output W = MM*L
%          ^^ error: unknown name `MM`; did you mean `M`?
"#,
    );
}

#[test]
fn unknown_speed() {
    check_base(
        r#"specified T : N*m
lock STOP: UU = 0 held by T
%          ^^ error: unknown speed `UU`; did you mean `U`?
"#,
    );
}

#[test]
fn unknown_coordinate() {
    check_base(
        r#"constants K = 1 N*m/rad
   QQ' = U
%  ^^ error: unknown coordinate `QQ`; did you mean `Q`?
spring(QA, K)
%      ^^ error: `QA` is not a coordinate; did you mean `Q`?
"#,
    );
}

#[test]
fn unknown_function() {
    check_base(
        r#"output S = sine(Q)
%          ^^^^ error: unknown function `sine`; did you mean `sin`?
"#,
    );
}

#[test]
fn unknown_command() {
    check_base(
        r#"   simprott(N, A, 3, Q)
%  ^^^^^^^^ error: unknown command `simprott`; did you mean `simprot`?
   dot(A1>, N1>)
%  ^^^ error: unknown command `dot`; `dot(...)` is a function, use it in an expression
"#,
    );
}

#[test]
fn unknown_vector() {
    check_base(
        r#"ARM> = L*A1>
output X = dot(AMR>, N1>), Y = dot(A4>, N1>)
%              ^^^ error: unknown vector `AMR>`; did you mean `ARM>`?
%                                  ^^ error: unknown vector `A4>`; did you mean `A1>`?
"#,
    );
}

#[test]
fn unknown_lock_and_variant() {
    check_base(
        r#"specified T : N*m
lock STOP: U = 0 held by T
variant HELD = {STPO}
%               ^^^^ error: unknown lock `STPO`; did you mean `STOP`?
initial variant HLED
%               ^^^^ error: unknown variant `HLED`; did you mean `HELD`?
"#,
    );
}

#[test]
fn unknown_input_of_an_actuator() {
    check_base(
        r#"specified TQ : N*m
torque(N/A, TQ*N3>)
actuator M1(input = TQQ, velocity = U, peak = 10 N*m, vmax = 10 rad/s, rise = 15 1/s, shape = 3)
%                   ^^^ error: an actuator drives a specified input; `TQQ` is not one; did you mean `TQ`?
"#,
    );
}

// ---------------------------------------------- duplicates and `redefine`

#[test]
fn duplicate_declarations() {
    check_base(
        r#"frames A
%      ^ error: `A` is already declared as a body
constants K = 1, K = 2
%         ^ note: first declared here
%                ^ error: `K` is already declared as a constant
"#,
    );
}

#[test]
fn a_body_and_a_constant_may_share_a_name() {
    // Autolev keeps geometric names apart from scalars: body `D` and damping `D`.
    let text = format!("{BASE}frames D\nconstants D = 1\nsimprot(N, D, 1, D)\n");
    compile_str(Path::new("m.gmodel"), &text).unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn duplicate_definitions() {
    check_base(
        r#"  X = 1
% ^^^^^ note: first defined here; write `redefine` to replace it
   X = 2
%  ^^^^^ error: `X` is already defined
   Q' = 2*U
%  ^^^^^^^^ error: the kinematic equation of `Q` is already defined
   simprot(N, A, 1, Q)
%  ^^^^^^^^^^^^^^^^^^^ error: the orientation of `A` is already defined
   mass A = 3 kg
%  ^^^^^^^^^^^^^ error: the mass of `A` is already defined
"#,
    );
}

#[test]
fn redefine_replaces_a_definition() {
    let text = format!("{BASE}X = 1\nredefine X = 2*L\nredefine mass A = 5 kg\nredefine constants L = 2 m\noutput OUT = X\n");
    let c = compile_str(Path::new("m.gmodel"), &text).unwrap_or_else(|e| panic!("{e}"));
    let l = c.model.constants.iter().find(|k| k.name == "L").expect("L");
    assert_eq!(l.value, 2.0);
    assert_eq!(c.model.scalars.iter().filter(|s| s.name == "X").count(), 1);
    assert_eq!(c.model.outputs[0].dims, model_dsl::units::Dims::LENGTH, "the redefinition (2*L, a length) won");
}

#[test]
fn redefine_of_something_undefined() {
    check_base(
        r#"   redefine X = 3
%  ^^^^^^^^^^^^^^ error: nothing to redefine: `X` is not defined before
redefine constants LL = 2 m
%                  ^^ error: nothing to redefine: `LL` is not declared before
   redefine torque(A, 0>)
%  ^^^^^^^^^^^^^^^^^^^^^^ error: `redefine` can only replace a definition
"#,
    );
}

// ------------------------------------------------------------------ arity

#[test]
fn wrong_arity_of_commands() {
    check_base(
        r#"frames F, G
   simprot(N, F, 3)
%  ^^^^^^^^^^^^^^^^ error: `simprot(parent, child, axis, angle)` takes 4 arguments, found 3
   dircos(N, G, body123, Q, Q)
%  ^^^^^^^^^^^^^^^^^^^^^^^^^^^ error: `dircos(parent, child, body123, q1, q2, q3)` takes 6 arguments, found 5
   force(AO, L*N1>, 3)
%  ^^^^^^^^^^^^^^^^^^^ error: `force(P, vector)` or `force(P/Q, vector)` takes 2 arguments, found 3
   torque(A)
%  ^^^^^^^^^ error: `torque(A, vector)` or `torque(A/B, vector)` takes 2 arguments, found 1
"#,
    );
}

#[test]
fn wrong_arity_of_functions() {
    check_base(
        r#"output D1 = dot(A1>), C1 = dot(cross(A1>, A2>, A3>), N1>), S1 = atan2(Q)
%           ^^^^^^^^ error: `dot` takes 2 to 3 arguments (a, b or a, D, b), found 1
%                              ^^^^^^^^^^^^^^^^^^^^ error: `cross` takes 2 arguments (a, b), found 3
%                                                               ^^^^^^^^ error: `atan2` takes 2 arguments (y, x), found 1
"#,
    );
}

#[test]
fn wrong_arity_of_springs() {
    check_base(
        r#"points P
P_O_P> = L*A1>
constants K = 1 N*m/rad, KL = 10 N/m
   spring(Q)
%  ^^^^^^^^^ error: `spring(Q, stiffness)` takes 2 arguments, found 1
   spring(O/P, KL)
%  ^^^^^^^^^^^^^^^ error: `spring(P/Q, stiffness, free_length)` takes 3 arguments, found 2
   damper(Q, K, K)
%  ^^^^^^^^^^^^^^^ error: `damper(Q, damping)` takes 2 arguments, found 3
"#,
    );
}

// ------------------------------------------------------------------- types

#[test]
fn vector_where_a_scalar_is_needed() {
    check_base(
        r#"output S = sin(A1>)
%              ^^^ error: expected a scalar, but `A1>` is a vector
output T = L + A1>
%          ^^^^^^^ error: cannot add a scalar and a vector: `L` and `A1>`
"#,
    );
}

#[test]
fn scalar_where_a_vector_is_needed() {
    check_base(
        r#"force(AO, L)
%         ^ error: expected a vector, but `L` is a scalar
gravity(9.81 m/s^2)
%       ^^^^^^^^^^ error: expected a vector, but `9.81 m/s^2` is a scalar
V> = A1> * A2>
%    ^^^^^^^^^ error: cannot multiply two vectors with `*`; use `dot(a, b)` or `cross(a, b)`
"#,
    );
}

// -------------------------------------------------------------- structure

#[test]
fn coordinate_without_kinematic_equation() {
    check_base(
        r#"coordinates Q2
%           ^^ error: coordinate `Q2` has no kinematic equation; add `Q2' = ...`
"#,
    );
}

#[test]
fn speed_that_no_kinematic_equation_uses() {
    check_base(
        r#"speeds U2
%      ^^ error: speed `U2` has no kinematic equation: no coordinate's rate (`Q' = ...`) depends on it
"#,
    );
}

#[test]
fn frame_without_orientation() {
    check_base(
        r#"frames F
%      ^ error: frame `F` has no orientation; add `simprot(PARENT, F, axis, angle)`
"#,
    );
}

#[test]
fn unlocated_point() {
    check_base(
        r#"points P
%      ^ error: point `P` is not located; give its position, e.g. `P_O_P> = ...` (only the origin `O` needs none)
"#,
    );
}

#[test]
fn constant_without_a_value() {
    check_base(
        r#"constants K, K2 : m
%         ^ error: constant `K` needs a value, e.g. `K = 0.2 m`
%            ^^ error: constant `K2` needs a value
"#,
    );
}

#[test]
fn reactions_without_auxiliary_speeds() {
    check_base(
        r#"reactions R : N
%         ^ error: 0 auxiliary speeds but 1 reaction
"#,
    );
}

#[test]
fn auxiliary_speeds_without_reactions() {
    check_base(
        r#"auxiliary UA : m/s, UB : m/s
%                   ^^ error: 2 auxiliary speeds but 1 reaction
reactions R : N
V_AO_N> = UA*N1> + UB*N2>
"#,
    );
}

#[test]
fn auxiliary_speed_in_no_velocity() {
    check_base(
        r#"auxiliary UA
%         ^^ error: auxiliary speed `UA` appears in no given angular velocity or velocity
reactions R : N*m
"#,
    );
}

#[test]
fn no_newtonian_frame() {
    check(
        r#"   bodies A
%  ^^^^^^^^ error: no Newtonian frame; declare one with `newtonian N`
"#,
    );
}

#[test]
fn two_newtonian_frames() {
    check_base(
        r#"newtonian N2
%         ^^ error: only one Newtonian frame is allowed
"#,
    );
}

#[test]
fn reserved_word_and_assignment_to_a_declared_name() {
    check_base(
        r#"constants pi = 3
%         ^^ error: `pi` is a reserved word and cannot be declared
   Q = 3
%  ^ error: `Q` is a coordinate and cannot be assigned; give its value in the declaration
"#,
    );
}

// ------------------------------------------------------------------ units

#[test]
fn position_in_kg() {
    check_base(
        r#"points P
P_O_P> = M*A1>
%        ^^^^^ error: units don't match: a position must be in m, but `M*A1>` is in kg
"#,
    );
}

#[test]
fn adding_metres_and_kilograms() {
    check_base(
        r#"output S = L + M
%          ^^^^^ error: units don't match: `L` is in m but `M` is in kg
constants K = 1 m + 2 kg
%             ^^^^^^^^^^ error: units don't match: m and kg
"#,
    );
}

#[test]
fn sine_of_a_length() {
    check_base(
        r#"output S = sin(L)
%              ^ error: `sin` needs a dimensionless argument (radians), but `L` is in m
"#,
    );
}

#[test]
fn torque_in_newtons() {
    check_base(
        r#"constants F0 = 3 N
torque(A, F0*N3>)
%         ^^^^^^ error: units don't match: a torque must be in N*m, but `F0*N3>` is in N
force(AO, F0*L*N1>)
%         ^^^^^^^^ error: units don't match: a force must be in N, but `F0*L*N1>` is in N*m
"#,
    );
}

#[test]
fn kinematic_equation_in_wrong_units() {
    check(
        r#"newtonian N
bodies A
points O
constants L = 1 m, M = 2 kg, I1 : kg*m^2 = 0.1
coordinates Q, X : m
speeds U, V : m/s
mass A = M
inertia A, I1, I1, I1
simprot(N, A, 3, Q)
Q' = U*L
%    ^^^ error: units don't match: `Q'` must be in 1/s, but `U*L` is in m/s
X' = U
%    ^ error: units don't match: `X'` must be in m/s, but `U` is in 1/s
P_O_AO> = X*A1>
"#,
    );
}

#[test]
fn declared_unit_and_value_disagree() {
    check_base(
        r#"constants K : N*m/rad = 3 N, C : kg = 4
%                       ^^^ error: units don't match: `K` is declared in N*m but its value is in N
"#,
    );
}

#[test]
fn quantities_that_must_be_constant_or_dimensionless() {
    check_base(
        r#"output E = L^Q, F = 2^L, R = exp(U)
%            ^ error: `L` is in m, so its exponent must be a number
%                     ^ error: an exponent must be dimensionless, but `L` is in m
%                                ^ error: `exp` needs a dimensionless argument (radians), but `U` is in 1/s
"#,
    );
}

// ----------------------------------------------------------------- physics

#[test]
fn rotation_axis_not_a_unit_vector() {
    check_base(
        r#"frames F, G, H
simprot(N, F, N1> + N2>, 1)
%             ^^^^^^^^^ error: the rotation axis is not a unit vector (its length is 1.414214)
simprot(N, G, 0.5*N1>, 1)
%             ^^^^^^^ error: the rotation axis is not a unit vector (its length is 0.500000)
simprot(N, H, 4, 1)
%             ^ error: a rotation axis is 1, 2, 3 (or negative), or a unit vector
"#,
    );
}

#[test]
fn a_unit_axis_in_the_parent_basis_is_fine() {
    let text = format!("{BASE}frames F\nsimprot(N, F, 0.6*N1> + 0.8*N2>, 1)\n");
    compile_str(Path::new("m.gmodel"), &text).unwrap_or_else(|e| panic!("{e}"));
}

/// A model whose masses and inertia the cases fill in. Body A turns about
/// two axes (N1 through F, then F3), so the triangle inequality applies.
fn two_axes(mass: &str, inertia: &str) -> String {
    format!(
        "newtonian N
bodies A
frames F
points O
constants L = 1 m, I1 : kg*m^2 = 0.1
coordinates Q, Q2
speeds U, U2
{mass}
{inertia}
simprot(N, F, 1, Q2)
simprot(F, A, 3, Q)
Q' = U
Q2' = U2
P_O_AO> = L*A1>
"
    )
}

#[test]
fn negative_and_zero_mass() {
    check(&two_axes("mass A = -2 kg\n%    ^ error: the mass of `A` is negative (-2 kg)", "inertia A, I1, I1, I1"));
    check(&two_axes("mass A = 0 kg\n%    ^ error: the mass of `A` must be positive and finite, found 0 kg", "inertia A, I1, I1, I1"));
}

#[test]
fn particle_with_zero_mass() {
    check_base(
        r#"particles P
%         ^ error: the mass of particle `P` must be positive, found 0 kg
P_O_P> = L*A1>
"#,
    );
}

#[test]
fn inertia_not_positive_definite() {
    check(&two_axes(
        "mass A = 1 kg",
        "   inertia A, I1, I1, -I1\n%  ^^^^^^^^^^^^^^^^^^^^^^ error: the inertia of `A` is not positive definite (principal moments -1.000000e-1",
    ));
    // Off-diagonal products can break definiteness with positive moments.
    check(&two_axes(
        "mass A = 1 kg",
        "   inertia A, I1, I1, I1, 2*I1, 0, 0\n%  ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^ error: the inertia of `A` is not positive definite",
    ));
}

#[test]
fn inertia_breaking_the_triangle_inequality() {
    check(&two_axes(
        "mass A = 1 kg",
        "   inertia A, I1, I1, 5*I1\n%  ^^^^^^^^^^^^^^^^^^^^^^^ error: the inertia of `A` breaks the triangle inequality: its largest principal moment 5.000000e-1 exceeds the sum of the others 2.000000e-1 kg*m^2",
    ));
}

#[test]
fn a_body_turning_about_one_axis_is_exempt_from_the_triangle_inequality() {
    // A torso turning about N3 only feels its moment about N3.
    let text = BASE.replace("inertia A, I1, I1, I1", "inertia A, I1, I1, 5*I1");
    compile_str(Path::new("m.gmodel"), &text).unwrap_or_else(|e| panic!("{e}"));
    // The same inertia on a body turning about two axes is an error (above);
    // and a fixed second angle does not count as an axis.
    let fixed = two_axes("mass A = 1 kg", "inertia A, I1, I1, 5*I1").replace("simprot(N, F, 1, Q2)", "simprot(N, F, 1, 20 deg)");
    let fixed = fixed.replace("coordinates Q, Q2", "coordinates Q").replace("speeds U, U2", "speeds U").replace("Q2' = U2\n", "");
    compile_str(Path::new("m.gmodel"), &fixed).unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn mass_depending_on_a_coordinate() {
    check_base(
        r#"bodies B
mass B = 1 kg*Q
%        ^^^^^^ error: a mass must be constant, but it depends on coordinate `Q`
inertia B, I1, I1, I1*cos(t/1 s)
%                  ^^^^^^^^^^^^^ error: a moment of inertia must be constant, but it depends on time `t`
simprot(A, B, 1, 0)
P_AO_BO> = L*A1>
"#,
    );
}

#[test]
fn angle_depending_on_a_speed() {
    check_base(
        r#"frames F, G
constants C = 1 s
simprot(N, F, 1, C*U)
%                ^^^ error: an orientation angle cannot depend on speed `U`; it is a function of coordinates and time
simprot(N, G, 1, U)
%                ^ error: units don't match: an angle (radians) must be in 1 (dimensionless), but `U` is in 1/s
"#,
    );
}

// ------------------------------------------------------------------ locks

#[test]
fn lock_held_by_an_unknown_torque() {
    check_base(
        r#"specified TNA : N*m
lock STOP: U = 0 held by TAN
%                        ^^^ error: unknown torque `TAN` in `held by`; did you mean `TNA`?
lock STAY: U = 0 held by L
%                        ^ error: a lock is held by a specified input (a joint torque); `L` is a constant
"#,
    );
}

#[test]
fn lock_whose_left_side_is_not_a_speed() {
    check_base(
        r#"specified T : N*m
lock L1: Q = 0 held by T
%        ^ error: the left side of a lock must be a speed, found `Q`
lock L2: 2*U = 0 held by T
%        ^^^ error: the left side of a lock must be a single speed
lock L3: U = U held by T
%            ^ error: a lock's value cannot contain the locked speed itself
"#,
    );
}

#[test]
fn two_locks_of_one_variant_held_by_the_same_input() {
    check(
        r#"newtonian N
bodies A, B
points O
constants L = 1 m, M = 2 kg, I1 : kg*m^2 = 0.1
coordinates Q, Q2
speeds U, U2
specified T : N*m, T2 : N*m
mass A = M, B = M
inertia A, I1, I1, I1
inertia B, I1, I1, I1
simprot(N, A, 3, Q)
simprot(A, B, 3, Q2)
Q' = U
Q2' = U2
P_O_AO> = L*A1>
P_AO_BO> = L*B1>
torque(A/B, T*A3>)
torque(N/A, T2*N3>)
lock L1: U = 0 held by T
lock L2: U2 = 0 held by T
   variant BOTH = {L1, L2}
%  ^^^^^^^^^^^^^^^^^^^^^^^ error: in variant `BOTH`, locks `L1` and `L2` are both held by `T`
variant ONE = {L1}
variant TWICE = {L1, L1}
%                    ^^ error: lock `L1` is listed twice
"#,
    );
}

// --------------------------------------------------------------- includes

#[test]
fn include_of_a_missing_file() {
    let dir = TempDir::new("missing");
    check_at(
        &dir.0.join("m.gmodel"),
        &format!(
            "{BASE}{}",
            r#"   include "nowhere.gmodel"
%  ^^^^^^^^^^^^^^^^^^^^^^^^ error: cannot include `nowhere.gmodel`: no such file
"#
        ),
    );
}

#[test]
fn include_of_itself_is_a_cycle() {
    let dir = TempDir::new("selfcycle");
    let text = format!(
        "{BASE}{}",
        r#"   include "self.gmodel"
%  ^^^^^^^^^^^^^^^^^^^^^ error: include cycle:
"#
    );
    let path = dir.write("self.gmodel", &text);
    check_at(&path, &text);
}

#[test]
fn include_cycle_through_two_files() {
    let dir = TempDir::new("cycle");
    let a = dir.write("a.gmodel", &format!("{BASE}include \"b.gmodel\"\n"));
    let b = dir.write("b.gmodel", "% b includes a back\ninclude \"a.gmodel\"\n");
    let err = compile_path(&a).unwrap_err();
    let CompileError::Invalid { sources, diagnostics } = &err else { panic!("{err}") };
    let errors = diagnostics.sorted();
    assert_eq!(errors.len(), 1, "{}", err.render());
    let d = &errors[0];
    let file = sources.file(d.span.file);
    assert_eq!(file.path, b);
    assert_eq!(file.line_col(d.span.start as usize), (2, 1));
    assert_eq!(
        d.message,
        format!("include cycle: {} -> {} -> {}", a.display(), b.display(), a.display())
    );
    let r = err.render();
    assert!(r.starts_with(&format!("{}:2:1: error: include cycle: ", b.display())), "{r}");
    assert!(r.contains("2 | include \"a.gmodel\"\n  | ^^^^^^^^^^^^^^^^^^\n"), "{r}");
}

#[test]
fn errors_in_an_included_file_point_into_it() {
    let dir = TempDir::new("inner");
    let lib = dir.write("lib.gmodel", "% shared loads\nconstants F0 = 1 N\ntorque(A, F0*N3>)\n");
    // Included twice (directly and through `mid`): reported once.
    dir.write("mid.gmodel", "include \"lib.gmodel\"\n");
    let root = dir.write("m.gmodel", &format!("{BASE}include \"lib.gmodel\"\ninclude \"mid.gmodel\"\n"));
    let err = compile_path(&root).unwrap_err();
    let r = err.render();
    assert_eq!(err.error_count(), 1, "{r}");
    assert!(
        r.starts_with(&format!("{}:3:11: error: units don't match: a torque must be in N*m, but `F0*N3>` is in N\n", lib.display())),
        "{r}"
    );
}

// ----------------------------------------------------------------- syntax

#[test]
fn unclosed_parenthesis() {
    check_base(
        r#"output X = (L + 2*L
%                  ^ error: syntax error: expected an operator, found end of statement; the `(` is never closed
%          ^ note: `(` opened here
output Y = L
"#,
    );
}

#[test]
fn missing_operand() {
    check_base(
        r#"output X = 2 * (L + ) * L
%                   ^ error: syntax error: expected an expression, found `)`
output Y = L * * L
%              ^ error: syntax error: expected an expression, found `*`
"#,
    );
}

#[test]
fn bad_unit() {
    check_base(
        r#"constants K = 3 furlongs
%               ^ error: syntax error: expected a unit, an operator or end of statement, found `furlongs`
constants K2 = 2 m^1.5
%                   ^ error: syntax error: expected an operator or end of statement, found `.5`
output W = 2 N*m/rd
%                ^^ error: unknown name `rd`
"#,
    );
}

#[test]
fn stray_end() {
    check_base(
        r#"   end
%  ^^^ error: `end` without a matching `for`
"#,
    );
}

#[test]
fn for_without_end() {
    check_base(
        r#"   for i = 1:3
%  ^^^^^^^^^^^ error: `for` without a matching `end`
  points P{i}
%        ^^^^ error: point `P1` is not located
%        ^^^^ error: point `P2` is not located
%        ^^^^ error: point `P3` is not located
"#,
    );
}

#[test]
fn autolev_degrees_on_gets_a_hint() {
    check_base(
        r#"DEGREES ON
%       ^ error: syntax error: unexpected `ON`; angles are radians inside; write degrees as `30 deg`
"#,
    );
}

#[test]
fn not_a_statement() {
    check_base(
        r#"   3 = X
%  ^ error: syntax error: not a statement, found `3`
   AUTOZ ON
%        ^ error: syntax error: unexpected `ON`; Autolev's session commands have no equivalent; delete the line
"#,
    );
}

#[test]
fn unterminated_string() {
    check_base(
        r#"include "lib.gmodel
%       ^ error: syntax error: expected a quoted file name, found `"lib.gmodel`; the string is never closed
"#,
    );
}

// ------------------------------------------------------ ranges and loops

#[test]
fn range_in_a_non_declaration() {
    check_base(
        r#"  X{1:3} = 1
%  ^^^^^ error: a range like `{1:3}` or `{3}` can only be used in a declaration
"#,
    );
}

#[test]
fn bad_ranges_and_loop_variables() {
    check_base(
        r#"speeds V{0}
%       ^^^ error: empty range `{1:0}`
points R{0-7:9223372036854775807}
%       ^^^^^^^^^^^^^^^^^^^^^^^^^ error: range is too long (at most 10000 names)
   Y{j} = 2
%    ^ error: `j` is not a loop variable here
"#,
    );
}

#[test]
fn loop_bounds_that_overflow() {
    check_base(
        r#"   for i = 0-9223372036854775807:9223372036854775807
%  ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^ error: loop `i = -9223372036854775807:9223372036854775807` is too long
  X{i} = 1
end
   for j = 1:9223372036854775807+1
%  ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^ error: integer overflow
  Y{j} = 1
end
"#,
    );
}

#[test]
fn errors_in_a_loop_body_point_at_the_template() {
    check_base(
        r#"bodies S{2}
points T{2}
for i = 1:2
  mass S{i} = M
  inertia S{i}, I1, I1, I1
  simprot(A, S{i}, 3, QQ{i})
%                     ^^^^^ error: unknown name `QQ1`
%                     ^^^^^ error: unknown name `QQ2`
  P_AO_S{i}O> = L*A1>
  P_O_T{i}> = L*S{i}1>
end
"#,
    );
}

// -------------------------------------------------------- many at once

#[test]
fn independent_errors_are_all_reported() {
    check(
        r#"newtonian N
bodies A
points O
constants L = 1 m, M = 2 kg, I1 : kg*m^2 = 0.1
coordinates Q
speeds U
mass A = L
%        ^ error: units don't match: a mass must be in kg, but `L` is in m
inertia A, I1, I1, M
%                  ^ error: units don't match: a moment of inertia must be in kg*m^2, but `M` is in kg
simprot(N, A, 3, U)
%                ^ error: units don't match: an angle (radians) must be in 1 (dimensionless), but `U` is in 1/s
Q' = U*L
%    ^^^ error: units don't match: `Q'` must be in 1/s, but `U*L` is in m/s
P_O_AO> = L
%         ^ error: expected a vector, but `L` is a scalar
output X = (1 +
%              ^ error: syntax error: expected an expression, found end of statement; the `(` is never closed
%          ^ note: `(` opened here
"#,
    );
}

#[test]
fn failed_statements_do_not_cascade() {
    // Each statement that is written but wrong gets its own error only: not
    // also "A has no mass", "AO is not located", "Q has no kinematic
    // equation", "U is not used" or "F has no orientation".
    check(
        r#"newtonian N
bodies A
frames F
points P, O
constants L = 1 m, M = 2 kg, I1 : kg*m^2 = 0.1
coordinates Q
speeds U
mass A = M*Q
%        ^^^ error: a mass must be constant, but it depends on coordinate `Q`
inertia A, I1, I1, L
%                  ^ error: units don't match
simprot(N, A, 3, Q)
simprot(N, F, 7, Q)
%             ^ error: a rotation axis is 1, 2, 3
Q' = U*L
%    ^^^ error: units don't match
P_O_AO> = L*A1>
P_O_P> = M*A1>
%        ^^^^^ error: units don't match: a position must be in m
"#,
    );
}

// -------------------------------------------------------------- the rest

#[test]
fn a_definition_in_terms_of_itself() {
    check_base(
        r#"X = Y + 1
%   ^ error: `Y` is defined in terms of itself
Y = 2*X
output Z = Y
"#,
    );
}

#[test]
fn angular_velocity_relative_to_the_wrong_frame() {
    check_base(
        r#"frames F
simprot(A, F, 1, 0)
  W_F_N> = U*N1>
% ^^^^^ error: give the angular velocity of `F` relative to its parent `A` (`W_F_A>`), not relative to `N`
"#,
    );
}

#[test]
fn actuator_missing_settings() {
    check_base(
        r#"specified T : N*m
torque(N/A, T*N3>)
   actuator M1(input = T, velocity = U, peak = 1 N*m, shpe = 3)
%  ^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^^ error: actuator `M1` needs `vmax = ...`, `rise = ...`, `shape = ...`
%                                                     ^^^^ error: unknown actuator setting `shpe`; did you mean `shape`?
"#,
    );
}

#[test]
fn outputs_are_scalars() {
    check_base(
        r#"output L, O
%         ^ error: outputs are scalars; `O` is a point
output V = P_O_AO>
%          ^^^^^^^ error: expected a scalar, but `P_O_AO>` is a vector
"#,
    );
}

// ----------------------------------------------------------- file format

#[test]
fn a_byte_order_mark_is_not_a_statement() {
    // Windows editors start UTF-8 files with U+FEFF; columns on line 1 are
    // counted as the editor shows them, after it.
    compile_str(Path::new("m.gmodel"), &format!("\u{feff}{BASE}")).unwrap_or_else(|e| panic!("{e}"));
    let text = format!("\u{feff}frames F\n%      ^ error: frame `F` has no orientation\n{BASE}");
    check(&text);
    let r = compile_str(Path::new("m.gmodel"), &text).unwrap_err().render();
    assert!(r.starts_with("m.gmodel:1:8: error: frame `F` has no orientation; add `simprot(PARENT, F, axis, angle)` or `dircos(...)`\n1 | frames F\n  |        ^\n"), "{r:?}");
}

#[test]
fn crlf_line_endings() {
    let text = format!("{BASE}output X = LL\n%          ^^ error: unknown name `LL`; did you mean `L`?\n").replace('\n', "\r\n");
    check(&text);
    let r = compile_str(Path::new("m.gmodel"), &text).unwrap_err().render();
    assert!(r.contains("12 | output X = LL\n   |            ^^\n"), "{r:?}");
}
