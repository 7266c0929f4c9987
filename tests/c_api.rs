//! The C ABI end to end: include/utm.h is exactly what cbindgen makes of src/capi; the C example
//! compiles against it and the built shared library and finds what the CLI finds on the example
//! frame, pseudo-RGB and thermal alone; it runs clean under valgrind; and the entry points called
//! directly answer bad arguments with codes and messages, raw sensor buffers and thermal-only
//! input give the CLI's detections, and the maps copied out equal the Rust API's.
//!
//! The C example links the release shared library, which the tests build (`cargo build --release
//! --lib`) the first time they need it. A missing C compiler or valgrind skips those tests with a printed reason, and fails them with
//! `UTM_REQUIRE_TOOLS=1` (as `.ci/run` sets).

use std::ffi::{CStr, CString};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use utm::capi::*;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn example(rel: &str) -> PathBuf {
    root().join("weights/example").join(rel)
}

/// The header cbindgen generates from src/capi with cbindgen.toml.
fn generated_header() -> String {
    let config = cbindgen::Config::from_file(root().join("cbindgen.toml")).expect("cbindgen.toml");
    // The module's `mod` items bring in its files.
    let builder = cbindgen::Builder::new().with_config(config).with_src(root().join("src/capi/mod.rs"));
    let mut out = Vec::new();
    builder.generate().expect("cbindgen parses src/capi").write(&mut out);
    String::from_utf8(out).expect("UTF-8 header")
}

#[test]
fn header_matches_the_rust_side() {
    let path = root().join("include/utm.h");
    let generated = generated_header();
    if std::env::var_os("UTM_BLESS").is_some() {
        std::fs::write(&path, &generated).expect("writing include/utm.h");
        return;
    }
    let checked_in = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(checked_in == generated, "include/utm.h differs from what src/capi declares: regenerate it with `UTM_BLESS=1 cargo test --test c_api header`");
    for f in ["utm_detector_new", "utm_detect_image", "utm_detect_sensors", "utm_detect_thermal", "utm_last_error", "utm_detector_free", "utm_map_copy"] {
        assert!(generated.contains(f), "{f} missing from the header");
    }
}

/// Whether an external tool is there; without it a test skips, or fails under UTM_REQUIRE_TOOLS=1.
fn have(tool: &str, version_arg: &str) -> bool {
    let ok = Command::new(tool).arg(version_arg).output().is_ok_and(|o| o.status.success());
    if !ok {
        assert!(std::env::var_os("UTM_REQUIRE_TOOLS").is_none(), "{tool} is not installed and UTM_REQUIRE_TOOLS=1");
        eprintln!("skipping: {tool} is not installed");
    }
    ok
}

fn cc() -> String {
    std::env::var("CC").unwrap_or_else(|_| "cc".into())
}

/// The folder of the release libraries, built once per test run: `cargo test` builds only the
/// rlib of the crate, and the C example's valgrind run wants optimised code.
fn lib_dir() -> &'static Path {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    BUILT.get_or_init(|| {
        let target = Path::new(env!("CARGO_BIN_EXE_utm")).parent().and_then(Path::parent).expect("target dir");
        eprintln!("building the release libraries for the C example (cargo build --release --lib)");
        let out = Command::new(env!("CARGO"))
            .args(["build", "--release", "--lib", "-p", "utm", "--manifest-path"])
            .arg(root().join("Cargo.toml"))
            .arg("--target-dir")
            .arg(target)
            .output()
            .expect("running cargo");
        assert!(out.status.success(), "cargo build --lib failed:\n{}", String::from_utf8_lossy(&out.stderr));
        let dir = target.join("release");
        assert!(dir.join("libutm.so").exists() || dir.join("libutm.dylib").exists(), "no shared library in {}", dir.display());
        dir
    })
}

