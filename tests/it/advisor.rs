//! Reading NREL ADVISOR data files (`FC_*.m` engine maps, `MC_*.m` motor maps): a small evaluator
//! of MATLAB numeric assignments, and the engine and motor maps they hold, in SI.
//!
//! ADVISOR files are MATLAB scripts: they state the measured data as literal matrices (possibly
//! scaled, `[1000 1250 ...]*2*pi/60`) and then derive other tables with function calls
//! (`meshgrid`, `fliplr`, `interp1`). This module evaluates, in file order, every assignment
//! `name = expr` whose right side is numeric: number literals (`.905`, `1e-3`), `pi`, `eps`,
//! `Inf`, `NaN`, variables already evaluated, matrix literals `[a b; c d]` (rows split by `;` or
//! newlines, elements by spaces or commas, `...` continuing a line), parentheses, unary `-`/`+`,
//! `+ - * / ^` with a scalar on one side and `.* ./ .^` element by element. Anything else (function
//! calls, indexing, `if`/`for`, multiple outputs) is not evaluated: the assignment is recorded
//! with the reason, and the variable is then unknown to later expressions.
//!
//! Guarantee: [`AdvisorFile::data`] returns the FIRST assignment of a variable, the data as the
//! file states it before deriving from it (e.g. MC_PM58's positive-torque map before it is mirrored
//! with `fliplr`); it never panics on any input, and errors name the file, the variable and line.

use std::collections::HashMap;
use std::path::Path;

/// Everything that can go wrong reading an ADVISOR file.
#[derive(Debug, thiserror::Error)]
pub enum AdvisorError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        source: std::io::Error,
    },
    #[error("{file}: variable `{name}` is not assigned in the file")]
    Missing { file: String, name: String },
    #[error("{file}: line {line}: variable `{name}` could not be evaluated: {reason}")]
    NotEvaluated {
        file: String,
        name: String,
        line: usize,
        reason: String,
    },
    #[error("{file}: {message}")]
    Shape { file: String, message: String },
}

/// A real matrix, row-major; a scalar is 1 × 1, a row vector 1 × n.
#[derive(Debug, Clone, PartialEq)]
pub struct Matrix {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f64>,
}

impl Matrix {
    fn scalar(v: f64) -> Matrix {
        Matrix {
            rows: 1,
            cols: 1,
            data: vec![v],
        }
    }
    fn is_scalar(&self) -> bool {
        self.rows == 1 && self.cols == 1
    }
    /// Element (row, col).
    pub fn at(&self, row: usize, col: usize) -> f64 {
        self.data[row * self.cols + col]
    }
    /// True for a 1 × n or n × 1 matrix (or a scalar).
    pub fn is_vector(&self) -> bool {
        self.rows == 1 || self.cols == 1
    }
}

/// One assignment `name = expr` found in the file.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    pub name: String,
    /// 1-based line where the statement starts.
    pub line: usize,
    /// The value, or why it was not evaluated.
    pub value: Result<Matrix, String>,
}

/// An ADVISOR data file, evaluated as far as its assignments are numeric.
#[derive(Debug, Clone)]
pub struct AdvisorFile {
    pub file: String,
    pub assignments: Vec<Assignment>,
}

/// An engine fuel map in SI, rows by speed and columns by torque (`fuel_gps[i * n_torques + j]`).
#[derive(Debug, Clone, PartialEq)]
pub struct EngineMap {
    pub speeds_radps: Vec<f64>,
    pub torques_nm: Vec<f64>,
    pub fuel_gps: Vec<f64>,
    /// Maximum torque at each speed of `speeds_radps`.
    pub max_torque_nm: Vec<f64>,
    pub fuel_lhv_jpg: f64,
}

impl EngineMap {
    /// Brake efficiency ωT/(ṁ·LHV) at node (speed i, torque j); 0 where no fuel flows.
    pub fn efficiency(&self, i: usize, j: usize) -> f64 {
        let fuel = self.fuel_gps[i * self.torques_nm.len() + j];
        if fuel <= 0.0 {
            return 0.0;
        }
        self.speeds_radps[i] * self.torques_nm[j] / (fuel * self.fuel_lhv_jpg)
    }
}

