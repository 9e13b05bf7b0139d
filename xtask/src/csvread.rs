//! The one CSV reader of `plot`, `table` and `figures`: a run's `metrics.csv` (a header line,
//! then one row per evaluation) through the `csv` crate. Errors name the file, and the row and
//! column of a bad value.

use crate::plot::PlotError;
use std::path::{Path, PathBuf};

/// A CSV file read whole: its header and its rows of fields.
#[derive(Clone, Debug, PartialEq)]
pub struct CsvFile {
    pub path: PathBuf,
    pub header: Vec<String>,
    /// The rows after the header; a row may have fewer fields than the header (a line being
    /// appended while this reads), a missing field reads as empty.
    pub rows: Vec<csv::StringRecord>,
}

impl CsvFile {
    /// Read and parse `path`.
    pub fn read(path: &Path) -> Result<CsvFile, PlotError> {
        let text = std::fs::read_to_string(path).map_err(|source| PlotError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        CsvFile::parse(path, &text)
    }

    /// Parse `text`, the contents of `path` (which names the file in errors).
    pub fn parse(path: &Path, text: &str) -> Result<CsvFile, PlotError> {
        let mut records = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .from_reader(text.as_bytes())
            .into_records();
        let bad = |e: csv::Error| PlotError::Csv {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let header = match records.next() {
            Some(r) => r.map_err(bad)?.iter().map(String::from).collect(),
            None => Vec::new(),
        };
        let rows = records.collect::<Result<_, _>>().map_err(bad)?;
        Ok(CsvFile {
            path: path.to_path_buf(),
            header,
            rows,
        })
    }

    /// An error about this file.
    pub fn error(&self, message: String) -> PlotError {
        PlotError::Csv {
            path: self.path.clone(),
            message,
        }
    }

    /// The index of column `name`.
    pub fn column(&self, name: &str) -> Result<usize, PlotError> {
        self.header.iter().position(|h| h == name).ok_or_else(|| {
            self.error(format!(
                "no `{name}` column (header: {})",
                self.header.join(",")
            ))
        })
    }

    /// Field `col` of row `row` (0-based, after the header); empty where the row is short.
    pub fn field(&self, row: usize, col: usize) -> &str {
        self.rows
            .get(row)
            .and_then(|r| r.get(col))
            .unwrap_or_default()
    }

    /// Field `col` of row `row` as a finite number; the error names the row (1-based, after
    /// the header), the column and the value.
    pub fn finite(&self, row: usize, col: usize) -> Result<f64, PlotError> {
        let s = self.field(row, col);
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| {
                self.error(format!(
                    "row {}: column {} is `{s}`",
                    row + 1,
                    self.header.get(col).map_or("?", String::as_str)
                ))
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_rows_and_errors() {
        let p = Path::new("runs/x/metrics.csv");
        let t = CsvFile::parse(p, "env_step,eval_return_mean\r\n0,1.5\r\n10,NaN\r\n20").unwrap();
        assert_eq!(t.header, ["env_step", "eval_return_mean"]);
        assert_eq!(t.rows.len(), 3);
        let y = t.column("eval_return_mean").unwrap();
        assert_eq!(t.finite(0, y).unwrap(), 1.5);
        let e = t.finite(1, y).unwrap_err().to_string();
        assert!(
            e.contains("runs/x/metrics.csv")
                && e.contains("row 2: column eval_return_mean is `NaN`"),
            "{e}"
        );
        // A short (torn) last row: the missing field is empty.
        assert_eq!(t.field(2, y), "");
        assert!(t.finite(2, y).unwrap_err().to_string().contains("row 3"));
        let e = t.column("update").unwrap_err().to_string();
        assert!(
            e.contains("no `update` column (header: env_step,eval_return_mean)"),
            "{e}"
        );
        let empty = CsvFile::parse(p, "").unwrap();
        assert!(empty.header.is_empty() && empty.rows.is_empty());
        assert!(matches!(
            CsvFile::read(Path::new("/no/such/metrics.csv")),
            Err(PlotError::Io { .. })
        ));
    }
}
