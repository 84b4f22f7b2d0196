//! The sweep's table: one row per run, written as CSV and as Parquet (plain, uncompressed
//! columns: readable by pandas, polars, DuckDB and Spark as they are).

use std::fs;
use std::path::Path;
use std::sync::Arc;

use parquet::basic::{ConvertedType, Repetition, Type as PhysicalType};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;

use reasonable_format::sweep::{InputValue, SweepRow as Row};

/// A typed column; `None` is a missing value (empty in CSV, null in Parquet).
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Column {
    Int(Vec<Option<i64>>),
    Float(Vec<Option<f64>>),
    Bool(Vec<Option<bool>>),
    Text(Vec<Option<String>>),
}

/// Named columns of equal length.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Table {
    pub columns: Vec<(String, Column)>,
    pub rows: usize,
}

impl Table {
    /// The rows (sorted by run) as columns: the fixed ones, each swept key, `min_score.<name>`
    /// for every stakeholder seen, in the order first seen.
    pub(crate) fn of(rows: &[Row], keys: &[String]) -> Table {
        let int = |f: &dyn Fn(&Row) -> u64| {
            Column::Int(rows.iter().map(|r| i64::try_from(f(r)).ok()).collect())
        };
        let float = |f: &dyn Fn(&Row) -> Option<f64>| Column::Float(rows.iter().map(f).collect());
        let boolean =
            |f: &dyn Fn(&Row) -> bool| Column::Bool(rows.iter().map(|r| Some(f(r))).collect());
        let text = |f: &dyn Fn(&Row) -> Option<String>| Column::Text(rows.iter().map(f).collect());
        let mut columns = vec![
            ("run".to_owned(), int(&|r| r.run)),
            ("point".to_owned(), int(&|r| r.point)),
            ("mode".to_owned(), text(&|r| Some(r.mode.clone()))),
            ("repetition".to_owned(), int(&|r| r.repetition)),
            ("seed".to_owned(), int(&|r| r.seed)),
            (
                "noise_seed".to_owned(),
                Column::Int(
                    rows.iter()
                        .map(|r| r.noise_seed.and_then(|s| i64::try_from(s).ok()))
                        .collect(),
                ),
            ),
        ];
        for key in keys {
            let values: Vec<Option<&InputValue>> = rows
                .iter()
                .map(|r| r.inputs.iter().find(|(k, _)| k == key).map(|(_, v)| v))
                .collect();
            let column = if values
                .iter()
                .flatten()
                .all(|v| matches!(v, InputValue::Number(_)))
            {
                Column::Float(
                    values
                        .iter()
                        .map(|v| match v {
                            Some(InputValue::Number(f)) => Some(*f),
                            _ => None,
                        })
                        .collect(),
                )
            } else if values
                .iter()
                .flatten()
                .all(|v| matches!(v, InputValue::Bool(_)))
            {
                Column::Bool(
                    values
                        .iter()
                        .map(|v| match v {
                            Some(InputValue::Bool(b)) => Some(*b),
                            _ => None,
                        })
                        .collect(),
                )
            } else {
                Column::Text(
                    values
                        .iter()
                        .map(|v| {
                            v.map(|v| match v {
                                InputValue::Number(f) => format!("{f}"),
                                InputValue::Bool(b) => b.to_string(),
                                InputValue::Text(s) => s.clone(),
                            })
                        })
                        .collect(),
                )
            };
            columns.push((key.clone(), column));
        }
        columns.extend([
            ("end".to_owned(), text(&|r| Some(r.end.clone()))),
            ("reached_goal".to_owned(), boolean(&|r| r.reached_goal)),
            ("time_to_goal_s".to_owned(), float(&|r| r.time_to_goal_s)),
            ("collision".to_owned(), boolean(&|r| r.collision)),
            ("off_road".to_owned(), boolean(&|r| r.off_road)),
            ("simulated_s".to_owned(), float(&|r| Some(r.simulated_s))),
            ("replans".to_owned(), int(&|r| r.replans)),
            (
                "first_replan_stakeholder".to_owned(),
                text(&|r| r.first_replan_stakeholder.clone()),
            ),
            (
                "first_replan_t_s".to_owned(),
                float(&|r| r.first_replan_t_s),
            ),
        ]);
        let mut names: Vec<&str> = Vec::new();
        for r in rows {
            for (name, _) in &r.min_score {
                if !names.contains(&name.as_str()) {
                    names.push(name);
                }
            }
        }
        for name in names {
            columns.push((
                format!("min_score.{name}"),
                float(&|r| {
                    r.min_score
                        .iter()
                        .find(|(n, _)| n == name)
                        .and_then(|(_, v)| *v)
                }),
            ));
        }
        columns.extend([
            ("min_clearance_m".to_owned(), float(&|r| r.min_clearance_m)),
            (
                "min_clearance_agent".to_owned(),
                text(&|r| r.min_clearance_agent.clone()),
            ),
            (
                "max_oncoming_intrusion_m".to_owned(),
                float(&|r| Some(r.max_oncoming_intrusion_m)),
            ),
            ("wall_s".to_owned(), float(&|r| Some(r.wall_s))),
        ]);
        Table {
            columns,
            rows: rows.len(),
        }
    }

