//! The reports' tables: rows of a type described once as columns (a header and how a cell
//! reads), written as CSV or as a Markdown table.

/// One column: its header, its alignment in Markdown, and the text of a row's cell.
#[derive(Debug, Clone, Copy)]
pub struct Column<T> {
    pub header: &'static str,
    /// Right-aligned in Markdown (`---:`); CSV ignores it.
    pub right: bool,
    pub cell: fn(&T) -> String,
}

impl<T> Column<T> {
    pub const fn new(header: &'static str, cell: fn(&T) -> String) -> Self {
        Self { header, right: false, cell }
    }

    /// A right-aligned (numeric) column.
    pub const fn right(header: &'static str, cell: fn(&T) -> String) -> Self {
        Self { header, right: true, cell }
    }
}

/// The CSV text: a header line, then one line per row; cells are written as given (a cell that
/// may hold a comma quotes itself).
pub fn csv<T>(columns: &[Column<T>], rows: &[T]) -> String {
    let mut out = join(columns.iter().map(|column| column.header.to_string()), ",");
    out.push('\n');
    for row in rows {
        out.push_str(&join(columns.iter().map(|column| (column.cell)(row)), ","));
        out.push('\n');
    }
    out
}

/// A Markdown table: the header, the alignment line, then one line per row.
pub fn markdown<T>(columns: &[Column<T>], rows: &[T]) -> String {
    let line = |cells: Vec<String>| format!("| {} |\n", cells.join(" | "));
    let mut out = line(columns.iter().map(|column| column.header.to_string()).collect());
    out.push('|');
    for column in columns {
        out.push_str(if column.right { "---:|" } else { "---|" });
    }
    out.push('\n');
    for row in rows {
        out.push_str(&line(columns.iter().map(|column| (column.cell)(row)).collect()));
    }
    out
}

fn join(cells: impl Iterator<Item = String>, separator: &str) -> String {
    cells.collect::<Vec<_>>().join(separator)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_write_headers_alignment_and_cells() {
        let columns = [
            Column::new("name", |row: &(&str, f64)| row.0.to_string()),
            Column::right("x", |row| format!("{:.1}", row.1)),
        ];
        let rows = [("a", 1.0), ("b", 2.5)];
        assert_eq!(csv(&columns, &rows), "name,x\na,1.0\nb,2.5\n");
        assert_eq!(markdown(&columns, &rows), "| name | x |\n|---|---:|\n| a | 1.0 |\n| b | 2.5 |\n");
    }
}