/// A motor/inverter efficiency map in SI, rows by speed and columns by torque.
#[derive(Debug, Clone, PartialEq)]
pub struct MotorMap {
    pub speeds_radps: Vec<f64>,
    pub torques_nm: Vec<f64>,
    /// Efficiency as a fraction, `efficiency[i * n_torques + j]`.
    pub efficiency: Vec<f64>,
    /// Maximum (motoring) torque at each speed of `speeds_radps`.
    pub max_torque_nm: Vec<f64>,
}

impl AdvisorFile {
    pub fn from_file(path: &Path) -> Result<AdvisorFile, AdvisorError> {
        let file = path.display().to_string();
        let text = shared::files::read_regular_file(path).map_err(|source| AdvisorError::Io {
            file: file.clone(),
            source,
        })?;
        Ok(AdvisorFile::parse(&text, &file))
    }

    /// Evaluates `text`; never fails (what cannot be evaluated is recorded per assignment).
    pub fn parse(text: &str, file: &str) -> AdvisorFile {
        let mut vars: HashMap<String, Matrix> = HashMap::new();
        let mut assignments = Vec::new();
        for (line, statement) in statements(text) {
            let Some((name, expr)) = split_assignment(&statement) else {
                continue;
            };
            let value = evaluate(expr, &vars);
            match &value {
                Ok(m) => {
                    vars.insert(name.to_owned(), m.clone());
                }
                Err(_) => {
                    vars.remove(name);
                }
            }
            assignments.push(Assignment {
                name: name.to_owned(),
                line,
                value,
            });
        }
        AdvisorFile {
            file: file.to_owned(),
            assignments,
        }
    }

    /// The first assignment of `name`: the data as the file states it.
    pub fn data(&self, name: &str) -> Result<&Matrix, AdvisorError> {
        let a = self
            .assignments
            .iter()
            .find(|a| a.name == name)
            .ok_or_else(|| AdvisorError::Missing {
                file: self.file.clone(),
                name: name.to_owned(),
            })?;
        a.value
            .as_ref()
            .map_err(|reason| AdvisorError::NotEvaluated {
                file: self.file.clone(),
                name: name.to_owned(),
                line: a.line,
                reason: reason.clone(),
            })
    }

    /// A vector variable as a `Vec`.
    pub fn vector(&self, name: &str) -> Result<Vec<f64>, AdvisorError> {
        let m = self.data(name)?;
        if !m.is_vector() {
            return Err(self.shape(format!(
                "`{name}` must be a vector, is {} × {}",
                m.rows, m.cols
            )));
        }
        Ok(m.data.clone())
    }

    /// A scalar variable.
    pub fn scalar(&self, name: &str) -> Result<f64, AdvisorError> {
        let m = self.data(name)?;
        if !m.is_scalar() {
            return Err(self.shape(format!(
                "`{name}` must be a scalar, is {} × {}",
                m.rows, m.cols
            )));
        }
        Ok(m.data[0])
    }

    fn shape(&self, message: String) -> AdvisorError {
        AdvisorError::Shape {
            file: self.file.clone(),
            message,
        }
    }

    /// A `rows × cols` table named `name`, indexed vertically by `rows_name` and horizontally by `cols_name`.
    fn table(
        &self,
        name: &str,
        rows: usize,
        rows_name: &str,
        cols: usize,
        cols_name: &str,
    ) -> Result<Vec<f64>, AdvisorError> {
        let m = self.data(name)?;
        if (m.rows, m.cols) != (rows, cols) {
            return Err(self.shape(format!(
                "`{name}` is {} × {}, but `{rows_name}` has {rows} and `{cols_name}` {cols} values",
                m.rows, m.cols
            )));
        }
        if let Some(v) = m.data.iter().find(|v| !v.is_finite()) {
            return Err(self.shape(format!("`{name}` holds the non-finite value {v}")));
        }
        Ok(m.data.clone())
    }