/// examples/c/detect.c compiled (once per test run) against include/utm.h and the shared library.
fn c_example() -> &'static Path {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    BUILT.get_or_init(|| {
        let dir = lib_dir();
        let exe = dir.join("utm-detect-c");
        let out = Command::new(cc())
            .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-pedantic", "-g"])
            .arg(root().join("examples/c/detect.c"))
            .arg(format!("-I{}", root().join("include").display()))
            .arg(format!("-L{}", dir.display()))
            .arg("-lutm")
            .arg(format!("-Wl,-rpath,{}", dir.display()))
            .arg("-o")
            .arg(&exe)
            .output()
            .expect("running the C compiler");
        assert!(out.status.success(), "the C example does not compile:\n{}", String::from_utf8_lossy(&out.stderr));
        exe
    })
}

/// The C example run on `picture` with `args`. Without cargo's LD_LIBRARY_PATH, which can name
/// another profile's older libutm.so: the example loads the release library it was linked against
/// (its rpath).
fn run_c_example(picture: &Path, args: &[&str]) -> std::process::Output {
    Command::new(c_example()).arg(picture).args(args).env_remove("LD_LIBRARY_PATH").output().expect("running the C example")
}

/// (class, score, box) rows.
type Rows = Vec<(i64, f64, [f64; 4])>;

fn cli_rows(args: &[&str]) -> Rows {
    let out = Command::new(env!("CARGO_BIN_EXE_utm")).arg("detect").args(args).args(["--device", "cpu", "--json"]).output().expect("running utm");
    assert!(out.status.success(), "utm detect failed: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let f = |d: &serde_json::Value, k: &str| d[k].as_f64().expect("number");
    v.as_array().expect("array").iter().map(|d| (d["class"].as_i64().unwrap(), f(d, "score"), [f(d, "x1"), f(d, "y1"), f(d, "x2"), f(d, "y2")])).collect()
}

fn c_rows(stdout: &str) -> Rows {
    let rows = stdout.lines().filter(|l| !l.starts_with("map "));
    rows.map(|l| {
        let p: Vec<&str> = l.split_whitespace().collect();
        let n = |i: usize| p[i].parse::<f64>().expect("number");
        (p[0].parse().unwrap(), n(2), [n(3), n(4), n(5), n(6)])
    })
    .collect()
}

fn assert_same(a: &Rows, b: &Rows, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: {a:?} vs {b:?}");
    assert!(!a.is_empty(), "{what}: the example frame has people; nothing was found");
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x.0, y.0, "{what}: class");
        assert!((x.1 - y.1).abs() < 1e-5, "{what}: score {} vs {}", x.1, y.1);
        assert!(x.2.iter().zip(&y.2).all(|(p, q)| (p - q).abs() < 1e-3), "{what}: box {:?} vs {:?}", x.2, y.2);
    }
}

#[test]
fn c_example_finds_what_the_cli_finds() {
    if !have(&cc(), "--version") {
        return;
    }
    let image = example("images/example.png");
    let out = run_c_example(&image, &["--device", "cpu"]);
    assert!(out.status.success(), "C example: {}", String::from_utf8_lossy(&out.stderr));
    let from_c = c_rows(&String::from_utf8_lossy(&out.stdout));
    assert_same(&from_c, &cli_rows(&["--image", image.to_str().unwrap()]), "C example vs CLI");
}

