//! Graph validation: one test per error class, each locking the exact message and position.

use std::path::Path;

use sm_graph::{
    parse_graph, Graph, GraphError, Override, ParamDecl, ParamType, PortDecl, Registry,
    StageDescriptor,
};

const SOURCE: StageDescriptor = StageDescriptor {
    kind: "source.scene",
    binary: "sm-source",
    doc: "reads a scene",
    inputs: &[],
    outputs: &[
        PortDecl::output("frames", "Frame", "video frames"),
        PortDecl::output("depth", "Depth", "depth maps"),
    ],
    params: &[
        ParamDecl::new("path", ParamType::Path, None, "scene directory"),
        ParamDecl::new("fps", ParamType::Float, Some("30.0"), "frame rate"),
    ],
};

const SAMPLER: StageDescriptor = StageDescriptor {
    kind: "sampler.iterative",
    binary: "sm-sampler",
    doc: "Algorithm 1",
    inputs: &[
        PortDecl::input("frames", "Frame", "video frames"),
        PortDecl::optional("control", "Control", "budget changes"),
        PortDecl::client("detector", "DetectService", true, "scores frames").feedback(),
    ],
    outputs: &[PortDecl::output("keyframes", "KeyFrames", "selection")],
    params: &[
        ParamDecl::new("window", ParamType::Int, Some("3"), "r"),
        ParamDecl::new("gamma", ParamType::Float, Some("1.5"), "threshold"),
        ParamDecl::new(
            "mode",
            ParamType::Enum(&["fast", "exact"]),
            Some("\"fast\""),
            "mode",
        ),
    ],
};

const DETECT: StageDescriptor = StageDescriptor {
    kind: "detect.centernet",
    binary: "sm-perceive",
    doc: "CenterNet",
    inputs: &[
        PortDecl::input("frames", "Frame", "frames"),
        PortDecl::optional("keyframes", "KeyFrames", "kf"),
    ],
    outputs: &[
        PortDecl::server("score", "DetectService", "scores frames"),
        PortDecl::output("keyframes", "KeyFrames", "x"),
    ],
    params: &[],
};

fn registry() -> Registry {
    let mut r = Registry::new();
    r.extend(&[SOURCE, SAMPLER, DETECT]);
    r
}

fn check(text: &str) -> Result<Graph, GraphError> {
    parse_graph(Path::new("g.toml"), text, &registry(), &[])
}

fn err(text: &str) -> String {
    match check(text) {
        Ok(_) => panic!("graph unexpectedly valid:\n{text}"),
        Err(e) => e.to_string(),
    }
}

const GOOD: &str = r#"[graph]
name = "t"
input = "src.path"

[[node]]
id = "src"
kind = "source.scene"
params = { path = "scenes/a" }

[[node]]
id = "det"
kind = "detect.centernet"
inputs = { frames = "src/frames" }

[[node]]
id = "sam"
kind = "sampler.iterative"
params = { window = 4 }
inputs = { frames = "src/frames", detector = "det/score" }
"#;

#[test]
fn valid_graph_fills_defaults_and_resolves_paths() {
    let g = check(GOOD).unwrap();
    assert_eq!(g.name, "t");
    assert_eq!(g.nodes.len(), 3);
    let sam = &g.nodes[2];
    assert_eq!(sam.params["window"], 4);
    assert_eq!(sam.params["gamma"], 1.5);
    assert_eq!(sam.params["mode"], "fast");
    assert_eq!(g.nodes[0].params["path"], "scenes/a");
    assert_eq!(
        sam.inputs["detector"],
        ("det".to_string(), "score".to_string())
    );
    assert_eq!(g.input_params, vec!["src.path".to_string()]);
}