    /// The engine map of an `FC_*.m` file: `fc_map_spd` (rad/s), `fc_map_trq` (N·m), fuel from
    /// `fc_fuel_map` (g/s) or, when that is derived, `fc_fuel_map_gpkWh` × power, `fc_max_trq`,
    /// `fc_fuel_lhv` (J/g).
    pub fn engine_map(&self) -> Result<EngineMap, AdvisorError> {
        let speeds_radps = self.vector("fc_map_spd")?;
        let torques_nm = self.vector("fc_map_trq")?;
        let (ns, nt) = (speeds_radps.len(), torques_nm.len());
        let fuel_gps = match self.table("fc_fuel_map", ns, "fc_map_spd", nt, "fc_map_trq") {
            Ok(map) => map,
            Err(AdvisorError::NotEvaluated { .. } | AdvisorError::Missing { .. }) => {
                let bsfc = self.table("fc_fuel_map_gpkWh", ns, "fc_map_spd", nt, "fc_map_trq")?;
                // g/kWh × kW / 3600 s/h = g/s.
                (0..ns * nt)
                    .map(|k| bsfc[k] * speeds_radps[k / nt] * torques_nm[k % nt] / 1000.0 / 3600.0)
                    .collect()
            }
            Err(e) => return Err(e),
        };
        let max_torque_nm = self.vector("fc_max_trq")?;
        if max_torque_nm.len() != ns {
            return Err(self.shape(format!(
                "`fc_max_trq` has {} values, `fc_map_spd` {ns}",
                max_torque_nm.len()
            )));
        }
        let fuel_lhv_jpg = self.scalar("fc_fuel_lhv")?;
        check_axis(self, "fc_map_spd", &speeds_radps)?;
        check_axis(self, "fc_map_trq", &torques_nm)?;
        Ok(EngineMap {
            speeds_radps,
            torques_nm,
            fuel_gps,
            max_torque_nm,
            fuel_lhv_jpg,
        })
    }

    /// The motor map of an `MC_*.m` file: `mc_map_spd` (rad/s), `mc_map_trq` (N·m), `mc_eff_map`
    /// (fraction), `mc_max_trq` (N·m, by speed).
    pub fn motor_map(&self) -> Result<MotorMap, AdvisorError> {
        let speeds_radps = self.vector("mc_map_spd")?;
        let torques_nm = self.vector("mc_map_trq")?;
        let efficiency = self.table(
            "mc_eff_map",
            speeds_radps.len(),
            "mc_map_spd",
            torques_nm.len(),
            "mc_map_trq",
        )?;
        let max_torque_nm = self.vector("mc_max_trq")?;
        if max_torque_nm.len() != speeds_radps.len() {
            return Err(self.shape(format!(
                "`mc_max_trq` has {} values, `mc_map_spd` {}",
                max_torque_nm.len(),
                speeds_radps.len()
            )));
        }
        check_axis(self, "mc_map_spd", &speeds_radps)?;
        check_axis(self, "mc_map_trq", &torques_nm)?;
        Ok(MotorMap {
            speeds_radps,
            torques_nm,
            efficiency,
            max_torque_nm,
        })
    }
}

fn check_axis(f: &AdvisorFile, name: &str, v: &[f64]) -> Result<(), AdvisorError> {
    if v.len() < 2 || v.iter().any(|x| !x.is_finite()) || v.windows(2).any(|w| w[1] <= w[0]) {
        return Err(f.shape(format!(
            "`{name}` must hold at least 2 finite, strictly increasing values, holds {v:?}"
        )));
    }
    Ok(())
}

/// Splits the script into statements with their starting line: comments removed, `...`
/// continuations joined, split at `;`, `,` and newlines outside brackets and parentheses.
fn statements(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut current = String::new();
    let mut start_line = 1;
    let mut depth: i32 = 0;
    let mut line = 1;
    let mut continued = false;
    for raw in text.lines() {
        let code = strip_comment(raw);
        let (code, continues) = match code.find("...") {
            Some(i) => (&code[..i], true),
            None => (code, false),
        };
        if current.trim().is_empty() && !continued {
            start_line = line;
        }
        for c in code.chars() {
            match c {
                '[' | '(' | '{' => depth += 1,
                ']' | ')' | '}' => depth = (depth - 1).max(0),
                _ => {}
            }
            if depth == 0 && (c == ';' || c == ',') {
                if !current.trim().is_empty() {
                    out.push((start_line, std::mem::take(&mut current)));
                }
                current.clear();
                start_line = line;
                continue;
            }
            current.push(c);
        }
        if continues {
            current.push(' ');
        } else if depth > 0 {
            // A newline inside brackets separates rows.
            current.push('\n');
        } else if !current.trim().is_empty() {
            out.push((start_line, std::mem::take(&mut current)));
        } else {
            current.clear();
        }
        continued = continues || depth > 0;
        line += 1;
    }
    if !current.trim().is_empty() {
        out.push((start_line, current));
    }
    out
}

