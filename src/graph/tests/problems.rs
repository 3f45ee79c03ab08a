//! Manifest problems: located, reported before any work, and every node of a cycle named.

use super::*;

#[test]
fn manifest_problems_are_located_and_stop_the_build_before_any_work() {
    let project =
        TestProject::new("[echo.a]\nsources = [\"a.txt\"]\nprefx = \"x\"\n\n[echo.b]\nuses = [\"a\", \"nobody\"]\n");
    project.write("a.txt", "a");
    let error = project.run(kinds_v1(), Mode::Build, 1).expect_err("bad manifest");
    let text = format!("{error:#}");
    assert!(text.contains("assets-src/sprig.toml:3:1: echo 'a': unknown field `prefx`"), "{text}");
    assert_eq!(crate::error::exit_code_for(&error), crate::error::EXIT_BAD_INPUT);
    assert!(!project.exists("build-out/echo"));
    // Keys and types first; references once every asset loads.
    project.write("sprig.toml", "[echo.a]\nsources = [\"a.txt\"]\n\n[echo.b]\nuses = [\"a\", \"nobody\"]\n");
    let text = format!("{:#}", project.run(kinds_v1(), Mode::Build, 1).expect_err("bad reference"));
    assert!(text.contains("assets-src/sprig.toml:5:14: echo 'b': no asset is named 'nobody'"), "{text}");
    project.write("sprig.toml", "[echo.a]\nsources = [\"missing.txt\"]\n");
    let text = format!("{:#}", project.run(kinds_v1(), Mode::Build, 1).expect_err("missing input"));
    assert!(
        text.contains("assets-src/sprig.toml:2:12: echo:a needs assets-src/missing.txt, which does not exist"),
        "{text}"
    );
}

#[test]
fn value_checks_point_at_the_asset_and_folder_defaults_apply_below_their_folder() {
    let project = TestProject::new("[defaults.echo]\nprefix = \"top:\"\n[echo.top]\nsources = [\"a.txt\"]\n");
    project.write("a.txt", "a\n");
    project.write("deep/sprig.toml", "[defaults.echo]\nprefix = \"deep:\"\n[echo.deep]\nsources = [\"../a.txt\"]\n");
    project.write("deep/er/sprig.toml", "[echo.deeper]\nsources = [\"../../a.txt\"]\n");
    project.write("other/sprig.toml", "[echo.bang]\nsources = [\"../a.txt\"]\nprefix = \"!\"\n");
    let error = project.run(kinds_v1(), Mode::Build, 1).expect_err("bad prefix");
    assert!(
        format!("{error:#}").contains("assets-src/other/sprig.toml:1:7: echo 'bang': prefix cannot contain '!'"),
        "{error:#}"
    );
    project.disk.remove_file(&project.at("assets-src/other/sprig.toml")).expect("remove");
    project.build();
    assert_eq!(project.output("echo/top.txt"), "top:a\n");
    assert_eq!(project.output("echo/deep.txt"), "deep:a\n");
    assert_eq!(project.output("echo/deeper.txt"), "deep:a\n");
}

#[test]
fn a_cycle_names_every_node_on_it() {
    let project = TestProject::new(
        "[echo.x]\nuses = [\"y\"]\n[echo.y]\nuses = [\"z\"]\n[echo.z]\nuses = [\"x\"]\n[echo.w]\nuses = [\"x\"]\n",
    );
    let error = format!("{:#}", project.run(kinds_v1(), Mode::Build, 1).expect_err("cycle"));
    assert!(error.contains("dependency cycle:"), "{error}");
    for node in ["echo:x", "echo:y", "echo:z"] {
        assert!(error.contains(node), "{error}");
    }
    assert!(!error.contains("echo:w"), "{error}");
}
