//! `smrun clean`: the shared memory and iceoryx2 files of runs whose `smrun` is gone.
//!
//! Every start already removes them; this verb is for a machine where nothing runs next.

use sm_supervisor::{default_shm_dirs, process_alive, remove_stale_runs, stale_runs};

use crate::args::CleanArgs;
use crate::Exit;

pub fn clean(args: &CleanArgs) -> Result<(), Exit> {
    let dirs = default_shm_dirs();
    let runs = if args.dry_run {
        stale_runs(&dirs, process_alive)
    } else {
        remove_stale_runs(&dirs, process_alive)
    };
    let verb = if args.dry_run {
        "would remove"
    } else {
        "removed"
    };
    for run in &runs {
        println!(
            "{verb} {} files ({} bytes) of run {} (smrun pid {} is gone)",
            run.paths.len(),
            run.bytes,
            run.prefix.trim_end_matches('_'),
            run.owner_pid
        );
    }
    let files: usize = runs.iter().map(|r| r.paths.len()).sum();
    let bytes: u64 = runs.iter().map(|r| r.bytes).sum();
    println!(
        "{verb} {files} files ({bytes} bytes) of {} stale runs",
        runs.len()
    );
    Ok(())
}