/// The line without its `%` comment; a `'` opens a string unless it follows a value (transpose).
fn strip_comment(line: &str) -> &str {
    let mut in_string = false;
    let mut previous: Option<char> = None;
    for (i, c) in line.char_indices() {
        match c {
            '\'' if in_string => in_string = false,
            '\'' => {
                let transpose = previous.is_some_and(|p| {
                    p.is_alphanumeric() || matches!(p, ')' | ']' | '}' | '.' | '\'' | '_')
                });
                if !transpose {
                    in_string = true;
                }
            }
            '%' if !in_string => return &line[..i],
            _ => {}
        }
        previous = Some(c);
    }
    line
}

/// `name = expr` with a plain identifier on the left (not `==`, not `[a,b] = ...`).
fn split_assignment(statement: &str) -> Option<(&str, &str)> {
    let i = statement.find('=')?;
    let (left, right) = (statement[..i].trim(), &statement[i + 1..]);
    if right.starts_with('=') || left.is_empty() {
        return None;
    }
    let mut chars = left.chars();
    let first = chars.next()?;
    if !(first.is_ascii_alphabetic() && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')) {
        return None;
    }
    Some((left, right))
}

#[derive(Debug, Clone, PartialEq)]
enum Token {
    Number(f64),
    Ident(String),
    Op(&'static str),
    Open(char),
    Close(char),
    /// `;` or a newline inside brackets.
    RowSep,
    Comma,
}

/// Tokens with whether whitespace preceded each (inside brackets, space separates elements).
fn tokenize(expr: &str) -> Result<Vec<(Token, bool)>, String> {
    let b: Vec<char> = expr.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    let mut space = false;
    while i < b.len() {
        let c = b[i];
        if c == ' ' || c == '\t' || c == '\r' {
            space = true;
            i += 1;
            continue;
        }
        let next = b.get(i + 1).copied();
        let token = if c.is_ascii_digit() || (c == '.' && next.is_some_and(|n| n.is_ascii_digit()))
        {
            let start = i;
            while i < b.len() && b[i].is_ascii_digit() {
                i += 1;
            }
            if i < b.len()
                && b[i] == '.'
                && !b
                    .get(i + 1)
                    .is_some_and(|n| matches!(n, '*' | '/' | '^' | '\''))
            {
                i += 1;
                while i < b.len() && b[i].is_ascii_digit() {
                    i += 1;
                }
            }
            if i < b.len() && (b[i] == 'e' || b[i] == 'E') {
                let mut j = i + 1;
                if j < b.len() && (b[j] == '+' || b[j] == '-') {
                    j += 1;
                }
                if j < b.len() && b[j].is_ascii_digit() {
                    while j < b.len() && b[j].is_ascii_digit() {
                        j += 1;
                    }
                    i = j;
                }
            }
            let s: String = b[start..i].iter().collect();
            out.push((
                Token::Number(s.parse().map_err(|_| format!("`{s}` is not a number"))?),
                space,
            ));
            space = false;
            continue;
        } else if c.is_ascii_alphabetic() || c == '_' {
            let start = i;
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == '_') {
                i += 1;
            }
            out.push((Token::Ident(b[start..i].iter().collect()), space));
            space = false;
            continue;
        } else {
            let two: Option<&'static str> = match (c, next) {
                ('.', Some('*')) => Some(".*"),
                ('.', Some('/')) => Some("./"),
                ('.', Some('^')) => Some(".^"),
                _ => None,
            };
            if let Some(op) = two {
                i += 2;
                out.push((Token::Op(op), space));
                space = false;
                continue;
            }
            match c {
                '+' => Token::Op("+"),
                '-' => Token::Op("-"),
                '*' => Token::Op("*"),
                '/' => Token::Op("/"),
                '^' => Token::Op("^"),
                '[' | '(' => Token::Open(c),
                ']' | ')' => Token::Close(c),
                ';' | '\n' => Token::RowSep,
                ',' => Token::Comma,
                other => return Err(format!("`{other}` is not supported")),
            }
        };
        out.push((token, space));
        space = false;
        i += 1;
    }
    Ok(out)
}

