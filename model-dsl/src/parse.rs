//! Text → spanned AST, one logical statement at a time (see `split.rs`), with
//! pest doing the per-statement grammar and syntax errors turned into located,
//! readable diagnostics.

use crate::ast::*;
use crate::diag::{Diagnostic, Diagnostics};
use crate::source::{FileId, Span};
use crate::split::{Piece, split};
use crate::limits::{MAX_NESTING, too_deep as too_deep_message};
use pest::Parser as _;
use pest::iterators::{Pair, Pairs};
use std::cell::RefCell;
use std::iter::Peekable;

mod grammar {
    #![allow(missing_docs, unreachable_pub)]
    #[derive(pest_derive::Parser)]
    #[grammar = "grammar.pest"]
    pub(crate) struct GModelParser;
}
use grammar::{GModelParser, Rule};

/// Parses one file's text into statements. Syntax errors go to `diags`; the
/// statements that parsed are returned either way.
pub fn parse_file(file: FileId, text: &str, diags: &mut Diagnostics) -> Vec<Stmt> {
    parse_file_counting(file, text, diags).0
}

/// [`parse_file`], with the number of statements (and loop headers) that
/// did not parse and are missing from the list.
pub fn parse_file_counting(file: FileId, text: &str, diags: &mut Diagnostics) -> (Vec<Stmt>, usize) {
    let pieces = split(file, text, diags);
    let mut out = Vec::new();
    let mut lost = 0;
    parse_pieces(file, text, &pieces, diags, &mut out, &mut lost);
    (out, lost)
}

fn parse_pieces(file: FileId, text: &str, pieces: &[Piece], diags: &mut Diagnostics, out: &mut Vec<Stmt>, lost: &mut usize) {
    for piece in pieces {
        match piece {
            Piece::Statement(s, e) => match parse_statement(file, text, *s, *e, diags) {
                Some(stmt) => out.push(stmt),
                None => *lost += 1,
            },
            Piece::Skipped => *lost += 1,
            Piece::Block { header, body } => {
                let mut inner = Vec::new();
                parse_pieces(file, text, body, diags, &mut inner, lost);
                let (s, e) = *header;
                let cx = Cx::new(file, s);
                if let Some(at) = too_deep_at(&text[s..e]) {
                    diags.error(Span::new(file, s + at, s + at + 1), too_deep_message());
                    *lost += 1;
                    continue;
                }
                match GModelParser::parse(Rule::for_input, &text[s..e]) {
                    Ok(mut pairs) => {
                        let h = pairs.next().expect("for_input has a header");
                        let mut it = h.into_inner();
                        let _kw = it.next();
                        let var = it.next().expect("loop variable").as_str().to_string();
                        let lo = cx.int_expr(it.next().expect("lo"));
                        let hi = cx.int_expr(it.next().expect("hi"));
                        if !cx.finish(diags) {
                            *lost += 1;
                            continue;
                        }
                        out.push(Stmt {
                            kind: StmtKind::For { var, lo, hi, body: inner },
                            span: Span::new(file, s, e),
                            redefine: false,
                        });
                    }
                    Err(err) => {
                        report_syntax(file, s, &text[s..e], err, diags);
                        *lost += 1;
                    }
                }
            }
        }
    }
}

fn parse_statement(file: FileId, text: &str, s: usize, e: usize, diags: &mut Diagnostics) -> Option<Stmt> {
    let src = &text[s..e];
    // Pest recurses once per bracket: a statement nested deeper than the
    // checker accepts is refused before pest sees it.
    if let Some(at) = too_deep_at(src) {
        diags.error(Span::new(file, s + at, s + at + 1), too_deep_message());
        return None;
    }
    match GModelParser::parse(Rule::statement_input, src) {
        Ok(pairs) => {
            let cx = Cx::new(file, s);
            let mut redefine = false;
            let mut stmt = None;
            for p in pairs {
                match p.as_rule() {
                    Rule::redefine => redefine = true,
                    Rule::EOI => {}
                    _ => stmt = Some(cx.stmt(p)),
                }
            }
            let kind = stmt.expect("a statement parsed");
            if !cx.finish(diags) {
                return None;
            }
            Some(Stmt { kind, span: Span::new(file, s, e), redefine })
        }
        Err(err) => {
            // Non-ASCII text is legal only in comments and strings: outside
            // them it is the error, whatever pest expected there.
            match non_ascii_at(src) {
                Some((at, c)) => diags.error(Span::new(file, s + at, s + at + c.len_utf8()), non_ascii_message(c)),
                None => report_syntax(file, s, src, err, diags),
            }
            None
        }
    }
}

/// The first non-ASCII character of `src` outside comments and strings.
fn non_ascii_at(src: &str) -> Option<(usize, char)> {
    let mut in_string = false;
    let mut in_comment = false;
    for (i, c) in src.char_indices() {
        match c {
            '\n' => {
                in_string = false;
                in_comment = false;
            }
            _ if in_comment => {}
            '"' => in_string = !in_string,
            '%' if !in_string => in_comment = true,
            _ if !in_string && !c.is_ascii() => return Some((i, c)),
            _ => {}
        }
    }
    None
}