#[test]
fn node_configs_count_consumers_and_name_services() {
    let g = check(GOOD).unwrap();
    let cfgs = sm_graph::node_configs(&g, &registry(), "r1", Path::new("/tmp/out"), "iox2_r1_");
    let src = &cfgs[0];
    assert_eq!(src.outputs["frames"].consumers, 2);
    assert_eq!(src.outputs["depth"].consumers, 0);
    assert_eq!(src.outputs["frames"].service, "sm/r1/src/frames");
    let sam = &cfgs[2];
    assert!(sam.inputs["detector"].service_port);
    assert_eq!(sam.inputs["frames"].service, "sm/r1/src/frames");
    let json = serde_json::to_string(sam).unwrap();
    let back: sm_graph::NodeConfig = serde_json::from_str(&json).unwrap();
    assert_eq!(&back, sam);
}

#[test]
fn toml_syntax_error() {
    assert_eq!(
        err("[[node]\nid = 1\n"),
        "g.toml:1:8: invalid graph file: unclosed array table, expected `]`"
    );
}

#[test]
fn unknown_top_level_key() {
    let e = err("[grap]\nname = \"x\"\n");
    assert_eq!(
        e,
        "g.toml:1:2: invalid graph file: unknown field `grap`, expected one of `graph`, `node`, `hosts`"
    );
}

#[test]
fn missing_kind_field() {
    let e = err("[[node]]\nid = \"a\"\n");
    assert_eq!(e, "g.toml:1:1: invalid graph file: missing field `kind`");
}

#[test]
fn no_nodes() {
    assert_eq!(
        err("[graph]\nname = \"x\"\n"),
        "g.toml: graph has no nodes; expected at least one [[node]] table"
    );
}

#[test]
fn unknown_stage_kind_with_suggestion() {
    let e = err("[[node]]\nid = \"s\"\nkind = \"sampler.iterativ\"\n");
    assert_eq!(
        e,
        "g.toml:3:8: unknown stage kind \"sampler.iterativ\"; did you mean \"sampler.iterative\"?; run `smrun stages` to list them"
    );
}

#[test]
fn duplicate_ids() {
    let e = err("[[node]]\nid = \"a\"\nkind = \"source.scene\"\nparams = { path = \"x\" }\n[[node]]\nid = \"a\"\nkind = \"source.scene\"\nparams = { path = \"y\" }\n");
    assert_eq!(
        e,
        "g.toml:6:6: duplicate node id \"a\" (first defined at line 2)"
    );
}

#[test]
fn invalid_id() {
    let e = err("[[node]]\nid = \"9a\"\nkind = \"source.scene\"\nparams = { path = \"x\" }\n");
    assert_eq!(e, "g.toml:2:6: invalid node id \"9a\"; expected letters, digits, '_' or '-', starting with a letter");
}

fn with_sampler(params: &str, inputs: &str) -> String {
    format!(
        "[[node]]\nid = \"src\"\nkind = \"source.scene\"\nparams = {{ path = \"x\" }}\n[[node]]\nid = \"det\"\nkind = \"detect.centernet\"\ninputs = {{ frames = \"src/frames\" }}\n[[node]]\nid = \"sam\"\nkind = \"sampler.iterative\"\nparams = {{ {params} }}\ninputs = {{ {inputs} }}\n"
    )
}

#[test]
fn unknown_input_port() {
    let e = err(&with_sampler(
        "",
        "frames = \"src/frames\", detector = \"det/score\", framez = \"src/frames\"",
    ));
    assert_eq!(
        e,
        "g.toml:13:59: node \"sam\" (sampler.iterative) has no input port \"framez\"; did you mean \"frames\"?; expected one of: frames, control, detector"
    );
}

#[test]
fn unconnected_required_port() {
    let e = err(&with_sampler("", "frames = \"src/frames\""));
    assert_eq!(e, "g.toml:10:6: node \"sam\" (sampler.iterative): required input \"detector\" (DetectService) is not connected");
}

#[test]
fn wire_syntax() {
    let e = err(&with_sampler(
        "",
        "frames = \"src\", detector = \"det/score\"",
    ));
    assert_eq!(
        e,
        "g.toml:13:21: input \"frames\" of node \"sam\": expected \"node/port\", found \"src\""
    );
}

#[test]
fn wire_to_unknown_node() {
    let e = err(&with_sampler(
        "",
        "frames = \"sorce/frames\", detector = \"det/score\"",
    ));
    assert_eq!(e, "g.toml:13:21: input \"frames\" of node \"sam\" refers to unknown node \"sorce\"; did you mean \"src\"?");
}