fn evaluate(expr: &str, vars: &HashMap<String, Matrix>) -> Result<Matrix, String> {
    let tokens = tokenize(expr)?;
    let mut p = Parser {
        tokens: &tokens,
        pos: 0,
        vars,
        in_matrix: 0,
    };
    p.skip_row_seps();
    let value = p.expr()?;
    p.skip_row_seps();
    if p.pos != tokens.len() {
        return Err(format!("unexpected {:?}", tokens[p.pos].0));
    }
    Ok(value)
}

struct Parser<'a> {
    tokens: &'a [(Token, bool)],
    pos: usize,
    vars: &'a HashMap<String, Matrix>,
    /// > 0 inside `[...]` (but not inside parentheses within it), where spaces separate elements.
    in_matrix: usize,
}

impl Parser<'_> {
    fn peek(&self) -> Option<&(Token, bool)> {
        self.tokens.get(self.pos)
    }
    fn skip_row_seps(&mut self) {
        while matches!(self.peek(), Some((Token::RowSep, _))) {
            self.pos += 1;
        }
    }
    /// Inside a matrix, `a -b` is two elements but `a - b` and `a-b` are one.
    fn binary_op_here(&self, ops: &[&str]) -> Option<&'static str> {
        let (Token::Op(op), space_before) = self.peek()? else {
            return None;
        };
        if !ops.contains(op) {
            return None;
        }
        if self.in_matrix > 0 && *space_before {
            let space_after = self.tokens.get(self.pos + 1).is_some_and(|t| t.1);
            if (*op == "+" || *op == "-") && !space_after {
                return None;
            }
        }
        Some(op)
    }
    fn expr(&mut self) -> Result<Matrix, String> {
        let mut left = self.term()?;
        while let Some(op) = self.binary_op_here(&["+", "-"]) {
            self.pos += 1;
            let right = self.term()?;
            left = elementwise(&left, &right, op)?;
        }
        Ok(left)
    }
    fn term(&mut self) -> Result<Matrix, String> {
        let mut left = self.unary()?;
        while let Some(op) = self.binary_op_here(&["*", "/", ".*", "./"]) {
            self.pos += 1;
            let right = self.unary()?;
            left = match op {
                "*" | "/" if !left.is_scalar() && !right.is_scalar() => {
                    return Err(format!("matrix `{op}` of two matrices is not supported"))
                }
                "*" | ".*" => elementwise(&left, &right, "*")?,
                _ => elementwise(&left, &right, "/")?,
            };
        }
        Ok(left)
    }
    fn unary(&mut self) -> Result<Matrix, String> {
        match self.peek() {
            Some((Token::Op("-"), _)) => {
                self.pos += 1;
                let v = self.unary()?;
                Ok(Matrix {
                    data: v.data.iter().map(|x| -x).collect(),
                    ..v
                })
            }
            Some((Token::Op("+"), _)) => {
                self.pos += 1;
                self.unary()
            }
            _ => self.power(),
        }
    }
    fn power(&mut self) -> Result<Matrix, String> {
        let base = self.primary()?;
        if let Some(op) = self.binary_op_here(&["^", ".^"]) {
            self.pos += 1;
            let exponent = self.unary()?;
            if op == "^" && !base.is_scalar() {
                return Err("matrix power is not supported".into());
            }
            return elementwise(&base, &exponent, "^");
        }
        Ok(base)
    }
    fn primary(&mut self) -> Result<Matrix, String> {
        let Some((token, _)) = self.peek().cloned() else {
            return Err("expression ends early".into());
        };
        self.pos += 1;
        match token {
            Token::Number(v) => Ok(Matrix::scalar(v)),
            Token::Ident(name) => {
                if matches!(self.peek(), Some((Token::Open('('), false))) {
                    return Err(format!(
                        "`{name}(...)` (a function call or indexing) is not supported"
                    ));
                }
                match name.as_str() {
                    "pi" => Ok(Matrix::scalar(std::f64::consts::PI)),
                    "eps" => Ok(Matrix::scalar(f64::EPSILON)),
                    "Inf" | "inf" => Ok(Matrix::scalar(f64::INFINITY)),
                    "NaN" | "nan" => Ok(Matrix::scalar(f64::NAN)),
                    _ => self
                        .vars
                        .get(&name)
                        .cloned()
                        .ok_or_else(|| format!("`{name}` is not a known numeric variable")),
                }
            }
            Token::Open('(') => {
                let saved = self.in_matrix;
                self.in_matrix = 0;
                let v = self.expr();
                self.in_matrix = saved;
                let v = v?;
                match self.peek() {
                    Some((Token::Close(')'), _)) => {
                        self.pos += 1;
                        Ok(v)
                    }
                    _ => Err("missing `)`".into()),
                }
            }
            Token::Open('[') => self.matrix(),
            other => Err(format!("unexpected {other:?}")),
        }
    }
    /// After `[`: rows of elements up to `]`.
    fn matrix(&mut self) -> Result<Matrix, String> {
        self.in_matrix += 1;
        let result = self.matrix_rows();
        self.in_matrix -= 1;
        result
    }
    fn matrix_rows(&mut self) -> Result<Matrix, String> {
        let mut rows: Vec<Matrix> = Vec::new();
        let mut row: Vec<Matrix> = Vec::new();
        loop {
            match self.peek() {
                None => return Err("missing `]`".into()),
                Some((Token::Close(']'), _)) => {
                    self.pos += 1;
                    if !row.is_empty() {
                        rows.push(hcat(&row)?);
                    }
                    break;
                }
                Some((Token::RowSep, _)) => {
                    self.pos += 1;
                    if !row.is_empty() {
                        rows.push(hcat(&std::mem::take(&mut row))?);
                    }
                }
                Some((Token::Comma, _)) => self.pos += 1,
                _ => row.push(self.expr()?),
            }
        }
        vcat(&rows)
    }
}

