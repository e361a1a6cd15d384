//! A job's CSV tables (`forces.csv`, an ensemble's mean `forces.csv`,
//! `breaks.csv`) as Parquet files, for `?format=parquet`.
//!
//! The file is made from the CSV text itself, so the two can never disagree:
//! same column names (SI units in them), same rows, and the floats are the
//! shortest round-trip decimals of the CSV read back, i.e. the same f64 bits.
//! Written with the `parquet` crate's low-level column writer (no arrow): one
//! row group, PLAIN encoding, no dictionary, uncompressed; each column is
//! REQUIRED and UTF8, INT64 or DOUBLE by its name ([`kind_of`]).
use parquet::basic::{Compression, Encoding};
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;
use std::sync::Arc;

/// The media type of a Parquet file.
pub const CONTENT_TYPE: &str = "application/vnd.apache.parquet";

/// The physical type of a column.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    Utf8,
    Int64,
    Double,
}

/// A column's type from its name: names and labels are text, counts and
/// particle indices integers, every other (SI) quantity a double.
pub fn kind_of(name: &str) -> Kind {
    match name {
        "tool" | "mode" => Kind::Utf8,
        "particle_i" | "particle_j" | "n" | "step" | "cutter" => Kind::Int64,
        _ => Kind::Double,
    }
}

/// The values of one column.
enum Values {
    Utf8(Vec<ByteArray>),
    Int64(Vec<i64>),
    Double(Vec<f64>),
}

impl Values {
    fn new(kind: Kind) -> Values {
        match kind {
            Kind::Utf8 => Values::Utf8(Vec::new()),
            Kind::Int64 => Values::Int64(Vec::new()),
            Kind::Double => Values::Double(Vec::new()),
        }
    }

    fn push(&mut self, field: &str) -> Result<(), String> {
        match self {
            Values::Utf8(v) => v.push(ByteArray::from(field)),
            Values::Int64(v) => v.push(field.parse().map_err(|e| format!("{field:?}: {e}"))?),
            Values::Double(v) => v.push(field.parse().map_err(|e| format!("{field:?}: {e}"))?),
        }
        Ok(())
    }
}

/// The records of RFC 4180 text (quoted fields may hold commas, doubled
/// quotes and line breaks), each a list of fields.
pub fn csv_records(text: &str) -> Result<Vec<Vec<String>>, String> {
    let mut records = Vec::new();
    let (mut record, mut field) = (Vec::new(), String::new());
    let mut chars = text.chars().peekable();
    let mut quoted = false;
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                field.push('"');
                chars.next();
            }
            (true, '"') => quoted = false,
            (true, c) => field.push(c),
            (false, '"') if field.is_empty() => quoted = true,
            (false, ',') => record.push(std::mem::take(&mut field)),
            (false, '\n') => {
                record.push(std::mem::take(&mut field));
                records.push(std::mem::take(&mut record));
            }
            (false, '\r') if chars.peek() == Some(&'\n') => {}
            (false, c) => field.push(c),
        }
    }
    if quoted {
        return Err("unterminated quoted field".into());
    }
    if !field.is_empty() || !record.is_empty() {
        record.push(field);
        records.push(record);
    }
    Ok(records)
}

/// The Parquet file of a CSV table (header line first) named `table`.
pub fn from_csv(table: &str, text: &str) -> Result<Vec<u8>, String> {
    let records = csv_records(text)?;
    let Some((header, rows)) = records.split_first() else {
        return Err("a CSV table without a header".into());
    };
    let kinds: Vec<Kind> = header.iter().map(|n| kind_of(n)).collect();
    let mut columns: Vec<Values> = kinds.iter().map(|k| Values::new(*k)).collect();
    for (r, row) in rows.iter().enumerate() {
        if row.len() != header.len() {
            return Err(format!(
                "row {}: {} fields, the header has {}",
                r + 1,
                row.len(),
                header.len()
            ));
        }
        for (c, field) in row.iter().enumerate() {
            columns[c]
                .push(field)
                .map_err(|e| format!("row {}, column {}: {e}", r + 1, header[c]))?;
        }
    }
    write(table, header, &kinds, &columns).map_err(|e| e.to_string())
}

fn schema(table: &str, names: &[String], kinds: &[Kind]) -> parquet::errors::Result<Type> {
    use parquet::basic::{LogicalType, Repetition, Type as Physical};
    let fields = names
        .iter()
        .zip(kinds)
        .map(|(name, kind)| {
            let (physical, logical) = match kind {
                Kind::Utf8 => (Physical::BYTE_ARRAY, Some(LogicalType::String)),
                Kind::Int64 => (Physical::INT64, None),
                Kind::Double => (Physical::DOUBLE, None),
            };
            Type::primitive_type_builder(name, physical)
                .with_repetition(Repetition::REQUIRED)
                .with_logical_type(logical)
                .build()
                .map(Arc::new)
        })
        .collect::<parquet::errors::Result<Vec<_>>>()?;
    Type::group_type_builder(table).with_fields(fields).build()
}

