//! PyTorch `.pt` checkpoints read without torch: the files the paper's training and YOLOv5 write
//! import to the expected safetensors tensor for tensor, run as their imports do everywhere a
//! checkpoint is taken, and every damaged or unsupported file is one clear error.

mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use common::pt;
use safetensors::{Dtype, SafeTensors};
use utm::checkpoint::torch::{self, Source, TorchError};
use utm::checkpoint::{Checkpoint, RawTensor};
use utm::UtmError;

fn reference(name: &str) -> Option<PathBuf> {
    let p = common::fixtures()?.join("reference").join(name);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipping: fixture reference/{name} is absent");
        None
    }
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("utm-torch-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A tensor's dtype, shape and bytes.
type Stored = (Dtype, Vec<usize>, Vec<u8>);

/// Every tensor of a safetensors file by name, and its metadata.
fn read_safetensors(bytes: &[u8]) -> (HashMap<String, Stored>, HashMap<String, String>) {
    let (_, header) = SafeTensors::read_metadata(bytes).unwrap();
    let st = SafeTensors::deserialize(bytes).unwrap();
    let tensors = st.iter().map(|(n, v)| (n.to_string(), (v.dtype(), v.shape().to_vec(), v.data().to_vec()))).collect();
    (tensors, header.metadata().clone().unwrap_or_default())
}

/// The imported tensors equal the expected file's, name for name, dtype, shape and bytes.
fn assert_same_tensors(got: &[RawTensor], want: &HashMap<String, (Dtype, Vec<usize>, Vec<u8>)>) {
    assert_eq!(got.len(), want.len(), "tensor count");
    for t in got {
        let (dtype, shape, bytes) = want.get(&t.name).unwrap_or_else(|| panic!("`{}` is not in the expected file", t.name));
        assert_eq!((&t.dtype, &t.shape), (dtype, shape), "{}", t.name);
        assert!(&t.bytes == bytes, "{}: bytes differ", t.name);
    }
}

fn parsed(meta: &HashMap<String, String>, key: &str) -> serde_json::Value {
    let v = meta.get(key).unwrap_or_else(|| panic!("metadata `{key}` missing"));
    serde_json::from_str(v).unwrap_or_else(|_| serde_json::Value::String(v.clone()))
}

#[test]
fn the_papers_training_checkpoint_imports_to_the_expected_file() {
    let (Some(pt), Some(expected)) = (reference("utm-ugf-n.pt"), reference("utm-ugf-n.expected.safetensors")) else { return };
    let imported = torch::read(&std::fs::read(pt).unwrap(), None).unwrap();
    assert_eq!(imported.source, Source::Ema, "'ema' is present and not None");
    assert_eq!(imported.epoch, Some(99));
    assert_eq!(imported.class.as_deref(), Some("models.yolo_fusionc.DetectionModel"));
    let (want, want_meta) = read_safetensors(&std::fs::read(expected).unwrap());
    assert_same_tensors(&imported.tensors, &want);
    let mut keys: Vec<_> = imported.metadata.keys().collect();
    let mut want_keys: Vec<_> = want_meta.keys().collect();
    keys.sort();
    want_keys.sort();
    assert_eq!(keys, want_keys);
    for k in want_meta.keys() {
        assert_eq!(parsed(&imported.metadata, k), parsed(&want_meta, k), "metadata `{k}`");
    }
}

#[test]
fn the_official_yolov5n_imports_to_the_coco_fixture() {
    let (Some(pt), Some(dir)) = (reference("yolov5n.pt"), common::fixtures()) else { return };
    let imported = torch::read(&std::fs::read(pt).unwrap(), None).unwrap();
    assert_eq!(imported.source, Source::Model, "'ema' is None");
    assert_eq!(imported.epoch, Some(-1));
    let (want, want_meta) = read_safetensors(&std::fs::read(dir.join("yolov5n-coco.safetensors")).unwrap());
    assert_same_tensors(&imported.tensors, &want);
    for k in ["config", "stride", "names"] {
        assert_eq!(parsed(&imported.metadata, k), parsed(&want_meta, k), "metadata `{k}`");
    }
}

fn utm_cli(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_utm")).args(args).output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn utm_import_writes_what_the_library_reads_and_says_what_it_found() {
    let (Some(pt), Some(expected)) = (reference("utm-ugf-n.pt"), reference("utm-ugf-n.expected.safetensors")) else { return };
    let out = tmp("ugf-n.safetensors");
    let (ok, stdout, err) = utm_cli(&["import", s(&pt), "-o", s(&out)]);
    assert!(ok, "{err}");
    for part in ["epoch 99", "'ema'", "UTM", "spatial_variance_self_guidence", "1 class (person)", "p 0.2", "[3, 4]", "T 5"] {
        assert!(stdout.contains(part), "`{part}` not in:\n{stdout}");
    }
    let (got, got_meta) = read_safetensors(&std::fs::read(&out).unwrap());
    let (want, want_meta) = read_safetensors(&std::fs::read(expected).unwrap());
    assert_eq!(got.len(), want.len());
    for (name, t) in &want {
        assert!(got.get(name) == Some(t), "{name}");
    }
    for k in want_meta.keys() {
        assert_eq!(parsed(&got_meta, k), parsed(&want_meta, k), "metadata `{k}`");
    }
}

/// The same detections from the `.pt` as from its import, on the CLI, for a plain YOLOv5 photo
/// detector and for UTM on the example frame.
#[test]
fn detect_takes_pt_weights_as_their_import() {
    let (Some(v5), Some(ugf), Some(dir)) = (reference("yolov5n.pt"), reference("utm-ugf-n.pt"), common::fixtures()) else { return };
    let example = concat!(env!("CARGO_MANIFEST_DIR"), "/weights/example/images/example.png");
    let bus = dir.join("bus.jpg");
    for (pt, image, conf) in [(&v5, s(&bus), "0.25"), (&ugf, example, "0.001")] {
        let imported = tmp(&format!("{}.safetensors", pt.file_stem().unwrap().to_str().unwrap()));
        let (ok, _, err) = utm_cli(&["import", s(pt), "-o", s(&imported)]);
        assert!(ok, "{err}");
        let run = |w: &Path| {
            let (ok, out, err) = utm_cli(&["detect", "--device", "cpu", "--json", "--conf", conf, "--weights", s(w), "--image", image]);
            assert!(ok, "{}: {err}", w.display());
            out
        };
        let (from_pt, from_st) = (run(pt), run(&imported));
        assert_eq!(from_pt, from_st, "{}", pt.display());
        assert!(from_pt.contains("score") || pt == &ugf, "yolov5n finds something on the bus photo: {from_pt}");
    }
    // A copy under a .safetensors name is still read as what it is.
    let renamed = tmp("really-a-pt.safetensors");
    std::fs::copy(&v5, &renamed).unwrap();
    let (ok, _, err) = utm_cli(&["info", "--device", "cpu", "--weights", s(&renamed)]);
    assert!(ok, "{err}");
}

#[test]
fn the_library_api_reads_pt_files_wherever_it_reads_checkpoints() {
    let Some(v5) = reference("yolov5n.pt") else { return };
    let det = utm::Detector::from_file(&v5, utm::Device::Cpu).unwrap();
    assert_eq!(det.model().names.len(), 80);
    let det = utm::Detector::from_bytes(&std::fs::read(&v5).unwrap(), utm::Device::Cpu).unwrap();
    assert_eq!(det.model().config.nc, 80);
}

/// The error a `.pt` of `bytes` gives through the library, and the CLI's one line for it.
fn refused(bytes: &[u8], name: &str) -> (TorchError, String) {
    let path = tmp(name);
    std::fs::write(&path, bytes).unwrap();
    let e = match Checkpoint::from_file(&path) {
        Err(UtmError::Torch { path: Some(p), error }) => {
            assert_eq!(p, path.display().to_string());
            error
        }
        Err(other) => panic!("{name}: not a Torch error: {other}"),
        Ok(_) => panic!("{name}: accepted"),
    };
    let (ok, _, err) = utm_cli(&["import", s(&path), "-o", s(&tmp("never.safetensors"))]);
    assert!(!ok, "{name}: import succeeded");
    assert_eq!(err.trim().lines().count(), 1, "{name}: one line: {err}");
    assert!(err.starts_with("utm: error: ") && err.contains(name), "{name}: {err}");
    (e, err)
}

#[test]
fn an_unknown_function_in_the_pickle_is_named_and_never_called() {
    let marker = tmp("was-executed");
    let _ = std::fs::remove_file(&marker);
    let mut p = pt::Pickle::new();
    p.global("os", "system").mark().str(&format!("touch {}", marker.display())).op(b't').op(b'R');
    let (e, line) = refused(&pt::with_program(p.stop()), "evil.pt");
    assert!(matches!(&e, TorchError::UnknownGlobal { name, .. } if name == "os.system"), "{e:?}");
    assert!(line.contains("os.system"), "{line}");
    assert!(!marker.exists(), "the pickle's call ran");
}

#[test]
fn an_unknown_opcode_is_named() {
    let mut p = pt::Pickle::new();
    p.op(0x97); // NEXT_BUFFER (protocol 5 out-of-band data)
    let (e, line) = refused(&pt::with_program(p.stop()), "opcode.pt");
    assert!(matches!(e, TorchError::UnknownOpcode { opcode: 0x97, offset: 2 }), "{e:?}");
    assert!(line.contains("NEXT_BUFFER"), "{line}");
}

#[test]
fn damaged_containers_are_refused_with_their_reason() {
    let Some(ugf) = reference("utm-ugf-n.pt") else { return };
    let bytes = std::fs::read(ugf).unwrap();
    let (e, _) = refused(&bytes[..bytes.len() / 2], "truncated.pt");
    assert!(matches!(e, TorchError::Container(_)), "{e:?}");
    let no_pkl = pt::zip(&[("archive/data/0".to_string(), vec![0u8; 16]), ("archive/version".to_string(), b"3\n".to_vec())]);
    let (e, _) = refused(&no_pkl, "no-pickle.pt");
    assert!(matches!(&e, TorchError::MissingRecord(r) if r == "data.pkl"), "{e:?}");
    // torch 0.4-1.5's format: a pickle stream that starts with torch's magic number.
    let mut legacy = vec![0x80, 0x02, 0x8a, 0x0a, 0x6c, 0xfc, 0x9c, 0x46, 0xf9, 0x20, 0x6a, 0xa8, 0x50, 0x19];
    legacy.extend([b'.'; 64]);
    let (e, line) = refused(&legacy, "legacy.pt");
    assert!(matches!(e, TorchError::Legacy(_)), "{e:?}");
    assert!(line.contains("torch >= 1.6"), "{line}");
}

#[test]
fn a_file_without_a_model_says_what_it_holds() {
    let mut p = pt::Pickle::new();
    p.op(b'}').mark().str("epoch").int(3).str("optimizer").op(b'N').op(b'u');
    let (e, line) = refused(&pt::with_program(p.stop()), "no-model.pt");
    assert!(matches!(&e, TorchError::NoModel(what) if what.contains("'epoch'")), "{e:?}");
    assert!(line.contains("no model"), "{line}");
}

/// `torch.save(model.state_dict())`: refused without a config, imported with one.
#[test]
fn a_bare_state_dict_imports_with_its_model_yaml() {
    let Some(dir) = common::fixtures() else { return };
    let coco = std::fs::read(dir.join("yolov5n-coco.safetensors")).unwrap();
    let (want, meta) = read_safetensors(&coco);
    let mut tensors: Vec<_> = want.iter().map(|(n, (d, s, b))| (n.clone(), *d, s.clone(), b.clone())).collect();
    tensors.sort_by(|a, b| a.0.cmp(&b.0));
    let bytes = pt::state_dict(&tensors);
    let (e, line) = refused(&bytes, "state-dict.pt");
    assert!(matches!(e, TorchError::NeedsConfig(349)), "{e:?}");
    assert!(line.contains("--config"), "{line}");
    let (sd, yaml, out) = (tmp("state-dict.pt"), tmp("yolov5n.yaml"), tmp("state-dict.safetensors"));
    // YAML is a superset of JSON: the fixture's own config serves as the model yaml.
    std::fs::write(&yaml, &meta["config"]).unwrap();
    let (ok, stdout, err) = utm_cli(&["import", s(&sd), "--config", s(&yaml), "--meta", "stride=[8, 16, 32]", "-o", s(&out)]);
    assert!(ok, "{err}");
    assert!(stdout.contains("'state_dict'") && stdout.contains("plain YOLOv5"), "{stdout}");
    let (got, got_meta) = read_safetensors(&std::fs::read(&out).unwrap());
    assert_eq!(got, want);
    assert_eq!(parsed(&got_meta, "config"), parsed(&meta, "config"));
}

/// A UTM state_dict names the settings it lacks.
#[test]
fn a_utm_state_dict_needs_its_settings() {
    let Some(expected) = reference("utm-ugf-n.expected.safetensors") else { return };
    let (want, meta) = read_safetensors(&std::fs::read(expected).unwrap());
    let mut tensors: Vec<_> = want.iter().map(|(n, (d, s, b))| (n.clone(), *d, s.clone(), b.clone())).collect();
    tensors.sort_by(|a, b| a.0.cmp(&b.0));
    let (sd, yaml, out) = (tmp("utm-sd.pt"), tmp("utm.yaml"), tmp("utm-sd.safetensors"));
    std::fs::write(&sd, pt::state_dict(&tensors)).unwrap();
    std::fs::write(&yaml, &meta["config"]).unwrap();
    let (ok, _, err) = utm_cli(&["import", s(&sd), "--config", s(&yaml), "-o", s(&out)]);
    assert!(!ok && err.contains("fusion_method") && err.contains("--meta"), "{err}");
    let sets = ["fusion_method=spatial_variance_self_guidence", "dropout_rate=0.2", "dropout_on_layer=[3, 4]", "dropout_T=5"];
    let mut args = vec!["import", s(&sd), "--config", s(&yaml), "-o", s(&out)];
    for m in &sets {
        args.extend(["--meta", m]);
    }
    let (ok, stdout, err) = utm_cli(&args);
    assert!(ok, "{err}");
    assert!(stdout.contains("UTM, fusion spatial_variance_self_guidence"), "{stdout}");
}

/// No prefix or corruption of a real training checkpoint panics the reader: each is read or
/// refused with an error.
#[test]
fn truncated_and_corrupted_pickles_never_panic() {
    let Some(ugf) = reference("utm-ugf-n.pt") else { return };
    let program = {
        let mut z = zip::ZipArchive::new(std::io::Cursor::new(std::fs::read(ugf).unwrap())).unwrap();
        let mut f = z.by_name("utm-ugf-n/data.pkl").unwrap();
        let mut v = Vec::new();
        std::io::Read::read_to_end(&mut f, &mut v).unwrap();
        v
    };
    let step = (program.len() / 150).max(1);
    for cut in (0..program.len()).step_by(step) {
        let r = torch::read(&pt::with_program(program[..cut].to_vec()), None);
        assert!(r.is_err(), "a program cut at {cut} was accepted");
    }
    let mut state = 12345u32;
    for _ in 0..150 {
        let mut p = program.clone();
        state = state.wrapping_mul(1664525).wrapping_add(1013904223);
        let at = state as usize % p.len();
        p[at] ^= 1 << (state >> 29);
        let _ = torch::read(&pt::with_program(p), None);
    }
}