fn hcat(parts: &[Matrix]) -> Result<Matrix, String> {
    let parts: Vec<&Matrix> = parts.iter().filter(|m| m.rows * m.cols > 0).collect();
    let Some(first) = parts.first() else {
        return Ok(Matrix {
            rows: 0,
            cols: 0,
            data: Vec::new(),
        });
    };
    let rows = first.rows;
    if parts.iter().any(|m| m.rows != rows) {
        return Err("elements of a matrix row have different heights".into());
    }
    let cols = parts.iter().map(|m| m.cols).sum();
    let mut data = Vec::with_capacity(rows * cols);
    for r in 0..rows {
        for m in &parts {
            data.extend_from_slice(&m.data[r * m.cols..(r + 1) * m.cols]);
        }
    }
    Ok(Matrix { rows, cols, data })
}

fn vcat(rows: &[Matrix]) -> Result<Matrix, String> {
    let rows: Vec<&Matrix> = rows.iter().filter(|m| m.rows * m.cols > 0).collect();
    let Some(first) = rows.first() else {
        return Ok(Matrix {
            rows: 0,
            cols: 0,
            data: Vec::new(),
        });
    };
    let cols = first.cols;
    if let Some((i, m)) = rows.iter().enumerate().find(|(_, m)| m.cols != cols) {
        return Err(format!(
            "matrix row {} has {} columns, row 1 has {cols}",
            i + 1,
            m.cols
        ));
    }
    Ok(Matrix {
        rows: rows.iter().map(|m| m.rows).sum(),
        cols,
        data: rows.iter().flat_map(|m| m.data.iter().copied()).collect(),
    })
}

fn elementwise(a: &Matrix, b: &Matrix, op: &str) -> Result<Matrix, String> {
    let f = |x: f64, y: f64| match op {
        "+" => x + y,
        "-" => x - y,
        "*" => x * y,
        "/" => x / y,
        _ => x.powf(y),
    };
    if a.is_scalar() {
        return Ok(Matrix {
            rows: b.rows,
            cols: b.cols,
            data: b.data.iter().map(|&y| f(a.data[0], y)).collect(),
        });
    }
    if b.is_scalar() {
        return Ok(Matrix {
            rows: a.rows,
            cols: a.cols,
            data: a.data.iter().map(|&x| f(x, b.data[0])).collect(),
        });
    }
    if (a.rows, a.cols) != (b.rows, b.cols) {
        return Err(format!(
            "`{op}` of a {} × {} and a {} × {} matrix",
            a.rows, a.cols, b.rows, b.cols
        ));
    }
    Ok(Matrix {
        rows: a.rows,
        cols: a.cols,
        data: a.data.iter().zip(&b.data).map(|(&x, &y)| f(x, y)).collect(),
    })
}

#[cfg(test)]
mod tests;