/// Characters that pass for ASCII ones: name, and the ASCII one meant.
const LOOK_ALIKES: &[(char, &str, &str)] = &[
    ('\u{410}', "CYRILLIC CAPITAL LETTER A", "A"),
    ('\u{412}', "CYRILLIC CAPITAL LETTER VE", "B"),
    ('\u{415}', "CYRILLIC CAPITAL LETTER IE", "E"),
    ('\u{41a}', "CYRILLIC CAPITAL LETTER KA", "K"),
    ('\u{41c}', "CYRILLIC CAPITAL LETTER EM", "M"),
    ('\u{41d}', "CYRILLIC CAPITAL LETTER EN", "H"),
    ('\u{41e}', "CYRILLIC CAPITAL LETTER O", "O"),
    ('\u{420}', "CYRILLIC CAPITAL LETTER ER", "P"),
    ('\u{421}', "CYRILLIC CAPITAL LETTER ES", "C"),
    ('\u{422}', "CYRILLIC CAPITAL LETTER TE", "T"),
    ('\u{425}', "CYRILLIC CAPITAL LETTER HA", "X"),
    ('\u{430}', "CYRILLIC SMALL LETTER A", "a"),
    ('\u{435}', "CYRILLIC SMALL LETTER IE", "e"),
    ('\u{43e}', "CYRILLIC SMALL LETTER O", "o"),
    ('\u{440}', "CYRILLIC SMALL LETTER ER", "p"),
    ('\u{441}', "CYRILLIC SMALL LETTER ES", "c"),
    ('\u{443}', "CYRILLIC SMALL LETTER U", "y"),
    ('\u{445}', "CYRILLIC SMALL LETTER HA", "x"),
    ('\u{456}', "CYRILLIC SMALL LETTER BYELORUSSIAN-UKRAINIAN I", "i"),
    ('\u{391}', "GREEK CAPITAL LETTER ALPHA", "A"),
    ('\u{392}', "GREEK CAPITAL LETTER BETA", "B"),
    ('\u{395}', "GREEK CAPITAL LETTER EPSILON", "E"),
    ('\u{396}', "GREEK CAPITAL LETTER ZETA", "Z"),
    ('\u{397}', "GREEK CAPITAL LETTER ETA", "H"),
    ('\u{399}', "GREEK CAPITAL LETTER IOTA", "I"),
    ('\u{39a}', "GREEK CAPITAL LETTER KAPPA", "K"),
    ('\u{39c}', "GREEK CAPITAL LETTER MU", "M"),
    ('\u{39d}', "GREEK CAPITAL LETTER NU", "N"),
    ('\u{39f}', "GREEK CAPITAL LETTER OMICRON", "O"),
    ('\u{3a1}', "GREEK CAPITAL LETTER RHO", "P"),
    ('\u{3a4}', "GREEK CAPITAL LETTER TAU", "T"),
    ('\u{3a5}', "GREEK CAPITAL LETTER UPSILON", "Y"),
    ('\u{3a7}', "GREEK CAPITAL LETTER CHI", "X"),
    ('\u{3bf}', "GREEK SMALL LETTER OMICRON", "o"),
    ('\u{2212}', "MINUS SIGN", "-"),
    ('\u{2013}', "EN DASH", "-"),
    ('\u{d7}', "MULTIPLICATION SIGN", "*"),
    ('\u{2019}', "RIGHT SINGLE QUOTATION MARK", "'"),
    ('\u{2032}', "PRIME", "'"),
    ('\u{a0}', "NO-BREAK SPACE", " "),
    ('\u{200b}', "ZERO WIDTH SPACE", ""),
    ('\u{feff}', "ZERO WIDTH NO-BREAK SPACE (a byte order mark inside the text)", ""),
];

fn non_ascii_message(c: char) -> String {
    let code = format!("U+{:04X}", c as u32);
    let shown = crate::diag::escape(&c.to_string());
    match LOOK_ALIKES.iter().find(|(l, _, _)| *l == c) {
        Some((_, name, "")) => format!("non-ASCII character {code} {name}, invisible here; delete it"),
        Some((_, name, ascii)) => {
            format!("non-ASCII character `{shown}` ({code} {name}), which looks like `{ascii}`; names, keywords and operators are ASCII")
        }
        None => format!("non-ASCII character `{shown}` ({code}); names, keywords and operators are ASCII (others may appear in comments and strings)"),
    }
}