#[test]
fn wire_to_unknown_output() {
    let e = err(&with_sampler(
        "",
        "frames = \"src/frame\", detector = \"det/score\"",
    ));
    assert_eq!(
        e,
        "g.toml:13:21: node \"src\" (source.scene) has no output port \"frame\"; did you mean \"frames\"?; expected one of: frames, depth"
    );
}

#[test]
fn port_type_mismatch() {
    let e = err(&with_sampler(
        "",
        "frames = \"src/depth\", detector = \"det/score\"",
    ));
    assert_eq!(e, "g.toml:13:21: input \"frames\" of node \"sam\" expects Frame but \"src/depth\" produces Depth");
}

#[test]
fn stream_wired_to_service_is_a_mismatch() {
    let e = err(&with_sampler(
        "",
        "frames = \"src/frames\", detector = \"det/keyframes\"",
    ));
    assert_eq!(
        e,
        "g.toml:13:46: input \"detector\" of node \"sam\" expects service DetectService but \"det/keyframes\" produces KeyFrames"
    );
}

#[test]
fn unknown_parameter() {
    let e = err(&with_sampler(
        "gama = 1.0",
        "frames = \"src/frames\", detector = \"det/score\"",
    ));
    assert_eq!(
        e,
        "g.toml:12:12: node \"sam\" (sampler.iterative) has no parameter \"gama\"; did you mean \"gamma\"?; expected one of: window, gamma, mode"
    );
}

#[test]
fn ill_typed_parameter() {
    let e = err(&with_sampler(
        "window = \"3\"",
        "frames = \"src/frames\", detector = \"det/score\"",
    ));
    assert_eq!(
        e,
        "g.toml:12:21: parameter \"window\" of node \"sam\" expects int, found string \"3\""
    );
}

#[test]
fn enum_parameter() {
    let e = err(&with_sampler(
        "mode = \"slow\"",
        "frames = \"src/frames\", detector = \"det/score\"",
    ));
    assert_eq!(e, "g.toml:12:19: parameter \"mode\" of node \"sam\" expects one of \"fast\", \"exact\", found string \"slow\"");
}

#[test]
fn missing_parameter() {
    let e = err("[[node]]\nid = \"src\"\nkind = \"source.scene\"\n");
    assert_eq!(
        e,
        "g.toml:2:6: node \"src\" (source.scene) is missing required parameter \"path\" (path)"
    );
}

#[test]
fn cycle_is_rejected_unless_feedback() {
    let text = "[[node]]\nid = \"src\"\nkind = \"source.scene\"\nparams = { path = \"x\" }\n[[node]]\nid = \"a\"\nkind = \"detect.centernet\"\ninputs = { frames = \"src/frames\", keyframes = \"b/keyframes\" }\n[[node]]\nid = \"b\"\nkind = \"detect.centernet\"\ninputs = { frames = \"src/frames\", keyframes = \"a/keyframes\" }\n";
    assert_eq!(
        err(text),
        "g.toml:8:47: cycle in the graph: a -> b -> a; only inputs declared as feedback may close a cycle"
    );
    // The sampler <-> detector loop goes through a feedback port and is accepted.
    assert!(check(GOOD).is_ok());
}

#[test]
fn several_errors_are_reported_in_file_order() {
    let e = err(&with_sampler(
        "gama = 1.0, window = 2.5",
        "frames = \"src/depth\", detector = \"det/score\"",
    ));
    let lines: Vec<&str> = e.lines().collect();
    assert_eq!(lines.len(), 3, "{e}");
    assert!(lines[0].starts_with("g.toml:12:12:"));
    assert!(lines[1].starts_with("g.toml:12:33:"));
    assert!(lines[2].starts_with("g.toml:13:21:"));
}

