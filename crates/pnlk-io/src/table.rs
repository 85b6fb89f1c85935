//! Rows as CSV: a header from the row type's field names, one line per row (csv + serde).

/// Serialises `rows` as CSV with a header line.
pub fn csv_bytes<T: serde::Serialize>(
    rows: impl IntoIterator<Item = T>,
) -> Result<Vec<u8>, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    w.into_inner().map_err(|e| e.into_error().into())
}

#[cfg(test)]
mod tests {
    #[derive(serde::Serialize)]
    struct Row<'a> {
        name: &'a str,
        value: f64,
    }

    #[test]
    fn a_header_and_quoted_fields() {
        let rows = [
            Row {
                name: "a, b",
                value: 1.5,
            },
            Row {
                name: "c",
                value: -2.0,
            },
        ];
        let s = String::from_utf8(super::csv_bytes(&rows).unwrap()).unwrap();
        assert_eq!(s, "name,value\n\"a, b\",1.5\nc,-2.0\n");
    }
}