/// Turns a pest error into a diagnostic with an absolute location and wording a
/// model author can act on.
fn report_syntax(file: FileId, base: usize, src: &str, err: pest::error::Error<Rule>, diags: &mut Diagnostics) {
    let pos = match err.location {
        pest::error::InputLocation::Pos(p) => p,
        pest::error::InputLocation::Span((a, _)) => a,
    };
    let mut pos = pos.min(src.len());
    while src[pos..].starts_with([' ', '\t', '\r', '\n']) {
        pos += 1;
    }
    let rest = &src[pos..];
    let found: String = if rest.is_empty() {
        "end of statement".to_string()
    } else {
        let tok: String = rest.chars().take_while(|c| !c.is_whitespace()).take(12).collect();
        format!("`{tok}`")
    };
    let end = (pos + rest.chars().next().map_or(0, char::len_utf8)).max(pos);
    let mut message = match &err.variant {
        pest::error::ErrorVariant::ParsingError { positives, .. } => {
            let mut wanted: Vec<&str> = positives.iter().filter_map(|r| describe(*r)).collect();
            wanted.sort_unstable();
            wanted.dedup();
            // Names, strings and sets are expressions to the grammar, but
            // "expected a quoted file name" after `X = 1 +` only confuses.
            if wanted.contains(&"an expression") {
                wanted.retain(|w| !matches!(*w, "a name" | "a vector name" | "a quoted file name" | "`{...}`"));
            }
            if pos == 0 {
                format!("syntax error: not a statement, found {found}")
            } else if wanted.is_empty() {
                format!("syntax error: unexpected {found}")
            } else {
                format!("syntax error: expected {}, found {found}", join_or(&wanted))
            }
        }
        pest::error::ErrorVariant::CustomError { message } => format!("syntax error: {message}"),
    };
    {
        if let Some(hint) = autolev_hint(src) {
            message.push_str("; ");
            message.push_str(hint);
        }
    }
    if rest.starts_with('"') && !rest[1..].contains('"') {
        message.push_str("; the string is never closed (a string ends on its line)");
    }
    // Running out of statement inside a bracket: say which bracket, and where
    // it was opened (the pest message alone only lists what could follow).
    let unclosed = if rest.is_empty() { unclosed_bracket(src) } else { None };
    let mut d = Diagnostic::error(Span::new(file, base + pos, base + end), message);
    if let Some(at) = unclosed {
        let b = &src[at..at + 1];
        d.message.push_str(&format!("; the `{b}` is never closed"));
        d = d.with_note(Span::new(file, base + at, base + at + 1), format!("`{b}` opened here"));
    }
    diags.push(d);
}

/// The bytes of `src` outside strings and comments, with their offsets:
/// what the bracket scanners below look at.
fn code_bytes(src: &str) -> impl Iterator<Item = (usize, u8)> + '_ {
    let bytes = src.as_bytes();
    let mut i = 0;
    std::iter::from_fn(move || {
        while i < bytes.len() {
            let at = i;
            i += 1;
            match bytes[at] {
                // A string or a comment runs to its end (a newline at the latest).
                b'"' => {
                    while i < bytes.len() && bytes[i] != b'"' && bytes[i] != b'\n' {
                        i += 1;
                    }
                    i += 1;
                }
                b'%' => {
                    while i < bytes.len() && bytes[i] != b'\n' {
                        i += 1;
                    }
                    i += 1;
                }
                c => return Some((at, c)),
            }
        }
        None
    })
}

