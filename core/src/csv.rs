//! The one CSV reader of every front end: identification data
//! (`t_s,u_v,y_um`, [`crate::ident::parse_csv`]), reference files
//! (`y_d_um` or `t_s,y_d_um`, [`read_reference`]) in `hw-bridge` and in the
//! lab (through the wasm layer), so a file is read by the same rules
//! everywhere.
//!
//! # The rules
//!
//! - Text is UTF-8; a leading byte-order mark (U+FEFF) is dropped.
//! - Lines end in LF or CRLF. Lines are numbered from 1 as an editor shows
//!   them; blank lines and lines whose first non-blank character is `#` are
//!   skipped (but counted).
//! - The separator is found on the first line that is not skipped: a tab if
//!   it has one, else `;` if it has one, else `,` (what spreadsheets write).
//!   Every later line is split by the same separator. Cells are trimmed of
//!   spaces, and one pair of surrounding double quotes is dropped.
//! - Every line has as many cells as the first one.
//! - **Header rule.** The first line is a header when every cell is a name:
//!   a cell that is not a number and does not start like one. A cell starts
//!   like a number when, after an optional `+` or `-`, its first character
//!   is a digit or `.`. So `t_s,y_d_um` is a header; `1e`, `1.2.3` or `1,5`
//!   (a decimal comma in a `;` file) on line 1 are malformed numbers and
//!   refused there, never dropped as a header; a line mixing names and
//!   numbers (`t_s,5`) is refused. There is at most one header line.
//! - Every other cell is a finite number (Rust's `f64` syntax: `1`, `-2.5`,
//!   `1e-3`); anything else, `inf` and `NaN` included, is refused naming its
//!   line and column (and the column's name when there is a header).
//! - At least one data line.
//!
//! The reader allocates the table once per file; nothing here runs per
//! sample of a control loop.

use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use core::fmt;

use crate::error::ConfigError;

/// The separator of a file's cells, found on its first line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Separator {
    /// `,`
    Comma,
    /// `;` (spreadsheets where `,` is the decimal mark).
    Semicolon,
    /// A tab (spreadsheets' "text, tab separated").
    Tab,
}

impl Separator {
    /// The separator of a line: tab, else `;`, else `,`.
    fn of(line: &str) -> Self {
        if line.contains('\t') {
            Self::Tab
        } else if line.contains(';') {
            Self::Semicolon
        } else {
            Self::Comma
        }
    }

    /// Its character.
    pub fn char(self) -> char {
        match self {
            Self::Comma => ',',
            Self::Semicolon => ';',
            Self::Tab => '\t',
        }
    }
}

/// Why a CSV text was refused, and where.
#[derive(Clone, Debug, PartialEq)]
pub struct CsvError {
    /// The line (1 = the text's first line), or None for the text as a
    /// whole (an empty file).
    pub line: Option<usize>,
    /// The column (1 = the first), when one cell is at fault.
    pub column: Option<usize>,
    /// The column's name from the header, when there is one.
    pub name: Option<String>,
    /// What is wrong, in a few words.
    pub reason: String,
}

impl CsvError {
    fn whole(reason: impl Into<String>) -> Self {
        Self {
            line: None,
            column: None,
            name: None,
            reason: reason.into(),
        }
    }

    fn at(line: usize, reason: impl Into<String>) -> Self {
        Self {
            line: Some(line),
            column: None,
            name: None,
            reason: reason.into(),
        }
    }

    fn cell(line: usize, column: usize, name: Option<&str>, reason: impl Into<String>) -> Self {
        Self {
            line: Some(line),
            column: Some(column),
            name: name.map(String::from),
            reason: reason.into(),
        }
    }

    /// Where, as `line 3, column 2 (u_v)`, `line 3` or "" for the whole text.
    pub fn location(&self) -> String {
        let mut s = String::new();
        if let Some(l) = self.line {
            s = format!("line {l}");
            if let Some(c) = self.column {
                s += &format!(", column {c}");
                if let Some(n) = &self.name {
                    s += &format!(" ({n})");
                }
            }
        }
        s
    }

