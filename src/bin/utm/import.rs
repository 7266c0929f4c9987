//! `utm import IN.pt -o OUT.safetensors`: a PyTorch checkpoint as training wrote it (YOLOv5 or
//! UTM `best.pt`/`last.pt`, or a bare `state_dict` with `--config`) turned into the safetensors
//! checkpoint of docs/model.md section 1, checked by loading it before it is written.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use utm::checkpoint::torch::{self, Imported};
use utm::checkpoint::{serialize, Checkpoint};
use utm::model::Model;

#[derive(Args)]
pub struct ImportArgs {
    /// The `.pt` file (`runs/train/NAME/weights/best.pt`, `yolov5n.pt`, a saved state_dict).
    input: PathBuf,
    /// Where to write the safetensors checkpoint.
    #[arg(short, long)]
    output: PathBuf,
    /// The model yaml (e.g. `models/yolov5n.yaml`) for a file that holds only a state_dict; it
    /// replaces the model's own for a full checkpoint.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Set a metadata entry, e.g. `--meta imgsz=320`; a UTM state_dict needs `fusion_method`,
    /// `dropout_rate`, `dropout_on_layer` (`[3, 4]`) and `dropout_T` this way. Repeatable.
    #[arg(long, value_name = "KEY=VALUE")]
    meta: Vec<String>,
}

/// The metadata a UTM checkpoint needs beyond a plain detector's.
const UTM_KEYS: [&str; 4] = ["fusion_method", "dropout_rate", "dropout_on_layer", "dropout_T"];

pub fn run(a: ImportArgs) -> Result<()> {
    let bytes = std::fs::read(&a.input).with_context(|| format!("{}", a.input.display()))?;
    if !torch::is_torch_file(&bytes) {
        bail!("{}: not a PyTorch .pt file (torch.save writes a zip archive); a .safetensors checkpoint needs no import", a.input.display());
    }
    let config = a.config.as_deref().map(read_config).transpose()?;
    let mut imported = torch::read(&bytes, config.as_ref()).map_err(|error| utm::UtmError::Torch { path: Some(a.input.display().to_string()), error })?;
    for kv in &a.meta {
        let Some((k, v)) = kv.split_once('=') else { bail!("--meta `{kv}` is not KEY=VALUE") };
        imported.metadata.insert(k.trim().to_string(), v.trim().to_string());
    }
    let is_utm = imported.tensors.iter().any(|t| t.name.starts_with("aux_encoder."));
    let missing: Vec<&str> = UTM_KEYS.iter().copied().filter(|k| !imported.metadata.contains_key(*k)).collect();
    if is_utm && !missing.is_empty() {
        bail!("{}: a UTM state_dict (aux_encoder.* keys) needs {}, given as --meta KEY=VALUE", a.input.display(), missing.join(", "));
    }
    let out = serialize(&imported.tensors, Some(imported.metadata.clone()))?;
    // What is written must load: the architecture, fusion and every tensor's shape are checked here.
    let model = Model::load(&Checkpoint::from_bytes(&out)?).with_context(|| format!("{}: the engine cannot run this model", a.input.display()))?;
    std::fs::write(&a.output, &out).with_context(|| format!("writing {}", a.output.display()))?;
    print_summary(&a.input, &a.output, &imported, &model);
    Ok(())
}

fn read_config(path: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    utm::yaml::to_json(&text).map_err(|e| anyhow::anyhow!("{}: not a model yaml: {e}", path.display()))
}

fn print_summary(input: &Path, output: &Path, imported: &Imported, model: &Model) {
    let class = imported.class.as_deref().unwrap_or("a state_dict");
    let epoch = match imported.epoch {
        Some(e) if e >= 0 => format!(", epoch {e}"),
        Some(_) => ", a finished run (epoch -1)".to_string(),
        None => String::new(),
    };
    println!("read {}: {class}{epoch}, weights from '{}'", input.display(), imported.source.name());
    let names = model.names.iter().take(5).cloned().collect::<Vec<_>>().join(", ");
    let more = if model.names.len() > 5 { ", ..." } else { "" };
    match &model.utm {
        Some(u) => println!(
            "  UTM, fusion {} ({}), {} ({names}{more}), MC dropout p {} on layers {:?}, T {}",
            u.fusion_method,
            u.fusion.label(),
            classes(model.config.nc),
            u.dropout_rate,
            u.dropout_layers,
            u.dropout_t
        ),
        None => println!("  plain YOLOv5 detector, {} ({names}{more})", classes(model.config.nc)),
    }
    let mut dtypes: HashMap<String, usize> = HashMap::new();
    for t in &imported.tensors {
        *dtypes.entry(format!("{:?}", t.dtype)).or_default() += 1;
    }
    let mut dtypes: Vec<String> = dtypes.into_iter().map(|(d, n)| format!("{n} {d}")).collect();
    dtypes.sort();
    println!("  {} tensors ({}), {} parameters with BatchNorm folded", imported.tensors.len(), dtypes.join(", "), model.param_count());
    println!("wrote {}", output.display());
}

fn classes(n: usize) -> String {
    if n == 1 {
        "1 class".into()
    } else {
        format!("{n} classes")
    }
}
