//! The JSON Schemas in `schemas/` that are generated from our types, so
//! that a file and the type that writes it cannot drift apart. A test keeps
//! the committed files equal to these; `RDB_WRITE_SCHEMAS=1 cargo test -p
//! rdb-core` writes them anew.

use schemars::JsonSchema;

use crate::fold::FoldFile;
use crate::{MetricsMessage, Prediction};

/// Each generated schema: its file name in `schemas/` and its text.
pub fn generated() -> Vec<(&'static str, String)> {
    vec![
        ("rdb.Fold.json", text::<FoldFile>()),
        ("rdb.Prediction.json", text::<Prediction>()),
        ("rdb.Metrics.json", text::<MetricsMessage>()),
        ("rdb.Plan.json", text::<crate::plan::Plan>()),
    ]
}

fn text<T: JsonSchema>() -> String {
    let schema = schemars::schema_for!(T);
    let mut text = serde_json::to_string_pretty(&schema).unwrap_or_default();
    text.push('\n');
    text
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    #[test]
    fn the_committed_schemas_are_the_generated_ones() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../schemas");
        let write = std::env::var_os("RDB_WRITE_SCHEMAS").is_some();
        for (name, schema) in generated() {
            let path = dir.join(name);
            if write {
                std::fs::write(&path, &schema).unwrap();
            }
            let committed = std::fs::read_to_string(&path).unwrap_or_default();
            assert!(
                committed == schema,
                "{} is not the schema its type generates: run RDB_WRITE_SCHEMAS=1 cargo test -p rdb-core",
                path.display()
            );
        }
    }

    #[test]
    fn the_schemas_name_their_messages_and_every_protocol() {
        for (name, schema) in generated() {
            let value: serde_json::Value = serde_json::from_str(&schema).unwrap();
            let title = value["title"].as_str().unwrap_or_default();
            assert_eq!(format!("{title}.json"), name);
            for p in crate::Protocol::ALL {
                if !["rdb.Fold.json", "rdb.Plan.json"].contains(&name) {
                    assert!(schema.contains(&format!("\"{p}\"")), "{name} lacks {p}");
                }
            }
        }
    }
}