#[test]
fn overrides_are_validated_and_applied() {
    let o = Override::parse("sam.gamma=2").unwrap();
    let g = parse_graph(Path::new("g.toml"), GOOD, &registry(), &[o]).unwrap();
    assert_eq!(g.nodes[2].params["gamma"], 2.0);

    let bad = Override::parse("sam.gamma=\"high\"").unwrap();
    let e = parse_graph(Path::new("g.toml"), GOOD, &registry(), &[bad]).unwrap_err();
    assert_eq!(e.to_string(), "--set sam.gamma=\"high\": parameter \"gamma\" of node \"sam\" expects float, found string \"high\"");

    let unknown = Override::parse("sma.gamma=2").unwrap();
    let e = parse_graph(Path::new("g.toml"), GOOD, &registry(), &[unknown]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "--set sma.gamma=2: unknown node \"sma\"; did you mean \"sam\"?"
    );

    assert_eq!(
        Override::parse("samgamma").unwrap_err().to_string(),
        "--set samgamma: expected NODE.PARAM=VALUE"
    );
}

#[test]
fn mermaid_lists_nodes_and_wires() {
    let g = check(GOOD).unwrap();
    let m = sm_graph::mermaid(&g);
    assert!(m.starts_with("flowchart LR\n"));
    assert!(m.contains("src -- \"frames\" --> det"));
    assert!(m.contains("det -- \"score → detector\" --> sam"));
}

/// A descriptor whose default does not parse as its type is reported, never turned into a
/// null parameter.
#[test]
fn a_malformed_default_is_an_error() {
    const BAD: StageDescriptor = StageDescriptor {
        kind: "bad.default",
        binary: "sm-bad",
        doc: "a descriptor bug",
        inputs: &[],
        outputs: &[],
        params: &[ParamDecl::new(
            "n",
            ParamType::Int,
            Some("\"three\""),
            "a count",
        )],
    };
    let mut r = Registry::new();
    r.extend(&[BAD]);
    let e = parse_graph(
        Path::new("g.toml"),
        "[[node]]\nid = \"b\"\nkind = \"bad.default\"\n",
        &r,
        &[],
    )
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "g.toml:2:6: stage kind bad.default declares parameter \"n\" with default \"three\", which is not int"
    );
}

#[test]
fn nodes_are_placed_on_their_hosts_and_the_rest_on_the_local_one() {
    let g = check(
        r#"
[hosts.gpu]
listen = ["tcp/0.0.0.0:7447"]

[hosts.local]
connect = ["tcp/10.0.0.2:7447"]

[[node]]
id = "source"
kind = "source.scene"
params = { path = "." }

[[node]]
id = "detect"
kind = "detect.centernet"
host = "gpu"
inputs = { frames = "source/frames" }
"#,
    )
    .expect("valid");
    let host = |id: &str| g.nodes.iter().find(|n| n.id == id).map(|n| n.host.clone());
    assert_eq!(host("source").as_deref(), Some(sm_graph::LOCAL_HOST));
    assert_eq!(host("detect").as_deref(), Some("gpu"));
    assert_eq!(g.hosts.len(), 2);
    assert_eq!(g.hosts["gpu"].listen, ["tcp/0.0.0.0:7447"]);
    assert_eq!(g.hosts["local"].connect, ["tcp/10.0.0.2:7447"]);
    // A graph that names no host has the local one only.
    let one =
        check("[[node]]\nid = \"source\"\nkind = \"source.scene\"\nparams = { path = \".\" }\n")
            .expect("valid");
    assert_eq!(one.hosts.keys().collect::<Vec<_>>(), ["local"]);
}

/// Source and sampler on the local host, the detector (a stream reader and a scoring
/// server) on "gpu".
const SPLIT: &str = r#"[graph]
name = "split"

[hosts.gpu]
listen = ["tcp/0.0.0.0:7447"]

[hosts.local]
connect = ["tcp/10.0.0.2:7447"]

[[node]]
id = "src"
kind = "source.scene"
params = { path = "." }

[[node]]
id = "det"
kind = "detect.centernet"
host = "gpu"
inputs = { frames = "src/frames" }

[[node]]
id = "sam"
kind = "sampler.iterative"
inputs = { frames = "src/frames", detector = "det/score" }
"#;