    /// As a [`ConfigError::Syntax`] whose path is `prefix` and the location
    /// (`csv line 3, column 2 (u_v)`).
    pub fn into_syntax(self, prefix: &str) -> ConfigError {
        let at = self.location();
        ConfigError::Syntax {
            path: if at.is_empty() {
                prefix.into()
            } else {
                format!("{prefix} {at}")
            },
            reason: self.reason,
        }
    }

    /// As the refusal of a reference file: key `reference.file`, the reason
    /// prefixed by `source` (the file's name, as the host knows it; "" for
    /// none) and the location, the same words in every front end.
    pub fn into_reference(self, source: &str) -> ConfigError {
        let at = self.location();
        let head = match (source.is_empty(), at.is_empty()) {
            (true, true) => String::new(),
            (true, false) => format!("{at}: "),
            (false, true) => format!("{source}: "),
            (false, false) => format!("{source} {at}: "),
        };
        ConfigError::invalid("reference.file", format!("{head}{}", self.reason))
    }
}

impl fmt::Display for CsvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let at = self.location();
        if at.is_empty() {
            write!(f, "{}", self.reason)
        } else {
            write!(f, "{at}: {}", self.reason)
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for CsvError {}

/// A CSV text read by the rules of the module doc: the header (if any) and
/// the numbers, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// The header's names, or None for a file without header.
    pub names: Option<Vec<String>>,
    /// Cells a line.
    pub width: usize,
    /// The separator found on the first line.
    pub separator: Separator,
    values: Vec<f64>,
    lines: Vec<usize>,
    first_line: usize,
}

impl Table {
    /// Data rows.
    pub fn rows(&self) -> usize {
        self.lines.len()
    }

    /// Row `r` (0 = the first data line), `width` numbers.
    pub fn row(&self, r: usize) -> &[f64] {
        &self.values[r * self.width..(r + 1) * self.width]
    }

    /// The text line of row `r` (1-based, as in errors).
    pub fn line(&self, r: usize) -> usize {
        self.lines[r]
    }

    /// Column `c` (0-based), one value a row.
    pub fn column(&self, c: usize) -> Vec<f64> {
        self.values
            .iter()
            .skip(c)
            .step_by(self.width.max(1))
            .copied()
            .collect()
    }

    /// The index of the column named `name` in the header.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.names.as_ref()?.iter().position(|n| n == name)
    }

    /// The header's name of column `c`, if there is a header.
    pub fn name(&self, c: usize) -> Option<&str> {
        self.names.as_ref()?.get(c).map(String::as_str)
    }

    /// The line of the header, or of the first row without one: where a
    /// refusal of the file's shape points.
    pub fn first_line(&self) -> usize {
        self.first_line
    }
}

/// What one cell is, for the header rule.
enum Cell {
    Number(f64),
    /// Starts like a number but is not one (`1e`, `1.2.3`, `1,5`).
    Malformed,
    Name,
    Empty,
}

fn unquote(s: &str) -> &str {
    let s = s.trim();
    if s.len() >= 2 && s.starts_with('"') && s.ends_with('"') {
        s[1..s.len() - 1].trim()
    } else {
        s
    }
}

fn starts_like_number(s: &str) -> bool {
    let s = s.strip_prefix(['+', '-']).unwrap_or(s);
    s.starts_with(|c: char| c.is_ascii_digit() || c == '.')
}

fn classify(s: &str) -> Cell {
    if s.is_empty() {
        Cell::Empty
    } else if let Ok(x) = s.parse::<f64>() {
        Cell::Number(x)
    } else if starts_like_number(s) {
        Cell::Malformed
    } else {
        Cell::Name
    }
}

