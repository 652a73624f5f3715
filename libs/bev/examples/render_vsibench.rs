//! Render one bundled VSI-Bench layout's ground-truth memory as the BEV prompt:
//! `cargo run -p sm-rasterise --example render_vsibench -- META.json SCENE_ID OUT.png [SIZE]`.

use std::process::ExitCode;

use sm_bev::{render_prompt, BevOptions, PromptFormat};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!("usage: render_vsibench META.json SCENE_ID OUT.png [SIZE]");
        return ExitCode::FAILURE;
    }
    let size = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(640);
    let result = sm_memory::vsibench::load_scene(&args[1], &args[2])
        .map_err(|e| e.to_string())
        .and_then(|mut memory| {
            // Put a camera at the room's centre looking along +x, for the picture.
            memory.world_from_root_camera = Some([
                [0.0, 0.0, 1.0, 0.0],
                [-1.0, 0.0, 0.0, 0.0],
                [0.0, -1.0, 0.0, 1.5],
                [0.0, 0.0, 0.0, 1.0],
            ]);
            let opts = BevOptions {
                width: size,
                height: size,
                ..BevOptions::default()
            };
            render_prompt(&memory, PromptFormat::BevText, &opts, &[]).map_err(|e| e.to_string())
        })
        .and_then(|vp| {
            print!("{}", vp.text);
            std::fs::write(&args[3], vp.png.unwrap_or_default())
                .map_err(|e| format!("{}: {e}", args[3]))
        });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
