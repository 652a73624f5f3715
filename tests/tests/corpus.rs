//! The bad-input corpus: every case is one `smrun` command a user could get wrong, the exit
//! code it must end with and the exact text it must print on stderr (stdout stays empty).
//! Cases are data (`CASES` below); the runner executes all of them and fails once, listing
//! every case whose behaviour differs. tests/corpus/README.md says how to add or update one.

use crate::common;

use std::collections::BTreeMap;
use std::io::{self, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{bin_dir, repo_root, run, text};

/// One bad input.
struct Case {
    /// `group/name`; the group is what the summary counts.
    name: &'static str,
    /// The mistake, in one line.
    why: &'static str,
    /// What is written into the case's folder `{tmp}` before the command runs.
    files: &'static [Op],
    /// `smrun`'s arguments; `{tmp}`, `{scene}` and `{repo}` are replaced (see below).
    args: &'static [&'static str],
    /// The exit code.
    code: i32,
    /// stderr without its final newline, with the case's folder written `{tmp}`, the
    /// rendered scene's `{scene}` and the repository root `{repo}`.
    stderr: &'static str,
}

/// A file operation inside the case's folder (paths relative to it).
enum Op {
    /// Writes a text file.
    Text(&'static str, &'static str),
    /// Writes a file of raw bytes.
    Bytes(&'static str, &'static [u8]),
    /// Copies a user's recording to this folder: `camera.json`, `frames/` and `depth/` of the
    /// scene rendered for the whole corpus (`{scene}`), without its ground truth.
    Scene(&'static str),
    /// Removes a file or a folder.
    Remove(&'static str),
    Rename(&'static str, &'static str),
    Copy(&'static str, &'static str),
    /// Keeps only the first bytes of a file.
    Truncate(&'static str, u64),
    /// Writes a one-colour PNG of this pixel format and size.
    Png(&'static str, Pixels, u32, u32),
}

#[derive(Clone, Copy)]
enum Pixels {
    Rgb8,
    Luma8,
    Luma16,
}

/// `smrun check {tmp}/g.toml` on a graph file with this text: exit code 2.
macro_rules! graph {
    ($name:literal, $why:literal, $text:expr, $stderr:expr $(,)?) => {
        Case {
            name: $name,
            why: $why,
            files: &[Op::Text("g.toml", $text)],
            args: &["check", "{tmp}/g.toml"],
            code: 2,
            stderr: $stderr,
        }
    };
}

/// `smrun check graphs/paper.toml --set ARG`: exit code 2.
macro_rules! set {
    ($name:literal, $why:literal, $arg:literal, $stderr:expr $(,)?) => {
        Case {
            name: $name,
            why: $why,
            files: &[],
            args: &["check", "graphs/paper.toml", "--set", $arg],
            code: 2,
            stderr: $stderr,
        }
    };
}

/// `smrun check graphs/paper.toml --input {tmp}/scene` on a copy of the rendered scene
/// changed by these operations: exit code 2.
macro_rules! scene {
    ($name:literal, $why:literal, [$($op:expr),* $(,)?], $stderr:expr $(,)?) => {
        Case {
            name: $name,
            why: $why,
            files: &[Op::Scene("scene"), $($op),*],
            args: &["check", "graphs/paper.toml", "--input", "{tmp}/scene"],
            code: 2,
            stderr: $stderr,
        }
    };
}

/// `smrun ask --memory MEMORY --question QUESTION` after writing these files: exit code 2.
macro_rules! ask {
    ($name:literal, $why:literal, [$($op:expr),* $(,)?], $memory:literal, $question:literal, $stderr:expr $(,)?) => {
        Case {
            name: $name,
            why: $why,
            files: &[$($op),*],
            args: &["ask", "--memory", $memory, "--question", $question],
            code: 2,
            stderr: $stderr,
        }
    };
}

/// Graph-file fragments the cases build on.
macro_rules! test_source {
    () => {
        "[[node]]\nid = \"source\"\nkind = \"test.source\"\n\n"
    };
}

/// A test source on the local host and a relay on host "gpu", which listens.
const TWO_HOSTS: &str = concat!(
                "[hosts.gpu]\nlisten = [\"tcp/0.0.0.0:7447\"]\n[hosts.local]\nconnect = [\"tcp/10.0.0.2:7447\"]\n\n",
                test_source!(),
                "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\nhost = \"gpu\"\ninputs = { in = \"source/frames\" }\n"
            );
macro_rules! scene_source {
    () => {
        "[[node]]\nid = \"source\"\nkind = \"source.scene\"\nparams = { path = \"scene\" }\n"
    };
}
/// A scene source and CenterNet on its frames (8 lines).
macro_rules! detect_head {
    () => {
        concat!(
            scene_source!(),
            "[[node]]\nid = \"detect\"\nkind = \"detect.centernet\"\n",
            "inputs = { frames = \"source/frames\" }\n"
        )
    };
}
/// A question and a saved memory (8 lines).
macro_rules! query_memory {
    () => {
        concat!(
            "[[node]]\nid = \"q\"\nkind = \"source.query\"\nparams = { text = \"x\" }\n",
            "[[node]]\nid = \"m\"\nkind = \"source.memory\"\nparams = { path = \"mem.json\" }\n"
        )
    };
}

const ASK_Q: &str = "How many chair(s) are in this room?";

static CASES: &[Case] = &[
    // ---- The graph file: TOML syntax and shape -------------------------------------------
    graph!(
        "toml/unclosed_string",
        "a string value that is never closed",
        "[graph]\nname = \"a\n",
        "error: {tmp}/g.toml:2:10: invalid graph file: invalid basic string, expected `\"`",
    ),
    graph!(
        "toml/unclosed_table_header",
        "a table header without its closing bracket",
        "[graph\nname = \"a\"\n",
        "error: {tmp}/g.toml:1:7: invalid graph file: unclosed table, expected `]`",
    ),
    graph!(
        "toml/duplicate_key",
        "the same key twice in [graph]",
        "[graph]\nname = \"a\"\nname = \"b\"\n",
        "error: {tmp}/g.toml:3:1: invalid graph file: duplicate key",
    ),
    graph!(
        "toml/duplicate_param",
        "the same parameter twice in [node.params]",
        "[[node]]\nid = \"s\"\nkind = \"test.source\"\n[node.params]\nframes = 3\nframes = 4\n",
        "error: {tmp}/g.toml:6:1: invalid graph file: duplicate key",
    ),
    graph!(
        "toml/params_inline_and_table",
        "inline params and a [node.params] table in one node",
        "[[node]]\nid = \"s\"\nkind = \"test.source\"\nparams = { frames = 3 }\n[node.params]\nwidth = 4\n",
        "error: {tmp}/g.toml:5:7: invalid graph file: duplicate key",
    ),
    graph!(
        "toml/unquoted_string",
        "a string value written without quotes",
        "[graph]\nname = chair\n",
        "error: {tmp}/g.toml:2:8: invalid graph file: string values must be quoted, expected literal string",
    ),
    graph!(
        "toml/garbage_after_value",
        "two key/value pairs on one line; columns count characters, not bytes",
        "[graph]\nname = \"Café ☕\" ; kind = \"x\"\n",
        "error: {tmp}/g.toml:2:17: invalid graph file: unexpected key or value, expected newline, `#`",
    ),
    graph!(
        "toml/empty_file",
        "an empty graph file",
        "",
        "error: {tmp}/g.toml: graph has no nodes; expected at least one [[node]] table",
    ),
    graph!(
        "toml/header_only",
        "a [graph] table and no node",
        "[graph]\nname = \"x\"\n",
        "error: {tmp}/g.toml: graph has no nodes; expected at least one [[node]] table",
    ),
    graph!(
        "toml/comments_only",
        "a file of comments and blank lines",
        "# nothing yet\n\n",
        "error: {tmp}/g.toml: graph has no nodes; expected at least one [[node]] table",
    ),
    Case {
        name: "toml/not_utf8_latin1",
        why: "a Latin-1 comment: the first byte that is not UTF-8 is placed",
        files: &[Op::Bytes(
            "g.toml",
            b"# Caf\xe9 graph\n[[node]]\nid = \"s\"\nkind = \"test.source\"\n",
        )],
        args: &["check", "{tmp}/g.toml"],
        code: 2,
        stderr: "error: {tmp}/g.toml:1:6: invalid graph file: not UTF-8 text (byte 5 is 0xe9)",
    },
    Case {
        name: "toml/not_utf8_trailing_bytes",
        why: "binary junk after the last node",
        files: &[Op::Bytes(
            "g.toml",
            b"[[node]]\nid = \"s\"\nkind = \"test.source\"\nparams = { frames = 3 }\n\xff\xfe",
        )],
        args: &["check", "{tmp}/g.toml"],
        code: 2,
        stderr: "error: {tmp}/g.toml:5:1: invalid graph file: not UTF-8 text (byte 63 is 0xff)",
    },
    Case {
        name: "toml/utf16",
        why: "a graph saved as UTF-16 by an editor",
        files: &[Op::Bytes("g.toml", b"\xff\xfe[\x00[\x00n\x00")],
        args: &["check", "{tmp}/g.toml"],
        code: 2,
        stderr: "error: {tmp}/g.toml:1:1: invalid graph file: not UTF-8 text (byte 0 is 0xff)",
    },
    Case {
        name: "toml/directory_as_graph",
        why: "the graphs folder instead of a graph file",
        files: &[],
        args: &["check", "graphs"],
        code: 2,
        stderr: "error: graphs: cannot read graph file: Is a directory (os error 21)",
    },
    Case {
        name: "toml/directory_as_graph_run",
        why: "`smrun DIR` runs nothing and names the folder",
        files: &[],
        args: &["graphs"],
        code: 2,
        stderr: "error: graphs: cannot read graph file: Is a directory (os error 21)",
    },
    Case {
        name: "toml/missing_file",
        why: "a graph file that does not exist",
        files: &[],
        args: &["check", "{tmp}/nope.toml"],
        code: 2,
        stderr: "error: {tmp}/nope.toml: cannot read graph file: No such file or directory (os error 2)",
    },
    graph!(
        "toml/unknown_top_level_table",
        "[graphs] for [graph]",
        "[graphs]\nname = \"x\"\n[[node]]\nid = \"s\"\nkind = \"test.source\"\n",
        "error: {tmp}/g.toml:1:2: invalid graph file: unknown field `graphs`, expected one of `graph`, `node`, `hosts`",
    ),
    graph!(
        "toml/unknown_top_level_key",
        "a `nodes` key for [[node]] tables",
        "nodes = []\n[[node]]\nid = \"s\"\nkind = \"test.source\"\n",
        "error: {tmp}/g.toml:1:1: invalid graph file: unknown field `nodes`, expected one of `graph`, `node`, `hosts`",
    ),
    graph!(
        "toml/unknown_graph_key",
        "a typo in a [graph] key",
        "[graph]\nnam = \"x\"\n[[node]]\nid = \"s\"\nkind = \"test.source\"\n",
        "error: {tmp}/g.toml:2:1: invalid graph file: unknown field `nam`, expected one of `name`, `description`, `input`, `query`",
    ),
    graph!(
        "toml/unknown_node_key_param",
        "`param` for `params`",
        "[[node]]\nid = \"s\"\nkind = \"test.source\"\nparam = { frames = 3 }\n",
        "error: {tmp}/g.toml:4:1: invalid graph file: unknown field `param`, expected one of `id`, `kind`, `params`, `inputs`, `host`",
    ),
    graph!(
        "toml/unknown_node_key_input",
        "`input` for `inputs`",
        "[[node]]\nid = \"s\"\nkind = \"test.source\"\ninput = { a = \"b/c\" }\n",
        "error: {tmp}/g.toml:4:1: invalid graph file: unknown field `input`, expected one of `id`, `kind`, `params`, `inputs`, `host`",
    ),
    graph!(
        "toml/missing_id",
        "a node without an id",
        "[[node]]\nkind = \"test.source\"\n",
        "error: {tmp}/g.toml:1:1: invalid graph file: missing field `id`",
    ),
    graph!(
        "toml/missing_kind",
        "a node without a kind",
        "[[node]]\nid = \"s\"\n",
        "error: {tmp}/g.toml:1:1: invalid graph file: missing field `kind`",
    ),
    graph!(
        "toml/id_not_a_string",
        "a number as node id",
        "[[node]]\nid = 3\nkind = \"test.source\"\n",
        "error: {tmp}/g.toml:2:6: invalid graph file: invalid type: integer `3`, expected a string",
    ),
    graph!(
        "toml/kind_is_a_list",
        "a list of kinds",
        "[[node]]\nid = \"s\"\nkind = [\"test.source\"]\n",
        "error: {tmp}/g.toml:3:8: invalid graph file: invalid type: sequence, expected a string",
    ),
    graph!(
        "toml/params_not_a_table",
        "params written as one string",
        "[[node]]\nid = \"s\"\nkind = \"test.source\"\nparams = \"frames=3\"\n",
        "error: {tmp}/g.toml:4:10: invalid graph file: invalid type: string \"frames=3\", expected a map",
    ),
    graph!(
        "toml/wire_not_a_string",
        "a number where an input wire goes",
        concat!(test_source!(), "[[node]]\nid = \"r\"\nkind = \"test.passthrough\"\ninputs = { in = 3 }\n"),
        "error: {tmp}/g.toml:8:17: invalid graph file: invalid type: integer `3`, expected a string",
    ),
    graph!(
        "toml/name_not_a_string",
        "a number as graph name",
        "[graph]\nname = 3\n[[node]]\nid = \"s\"\nkind = \"test.source\"\n",
        "error: {tmp}/g.toml:2:8: invalid graph file: invalid type: integer `3`, expected a string",
    ),
    graph!(
        "toml/description_is_a_list",
        "a list of lines as description",
        "[graph]\ndescription = [\"a\"]\n[[node]]\nid = \"s\"\nkind = \"test.source\"\n",
        "error: {tmp}/g.toml:2:15: invalid graph file: invalid type: sequence, expected a string",
    ),
    graph!(
        "toml/crlf_line_ends",
        "a file with Windows line ends is placed the same",
        "[[node]]\r\nid = \"s\"\r\nkind = \"test.sorce\"\r\n",
        r#"error: {tmp}/g.toml:3:8: unknown stage kind "test.sorce"; did you mean "test.source"?; run `smrun stages` to list them"#,
    ),
    graph!(
        "toml/tab_indented",
        "a tab counts as one column",
        "\t[[node]]\n\tid = \"s\"\n\tkind = \"test.sorce\"\n",
        r#"error: {tmp}/g.toml:3:9: unknown stage kind "test.sorce"; did you mean "test.source"?; run `smrun stages` to list them"#,
    ),
    // ---- Node ids ------------------------------------------------------------------------
    graph!(
        "node/id_starts_with_digit",
        "a node id starting with a digit",
        "[[node]]\nid = \"1src\"\nkind = \"test.source\"\n",
        r#"error: {tmp}/g.toml:2:6: invalid node id "1src"; expected letters, digits, '_' or '-', starting with a letter"#,
    ),
    graph!(
        "node/id_with_space",
        "a node id with a space",
        "[[node]]\nid = \"my source\"\nkind = \"test.source\"\n",
        r#"error: {tmp}/g.toml:2:6: invalid node id "my source"; expected letters, digits, '_' or '-', starting with a letter"#,
    ),
    graph!(
        "node/id_with_dot",
        "a dot in a node id (it separates NODE.PARAM)",
        "[[node]]\nid = \"a.b\"\nkind = \"test.source\"\n",
        r#"error: {tmp}/g.toml:2:6: invalid node id "a.b"; expected letters, digits, '_' or '-', starting with a letter"#,
    ),
    graph!(
        "node/id_with_slash",
        "a slash in a node id (it separates node/port)",
        "[[node]]\nid = \"a/b\"\nkind = \"test.source\"\n",
        r#"error: {tmp}/g.toml:2:6: invalid node id "a/b"; expected letters, digits, '_' or '-', starting with a letter"#,
    ),
    graph!(
        "node/id_empty",
        "an empty node id",
        "[[node]]\nid = \"\"\nkind = \"test.source\"\n",
        r#"error: {tmp}/g.toml:2:6: invalid node id ""; expected letters, digits, '_' or '-', starting with a letter"#,
    ),
    graph!(
        "node/duplicate_id",
        "a node pasted twice",
        concat!(test_source!(), "[[node]]\nid = \"source\"\nkind = \"test.source\"\nparams = { frames = 5 }\n"),
        r#"error: {tmp}/g.toml:6:6: duplicate node id "source" (first defined at line 2)"#,
    ),
    graph!(
        "node/duplicate_id_three_times",
        "the same id three times: each copy is named",
        "[[node]]\nid = \"s\"\nkind = \"test.source\"\n[[node]]\nid = \"s\"\nkind = \"test.source\"\n[[node]]\nid = \"s\"\nkind = \"test.source\"\n",
        r#"error: {tmp}/g.toml:5:6: duplicate node id "s" (first defined at line 2)
{tmp}/g.toml:8:6: duplicate node id "s" (first defined at line 2)"#,
    ),
    // ---- Stage kinds ---------------------------------------------------------------------
    graph!(
        "kind/typo_sampler",
        "a letter missing from the kind",
        "[[node]]\nid = \"s\"\nkind = \"sampler.iterativ\"\n",
        r#"error: {tmp}/g.toml:3:8: unknown stage kind "sampler.iterativ"; did you mean "sampler.iterative"?; run `smrun stages` to list them"#,
    ),
    graph!(
        "kind/typo_detect",
        "two letters swapped",
        "[[node]]\nid = \"s\"\nkind = \"detect.centrenet\"\n",
        r#"error: {tmp}/g.toml:3:8: unknown stage kind "detect.centrenet"; did you mean "detect.centernet"?; run `smrun stages` to list them"#,
    ),
    graph!(
        "kind/typo_vlm",
        "openapi for openai",
        "[[node]]\nid = \"s\"\nkind = \"vlm.openapi\"\n",
        r#"error: {tmp}/g.toml:3:8: unknown stage kind "vlm.openapi"; did you mean "vlm.openai"?; run `smrun stages` to list them"#,
    ),
    graph!(
        "kind/typo_source",
        "a letter missing from source.scene",
        "[[node]]\nid = \"s\"\nkind = \"source.scen\"\nparams = { path = \"x\" }\n",
        r#"error: {tmp}/g.toml:3:8: unknown stage kind "source.scen"; did you mean "source.scene"?; run `smrun stages` to list them"#,
    ),
    graph!(
        "kind/wrong_case",
        "kinds are lower case",
        "[[node]]\nid = \"s\"\nkind = \"align.MST\"\n",
        r#"error: {tmp}/g.toml:3:8: unknown stage kind "align.MST"; did you mean "align.mst"?; run `smrun stages` to list them"#,
    ),
    graph!(
        "kind/underscore_for_dot",
        "source_scene for source.scene",
        "[[node]]\nid = \"s\"\nkind = \"source_scene\"\n",
        r#"error: {tmp}/g.toml:3:8: unknown stage kind "source_scene"; did you mean "source.scene"?; run `smrun stages` to list them"#,
    ),
    graph!(
        "kind/family_only",
        "the stage family without the variant",
        "[[node]]\nid = \"s\"\nkind = \"sampler\"\n",
        r#"error: {tmp}/g.toml:3:8: unknown stage kind "sampler"; did you mean "sampler.all"?; run `smrun stages` to list them"#,
    ),
    graph!(
        "kind/unknown",
        "a kind nothing resembles: no suggestion",
        "[[node]]\nid = \"s\"\nkind = \"foo.bar\"\n",
        r#"error: {tmp}/g.toml:3:8: unknown stage kind "foo.bar"; run `smrun stages` to list them"#,
    ),
    graph!(
        "kind/binary_name",
        "the stage binary's name instead of a kind",
        "[[node]]\nid = \"s\"\nkind = \"sm-align\"\n",
        r#"error: {tmp}/g.toml:3:8: unknown stage kind "sm-align"; run `smrun stages` to list them"#,
    ),
    graph!(
        "kind/empty",
        "an empty kind",
        "[[node]]\nid = \"s\"\nkind = \"\"\n",
        r#"error: {tmp}/g.toml:3:8: unknown stage kind ""; run `smrun stages` to list them"#,
    ),
    // ---- [graph] input and query ---------------------------------------------------------
    graph!(
        "header/input_unknown_param",
        "graph.input names a parameter the node lacks",
        concat!("[graph]\ninput = \"source.pth\"\n", scene_source!()),
        r#"error: {tmp}/g.toml:2:9: graph.input must name an existing NODE.PARAM, found "source.pth""#,
    ),
    graph!(
        "header/input_list_bad_item",
        "one entry of an input list is wrong",
        concat!("[graph]\ninput = [\"source.path\", \"source.pat\"]\n", scene_source!()),
        r#"error: {tmp}/g.toml:2:9: graph.input must name an existing NODE.PARAM, found "source.pat""#,
    ),
    graph!(
        "header/query_unknown_param",
        "graph.query names a parameter the node lacks",
        "[graph]\nquery = \"q.txt\"\n[[node]]\nid = \"q\"\nkind = \"source.query\"\nparams = { text = \"x\" }\n",
        r#"error: {tmp}/g.toml:2:9: graph.query must name an existing NODE.PARAM, found "q.txt""#,
    ),
    graph!(
        "header/query_unknown_node",
        "graph.query names a node that does not exist",
        "[graph]\nquery = \"qq.text\"\n[[node]]\nid = \"q\"\nkind = \"source.query\"\nparams = { text = \"x\" }\n",
        r#"error: {tmp}/g.toml:2:9: graph.query must name an existing NODE.PARAM, found "qq.text""#,
    ),
    graph!(
        "header/query_without_param",
        "graph.query names the node only",
        "[graph]\nquery = \"q\"\n[[node]]\nid = \"q\"\nkind = \"source.query\"\nparams = { text = \"x\" }\n",
        r#"error: {tmp}/g.toml:2:9: graph.query must name an existing NODE.PARAM, found "q""#,
    ),
    // ---- Parameters in the file ----------------------------------------------------------
    graph!(
        "param/unknown_typo",
        "a misspelt parameter gets a suggestion and the list",
        concat!(scene_source!(), "[[node]]\nid = \"f\"\nkind = \"filter.redundant\"\ninputs = { frames = \"source/frames\" }\nparams = { fast_treshold = 10 }\n"),
        r#"error: {tmp}/g.toml:9:12: node "f" (filter.redundant) has no parameter "fast_treshold"; did you mean "fast_threshold"?; expected one of: max_side, fast_threshold, max_keypoints, max_hamming, min_tracked_fraction, motion_px, min_keypoints, ssim_side, ssim_keep_below"#,
    ),
    graph!(
        "param/unknown",
        "a parameter no stage of that kind has",
        concat!(scene_source!(), "[[node]]\nid = \"f\"\nkind = \"filter.redundant\"\ninputs = { frames = \"source/frames\" }\nparams = { colour = \"red\" }\n"),
        r#"error: {tmp}/g.toml:9:12: node "f" (filter.redundant) has no parameter "colour"; expected one of: max_side, fast_threshold, max_keypoints, max_hamming, min_tracked_fraction, motion_px, min_keypoints, ssim_side, ssim_keep_below"#,
    ),
    graph!(
        "param/unknown_after_unicode",
        "columns stay right after non-ASCII text earlier in the file",
        "[graph]\nname = \"Café ☕\"\n[[node]]\nid = \"s\"\nkind = \"test.source\"\nparams = { frames = 3, wdth = 2 }\n",
        r#"error: {tmp}/g.toml:6:24: node "s" (test.source) has no parameter "wdth"; did you mean "width"?; expected one of: frames, width, height, store, window"#,
    ),
    graph!(
        "param/int_given_string",
        "a quoted number for an int",
        "[[node]]\nid = \"s\"\nkind = \"test.source\"\nparams = { width = \"640\" }\n",
        r#"error: {tmp}/g.toml:4:20: parameter "width" of node "s" expects int, found string "640""#,
    ),
    graph!(
        "param/int_given_float",
        "a fraction for an int",
        concat!(scene_source!(), "[[node]]\nid = \"f\"\nkind = \"filter.redundant\"\ninputs = { frames = \"source/frames\" }\nparams = { max_side = 160.5 }\n"),
        r#"error: {tmp}/g.toml:9:23: parameter "max_side" of node "f" expects int, found float 160.5"#,
    ),
    graph!(
        "param/float_given_string",
        "a quoted number for a float",
        concat!(scene_source!(), "[[node]]\nid = \"f\"\nkind = \"filter.redundant\"\ninputs = { frames = \"source/frames\" }\nparams = { ssim_keep_below = \"0.7\" }\n"),
        r#"error: {tmp}/g.toml:9:30: parameter "ssim_keep_below" of node "f" expects float, found string "0.7""#,
    ),
    graph!(
        "param/bool_given_string",
        "\"yes\" for a bool",
        "[[node]]\nid = \"s\"\nkind = \"test.source\"\nparams = { store = \"yes\" }\n",
        r#"error: {tmp}/g.toml:4:20: parameter "store" of node "s" expects bool, found string "yes""#,
    ),
    graph!(
        "param/bool_given_int",
        "1 for a bool",
        "[[node]]\nid = \"s\"\nkind = \"test.source\"\nparams = { store = 1 }\n",
        r#"error: {tmp}/g.toml:4:20: parameter "store" of node "s" expects bool, found integer 1"#,
    ),
    graph!(
        "param/enum_bad_value",
        "a value outside the enum lists the allowed ones",
        concat!(query_memory!(), "[[node]]\nid = \"r\"\nkind = \"rasterise.bev\"\ninputs = { memory = \"m/memory\" }\nparams = { format = \"bev\" }\n"),
        r#"error: {tmp}/g.toml:13:21: parameter "format" of node "r" expects one of "bev+text", "text", "points", found string "bev""#,
    ),
    graph!(
        "param/list_given_string",
        "one option as a string where a list goes",
        "[[node]]\nid = \"q\"\nkind = \"source.query\"\nparams = { text = \"x\", options = \"A. chair\" }\n",
        r#"error: {tmp}/g.toml:4:34: parameter "options" of node "q" expects list of string, found string "A. chair""#,
    ),
    graph!(
        "param/list_of_ints",
        "numbers in a list of strings",
        "[[node]]\nid = \"q\"\nkind = \"source.query\"\nparams = { text = \"x\", options = [1, 2] }\n",
        r#"error: {tmp}/g.toml:4:34: parameter "options" of node "q" expects list of string, found array [1, 2]"#,
    ),
    graph!(
        "param/string_given_int",
        "a number as the question",
        "[[node]]\nid = \"q\"\nkind = \"source.query\"\nparams = { text = 3 }\n",
        r#"error: {tmp}/g.toml:4:19: parameter "text" of node "q" expects string, found integer 3"#,
    ),
    graph!(
        "param/path_given_int",
        "a number as a path",
        "[[node]]\nid = \"s\"\nkind = \"source.scene\"\nparams = { path = 3 }\n",
        r#"error: {tmp}/g.toml:4:19: parameter "path" of node "s" expects path, found integer 3"#,
    ),
    graph!(
        "param/missing_text",
        "source.query without its question",
        "[[node]]\nid = \"q\"\nkind = \"source.query\"\n",
        r#"error: {tmp}/g.toml:2:6: node "q" (source.query) is missing required parameter "text" (string)"#,
    ),
    graph!(
        "param/missing_path",
        "source.scene without its directory",
        "[[node]]\nid = \"s\"\nkind = \"source.scene\"\n",
        r#"error: {tmp}/g.toml:2:6: node "s" (source.scene) is missing required parameter "path" (path)"#,
    ),
    graph!(
        "param/missing_memory_path",
        "source.memory without its file",
        "[[node]]\nid = \"m\"\nkind = \"source.memory\"\n",
        r#"error: {tmp}/g.toml:2:6: node "m" (source.memory) is missing required parameter "path" (path)"#,
    ),
    graph!(
        "param/missing_model",
        "vlm.llama without its GGUF model",
        concat!(query_memory!(), "[[node]]\nid = \"llm\"\nkind = \"vlm.llama\"\ninputs = { query = \"q/query\", memory = \"m/memory\" }\n"),
        r#"error: {tmp}/g.toml:10:6: node "llm" (vlm.llama) is missing required parameter "model" (path)"#,
    ),
    graph!(
        "param/range_stride_zero",
        "source.scene stride 0",
        "[[node]]\nid = \"s\"\nkind = \"source.scene\"\nparams = { path = \"x\", stride = 0 }\n",
        r#"error: {tmp}/g.toml:4:33: parameter "stride" of node "s" (source.scene) must be >= 1, found 0"#,
    ),
    graph!(
        "param/range_fps_negative",
        "a negative frame rate",
        "[[node]]\nid = \"s\"\nkind = \"source.scene\"\nparams = { path = \"x\", fps = -30 }\n",
        r#"error: {tmp}/g.toml:4:30: parameter "fps" of node "s" (source.scene) must be >= 0, found -30"#,
    ),
    graph!(
        "param/range_detect_batch_zero",
        "detect.batch = 0 in the file",
        concat!(detect_head!(), "params = { batch = 0 }\n"),
        r#"error: {tmp}/g.toml:9:20: parameter "batch" of node "detect" (detect.centernet) must be >= 1, found 0"#,
    ),
    graph!(
        "param/range_score_threshold",
        "a score threshold above 1",
        concat!(detect_head!(), "params = { score_threshold = 1.2 }\n"),
        r#"error: {tmp}/g.toml:9:30: parameter "score_threshold" of node "detect" (detect.centernet) must lie in [0, 1], found 1.2"#,
    ),
    graph!(
        "param/range_fast_threshold",
        "a FAST threshold above 255",
        concat!(scene_source!(), "[[node]]\nid = \"f\"\nkind = \"filter.redundant\"\ninputs = { frames = \"source/frames\" }\nparams = { fast_threshold = 300 }\n"),
        r#"error: {tmp}/g.toml:9:29: parameter "fast_threshold" of node "f" (filter.redundant) must lie in [1, 255], found 300"#,
    ),
    graph!(
        "param/range_n_ctx",
        "a llama context shorter than any prompt",
        concat!(query_memory!(), "[[node]]\nid = \"llm\"\nkind = \"vlm.llama\"\nparams = { model = \"m.gguf\", n_ctx = 10 }\ninputs = { query = \"q/query\", memory = \"m/memory\" }\n"),
        r#"error: {tmp}/g.toml:12:38: parameter "n_ctx" of node "llm" (vlm.llama) must lie in [64, 4294967295], found 10"#,
    ),
    graph!(
        "param/several_errors",
        "every problem of a file in one go, in file order",
        "[[node]]\nid = \"s\"\nkind = \"test.source\"\nparams = { frames = \"many\", width = -3.5, store = \"no\" }\n[[node]]\nid = \"s2\"\nkind = \"test.sorce\"\n",
        r#"error: {tmp}/g.toml:4:21: parameter "frames" of node "s" expects int, found string "many"
{tmp}/g.toml:4:37: parameter "width" of node "s" expects int, found float -3.5
{tmp}/g.toml:4:51: parameter "store" of node "s" expects bool, found string "no"
{tmp}/g.toml:7:8: unknown stage kind "test.sorce"; did you mean "test.source"?; run `smrun stages` to list them"#,
    ),
    // ---- Wiring --------------------------------------------------------------------------
    graph!(
        "wire/unknown_node_typo",
        "a wire from a misspelt node",
        concat!(test_source!(), "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\ninputs = { in = \"sourse/frames\" }\n"),
        r#"error: {tmp}/g.toml:8:17: input "in" of node "relay" refers to unknown node "sourse"; did you mean "source"?"#,
    ),
    graph!(
        "wire/unknown_node",
        "a wire from a node that is not in the graph",
        concat!(test_source!(), "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\ninputs = { in = \"camera/frames\" }\n"),
        r#"error: {tmp}/g.toml:8:17: input "in" of node "relay" refers to unknown node "camera""#,
    ),
    graph!(
        "wire/unknown_output_port_typo",
        "frame for frames",
        concat!(test_source!(), "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\ninputs = { in = \"source/frame\" }\n"),
        r#"error: {tmp}/g.toml:8:17: node "source" (test.source) has no output port "frame"; did you mean "frames"?; expected one of: frames"#,
    ),
    graph!(
        "wire/unknown_output_port",
        "an output port the producer does not have",
        concat!(test_source!(), "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\ninputs = { in = \"source/out\" }\n"),
        r#"error: {tmp}/g.toml:8:17: node "source" (test.source) has no output port "out"; expected one of: frames"#,
    ),
    graph!(
        "wire/from_an_input_port",
        "a wire from the producer's input port",
        concat!(test_source!(), "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\ninputs = { in = \"source/frames\" }\n[[node]]\nid = \"r2\"\nkind = \"test.passthrough\"\ninputs = { in = \"relay/in\" }\n"),
        r#"error: {tmp}/g.toml:12:17: node "relay" (test.passthrough) has no output port "in"; expected one of: out"#,
    ),
    graph!(
        "wire/unknown_input_port_typo",
        "a misspelt input port: also reported as not connected",
        concat!(test_source!(), "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\ninputs = { input = \"source/frames\" }\n"),
        r#"error: {tmp}/g.toml:6:6: node "relay" (test.passthrough): required input "in" (Frame) is not connected
{tmp}/g.toml:8:12: node "relay" (test.passthrough) has no input port "input"; did you mean "in"?; expected one of: in"#,
    ),
    graph!(
        "wire/dot_for_slash",
        "node.port for node/port",
        concat!(test_source!(), "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\ninputs = { in = \"source.frames\" }\n"),
        r#"error: {tmp}/g.toml:8:17: input "in" of node "relay": expected "node/port", found "source.frames""#,
    ),
    graph!(
        "wire/node_without_port",
        "the producer without its port",
        concat!(test_source!(), "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\ninputs = { in = \"source\" }\n"),
        r#"error: {tmp}/g.toml:8:17: input "in" of node "relay": expected "node/port", found "source""#,
    ),
    graph!(
        "wire/port_without_node",
        "the port without its producer",
        concat!(test_source!(), "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\ninputs = { in = \"/frames\" }\n"),
        r#"error: {tmp}/g.toml:8:17: input "in" of node "relay": expected "node/port", found "/frames""#,
    ),
    graph!(
        "wire/extra_segment",
        "node/port/more",
        concat!(test_source!(), "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\ninputs = { in = \"source/frames/x\" }\n"),
        r#"error: {tmp}/g.toml:8:17: node "source" (test.source) has no output port "frames/x"; did you mean "frames"?; expected one of: frames"#,
    ),
    graph!(
        "wire/missing_required_input",
        "a consumer with nothing wired",
        concat!(test_source!(), "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\n"),
        r#"error: {tmp}/g.toml:6:6: node "relay" (test.passthrough): required input "in" (Frame) is not connected"#,
    ),
    graph!(
        "wire/missing_camera",
        "segment.depth without the camera",
        concat!(detect_head!(), "[[node]]\nid = \"segment\"\nkind = \"segment.depth\"\ninputs = { detections = \"detect/detections\", depth = \"source/depth\" }\n"),
        r#"error: {tmp}/g.toml:10:6: node "segment" (segment.depth): required input "camera" (Camera) is not connected"#,
    ),
    graph!(
        "wire/self_loop",
        "a node fed by itself",
        concat!(test_source!(), "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\ninputs = { in = \"relay/out\" }\n"),
        r#"error: {tmp}/g.toml:8:17: cycle in the graph: relay -> relay; only inputs declared as feedback may close a cycle"#,
    ),
    graph!(
        "wire/cycle_of_two",
        "two nodes fed by each other",
        "[[node]]\nid = \"a\"\nkind = \"test.passthrough\"\ninputs = { in = \"b/out\" }\n\n[[node]]\nid = \"b\"\nkind = \"test.passthrough\"\ninputs = { in = \"a/out\" }\n",
        r#"error: {tmp}/g.toml:4:17: cycle in the graph: a -> b -> a; only inputs declared as feedback may close a cycle"#,
    ),
    graph!(
        "wire/cycle_of_three",
        "a ring of three nodes",
        "[[node]]\nid = \"a\"\nkind = \"test.passthrough\"\ninputs = { in = \"c/out\" }\n\n[[node]]\nid = \"b\"\nkind = \"test.passthrough\"\ninputs = { in = \"a/out\" }\n\n[[node]]\nid = \"c\"\nkind = \"test.passthrough\"\ninputs = { in = \"b/out\" }\n",
        r#"error: {tmp}/g.toml:4:17: cycle in the graph: a -> b -> c -> a; only inputs declared as feedback may close a cycle"#,
    ),
    graph!(
        "wire/service_into_stream",
        "a service port wired into a stream input",
        "[[node]]\nid = \"src\"\nkind = \"test.score_server\"\n[[node]]\nid = \"c\"\nkind = \"test.passthrough\"\ninputs = { in = \"src/score\" }\n",
        r#"error: {tmp}/g.toml:7:17: input "in" of node "c" expects Frame but "src/score" produces service Bytes"#,
    ),
    graph!(
        "wire/stream_into_service",
        "a stream wired into a service input",
        concat!(test_source!(), "[[node]]\nid = \"c\"\nkind = \"test.score_client\"\ninputs = { score = \"source/frames\" }\n"),
        r#"error: {tmp}/g.toml:8:20: input "score" of node "c" expects service Bytes but "source/frames" produces Frame"#,
    ),
    // ---- Hosts: nodes placed on several machines -------------------------------------------
    graph!(
        "hosts/unknown_host",
        "a node placed on a host no [hosts] table declares",
        concat!(test_source!(), "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\nhost = \"gpu\"\ninputs = { in = \"source/frames\" }\n"),
        r#"error: {tmp}/g.toml:8:8: node "relay" is placed on unknown host "gpu"; declare it as a [hosts.gpu] table, or use one of: local"#,
    ),
    graph!(
        "hosts/bad_endpoints",
        "a UDP endpoint and one without a port",
        concat!("[hosts.gpu]\nlisten = [\"udp/10.0.0.2:7447\"]\nconnect = [\"tcp/10.0.0.2\"]\n\n", test_source!(), "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\nhost = \"gpu\"\ninputs = { in = \"source/frames\" }\n"),
        concat!(
            r#"error: {tmp}/g.toml:2:11: endpoint "udp/10.0.0.2:7447" is not supported; expected "tcp/ADDRESS:PORT", e.g. "tcp/10.0.0.2:7447""#, "\n",
            r#"{tmp}/g.toml:3:12: endpoint "tcp/10.0.0.2" has no valid address and port; expected "tcp/ADDRESS:PORT", e.g. "tcp/10.0.0.2:7447""#, "\n",
            r#"{tmp}/g.toml:13:17: input "in" of node "relay" (on host "gpu") reads "source/frames" on host "local", but neither host reaches the other: give one of them `listen = ["tcp/ADDRESS:PORT"]` and the other `connect = [...]`"#,
        ),
    ),
    graph!(
        "hosts/unreachable",
        "an edge between two hosts, neither of which listens",
        concat!("[hosts.gpu]\n\n", test_source!(), "[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\nhost = \"gpu\"\ninputs = { in = \"source/frames\" }\n"),
        r#"error: {tmp}/g.toml:11:17: input "in" of node "relay" (on host "gpu") reads "source/frames" on host "local", but neither host reaches the other: give one of them `listen = ["tcp/ADDRESS:PORT"]` and the other `connect = [...]`"#,
    ),
    graph!(
        "hosts/misspelt_field",
        "connect misspelt in a [hosts] table",
        concat!("[hosts.gpu]\nlisten = [\"tcp/0.0.0.0:7447\"]\nconect = [\"tcp/10.0.0.2:7447\"]\n\n", test_source!()),
        "error: {tmp}/g.toml:3:1: invalid graph file: unknown field `conect`, expected `listen` or `connect`",
    ),
    Case {
        name: "hosts/run_without_host",
        why: "a graph placed on two hosts, started without --host",
        files: &[Op::Text("g.toml", TWO_HOSTS)],
        args: &["{tmp}/g.toml"],
        code: 2,
        stderr: "error: {tmp}/g.toml: places nodes on hosts \"gpu\", \"local\"; start one smrun per host, each with --host NAME",
    },
    Case {
        name: "hosts/run_on_unknown_host",
        why: "--host names a host the graph places no node on",
        files: &[Op::Text("g.toml", TWO_HOSTS)],
        args: &["{tmp}/g.toml", "--host", "robot"],
        code: 2,
        stderr: "error: --host \"robot\": {tmp}/g.toml places no node on it; its hosts with nodes: \"gpu\", \"local\"",
    },
    Case {
        name: "hosts/record_across_hosts",
        why: "--record on one host of a graph placed on two",
        files: &[Op::Text("g.toml", TWO_HOSTS)],
        args: &["{tmp}/g.toml", "--host", "gpu", "--record"],
        code: 2,
        stderr: "error: --host \"gpu\": recording and replay need every node on one host; {tmp}/g.toml places nodes on \"gpu\", \"local\"",
    },
    graph!(
        "hosts/invalid_name",
        "a host name that is not an id",
        concat!("[hosts.\"2gpu\"]\nlisten = [\"tcp/0.0.0.0:7447\"]\n\n", test_source!()),
        r#"error: {tmp}/g.toml:1:8: invalid host name "2gpu"; expected letters, digits, '_' or '-', starting with a letter"#,
    ),
    graph!(
        "wire/depth_into_frames",
        "sensor depth wired where frames go",
        concat!(scene_source!(), "[[node]]\nid = \"filter\"\nkind = \"filter.redundant\"\ninputs = { frames = \"source/depth\" }\n"),
        r#"error: {tmp}/g.toml:8:21: input "frames" of node "filter" expects Frame but "source/depth" produces Depth"#,
    ),
    graph!(
        "wire/detector_service_as_detections",
        "the detector's service port where its detections go",
        concat!(detect_head!(), "[[node]]\nid = \"segment\"\nkind = \"segment.depth\"\ninputs = { detections = \"detect/score\", depth = \"source/depth\", camera = \"source/camera\" }\n"),
        r#"error: {tmp}/g.toml:12:25: input "detections" of node "segment" expects Detections but "detect/score" produces service DetectService"#,
    ),
    graph!(
        "wire/detections_as_detector_service",
        "the detector's detections where its service goes",
        concat!(detect_head!(), "[[node]]\nid = \"q\"\nkind = \"source.query\"\nparams = { text = \"x\" }\n[[node]]\nid = \"g\"\nkind = \"grounding.lexical\"\ninputs = { query = \"q/query\", detector = \"detect/detections\" }\n"),
        r#"error: {tmp}/g.toml:16:42: input "detector" of node "g" expects service DetectService but "detect/detections" produces Detections"#,
    ),
    graph!(
        "wire/points_as_memory",
        "per-frame object points where the memory goes",
        concat!(detect_head!(), "[[node]]\nid = \"segment\"\nkind = \"segment.depth\"\ninputs = { detections = \"detect/detections\", depth = \"source/depth\", camera = \"source/camera\" }\n[[node]]\nid = \"r\"\nkind = \"rasterise.bev\"\ninputs = { memory = \"segment/points\" }\n"),
        r#"error: {tmp}/g.toml:16:21: input "memory" of node "r" expects Memory but "segment/points" produces ObjectPoints"#,
    ),
    graph!(
        "wire/memory_as_image",
        "the memory where its rasterised image goes",
        concat!(query_memory!(), "[[node]]\nid = \"a\"\nkind = \"answer.geometric\"\ninputs = { query = \"q/query\", memory = \"m/memory\", image = \"m/memory\" }\n"),
        r#"error: {tmp}/g.toml:12:60: input "image" of node "a" expects MemoryImage but "m/memory" produces Memory"#,
    ),
    // ---- --set ---------------------------------------------------------------------------
    set!(
        "set/no_equals",
        "NODE.PARAM without a value",
        "sampler.budget",
        "error: --set sampler.budget: expected NODE.PARAM=VALUE",
    ),
    set!(
        "set/node_only",
        "a node name alone",
        "sampler",
        "error: --set sampler: expected NODE.PARAM=VALUE",
    ),
    set!(
        "set/no_node",
        "the parameter without its node",
        "budget=3",
        r#"error: --set budget=3: expected NODE.PARAM before '=', found "budget""#,
    ),
    set!(
        "set/empty_param",
        "a node and a dot, no parameter",
        "sampler.=3",
        r#"error: --set sampler.=3: expected NODE.PARAM before '=', found "sampler.""#,
    ),
    set!(
        "set/empty_node",
        "a dot and a parameter, no node",
        ".budget=3",
        r#"error: --set .budget=3: expected NODE.PARAM before '=', found ".budget""#,
    ),
    set!(
        "set/unknown_node_typo",
        "a misspelt node",
        "samplr.budget=3",
        r#"error: --set samplr.budget=3: unknown node "samplr"; did you mean "sampler"?"#,
    ),
    set!(
        "set/unknown_node_suffix",
        "a node id with a digit too many",
        "sampler2.budget=3",
        r#"error: --set sampler2.budget=3: unknown node "sampler2"; did you mean "sampler"?"#,
    ),
    set!(
        "set/unknown_node",
        "a node the graph does not have",
        "xyz.budget=3",
        r#"error: --set xyz.budget=3: unknown node "xyz""#,
    ),
    set!(
        "set/unknown_param_typo",
        "two letters swapped at the end",
        "sampler.budgte=3",
        r#"error: --set sampler.budgte=3: node "sampler" (sampler.iterative) has no parameter "budgte"; did you mean "budget"?; expected one of: iterations, batch, scored_fraction, gamma, window, band_k, w_target, w_cue, min_confidence, budget, margin, nms_radius, seed, fps, mask_selected, explore, min_gap, drop_scored_misses, promote_cues, hist_bins"#,
    ),
    set!(
        "set/unknown_param_swap",
        "two letters swapped at the start",
        "sampler.bduget=3",
        r#"error: --set sampler.bduget=3: node "sampler" (sampler.iterative) has no parameter "bduget"; did you mean "budget"?; expected one of: iterations, batch, scored_fraction, gamma, window, band_k, w_target, w_cue, min_confidence, budget, margin, nms_radius, seed, fps, mask_selected, explore, min_gap, drop_scored_misses, promote_cues, hist_bins"#,
    ),
    set!(
        "set/unknown_param",
        "a parameter of another stage",
        "sampler.colour=3",
        r#"error: --set sampler.colour=3: node "sampler" (sampler.iterative) has no parameter "colour"; expected one of: iterations, batch, scored_fraction, gamma, window, band_k, w_target, w_cue, min_confidence, budget, margin, nms_radius, seed, fps, mask_selected, explore, min_gap, drop_scored_misses, promote_cues, hist_bins"#,
    ),
    set!(
        "set/bad_toml_value",
        "an unfinished TOML list is read as a string",
        "sampler.budget=[1,",
        r#"error: --set sampler.budget=[1,: parameter "budget" of node "sampler" expects int, found string "[1,""#,
    ),
    set!(
        "set/quoted_number",
        "a quoted number is a string",
        "sampler.budget=\"24\"",
        r#"error: --set sampler.budget="24": parameter "budget" of node "sampler" expects int, found string "24""#,
    ),
    set!(
        "set/empty_value",
        "nothing after '='",
        "sampler.budget=",
        r#"error: --set sampler.budget=: parameter "budget" of node "sampler" expects int, found string """#,
    ),
    set!(
        "set/float_for_int",
        "1e3 is a float in TOML",
        "sampler.budget=1e3",
        r#"error: --set sampler.budget=1e3: parameter "budget" of node "sampler" expects int, found float 1000.0"#,
    ),
    set!(
        "set/bad_enum",
        "a matcher that does not exist",
        "align.matcher=sift",
        r#"error: --set align.matcher=sift: parameter "matcher" of node "align" expects one of "xfeat", "oracle", found string "sift""#,
    ),
    set!(
        "set/bad_enum_mode",
        "a sink mode that does not exist",
        "rerun.mode=file",
        r#"error: --set rerun.mode=file: parameter "mode" of node "rerun" expects one of "save", "connect", "spawn", found string "file""#,
    ),
    set!(
        "set/bool_yes",
        "yes for true",
        "align.icp=yes",
        r#"error: --set align.icp=yes: parameter "icp" of node "align" expects bool, found string "yes""#,
    ),
    set!(
        "set/bool_one",
        "1 for true",
        "align.icp=1",
        r#"error: --set align.icp=1: parameter "icp" of node "align" expects bool, found integer 1"#,
    ),
    set!(
        "set/list_as_string",
        "one option without the list brackets",
        "query.options=A",
        r#"error: --set query.options=A: parameter "options" of node "query" expects list of string, found string "A""#,
    ),
    set!(
        "set/list_with_a_number",
        "a number among the options",
        "query.options=[\"A\", 3]",
        r#"error: --set query.options=["A", 3]: parameter "options" of node "query" expects list of string, found array ["A", 3]"#,
    ),
    set!(
        "set/table_for_int",
        "an inline table where a number goes",
        "sampler.budget={a=1}",
        r#"error: --set sampler.budget={a=1}: parameter "budget" of node "sampler" expects int, found table { a = 1 }"#,
    ),
    set!(
        "set/param_with_a_dot",
        "NODE.PARAM.MORE: the rest is taken as the parameter name",
        "source.path.x=3",
        r#"error: --set source.path.x=3: node "source" (source.scene) has no parameter "path.x"; did you mean "path"?; expected one of: path, max_frames, stride, fps, store_mb, store_window_s"#,
    ),
    set!(
        "set/range_budget",
        "a negative frame budget",
        "sampler.budget=-5",
        r#"error: --set sampler.budget=-5: parameter "budget" of node "sampler" (sampler.iterative) must be >= 0, found -5"#,
    ),
    set!(
        "set/range_depth_window",
        "a depth window radius far past 16",
        "align.depth_window=99",
        r#"error: --set align.depth_window=99: parameter "depth_window" of node "align" (align.mst) must lie in [0, 16], found 99"#,
    ),
    set!(
        "set/range_stride",
        "a segment stride of 0",
        "segment.stride=0",
        r#"error: --set segment.stride=0: parameter "stride" of node "segment" (segment.depth) must lie in [1, 4294967295], found 0"#,
    ),
    set!(
        "set/range_batch",
        "a detector batch of 0",
        "detect.batch=0",
        r#"error: --set detect.batch=0: parameter "batch" of node "detect" (detect.centernet) must be >= 1, found 0"#,
    ),
    set!(
        "set/range_width",
        "a negative image width",
        "rasterise.width=-1",
        r#"error: --set rasterise.width=-1: parameter "width" of node "rasterise" (rasterise.bev) must lie in [16, 16384], found -1"#,
    ),
    set!(
        "set/range_height_overflow",
        "an image height past u32",
        "rasterise.height=5000000000",
        r#"error: --set rasterise.height=5000000000: parameter "height" of node "rasterise" (rasterise.bev) must lie in [16, 16384], found 5000000000"#,
    ),
    set!(
        "set/range_score_threshold",
        "a score threshold above 1",
        "detect.score_threshold=1.5",
        r#"error: --set detect.score_threshold=1.5: parameter "score_threshold" of node "detect" (detect.centernet) must lie in [0, 1], found 1.5"#,
    ),
    set!(
        "set/range_iou_threshold",
        "a negative IoU threshold",
        "detect.iou_threshold=-0.1",
        r#"error: --set detect.iou_threshold=-0.1: parameter "iou_threshold" of node "detect" (detect.centernet) must lie in [0, 1], found -0.1"#,
    ),
    set!(
        "set/range_view_check_share",
        "a share above 1",
        "align.view_check_share=1.5",
        r#"error: --set align.view_check_share=1.5: parameter "view_check_share" of node "align" (align.mst) must lie in [0, 1], found 1.5"#,
    ),
    set!(
        "set/range_view_check_colour",
        "a share of 2 given as an int",
        "align.view_check_colour=2",
        r#"error: --set align.view_check_colour=2: parameter "view_check_colour" of node "align" (align.mst) must lie in [0, 1], found 2"#,
    ),
    set!(
        "set/range_explore",
        "an exploration share just above 1",
        "sampler.explore=1.01",
        r#"error: --set sampler.explore=1.01: parameter "explore" of node "sampler" (sampler.iterative) must lie in [0, 1], found 1.01"#,
    ),
    set!(
        "set/range_scored_fraction",
        "a negative fraction",
        "sampler.scored_fraction=-0.5",
        r#"error: --set sampler.scored_fraction=-0.5: parameter "scored_fraction" of node "sampler" (sampler.iterative) must lie in [0, 1], found -0.5"#,
    ),
    set!(
        "set/range_hist_bins_high",
        "more histogram bins than allowed",
        "sampler.hist_bins=65",
        r#"error: --set sampler.hist_bins=65: parameter "hist_bins" of node "sampler" (sampler.iterative) must lie in [1, 64], found 65"#,
    ),
    set!(
        "set/range_hist_bins_zero",
        "no histogram bins",
        "sampler.hist_bins=0",
        r#"error: --set sampler.hist_bins=0: parameter "hist_bins" of node "sampler" (sampler.iterative) must lie in [1, 64], found 0"#,
    ),
    set!(
        "set/range_min_gap",
        "a sampling gap of 0",
        "sampler.min_gap=0",
        r#"error: --set sampler.min_gap=0: parameter "min_gap" of node "sampler" (sampler.iterative) must be >= 1, found 0"#,
    ),
    set!(
        "set/range_fast_threshold",
        "a FAST threshold of 0",
        "filter.fast_threshold=0",
        r#"error: --set filter.fast_threshold=0: parameter "fast_threshold" of node "filter" (filter.redundant) must lie in [1, 255], found 0"#,
    ),
    set!(
        "set/range_max_side",
        "a working image too small",
        "filter.max_side=8",
        r#"error: --set filter.max_side=8: parameter "max_side" of node "filter" (filter.redundant) must lie in [16, 4096], found 8"#,
    ),
    set!(
        "set/range_max_hamming",
        "more Hamming bits than BRIEF has",
        "filter.max_hamming=300",
        r#"error: --set filter.max_hamming=300: parameter "max_hamming" of node "filter" (filter.redundant) must lie in [0, 256], found 300"#,
    ),
    set!(
        "set/range_depth_window_noise",
        "a noise share above 1",
        "align.depth_window_noise=1.5",
        r#"error: --set align.depth_window_noise=1.5: parameter "depth_window_noise" of node "align" (align.mst) must be <= 1, found 1.5"#,
    ),
    set!(
        "set/range_min_matches",
        "no matches needed",
        "align.min_matches=0",
        r#"error: --set align.min_matches=0: parameter "min_matches" of node "align" (align.mst) must be >= 1, found 0"#,
    ),
    set!(
        "set/range_icp_refuse_below",
        "a negative share",
        "align.icp_refuse_below=-1",
        r#"error: --set align.icp_refuse_below=-1: parameter "icp_refuse_below" of node "align" (align.mst) must be >= 0, found -1"#,
    ),
    set!(
        "set/range_smooth_px",
        "a smoothing radius past 16",
        "segment.smooth_px=17",
        r#"error: --set segment.smooth_px=17: parameter "smooth_px" of node "segment" (segment.depth) must lie in [0, 16], found 17"#,
    ),
    set!(
        "set/range_footprint_merge",
        "a share above 1",
        "refine.footprint_merge=1.2",
        r#"error: --set refine.footprint_merge=1.2: parameter "footprint_merge" of node "refine" (refine.geometry) must lie in [0, 1], found 1.2"#,
    ),
    set!(
        "set/range_box_body_voxel",
        "a voxel past half a metre",
        "refine.box_body_voxel=0.6",
        r#"error: --set refine.box_body_voxel=0.6: parameter "box_body_voxel" of node "refine" (refine.geometry) must lie in [0, 0.5], found 0.6"#,
    ),
    set!(
        "set/range_embed_batch",
        "an embedding batch of 0",
        "embed.batch=0",
        r#"error: --set embed.batch=0: parameter "batch" of node "embed" (embed.mobilenetv2) must be >= 1, found 0"#,
    ),
    set!(
        "set/range_every_nth_frame",
        "log every 0th frame",
        "rerun.every_nth_frame=0",
        r#"error: --set rerun.every_nth_frame=0: parameter "every_nth_frame" of node "rerun" (sink.rerun) must be >= 1, found 0"#,
    ),
    set!(
        "set/range_sample_frames",
        "a negative number of frames",
        "grounding.sample_frames=-1",
        r#"error: --set grounding.sample_frames=-1: parameter "sample_frames" of node "grounding" (grounding.lexical) must be >= 0, found -1"#,
    ),
    set!(
        "set/range_retries",
        "negative retries",
        "answer.retries=-1",
        r#"error: --set answer.retries=-1: parameter "retries" of node "answer" (vlm.openai) must lie in [0, 4294967295], found -1"#,
    ),
    Case {
        name: "set/three_mistakes",
        why: "every bad --set is reported, not only the first",
        files: &[],
        args: &[
            "check",
            "graphs/paper.toml",
            "--set",
            "sampler.budget=-5",
            "--set",
            "samplr.budget=3",
            "--set",
            "align.icp=yes",
        ],
        code: 2,
        stderr: r#"error: --set sampler.budget=-5: parameter "budget" of node "sampler" (sampler.iterative) must be >= 0, found -5
--set align.icp=yes: parameter "icp" of node "align" expects bool, found string "yes"
--set samplr.budget=3: unknown node "samplr"; did you mean "sampler"?"#,
    },
    Case {
        name: "set/pipe_width_word",
        why: "a word for an int in a test graph",
        files: &[],
        args: &["check", "tests/graphs/pipe.toml", "--set", "source.width=wide"],
        code: 2,
        stderr: r#"error: --set source.width=wide: parameter "width" of node "source" expects int, found string "wide""#,
    },
    Case {
        name: "set/pipe_expect_fraction",
        why: "a fraction for a frame count",
        files: &[],
        args: &["check", "tests/graphs/pipe.toml", "--set", "sink.expect=1.5"],
        code: 2,
        stderr: r#"error: --set sink.expect=1.5: parameter "expect" of node "sink" expects int, found float 1.5"#,
    },
    Case {
        name: "set/uniform_budget_zero",
        why: "sampler.uniform needs at least one frame",
        files: &[],
        args: &["check", "tests/graphs/align.toml", "--set", "sampler.budget=0"],
        code: 2,
        stderr: r#"error: --set sampler.budget=0: parameter "budget" of node "sampler" (sampler.uniform) must be >= 1, found 0"#,
    },
    Case {
        name: "set/run_refuses_before_start",
        why: "`smrun GRAPH --set` checks ranges before any process starts",
        files: &[],
        args: &["graphs/paper.toml", "--set", "align.depth_window=99"],
        code: 2,
        stderr: r#"error: --set align.depth_window=99: parameter "depth_window" of node "align" (align.mst) must lie in [0, 16], found 99"#,
    },
    Case {
        name: "set/graph_command",
        why: "`smrun graph` validates --set too",
        files: &[],
        args: &["graph", "graphs/paper.toml", "--set", "segment.stride=0"],
        code: 2,
        stderr: r#"error: --set segment.stride=0: parameter "stride" of node "segment" (segment.depth) must lie in [1, 4294967295], found 0"#,
    },
    graph!(
        "header/input_not_a_string",
        "the graph's input must name node parameters",
        "[graph]\nname = \"a\"\ninput = 3\n\n[[node]]\nid = \"s\"\nkind = \"test.source\"\n",
        "error: {tmp}/g.toml:3:9: invalid graph file: a \"node.param\" string or a list of them, e.g. input = \"source.path\"",
    ),
    Case {
        name: "cli/render_zero_frames",
        why: "a walk of no frames is a usage error",
        files: &[],
        args: &["scene", "render", "--random", "--frames", "0", "--out", "{tmp}/r"],
        code: 2,
        stderr: "error: invalid value '0' for '--frames <FRAMES>': 0 is not in 1..=1000000\n\nFor more information, try '--help'.",
    },
    graph!(
        "toml/node_with_one_bracket",
        "[node] written for [[node]]: the brackets are named",
        "[node]\nid = \"s\"\nkind = \"test.source\"\n",
        "error: {tmp}/g.toml:1:1: invalid graph file: invalid type: map, expected a sequence; each node is its own [[node]] table (two brackets)",
    ),
    graph!(
        "toml/graph_with_two_brackets",
        "[[graph]] written for [graph]: the brackets are named",
        "[[graph]]\nname = \"x\"\n",
        "error: {tmp}/g.toml:1:1: invalid graph file: invalid type: map, expected a string; the header is one [graph] table (one bracket)",
    ),
    // ---- One mistake, one message ---------------------------------------------------------
    graph!(
        "node/duplicate_id_with_inputs",
        "a duplicate node whose copy wires to the original: no made-up cycle",
        "[[node]]\nid = \"s\"\nkind = \"test.source\"\n\n[[node]]\nid = \"s\"\nkind = \"test.passthrough\"\ninputs = { in = \"s/frames\" }\n",
        "error: {tmp}/g.toml:6:6: duplicate node id \"s\" (first defined at line 2)",
    ),
    graph!(
        "wire/undeclared_port_to_itself",
        "an input on a port the node lacks, wired to itself: no made-up cycle",
        "[[node]]\nid = \"q\"\nkind = \"source.query\"\nparams = { text = \"how many chairs?\" }\ninputs = { frames = \"q/query\" }\n",
        "error: {tmp}/g.toml:5:12: node \"q\" (source.query) has no input port \"frames\"; it has none",
    ),
    graph!(
        "kind/typo_with_consumers",
        "a node whose kind is mistyped is reported once, not again by each node it feeds",
        "[[node]]\nid = \"source\"\nkind = \"test.sorce\"\n\n[[node]]\nid = \"relay\"\nkind = \"test.passthrough\"\ninputs = { in = \"source/frames\" }\n",
        "error: {tmp}/g.toml:3:8: unknown stage kind \"test.sorce\"; did you mean \"test.source\"?; run `smrun stages` to list them",
    ),
    Case {
        name: "set/param_of_a_stage_without_params",
        why: "a stage with no parameters says it has none",
        files: &[],
        args: &["check", "tests/graphs/pipe.toml", "--set", "relay.frames=3"],
        code: 2,
        stderr: "error: --set relay.frames=3: node \"relay\" (test.passthrough) has no parameter \"frames\"; it has none",
    },
    set!(
        "set/float_nan",
        "NaN is not a usable float",
        "sampler.gamma=nan",
        r#"error: --set sampler.gamma=nan: parameter "gamma" of node "sampler" expects a finite float, found float nan"#,
    ),
    set!(
        "set/range_width_zero",
        "a zero-pixel memory image",
        "rasterise.width=0",
        r#"error: --set rasterise.width=0: parameter "width" of node "rasterise" (rasterise.bev) must lie in [16, 16384], found 0"#,
    ),
    set!(
        "set/range_max_frames_negative",
        "max_frames counts frames (0 = all)",
        "source.max_frames=-1",
        r#"error: --set source.max_frames=-1: parameter "max_frames" of node "source" (source.scene) must be >= 0, found -1"#,
    ),
    Case {
        name: "cli/mistyped_command",
        why: "a mistyped command is named and the right one suggested",
        files: &[],
        args: &["chek", "graphs/paper.toml"],
        code: 2,
        stderr: "error: unrecognized subcommand 'chek'\n\n  tip: a similar subcommand exists: 'check'\n\nUsage: smrun <COMMAND>\n\nFor more information, try '--help'.",
    },
    // ---- The command line ----------------------------------------------------------------
    Case {
        name: "cli/unknown_command",
        why: "a word that is neither a command nor a file",
        files: &[],
        args: &["frobnicate"],
        code: 2,
        stderr: "error: unrecognized subcommand 'frobnicate'\n\nUsage: smrun <COMMAND>\n\nFor more information, try '--help'.",
    },
    Case {
        name: "cli/missing_graph_for_check",
        why: "check without a graph",
        files: &[],
        args: &["check"],
        code: 2,
        stderr: "error: the following required arguments were not provided:
  <GRAPH>

Usage: smrun check <GRAPH>

For more information, try '--help'.",
    },
    Case {
        name: "cli/missing_graph_for_graph",
        why: "graph without a graph",
        files: &[],
        args: &["graph"],
        code: 2,
        stderr: "error: the following required arguments were not provided:
  <GRAPH>

Usage: smrun graph <GRAPH>

For more information, try '--help'.",
    },
    Case {
        name: "cli/unknown_flag",
        why: "a flag check does not have",
        files: &[],
        args: &["check", "--bogus", "graphs/paper.toml"],
        code: 2,
        stderr: "error: unexpected argument '--bogus' found

  tip: to pass '--bogus' as a value, use '-- --bogus'

Usage: smrun check [OPTIONS] <GRAPH>

For more information, try '--help'.",
    },
    Case {
        name: "cli/flag_typo",
        why: "--quer for --query gets a suggestion",
        files: &[],
        args: &["graphs/paper.toml", "--quer", "x"],
        code: 2,
        stderr: "error: unexpected argument '--quer' found

  tip: a similar argument exists: '--query'

Usage: smrun run --query <QUERY> <GRAPH>

For more information, try '--help'.",
    },
    Case {
        name: "cli/query_on_check",
        why: "check takes no question",
        files: &[],
        args: &["check", "graphs/paper.toml", "--query", "x"],
        code: 2,
        stderr: "error: unexpected argument '--query' found

  tip: to pass '--query' as a value, use '-- --query'

Usage: smrun check <GRAPH>

For more information, try '--help'.",
    },
    Case {
        name: "cli/extra_argument",
        why: "two graphs for check",
        files: &[],
        args: &["check", "graphs/paper.toml", "extra"],
        code: 2,
        stderr: "error: unexpected argument 'extra' found

Usage: smrun check [OPTIONS] <GRAPH>

For more information, try '--help'.",
    },
    Case {
        name: "cli/set_without_value",
        why: "--set as the last argument",
        files: &[],
        args: &["check", "graphs/paper.toml", "--set"],
        code: 2,
        stderr: "error: a value is required for '--set <NODE.PARAM=VALUE>' but none was supplied

For more information, try '--help'.",
    },
    Case {
        name: "cli/stages_unknown_flag",
        why: "a flag stages does not have",
        files: &[],
        args: &["stages", "--all"],
        code: 2,
        stderr: "error: unexpected argument '--all' found

Usage: smrun stages [OPTIONS]

For more information, try '--help'.",
    },
    Case {
        name: "cli/unknown_short_flag",
        why: "-v is not --version",
        files: &[],
        args: &["-v"],
        code: 2,
        stderr: "error: unexpected argument '-v' found

Usage: smrun <COMMAND>

For more information, try '--help'.",
    },
    Case {
        name: "cli/query_without_query_param",
        why: "--query on a graph that declares no query parameter",
        files: &[],
        args: &["tests/graphs/pipe.toml", "--query", "how many?"],
        code: 2,
        stderr: r#"error: --query: graph tests/graphs/pipe.toml declares no query parameter ([graph] query = "NODE.PARAM")"#,
    },
    Case {
        name: "cli/option_without_query",
        why: "--option needs --query",
        files: &[],
        args: &["graphs/paper.toml", "--option", "A. chair"],
        code: 2,
        stderr: "error: the following required arguments were not provided:
  --query <QUERY>

Usage: smrun run --query <QUERY> --option <OPTIONS> <GRAPH>

For more information, try '--help'.",
    },
    Case {
        name: "cli/input_does_not_exist",
        why: "--input names nothing",
        files: &[],
        args: &["graphs/paper.toml", "--input", "/nonexistent/walk"],
        code: 2,
        stderr: "error: --input /nonexistent/walk: no such file or directory",
    },
    Case {
        name: "cli/input_does_not_exist_check",
        why: "check --input names nothing",
        files: &[],
        args: &["check", "graphs/paper.toml", "--input", "{tmp}/walk"],
        code: 2,
        stderr: "error: --input {tmp}/walk: no such file or directory",
    },
    Case {
        name: "cli/input_without_input_param",
        why: "--input on a graph that declares no input parameter",
        files: &[],
        args: &["tests/graphs/pipe.toml", "--input", "{tmp}"],
        code: 2,
        stderr: r#"error: --input: graph tests/graphs/pipe.toml declares no input parameter ([graph] input = "NODE.PARAM")"#,
    },
    Case {
        name: "cli/input_without_input_param_check",
        why: "check --input on a graph that declares no input parameter",
        files: &[],
        args: &["check", "tests/graphs/pipe.toml", "--input", "{tmp}"],
        code: 2,
        stderr: r#"error: --input: graph tests/graphs/pipe.toml declares no input parameter ([graph] input = "NODE.PARAM")"#,
    },
    Case {
        name: "cli/timeout_not_a_number",
        why: "--timeout takes whole seconds",
        files: &[],
        args: &["graphs/paper.toml", "--timeout", "abc"],
        code: 2,
        stderr: "error: invalid value 'abc' for '--timeout <SECONDS>': invalid digit found in string

For more information, try '--help'.",
    },
    Case {
        name: "cli/run_missing_graph_file",
        why: "`smrun FILE.toml` on a file that does not exist",
        files: &[],
        args: &["{tmp}/nope.toml"],
        code: 2,
        stderr: "error: {tmp}/nope.toml: cannot read graph file: No such file or directory (os error 2)",
    },
    Case {
        name: "cli/run_bad_graph",
        why: "`smrun run` validates before starting anything",
        files: &[Op::Text("g.toml", "[graph]\nname = \"a\"\nname = \"b\"\n")],
        args: &["run", "{tmp}/g.toml", "--query", "x"],
        code: 2,
        stderr: "error: {tmp}/g.toml:3:1: invalid graph file: duplicate key",
    },
    Case {
        name: "cli/graph_bad_graph",
        why: "`smrun graph` validates too",
        files: &[Op::Text("g.toml", "[[node]]\nid = \"s\"\nkind = \"test.sorce\"\n")],
        args: &["graph", "{tmp}/g.toml"],
        code: 2,
        stderr: r#"error: {tmp}/g.toml:3:8: unknown stage kind "test.sorce"; did you mean "test.source"?; run `smrun stages` to list them"#,
    },
    Case {
        name: "cli/scene_render_without_out",
        why: "scene render needs --out",
        files: &[],
        args: &["scene", "render", "--random"],
        code: 2,
        stderr: "error: the following required arguments were not provided:
  --out <OUT>

Usage: smrun scene render --out <OUT> --random

For more information, try '--help'.",
    },
    Case {
        name: "cli/scene_render_without_layout",
        why: "scene render needs a layout",
        files: &[],
        args: &["scene", "render", "--out", "{tmp}/r"],
        code: 2,
        stderr: "error: give --vsibench META.json --scene ID, or --random",
    },
    Case {
        name: "cli/scene_render_frames_word",
        why: "--frames takes a number",
        files: &[],
        args: &["scene", "render", "--random", "--frames", "abc", "--out", "{tmp}/r"],
        code: 2,
        stderr: "error: invalid value 'abc' for '--frames <FRAMES>': invalid digit found in string

For more information, try '--help'.",
    },
    Case {
        name: "cli/scene_render_vsibench_missing",
        why: "a VSI-Bench meta file that does not exist",
        files: &[],
        args: &["scene", "render", "--vsibench", "{tmp}/meta.json", "--scene", "1", "--out", "{tmp}/r"],
        code: 2,
        stderr: "error: {tmp}/meta.json: No such file or directory (os error 2)",
    },
    Case {
        name: "cli/scene_subcommand_typo",
        why: "rendr for render gets a suggestion",
        files: &[],
        args: &["scene", "rendr", "--random"],
        code: 2,
        stderr: "error: unrecognized subcommand 'rendr'

  tip: a similar subcommand exists: 'render'

Usage: smrun scene <COMMAND>

For more information, try '--help'.",
    },
    Case {
        name: "cli/scene_resample_every_zero",
        why: "keeping every 0th frame",
        files: &[],
        args: &["scene", "resample", "--input", "{scene}", "--every", "0", "--out", "{tmp}/r"],
        code: 2,
        stderr: "error: --every must be >= 1",
    },
    Case {
        name: "cli/bench_subcommand_typo",
        why: "reel for real gets a suggestion",
        files: &[],
        args: &["bench", "reel"],
        code: 2,
        stderr: "error: unrecognized subcommand 'reel'

  tip: a similar subcommand exists: 'real'

Usage: smrun bench <COMMAND>

For more information, try '--help'.",
    },
    // ---- Scene directories (check graphs/paper.toml --input {tmp}/scene) -----------------
    scene!(
        "scene/no_camera_json",
        "camera.json left out",
        [Op::Remove("scene/camera.json")],
        r#"error: node "source" (source.scene): {tmp}/scene/camera.json: No such file or directory (os error 2)"#,
    ),
    scene!(
        "scene/camera_json_is_a_folder",
        "a folder named camera.json",
        [Op::Remove("scene/camera.json"), Op::Copy("scene/frames", "scene/camera.json")],
        r#"error: node "source" (source.scene): {tmp}/scene/camera.json: Is a directory (os error 21)"#,
    ),
    scene!(
        "scene/camera_json_empty",
        "an empty camera.json",
        [Op::Text("scene/camera.json", "")],
        r#"error: node "source" (source.scene): {tmp}/scene/camera.json: EOF while parsing a value at line 1 column 0"#,
    ),
    scene!(
        "scene/camera_json_truncated",
        "camera.json cut off mid-object",
        [Op::Text("scene/camera.json", "{\"fx\": 525.0, \"fy\": 525.0,")],
        r#"error: node "source" (source.scene): {tmp}/scene/camera.json: EOF while parsing a value at line 1 column 26"#,
    ),
    scene!(
        "scene/camera_json_trailing_comma",
        "a trailing comma in camera.json",
        [Op::Text("scene/camera.json", "{\"fx\": 525.0, \"fy\": 525, \"cx\": 319.5, \"cy\": 239.5, \"width\": 640, \"height\": 480, \"depth_scale\": 5000,}")],
        r#"error: node "source" (source.scene): {tmp}/scene/camera.json: trailing comma at line 1 column 101"#,
    ),
    scene!(
        "scene/camera_json_single_quotes",
        "single-quoted keys (a Python dict)",
        [Op::Text("scene/camera.json", "{'fx': 525.0}")],
        r#"error: node "source" (source.scene): {tmp}/scene/camera.json: key must be a string at line 1 column 2"#,
    ),
    scene!(
        "scene/camera_missing_fx",
        "no focal length",
        [Op::Text("scene/camera.json", "{\"fy\": 525.0, \"cx\": 319.5, \"cy\": 239.5, \"width\": 640, \"height\": 480, \"depth_scale\": 5000.0}")],
        r#"error: node "source" (source.scene): {tmp}/scene/camera.json: missing field `fx` at line 1 column 91"#,
    ),
    scene!(
        "scene/camera_missing_cx",
        "no principal point",
        [Op::Text("scene/camera.json", "{\"fx\": 525.0, \"fy\": 525, \"width\": 640, \"height\": 480, \"depth_scale\": 5000}")],
        r#"error: node "source" (source.scene): {tmp}/scene/camera.json: missing field `cx` at line 1 column 74"#,
    ),
    scene!(
        "scene/camera_negative_fx",
        "a negative focal length",
        [Op::Text("scene/camera.json", "{\"fx\": -525.0, \"fy\": 525.0, \"cx\": 319.5, \"cy\": 239.5, \"width\": 640, \"height\": 480, \"depth_scale\": 5000.0}")],
        "error: node \"source\" (source.scene): {tmp}/scene/camera.json: field `fx`: must be positive, found -525",
    ),
    scene!(
        "scene/camera_zero_fy",
        "a zero focal length",
        [Op::Text("scene/camera.json", "{\"fx\": 525.0, \"fy\": 0, \"cx\": 319.5, \"cy\": 239.5, \"width\": 640, \"height\": 480, \"depth_scale\": 5000.0}")],
        "error: node \"source\" (source.scene): {tmp}/scene/camera.json: field `fy`: must be positive, found 0",
    ),
    scene!(
        "scene/camera_zero_width",
        "a zero image width",
        [Op::Text("scene/camera.json", "{\"fx\": 525.0, \"fy\": 525, \"cx\": 319.5, \"cy\": 239.5, \"width\": 0, \"height\": 480, \"depth_scale\": 5000.0}")],
        "error: node \"source\" (source.scene): {tmp}/scene/camera.json: field `width/height`: must be non-zero",
    ),
    scene!(
        "scene/camera_negative_height",
        "a negative image height",
        [Op::Text("scene/camera.json", "{\"fx\": 525.0, \"fy\": 525, \"cx\": 319.5, \"cy\": 239.5, \"width\": 640, \"height\": -480, \"depth_scale\": 5000.0}")],
        r#"error: node "source" (source.scene): {tmp}/scene/camera.json: invalid value: integer `-480`, expected u32 at line 1 column 79"#,
    ),
    scene!(
        "scene/camera_width_string",
        "a quoted image width",
        [Op::Text("scene/camera.json", "{\"fx\": 525.0, \"fy\": 525, \"cx\": 319.5, \"cy\": 239.5, \"width\": \"640\", \"height\": 480, \"depth_scale\": 5000.0}")],
        r#"error: node "source" (source.scene): {tmp}/scene/camera.json: invalid type: string "640", expected u32 at line 1 column 65"#,
    ),
    scene!(
        "scene/camera_no_depth_scale",
        "depth/ without depth_scale",
        [Op::Text("scene/camera.json", "{\"fx\": 525.0, \"fy\": 525, \"cx\": 319.5, \"cy\": 239.5, \"width\": 640, \"height\": 480}")],
        "error: node \"source\" (source.scene): {tmp}/scene/camera.json: field `depth_scale`: required because depth/ exists",
    ),
    scene!(
        "scene/camera_depth_scale_typo",
        "a misspelt depth_scale counts as none",
        [Op::Text("scene/camera.json", "{\"fx\": 525.0, \"fy\": 525, \"cx\": 319.5, \"cy\": 239.5, \"width\": 640, \"height\": 480, \"depth_scal\": 5000}")],
        "error: node \"source\" (source.scene): {tmp}/scene/camera.json: field `depth_scale`: required because depth/ exists",
    ),
    scene!(
        "scene/camera_zero_depth_scale",
        "depth_scale 0",
        [Op::Text("scene/camera.json", "{\"fx\": 525.0, \"fy\": 525, \"cx\": 319.5, \"cy\": 239.5, \"width\": 640, \"height\": 480, \"depth_scale\": 0}")],
        "error: node \"source\" (source.scene): {tmp}/scene/camera.json: field `depth_scale`: must be positive, found 0",
    ),
    scene!(
        "scene/camera_negative_depth_scale",
        "a negative depth_scale",
        [Op::Text("scene/camera.json", "{\"fx\": 525.0, \"fy\": 525, \"cx\": 319.5, \"cy\": 239.5, \"width\": 640, \"height\": 480, \"depth_scale\": -1000}")],
        "error: node \"source\" (source.scene): {tmp}/scene/camera.json: field `depth_scale`: must be positive, found -1000",
    ),
    scene!(
        "scene/camera_negative_fps",
        "a negative frame rate",
        [Op::Text("scene/camera.json", "{\"fx\": 525.0, \"fy\": 525, \"cx\": 319.5, \"cy\": 239.5, \"width\": 640, \"height\": 480, \"depth_scale\": 5000, \"fps\": -30}")],
        "error: node \"source\" (source.scene): {tmp}/scene/camera.json: field `fps`: must be positive, found -30",
    ),
    scene!(
        "scene/no_frames_folder",
        "frames/ left out",
        [Op::Remove("scene/frames")],
        r#"error: node "source" (source.scene): {tmp}/scene/frames: No such file or directory (os error 2)"#,
    ),
    scene!(
        "scene/frames_is_a_file",
        "a file named frames",
        [Op::Remove("scene/frames"), Op::Text("scene/frames", "")],
        r#"error: node "source" (source.scene): {tmp}/scene/frames: Not a directory (os error 20)"#,
    ),
    scene!(
        "scene/frames_empty",
        "an empty frames/ folder",
        [
            Op::Remove("scene/frames/000000.png"),
            Op::Remove("scene/frames/000001.png"),
            Op::Remove("scene/frames/000002.png"),
            Op::Remove("scene/frames/000003.png"),
        ],
        r#"error: node "source" (source.scene): {tmp}/scene/frames: no frames (expected frames/000000.png or .jpg ...)"#,
    ),
    scene!(
        "scene/frames_with_a_prefix",
        "frame_000000.png is not a frame number",
        [
            Op::Rename("scene/frames/000000.png", "scene/frames/frame_000000.png"),
            Op::Rename("scene/frames/000001.png", "scene/frames/frame_000001.png"),
            Op::Rename("scene/frames/000002.png", "scene/frames/frame_000002.png"),
            Op::Rename("scene/frames/000003.png", "scene/frames/frame_000003.png"),
        ],
        r#"error: node "source" (source.scene): {tmp}/scene/frames: no frames (expected frames/000000.png or .jpg ...)"#,
    ),
    scene!(
        "scene/frames_gap",
        "frame 2 missing, 5 in its place",
        [Op::Rename("scene/frames/000002.png", "scene/frames/000005.png")],
        "error: node \"source\" (source.scene): {tmp}/scene/frames/000003.png: field `file name`: images must be numbered from 000000 without gaps or duplicates; expected index 2",
    ),
    scene!(
        "scene/frames_start_at_one",
        "frames numbered from 1",
        [Op::Rename("scene/frames/000000.png", "scene/frames/000004.png")],
        "error: node \"source\" (source.scene): {tmp}/scene/frames/000001.png: field `file name`: images must be numbered from 000000 without gaps or duplicates; expected index 0",
    ),
    scene!(
        "scene/frames_duplicate_number",
        "1.png and 000001.png are the same frame",
        [Op::Copy("scene/frames/000001.png", "scene/frames/1.png")],
        "error: node \"source\" (source.scene): {tmp}/scene/frames/1.png: field `file name`: images must be numbered from 000000 without gaps or duplicates; expected index 2",
    ),
    scene!(
        "scene/frame_wrong_size",
        "one frame at half the camera's size",
        [Op::Png("scene/frames/000002.png", Pixels::Rgb8, 320, 240)],
        "error: node \"source\" (source.scene): {tmp}/scene/frames/000002.png: field `size`: 320x240 differs from camera.json's 640x480",
    ),
    scene!(
        "scene/first_frame_wrong_size",
        "the first frame one pixel too wide",
        [Op::Png("scene/frames/000000.png", Pixels::Rgb8, 641, 480)],
        "error: node \"source\" (source.scene): {tmp}/scene/frames/000000.png: field `size`: 641x480 differs from camera.json's 640x480",
    ),
    scene!(
        "scene/frame_not_an_image",
        "a text file named like a frame",
        [Op::Text("scene/frames/000002.png", "hello\n")],
        r#"error: node "source" (source.scene): {tmp}/scene/frames/000002.png: cannot decode or encode image: Format error decoding Png: Invalid PNG signature."#,
    ),
    scene!(
        "scene/first_frame_not_an_image",
        "the first frame is text",
        [Op::Text("scene/frames/000000.png", "hello\n")],
        r#"error: node "source" (source.scene): {tmp}/scene/frames/000000.png: cannot decode or encode image: Format error decoding Png: Invalid PNG signature."#,
    ),
    scene!(
        "scene/first_frame_truncated",
        "the first frame cut off after its header",
        [Op::Truncate("scene/frames/000000.png", 2000)],
        r#"error: node "source" (source.scene): {tmp}/scene/frames/000000.png: cannot decode or encode image: unexpected end of file"#,
    ),
    scene!(
        "scene/depth_gap",
        "depth 2 missing, 4 in its place",
        [Op::Rename("scene/depth/000002.png", "scene/depth/000004.png")],
        "error: node \"source\" (source.scene): {tmp}/scene/depth/000003.png: field `file name`: images must be numbered from 000000 without gaps or duplicates; expected index 2",
    ),
    scene!(
        "scene/depth_missing_middle",
        "depth 1 missing",
        [Op::Remove("scene/depth/000001.png")],
        "error: node \"source\" (source.scene): {tmp}/scene/depth/000002.png: field `file name`: images must be numbered from 000000 without gaps or duplicates; expected index 1",
    ),
    scene!(
        "scene/depth_missing_last",
        "the last depth image missing",
        [Op::Remove("scene/depth/000003.png")],
        "error: node \"source\" (source.scene): {tmp}/scene/depth: field `frame count`: 3 depth images for 4 frames (one depth/NNNNNN.png per frame)",
    ),
    scene!(
        "scene/depth_extra",
        "one depth image more than frames",
        [Op::Copy("scene/depth/000003.png", "scene/depth/000004.png")],
        "error: node \"source\" (source.scene): {tmp}/scene/depth: field `frame count`: 5 depth images for 4 frames (one depth/NNNNNN.png per frame)",
    ),
    scene!(
        "scene/depth_empty",
        "an empty depth/ folder",
        [
            Op::Remove("scene/depth/000000.png"),
            Op::Remove("scene/depth/000001.png"),
            Op::Remove("scene/depth/000002.png"),
            Op::Remove("scene/depth/000003.png"),
        ],
        "error: node \"source\" (source.scene): {tmp}/scene/depth: field `frame count`: 0 depth images for 4 frames (one depth/NNNNNN.png per frame)",
    ),
    scene!(
        "scene/depth_as_jpg",
        "depth saved as JPEG is not read",
        [
            Op::Rename("scene/depth/000000.png", "scene/depth/000000.jpg"),
            Op::Rename("scene/depth/000001.png", "scene/depth/000001.jpg"),
            Op::Rename("scene/depth/000002.png", "scene/depth/000002.jpg"),
            Op::Rename("scene/depth/000003.png", "scene/depth/000003.jpg"),
        ],
        "error: node \"source\" (source.scene): {tmp}/scene/depth: field `frame count`: 0 depth images for 4 frames (one depth/NNNNNN.png per frame)",
    ),
    scene!(
        "scene/depth_wrong_size",
        "one depth image at half size",
        [Op::Png("scene/depth/000001.png", Pixels::Luma16, 320, 240)],
        "error: node \"source\" (source.scene): {tmp}/scene/depth/000001.png: field `size`: 320x240 differs from camera.json's 640x480",
    ),
    scene!(
        "scene/depth_8_bit",
        "8-bit depth",
        [Op::Png("scene/depth/000000.png", Pixels::Luma8, 640, 480)],
        "error: node \"source\" (source.scene): {tmp}/scene/depth/000000.png: field `pixel format`: expected 16-bit greyscale, found L8",
    ),
    scene!(
        "scene/depth_8_bit_later_frame",
        "an 8-bit depth image among 16-bit ones is found before the start, not mid-run",
        [Op::Png("scene/depth/000002.png", Pixels::Luma8, 640, 480)],
        "error: node \"source\" (source.scene): {tmp}/scene/depth/000002.png: field `pixel format`: expected 16-bit greyscale, found L8",
    ),
    scene!(
        "scene/depth_is_colour",
        "a colour frame copied into depth/",
        [Op::Copy("scene/frames/000000.png", "scene/depth/000000.png")],
        "error: node \"source\" (source.scene): {tmp}/scene/depth/000000.png: field `pixel format`: expected 16-bit greyscale, found Rgb8",
    ),
    scene!(
        "scene/depth_not_an_image",
        "a text file named like a depth image",
        [Op::Text("scene/depth/000001.png", "hi\n")],
        r#"error: node "source" (source.scene): {tmp}/scene/depth/000001.png: cannot decode or encode image: unexpected end of file"#,
    ),
    scene!(
        "scene/no_depth",
        "frames only for a graph that needs sensor depth: points at paper-rgb",
        [Op::Remove("scene/depth")],
        r#"error: {tmp}/scene: no depth/ folder, but "segment" (segment.depth), "align" (align.mst), "refine" (refine.geometry) need source/depth; for frames only, run graphs/paper-rgb.toml (depth from a model)"#,
    ),
    scene!(
        "scene/depth_is_a_file",
        "a file named depth counts as no depth/",
        [Op::Remove("scene/depth"), Op::Text("scene/depth", "")],
        r#"error: {tmp}/scene: no depth/ folder, but "segment" (segment.depth), "align" (align.mst), "refine" (refine.geometry) need source/depth; for frames only, run graphs/paper-rgb.toml (depth from a model)"#,
    ),
    Case {
        name: "scene/no_depth_real_graph",
        why: "frames only for graphs/real.toml",
        files: &[Op::Scene("scene"), Op::Remove("scene/depth")],
        args: &["check", "graphs/real.toml", "--input", "{tmp}/scene"],
        code: 2,
        stderr: r#"error: {tmp}/scene: no depth/ folder, but "segment" (segment.depth), "align" (align.mst), "refine" (refine.geometry) need source/depth; for frames only, run graphs/paper-rgb.toml (depth from a model)"#,
    },
    Case {
        name: "scene/input_is_an_image",
        why: "one frame given as the scene",
        files: &[Op::Scene("scene")],
        args: &["check", "graphs/paper.toml", "--input", "{tmp}/scene/frames/000000.png"],
        code: 2,
        stderr: r#"error: node "source" (source.scene): {tmp}/scene/frames/000000.png: not a directory (a scene is a folder: camera.json, frames/, depth/)"#,
    },
    Case {
        name: "scene/input_not_a_scene",
        why: "a folder of graphs given as the scene (a relative --input is made absolute)",
        files: &[],
        args: &["check", "graphs/paper.toml", "--input", "tests/graphs"],
        code: 2,
        stderr: r#"error: node "source" (source.scene): {repo}/tests/graphs/camera.json: No such file or directory (os error 2)"#,
    },
    Case {
        name: "scene/rgb_graph_frames_gap",
        why: "paper-rgb checks the frames too",
        files: &[
            Op::Scene("scene"),
            Op::Remove("scene/depth"),
            Op::Rename("scene/frames/000002.png", "scene/frames/000005.png"),
        ],
        args: &["check", "graphs/paper-rgb.toml", "--input", "{tmp}/scene"],
        code: 2,
        stderr: "error: node \"source\" (source.scene): {tmp}/scene/frames/000003.png: field `file name`: images must be numbered from 000000 without gaps or duplicates; expected index 2",
    },
    Case {
        name: "scene/rgb_graph_frame_wrong_size",
        why: "paper-rgb checks frame sizes",
        files: &[
            Op::Scene("scene"),
            Op::Remove("scene/depth"),
            Op::Png("scene/frames/000003.png", Pixels::Rgb8, 480, 640),
        ],
        args: &["check", "graphs/paper-rgb.toml", "--input", "{tmp}/scene"],
        code: 2,
        stderr: "error: node \"source\" (source.scene): {tmp}/scene/frames/000003.png: field `size`: 480x640 differs from camera.json's 640x480",
    },
    Case {
        name: "scene/rgb_graph_camera_json_missing",
        why: "paper-rgb needs camera.json",
        files: &[Op::Scene("scene"), Op::Remove("scene/depth"), Op::Remove("scene/camera.json")],
        args: &["check", "graphs/paper-rgb.toml", "--input", "{tmp}/scene"],
        code: 2,
        stderr: r#"error: node "source" (source.scene): {tmp}/scene/camera.json: No such file or directory (os error 2)"#,
    },
    Case {
        name: "scene/run_no_camera_json",
        why: "`smrun GRAPH --input` refuses the scene before any process starts",
        files: &[Op::Scene("scene"), Op::Remove("scene/camera.json")],
        args: &["graphs/paper.toml", "--input", "{tmp}/scene", "--query", "How many chairs?"],
        code: 2,
        stderr: r#"error: node "source" (source.scene): {tmp}/scene/camera.json: No such file or directory (os error 2)"#,
    },
    Case {
        name: "scene/run_no_depth",
        why: "`smrun run` refuses frames only for a depth graph before any process starts",
        files: &[Op::Scene("scene"), Op::Remove("scene/depth")],
        args: &["run", "graphs/paper.toml", "--input", "{tmp}/scene"],
        code: 2,
        stderr: r#"error: {tmp}/scene: no depth/ folder, but "segment" (segment.depth), "align" (align.mst), "refine" (refine.geometry) need source/depth; for frames only, run graphs/paper-rgb.toml (depth from a model)"#,
    },
    Case {
        name: "scene/run_rgb_frame_not_an_image",
        why: "`smrun` on paper-rgb refuses a broken frame before any process starts",
        files: &[
            Op::Scene("scene"),
            Op::Remove("scene/depth"),
            Op::Text("scene/frames/000001.png", "not a png\n"),
        ],
        args: &["graphs/paper-rgb.toml", "--input", "{tmp}/scene"],
        code: 2,
        stderr: r#"error: node "source" (source.scene): {tmp}/scene/frames/000001.png: cannot decode or encode image: Format error decoding Png: Invalid PNG signature."#,
    },
    // ---- smrun ask ------------------------------------------------------------------------
    ask!(
        "ask/memory_missing",
        "a memory file that does not exist",
        [],
        "{tmp}/memory.json",
        "How many chair(s) are in this room?",
        "error: {tmp}/memory.json: No such file or directory (os error 2)",
    ),
    ask!(
        "ask/memory_is_a_folder",
        "the scene folder instead of its memory",
        [],
        "{scene}",
        "How many chair(s) are in this room?",
        "error: {scene}: Is a directory (os error 21)",
    ),
    ask!(
        "ask/memory_not_json",
        "a memory file that is not JSON",
        [Op::Text("memory.json", "{not json\n")],
        "{tmp}/memory.json",
        "How many chair(s) are in this room?",
        "error: {tmp}/memory.json: field `(document)`: key must be a string at line 1 column 2",
    ),
    ask!(
        "ask/memory_empty",
        "an empty memory file",
        [Op::Text("memory.json", "")],
        "{tmp}/memory.json",
        "How many chair(s) are in this room?",
        "error: {tmp}/memory.json: field `(document)`: EOF while parsing a value at line 1 column 0",
    ),
    ask!(
        "ask/memory_is_a_list",
        "a JSON list instead of a memory",
        [Op::Text("memory.json", "[]\n")],
        "{tmp}/memory.json",
        "How many chair(s) are in this room?",
        "error: {tmp}/memory.json: field `(document)`: expected a JSON object",
    ),
    ask!(
        "ask/memory_without_version",
        "some other JSON file",
        [Op::Text("memory.json", "{\"objects\": 3}\n")],
        "{tmp}/memory.json",
        "How many chair(s) are in this room?",
        "error: {tmp}/memory.json: field `version`: missing",
    ),
    ask!(
        "ask/question_empty",
        "an empty question",
        [],
        "{scene}/gt/memory.json",
        "",
        "error: --question is empty",
    ),
    ask!(
        "ask/question_blank",
        "a question of spaces",
        [],
        "{scene}/gt/memory.json",
        "   ",
        "error: --question is empty",
    ),
    ask!(
        "ask/question_unparseable",
        "a question no template matches",
        [],
        "{scene}/gt/memory.json",
        "What is the meaning of life?",
        r#"error: --question: cannot parse the question "What is the meaning of life?": no known question template matches"#,
    ),
    ask!(
        "ask/question_one_word",
        "a label instead of a question",
        [],
        "{scene}/gt/memory.json",
        "chair",
        r#"error: --question: cannot parse the question "chair": no known question template matches"#,
    ),
    Case {
        name: "ask/no_question",
        why: "--question left out",
        files: &[],
        args: &["ask", "--memory", "{scene}/gt/memory.json"],
        code: 2,
        stderr: "error: the following required arguments were not provided:
  --question <QUESTION>

Usage: smrun ask --memory <MEMORY> --question <QUESTION>

For more information, try '--help'.",
    },
    Case {
        name: "ask/no_memory",
        why: "--memory left out",
        files: &[],
        args: &["ask", "--question", "How many chairs?"],
        code: 2,
        stderr: "error: the following required arguments were not provided:
  --memory <MEMORY>

Usage: smrun ask --memory <MEMORY> --question <QUESTION>

For more information, try '--help'.",
    },
    Case {
        name: "ask/backend_unknown",
        why: "a backend that does not exist",
        files: &[],
        args: &["ask", "--memory", "{scene}/gt/memory.json", "--question", ASK_Q, "--backend", "gpt"],
        code: 2,
        stderr: "error: invalid value 'gpt' for '--backend <BACKEND>'
  [possible values: geometric, llama]

For more information, try '--help'.",
    },
    Case {
        name: "ask/model_without_llama",
        why: "--model with the geometric backend",
        files: &[],
        args: &["ask", "--memory", "{scene}/gt/memory.json", "--question", ASK_Q, "--model", "x.gguf"],
        code: 2,
        stderr: "error: --model and --mmproj need --backend llama",
    },
    Case {
        name: "ask/mmproj_without_llama",
        why: "--mmproj with the geometric backend",
        files: &[],
        args: &["ask", "--memory", "{scene}/gt/memory.json", "--question", ASK_Q, "--mmproj", "x.gguf"],
        code: 2,
        stderr: "error: --model and --mmproj need --backend llama",
    },
    Case {
        name: "ask/llama_without_model",
        why: "--backend llama needs its model",
        files: &[],
        args: &["ask", "--memory", "{scene}/gt/memory.json", "--question", ASK_Q, "--backend", "llama"],
        code: 2,
        stderr: "error: the following required arguments were not provided:
  --model <MODEL>

Usage: smrun ask --memory <MEMORY> --question <QUESTION> --backend <BACKEND> --model <MODEL>

For more information, try '--help'.",
    },
    // ---- smrun bench real -----------------------------------------------------------------
    Case {
        name: "bench/real_without_scene",
        why: "bench real needs --scene",
        files: &[],
        args: &["bench", "real", "--json"],
        code: 2,
        stderr: "error: the following required arguments were not provided:
  --scene <SCENE>

Usage: smrun bench real --scene <SCENE> --json

For more information, try '--help'.",
    },
    Case {
        name: "bench/real_without_poses",
        why: "a walk without its ground-truth poses",
        files: &[Op::Scene("scene")],
        args: &["bench", "real", "--scene", "{tmp}/scene", "--json"],
        code: 2,
        stderr: "error: {tmp}/scene: no gt/poses.json (a real walk needs its ground-truth poses)",
    },
    Case {
        name: "bench/real_reference_missing",
        why: "a reference objects file that does not exist",
        files: &[],
        args: &["bench", "real", "--scene", "{scene}", "--reference", "{tmp}/objects.json", "--json"],
        code: 2,
        stderr: "error: {tmp}/objects.json: No such file or directory (os error 2)",
    },
    Case {
        name: "bench/real_reference_not_json",
        why: "a reference objects file that is not JSON",
        files: &[Op::Text("objects.json", "{not json\n")],
        args: &["bench", "real", "--scene", "{scene}", "--reference", "{tmp}/objects.json", "--json"],
        code: 2,
        stderr: "error: {tmp}/objects.json: key must be a string at line 1 column 2",
    },
    Case {
        name: "bench/real_timeout_word",
        why: "--timeout takes whole seconds",
        files: &[],
        args: &["bench", "real", "--scene", "{scene}", "--timeout", "x"],
        code: 2,
        stderr: "error: invalid value 'x' for '--timeout <SECONDS>': invalid digit found in string

For more information, try '--help'.",
    },    Case {
        name: "bench/scale_zero_frames",
        why: "a walk length of 0 frames",
        files: &[],
        args: &["bench", "scale", "--frames", "0,100", "--json"],
        code: 2,
        stderr: "error: --frames: every length must be at least 1 frame",
    },
    Case {
        name: "bench/scale_graph_without_scene_source",
        why: "bench scale cuts a rendered walk: the graph needs a source.scene node",
        files: &[],
        args: &["bench", "scale", "--frames", "10", "--graph", "tests/graphs/pipe.toml", "--json"],
        code: 2,
        stderr: "error: tests/graphs/pipe.toml: no source.scene node: bench scale runs the graph on a rendered walk",
    },
    Case {
        name: "bench/scale_walk_too_short",
        why: "a walk folder with fewer frames than the longest length",
        files: &[],
        args: &["bench", "scale", "--frames", "2,100", "--walk", "{scene}", "--json"],
        code: 2,
        stderr: "error: --walk {scene}: holds 4 frames, fewer than the 100 asked: remove it or name another folder",
    },
    Case {
        name: "bench/scale_unknown_layout",
        why: "a layout id the VSI-Bench file does not have",
        files: &[],
        args: &["bench", "scale", "--frames", "10", "--layout", "nope", "--walk", "{tmp}/walk", "--json"],
        code: 2,
        stderr: "error: --layout nope: no such layout in data/vsibench/arkitscenes_meta_info_val.json",
    },
];

/// Longest a case may take; bad input is refused at once.
const CASE_LIMIT: Duration = Duration::from_secs(5);
/// A case still running after this is killed.
const KILL_AFTER: Duration = Duration::from_secs(30);

#[test]
fn every_bad_input_gets_its_exit_code_and_exact_message() {
    let root = tempfile::tempdir().unwrap();
    let scene = root.path().join("scene");
    let o = run(&[
        "scene",
        "render",
        "--random",
        "--seed",
        "1",
        "--frames",
        "4",
        "--out",
        scene.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "scene render: {}", text(&o));
    let repo = repo_root();

    let started = Instant::now();
    let mut names = std::collections::BTreeSet::new();
    let mut groups: BTreeMap<&str, usize> = BTreeMap::new();
    let mut failures = Vec::new();
    for case in CASES {
        assert!(names.insert(case.name), "two cases named {}", case.name);
        assert!(!case.why.is_empty(), "{}: no why", case.name);
        *groups
            .entry(case.name.split('/').next().unwrap())
            .or_default() += 1;

        let dir = root.path().join("cases").join(case.name.replace('/', "-"));
        std::fs::create_dir_all(&dir).unwrap();
        for op in case.files {
            apply(op, &dir, &scene)
                .unwrap_or_else(|e| panic!("case {}: setting up its files: {e}", case.name));
        }
        let fill = |s: &str| {
            s.replace("{tmp}", dir.to_str().unwrap())
                .replace("{scene}", scene.to_str().unwrap())
                .replace("{repo}", repo.to_str().unwrap())
        };
        let args: Vec<String> = case.args.iter().map(|a| fill(a)).collect();
        let got = run_case(&args);
        let stderr = got
            .stderr
            .replace(dir.to_str().unwrap(), "{tmp}")
            .replace(scene.to_str().unwrap(), "{scene}")
            .replace(repo.to_str().unwrap(), "{repo}");
        let expected = format!("{}\n", case.stderr);

        let mut problems = Vec::new();
        if got.code != Some(case.code) {
            problems.push(format!(
                "exit code: expected {}, found {}",
                case.code,
                got.code.map_or("none (killed)".into(), |c| c.to_string())
            ));
        }
        if stderr != expected {
            problems.push(format!(
                "stderr expected:\n{}\n  stderr found:\n{}\n  found, as a Rust literal: {}",
                indent(&expected),
                indent(&stderr),
                literal(stderr.strip_suffix('\n').unwrap_or(&stderr))
            ));
        }
        if !got.stdout.is_empty() {
            problems.push(format!(
                "stdout should be empty, found:\n{}",
                indent(&got.stdout)
            ));
        }
        if got.took > CASE_LIMIT {
            problems.push(format!(
                "took {:.1} s (limit {CASE_LIMIT:?})",
                got.took.as_secs_f64()
            ));
        }
        if !problems.is_empty() {
            failures.push(format!(
                "case {} ({}):\n  smrun {}\n  {}",
                case.name,
                case.why,
                shell_words(&args),
                problems.join("\n  ")
            ));
        }
    }
    let summary: Vec<String> = groups.iter().map(|(g, n)| format!("{g} {n}")).collect();
    eprintln!(
        "corpus: {} cases ({}) in {:.1} s",
        CASES.len(),
        summary.join(", "),
        started.elapsed().as_secs_f64()
    );
    assert!(
        failures.is_empty(),
        "{} of {} corpus cases differ (tests/corpus/README.md says how to update one):\n\n{}",
        failures.len(),
        CASES.len(),
        failures.join("\n\n")
    );
}

struct Got {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    took: Duration,
}

/// Runs smrun from the repository root with a clean environment for its messages; kills it
/// when it runs past `KILL_AFTER`.
fn run_case(args: &[String]) -> Got {
    let started = Instant::now();
    let mut child = Command::new(bin_dir().join("smrun"))
        .args(args)
        .current_dir(repo_root())
        .env_remove("SM_STAGE_PATH")
        .env_remove("CLICOLOR_FORCE")
        .env("RUST_BACKTRACE", "0")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start smrun");
    let mut stdout = child.stdout.take().unwrap();
    let mut stderr = child.stderr.take().unwrap();
    let out = std::thread::spawn(move || {
        let mut s = Vec::new();
        stdout.read_to_end(&mut s).ok();
        s
    });
    let err = std::thread::spawn(move || {
        let mut s = Vec::new();
        stderr.read_to_end(&mut s).ok();
        s
    });
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait for smrun") {
            break status;
        }
        if started.elapsed() > KILL_AFTER {
            child.kill().ok();
            break child.wait().expect("wait for smrun");
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    let took = started.elapsed();
    let lossy = |b: Vec<u8>| String::from_utf8_lossy(&b).into_owned();
    Got {
        code: status.code(),
        stdout: lossy(out.join().unwrap()),
        stderr: lossy(err.join().unwrap()),
        took,
    }
}

fn apply(op: &Op, dir: &Path, scene: &Path) -> io::Result<()> {
    use std::fs;
    // Scene copies are hard links to the rendered scene: a file is replaced, never written
    // over, so that the rendered scene stays as it was for the next case.
    let at = |p: &str| -> io::Result<PathBuf> {
        let path = dir.join(p);
        if let Some(parent) = path.parent() {
            fs::create_dir_all(parent)?;
        }
        if path.is_file() {
            fs::remove_file(&path)?;
        }
        Ok(path)
    };
    match *op {
        Op::Text(p, text) => fs::write(at(p)?, text),
        Op::Bytes(p, bytes) => fs::write(at(p)?, bytes),
        Op::Scene(p) => {
            let to = at(p)?;
            fs::create_dir_all(&to)?;
            fs::hard_link(scene.join("camera.json"), to.join("camera.json"))?;
            link_tree(&scene.join("frames"), &to.join("frames"))?;
            link_tree(&scene.join("depth"), &to.join("depth"))
        }
        Op::Remove(p) => {
            let path = dir.join(p);
            if path.is_dir() {
                fs::remove_dir_all(&path)
            } else {
                fs::remove_file(&path)
            }
        }
        Op::Rename(from, to) => fs::rename(dir.join(from), at(to)?),
        Op::Copy(from, to) => {
            let from = dir.join(from);
            if from.is_dir() {
                link_tree(&from, &at(to)?)
            } else {
                fs::copy(from, at(to)?).map(|_| ())
            }
        }
        Op::Truncate(p, len) => {
            let bytes = fs::read(dir.join(p))?;
            fs::write(at(p)?, &bytes[..len as usize])
        }
        Op::Png(p, pixels, w, h) => {
            let path = at(p)?;
            match pixels {
                Pixels::Rgb8 => {
                    image::RgbImage::from_pixel(w, h, image::Rgb([90, 120, 150])).save(&path)
                }
                Pixels::Luma8 => image::GrayImage::from_pixel(w, h, image::Luma([7])).save(&path),
                Pixels::Luma16 => image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(
                    w,
                    h,
                    image::Luma([5000]),
                )
                .save(&path),
            }
            .map_err(io::Error::other)
        }
    }
}

/// A copy of a folder whose files are hard links.
fn link_tree(from: &Path, to: &Path) -> io::Result<()> {
    std::fs::create_dir_all(to)?;
    for e in std::fs::read_dir(from)? {
        let e = e?;
        let target = to.join(e.file_name());
        if e.file_type()?.is_dir() {
            link_tree(&e.path(), &target)?;
        } else {
            std::fs::hard_link(e.path(), target)?;
        }
    }
    Ok(())
}

fn indent(s: &str) -> String {
    s.lines()
        .map(|l| format!("    | {l}"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The text as a Rust string literal to paste into a case: raw when it allows.
fn literal(s: &str) -> String {
    if !s.contains("\"#") && !s.contains('\r') && !s.contains('\t') {
        if s.contains('"') || s.contains('\\') {
            format!("r#\"{s}\"#")
        } else {
            format!("\"{s}\"")
        }
    } else {
        format!("{s:?}")
    }
}

/// Arguments as one might type them (quoted when they hold spaces or quotes).
fn shell_words(args: &[String]) -> String {
    args.iter()
        .map(|a| {
            if a.is_empty() || a.contains([' ', '"', '\'', '[', '*']) {
                format!("'{}'", a.replace('\'', r"'\''"))
            } else {
                a.clone()
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}