/// The reason for a cell that is not a finite number, with a hint for a
/// decimal comma.
fn not_a_number(s: &str, sep: Separator) -> String {
    let decimal_comma = sep != Separator::Comma
        && s.contains(',')
        && s.replacen(',', ".", 1).parse::<f64>().is_ok();
    if decimal_comma {
        format!("\"{s}\" is not a finite number (a decimal comma: write a point)")
    } else if s.is_empty() {
        "empty cell: expected a number".into()
    } else {
        format!("\"{s}\" is not a finite number")
    }
}

/// Reads a CSV text by the rules of the module doc.
pub fn parse(text: &str) -> Result<Table, CsvError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    // `lines` ends a line at LF and drops a CR before it.
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l))
        .filter(|(_, l)| {
            let t = l.trim();
            !t.is_empty() && !t.starts_with('#')
        });
    let Some((first_ln, first)) = lines.next() else {
        return Err(CsvError::whole("empty: the file holds no value"));
    };
    let separator = Separator::of(first);
    let sep = separator.char();
    let cells: Vec<&str> = first.split(sep).map(unquote).collect();
    let width = cells.len();
    let kinds: Vec<Cell> = cells.iter().map(|c| classify(c)).collect();
    let mut names = None;
    let mut values = Vec::new();
    let mut line_of = Vec::new();
    if kinds.iter().all(|k| matches!(k, Cell::Name)) {
        names = Some(cells.iter().map(|c| c.to_string()).collect::<Vec<_>>());
    } else {
        // Not a header: every cell must be a number, and the first that is
        // not is refused, a malformed number as one.
        for (c, (s, k)) in cells.iter().zip(&kinds).enumerate() {
            match k {
                Cell::Number(x) if x.is_finite() => values.push(*x),
                Cell::Name => {
                    return Err(CsvError::cell(
                        first_ln,
                        c + 1,
                        None,
                        format!(
                            "\"{s}\" is not a number, and this line is not a header: a header holds names only"
                        ),
                    ));
                }
                Cell::Malformed => {
                    return Err(CsvError::cell(
                        first_ln,
                        c + 1,
                        None,
                        format!(
                            "{} (a malformed number: this line is not a header)",
                            not_a_number(s, separator)
                        ),
                    ));
                }
                Cell::Number(_) | Cell::Empty => {
                    return Err(CsvError::cell(
                        first_ln,
                        c + 1,
                        None,
                        not_a_number(s, separator),
                    ));
                }
            }
        }
        line_of.push(first_ln);
    }
    let header_line = first_ln;
    let name = |c: usize| names.as_ref().map(|n: &Vec<String>| n[c].as_str());
    for (ln, l) in lines {
        let start = values.len();
        let mut n = 0;
        for (c, s) in l.split(sep).map(unquote).enumerate() {
            n += 1;
            if c >= width {
                continue;
            }
            match s.parse::<f64>() {
                Ok(x) if x.is_finite() => values.push(x),
                _ => {
                    return Err(CsvError::cell(
                        ln,
                        c + 1,
                        name(c),
                        not_a_number(s, separator),
                    ));
                }
            }
        }
        if n != width {
            values.truncate(start);
            return Err(CsvError::at(
                ln,
                format!(
                    "{n} cells, expected {width} as on line {header_line} (separator '{}')",
                    separator.char().escape_default()
                ),
            ));
        }
        line_of.push(ln);
    }
    if line_of.is_empty() {
        return Err(CsvError::whole(format!(
            "empty: the file holds no value after the header on line {header_line}"
        )));
    }
    Ok(Table {
        names,
        width,
        separator,
        values,
        lines: line_of,
        first_line: header_line,
    })
}

/// How far a `t_s` value of a reference file may stray from `t_0 + k·Ts`,
/// as a fraction of Ts.
pub const REFERENCE_TIME_TOLERANCE: f64 = 0.01;

