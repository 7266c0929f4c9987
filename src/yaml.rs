//! YAML documents (YOLOv5's model and data files) read as JSON values, the form the rest of the
//! library reads configuration in. Mapping keys keep their order; integer keys (`names: {0: person}`)
//! become strings, as Python's `json.dumps` writes them.

use serde_json::{Map, Number, Value};
use yaml_rust2::{Yaml, YamlLoader};

/// The first document of `text` as JSON, or why it cannot be read.
pub fn to_json(text: &str) -> Result<Value, String> {
    let docs = YamlLoader::load_from_str(text).map_err(|e| e.to_string())?;
    match docs.into_iter().next() {
        Some(doc) => convert(doc, 0),
        None => Err("the file holds no YAML document".into()),
    }
}

fn convert(y: Yaml, depth: usize) -> Result<Value, String> {
    if depth > 64 {
        return Err("nested too deeply".into());
    }
    Ok(match y {
        Yaml::Null => Value::Null,
        Yaml::Boolean(b) => Value::Bool(b),
        Yaml::Integer(i) => Value::Number(i.into()),
        Yaml::Real(text) => match text.parse::<f64>().ok().and_then(Number::from_f64) {
            Some(n) => Value::Number(n),
            None => Value::String(text),
        },
        Yaml::String(s) => Value::String(s),
        Yaml::Array(items) => Value::Array(items.into_iter().map(|i| convert(i, depth + 1)).collect::<Result<_, _>>()?),
        Yaml::Hash(map) => {
            let mut out = Map::new();
            for (k, v) in map {
                let key = match k {
                    Yaml::String(s) => s,
                    Yaml::Integer(i) => i.to_string(),
                    Yaml::Boolean(b) => b.to_string(),
                    Yaml::Real(r) => r,
                    other => return Err(format!("a mapping key that is not text or a number ({other:?})")),
                };
                out.insert(key, convert(v, depth + 1)?);
            }
            Value::Object(out)
        }
        Yaml::Alias(_) => return Err("aliases (*name) are not supported".into()),
        Yaml::BadValue => return Err("a value that is not valid YAML".into()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_a_yolov5_model_yaml() {
        let text = "nc: 80  # classes\ndepth_multiple: 0.33\nanchors:\n  - [10,13, 16,30]\nbackbone:\n  [[-1, 1, Conv, [64, 6, 2, 2]],\n   [-1, 1, nn.Upsample, [None, 2, 'nearest']]]\nnames: {0: person, 1: car}\n";
        let v = to_json(text).unwrap();
        assert_eq!(v["nc"], 80);
        assert_eq!(v["depth_multiple"], 0.33);
        assert_eq!(v["anchors"][0][3], 30);
        assert_eq!(v["backbone"][0][2], "Conv");
        assert_eq!(v["backbone"][1][3][0], "None");
        assert_eq!(v["names"]["1"], "car");
    }

    #[test]
    fn refuses_what_is_not_yaml() {
        assert!(to_json("a: [1, 2").is_err());
        assert!(to_json("").is_err());
    }
}