#[test]
fn each_host_starts_its_nodes_and_a_bridge_for_the_edges_that_leave_it() {
    let g = check(SPLIT).expect("valid");
    let out = Path::new("/tmp/out");
    let local = sm_graph::host_configs(&g, &registry(), "local", "r1", out, "iox2_r1_");
    let ids: Vec<&str> = local.iter().map(|c| c.id.as_str()).collect();
    assert_eq!(ids, ["src", "sam", "bridge"]);
    // The sampler reads the frames here; the bridge forwards them to gpu.
    assert_eq!(local[0].outputs["frames"].consumers, 2);
    let bridge = &local[2];
    assert_eq!(bridge.kind, sm_graph::BRIDGE_KIND);
    assert_eq!(bridge.inputs["src/frames"].service, "sm/r1/src/frames");
    assert!(!bridge.inputs["src/frames"].service_port);
    // The remote scoring server is served here, under its own service name, to one client.
    let score = &bridge.outputs["det/score"];
    assert!(score.service_port);
    assert_eq!(score.service, "sm/r1/det/score");
    assert_eq!(score.consumers, 1);
    assert!(!bridge.outputs.contains_key("det/keyframes"));
    let params: sm_graph::BridgeParams = serde_json::from_value(bridge.params.clone()).unwrap();
    assert_eq!(params.host, "local");
    assert_eq!(params.peers, ["gpu"]);
    assert_eq!(params.connect, ["tcp/10.0.0.2:7447"]);
    assert!(params.listen.is_empty());
    assert_eq!(params.key_prefix, "sm/split");
    assert_eq!(params.readers["src/frames"], ["gpu"]);
    assert_eq!(params.writers["det/score"], "gpu");

    let gpu = sm_graph::host_configs(&g, &registry(), "gpu", "r2", out, "iox2_r2_");
    let ids: Vec<&str> = gpu.iter().map(|c| c.id.as_str()).collect();
    assert_eq!(ids, ["det", "bridge"]);
    // The detector's only client is the bridge, which asks on behalf of the sampler.
    assert_eq!(gpu[0].outputs["score"].consumers, 1);
    assert_eq!(gpu[0].inputs["frames"].service, "sm/r2/src/frames");
    let bridge = &gpu[1];
    assert_eq!(bridge.outputs["src/frames"].consumers, 1);
    assert!(bridge.inputs["det/score"].service_port);
    let params: sm_graph::BridgeParams = serde_json::from_value(bridge.params.clone()).unwrap();
    assert_eq!(params.readers["det/score"], ["local"]);
    assert_eq!(params.writers["src/frames"], "local");
    assert_eq!(params.listen, ["tcp/0.0.0.0:7447"]);

    // One host: every node, no bridge, the same as node_configs.
    let one = check(GOOD).unwrap();
    assert_eq!(
        sm_graph::host_configs(&one, &registry(), "local", "r1", out, "p"),
        sm_graph::node_configs(&one, &registry(), "r1", out, "p")
    );
}

#[test]
fn the_bridge_takes_an_id_no_node_has() {
    let text = SPLIT.replace("id = \"sam\"", "id = \"bridge\"");
    let g = check(&text).expect("valid");
    let local = sm_graph::host_configs(&g, &registry(), "local", "r1", Path::new("/o"), "p");
    let ids: Vec<&str> = local.iter().map(|c| c.id.as_str()).collect();
    assert_eq!(ids, ["src", "bridge", "bridge-1"]);
}

#[test]
fn mermaid_draws_each_hosts_nodes_in_a_box_of_its_own() {
    let m = sm_graph::mermaid(&check(SPLIT).expect("valid"));
    let gpu = m
        .find("    subgraph host_gpu[\"host gpu\"]\n        det[")
        .expect(&m);
    let local = m
        .find("    subgraph host_local[\"host local\"]\n        src[")
        .expect(&m);
    assert!(gpu < local, "{m}");
    assert_eq!(m.matches("\n    end\n").count(), 2, "{m}");
    assert!(
        m.contains("    det -- \"score → detector\" --> sam\n"),
        "{m}"
    );
}