/// A `samples` reference given as `file = "x.csv"`, read into its
/// `values_um` as every host loads one: refused beside `values_um` (either
/// would be silently ignored), else `read(file)` gives the file's text and
/// the name a refusal shows for it (the host finds and reads the file:
/// relative to the experiment's folder, with its own limits), and
/// [`read_reference`] at the run's `ts` gives the values.
pub fn load_reference_file(
    file: &str,
    values_um: &mut Option<Vec<f64>>,
    ts: f64,
    read: impl FnOnce(&str) -> Result<(String, String), ConfigError>,
) -> Result<(), ConfigError> {
    if values_um.is_some() {
        return Err(ConfigError::invalid(
            "reference.file",
            "given together with reference.values_um: give one of them",
        ));
    }
    let (text, shown) = read(file)?;
    *values_um = Some(read_reference(&text, ts).map_err(|e| e.into_reference(&shown))?);
    Ok(())
}

/// Reads a reference file (experiment format, `samples` reference): one
/// column of y_d values, µm (any header name, or none), or two columns
/// `t_s,y_d_um` (that header, or none). One value a sample; with a time
/// column the times must step by the run's sample time `ts`: t_k within
/// [`REFERENCE_TIME_TOLERANCE`]·Ts of t_0 + k·Ts, so that a file recorded at
/// another rate is refused rather than silently stretched. Any other shape
/// is refused, naming the line.
pub fn read_reference(text: &str, ts: f64) -> Result<Vec<f64>, CsvError> {
    if !(ts.is_finite() && ts > 0.0) {
        return Err(CsvError::whole(format!(
            "run.sample_time_s = {ts}: expected a positive time to check the file's t_s against"
        )));
    }
    let t = parse(text).map_err(|mut e| {
        if e.line.is_none() {
            e.reason = format!("empty reference: {}", e.reason);
        }
        e
    })?;
    let head_line = Some(t.first_line());
    match (t.width, t.names.as_deref()) {
        (1, _) => Ok(t.column(0)),
        (2, None) => check_times(&t, ts),
        (2, Some([a, b])) if a == "t_s" && b == "y_d_um" => check_times(&t, ts),
        (2, Some(names)) => Err(CsvError {
            line: head_line,
            column: None,
            name: None,
            reason: format!(
                "header \"{}\": expected one column or `t_s,y_d_um`",
                names.join(",")
            ),
        }),
        (w, _) => Err(CsvError {
            line: head_line,
            column: None,
            name: None,
            reason: format!("{w} columns: a reference has one (y_d_um) or two (t_s,y_d_um)"),
        }),
    }
}

