//! CSV and JSON exports of what a page's table shows (`?format=csv`, `?format=json`).
//!
//! Each page builds one [`Table`] from the same rows it renders as HTML, so an export never
//! disagrees with the page it is linked from.

use super::params::Format;
use crate::db::pages::SummaryRow;
use axum::{
    http::header,
    response::{IntoResponse, Response},
};
use serde_json::{Map, Value};

/// One value of an exported table.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    Text(String),
    Num(Option<f64>),
    Int(i64),
}

impl From<&str> for Cell {
    fn from(s: &str) -> Self {
        Cell::Text(s.to_owned())
    }
}
impl From<String> for Cell {
    fn from(s: String) -> Self {
        Cell::Text(s)
    }
}
impl From<f64> for Cell {
    fn from(v: f64) -> Self {
        Cell::Num(Some(v))
    }
}
impl From<Option<f64>> for Cell {
    fn from(v: Option<f64>) -> Self {
        Cell::Num(v)
    }
}
impl From<i64> for Cell {
    fn from(v: i64) -> Self {
        Cell::Int(v)
    }
}

/// The columns of one `gpu_scene_summary` cell in an export, after the columns that name its
/// GPU; [`summary_cells`] gives their values, so every page exports a cell the same way.
pub const SUMMARY_COLUMNS: [&str; 10] = [
    "suite_version",
    "scene",
    "runs",
    "failed_runs",
    "median_fps",
    "q1_fps",
    "q3_fps",
    "best_fps",
    "best_run_id",
    "median_frame_ms",
];

/// The values of [`SUMMARY_COLUMNS`] for one summary cell.
pub fn summary_cells(r: &SummaryRow) -> [Cell; 10] {
    [
        r.suite_version.as_str().into(),
        r.summary.scene.into(),
        r.summary.runs.into(),
        r.summary.failed_runs.into(),
        r.summary.median_fps.into(),
        r.summary.q1_fps.into(),
        r.summary.q3_fps.into(),
        r.summary.best_fps.into(),
        r.summary.best_run_id.clone().unwrap_or_default().into(),
        r.summary.median_frame_ms.into(),
    ]
}

/// Rows with named columns.
#[derive(Debug, Clone)]
pub struct Table {
    /// File name of the download, without extension.
    pub name: String,
    pub columns: Vec<String>,
    pub rows: Vec<Vec<Cell>>,
}

impl Table {
    pub fn new(name: impl Into<String>, columns: &[&str]) -> Self {
        Table {
            name: name.into(),
            columns: columns.iter().map(|c| (*c).to_owned()).collect(),
            rows: Vec::new(),
        }
    }

    /// RFC 4180 CSV: a header line, CRLF line ends, fields quoted when they need it. Missing
    /// numbers are empty fields.
    pub fn to_csv(&self) -> String {
        let mut out = String::new();
        let line = |out: &mut String, fields: Vec<String>| {
            for (i, f) in fields.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push_str(&csv_field(f));
            }
            out.push_str("\r\n");
        };
        line(&mut out, self.columns.clone());
        for row in &self.rows {
            line(
                &mut out,
                row.iter()
                    .map(|c| match c {
                        Cell::Text(s) => s.clone(),
                        Cell::Num(Some(v)) if v.is_finite() => v.to_string(),
                        Cell::Num(_) => String::new(),
                        Cell::Int(v) => v.to_string(),
                    })
                    .collect(),
            );
        }
        out
    }

    /// A JSON array with one object per row, keyed by column name; missing numbers are `null`.
    pub fn to_json(&self) -> Value {
        Value::Array(
            self.rows
                .iter()
                .map(|row| {
                    let mut obj = Map::new();
                    for (col, cell) in self.columns.iter().zip(row) {
                        let v = match cell {
                            Cell::Text(s) => Value::String(s.clone()),
                            Cell::Num(Some(v)) => serde_json::Number::from_f64(*v)
                                .map(Value::Number)
                                .unwrap_or(Value::Null),
                            Cell::Num(None) => Value::Null,
                            Cell::Int(v) => Value::from(*v),
                        };
                        obj.insert(col.clone(), v);
                    }
                    Value::Object(obj)
                })
                .collect(),
        )
    }

    /// The download response for `format` (`Html` is not an export; it answers JSON).
    pub fn response(&self, format: Format) -> Response {
        match format {
            Format::Csv => (
                [
                    (header::CONTENT_TYPE, "text/csv; charset=utf-8".to_owned()),
                    (
                        header::CONTENT_DISPOSITION,
                        format!("attachment; filename=\"{}.csv\"", self.name),
                    ),
                ],
                self.to_csv(),
            )
                .into_response(),
            Format::Json | Format::Html => axum::Json(self.to_json()).into_response(),
        }
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\r', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

/// A minimal RFC 4180 reader (quoted fields, doubled quotes, CRLF or LF), enough for the
/// embedded reference data and for tests that read exports back.
pub fn parse_csv(text: &str) -> Vec<Vec<String>> {
    let mut rows = Vec::new();
    let mut row = Vec::new();
    let mut field = String::new();
    let mut quoted = false;
    let mut chars = text.chars().peekable();
    let mut any = false;
    while let Some(ch) = chars.next() {
        any = true;
        if quoted {
            match ch {
                '"' if chars.peek() == Some(&'"') => {
                    chars.next();
                    field.push('"');
                }
                '"' => quoted = false,
                _ => field.push(ch),
            }
            continue;
        }
        match ch {
            '"' => quoted = true,
            ',' => row.push(std::mem::take(&mut field)),
            '\r' => {}
            '\n' => {
                row.push(std::mem::take(&mut field));
                rows.push(std::mem::take(&mut row));
                any = false;
            }
            _ => field.push(ch),
        }
    }
    if any {
        row.push(field);
        rows.push(row);
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Table {
        let mut t = Table::new("x", &["gpu", "fps", "runs"]);
        t.rows
            .push(vec!["A, \"quoted\"".into(), 12.5.into(), 3i64.into()]);
        t.rows
            .push(vec!["B\nline".into(), None.into(), 0i64.into()]);
        t
    }

    #[test]
    fn csv_quotes_what_needs_quoting_and_reads_back() {
        let t = sample();
        let csv = t.to_csv();
        assert!(csv.starts_with("gpu,fps,runs\r\n"));
        assert!(csv.contains("\"A, \"\"quoted\"\"\",12.5,3\r\n"));
        let back = parse_csv(&csv);
        assert_eq!(back.len(), 3);
        assert_eq!(back[1], vec!["A, \"quoted\"", "12.5", "3"]);
        assert_eq!(back[2], vec!["B\nline", "", "0"]);
    }

    #[test]
    fn json_has_one_object_per_row_with_nulls() {
        let v = sample().to_json();
        assert_eq!(v[0]["gpu"], "A, \"quoted\"");
        assert_eq!(v[0]["fps"], 12.5);
        assert_eq!(v[1]["fps"], Value::Null);
        assert_eq!(v[1]["runs"], 0);
    }

    #[test]
    fn csv_reader_handles_lf_and_trailing_lines() {
        assert_eq!(parse_csv("a,b\n1,\n"), vec![vec!["a", "b"], vec!["1", ""]]);
        assert_eq!(parse_csv("a\r\nb"), vec![vec!["a"], vec!["b"]]);
        assert!(parse_csv("").is_empty());
    }
}