fn write(
    table: &str,
    names: &[String],
    kinds: &[Kind],
    columns: &[Values],
) -> parquet::errors::Result<Vec<u8>> {
    let props = WriterProperties::builder()
        .set_compression(Compression::UNCOMPRESSED)
        .set_dictionary_enabled(false)
        .set_encoding(Encoding::PLAIN)
        .set_max_row_group_row_count(None)
        .build();
    let schema = Arc::new(schema(table, names, kinds)?);
    let mut out = Vec::new();
    let mut file = SerializedFileWriter::new(&mut out, schema, Arc::new(props))?;
    let mut group = file.next_row_group()?;
    for values in columns {
        let Some(mut col) = group.next_column()? else {
            break;
        };
        match values {
            Values::Utf8(v) => col.typed::<ByteArrayType>().write_batch(v, None, None)?,
            Values::Int64(v) => col.typed::<Int64Type>().write_batch(v, None, None)?,
            Values::Double(v) => col.typed::<DoubleType>().write_batch(v, None, None)?,
        };
        col.close()?;
    }
    group.close()?;
    file.close()?;
    Ok(out)
}

#[cfg(test)]
pub mod tests {
    use super::*;
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::{Field, Row};

    /// Every row of a Parquet file, as its fields.
    pub fn read_back(bytes: Vec<u8>) -> (Vec<String>, Vec<Vec<Field>>) {
        let reader = SerializedFileReader::new(axum::body::Bytes::from(bytes)).unwrap();
        let meta = reader.metadata();
        assert_eq!(meta.num_row_groups(), 1, "one row group");
        let names = meta
            .file_metadata()
            .schema_descr()
            .columns()
            .iter()
            .map(|c| c.name().to_string())
            .collect();
        let rows = reader
            .get_row_iter(None)
            .unwrap()
            .map(|r: parquet::errors::Result<Row>| {
                r.unwrap()
                    .get_column_iter()
                    .map(|(_, f)| f.clone())
                    .collect()
            })
            .collect();
        (names, rows)
    }

    /// Compare a Parquet file with the CSV it was made from, value by value
    /// (f64 bit for bit).
    pub fn assert_same_table(csv: &str, parquet: Vec<u8>) {
        let records = csv_records(csv).unwrap();
        let (names, rows) = read_back(parquet);
        assert_eq!(names, records[0], "column names");
        assert_eq!(rows.len(), records.len() - 1, "row count");
        for (r, (row, want)) in rows.iter().zip(&records[1..]).enumerate() {
            for ((field, text), name) in row.iter().zip(want).zip(&names) {
                match (kind_of(name), field) {
                    (Kind::Utf8, Field::Str(s)) => assert_eq!(s, text, "row {r} {name}"),
                    (Kind::Int64, Field::Long(v)) => {
                        assert_eq!(*v, text.parse::<i64>().unwrap(), "row {r} {name}")
                    }
                    (Kind::Double, Field::Double(v)) => assert_eq!(
                        v.to_bits(),
                        text.parse::<f64>().unwrap().to_bits(),
                        "row {r} {name}"
                    ),
                    (k, f) => panic!("row {r} {name}: {k:?} column holds {f:?}"),
                }
            }
        }
    }

    #[test]
    fn a_table_with_quoted_names_reads_back_value_for_value() {
        let csv = "time_s,tool,fx_n,n\n\
                   1e-7,disc,-0.1,3\n\
                   2.5e-7,\"a, \"\"quoted\"\"\nname\",1.7976931348623157e308,-4\n\
                   3e-7,disc,5e-324,0\n";
        let records = csv_records(csv).unwrap();
        assert_eq!(records.len(), 4);
        assert_eq!(records[2][1], "a, \"quoted\"\nname");
        assert_same_table(csv, from_csv("forces", csv).unwrap());
        let (_, rows) = read_back(from_csv("forces", csv).unwrap());
        // Not only equal to itself: the file holds what the CSV says.
        assert_eq!(rows[2][2], Field::Double(5e-324));
        assert_eq!(rows[1][3], Field::Long(-4));
    }

    #[test]
    fn a_header_alone_is_an_empty_table_and_bad_numbers_are_named() {
        let (names, rows) = read_back(from_csv("breaks", "time_s,mode\n").unwrap());
        assert_eq!(names, ["time_s", "mode"]);
        assert!(rows.is_empty());
        let e = from_csv("forces", "time_s,tool\nx,disc\n").unwrap_err();
        assert!(e.contains("row 1, column time_s"), "{e}");
        let e = from_csv("forces", "time_s,tool\n1\n").unwrap_err();
        assert!(e.contains("1 fields, the header has 2"), "{e}");
    }
}
