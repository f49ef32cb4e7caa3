//! A result table and its three renderings (Markdown, JSON, CSV). Every row says what it is:
//! computed here, the paper's own number, a peer's, or not computed in this build.

use serde::Serialize;

/// One cell.
#[derive(Clone, Debug, Serialize)]
#[serde(tag = "kind", content = "value", rename_all = "snake_case")]
pub enum Cell {
    /// A number, printed with the column's digits.
    Number(f64),
    /// Text (a version, a verdict).
    Text(String),
    /// Nothing to report in this column for this row (the paper gives no per-motion figure).
    Blank,
}

/// What a row holds.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "status", content = "reason", rename_all = "snake_case")]
pub enum Status {
    /// Measured in this run.
    Computed,
    /// Needs the learned path (`--features learned` and shipped weights): no number.
    NotInBuild(String),
    /// A peer whose Python packages are missing, or a method that stopped with a diagnosis:
    /// no number, the reason instead.
    Unavailable(String),
    /// Copied from the paper (real images), never mixed with ours.
    Paper,
}

/// The mark printed in every cell of a row that the learned path would fill.
pub const NOT_IN_BUILD: &str = "not in this build (needs --features learned)";

/// One row.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    /// The row's label (paper's letter and setting where it has one).
    pub label: String,
    /// What the row holds.
    pub status: Status,
    /// One cell per column (empty unless computed or copied from the paper).
    pub cells: Vec<Cell>,
}

impl Row {
    /// A computed row.
    pub fn computed(label: impl Into<String>, cells: Vec<Cell>) -> Self {
        Self {
            label: label.into(),
            status: Status::Computed,
            cells,
        }
    }

    /// A learned row: no numbers.
    pub fn learned(label: impl Into<String>, needs: &str) -> Self {
        Self {
            label: label.into(),
            status: Status::NotInBuild(needs.to_string()),
            cells: Vec::new(),
        }
    }

    /// A row without numbers, with the reason.
    pub fn unavailable(label: impl Into<String>, why: impl Into<String>) -> Self {
        Self {
            label: label.into(),
            status: Status::Unavailable(why.into()),
            cells: Vec::new(),
        }
    }

    /// A row of the paper's numbers.
    pub fn paper(label: impl Into<String>, cells: Vec<Cell>) -> Self {
        Self {
            label: label.into(),
            status: Status::Paper,
            cells,
        }
    }
}

/// Rows under one heading.
#[derive(Clone, Debug, Serialize)]
pub struct Section {
    /// The heading ("ours, synthetic keypoints", "paper, real images", ...).
    pub heading: String,
    /// The rows.
    pub rows: Vec<Row>,
}

/// A table.
#[derive(Clone, Debug, Serialize)]
pub struct Table {
    /// File stem (`table1_extrinsics`).
    pub id: String,
    /// Title.
    pub title: String,
    /// Column headers, after the label column.
    pub columns: Vec<String>,
    /// Decimal digits per column.
    #[serde(skip)]
    pub digits: Vec<usize>,
    /// Sections in order.
    pub sections: Vec<Section>,
    /// Notes printed under the table: protocol, verdicts on the paper's claims.
    pub notes: Vec<String>,
}

impl Table {
    fn cell_text(&self, row: &Row, k: usize) -> String {
        match &row.status {
            Status::NotInBuild(_) => return NOT_IN_BUILD.to_string(),
            Status::Unavailable(why) => return format!("not computed: {why}"),
            _ => {}
        }
        match row.cells.get(k) {
            Some(Cell::Number(v)) if v.is_finite() => {
                format!("{v:.*}", self.digits.get(k).copied().unwrap_or(2))
            }
            Some(Cell::Number(v)) => format!("{v}"),
            Some(Cell::Text(t)) => t.clone(),
            Some(Cell::Blank) | None => "-".to_string(),
        }
    }

    /// Markdown: the title, one pipe table per section under its heading, the notes.
    pub fn markdown(&self) -> String {
        let mut s = format!("# {}\n\n", self.title);
        for sec in &self.sections {
            s += &format!("## {}\n\n", sec.heading);
            s += &format!("| | {} |\n", self.columns.join(" | "));
            s += &format!("| --- |{}\n", " --- |".repeat(self.columns.len()));
            for row in &sec.rows {
                let cells: Vec<String> = match row.status {
                    // One mark for the whole row, not one per column.
                    Status::NotInBuild(_) | Status::Unavailable(_) => {
                        let mut v = vec![self.cell_text(row, 0)];
                        v.extend(std::iter::repeat_n(String::new(), self.columns.len() - 1));
                        v
                    }
                    _ => (0..self.columns.len())
                        .map(|k| self.cell_text(row, k))
                        .collect(),
                };
                s += &format!("| {} | {} |\n", row.label, cells.join(" | "));
            }
            s.push('\n');
        }
        for n in &self.notes {
            s += &format!("- {n}\n");
        }
        s
    }

    /// CSV: `section,row,status,<columns>`, one line per row.
    pub fn csv(&self) -> String {
        let q = |t: &str| format!("\"{}\"", t.replace('"', "\"\""));
        let mut s = format!(
            "section,row,status,{}\n",
            self.columns
                .iter()
                .map(|c| q(c))
                .collect::<Vec<_>>()
                .join(",")
        );
        for sec in &self.sections {
            for row in &sec.rows {
                let status = match &row.status {
                    Status::Computed => "computed".to_string(),
                    Status::NotInBuild(_) => "not_in_build".to_string(),
                    Status::Unavailable(why) => format!("unavailable: {why}"),
                    Status::Paper => "paper".to_string(),
                };
                let cells: Vec<String> = (0..self.columns.len())
                    .map(|k| match (&row.status, row.cells.get(k)) {
                        (Status::Computed | Status::Paper, Some(Cell::Number(v))) => {
                            format!("{v}")
                        }
                        (Status::Computed | Status::Paper, Some(Cell::Text(t))) => q(t),
                        _ => String::new(),
                    })
                    .collect();
                s += &format!(
                    "{},{},{},{}\n",
                    q(&sec.heading),
                    q(&row.label),
                    q(&status),
                    cells.join(",")
                );
            }
        }
        s
    }

    /// JSON of the whole table.
    pub fn json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self)
            .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
        s.push('\n');
        s
    }
}