/// Byte offset in `src` of the first bracket that opens more than
/// [`MAX_NESTING`] levels (outside strings and comments), if any.
fn too_deep_at(src: &str) -> Option<usize> {
    let mut depth = 0usize;
    for (i, c) in code_bytes(src) {
        match c {
            b'(' | b'[' | b'{' => {
                depth += 1;
                if depth > MAX_NESTING {
                    return Some(i);
                }
            }
            b')' | b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    None
}

/// Byte offset of the innermost bracket of `src` left open at its end (outside
/// strings and comments), if any.
fn unclosed_bracket(src: &str) -> Option<usize> {
    let mut stack: Vec<(usize, u8)> = Vec::new();
    for (i, c) in code_bytes(src) {
        match c {
            b'(' | b'[' | b'{' => stack.push((i, c)),
            b')' | b']' | b'}' => {
                let open = match c {
                    b')' => b'(',
                    b']' => b'[',
                    _ => b'{',
                };
                if stack.last().is_some_and(|(_, o)| *o == open) {
                    stack.pop();
                }
            }
            _ => {}
        }
    }
    stack.last().map(|(at, _)| *at)
}

/// Operators of one `int_expr` (`a + b - c`: its operators are pairs of
/// their own) or `int_term` (`a * b`: only the operands are pairs).
fn int_operators(p: &Pair<'_, Rule>) -> usize {
    let n = p.clone().into_inner().count();
    if p.as_rule() == Rule::int_expr { n.saturating_sub(1) / 2 } else { n.saturating_sub(1) }
}

fn join_or(items: &[&str]) -> String {
    match items {
        [] => String::new(),
        [a] => (*a).to_string(),
        [init @ .., last] => format!("{} or {}", init.join(", "), last),
    }
}

fn describe(rule: Rule) -> Option<&'static str> {
    Some(match rule {
        Rule::expr | Rule::primary | Rule::quantity | Rule::call | Rule::paren | Rule::number => "an expression",
        Rule::name | Rule::name_lit | Rule::plain_ident => "a name",
        Rule::vec_name => "a vector name",
        Rule::string => "a quoted file name",
        Rule::decl_item => "a name to declare",
        Rule::assign_item | Rule::kwarg => "`name = value`",
        Rule::unit | Rule::unit_atom | Rule::unit_factor => "a unit",
        Rule::int_expr | Rule::int_lit => "an integer",
        Rule::set_lit => "`{...}`",
        Rule::kw_held => "`held by`",
        Rule::kw_by => "`by`",
        Rule::kw_variant => "`variant`",
        Rule::EOI => "end of statement",
        Rule::add | Rule::sub | Rule::mul | Rule::div | Rule::pow => "an operator",
        Rule::output_item => "an output name",
        Rule::param_name => "a parameter-set name",
        _ => return None,
    })
}

/// Hints for Autolev statements that have a different form here.
fn autolev_hint(src: &str) -> Option<&'static str> {
    let word: String = src.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
    // `output` and `constrain` are also keywords here: a syntax error in
    // `output X = (1 +` must not be answered with "write `output NAME = expr`".
    if matches!(word.as_str(), "output" | "constrain") {
        return None;
    }
    Some(match word.to_ascii_uppercase().as_str() {
        "DEGREES" => "angles are radians inside; write degrees as `30 deg`",
        "AUTOZ" | "SAVE" | "CODE" | "ANIMATE" | "PAUSE" => "Autolev's session commands have no equivalent; delete the line",
        "UNITS" => "give units with values instead: `L1 = 0.2 m`",
        "INPUT" => "give values in the declarations: `constants L1 = 0.2 m`, `coordinates Q = 10 deg`",
        "VARIABLES" => "declare `coordinates`, `speeds`, or define a named scalar with `NAME = expr`",
        "KANE" => "declare the unknown constraint forces with `reactions`; equations are formed automatically",
        "ZERO" => "equations of motion are formed automatically",
        "CONSTRAIN" => "auxiliary speeds are declared with `auxiliary`; motion constraints with `constrain NAME: expr = 0`",
        "OUTPUT" => "write `output NAME = expr`",
        _ => return None,
    })
}

/// One operand of a `^` chain: the signs before it, and the operand.
type Segment<'i> = (Vec<Pair<'i, Rule>>, Option<Pair<'i, Rule>>);

/// Conversion context: the file and the byte offset of the statement.
struct Cx {
    file: FileId,
    base: usize,
    /// Problems found while converting (nesting, overlong integer expressions):
    /// the statement is dropped when there are any.
    errors: RefCell<Vec<Diagnostic>>,
}

impl Cx {
    fn new(file: FileId, base: usize) -> Cx {
        Cx { file, base, errors: RefCell::new(Vec::new()) }
    }

    /// Moves the conversion errors into `diags`; whether there were none.
    fn finish(self, diags: &mut Diagnostics) -> bool {
        let errors = self.errors.into_inner();
        let ok = errors.is_empty();
        errors.into_iter().for_each(|d| diags.push(d));
        ok
    }
}

impl Cx {
    fn span(&self, p: &Pair<'_, Rule>) -> Span {
        let s = p.as_span();
        Span::new(self.file, self.base + s.start(), self.base + s.end())
    }