#[test]
fn c_example_on_a_thermal_picture_finds_what_the_cli_finds() {
    if !have(&cc(), "--version") {
        return;
    }
    // The 16-bit frame (mapped by its own range) and the 8-bit one with the palette named.
    for (rel, palette) in [("thermal/example.png", "auto"), ("thermal8/example.png", "white-hot")] {
        let thermal = example(rel);
        let out = run_c_example(&thermal, &["--thermal", "--palette", palette, "--device", "cpu"]);
        assert!(out.status.success(), "C example on {rel}: {}", String::from_utf8_lossy(&out.stderr));
        let from_c = c_rows(&String::from_utf8_lossy(&out.stdout));
        let cli = cli_rows(&["--thermal", thermal.to_str().unwrap(), "--palette", palette]);
        assert_same(&from_c, &cli, &format!("C example --thermal vs CLI on {rel}"));
    }
    let out = run_c_example(&example("thermal8/example.png"), &["--thermal", "--palette", "rainbow", "--device", "cpu"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "an unknown palette: {stderr}");
    assert!(stderr.starts_with("utm-detect: ") && stderr.contains("rainbow") && stderr.lines().count() == 1, "{stderr}");
}

#[test]
fn c_example_is_clean_under_valgrind() {
    if !have(&cc(), "--version") || !have("valgrind", "--version") {
        return;
    }
    let image = example("images/example.png");
    let out = Command::new("valgrind")
        .args(["--error-exitcode=97", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect", "--show-leak-kinds=definite,indirect", "-q"])
        .arg(c_example())
        .arg(&image)
        .args(["--device", "cpu", "--mc", "2"])
        .env_remove("LD_LIBRARY_PATH")
        .output()
        .expect("running valgrind");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "valgrind found errors or leaks (exit {:?}):\n{stderr}", out.status.code());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("map thermal_variance 64x32x40") && stdout.contains("map radar_variance"), "{stdout}");
    assert!(!c_rows(&stdout).is_empty(), "{stdout}");
}

fn last_error() -> String {
    let p = utm_last_error();
    assert!(!p.is_null(), "a failed call left no message");
    unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
}

fn cpu_detector() -> *mut UtmDetector {
    let det = unsafe { utm_detector_new(std::ptr::null(), c"cpu".as_ptr()) };
    assert!(!det.is_null(), "{}", last_error());
    det
}

fn c_path(p: &Path) -> CString {
    CString::new(p.to_str().unwrap()).unwrap()
}

#[test]
fn bad_arguments_get_codes_and_messages() {
    let dir = std::env::temp_dir().join(format!("utm-capi-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let junk = dir.join("junk.safetensors");
    std::fs::write(&junk, b"not a checkpoint").unwrap();
    unsafe {
        assert!(utm_detector_new(c_path(&junk).as_ptr(), c"cpu".as_ptr()).is_null());
        assert!(last_error().contains("safetensors"), "{}", last_error());
        assert!(utm_detector_new(std::ptr::null(), c"tpu".as_ptr()).is_null());
        assert!(last_error().contains("tpu"), "{}", last_error());
        let mut count = 7usize;
        let image = c_path(&example("images/example.png"));
        assert_eq!(utm_detect_image(std::ptr::null_mut(), image.as_ptr(), 0.25, 0.45, std::ptr::null_mut(), 0, &mut count), UTM_ERR_ARGUMENT);
        assert!(last_error().contains("detector"), "{}", last_error());

        let det = cpu_detector();
        assert!(utm_last_error().is_null(), "a call that succeeded clears the last error");
        assert_eq!(utm_detector_is_utm(det), 1);
        assert_eq!(utm_detector_max_range(det), 12.0, "the shipped UTM reads 12 m as a full radar channel");
        assert_eq!(utm_detector_max_range(std::ptr::null()), 0.0);
        assert_eq!(utm_map_shape(det, UTM_MAP_THERMAL_VARIANCE, &mut 0, &mut 0, &mut 0), UTM_ERR_INPUT);
        assert!(last_error().contains("no frame"), "{}", last_error());
        assert_eq!(utm_detect_image(det, image.as_ptr(), 0.25, 0.45, std::ptr::null_mut(), 0, std::ptr::null_mut()), UTM_ERR_ARGUMENT);
        let missing = c_path(&dir.join("missing.png"));
        assert_eq!(utm_detect_image(det, missing.as_ptr(), 0.25, 0.45, std::ptr::null_mut(), 0, &mut count), UTM_ERR_IO);
        assert_eq!(count, 0);
        assert_eq!(utm_detect_image(det, image.as_ptr(), 1.5, 0.45, std::ptr::null_mut(), 0, &mut count), UTM_ERR_INPUT);
        // Too small a buffer: the first detections are written, count says how many there are.
        let mut one = [UtmDetection::default(); 1];
        assert_eq!(utm_detect_image(det, image.as_ptr(), 0.25, 0.45, one.as_mut_ptr(), 1, &mut count), UTM_ERR_CAPACITY);
        assert!(count > 1 && one[0].score > 0.25, "count {count}, first {:?}", one[0]);
        assert!(!utm_detector_class_name(det, one[0].class_id).is_null());
        assert!(utm_detector_class_name(det, 99).is_null() && utm_detector_class_name(det, -1).is_null());
        // Maps: unknown one, too small a buffer.
        assert_eq!(utm_map_shape(det, 9, &mut 0, &mut 0, &mut 0), UTM_ERR_INPUT);
        let mut small = [0f32; 4];
        assert_eq!(utm_map_copy(det, UTM_MAP_FUSED, small.as_mut_ptr(), small.len()), UTM_ERR_CAPACITY);
        // Sensor buffers: NULL frame, zero size, bad calibration JSON.
        let calib = CString::new(std::fs::read_to_string(example("calib.json")).unwrap()).unwrap();
        let frame = vec![0u16; 640 * 512];
        assert_eq!(
            utm_detect_sensors(det, std::ptr::null(), 640, 512, std::ptr::null(), 0, calib.as_ptr(), 0.25, 0.45, std::ptr::null_mut(), 0, &mut count),
            UTM_ERR_ARGUMENT
        );
        assert_eq!(
            utm_detect_sensors(det, frame.as_ptr(), 0, 512, std::ptr::null(), 0, calib.as_ptr(), 0.25, 0.45, std::ptr::null_mut(), 0, &mut count),
            UTM_ERR_ARGUMENT
        );
        assert_eq!(
            utm_detect_sensors(det, frame.as_ptr(), 640, 512, std::ptr::null(), 0, c"{\"K\": 1}".as_ptr(), 0.25, 0.45, std::ptr::null_mut(), 0, &mut count),
            UTM_ERR_CALIBRATION
        );
        assert_eq!(
            utm_detect_sensors(det, frame.as_ptr(), 320, 256, std::ptr::null(), 0, calib.as_ptr(), 0.25, 0.45, std::ptr::null_mut(), 0, &mut count),
            UTM_ERR_INPUT
        );
        assert!(last_error().contains("640x512"), "{}", last_error());
        assert_eq!(
            utm_detect_sensors(det, frame.as_ptr(), 640, 512, std::ptr::null(), 3, calib.as_ptr(), 0.25, 0.45, std::ptr::null_mut(), 0, &mut count),
            UTM_ERR_ARGUMENT
        );
        assert_eq!(utm_detector_set_precision(det, c"f8".as_ptr()), UTM_ERR_INPUT);
        assert_eq!(utm_detector_set_threads(det, 0), UTM_ERR_ARGUMENT);
        assert!(last_error().contains("threads"), "{}", last_error());
        let before = rows(&{
            let mut out = vec![UtmDetection::default(); 300];
            assert_eq!(utm_detect_image(det, image.as_ptr(), 0.25, 0.45, out.as_mut_ptr(), out.len(), &mut count), UTM_OK);
            out.truncate(count);
            out
        });
        assert_eq!(utm_detector_set_threads(det, 1), UTM_OK);
        assert_eq!(CStr::from_ptr(utm_detector_backend(det)).to_str().unwrap(), "CPU (1 thread)");
        let mut out = vec![UtmDetection::default(); 300];
        assert_eq!(utm_detect_image(det, image.as_ptr(), 0.25, 0.45, out.as_mut_ptr(), out.len(), &mut count), UTM_OK);
        assert_same(&rows(&out[..count]), &before, "one thread vs every core");
        utm_detector_free(det);
        let tod = c_path(&root().join("weights/tod.safetensors"));
        let thermal = utm_detector_new(tod.as_ptr(), c"cpu".as_ptr());
        assert!(!thermal.is_null(), "{}", last_error());
        assert_eq!((utm_detector_is_utm(thermal), utm_detector_max_range(thermal)), (0, 0.0), "a thermal-only checkpoint declares no depth scale");
        utm_detector_free(thermal);
        utm_detector_free(std::ptr::null_mut());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn detect_rows(f: impl FnOnce(*mut UtmDetection, usize, *mut usize) -> i32) -> Rows {
    let mut out = vec![UtmDetection::default(); 300];
    let mut count = 0usize;
    let rc = f(out.as_mut_ptr(), out.len(), &mut count);
    assert_eq!(rc, UTM_OK, "{}", last_error());
    rows(&out[..count])
}

fn rows(found: &[UtmDetection]) -> Rows {
    found.iter().map(|d| (i64::from(d.class_id), f64::from(d.score), [d.x1, d.y1, d.x2, d.y2].map(f64::from))).collect()
}

#[test]
fn sensor_buffers_give_the_clis_detections() {
    let det = cpu_detector();
    let calib_text = std::fs::read_to_string(example("calib.json")).unwrap();
    let calib = CString::new(calib_text).unwrap();
    let points = utm::pre::pointcloud::read_points(&example("radar/example.csv")).unwrap();
    let flat: Vec<f32> = points.iter().flatten().copied().collect();
    let radar = example("radar/example.csv");
    let calib_path = example("calib.json");
    let cli = |thermal: &str| {
        let t = example(thermal);
        cli_rows(&["--thermal", t.to_str().unwrap(), "--radar", radar.to_str().unwrap(), "--calib", calib_path.to_str().unwrap()])
    };
    // 16-bit counts, as the camera gives them.
    let t16 = image::open(example("thermal/example.png")).unwrap().into_luma16();
    let rows16 = detect_rows(|out, cap, count| unsafe {
        utm_detect_sensors(det, t16.as_raw().as_ptr(), t16.width(), t16.height(), flat.as_ptr(), points.len(), calib.as_ptr(), 0.25, 0.45, out, cap, count)
    });
    assert_same(&rows16, &cli("thermal/example.png"), "16-bit sensor buffers vs CLI");
    // 8-bit grey levels.
    let t8 = image::open(example("thermal8/example.png")).unwrap().into_luma8();
    let rows8 = detect_rows(|out, cap, count| unsafe {
        utm_detect_sensors8(det, t8.as_raw().as_ptr(), t8.width(), t8.height(), flat.as_ptr(), points.len(), calib.as_ptr(), 0.25, 0.45, out, cap, count)
    });
    assert_same(&rows8, &cli("thermal8/example.png"), "8-bit sensor buffers vs CLI");
    // An RGB buffer of the pseudo-RGB picture gives what its file gives.
    let rgb = image::open(example("images/example.png")).unwrap().into_rgb8();
    let from_rgb = detect_rows(|out, cap, count| unsafe { utm_detect_rgb(det, rgb.as_raw().as_ptr(), rgb.width(), rgb.height(), 0.25, 0.45, out, cap, count) });
    let path = c_path(&example("images/example.png"));
    let from_file = detect_rows(|out, cap, count| unsafe { utm_detect_image(det, path.as_ptr(), 0.25, 0.45, out, cap, count) });
    assert_eq!(from_rgb, from_file);
    unsafe { utm_detector_free(det) };
}

fn warning(det: *const UtmDetector) -> Option<String> {
    let p = unsafe { utm_detector_warning(det) };
    (!p.is_null()).then(|| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
}

/// `utm_detector_warning` says what `utm detect` warns of, after the call that caused it only: a
/// calibration on another depth scale than the checkpoint's, radar points a thermal-only
/// checkpoint ignores; the detections come all the same.
#[test]
fn sensor_calls_warn_as_the_cli_does() {
    let det = cpu_detector();
    let text = std::fs::read_to_string(example("calib.json")).unwrap();
    assert!(text.contains("\"max_range\": 12.0"), "{text}");
    let (same, other) = (CString::new(text.clone()).unwrap(), CString::new(text.replace("\"max_range\": 12.0", "\"max_range\": 50.0")).unwrap());
    let points = utm::pre::pointcloud::read_points(&example("radar/example.csv")).unwrap();
    let flat: Vec<f32> = points.iter().flatten().copied().collect();
    let t16 = image::open(example("thermal/example.png")).unwrap().into_luma16();
    let sensors = |det: *mut UtmDetector, calib: &CString| {
        detect_rows(|out, cap, count| unsafe {
            utm_detect_sensors(det, t16.as_raw().as_ptr(), t16.width(), t16.height(), flat.as_ptr(), points.len(), calib.as_ptr(), 0.25, 0.45, out, cap, count)
        })
    };
    assert!(warning(std::ptr::null()).is_none() && warning(det).is_none(), "nothing before a detection");
    let on_scale = sensors(det, &same);
    assert_eq!(warning(det), None, "the checkpoint's own 12 m scale");
    let off_scale = sensors(det, &other);
    let w = warning(det).expect("a 50 m calibration on a 12 m checkpoint warns");
    assert!(w.contains("max_range 12 m") && w.contains("50 m") && !w.contains('\n'), "{w}");
    assert!(!off_scale.is_empty() && !on_scale.is_empty(), "it detects either way");
    let path = c_path(&example("images/example.png"));
    detect_rows(|out, cap, count| unsafe { utm_detect_image(det, path.as_ptr(), 0.25, 0.45, out, cap, count) });
    assert_eq!(warning(det), None, "the next call clears it");
    sensors(det, &other);
    let mut count = 0usize;
    assert_eq!(
        unsafe {
            utm_detect_sensors(det, t16.as_raw().as_ptr(), 0, 512, flat.as_ptr(), points.len(), other.as_ptr(), 0.25, 0.45, std::ptr::null_mut(), 0, &mut count)
        },
        UTM_ERR_ARGUMENT
    );
    assert_eq!(warning(det), None, "a failed call warns of nothing");
    unsafe { utm_detector_free(det) };
    let tod = c_path(&root().join("weights/tod.safetensors"));
    let thermal = unsafe { utm_detector_new(tod.as_ptr(), c"cpu".as_ptr()) };
    assert!(!thermal.is_null(), "{}", last_error());
    sensors(thermal, &same);
    let w = warning(thermal).expect("points handed to a thermal-only checkpoint");
    assert!(w.contains("thermal channel only") && w.contains("ignores the radar points"), "{w}");
    unsafe { utm_detector_free(thermal) };
}

#[test]
fn thermal_alone_gives_the_clis_detections_from_a_file_and_from_buffers() {
    let det = cpu_detector();
    let path = example("thermal8/example.png");
    let want = cli_rows(&["--thermal", path.to_str().unwrap()]);
    let c = c_path(&path);
    let from_file = detect_rows(|out, cap, count| unsafe { utm_detect_thermal(det, c.as_ptr(), std::ptr::null(), 0.25, 0.45, out, cap, count) });
    assert_same(&from_file, &want, "thermal file vs CLI");
    let grey = image::open(&path).unwrap().into_luma8();
    let from_grey =
        detect_rows(|out, cap, count| unsafe { utm_detect_thermal8(det, grey.as_raw().as_ptr(), grey.width(), grey.height(), 0.25, 0.45, out, cap, count) });
    assert_same(&from_grey, &want, "grey buffer vs CLI");
    // The same frame in the Spectra palette, as the camera's video shows it: read back through it,
    // by name and recognised, it detects what its grey detects through the palette's lookup.
    let colour = utm::Palette::Spectra.to_colour(&grey);
    let back = utm::Frame::from_thermal(&utm::Palette::Spectra.to_grey(&colour));
    let mut rust = utm::Detector::shipped(utm::Device::Cpu).unwrap();
    let found = rust.detect(&back, &utm::DetectParams::default()).unwrap().detections;
    let rust_rows = rows(&found.iter().map(UtmDetection::from).collect::<Vec<_>>());
    for palette in [c"spectra".as_ptr(), std::ptr::null()] {
        let rows = detect_rows(|out, cap, count| unsafe {
            utm_detect_thermal_rgb(det, colour.as_raw().as_ptr(), colour.width(), colour.height(), palette, 0.25, 0.45, out, cap, count)
        });
        assert_same(&rows, &rust_rows, "false-colour buffer vs the Rust API");
    }
    unsafe {
        let mut count = 0usize;
        assert_eq!(utm_detect_thermal(det, c.as_ptr(), c"rainbow".as_ptr(), 0.25, 0.45, std::ptr::null_mut(), 0, &mut count), UTM_ERR_INPUT);
        assert!(last_error().contains("rainbow") && last_error().contains("spectra"), "{}", last_error());
        assert_eq!(utm_detect_thermal8(det, std::ptr::null(), 4, 4, 0.25, 0.45, std::ptr::null_mut(), 0, &mut count), UTM_ERR_ARGUMENT);
        assert_eq!(
            utm_detect_thermal_rgb(det, colour.as_raw().as_ptr(), 0, 4, std::ptr::null(), 0.25, 0.45, std::ptr::null_mut(), 0, &mut count),
            UTM_ERR_ARGUMENT
        );
        utm_detector_free(det);
    }
}

#[test]
fn maps_copied_out_equal_the_rust_apis() {
    let det = cpu_detector();
    let path = c_path(&example("images/example.png"));
    unsafe {
        assert_eq!(utm_detector_set_mc(det, 3, 11), UTM_OK);
        assert_eq!(utm_detector_set_size(det, 0), UTM_OK);
        let mut count = 0usize;
        let rc = utm_detect_image(det, path.as_ptr(), 0.25, 0.45, std::ptr::null_mut(), 0, &mut count);
        assert!(rc == UTM_OK || rc == UTM_ERR_CAPACITY, "{}", last_error());
    }
    let mut rust = utm::Detector::shipped(utm::Device::Cpu).unwrap();
    let params = utm::DetectParams { mc: utm::Mc::Samples { samples: 3, seed: 11 }, ..Default::default() };
    let frame = utm::Frame::from_path(&example("images/example.png")).unwrap();
    let maps = rust.detect(&frame, &params).unwrap().uncertainty.unwrap();
    for (which, want) in [(UTM_MAP_THERMAL_VARIANCE, &maps.thermal_variance), (UTM_MAP_RADAR_VARIANCE, &maps.radar_variance), (UTM_MAP_FUSED, &maps.fused)] {
        let (mut c, mut h, mut w) = (0u32, 0u32, 0u32);
        assert_eq!(unsafe { utm_map_shape(det, which, &mut c, &mut h, &mut w) }, UTM_OK);
        assert_eq!([1, c as usize, h as usize, w as usize], want.shape());
        let mut got = vec![0f32; (c * h * w) as usize];
        assert_eq!(unsafe { utm_map_copy(det, which, got.as_mut_ptr(), got.len()) }, UTM_OK);
        assert_eq!(got, want.data(), "map {which}");
    }
    assert!(maps.thermal_variance.data().iter().any(|v| *v > 0.0), "MC dropout gives a nonzero variance");
    unsafe { utm_detector_free(det) };
}

/// A `.pt` training checkpoint opens where a safetensors one does; a damaged one is a checkpoint error.
#[test]
fn pt_checkpoints_open_through_the_c_abi() {
    let pt = root().join("../shared/fixtures/reference/utm-ugf-n.pt");
    if !pt.exists() {
        eprintln!("skipping: fixture reference/utm-ugf-n.pt is absent");
        return;
    }
    unsafe {
        let det = utm_detector_new(c_path(&pt).as_ptr(), c"cpu".as_ptr());
        assert!(!det.is_null(), "{}", last_error());
        assert_eq!(utm_detector_is_utm(det), 1);
        utm_detector_free(det);
        let bytes = std::fs::read(&pt).unwrap();
        let cut = std::env::temp_dir().join(format!("utm-capi-cut-{}.pt", std::process::id()));
        std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
        assert!(utm_detector_new(c_path(&cut).as_ptr(), c"cpu".as_ptr()).is_null());
        assert!(last_error().contains("truncated"), "{}", last_error());
        let _ = std::fs::remove_file(&cut);
    }
}
