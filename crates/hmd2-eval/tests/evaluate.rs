//! `evaluate` on sequences built by hmd2-data from real Bandai-Namco clips, with a tiny random
//! package of this skeleton (its numbers mean nothing): the report has the documented schema,
//! the style filter and the mean of samples work, and an unknown style is a typed error.
//! Needs ONNX Runtime (`ORT_DYLIB_PATH`).

use std::path::{Path, PathBuf};

use hmd2_eval::{evaluate, write_report, EvalConfig, EvalError, NoProgress, Progress};

fn shared() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/bandai-namco/dataset-2");
    p.is_dir().then_some(p)
}

fn tiny() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny-bandai")
}

const CLIPS: [&str; 3] =
    ["dataset-2_walk_normal_001", "dataset-2_walk_elderly_001", "dataset-2_raise-up-left-hand_elderly_001"];

#[derive(Default)]
struct Recorder {
    stages: Vec<(String, usize, usize)>,
    lines: Vec<String>,
    warnings: Vec<String>,
}

impl Progress for Recorder {
    fn begin(&mut self, label: &str, total: usize) {
        self.stages.push((label.to_string(), total, 0));
    }
    fn advance(&mut self) {
        if let Some(s) = self.stages.last_mut() {
            s.2 += 1;
        }
    }
    fn info(&mut self, line: &str) {
        self.lines.push(line.to_string());
    }
    fn warn(&mut self, line: &str) {
        self.warnings.push(line.to_string());
    }
}