    fn stmt(&self, p: Pair<'_, Rule>) -> StmtKind {
        let rule = p.as_rule();
        let mut it = p.into_inner();
        match rule {
            Rule::include_stmt => {
                let _kw = it.next();
                let s = it.next().expect("string").as_str();
                StmtKind::Include(s[1..s.len() - 1].to_string())
            }
            Rule::decl_stmt => {
                let kw = it.next().expect("keyword");
                let kind = match kw.as_str() {
                    "newtonian" => DeclKind::Newtonian,
                    "frames" => DeclKind::Frames,
                    "bodies" => DeclKind::Bodies,
                    "points" => DeclKind::Points,
                    "particles" => DeclKind::Particles,
                    "constants" => DeclKind::Constants,
                    "coordinates" => DeclKind::Coordinates,
                    "speeds" => DeclKind::Speeds,
                    "auxiliary" => DeclKind::Auxiliary,
                    "specified" => DeclKind::Specified,
                    _ => DeclKind::Reactions,
                };
                let items = it
                    .map(|item| {
                        let mut parts = item.into_inner();
                        let name = self.name(parts.next().expect("name"));
                        let mut unit = None;
                        let mut value = None;
                        for part in parts {
                            match part.as_rule() {
                                Rule::unit => unit = Some(self.unit(part)),
                                _ => value = Some(self.expr0(part)),
                            }
                        }
                        DeclItem { name, unit, value }
                    })
                    .collect();
                StmtKind::Declare { kind, items }
            }
            Rule::mass_stmt => {
                let _kw = it.next();
                StmtKind::Mass(it.map(|a| self.assign(a)).collect())
            }
            Rule::inertia_stmt => {
                let _kw = it.next();
                let body = self.name(it.next().expect("body"));
                StmtKind::Inertia { body, values: it.map(|e| self.expr0(e)).collect() }
            }
            Rule::lock_stmt => {
                let _kw = it.next();
                let name = self.name(it.next().expect("name"));
                let speed = self.expr0(it.next().expect("speed"));
                let value = self.expr0(it.next().expect("value"));
                let _held = it.next();
                let _by = it.next();
                let held_by = self.name(it.next().expect("input"));
                StmtKind::Lock { name, speed, value, held_by }
            }
            Rule::variant_stmt => {
                let _kw = it.next();
                let name = self.name(it.next().expect("name"));
                let set = it.next().expect("set");
                StmtKind::Variant { name, locks: set.into_inner().map(|n| self.name(n)).collect() }
            }
            Rule::initial_stmt => {
                let _kw = it.next();
                let _kw2 = it.next();
                StmtKind::InitialVariant(self.name(it.next().expect("name")))
            }
            Rule::output_stmt => {
                let _kw = it.next();
                StmtKind::Output(
                    it.map(|item| {
                        let mut parts = item.into_inner();
                        let name = self.name(parts.next().expect("name"));
                        (name, parts.next().map(|e| self.expr0(e)))
                    })
                    .collect(),
                )
            }
            Rule::param_stmt => {
                let _kw = it.next();
                let n = it.next().expect("set name");
                let name_span = self.span(&n);
                StmtKind::Parameters {
                    name: n.as_str().to_string(),
                    name_span,
                    items: it.map(|a| self.assign(a)).collect(),
                }
            }
            Rule::constrain_stmt => {
                let _kw = it.next();
                let name = self.name(it.next().expect("name"));
                let lhs = self.expr0(it.next().expect("lhs"));
                let rhs = self.expr0(it.next().expect("rhs"));
                let frame = it.nth(1).map(|f| self.name(f));
                StmtKind::Constrain { name, lhs, rhs, frame }
            }
            Rule::limit_stmt => {
                let _kw = it.next();
                let name = self.name(it.next().expect("name"));
                StmtKind::Limit { name, args: it.map(|a| self.assign(a)).collect() }
            }
            Rule::actuator_stmt => {
                let _kw = it.next();
                let name = self.name(it.next().expect("name"));
                StmtKind::Actuator { name, args: it.map(|a| self.assign(a)).collect() }
            }
            Rule::command_stmt => {
                let name = self.name(it.next().expect("command"));
                StmtKind::Command { name, args: it.map(|a| self.arg(a, 0)).collect() }
            }
            Rule::kindiff_stmt => {
                let d = it.next().expect("derivative");
                let (coord, order) = self.deriv(d);
                StmtKind::Kindiff { coord, order, value: self.expr0(it.next().expect("value")) }
            }
            Rule::vector_assign | Rule::dyadic_assign => {
                let lhs = it.next().expect("lhs");
                let name = self.name(lhs.into_inner().next().expect("name"));
                let value = self.expr0(it.next().expect("value"));
                let a = Assign { name, value };
                if rule == Rule::vector_assign { StmtKind::AssignVector(a) } else { StmtKind::AssignDyadic(a) }
            }
            Rule::scalar_assign => StmtKind::AssignScalar(self.assign_parts(it)),
            r => unreachable!("statement rule {r:?}"),
        }
    }

    fn assign(&self, p: Pair<'_, Rule>) -> Assign {
        self.assign_parts(p.into_inner())
    }

    fn assign_parts(&self, mut it: pest::iterators::Pairs<'_, Rule>) -> Assign {
        let name = self.name(it.next().expect("name"));
        let value = self.expr0(it.next().expect("value"));
        Assign { name, value }
    }

    fn arg(&self, p: Pair<'_, Rule>, depth: usize) -> Arg {
        match p.as_rule() {
            Rule::kwarg => {
                let mut it = p.into_inner();
                let name = self.name(it.next().expect("name"));
                Arg { keyword: Some(name), value: self.expr(it.next().expect("value"), depth) }
            }
            _ => Arg { keyword: None, value: self.expr(p, depth) },
        }
    }

    fn name(&self, p: Pair<'_, Rule>) -> Name {
        let span = self.span(&p);
        let mut parts: Vec<NamePart> = Vec::new();
        for part in p.into_inner() {
            match part.as_rule() {
                Rule::name_lit | Rule::name_cont => {
                    if let Some(NamePart::Lit(s)) = parts.last_mut() {
                        s.push_str(part.as_str());
                    } else {
                        parts.push(NamePart::Lit(part.as_str().to_string()));
                    }
                }
                Rule::name_brace => {
                    let bspan = self.span(&part);
                    let mut it = part.into_inner();
                    let lo = self.int_expr(it.next().expect("int"));
                    let hi = it.next().map(|h| self.int_expr(h));
                    parts.push(NamePart::Brace { lo, hi, span: bspan });
                }
                r => unreachable!("name part {r:?}"),
            }
        }
        Name { parts, span }
    }