fn check_times(t: &Table, ts: f64) -> Result<Vec<f64>, CsvError> {
    let t0 = t.row(0)[0];
    let mut out = Vec::with_capacity(t.rows());
    for r in 0..t.rows() {
        let row = t.row(r);
        let expected = t0 + r as f64 * ts;
        if (row[0] - expected).abs() > REFERENCE_TIME_TOLERANCE * ts {
            return Err(CsvError::cell(
                t.line(r),
                1,
                t.name(0),
                format!(
                    "t_s = {}, expected {expected} (one value every run.sample_time_s = {ts} s)",
                    row[0]
                ),
            ));
        }
        out.push(row[1]);
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn err(text: &str) -> CsvError {
        parse(text).unwrap_err()
    }

    /// A byte-order mark before the header is dropped: the header's first
    /// name is `t_s`, not `\u{feff}t_s`.
    /// A reference file is refused beside `values_um` (without reading it),
    /// read and parsed at the run's Ts, and a refusal of its text names the
    /// host's name for it; a read error is the host's.
    #[test]
    fn load_reference_file_reads_refuses_and_names() {
        let mut none = None;
        let ok = load_reference_file("r.csv", &mut none, 0.5, |name| {
            assert_eq!(name, "r.csv");
            Ok((
                "t_s,y_d_um\n0,1\n0.5,2\n".to_string(),
                "dir/r.csv".to_string(),
            ))
        });
        assert!(ok.is_ok());
        assert_eq!(none, Some(alloc::vec![1.0, 2.0]));
        let mut given = Some(alloc::vec![1.0]);
        let e = load_reference_file("r.csv", &mut given, 0.5, |_| unreachable!()).unwrap_err();
        assert_eq!(e.path(), "reference.file");
        assert!(
            e.to_string()
                .contains("given together with reference.values_um"),
            "{e}"
        );
        let mut none = None;
        let e = load_reference_file("r.csv", &mut none, 0.5, |_| {
            Ok((
                "t_s,y_d_um\n0,1\n0.25,2\n".to_string(),
                "dir/r.csv".to_string(),
            ))
        })
        .unwrap_err();
        assert!(e.to_string().contains("dir/r.csv line 3"), "{e}");
        assert_eq!(none, None);
        let e = load_reference_file("r.csv", &mut none, 0.5, |_| {
            Err(ConfigError::invalid("reference.file", "dir/r.csv: gone"))
        })
        .unwrap_err();
        assert!(e.to_string().contains("dir/r.csv: gone"), "{e}");
    }

    #[test]
    fn bom_dropped() {
        let t = parse("\u{feff}t_s,y_um\n0,1\n").unwrap();
        assert_eq!(t.find("t_s"), Some(0));
        let t = parse("\u{feff}1,2\n").unwrap();
        assert_eq!(t.row(0), [1.0, 2.0]);
    }

    /// CRLF line ends read as LF, and lines are still numbered as an
    /// editor shows them.
    #[test]
    fn crlf() {
        let t = parse("a,b\r\n1,2\r\n\r\n3,4\r\n").unwrap();
        assert_eq!(t.column(1), [2.0, 4.0]);
        assert_eq!(t.line(1), 4);
        assert_eq!(
            err("a,b\r\n1,2\r\n3,x\r\n").location(),
            "line 3, column 2 (b)"
        );
    }

    /// `;` and tab separate as `,` does, found on the first line.
    #[test]
    fn semicolon_and_tab() {
        let t = parse("t_s;y_um\n0;1.5\n1;2.5\n").unwrap();
        assert_eq!(t.separator, Separator::Semicolon);
        assert_eq!(t.column(1), [1.5, 2.5]);
        let t = parse("t_s\ty_um\n0\t1.5\n").unwrap();
        assert_eq!(t.separator, Separator::Tab);
        assert_eq!(t.row(0), [0.0, 1.5]);
    }

    /// A decimal comma in a `;` file is refused with a hint, not misread.
    #[test]
    fn decimal_comma_refused() {
        let e = err("t;y\n0;1,5\n");
        assert_eq!(e.location(), "line 2, column 2 (y)");
        assert!(e.reason.contains("decimal comma"), "{e}");
    }

    /// A header of names is kept; without one the first line is data.
    #[test]
    fn header_or_none() {
        let t = parse("y_d_um\n1\n2\n").unwrap();
        assert_eq!(t.names.as_deref(), Some(&["y_d_um".to_string()][..]));
        assert_eq!(t.rows(), 2);
        let t = parse("1\n2\n").unwrap();
        assert_eq!(t.names, None);
        assert_eq!(t.column(0), [1.0, 2.0]);
        assert_eq!(t.line(0), 1);
        // Quoted names and numbers, as some spreadsheets write them.
        let t = parse("\"t_s\",\"y\"\n\"0\",\"1\"\n").unwrap();
        assert_eq!(t.find("y"), Some(1));
        assert_eq!(t.row(0), [0.0, 1.0]);
    }

    /// `1e` on line 1 is a malformed number, refused there, not a header.
    #[test]
    fn malformed_first_line_is_not_a_header() {
        let e = err("1e\n2\n3\n");
        assert_eq!((e.line, e.column), (Some(1), Some(1)));
        assert!(
            e.reason.contains("\"1e\"") && e.reason.contains("malformed"),
            "{e}"
        );
        let e = err("0,1.2.3\n");
        assert_eq!(e.location(), "line 1, column 2");
        // Names mixed with numbers are neither a header nor data.
        let e = err("t_s,5\n0,1\n");
        assert_eq!(e.location(), "line 1, column 1");
        assert!(e.reason.contains("header"), "{e}");
    }

    /// A non-numeric line in the middle is refused at its line, never skipped.
    #[test]
    fn text_in_the_middle_refused() {
        let e = err("y\n1\n2\ny\n3\n");
        assert_eq!(e.location(), "line 4, column 1 (y)");
        assert_eq!(e.reason, "\"y\" is not a finite number");
        let e = err("1\ninf\n");
        assert_eq!(e.location(), "line 2, column 1");
        let e = err("1,2\n3,\n");
        assert!(e.reason.contains("empty cell"), "{e}");
    }

    /// Comments and blank lines are skipped but counted.
    #[test]
    fn comments_counted() {
        let t = parse("# bench, 2 kHz\n\nx\n# mid\n7\n").unwrap();
        assert_eq!(t.line(0), 5);
        assert_eq!(t.column(0), [7.0]);
    }

    /// A line with another number of cells names itself.
    #[test]
    fn ragged_line() {
        let e = err("a,b\n1,2\n3\n");
        assert_eq!(e.line, Some(3));
        assert!(e.reason.contains("1 cells, expected 2"), "{e}");
        let e = err("a,b\n1,2,3\n");
        assert_eq!(e.line, Some(2));
    }

    /// An empty file, or a header alone, is refused as a whole.
    #[test]
    fn empty() {
        assert_eq!(err("").line, None);
        assert_eq!(err("# only\n\n").line, None);
        assert!(err("a,b\n").reason.contains("after the header on line 1"));
    }

    /// A reference: one column (header or none) or `t_s,y_d_um` at Ts.
    #[test]
    fn reference_shapes() {
        assert_eq!(
            read_reference("y_d_um\n1\n2.5\n", 1e-3).unwrap(),
            [1.0, 2.5]
        );
        assert_eq!(read_reference("1\n2\n", 1e-3).unwrap(), [1.0, 2.0]);
        let v = read_reference("t_s;y_d_um\r\n0;1\r\n0.0005;2\r\n0.001;3\r\n", 5e-4).unwrap();
        assert_eq!(v, [1.0, 2.0, 3.0]);
        let v = read_reference("\u{feff}1\t5\n1.0005\t6\n", 5e-4).unwrap();
        assert_eq!(v, [5.0, 6.0]);
        let e = read_reference("time,y\n0,1\n", 5e-4).unwrap_err();
        assert!(e.reason.contains("t_s,y_d_um"), "{e}");
        assert_eq!(e.line, Some(1));
        let e = read_reference("# x\n0,1,2\n", 5e-4).unwrap_err();
        assert!(e.reason.contains("3 columns"), "{e}");
        assert_eq!(e.line, Some(2));
    }

    /// A `t_s` column at another rate is refused at the first line off by
    /// more than 1 % of Ts.
    #[test]
    fn reference_wrong_rate_refused() {
        let e = read_reference("t_s,y_d_um\n0,1\n0.001,2\n", 5e-4).unwrap_err();
        assert_eq!(e.location(), "line 3, column 1 (t_s)");
        assert!(e.reason.contains("t_s = 0.001"), "{e}");
        // Within 1 %: accepted.
        assert!(read_reference("0,1\n0.000504,2\n", 5e-4).is_ok());
        assert!(read_reference("0,1\n0.000506,2\n", 5e-4).is_err());
    }

    /// The reference's refusal reads the same for every host.
    #[test]
    fn reference_error_wording() {
        let e = read_reference("1\n2\nx3\n", 1e-3)
            .unwrap_err()
            .into_reference("b.csv");
        assert_eq!(e.path(), "reference.file");
        assert_eq!(
            e.to_string(),
            "reference.file: b.csv line 3, column 1: \"x3\" is not a finite number"
        );
        let e = read_reference("y_d_um\n", 1e-3)
            .unwrap_err()
            .into_reference("");
        assert!(e.to_string().contains("empty reference"), "{e}");
        assert!(read_reference("1\n", f64::NAN).is_err());
    }
}