#[test]
fn evaluation_report_schema_style_filter_and_mean_of_samples() {
    let Some(src) = shared() else {
        eprintln!("skipped: ../shared/data/bandai-namco not found");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("in/dataset-2");
    std::fs::create_dir_all(input.join("data")).unwrap();
    std::os::unix::fs::symlink(src.join("cfg"), input.join("cfg")).unwrap();
    for c in CLIPS {
        for ext in ["bvh.gz", "json"] {
            std::os::unix::fs::symlink(src.join(format!("data/{c}.{ext}")), input.join(format!("data/{c}.{ext}")))
                .unwrap();
        }
    }
    let out = tmp.path().join("out");
    let mut data = hmd2_data::DatasetOptions::new(tmp.path().join("in"), &out);
    data.seed = 3;
    data.tensors = false;
    hmd2_data::build_dataset(&data, &mut NoProgress).unwrap();

    let mut config = EvalConfig::new(&out, vec![tiny()]);
    config.samples = 2;
    config.latency = 30;
    config.motion_encoder = tmp.path().join("absent");
    let mut rec = Recorder::default();
    let ev = evaluate(&config, &mut rec).unwrap();
    assert_eq!(rec.lines[0], format!("loading 2 sequences from {}", out.join("sequences").display()));
    assert!(rec.lines[1].starts_with("tiny-random-diffusion: 2 samples, h = 30, S = "), "{}", rec.lines[1]);
    assert_eq!(rec.stages[0], (tiny().display().to_string(), 2, 2));
    // The standing mannequin's row: its pose from the training list, run on the same sequences.
    assert_eq!(rec.stages[1], ("standing-mannequin".to_string(), 2, 2));
    let last = ev.report.models.last().unwrap();
    assert_eq!((last.name.as_str(), last.settings.kind.as_str()), ("standing-mannequin", "baseline"));
    assert!(last.overall["mpjpe_cm"].mean > 0.0 && last.per_category.contains_key("locomotion"));
    assert!(rec.warnings[0].starts_with("no FID/Diversity ("), "{:?}", rec.warnings);

    let report = tmp.path().join("report");
    write_report(&report, &ev, &mut NoProgress).unwrap();
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("report.json")).unwrap()).unwrap();
    let m = &r["models"][0];
    assert_eq!(m["samples"], 2);
    for k in ["mpjpe_cm", "hand_pe_cm", "upper_pe_cm", "lower_pe_cm", "top5_mpjpe_cm", "floor_pen_cm", "foot_sliding"] {
        let v = &m["overall"][k];
        assert!(v["mean"].as_f64().unwrap().is_finite() && v["std"].as_f64().unwrap() >= 0.0, "{k}: {v}");
    }
    assert!(m["overall"]["mpjpe_cm"]["mean"].as_f64().unwrap() > 0.0);
    assert_eq!(m["per_sequence"].as_array().unwrap().len(), 2);
    assert_eq!(r["settings"]["subset"], "test");
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(md.contains("| model |") && md.contains("## Per style"));
    let styles = m["per_style"].as_object().unwrap();
    assert_eq!(styles.keys().collect::<Vec<_>>(), ["dataset-2_elderly"]);
    for style in styles.keys() {
        assert!(md.contains(&format!("| {style} | ")), "no row for style {style}");
    }
    let contents = m["per_content"].as_object().unwrap();
    assert_eq!(contents.len(), 2);
    for content in contents.keys() {
        assert!(md.contains(&format!("| {content} | ")), "no row for content {content}");
    }

    // `style` keeps the sequences of one style, and `mean_of_samples` scores one body, the mean
    // of the K samples; an unknown style is refused.
    // Under `paper` the skeleton is the ground truth's: no stature error.
    assert_eq!(ev.report.protocol, "paper");
    assert_eq!(ev.report.stature.as_ref().unwrap().sources["offsets"], 2);
    assert_eq!(m["overall"]["stature_error_cm"]["mean"], 0.0);
    // `wearer-unknown`: the engine's estimate from the head and the points.
    let mut wu = config.clone();
    wu.protocol = hmd2_eval::Protocol::WearerUnknown;
    let ev_wu = evaluate(&wu, &mut NoProgress).unwrap();
    let st = ev_wu.report.stature.as_ref().unwrap();
    assert_eq!(st.per_sequence.len(), 2);
    assert!(st.median_abs_error_cm.is_finite() && st.median_abs_error_cm < 10.0, "{st:?}");
    assert!(ev_wu.report.models.iter().all(|m| m.overall.contains_key("stature_error_cm")));

    config.style = Some("dataset-2_elderly".into());
    config.limit = Some(1);
    config.mean_of_samples = true;
    let ev = evaluate(&config, &mut NoProgress).unwrap();
    let m2 = &ev.report.models[0];
    assert_eq!((m2.settings.samples, m2.settings.mean_of_samples), (2, true));
    assert_eq!(m2.overall["mpjpe_cm"].std, 0.0, "one body: no spread over samples");
    assert_eq!(m2.per_sequence.len(), 1);
    assert_eq!(ev.report.settings["style"], "dataset-2_elderly");
    config.style = Some("no-such-style".into());
    match evaluate(&config, &mut NoProgress) {
        Err(e @ EvalError::NoSuchStyle { .. }) => assert!(e.to_string().contains("no-such-style")),
        other => panic!("expected NoSuchStyle, got {other:?}"),
    }
    // A package that is not there names itself.
    config.style = None;
    config.models = vec![tmp.path().join("no-model")];
    match evaluate(&config, &mut NoProgress) {
        Err(EvalError::Model { path, .. }) => assert_eq!(path, tmp.path().join("no-model")),
        other => panic!("expected a Model error, got {other:?}"),
    }
}

#[test]
fn bad_options_are_refused_before_any_work() {
    let mut config = EvalConfig::new("nowhere", Vec::new());
    assert!(
        matches!(evaluate(&config, &mut NoProgress), Err(EvalError::InvalidOption { option, .. }) if option.starts_with("models"))
    );
    config.models = vec![tiny()];
    config.samples = 0;
    assert!(
        matches!(evaluate(&config, &mut NoProgress), Err(EvalError::InvalidOption { option, .. }) if option.starts_with("samples"))
    );
}
