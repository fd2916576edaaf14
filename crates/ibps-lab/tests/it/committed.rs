//! Every committed results file's header reads back, and its learner settings write back byte for
//! byte: the settings' types (fields written only when away from what a file without them means)
//! keep the records the repository reproduces unchanged.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use ibps_lab::records::Header;

fn results_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("results/ is readable") {
        let path = entry.expect("a directory entry").path();
        let name = path.to_string_lossy().into_owned();
        if path.is_dir() {
            results_files(&path, out);
        } else if name.ends_with(".jsonl") || name.ends_with(".jsonl.gz") {
            out.push(path);
        }
    }
}

fn first_line(path: &Path) -> String {
    let file = std::fs::File::open(path).expect("readable");
    let reader: Box<dyn Read> = if path.extension().is_some_and(|e| e == "gz") {
        Box::new(flate2::read::GzDecoder::new(file))
    } else {
        Box::new(file)
    };
    let mut line = String::new();
    BufReader::new(reader)
        .read_line(&mut line)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    line
}

#[test]
fn every_committed_header_reads_back_and_its_learner_settings_write_byte_for_byte() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../results");
    let mut files = Vec::new();
    results_files(&root, &mut files);
    files.sort();
    assert!(
        files.len() >= 40,
        "only {} results files found",
        files.len()
    );
    let mut headers = 0;
    for path in &files {
        let line = first_line(path);
        #[derive(serde::Deserialize)]
        struct Line {
            header: Option<Header>,
        }
        // Files of other formats (a peer's own records) have no ibps header.
        let Ok(Line {
            header: Some(header),
        }) = serde_json::from_str::<Line>(&line)
        else {
            assert!(
                !line.contains("\"format\":\"ibps-results/1\""),
                "{}: an ibps header that does not read",
                path.display()
            );
            continue;
        };
        for setting in &header.settings {
            let learner = serde_json::to_string(&setting.learner).expect("writes");
            assert!(
                line.contains(&format!("\"learner\":{learner}")),
                "{}, setting {}: the learner's settings write back as {learner}, not as in the file",
                path.display(),
                setting.label
            );
        }
        // The rest equal as values: files written before serde_json's shorter float notation
        // (`9.155413138017853e-5`) read the same numbers.
        let again = header.to_line().expect("writes");
        let value = |s: &str| serde_json::from_str::<serde_json::Value>(s).expect("JSON");
        assert_eq!(value(&again), value(&line), "{}", path.display());
        headers += 1;
    }
    assert!(headers >= 30, "only {headers} ibps headers read");
}