    fn deriv(&self, p: Pair<'_, Rule>) -> (Name, u8) {
        let mut it = p.into_inner();
        let name = self.name(it.next().expect("name"));
        let primes = it.next().expect("primes").as_str().len();
        (name, primes.min(255) as u8)
    }

    fn int_expr(&self, p: Pair<'_, Rule>) -> IntExpr {
        match p.as_rule() {
            Rule::int_expr | Rule::int_term if int_operators(&p) > MAX_NESTING => {
                // Folded into a left-deep tree below: a flat but overlong
                // expression would be as deep as it is long.
                let span = self.span(&p);
                self.errors.borrow_mut().push(Diagnostic::error(
                    span,
                    format!("integer expression is too long (more than {MAX_NESTING} operators)"),
                ));
                IntExpr::Lit(0)
            }
            Rule::int_expr => {
                let mut it = p.into_inner();
                let mut acc = self.int_expr(it.next().expect("term"));
                while let Some(op) = it.next() {
                    let rhs = self.int_expr(it.next().expect("term"));
                    acc = if op.as_str() == "+" {
                        IntExpr::Add(Box::new(acc), Box::new(rhs))
                    } else {
                        IntExpr::Sub(Box::new(acc), Box::new(rhs))
                    };
                }
                acc
            }
            Rule::int_term => {
                let mut it = p.into_inner();
                let mut acc = self.int_expr(it.next().expect("atom"));
                for rhs in it {
                    acc = IntExpr::Mul(Box::new(acc), Box::new(self.int_expr(rhs)));
                }
                acc
            }
            Rule::int_lit => IntExpr::Lit(p.as_str().parse().unwrap_or(i64::MAX)),
            Rule::plain_ident => IntExpr::Var(p.as_str().to_string(), self.span(&p)),
            r => unreachable!("int rule {r:?}"),
        }
    }

    fn unit(&self, p: Pair<'_, Rule>) -> UnitExpr {
        let span = self.span(&p);
        let mut factors = Vec::new();
        let mut sign = 1;
        for part in p.into_inner() {
            match part.as_rule() {
                Rule::unit_sep => sign = if part.as_str() == "/" { -1 } else { 1 },
                Rule::unit_factor => {
                    let mut it = part.into_inner();
                    let atom = it.next().expect("atom").as_str().to_string();
                    let pow: i32 = it.next().map_or(1, |e| e.as_str().parse().unwrap_or(i32::MAX));
                    // Saturating: `s^-2147483648` must not overflow; the unit
                    // check then reports the exponent as too large.
                    factors.push((atom, pow.saturating_mul(sign)));
                }
                r => unreachable!("unit part {r:?}"),
            }
        }
        UnitExpr { factors, span }
    }

    /// An expression, nested `depth` levels deep in its statement. Pest hands
    /// over the operands and operators of one expression as a flat list;
    /// sums and products are kept flat ([`ExprKind::Chain`]) and the rest is
    /// folded without recursion, so only brackets, signs and `^` nest, and
    /// those count against [`MAX_NESTING`].
    fn expr(&self, p: Pair<'_, Rule>, depth: usize) -> Expr {
        let span = self.span(&p);
        let mut pairs = p.into_inner().peekable();
        let first = self.product(&mut pairs, depth);
        let mut rest = Vec::new();
        while let Some(op) = pairs.next() {
            let op = if op.as_rule() == Rule::sub { BinOp::Sub } else { BinOp::Add };
            rest.push((op, self.product(&mut pairs, depth)));
        }
        let mut e = self.join(first, rest);
        if matches!(e.kind, ExprKind::Binary(..) | ExprKind::Neg(..) | ExprKind::Chain(..)) {
            e.span = span;
        }
        e
    }

