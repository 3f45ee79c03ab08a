//! `sprig sim-report` end to end: writes every file, the JSON parses, and substeps beat
//! iterations at equal cost, as the report claims.

use std::process::Command;

#[test]
fn sim_report_writes_json_csv_plots_and_a_summary_with_substeps_ahead_of_iterations() {
    let folder = tempfile::tempdir().expect("temp dir");
    let out = folder.path().join("report");
    let status = Command::new(env!("CARGO_BIN_EXE_sprig"))
        .args(["sim-report", "--quick", "-o"])
        .arg(&out)
        .env("CI", "1")
        .output()
        .expect("run sprig");
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    for file in [
        "report.json",
        "silk.csv",
        "terrain.csv",
        "silk_position_error.svg",
        "silk_stretch.svg",
        "terrain_penetration.svg",
        "summary.md",
    ] {
        assert!(out.join(file).is_file(), "{file} missing");
    }
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).expect("read")).expect("valid JSON");
    let rows = report["silk"].as_array().expect("silk rows");
    let find = |family: &str, s: u64, k: u64| {
        rows.iter()
            .find(|row| row["family"] == family && row["substeps"] == s && row["iterations"] == k)
            .expect("row present")["position_error"]
            .as_f64()
            .expect("number")
    };
    assert!(find("substeps", 16, 1) * 4.0 < find("iterations", 1, 16));
    let svg = std::fs::read_to_string(out.join("silk_position_error.svg")).expect("read");
    assert!(svg.starts_with("<svg") && svg.contains("substeps") && svg.contains("iterations"));
}
