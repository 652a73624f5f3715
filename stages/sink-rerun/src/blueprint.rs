//! The default viewer layout sent with every recording: frame + detections and depth on the
//! left, the aligned room in the middle, the BEV memory and the Q/A on the right.
//!
//! The chronological chain is what the spanning tree is compared against, so it is kept
//! out of the main 3D view (hidden by default) and shown in a second tab, "Chain
//! (comparison)", that draws the same room with the chain instead of the tree. The user can
//! also drag `world/root/chain` into the main view.
//!
//! The time panel shows the `frame` timeline in "following" mode.

use rerun::blueprint::{
    Blueprint, Horizontal, Spatial2DView, Spatial3DView, Tabs, TextDocumentView, TimePanel,
    Vertical,
};

use crate::paths;

/// The layout described in the module docs, with the `frame` timeline selected.
pub fn default_blueprint() -> Blueprint {
    let frame_view = Spatial2DView::new("Frame + detections")
        .with_origin(paths::FRAMES)
        .with_contents([
            format!("+ {}", paths::FRAME_IMAGE),
            format!("+ {}", paths::DETECTIONS),
        ]);
    let depth_view = Spatial2DView::new("Depth")
        .with_origin(paths::FRAMES)
        .with_contents([format!("+ {}", paths::FRAME_DEPTH)]);
    let room_view = Spatial3DView::new("Aligned room (spanning tree)")
        .with_origin(paths::WORLD)
        .with_contents([
            format!("+ {}/**", paths::WORLD),
            format!("- {}", paths::CHAIN),
        ]);
    let chain_view = Spatial3DView::new("Chain (comparison)")
        .with_origin(paths::WORLD)
        .with_contents([
            format!("+ {}/**", paths::WORLD),
            format!("- {}", paths::TREE),
        ]);
    let bev_view = Spatial2DView::new("BEV memory")
        .with_origin(paths::MEMORY)
        .with_contents([format!("+ {}", paths::MEMORY_BEV)]);
    let question_view = TextDocumentView::new("Question")
        .with_origin(paths::QUESTION)
        .with_contents(["$origin"]);
    let answer_view = TextDocumentView::new("Answer")
        .with_origin(paths::ANSWER)
        .with_contents(["$origin"]);
    let memory_text_view = TextDocumentView::new("Memory text")
        .with_origin(paths::MEMORY_TEXT)
        .with_contents(["$origin"]);

    let left = Vertical::new([frame_view.into(), depth_view.into()]);
    let middle = Tabs::new([room_view.into(), chain_view.into()]);
    let right = Vertical::new([
        bev_view.into(),
        Tabs::new([question_view.into(), memory_text_view.into()]).into(),
        answer_view.into(),
    ])
    .with_row_shares([3.0, 1.0, 1.0]);
    Blueprint::new(
        Horizontal::new([left.into(), middle.into(), right.into()])
            .with_column_shares([1.0, 2.0, 1.0]),
    )
    .with_time_panel(
        // Following: a saved run opens on its final state (fused boxes, BEV, answer) and a
        // live run tracks the newest frame; scrubbing back still replays the growth.
        TimePanel::new()
            .with_timeline(paths::FRAME_TIMELINE)
            .with_play_state(rerun::blueprint::components::PlayState::Following),
    )
}