    /// `a * b / c ...`: operands joined by `*` and `/`.
    fn product<'i>(&self, pairs: &mut Peekable<Pairs<'i, Rule>>, depth: usize) -> Expr {
        let first = self.factor(pairs, depth);
        let mut rest = Vec::new();
        while let Some(op) = pairs.peek().map(Pair::as_rule) {
            let op = match op {
                Rule::mul => BinOp::Mul,
                Rule::div => BinOp::Div,
                _ => break,
            };
            pairs.next();
            rest.push((op, self.factor(pairs, depth)));
        }
        self.join(first, rest)
    }

    /// One operand or a binary node for two, a chain for more.
    fn join(&self, first: Expr, mut rest: Vec<(BinOp, Expr)>) -> Expr {
        match rest.len() {
            0 => first,
            1 => {
                let (op, rhs) = rest.pop().expect("one operand");
                let span = Span { file: self.file, start: first.span.start, end: rhs.span.end };
                Expr { kind: ExprKind::Binary(op, Box::new(first), Box::new(rhs)), span }
            }
            _ => {
                let end = rest.last().map_or(first.span.end, |(_, e)| e.span.end);
                let span = Span { file: self.file, start: first.span.start, end };
                Expr { kind: ExprKind::Chain(Box::new(first), rest), span }
            }
        }
    }

    /// Signs and a `^` chain: `-a ^ -b ^ c` is `-(a ^ (-(b ^ c)))` (`^` binds
    /// tighter than a sign, and to the right), as in Autolev.
    fn factor<'i>(&self, pairs: &mut Peekable<Pairs<'i, Rule>>, depth: usize) -> Expr {
        // Each `^` operand with the signs before it.
        let mut segments: Vec<Segment<'i>> = Vec::new();
        let mut levels = depth;
        let mut too_deep: Option<Span> = None;
        loop {
            let mut prefixes = Vec::new();
            while pairs.peek().is_some_and(|p| matches!(p.as_rule(), Rule::neg | Rule::pos)) {
                let op = pairs.next().expect("peeked");
                levels += 1;
                if levels > MAX_NESTING && too_deep.is_none() {
                    too_deep = Some(self.span(&op));
                }
                prefixes.push(op);
            }
            segments.push((prefixes, pairs.next()));
            if pairs.peek().is_some_and(|p| p.as_rule() == Rule::pow) {
                let op = pairs.next().expect("peeked");
                levels += 1;
                if levels > MAX_NESTING && too_deep.is_none() {
                    too_deep = Some(self.span(&op));
                }
                continue;
            }
            break;
        }
        if let Some(at) = too_deep {
            self.errors.borrow_mut().push(Diagnostic::error(at, too_deep_message()));
            return Expr { kind: ExprKind::Number(0.0), span: at };
        }
        let mut acc: Option<Expr> = None;
        for (prefixes, prim) in segments.into_iter().rev() {
            let atom = match prim {
                Some(p) => self.primary(p, levels),
                // The grammar puts an operand after every operator.
                None => Expr { kind: ExprKind::Number(0.0), span: Span::new(self.file, self.base, self.base) },
            };
            let mut e = match acc.take() {
                None => atom,
                Some(rhs) => {
                    let span = Span { file: self.file, start: atom.span.start, end: rhs.span.end };
                    Expr { kind: ExprKind::Binary(BinOp::Pow, Box::new(atom), Box::new(rhs)), span }
                }
            };
            for op in prefixes.into_iter().rev() {
                let span = self.span(&op).to(e.span);
                e = match op.as_rule() {
                    Rule::neg => Expr { kind: ExprKind::Neg(Box::new(e)), span },
                    _ => Expr { kind: e.kind, span },
                };
            }
            acc = Some(e);
        }
        acc.expect("at least one operand")
    }

    /// An expression at the top of a statement.
    fn expr0(&self, p: Pair<'_, Rule>) -> Expr {
        self.expr(p, 0)
    }

    fn primary(&self, p: Pair<'_, Rule>, depth: usize) -> Expr {
        let depth = depth + 1;
        let span = self.span(&p);
        let kind = match p.as_rule() {
            Rule::zero_vec => ExprKind::ZeroVector,
            Rule::quantity => {
                let mut it = p.into_inner();
                let num = it.next().expect("number");
                let value: f64 = num.as_str().parse().unwrap_or(f64::NAN);
                match it.next() {
                    Some(u) => ExprKind::Quantity(value, self.unit(u)),
                    None => ExprKind::Number(value),
                }
            }
            Rule::call => {
                let mut it = p.into_inner();
                let name = self.name(it.next().expect("name"));
                ExprKind::Call(name, it.map(|a| self.arg(a, depth)).collect())
            }
            Rule::dyad_name => ExprKind::Dyadic(self.name(p.into_inner().next().expect("name"))),
            Rule::vec_name => ExprKind::Vector(self.name(p.into_inner().next().expect("name"))),
            Rule::deriv_name => {
                let (n, o) = self.deriv(p);
                ExprKind::Derivative(n, o)
            }
            Rule::name => ExprKind::Name(self.name(p)),
            Rule::paren => return self.expr(p.into_inner().next().expect("inner"), depth),
            Rule::matrix => ExprKind::Matrix(
                p.into_inner().map(|row| row.into_inner().map(|e| self.expr(e, depth)).collect()).collect(),
            ),
            Rule::set_lit => ExprKind::Set(p.into_inner().map(|n| self.name(n)).collect()),
            Rule::string => {
                let s = p.as_str();
                ExprKind::Str(s[1..s.len() - 1].to_string())
            }
            Rule::expr => return self.expr(p, depth),
            r => unreachable!("primary {r:?}"),
        };
        Expr { kind, span }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> (Vec<Stmt>, Diagnostics) {
        let mut d = Diagnostics::new();
        let s = parse_file(FileId(0), text, &mut d);
        (s, d)
    }

    #[test]
    fn statements_of_every_form_parse() {
        let text = r#"
include "base.gmodel"
newtonian N
frames TILT, INTAB
bodies A, B
constants L1 = 0.2 m, K1 = 536 N*m/rad, QT : rad = 20 deg, W = 30 rad/s*S
speeds U{10}
mass A = MA, B = 3.431 kg
inertia A, IA1, IA2, IA3
simprot(N, A, 3, QA3)
simprot(HEAD, FACE, FACE1>, QFACE1)
QA3' = U1
W_A_N> = U1*N3>
P_O_P1> = L2*A1> - 0>
TCD3 = -K1*QD3 - U5*D
I>> = inertia(O, A, B)
force(P2/P2B, J1*C1> + J2*C2>)
lock SHOULDER: U2 = U1 held by TAB3
variant EQNS5 = {SHOULDER, WRIST}
variant EQNS1 = {}
initial variant EQNS5
output HEADSPEED = dot(V_P7_N>, N1>), KE
parameters club.flexible: K1 = 501 N*m/rad, K2 = 135 N*m/rad
constrain LOOP: P_A_B> = 0>
actuator TORSO(input = TNA, peak = 200 N*m, rise = 15.5 1/s)
redefine simprot(P, A, 3, QA3)
for i = 2:4
  simprot(S{i-1}, S{i}, 3, Q{i})
end
"#;
        let (stmts, d) = parse(text);
        assert!(d.is_empty(), "{d:?}");
        assert_eq!(stmts.len(), 26);
        assert!(stmts[24].redefine);
        match &stmts[4].kind {
            StmtKind::Declare { kind: DeclKind::Constants, items } => {
                assert_eq!(items.len(), 4);
                let ExprKind::Quantity(v, u) = &items[1].value.as_ref().unwrap().kind else { panic!() };
                assert_eq!(*v, 536.0);
                assert_eq!(u.factors, vec![("N".into(), 1), ("m".into(), 1), ("rad".into(), -1)]);
                // `30 rad/s*S`: the unit stops before `*S`.
                let ExprKind::Binary(BinOp::Mul, l, _) = &items[3].value.as_ref().unwrap().kind else { panic!() };
                assert!(matches!(l.kind, ExprKind::Quantity(30.0, _)));
            }
            k => panic!("{k:?}"),
        }
    }

    #[test]
    fn precedence_and_associativity() {
        let (s, _) = parse("X = -a^2*b + c/d/e");
        let StmtKind::AssignScalar(a) = &s[0].kind else { panic!() };
        // ((-(a^2))*b) + (c/d/e), the last a flat chain
        let ExprKind::Binary(BinOp::Add, l, r) = &a.value.kind else { panic!("{:?}", a.value) };
        assert!(matches!(&l.kind, ExprKind::Binary(BinOp::Mul, n, _) if matches!(&n.kind, ExprKind::Neg(p) if matches!(p.kind, ExprKind::Binary(BinOp::Pow, ..)))));
        assert!(matches!(&r.kind, ExprKind::Chain(c, rest) if matches!(c.kind, ExprKind::Name(_)) && rest.len() == 2 && rest.iter().all(|(op, _)| *op == BinOp::Div)));
        // Signs and powers: `a^-b^c` is `a^(-(b^c))`; `2*-3*4` is a chain of
        // three with the sign on its operand.
        let (s, _) = parse("X = a^-b^c\nY = 2*-3*4");
        let StmtKind::AssignScalar(a) = &s[0].kind else { panic!() };
        let ExprKind::Binary(BinOp::Pow, _, r) = &a.value.kind else { panic!("{:?}", a.value) };
        assert!(matches!(&r.kind, ExprKind::Neg(p) if matches!(p.kind, ExprKind::Binary(BinOp::Pow, ..))), "{r:?}");
        let StmtKind::AssignScalar(a) = &s[1].kind else { panic!() };
        assert!(matches!(&a.value.kind, ExprKind::Chain(_, rest) if matches!(rest[0].1.kind, ExprKind::Neg(_))), "{:?}", a.value);
    }

    #[test]
    fn one_error_per_bad_statement_and_the_rest_still_parse() {
        let (s, d) = parse("frames A,\nX = (1 + \nY = 2\nsimprot(N, A, 3 QA3)\nZ = 3\n");
        assert_eq!(d.len(), 2, "{d:?}");
        assert_eq!(s.len(), 1);
    }

    #[test]
    fn autolev_lines_get_hints() {
        let (_, d) = parse("DEGREES ON\n");
        let m = &d.sorted()[0].message;
        assert!(m.contains("write degrees as `30 deg`"), "{m}");
    }
}
