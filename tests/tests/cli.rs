//! The `smrun` command line: exit codes and messages for bad input.

use crate::common;

use common::*;

#[test]
fn check_accepts_the_test_graphs() {
    for g in ["tests/graphs/pipe.toml", "tests/graphs/crash.toml"] {
        let o = run(&["check", g]);
        assert!(o.status.success(), "{g}: {}", text(&o));
    }
}

#[test]
fn check_rejects_a_bad_graph_with_position_and_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("bad.toml");
    std::fs::write(&g, "[[node]]\nid = \"s\"\nkind = \"test.sorce\"\n").unwrap();
    let o = run(&["check", g.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let expected = format!(
        "error: {}:3:8: unknown stage kind \"test.sorce\"; did you mean \"test.source\"?; run `smrun stages` to list them\n",
        g.display()
    );
    assert_eq!(String::from_utf8_lossy(&o.stderr), expected);
    // Not text at all: the first byte that is not UTF-8 is placed.
    std::fs::write(&g, b"[graph]\nname = \"a\xff\"\n").unwrap();
    let o = run(&["check", g.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let expected = format!(
        "error: {}:2:10: invalid graph file: not UTF-8 text (byte 17 is 0xff)\n",
        g.display()
    );
    assert_eq!(String::from_utf8_lossy(&o.stderr), expected);
}

#[test]
fn run_rejects_bad_overrides_and_missing_files_with_exit_code_2() {
    let o = run(&["tests/graphs/pipe.toml", "--set", "source.frame=3"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains(
        "--set source.frame=3: node \"source\" (test.source) has no parameter \"frame\"; did you mean \"frames\"?"
    ));
    let o = run(&["check", "tests/graphs/does-not-exist.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o).contains("tests/graphs/does-not-exist.toml: cannot read graph file"),
        "{}",
        text(&o)
    );
    let o = run(&["graphs/paper.toml", "--input", "/nonexistent/walk"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        "error: --input /nonexistent/walk: no such file or directory\n"
    );
    // `check` refuses what a start would: parameter ranges come from the descriptors.
    let o = run(&["check", "graphs/paper.toml", "--set", "sampler.budget=-5"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        "error: --set sampler.budget=-5: parameter \"budget\" of node \"sampler\" (sampler.iterative) must be >= 0, found -5\n"
    );
    let o = run(&[
        "check",
        "graphs/paper.toml",
        "--set",
        "align.depth_window=99",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        "error: --set align.depth_window=99: parameter \"depth_window\" of node \"align\" (align.mst) must lie in [0, 16], found 99\n"
    );
    // A path parameter that names nothing (a declared input is checked once --input is given).
    let o = run(&[
        "check",
        "graphs/paper-rgb.toml",
        "--set",
        "depth.manifest=\"/nonexistent/manifest.toml\"",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        "error: parameter \"manifest\" of node \"depth\" (depth.model): /nonexistent/manifest.toml: no such file or directory\n"
    );
    let o = run(&["chek", "graphs/paper.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        "error: unrecognized subcommand 'chek'\n\n  tip: a similar subcommand exists: 'check'\n\nUsage: smrun <COMMAND>\n\nFor more information, try '--help'.\n"
    );
    let o = run(&["tests/graphs/pipe.toml", "--query", "how many?"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o).contains("--query: graph tests/graphs/pipe.toml declares no query parameter"),
        "{}",
        text(&o)
    );
}

#[test]
fn bench_align_rejects_a_depth_window_noise_out_of_range_with_exit_code_2() {
    let o = run(&[
        "bench",
        "align",
        "--scenes",
        "tests/graphs",
        "--depth-window",
        "3",
        "--depth-window-noise",
        "1.5",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("--depth-window-noise must be in (0, 1], got 1.5"),
        "{}",
        text(&o)
    );
}

#[test]
fn graph_prints_mermaid_and_stages_lists_kinds() {
    let o = run(&["graph", "tests/graphs/pipe.toml"]);
    assert!(o.status.success());
    let m = String::from_utf8_lossy(&o.stdout);
    assert!(m.starts_with("flowchart LR"), "{m}");
    assert!(m.contains("source -- \"frames → in\" --> relay"), "{m}");
    let o = run(&["stages"]);
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("test.source"), "{s}");
    assert!(s.contains("param frames"), "{s}");
}

#[test]
fn every_shipped_graph_validates() {
    let dir = repo_root().join("graphs");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let o = run(&["check", p.to_str().unwrap()]);
            assert!(o.status.success(), "{}: {}", p.display(), text(&o));
            n += 1;
        }
    }
    assert!(
        n >= 9,
        "expected the demo, paper and ablation graphs, found {n}"
    );
}

#[test]
fn eval_answers_over_saved_memories_and_checks_the_answerer() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene");
    render_random_scene(&scene, 12);
    let name = sm_scene::SceneDir::open(&scene).unwrap().name();
    let scene_arg = scene.to_str().unwrap();
    // An earlier run's memories, laid out as `smrun eval --out` saves them.
    let saved = dir.path().join("earlier");
    std::fs::create_dir_all(saved.join("runs").join(&name)).unwrap();
    std::fs::copy(
        scene.join("gt/memory.json"),
        saved.join("runs").join(&name).join("memory.json"),
    )
    .unwrap();
    let gt = dir.path().join("gt");
    let o = run(&[
        "eval",
        "--ground-truth-memory",
        "--scenes",
        scene_arg,
        "--out",
        gt.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let again = dir.path().join("again");
    let o = run(&[
        "eval",
        "--memories-from",
        saved.to_str().unwrap(),
        "--scenes",
        scene_arg,
        "--out",
        again.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let overall = |p: &std::path::Path| read_json(&p.join("results.json"))["overall"].as_f64();
    assert!(overall(&gt).is_some());
    assert_eq!(overall(&again), overall(&gt), "same memory, same scores");
    // A missing saved memory scores zero and is reported, never silently skipped.
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = run(&[
        "eval",
        "--memories-from",
        empty.to_str().unwrap(),
        "--scenes",
        scene_arg,
        "--out",
        dir.path().join("none").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("memory.json"), "{}", text(&o));
    // The llama answerer needs its model: a usage error, exit code 2.
    let o = run(&[
        "eval",
        "--ground-truth-memory",
        "--answerer",
        "llama",
        "--scenes",
        scene_arg,
        "--out",
        dir.path().join("llama").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("--answerer llama needs --model PATH (a GGUF file)"),
        "{}",
        text(&o)
    );
}

/// `smrun ask` refuses a question its reasoner cannot parse (exit 2, naming the flag), and
/// answers one it can.
#[test]
fn ask_refuses_an_empty_or_unparseable_question() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    render_random_scene(&scene, 4);
    let memory = scene.join("gt/memory.json");
    let memory = memory.to_str().unwrap();
    let o = run(&["ask", "--memory", memory, "--question", "  ", "--json"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        "error: --question is empty\n"
    );
    let o = run(&[
        "ask",
        "--memory",
        memory,
        "--question",
        "blah blah",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        "error: --question: cannot parse the question \"blah blah\": no known question template matches\n"
    );
    let o = run(&[
        "ask",
        "--memory",
        memory,
        "--question",
        "How many chair(s) are in this room?",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert!(v["answer"].is_number(), "{v}");
}

/// `check --input` (and every start, before any process) checks the scene directory:
/// frame sizes, depth numbering, and depth the graph needs but the scene lacks.
#[test]
fn check_with_input_finds_what_the_run_would_fail_on() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    render_random_scene(&scene, 4);
    let dir = scene.to_str().unwrap();
    let o = run(&["check", "graphs/paper.toml", "--input", dir]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));

    std::fs::remove_file(scene.join("depth/000002.png")).unwrap();
    let o = run(&["check", "graphs/paper.toml", "--input", dir]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        format!(
            "error: node \"source\" (source.scene): {dir}/depth/000003.png: field `file name`: images must be numbered from 000000 without gaps or duplicates; expected index 2\n"
        )
    );

    std::fs::remove_dir_all(scene.join("depth")).unwrap();
    let o = run(&["check", "graphs/paper.toml", "--input", dir]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        format!(
            "error: {dir}: no depth/ folder, but \"segment\" (segment.depth), \"align\" (align.mst), \"refine\" (refine.geometry) need source/depth; for frames only, run graphs/paper-rgb.toml (depth from a model)\n"
        )
    );

    let camera = scene.join("camera.json");
    let text_before = std::fs::read_to_string(&camera).unwrap();
    let mut cam: serde_json::Value = serde_json::from_str(&text_before).unwrap();
    let width = cam["width"].as_u64().unwrap();
    let height = cam["height"].as_u64().unwrap();
    cam["width"] = serde_json::json!(width * 2);
    cam["cx"] = serde_json::json!(width as f64);
    std::fs::write(&camera, cam.to_string()).unwrap();
    let o = run(&["graphs/paper-rgb.toml", "--input", dir]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        format!(
            "error: node \"source\" (source.scene): {dir}/frames/000000.png: field `size`: {width}x{height} differs from camera.json's {}x{height}\n",
            width * 2
        )
    );
}

/// docs/PIPELINE.md's reference section is exactly what the descriptors say
/// (`smrun stages --markdown`), so it cannot drift from the code.
#[test]
fn the_pipeline_reference_is_generated_from_the_descriptors() {
    let marker = "<!-- generated by `smrun stages --markdown`: edit the descriptors, then run tools/pipeline-reference.sh -->\n\n";
    let doc = std::fs::read_to_string(repo_root().join("docs/PIPELINE.md")).unwrap();
    let at = doc
        .find(marker)
        .expect("docs/PIPELINE.md has no generated reference marker");
    let o = run(&["stages", "--markdown"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let generated = String::from_utf8_lossy(&o.stdout);
    assert!(
        doc[at + marker.len()..] == *generated,
        "docs/PIPELINE.md's reference is out of date: run tools/pipeline-reference.sh"
    );
}