    pub(crate) fn to_csv(&self) -> Result<Vec<u8>, String> {
        let mut w = csv::Writer::from_writer(Vec::new());
        let e = |e: csv::Error| e.to_string();
        w.write_record(self.columns.iter().map(|(n, _)| n.as_str()))
            .map_err(e)?;
        for i in 0..self.rows {
            let record: Vec<String> = self
                .columns
                .iter()
                .map(|(_, c)| match c {
                    Column::Int(v) => v[i].map(|x| x.to_string()),
                    Column::Float(v) => v[i].map(|x| format!("{x}")),
                    Column::Bool(v) => v[i].map(|x| x.to_string()),
                    Column::Text(v) => v[i].clone(),
                })
                .map(Option::unwrap_or_default)
                .collect();
            w.write_record(&record).map_err(e)?;
        }
        w.into_inner().map_err(|e| e.to_string())
    }

    /// One row group, every column optional (null where the CSV is empty).
    pub(crate) fn to_parquet(&self, path: &Path) -> Result<(), String> {
        let e = |e: parquet::errors::ParquetError| format!("`{}`: {e}", path.display());
        let mut fields = Vec::new();
        for (name, column) in &self.columns {
            let (physical, converted) = match column {
                Column::Int(_) => (PhysicalType::INT64, ConvertedType::NONE),
                Column::Float(_) => (PhysicalType::DOUBLE, ConvertedType::NONE),
                Column::Bool(_) => (PhysicalType::BOOLEAN, ConvertedType::NONE),
                Column::Text(_) => (PhysicalType::BYTE_ARRAY, ConvertedType::UTF8),
            };
            fields.push(Arc::new(
                Type::primitive_type_builder(name, physical)
                    .with_repetition(Repetition::OPTIONAL)
                    .with_converted_type(converted)
                    .build()
                    .map_err(e)?,
            ));
        }
        let schema = Arc::new(
            Type::group_type_builder("runs")
                .with_fields(fields)
                .build()
                .map_err(e)?,
        );
        let props = Arc::new(
            WriterProperties::builder()
                .set_created_by(format!("reasonable {}", env!("CARGO_PKG_VERSION")))
                .build(),
        );
        let tmp = path.with_extension("parquet.tmp");
        let file = fs::File::create(&tmp).map_err(|x| format!("`{}`: {x}", tmp.display()))?;
        let mut writer = SerializedFileWriter::new(file, schema, props).map_err(e)?;
        let mut group = writer.next_row_group().map_err(e)?;
        for (_, column) in &self.columns {
            let Some(mut w) = group.next_column().map_err(e)? else {
                return Err(format!(
                    "`{}`: fewer columns than the schema",
                    path.display()
                ));
            };
            fn levels<T>(v: &[Option<T>]) -> Vec<i16> {
                v.iter().map(|x| i16::from(x.is_some())).collect()
            }
            match column {
                Column::Int(v) => {
                    let values: Vec<i64> = v.iter().flatten().copied().collect();
                    w.typed::<Int64Type>()
                        .write_batch(&values, Some(&levels(v)), None)
                        .map_err(e)?;
                }
                Column::Float(v) => {
                    let values: Vec<f64> = v.iter().flatten().copied().collect();
                    w.typed::<DoubleType>()
                        .write_batch(&values, Some(&levels(v)), None)
                        .map_err(e)?;
                }
                Column::Bool(v) => {
                    let values: Vec<bool> = v.iter().flatten().copied().collect();
                    w.typed::<BoolType>()
                        .write_batch(&values, Some(&levels(v)), None)
                        .map_err(e)?;
                }
                Column::Text(v) => {
                    let values: Vec<ByteArray> = v
                        .iter()
                        .flatten()
                        .map(|s| ByteArray::from(s.as_str()))
                        .collect();
                    w.typed::<ByteArrayType>()
                        .write_batch(&values, Some(&levels(v)), None)
                        .map_err(e)?;
                }
            }
            w.close().map_err(e)?;
        }
        group.close().map_err(e)?;
        writer.close().map_err(e)?;
        fs::rename(&tmp, path).map_err(|x| format!("`{}`: {x}", path.display()))
    }
}
